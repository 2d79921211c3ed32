# geometry_msgs/msg/Twist (ROS 2 common_interfaces, Apache-2.0): fields only.
Vector3 linear
Vector3 angular
