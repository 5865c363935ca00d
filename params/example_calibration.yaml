# tiltcal calibration (format 4). Written by `tiltcal fit`; read by
# `tiltcal correct` and the tiltcal_correct node. Do not edit by hand: the id
# is a hash of the content and a changed file is refused. Accelerations in g
# (1 g = 9.80665 m/s²), angles in degrees unless a key says otherwise.
# Schema version of this file; this tiltcal reads 4, 3, 2 and 1.
format_version: 4
# First 16 hex digits of the SHA-256 of the canonical encoding of the content
# without the id (README, the calibration file). Published as Attitude.calibration_id.
id: a438b9eddb60032b
# When the fit ran, RFC 3339 UTC.
created: 2026-12-14T04:43:41Z
# SHA-256 of the fit input (every row's ax, ay, az, inclination, tool face, in order).
input_hash: 4e161b75c3943f13c8b214ff9a5d37eca9577a60fffde963b377100e6c6aadbe
# Serial number of the tool, if given to `tiltcal fit --tool-serial`; null otherwise.
tool_serial: null
# Per-sample noise 1σ (g), pooled from the spread within stations;
# used for the sigmas of the live attitude. > 0.
noise_sigma_g: 0.000010146434517402578
# Balance cells used by default: three_point (the paper, eq. 11) or
# all_stations (every station of the band; measured better, the default).
balance_variant: all_stations
# EF+PF: reference-free global calibration, Ĝ = matrix · (E - offset_g).
global:
  # 3×3, rows; scale, non-orthogonality (EF) and misalignment (PF). Determinant near 1.
  matrix:
  - - 0.9978139554036963
    - 0.01604740689279594
    - -0.015065060337693094
  - - -0.00842341030768889
    - 0.9993992910875208
    - 0.0018572770352991218
  - - 0.01709698469505018
    - -0.00797281395851553
    - 0.9991783871717602
  # Sensor bias as seen at the output (g), the ellipsoid centre.
  offset_g:
  - -0.0002569173650604552
  - 0.00035945565141184255
  - -0.0007672403720646708
