# rcl_interfaces/msg/ParameterEvent as ROS 2 (Jazzy) defines it: what /parameter_events
# carries when a node's parameters are declared, changed or undeclared.

builtin_interfaces/Time stamp
# Fully qualified name of the node whose parameters changed.
string node
Parameter[] new_parameters
Parameter[] changed_parameters
Parameter[] deleted_parameters
