# Parameters of the tiltcal_correct node, for `--ros-args --params-file`.
# Section `tiltcal_correct` matches the node's default name; `/**` would match
# any node. Read-only parameters are fixed at start; the others can be set
# while running (`ros2 param set /tiltcal_correct NAME VALUE`).
tiltcal_correct:
  ros__parameters:
    # Path of the calibration YAML written by `tiltcal fit` or tiltcal_tumble.
    # Required; the node refuses to start without a valid file. Setting it
    # while running loads and validates the new file first.
    calibration_file: params/example_calibration.yaml
    # frame_id written into `attitude` and `imu/data_corrected`; empty (the
    # default) keeps the input sample's frame_id.
    frame_id: ""
    # Relative deviation of |corrected g| from gravity_mps2 above which a
    # sample is published with status 2 (shock, vibration). Default 0.05,
    # range [0.0001, 1].
    gravity_tolerance: 0.05
    # Local gravity in m/s² that |corrected g| is checked against (the
    # site's, as `tiltcal check --gravity-mps2`). Default 9.80665 (standard
    # gravity), range [9.7, 9.9].
    gravity_mps2: 9.80665
    # Inclination in degrees below which tool face is flagged unreliable
    # (status 1). Default 0.5, range [0, 20].
    near_vertical_deg: 0.5
    # Input QoS: false (default) is the sensor-data profile, best effort;
    # true is reliable, so a reliable publisher loses nothing. Read-only.
    input_reliable: false
    # Input history depth, samples. Default 5, range [1, 100000]. Read-only.
    input_depth: 5
    # Output QoS of `attitude` and `imu/data_corrected`: reliable (default)
    # or best effort. Read-only.
    output_reliable: true
    # Output history depth. Default 10, range [1, 100000]. Read-only.
    output_depth: 10
    # Public key files (PEM, from `tiltcal keygen`). When any is given, a
    # calibration loads only if signed by one of them (at start, on reload,
    # on a calibration_file change); an unsigned file or one signed by
    # another key is refused, naming the key. Default [] (any). Read-only.
    trusted_keys: []