# Tumble correction across inclination, G = Ĝ + L·Ĝxy + m; null if no tumble was fitted.
tumble:
  # Sine/cosine harmonics of I in each series (0..3), the count whose interpolant
  # best predicts a band left out (see cross_validation).
  harmonics: 1
  # Nine series, in order L00 L01 L10 L11 L20 L21 m_x m_y m_z; each
  # [a0, a1, b1, a2, b2, ...] for a0 + Σ a_k cos kI + b_k sin kI.
  coefficients:
  - - 0.00017496450442583734
    - -0.00020194511025417247
    - -0.00011303835893705385
  - - -0.000012334353004626372
    - 0.00001034786978684682
    - 8.386289834845974e-6
  - - -0.000012548958403448238
    - 6.42814793259306e-6
    - 0.000012908830781797203
  - - 0.00007418740701849519
    - 0.00016380816571074524
    - -0.00007307662959169775
  - - 0.00001568410185525312
    - -0.000025946934905035622
    - -6.245694229544564e-6
  - - -0.000030378997711745834
    - 0.00002225970962518126
    - 0.00002904877767400728
  - - 8.938238932026884e-6
    - -6.592006825316002e-6
    - -0.000010899486635320558
  - - 0.000020320800021683393
    - -5.119226066507239e-8
    - -0.00002280927949527272
  - - -0.0002538005924243818
    - 0.00022551524705466825
    - 0.0002448638502173018
  # [harmonics, held-out score] for each count tried: each interior band left out in
  # turn, the other bands' interpolant scored on its stations (residual² over the
  # stated variance; about 1 where it predicts the band to the stated errors).
  cross_validation:
  - - 0
    - 1.2279704144610673
  - - 1
    - 0.9621140289195464
  - - 2
    - 284.702879060333
  # Inclinations (degrees, ascending) of the bands whose own fit the series is corrected to.
  band_inclinations_deg:
  - 1.7999999999999998
  - 3.006
  - 4.806
  - 10.008
  - 30.005999999999993
  - 59.994
  - 90.0
  # Per band: its own fit minus the series (same nine numbers),
  # interpolated linearly in 1 - cos I between bands so each band gets exactly its fit.
  band_residuals:
  - - 0.00004338100857693007
    - 0.000031320092371394765
    - 0.00003439222752258971
    - -0.000012830839299389317
    - 0.000011312074941373963
    - -5.7761189201865815e-6
    - -5.733399719153713e-7
    - 1.734136584940617e-8
    - 6.418304482781909e-7
  - - -0.000018929469558327043
    - 0.000010964830366246209
    - -5.492134473533721e-6
    - -0.000028517655235268507
    - -5.542333038493016e-6
    - 6.491624593826147e-6
    - -5.865928470296851e-7
    - -4.9404298797674e-7
    - -4.6177489003413176e-10
  - - 2.1470138531369518e-6
    - 1.0319471634704833e-6
    - 0.00001456663383786874
    - -2.536642336791752e-6
    - 6.515292804886274e-6
    - 8.459620961123582e-6
    - 1.610622485657008e-7
    - 2.801206484038217e-7
    - -5.865848981871118e-7
  - - -8.0239725344154e-6
    - -2.9379889778624953e-6
    - -4.056560672705696e-7
    - -4.0335632651763834e-7
    - -1.3303351431199474e-6
    - 3.9467634379704925e-6
    - 1.3362172713883207e-6
    - 2.160741601304217e-7
    - -7.707733834963698e-7
  - - 1.9689618088177693e-6
    - 4.5314108887591055e-8
    - -1.089800402714225e-6
    - 1.2033584737785154e-6
    - -6.799482053864464e-8
    - -1.697757427815309e-6
    - -2.0649970651863112e-7
    - 7.625309031968325e-8
    - 1.3619145636662838e-6
  - - -5.162003283892427e-7
    - 2.493505388558397e-8
    - 3.3961001456580637e-7
    - -3.7305651909111555e-7
    - 3.409006646141356e-8
    - 4.772981439565706e-7
    - -2.7737913224085317e-7
    - -1.6381980184805236e-7
    - -9.535599894521505e-7
  - - 2.624084091979047e-7
    - -1.919743871860749e-8
    - -1.8191078504197541e-7
    - 1.997615678961831e-7
    - -2.0069522616423364e-8
    - -2.481401110902608e-7
    - 2.9306427550099574e-7
    - 1.361470502429778e-7
    - 6.152700681633013e-7
# One entry per tumble inclination found in the fit data, ascending.
bands:
  # The band's reference inclination, degrees, [0, 180].
