# std_msgs/msg/Bool (ROS 2 common_interfaces, Apache-2.0).
bool data
