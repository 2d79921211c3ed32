# A recognized touch command: haptic-proto's CommandEvent (the JSON on
# haptic/v1/robot/<id>/command), published on <ns>/command.
# Absent numbers are NaN, absent names empty.

std_msgs/Header header        # stamp: the sample decided on; frame_id: the armor frame
uint64 seq                    # the JSON message's sequence number (per robot, from 1)

string command                # emergency_stop, follow_left, follow_right, follow_up, follow_down,
                              # move_left, move_right, go_forward, go_backward, gesture
string gesture                # for gesture: the taught gesture's name
string cause                  # for emergency_stop: force, force_rate or sensor_fault
float64 force_norm_n          # |F| when decided (smoothed), N
float64 force_rate_n_per_s    # d|F|/dt when decided, N/s
geometry_msgs/Vector3 direction   # following: the unit direction of motion (zero otherwise)
float64 speed_mps             # following: the speed at the start, m/s
bool has_start
geometry_msgs/Point start     # where the touch started, m (when has_start)
float64 stroke_length_m       # strokes: the length, m