- inclination_deg: 1.7999999999999998
  # Stations (distinct stand positions) used.
  stations: 72
  tumble:
    # Eq. 4 for the x axis: params [β (g), K, δ (rad)] of β + sin I·K·cos(θ + δ),
    # with the solver's report (termination, iterations, residual_rms in g).
    x:
      # Fitted parameters, see the axis.
      params:
      - 1.0470811219777364e-6
      - 1.0000126254124957
      - 0.000012540426438954839
      # How the Levenberg-Marquardt fit ended.
      report:
        # converged, cost_stalled, max_iterations or singular.
        termination: converged
        # Gauss-Newton / LM iterations taken.
        iterations: 3
        # RMS of the unweighted residuals at the solution, g.
        residual_rms: 0.000011541977330679704
    # Eq. 4 for the y axis: [β, K, δ] of β + sin I·K·sin(θ + δ).
    y:
      params:
      - -0.00001967561563490403
      - 0.999750472335933
      - -0.000011615051129432497
      report:
        termination: converged
        iterations: 3
        residual_rms: 0.00001292833568784496
    # z axis: [β, Kc, Ks] of β - cos I + sin I·(Kc cos θ + Ks sin θ).
    z:
      params:
      - 0.000020062597870690796
      - 4.112302542603744e-6
      - 0.000012766757594980181
      report:
        termination: converged
        iterations: 3
        residual_rms: 3.898122188017382e-6
    # This band's own correction (L row-major, then m).
    correction:
    - 0.000012949429810782256
    - 0.000029591922834093835
    - 0.00002867372132243701
    - 0.00022278851158212618
    - 8.658631409415093e-7
    - -0.000012993946672695173
    - 1.4337837434551556e-6
    - 0.000019570517604186404
    - -0.00002006343367634538
  # Four tool-face quadrants, [0°, 90°), [90°, 180°), ...
  quadrants:
  - stations: 18
    # Balance positions (n - 0.5)·30° found among the stations (within 0.1°).
    balance_positions_deg:
    - 15.0
    - 45.0
    - 75.0
    # Paper eq. 11 cell: dS = dÊ·G⁻¹ from the quadrant's three balance positions.
    three_point:
      matrix: null
      # Why the cell is absent (missing positions, not significant, singular); null if present.
      reason: 'not significant: F = 0.91 < 2 (the cells explain no more than noise)'
    # Cell fitted with the band's other cells from every station (blended as applied),
    # shrunk by 1 - 1/F.
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.91 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 105.0
    - 135.0
    - 165.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.91 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.91 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 195.0
    - 225.0
    - 255.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.91 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.91 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 285.0
    - 315.0
    - 345.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.91 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.91 < 2 (the cells explain no more than noise)'
  # RMS of |G - G_ref| over the band's stations after each stage, g.
  stage_rms:
    # After EF+PF.
    efpf_g: 0.00003372411597033956
    # After the tumble correction.
    tumble_g: 0.00001796580026767189
    # After balance with three-point cells (null if not used).
    three_point_g: null
    # After balance with all-station cells (null if not used).
    all_stations_g: null
  # What was left out and why.
  notes:
  - balance (three_point) left out for this band
  - balance (all_stations) left out for this band
  # How the band's stage was chosen: its stations held out by tool-face blocks of
  # 30° in turn, each candidate scored on the blocks it was not fitted to.
  validation:
    # Tool-face blocks that held stations.
    folds: 12
    # Per candidate: mean held-out angular residual² over its stated variance (sensor
    # noise of the mean plus the stand's accuracy; about 1 leaves nothing else), stations,
    # and sigma_g: its own error beyond those, 1σ g along inclination and tool face
    # (the live sigmas add it).
    scores:
    - candidate: efpf
      score: 8.76648861109897
      stations: 72
      sigma_g:
      - 0.00001162751289788157
      - 0.000013948505970724426
    - candidate: tumble
      score: 1.0235149359309916
      stations: 72
      sigma_g:
      - 0.0
      - 0.0
    - candidate: balance:all_stations
      score: 1.0235149359309916
      stations: 72
      sigma_g:
      - 0.0
      - 0.0
    # The stage the band uses: efpf, tumble or balance (a later stage only where it
    # beats the one before).
    chosen: tumble
    reason: 'held out by 12 tool-face blocks of 30°: the tumble beats EF+PF (1.024 against 8.766); the balance cells were not fitted (see the quadrants)'
    # The chosen stage's own error at this band beyond the stated ones, g (1σ).
    calibration_sigma_g: 0.0
- inclination_deg: 3.006
  stations: 72
  tumble:
    x:
      params:
      - -1.6991110406422348e-6
      - 1.0000172822285704
      - 0.000029779380559440376
      report:
        termination: converged
        iterations: 3
        residual_rms: 0.000010258894290527037
    y:
      params:
      - -0.000019975082430092253
      - 0.9998284664344492
      - -9.424581937155748e-6
      report:
        termination: converged
        iterations: 3
        residual_rms: 0.000010376380005191104
    z:
      params:
      - 0.00001575471778778448
      - 0.000015088290370999616
      - -2.6764264616459554e-6
      report:
        termination: converged
        iterations: 3
        residual_rms: 3.364878937279303e-6
    correction:
    - -0.000051560000444949986
    - 9.403890485365833e-6
    - -0.000010944843806856065
    - 0.0002054203480836856
    - -0.0000160969918980271
    - -1.3495840892049027e-7
    - 1.1971346604160612e-6
    - 0.000018579504455358477
    - -0.000015755314527632123
  quadrants:
  - stations: 18
    balance_positions_deg:
    - 15.0
    - 45.0
    - 75.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.81 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.81 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 105.0
    - 135.0
    - 165.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.81 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.81 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 195.0
    - 225.0
    - 255.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.81 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.81 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 285.0
    - 315.0
    - 345.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.81 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.81 < 2 (the cells explain no more than noise)'
  stage_rms:
    efpf_g: 0.000030279885860617733
    tumble_g: 0.00001519173179294871
    three_point_g: null
    all_stations_g: null
  notes:
  - balance (three_point) left out for this band
  - balance (all_stations) left out for this band
  validation:
    folds: 12
    scores:
    - candidate: efpf
      score: 8.308170372333082
      stations: 72
      sigma_g:
      - 8.420396596932787e-6
      - 0.000013881950827143541
    - candidate: tumble
      score: 0.9562504425239854
      stations: 72
      sigma_g:
      - 0.0
      - 8.991811444699888e-7
    - candidate: balance:all_stations
      score: 0.9562504425239854
      stations: 72
      sigma_g:
      - 0.0
      - 8.991811444699888e-7
    chosen: tumble
    reason: 'held out by 12 tool-face blocks of 30°: the tumble beats EF+PF (0.956 against 8.308); the balance cells were not fitted (see the quadrants)'
    calibration_sigma_g: 6.358170847698097e-7
