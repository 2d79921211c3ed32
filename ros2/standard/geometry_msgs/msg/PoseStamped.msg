# geometry_msgs/msg/PoseStamped (ROS 2 common_interfaces, Apache-2.0): fields only.
std_msgs/Header header
Pose pose
