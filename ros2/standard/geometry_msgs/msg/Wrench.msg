# geometry_msgs/msg/Wrench (ROS 2 common_interfaces, Apache-2.0): fields only.
Vector3 force
Vector3 torque