- inclination_deg: 4.806
  stations: 72
  tumble:
    x:
      params:
      - -3.9622352903483606e-7
      - 1.0000138367054092
      - -0.00001026463611744555
      report:
        termination: converged
        iterations: 3
        residual_rms: 0.00001347890464880111
    y:
      params:
      - -0.000017784143986232047
      - 0.9997908310873396
      - 4.6813954103783197e-7
      report:
        termination: converged
        iterations: 3
        residual_rms: 0.0000111457999186336
    z:
      params:
      - 9.148905118297965e-6
      - 6.64585399814048e-6
      - -9.756623884624423e-7
      report:
        termination: converged
        iterations: 3
        residual_rms: 3.8241084302037155e-6
    correction:
    - -0.00003359417322895428
    - -2.882964488767319e-7
    - 9.504752766694167e-6
    - 0.00022876047534175795
    - -4.179591158667566e-6
    - 2.695840128635587e-6
    - 1.6172883323700208e-6
    - 0.000018638896886020757
    - -9.149590404713857e-6
  quadrants:
  - stations: 18
    balance_positions_deg:
    - 15.0
    - 45.0
    - 75.0
    three_point:
      matrix: null
      reason: 'not significant: F = 1.00 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 1.00 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 105.0
    - 135.0
    - 165.0
    three_point:
      matrix: null
      reason: 'not significant: F = 1.00 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 1.00 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 195.0
    - 225.0
    - 255.0
    three_point:
      matrix: null
      reason: 'not significant: F = 1.00 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 1.00 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 285.0
    - 315.0
    - 345.0
    three_point:
      matrix: null
      reason: 'not significant: F = 1.00 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 1.00 < 2 (the cells explain no more than noise)'
  stage_rms:
    efpf_g: 0.000029587598512344204
    tumble_g: 0.000018062865678599382
    three_point_g: null
    all_stations_g: null
  notes:
  - balance (three_point) left out for this band
  - balance (all_stations) left out for this band
  validation:
    folds: 12
    scores:
    - candidate: efpf
      score: 9.213716584562711
      stations: 72
      sigma_g:
      - 0.000012008357414968574
      - 0.000015320192270526383
    - candidate: tumble
      score: 1.0378752180862774
      stations: 72
      sigma_g:
      - 0.0
      - 0.0
    - candidate: balance:all_stations
      score: 1.0378752180862774
      stations: 72
      sigma_g:
      - 0.0
      - 0.0
    chosen: tumble
    reason: 'held out by 12 tool-face blocks of 30°: the tumble beats EF+PF (1.038 against 9.214); the balance cells were not fitted (see the quadrants)'
    calibration_sigma_g: 0.0
