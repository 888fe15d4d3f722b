# The statuses of one or more components, as a node publishes them on /diagnostics.

std_msgs/Header header    # when the statuses were taken
DiagnosticStatus[] status # one entry per component reported on
