# Parameters of the tiltcal_sim node (the virtual stand), for
# `--ros-args --params-file`. Read-only parameters are fixed at start.
tiltcal_sim:
  ros__parameters:
    # Seed of the simulated sensor (its errors drawn from the paper's Table 1
    # and tiltcal's load-drift model) and of the stand's positioning errors.
    # Default 1. Read-only.
    seed: 1
    # IMU sample rate, Hz. Default 100, range [1, 20000]. Read-only.
    rate_hz: 100.0
    # "real": moves in whole 0.018° encoder counts and reads them back, with a
    # 0.001° 1σ positioning error per station; "ideal": exact. Default "real".
    # Read-only.
    turntable: real
    # Slew rate of the stand, deg/s. Default 30, range [0.01, 10000].
    slew_rate_deg_s: 30.0
    # Time after arrival before move_to answers and `settled` turns true, s.
    # Default 0.5, range [0, 600].
    settle_time_s: 0.5
    # Reachable inclinations, deg; move_to outside them is refused. Defaults
    # 0 and 180. Read-only.
    min_inclination_deg: 0.0
    max_inclination_deg: 180.0
    # Attitude at start, deg. Defaults 0, 0. Read-only.
    start_inclination_deg: 0.0
    start_toolface_deg: 0.0
    # Sensor noise 1σ per axis, mg. Default 0.01 (Table 1). Read-only.
    noise_mg: 0.01
    # Half-width of the IEEE 1293 style cross-coupling coefficients, µg/g².
    # Default 20. Read-only.
    cross_coupling_ug_per_g2: 20.0
    # Output QoS: false (default) best effort (sensor data), true reliable.
    # Read-only.
    reliable: false
    # frame_id of the IMU samples. Default "imu_link".
    frame_id: imu_link
    # Where to write the simulated sensor's ground truth (YAML), for scoring
    # only; empty (default): nowhere. Read-only.
    truth_file: ""