- inclination_deg: 10.008
  stations: 72
  tumble:
    x:
      params:
      - -2.607844644807907e-7
      - 1.0000426370531936
      - 7.278006989336985e-6
      report:
        termination: converged
        iterations: 3
        residual_rms: 0.000012531351936318842
    y:
      params:
      - -0.0000156453268208706
      - 0.9997830697492253
      - -6.693213151770509e-6
      report:
        termination: converged
        iterations: 3
        residual_rms: 0.00001267206854691471
    z:
      params:
      - -0.000010120102900915873
      - 0.00001588888817209147
      - 1.2783425383210336e-6
      report:
        termination: converged
        iterations: 3
        residual_rms: 4.186878478238391e-6
    correction:
    - -0.000051576128294030275
    - -3.6245134909234127e-6
    - -4.380910517560135e-6
    - 0.00022239995720402218
    - -0.00001228375881990491
    - 5.37022037933054e-7
    - 1.8885819577874064e-6
    - 0.00001652253471636693
    - 0.000010066158919102876
  quadrants:
  - stations: 18
    balance_positions_deg:
    - 15.0
    - 45.0
    - 75.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.97 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.97 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 105.0
    - 135.0
    - 165.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.97 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.97 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 195.0
    - 225.0
    - 255.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.97 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.97 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 285.0
    - 315.0
    - 345.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.97 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.97 < 2 (the cells explain no more than noise)'
  stage_rms:
    efpf_g: 0.00003768038897219664
    tumble_g: 0.000018556143758715655
    three_point_g: null
    all_stations_g: null
  notes:
  - balance (three_point) left out for this band
  - balance (all_stations) left out for this band
  validation:
    folds: 12
    scores:
    - candidate: efpf
      score: 11.545576326185275
      stations: 72
      sigma_g:
      - 0.000022913637593688196
      - 0.000020453428360545937
    - candidate: tumble
      score: 1.0076964727956852
      stations: 72
      sigma_g:
      - 0.0
      - 0.0
    - candidate: balance:all_stations
      score: 1.0076964727956852
      stations: 72
      sigma_g:
      - 0.0
      - 0.0
    chosen: tumble
    reason: 'held out by 12 tool-face blocks of 30°: the tumble beats EF+PF (1.008 against 11.546); the balance cells were not fitted (see the quadrants)'
    calibration_sigma_g: 0.0
- inclination_deg: 30.005999999999993
  stations: 72
  tumble:
    x:
      params:
      - 2.8395959641482944e-6
      - 1.000055611129311
      - 6.944380917207374e-7
      report:
        termination: converged
        iterations: 3
        residual_rms: 0.000011791207538407586
    y:
      params:
      - -8.070011899516936e-6
      - 0.9998173186632114
      - 2.176051028120754e-6
      report:
        termination: converged
        iterations: 3
        residual_rms: 0.000012276187287943862
    z:
      params:
      - -0.00006543287062013373
      - 0.000011094291958102013
      - 2.207508081573174e-6
      report:
        termination: converged
        iterations: 3
        residual_rms: 9.768404486811692e-6
    correction:
    - -0.000054474985239126496
    - 8.658427991815967e-7
    - -1.6165699478552676e-6
    - 0.0001806992786790725
    - -9.97665256130538e-6
    - 1.726576445425665e-6
    - -2.4274927210373412e-6
    - 8.946013736521552e-6
    - 0.00006530557713988078
  quadrants:
  - stations: 18
    balance_positions_deg:
    - 15.0
    - 45.0
    - 75.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.78 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.78 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 105.0
    - 135.0
    - 165.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.78 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.78 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 195.0
    - 225.0
    - 255.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.78 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.78 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 285.0
    - 315.0
    - 345.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.78 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.78 < 2 (the cells explain no more than noise)'
  stage_rms:
    efpf_g: 0.00009675519078052283
    tumble_g: 0.000019800706483255578
    three_point_g: null
    all_stations_g: null
  notes:
  - balance (three_point) left out for this band
  - balance (all_stations) left out for this band
  validation:
    folds: 12
    scores:
    - candidate: efpf
      score: 18.96815429074986
      stations: 72
      sigma_g:
      - 0.00007078274233584011
      - 0.000041987995500972356
    - candidate: tumble
      score: 0.9700798941952965
      stations: 72
      sigma_g:
      - 0.0
      - 0.0
    - candidate: balance:all_stations
      score: 0.9700798941952965
      stations: 72
      sigma_g:
      - 0.0
      - 0.0
    chosen: tumble
    reason: 'held out by 12 tool-face blocks of 30°: the tumble beats EF+PF (0.970 against 18.968); the balance cells were not fitted (see the quadrants)'
    calibration_sigma_g: 0.0
