# Parameters of the tiltcal_tumble node, for `--ros-args --params-file`.
# Read-only parameters are fixed at start; the others can be set while running.
tiltcal_tumble:
  ros__parameters:
    # Directory of the session journals session-0001.csv, session-0002.csv, ...
    # The newest session is resumed at start; ~/clear starts the next one and
    # keeps the old. Default "tiltcal_sessions". Read-only.
    journal_dir: tiltcal_sessions
    # Where a successful refit writes the calibration (atomically), and which
    # file the new calibration is compared against. Default "calibration.yaml".
    calibration_file: calibration.yaml
    # Where the replaced calibration is kept, as <id>.yaml. Empty (default):
    # history/ beside calibration_file.
    history_dir: ""
    # Defaults for a station request that gives 0: the paper's procedure is
    # settle, then 8 s of data averaged per second into 8 samples.
    # Settle time before collecting, s. Default 2.0, range [0, 3600].
    settle_time_s: 2.0
    # Data time per station, s. Default 8.0, range [0.001, 3600].
    duration_s: 8.0
    # Averaged samples kept per station. Default 8, range [1, 10000].
    sample_count: 8
    # Largest 1σ spread of the raw samples on any axis for the tool to count
    # as static, m/s². Default 0.05, range [1e-9, 100].
    static_spread_mps2: 0.05
    # A station fails when no sample arrives for this long, s. Default 1.0,
    # range [0.01, 600].
    no_data_timeout_s: 1.0
    # Also record each station's raw imu/data_raw and turntable/reference
    # messages into a rosbag2 bag beside the session journal
    # (journal_dir/session-NNNN_bag, one MCAP file per station, synced before
    # the reply), to replay or refit a session offline. Default false.
    # Read-only.
    record_bag: false
    # Refit gate: largest tumble residual RMS any band may keep, g. Default
    # 0.0002, range [1e-9, 1].
    max_residual_g: 0.0002
    # Refit gate: how much worse than the active calibration the new one may
    # be at the session's balance positions, as a fraction. Default 0.05,
    # range [-1, 10].
    improvement_margin: 0.05
    # The stand's positioning accuracy a refit weights every station by, 1σ
    # degrees [inclination, tool face], each 0 to 1; two more values
    # [.., offset, wobble] declare errors stations share (a tilt offset per
    # commanded inclination, each component of a tool-face axis wobble),
    # which a refit then fits and takes out of the references, the live
    # inclination sigmas carrying what is left of them. Default []: not set
    # (0.001; `tiltcal sequence` sets it from a plan's stand_accuracy_deg).
    stand_accuracy_deg: []
    # Whether a refit fits the tool-face harmonics across inclination (2T,
    # 3T). false for a stand whose tool-face axis wobbles and
    # stand_accuracy_deg does not declare it: near vertical the wobble looks
    # like a sensor's 2T, and the harmonics would take the stand's error
    # into the calibration. Default true.
    toolface_harmonics: true
    # Serial number of the tool, written into the calibration. Default "".
    tool_serial: ""
    # A refit still fitting after this long is cancelled (it can no longer
    # write) and refused, s. Default 60, range [0.1, 3600].
    refit_timeout_s: 60.0
    # Private key file (PKCS#8 PEM, from `tiltcal keygen`) with which a refit
    # signs the calibration it installs. Default "": unsigned.
    signing_key_file: ""
    # Public key files (PEM). When any is given, the active calibration (the
    # one a refit must not be worse than) must be signed by one of them, or
    # the refit is refused. Default [] (any). Read-only.
    trusted_keys: []
    # Input QoS: false (default) is best effort (sensor data). Read-only.
    input_reliable: false
    # Input history depth, samples. Default 50, range [1, 100000]. Read-only.
    input_depth: 50
