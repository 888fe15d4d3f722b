# An Ackermann drive command with a time stamp.

std_msgs/Header header
AckermannDrive drive
