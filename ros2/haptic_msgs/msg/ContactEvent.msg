# Where and how hard the shell is touched: haptic-proto's ContactEvent (the
# JSON on haptic/v1/robot/<id>/contact), published on <ns>/contact_event.

std_msgs/Header header        # stamp: the sample; frame_id: the armor frame
uint64 seq

string phase                  # start, update or end
bool located                  # false until the touch could be located
geometry_msgs/Point position  # the contact point, m (when located)
geometry_msgs/Vector3 sigma   # 1-sigma of each coordinate of the point, m (when located)
geometry_msgs/Vector3 force   # the external force, N
float64 force_norm_n          # |F|, N
string face                   # the surface touched (empty when unknown)
string[] flags                # off_shell, weak, multi_contact, untouchable
float64 follow_speed_mps      # while following: the speed commanded, m/s (NaN otherwise)