- inclination_deg: 59.994
  stations: 72
  tumble:
    x:
      params:
      - 4.347747729391525e-6
      - 1.0000233433292427
      - -2.3086855242336337e-6
      report:
        termination: converged
        iterations: 3
        residual_rms: 0.000012225297760626732
    y:
      params:
      - -2.1871389663604484e-6
      - 0.9999091230818478
      - 1.4522819824517349e-6
      report:
        termination: converged
        iterations: 3
        residual_rms: 0.000014490059056490882
    z:
      params:
      - -0.00006971122151817872
      - 5.442850191228619e-7
      - -3.176725379376674e-6
      report:
        termination: converged
        iterations: 3
        residual_rms: 0.000014952041933908447
    correction:
    - -0.000024430736101795408
    - 1.277562578389196e-7
    - 2.1840079524167544e-6
    - 0.00009245089764402181
    - -2.666231399978865e-6
    - 6.385632202328198e-6
    - -4.074402990543504e-6
    - 3.7915836148263207e-7
    - 0.00007006941501850507
  quadrants:
  - stations: 18
    balance_positions_deg:
    - 15.0
    - 45.0
    - 75.0
    three_point:
      matrix: null
      reason: 'not validated: on held-out tool-face blocks the cells do not beat the stage before'
    all_stations:
      matrix: null
      reason: 'not validated: on held-out tool-face blocks the cells do not beat the stage before'
  - stations: 18
    balance_positions_deg:
    - 105.0
    - 135.0
    - 165.0
    three_point:
      matrix: null
      reason: 'not validated: on held-out tool-face blocks the cells do not beat the stage before'
    all_stations:
      matrix: null
      reason: 'not validated: on held-out tool-face blocks the cells do not beat the stage before'
  - stations: 18
    balance_positions_deg:
    - 195.0
    - 225.0
    - 255.0
    three_point:
      matrix: null
      reason: 'not validated: on held-out tool-face blocks the cells do not beat the stage before'
    all_stations:
      matrix: null
      reason: 'not validated: on held-out tool-face blocks the cells do not beat the stage before'
  - stations: 18
    balance_positions_deg:
    - 285.0
    - 315.0
    - 345.0
    three_point:
      matrix: null
      reason: 'not validated: on held-out tool-face blocks the cells do not beat the stage before'
    all_stations:
      matrix: null
      reason: 'not validated: on held-out tool-face blocks the cells do not beat the stage before'
  stage_rms:
    efpf_g: 0.00009403550571437008
    tumble_g: 0.00002438537768459361
    three_point_g: null
    all_stations_g: null
  notes:
  - balance (three_point) left out for this band
  - balance (all_stations) left out for this band
  validation:
    folds: 12
    scores:
    - candidate: efpf
      score: 12.899041287771878
      stations: 72
      sigma_g:
      - 0.00007772817272545018
      - 0.00003265008047878098
    - candidate: tumble
      score: 1.16654809600025
      stations: 72
      sigma_g:
      - 0.0
      - 3.0073874849903566e-6
    - candidate: balance:all_stations
      score: 1.5079533733190575
      stations: 72
      sigma_g:
      - 0.000014747753475247247
      - 0.0
    chosen: tumble
    reason: 'held out by 12 tool-face blocks of 30°: the tumble beats EF+PF (1.167 against 12.899); the balance cells do not beat the stage before (1.508)'
    calibration_sigma_g: 2.1265440842922375e-6
