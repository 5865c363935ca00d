# Station plan of the paper's experiment (Zhang et al., sec. 3), for
# `tiltcal simulate --plan`, `tiltcal sequence --plan` and `tiltcal demo`.
#
# A station is one stand position (inclination, tool face) held while
# `samples_per_station` samples are taken. Each sweep visits every
# combination of its inclinations and tool faces. Angles are in degrees as
# the stand's encoders read them; a list `[a, b]` or an inclusive range
# `{from, to, step}`. Unknown keys are refused.

# Samples per station (count, >= 1). The paper takes 8.
samples_per_station: 8

# The fit set: what the calibration may see.
fit:
  # EF+PF reference rotation about the tool x axis: tool face 90/270 keeps
  # gravity in the tool's y-z plane while inclination sweeps 0..180.
  - name: rotation about x
    inclinations_deg: {from: 0, to: 180, step: 10}
    toolfaces_deg: [90, 270]
  # Rotation about the tool y axis: tool face 0/180.
  - name: rotation about y
    inclinations_deg: {from: 0, to: 180, step: 10}
    toolfaces_deg: [0, 180]
  # Rotation about the tool z axis, horizontal tool.
  - name: rotation about z
    inclinations_deg: [90]
    toolfaces_deg: {from: 0, to: 350, step: 10}
  # The tumbles: the paper's test inclinations (whole counts of the 0.018°
  # encoder), tool face every 5°; 15°, 45°, 75°, ... are the balance points.
  - name: tumbles
    inclinations_deg: [1.800, 3.006, 4.806, 10.008, 30.006, 59.994]
    toolfaces_deg: {from: 0, to: 355, step: 5}

# The held-out test set: scored against truth, never fitted. The test
# inclinations and inclinations between them, tool faces off the 5° grid.
test:
  - name: at the test inclinations
    inclinations_deg: [1.800, 3.006, 4.806, 10.008, 30.006, 59.994]
    toolfaces_deg: {from: 2.5, to: 357.5, step: 10}
  - name: between the test inclinations
    inclinations_deg: [2.394, 3.906, 7.002, 19.998, 45.000]
    toolfaces_deg: {from: 7.5, to: 357.5, step: 10}
