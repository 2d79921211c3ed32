# std_msgs/msg/Header (ROS 2 common_interfaces, Apache-2.0): fields only.
builtin_interfaces/Time stamp
string frame_id
