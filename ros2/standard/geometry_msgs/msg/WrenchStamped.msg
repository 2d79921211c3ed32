# geometry_msgs/msg/WrenchStamped (ROS 2 common_interfaces, Apache-2.0): fields only.
std_msgs/Header header
Wrench wrench
