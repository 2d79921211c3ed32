# The raw sensor readings of one sample, as a replay trace's row
# (haptic-node replay): each sensor's load in its own frame.

std_msgs/Header header        # stamp: the sample's time
bool six_axis                 # true: one six-axis sensor (fx fy fz mx my mz, N and N m);
                              # false: three-axis sensors (f1x f1y f1z f2x ..., N)
float64[] values
