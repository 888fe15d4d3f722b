# rcl_interfaces/msg/Parameter as ROS 2 (Jazzy) defines it.

string name
ParameterValue value
