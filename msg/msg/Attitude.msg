# Corrected tilt attitude of one IMU sample (tiltcal_correct, topic `attitude`).
std_msgs/Header header     # stamp and frame_id of the input sample
float64 inclination        # rad
float64 toolface           # rad, [0, 2π)
float64 gravity            # |corrected acceleration|, m/s²
float64 inclination_sigma  # rad, 1σ estimate
float64 toolface_sigma     # rad, 1σ estimate
uint8 band                 # inclination band used
uint8 quadrant             # tool-face quadrant used, 0..3
uint8 stage                # 0 raw, 1 EF+PF, 2 tumble, 3 balance
uint8 status               # 0 ok, 1 near vertical (tool face unreliable), 2 gravity out of range
string calibration_id
