# geometry_msgs/msg/Pose (ROS 2 common_interfaces, Apache-2.0): fields only.
Point position
Quaternion orientation
