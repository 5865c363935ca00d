# tiltcal calibration (format 4). Written by `tiltcal fit`; read by
# `tiltcal correct` and the tiltcal_correct node. Do not edit by hand: the id
# is a hash of the content and a changed file is refused. Accelerations in g
# (1 g = 9.80665 m/s²), angles in degrees unless a key says otherwise.
# Schema version of this file; this tiltcal reads 4, 3, 2 and 1.
format_version: 4
# First 16 hex digits of the SHA-256 of the canonical encoding of the content
# without the id (README, the calibration file). Published as Attitude.calibration_id.
id: 20018b774613daad
# When the fit ran, RFC 3339 UTC.
created: 2026-12-14T02:11:52Z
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
  # Sine/cosine harmonics of I in each series (0..3), chosen by cross-validation.
  harmonics: 1
  # Nine series, in order L00 L01 L10 L11 L20 L21 m_x m_y m_z; each
  # [a0, a1, b1, a2, b2, ...] for a0 + Σ a_k cos kI + b_k sin kI.
  coefficients:
  - - 0.00017497031814541877
    - -0.00020191981530548667
    - -0.00011304419858363846
  - - -0.000012335350795761483
    - 0.000010348896077377989
    - 8.386602283004244e-6
  - - -0.00001254847781884599
    - 6.427414905881846e-6
    - 0.000012908992177898265
  - - 0.00007420786941930992
    - 0.00016383658492674297
    - -0.00007309805868623154
  - - 0.000015698811714182856
    - -0.0000259584595322848
    - -6.257503425915614e-6
  - - -0.00003038330857632144
    - 0.000022264195409465846
    - 0.00002905259686855457
  - - 8.940007327719277e-6
    - -6.593583665470061e-6
    - -0.00001090135408247725
  - - 0.000020318922951144423
    - -4.888343266285125e-8
    - -0.000022807550193183616
  - - -0.0002538455121697865
    - 0.00022555644770784066
    - 0.0002449099779223465
  # [harmonics, leave-one-inclination-out error] for each count tried.
  cross_validation:
  - - 0
    - 1.2815606480798031e-6
  - - 1
    - 8.09152291172945e-9
  - - 2
    - 0.0001341306621534283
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
  - - 0.00004337845650257397
    - 0.0000313207975215823
    - 0.000034393203947473284
    - -0.000012845368293215603
    - 0.00001130930837537785
    - -5.775684873777827e-6
    - -5.734373321683436e-7
    - 1.735171757528118e-8
    - 6.441515883207763e-7
  - - -0.000018944245989973352
    - 0.00001096490565467242
    - -5.4920518097480075e-6
    - -0.000028542652503550512
    - -5.544870376294734e-6
    - 6.49196383214778e-6
    - -5.866577599356451e-7
    - -4.940737780705049e-7
    - 9.483589383428256e-10
  - - 2.140627916421756e-6
    - 1.031953434607082e-6
    - 0.000014567074583312994
    - -2.5520406009413494e-6
    - 6.513121210015889e-6
    - 8.459896972090898e-6
    - 1.6106756168276742e-7
    - 2.800868015734777e-7
    - -5.863893412811414e-7
  - - -8.029570333894763e-6
    - -2.93819755888205e-6
    - -4.056005070253731e-7
    - -4.1337771716450956e-7
    - -1.3315578743633072e-6
    - 3.946847362840523e-6
    - 1.3363948299249314e-6
    - 2.160436482507608e-7
    - -7.735419124401021e-7
  - - 1.971254325361259e-6
    - 4.5357184915978815e-8
    - -1.0898568594269085e-6
    - 1.2077945866937549e-6
    - -6.74376923780447e-8
    - -1.6978114331285753e-6
    - -2.0646584186622515e-7
    - 7.645027036719752e-8
    - 1.357600232228999e-6
  - - -5.168462650618074e-7
    - 2.4924197304291073e-8
    - 3.396268179100457e-7
    - -3.7431510552382043e-7
    - 3.3931660762673415e-8
    - 4.773139020663103e-7
    - -2.7747379752850114e-7
    - -1.63992922590977e-7
    - -9.484820330153828e-7
  - - 2.62744604588469e-7
    - -1.9191996320405395e-8
    - -1.8191967340523735e-7
    - 2.0041800941777086e-7
    - -1.998684997312721e-8
    - -2.481483994539105e-7
    - 2.9314467978203267e-7
    - 1.362685257895778e-7
    - 6.114262144975177e-7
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
    - 0.00001297779049543121
    - 0.000029592665791498828
    - 0.000028674450736490094
    - 0.00022282217707781917
    - 8.659165575116864e-7
    - -0.000012993219956241398
    - 1.4338200588832166e-6
    - 0.00001957101289279958
    - -0.000020063403052340354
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
    tumble_g: 0.000017965798589058768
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
    # noise of the mean plus the stand's accuracy; about 1 leaves nothing else), stations.
    scores:
    - candidate: efpf
      score: 8.766488611098971
      stations: 72
    - candidate: tumble
      score: 1.0235237380526827
      stations: 72
    - candidate: balance:all_stations
      score: 1.0235237380526827
      stations: 72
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
    - -0.00005154400924712208
    - 9.404009246009984e-6
    - -0.000010945004112872806
    - 0.0002054430695756362
    - -0.000016096947427364582
    - -1.3425014251610674e-7
    - 1.1971655427809967e-6
    - 0.000018579992931414884
    - -0.000015755261214728044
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
    tumble_g: 0.000015191705912498126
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
    - candidate: tumble
      score: 0.956272970421293
      stations: 72
    - candidate: balance:all_stations
      score: 0.956272970421293
      stations: 72
    chosen: tumble
    reason: 'held out by 12 tool-face blocks of 30°: the tumble beats EF+PF (0.956 against 8.308); the balance cells were not fitted (see the quadrants)'
    calibration_sigma_g: 0.0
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
    - -0.00003357002869054941
    - -2.882391090954899e-7
    - 9.50495716940429e-6
    - 0.00022879206339846062
    - -4.179526402714869e-6
    - 2.6965952682065087e-6
    - 1.6173342862293035e-6
    - 0.00001863943156375012
    - -9.149394117389293e-6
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
    tumble_g: 0.00001806292265827799
    three_point_g: null
    all_stations_g: null
  notes:
  - balance (three_point) left out for this band
  - balance (all_stations) left out for this band
  validation:
    folds: 12
    scores:
    - candidate: efpf
      score: 9.213716584562707
      stations: 72
    - candidate: tumble
      score: 1.0378749476101061
      stations: 72
    - candidate: balance:all_stations
      score: 1.0378749476101061
      stations: 72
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
    - -0.00005155201717284993
    - -3.6246548900833017e-6
    - -4.381068196989812e-6
    - 0.0002224346609193296
    - -0.000012283673224183282
    - 5.378763458900847e-7
    - 1.8886505302784148e-6
    - 0.000016523201357604917
    - 0.000010067060702724669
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
    tumble_g: 0.000018556242815628257
    three_point_g: null
    all_stations_g: null
  notes:
  - balance (three_point) left out for this band
  - balance (all_stations) left out for this band
  validation:
    folds: 12
    scores:
    - candidate: efpf
      score: 11.545576326185271
      stations: 72
    - candidate: tumble
      score: 1.007689170950918
      stations: 72
    - candidate: balance:all_stations
      score: 1.007689170950918
      stations: 72
    chosen: tumble
    reason: 'held out by 12 tool-face blocks of 30°: the tumble beats EF+PF (1.008 against 11.546); the balance cells were not fitted (see the quadrants)'
    calibration_sigma_g: 2.4798987313482575e-6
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
    - -0.00005444789461228643
    - 8.659330764194011e-7
    - -1.6166998886475011e-6
    - 0.00018073807097703849
    - -9.977271259827976e-6
    - 1.7280060874125325e-6
    - -2.427989854684969e-6
    - 8.947198036702233e-6
    - 0.00006531508975359779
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
    tumble_g: 0.000019800615303499016
    three_point_g: null
    all_stations_g: null
  notes:
  - balance (three_point) left out for this band
  - balance (all_stations) left out for this band
  validation:
    folds: 12
    scores:
    - candidate: efpf
      score: 18.968154290749858
      stations: 72
    - candidate: tumble
      score: 0.9700832569480772
      stations: 72
    - candidate: balance:all_stations
      score: 0.9700832569480772
      stations: 72
    chosen: tumble
    reason: 'held out by 12 tool-face blocks of 30°: the tumble beats EF+PF (0.970 against 18.968); the balance cells were not fitted (see the quadrants)'
    calibration_sigma_g: 1.6145686181486073e-6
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
    - -0.000024417975527115383
    - 1.275314201407393e-7
    - 2.1842785252036194e-6
    - 0.00009246575662554275
    - -2.6676697511803976e-6
    - 6.386887714317213e-6
    - -4.075134982104798e-6
    - 3.797603225687822e-7
    - 0.00007009012264142325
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
    tumble_g: 0.0000243854378013741
    three_point_g: null
    all_stations_g: null
  notes:
  - balance (three_point) left out for this band
  - balance (all_stations) left out for this band
  validation:
    folds: 12
    scores:
    - candidate: efpf
      score: 12.899041287771874
      stations: 72
    - candidate: tumble
      score: 1.1665687762254697
      stations: 72
    - candidate: balance:all_stations
      score: 1.508053219715277
      stations: 72
    chosen: tumble
    reason: 'held out by 12 tool-face blocks of 30°: the tumble beats EF+PF (1.167 against 12.899); the balance cells do not beat the stage before (1.508)'
    calibration_sigma_g: 6.708377775092253e-6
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
    - 0.00006218886416636878
    - -3.967940509077644e-6
    - 1.7859468564703758e-7
    - 1.3102287424961585e-6
    - 9.421321438294115e-6
    - -1.578860107220781e-6
    - -1.66820207497594e-6
    - -2.352358716249615e-6
    - -8.324108032942506e-6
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
    tumble_g: 0.00002676024225056447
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
    - candidate: tumble
      score: 1.259568674279422
      stations: 36
    - candidate: balance:all_stations
      score: 1.259568674279422
      stations: 36
    chosen: tumble
    reason: 'held out by 12 tool-face blocks of 30°: the tumble beats EF+PF (1.260 against 2.099); the balance cells were not fitted (see the quadrants)'
    calibration_sigma_g: 9.1069731713597e-6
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
