//! `ackermann_msgs`: drive commands for car-like robots (ros-drivers/ackermann_msgs), as
//! Ackermann-steered vehicle stacks and simulators take them.

use crate::message::ros_message;
use crate::std_msgs::Header;

ros_message! {
    /// `ackermann_msgs/msg/AckermannDrive`: steering angle and speed for a car-like vehicle.
    pub struct AckermannDrive in "ackermann_msgs",
        definition include_str!("../std_interfaces/ackermann_msgs/msg/AckermannDrive.msg");
    {
        /// Desired virtual steering angle at the centre of the front axle, positive left (rad).
        pub steering_angle: f32,
        /// Desired rate of change of the steering angle; 0 = as fast as possible (rad/s).
        pub steering_angle_velocity: f32,
        /// Desired forward speed; negative = reverse (m/s).
        pub speed: f32,
        /// Desired acceleration; 0 = as fast as possible (m/s²).
        pub acceleration: f32,
        /// Desired jerk; 0 = as fast as possible (m/s³).
        pub jerk: f32,
    }
}

ros_message! {
    /// `ackermann_msgs/msg/AckermannDriveStamped`: an [`AckermannDrive`] with a time stamp.
    pub struct AckermannDriveStamped in "ackermann_msgs",
        definition include_str!("../std_interfaces/ackermann_msgs/msg/AckermannDriveStamped.msg");
    {
        /// When the command was computed.
        pub header: Header,
        /// The command.
        pub drive: AckermannDrive,
    }
}