- inclination_deg: 90.0
  stations: 36
  tumble:
    x:
      params:
      - 3.8420079617435605e-6
      - 0.9999368661762976
      - -6.796064850103125e-6
      report:
        termination: converged
        iterations: 3
        residual_rms: 0.000012222124890918871
    y:
      params:
      - -2.6999348618957597e-6
      - 0.9999996385871593
      - 2.598288353169684e-6
      report:
        termination: converged
        iterations: 2
        residual_rms: 0.000016467344926217766
    z:
      params:
      - 7.68307367198653e-6
      - -9.522678967217567e-6
      - 1.8279780532060082e-6
      report:
        termination: converged
        iterations: 3
        residual_rms: 0.000015976008638503908
    correction:
    - 0.00006218855389798139
    - -3.967260608499005e-6
    - 1.7796159330698956e-7
    - 1.3105389946936355e-6
    - 9.418338103092134e-6
    - -1.5783601488288152e-6
    - -1.668183427792679e-6
    - -2.3523324233463474e-6
    - -8.321472138916698e-6
  quadrants:
  - stations: 9
    balance_positions_deg: []
    three_point:
      matrix: null
      reason: 'balance positions missing: 15°, 45°, 75°'
    all_stations:
      matrix: null
      reason: stations do not determine the cells (singular)
  - stations: 9
    balance_positions_deg: []
    three_point:
      matrix: null
      reason: 'balance positions missing: 105°, 135°, 165°'
    all_stations:
      matrix: null
      reason: stations do not determine the cells (singular)
  - stations: 9
    balance_positions_deg: []
    three_point:
      matrix: null
      reason: 'balance positions missing: 195°, 225°, 255°'
    all_stations:
      matrix: null
      reason: stations do not determine the cells (singular)
  - stations: 9
    balance_positions_deg: []
    three_point:
      matrix: null
      reason: 'balance positions missing: 285°, 315°, 345°'
    all_stations:
      matrix: null
      reason: stations do not determine the cells (singular)
  stage_rms:
    efpf_g: 0.000053378258597251796
    tumble_g: 0.000026760257596432064
    three_point_g: null
    all_stations_g: null
  notes:
  - balance (three_point) left out for this band
  - balance (all_stations) left out for this band
  validation:
    folds: 12
    scores:
    - candidate: efpf
      score: 2.0987268337171168
      stations: 36
      sigma_g:
      - 0.0
      - 0.000023895420209536804
    - candidate: tumble
      score: 1.2595177081401048
      stations: 36
      sigma_g:
      - 0.0
      - 9.991507858817893e-6
    - candidate: balance:all_stations
      score: 1.2595177081401048
      stations: 36
      sigma_g:
      - 0.0
      - 9.991507858817893e-6
    chosen: tumble
    reason: 'held out by 12 tool-face blocks of 30°: the tumble beats EF+PF (1.260 against 2.099); the balance cells were not fitted (see the quadrants)'
    calibration_sigma_g: 7.065062961248814e-6
# Fit statistics.
statistics:
  # Input rows.
  rows: 4352
  stations: 528
  # EF: stations used, RMS of |Ĝ| - 1 (g), condition number of the fit.
  ellipsoid:
    stations: 528
    radius_rms_g: 0.00003217168343027873
    condition: 4.9770645840376355
  # PF: one entry per rotation set: tool axis, level of the reference component
  # along it, stations, fitted normal, RMS distance from the plane (g).
  planes:
  - axis: 'x'
    level: -1.8369701987210297e-16
    stations: 48
    normal:
    - 0.9997957624643894
    - 0.012266254995484786
    - -0.01606151756952398
    rms_g: 0.000010845898871699048
  - axis: 'y'
    level: -1.2246467991473532e-16
    stations: 48
    normal:
    - -0.012189142042906387
    - 0.9999129358828056
    - 0.0050542527129793565
    rms_g: 0.000015758905399517563
  - axis: 'z'
    level: -0.9995065603657316
    stations: 72
    normal:
    - 0.016118832776054144
    - -0.004868809706197991
    - 0.9998582289114705
    rms_g: 3.898119066812958e-6
  - axis: 'z'
    level: -0.9986240486704631
    stations: 72
    normal:
    - 0.016107661258560932
    - -0.004853495166610109
    - 0.9998584834032505
    rms_g: 3.3648773553411775e-6
  - axis: 'z'
    level: -0.9964840910623741
    stations: 72
    normal:
    - 0.01611612374225894
    - -0.004855091948094507
    - 0.9998583392849709
    rms_g: 3.824092703643915e-6
  - axis: 'z'
    level: -0.9847834975530968
    stations: 72
    normal:
    - 0.01610657381583441
    - -0.0048565177726132246
    - 0.9998584862444483
    rms_g: 4.18381621894225e-6
  - axis: 'z'
    level: -0.8659730391584589
    stations: 72
    normal:
    - 0.016112009241953027
    - -0.004859798605870699
    - 0.9998583827301232
    rms_g: 9.753727934770099e-6
  - axis: 'z'
    level: -0.5000906872264892
    stations: 72
    normal:
    - 0.016121303417898473
    - -0.004852749889646306
    - 0.9998582671532085
    rms_g: 0.000014938538757412098
  - axis: 'z'
    level: -6.123233995736766e-17
    stations: 36
    normal:
    - 0.016132218874244146
    - -0.004857443898136809
    - 0.9998580683041818
    rms_g: 0.0000159613334519796
  notes: []
# The stand's positioning accuracy the references were weighted by, 1σ degrees:
# inclination, tool face (format 4).
stand_accuracy_deg:
- 0.001
- 0.001
