# builtin_interfaces/msg/Time (ROS 2 rcl_interfaces, Apache-2.0): fields only.
int32 sec
uint32 nanosec
