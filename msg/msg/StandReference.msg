# What a turntable's encoders read (topic `turntable/reference`).
std_msgs/Header header
float64 inclination        # rad, as read back (whole encoder counts)
float64 toolface           # rad, [0, 2π)
bool settled               # true once the stand has arrived and its settle time has passed
