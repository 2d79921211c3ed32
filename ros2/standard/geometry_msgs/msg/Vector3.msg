# geometry_msgs/msg/Vector3 (ROS 2 common_interfaces, Apache-2.0): fields only.
float64 x
float64 y
float64 z
