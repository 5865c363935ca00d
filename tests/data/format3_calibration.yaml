# tiltcal calibration (format 3). Written by `tiltcal fit`; read by
# `tiltcal correct` and the tiltcal_correct node. Do not edit by hand: the id
# is a hash of the content and a changed file is refused. Accelerations in g
# (1 g = 9.80665 m/s²), angles in degrees unless a key says otherwise.
# Schema version of this file; this tiltcal reads 3, 2 and 1.
format_version: 3
# First 16 hex digits of the SHA-256 of the canonical encoding of the content
# without the id (README, the calibration file). Published as Attitude.calibration_id.
id: ad977d1005f1ebf7
# When the fit ran, RFC 3339 UTC.
created: 2026-12-13T23:40:14Z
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
  - - 0.00018462145864486698
    - -0.000206358268985337
    - -0.00012132169437916675
  - - -3.1055627569386882e-6
    - 7.367948952077875e-6
    - -3.5808354572916418e-6
  - - 1.7853412002740785e-6
    - -2.200052256414299e-7
    - -4.14555968421485e-6
  - - 0.00007056807221418352
    - 0.00016571755375664084
    - -0.00007084459073720152
  - - 1.7855062382688458e-6
    - -0.000018659406147878447
    - 7.848264014964239e-6
  - - -0.000023562676148320783
    - 0.000014217061215245083
    - 0.000022024737810529185
  - - 3.6734962562945917e-6
    - -2.7825903219203587e-6
    - -7.611354570513543e-6
  - - 0.000030038063360183385
    - -9.503031597782876e-6
    - -0.000027064708591418252
  - - -0.00025252642944849504
    - 0.00022434773786212054
    - 0.0002440044783497573
  # [harmonics, leave-one-inclination-out error] for each count tried.
  cross_validation:
  - - 0
    - 1.2823799176147501e-6
  - - 1
    - 2.052091317252774e-8
  - - 2
    - 0.00044904055730108044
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
  - - 0.000012820762694068054
    - 8.397282609358412e-6
    - 0.000010179675132153815
    - 0.00001561158483816681
    - 0.000012505773779572973
    - -4.109179173472756e-6
    - -1.7000216504062415e-6
    - -9.083580602958487e-9
    - 5.621829464642309e-7
  - - 0.000010533839777315065
    - 0.000025720022278730375
    - 8.076175734269932e-6
    - -0.000060779159152841576
    - 1.3486539297684227e-6
    - 0.00001088662418631887
    - 1.2040854667737227e-6
    - 8.497056855803597e-7
    - -6.303151027906202e-8
  - - 0.000017339414886684034
    - -0.000014203254511547069
    - -1.6869184652716067e-6
    - -0.000020554784437064777
    - 9.50498784800231e-6
    - 8.526254680590201e-6
    - 1.3304218778288526e-7
    - -5.130383843787071e-7
    - -6.246434664637986e-7
  - - -2.9544276356141205e-6
    - 3.751612299318333e-6
    - 5.844683014131774e-6
    - -4.47481810962876e-6
    - -6.621661994569066e-7
    - 4.455629244639605e-6
    - 6.503844485299058e-7
    - -3.274526018001803e-7
    - -6.91926215845449e-7
  - - -8.569499337823645e-7
    - -7.8957494899491e-7
    - -1.6975968371727838e-6
    - 4.0684303989915955e-6
    - -6.454775551852969e-7
    - -1.971200959290098e-6
    - -2.969129752356626e-7
    - -2.0239289895235835e-7
    - 1.655854103179414e-6
  - - 2.949279775414968e-7
    - 2.1293171617997244e-7
    - 4.62376200806306e-7
    - -1.2071900841875027e-6
    - 2.0522703691366076e-7
    - 5.570424497334819e-7
    - -3.837219115046857e-8
    - 3.3896625402701086e-7
    - -1.2578538083631946e-6
  - - -1.6191367816448612e-7
    - -1.0966909230636005e-7
    - -2.3823391957658593e-7
    - 6.379525279653583e-7
    - -1.1048529461972515e-7
    - -2.9010509287503885e-7
    - 9.558942741170149e-8
    - -2.7340894774628023e-7
    - 8.388359026163896e-7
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
    - -0.000012625028810719918
    - 0.000012543556406613971
    - 0.000011614904489599667
    - 0.0002495901568282388
    - -4.112398909335772e-6
    - -0.000012769995634909403
    - -1.0468211003538529e-6
    - 0.000019680514313148813
    - -0.000020062844822201303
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
      reason: 'not significant: F = 0.65 < 2 (the cells explain no more than noise)'
    # Cell fitted with the band's other cells from every station (blended as applied),
    # shrunk by 1 - 1/F.
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.65 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 105.0
    - 135.0
    - 165.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.65 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.65 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 195.0
    - 225.0
    - 255.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.65 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.65 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 285.0
    - 315.0
    - 345.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.65 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.65 < 2 (the cells explain no more than noise)'
  # RMS of |G - G_ref| over the band's stations after each stage, g.
  stage_rms:
    # After EF+PF.
    efpf_g: 0.00003372411597033956
    # After the tumble correction.
    tumble_g: 0.000017765978304184543
    # After balance with three-point cells (null if not used).
    three_point_g: null
    # After balance with all-station cells (null if not used).
    all_stations_g: null
  # What was left out and why.
  notes:
  - balance (three_point) left out for this band
  - balance (all_stations) left out for this band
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
    - -0.000017281205848762582
    - 0.000029784489617625867
    - 9.424419069294286e-6
    - 0.00017156331948808834
    - -0.000015088004403383225
    - 2.676436241226178e-6
    - 1.6996766255898318e-6
    - 0.000019978525434675503
    - -0.000015754689961944805
  quadrants:
  - stations: 18
    balance_positions_deg:
    - 15.0
    - 45.0
    - 75.0
    three_point:
      matrix: null
      reason: 'not significant: F = 1.36 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 1.36 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 105.0
    - 135.0
    - 165.0
    three_point:
      matrix: null
      reason: 'not significant: F = 1.36 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 1.36 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 195.0
    - 225.0
    - 255.0
    three_point:
      matrix: null
      reason: 'not significant: F = 1.36 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 1.36 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 285.0
    - 315.0
    - 345.0
    three_point:
      matrix: null
      reason: 'not significant: F = 1.36 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 1.36 < 2 (the cells explain no more than noise)'
  stage_rms:
    efpf_g: 0.000030279885860617733
    tumble_g: 0.000014975194998767254
    three_point_g: null
    all_stations_g: null
  notes:
  - balance (three_point) left out for this band
  - balance (all_stations) left out for this band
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
    - -0.000013836456471572056
    - -0.00001026678360982069
    - -4.6813306364548404e-7
    - 0.00020921267836393476
    - -6.645762499810741e-6
    - 9.75934740948813e-7
    - 3.96035460747231e-7
    - 0.00001778786446914248
    - -9.148890395341482e-6
  quadrants:
  - stations: 18
    balance_positions_deg:
    - 15.0
    - 45.0
    - 75.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.64 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.64 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 105.0
    - 135.0
    - 165.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.64 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.64 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 195.0
    - 225.0
    - 255.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.64 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.64 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 285.0
    - 315.0
    - 345.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.64 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.64 < 2 (the cells explain no more than noise)'
  stage_rms:
    efpf_g: 0.000029587598512344204
    tumble_g: 0.000017905625609557864
    three_point_g: null
    all_stations_g: null
  notes:
  - balance (three_point) left out for this band
  - balance (all_stations) left out for this band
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
    - -0.000042635160158122076
    - 7.279586152432632e-6
    - 6.692927785655756e-6
    - 0.00021697739084713952
    - -0.000015888219302653813
    - -1.2787355742799226e-6
    - 2.6088723739785634e-7
    - 0.00001564872324847473
    - 0.000010120078751279133
  quadrants:
  - stations: 18
    balance_positions_deg:
    - 15.0
    - 45.0
    - 75.0
    three_point:
      matrix: null
      reason: 'not significant: F = 1.23 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 1.23 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 105.0
    - 135.0
    - 165.0
    three_point:
      matrix: null
      reason: 'not significant: F = 1.23 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 1.23 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 195.0
    - 225.0
    - 255.0
    three_point:
      matrix: null
      reason: 'not significant: F = 1.23 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 1.23 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 285.0
    - 315.0
    - 345.0
    three_point:
      matrix: null
      reason: 'not significant: F = 1.23 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 1.23 < 2 (the cells explain no more than noise)'
  stage_rms:
    efpf_g: 0.00003768038897219664
    tumble_g: 0.000018308671965137652
    three_point_g: null
    all_stations_g: null
  notes:
  - balance (three_point) left out for this band
  - balance (all_stations) left out for this band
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
    - -0.000055608038155186
    - 6.945649757797058e-7
    - -2.1759300221955884e-6
    - 0.0001827147162136722
    - -0.000011093670222908392
    - -2.2079191314924634e-6
    - -2.839432454639955e-6
    - 8.071492588213106e-6
    - 0.00006543288430374126
  quadrants:
  - stations: 18
    balance_positions_deg:
    - 15.0
    - 45.0
    - 75.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.85 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.85 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 105.0
    - 135.0
    - 165.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.85 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.85 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 195.0
    - 225.0
    - 255.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.85 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.85 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 285.0
    - 315.0
    - 345.0
    three_point:
      matrix: null
      reason: 'not significant: F = 0.85 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 0.85 < 2 (the cells explain no more than noise)'
  stage_rms:
    efpf_g: 0.00009675519078052283
    tumble_g: 0.000019627293788784567
    three_point_g: null
    all_stations_g: null
  notes:
  - balance (three_point) left out for this band
  - balance (all_stations) left out for this band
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
    - -0.00002334277832671816
    - -2.308895349541613e-6
    - -1.4522480821563716e-6
    - 0.0000908851819250156
    - -5.442769273916537e-7
    - 3.1770153533378543e-6
    - -4.347651290755045e-6
    - 2.187344058891603e-6
    - 0.00006971123083313156
  quadrants:
  - stations: 18
    balance_positions_deg:
    - 15.0
    - 45.0
    - 75.0
    three_point:
      matrix: null
      reason: 'not significant: F = 1.94 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 1.94 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 105.0
    - 135.0
    - 165.0
    three_point:
      matrix: null
      reason: 'not significant: F = 1.94 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 1.94 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 195.0
    - 225.0
    - 255.0
    three_point:
      matrix: null
      reason: 'not significant: F = 1.94 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 1.94 < 2 (the cells explain no more than noise)'
  - stations: 18
    balance_positions_deg:
    - 285.0
    - 315.0
    - 345.0
    three_point:
      matrix: null
      reason: 'not significant: F = 1.94 < 2 (the cells explain no more than noise)'
    all_stations:
      matrix: null
      reason: 'not significant: F = 1.94 < 2 (the cells explain no more than noise)'
  stage_rms:
    efpf_g: 0.00009403550571437008
    tumble_g: 0.00002414452874338538
    three_point_g: null
    all_stations_g: null
  notes:
  - balance (three_point) left out for this band
  - balance (all_stations) left out for this band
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
    - 0.00006313785058753574
    - -6.79606730653669e-6
    - -2.5984524035173576e-6
    - 3.6143400494736966e-7
    - 9.523284958613358e-6
    - -1.8280434306666366e-6
    - -3.84226888680725e-6
    - 2.6999458210188527e-6
    - -7.68311519612135e-6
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
    tumble_g: 0.0000259935128764346
    three_point_g: null
    all_stations_g: null
  notes:
  - balance (three_point) left out for this band
  - balance (all_stations) left out for this band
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
