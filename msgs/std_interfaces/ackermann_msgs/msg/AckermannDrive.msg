# A drive command for a car-like vehicle with Ackermann (front-wheel) steering.
#
# The steering angle is the yaw of a virtual wheel at the centre of the front axle, positive
# to the left; it is not the angle of the steering wheel. Speed, acceleration and jerk are
# taken at the vehicle's centre of rotation; a negative speed drives in reverse. A rate,
# acceleration or jerk of zero asks for the change as fast as possible; a positive one is the
# absolute limit to keep to.

float32 steering_angle          # desired virtual steering angle (rad)
float32 steering_angle_velocity # desired rate of change of the steering angle (rad/s)
float32 speed                   # desired forward speed (m/s)
float32 acceleration            # desired acceleration (m/s^2)
float32 jerk                    # desired jerk (m/s^3)
