//! The output adapters: the command as `radar_msgs/Command`, as
//! `ackermann_msgs/AckermannDriveStamped` (the steering angle) or as `std_msgs/Float64MultiArray`
//! (a ros2_control forward command controller's `commands`). Every command — the policy's, a
//! refused input's fallback, the watchdog's — goes out through the one adapter chosen.

use radar_msgs::ackermann_msgs::{AckermannDrive, AckermannDriveStamped};
use radar_msgs::std_msgs::Float64MultiArray;
use radar_msgs::topics::{self, Qos};
use radar_msgs::{Command, RosMessage};
use radar_node_runtime::{Node, Publisher, RuntimeError};

/// Default topic of `output:=ackermann` (the ackermann_msgs convention).
pub const ACKERMANN_TOPIC: &str = "/ackermann_cmd";
/// Default topic of `output:=float64_multi_array`: the `commands` topic of a ros2_control
/// forward command controller named `forward_position_controller`.
pub const FORWARD_COMMAND_TOPIC: &str = "/forward_position_controller/commands";

/// What the node publishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputMode {
    /// `radar_msgs/Command`.
    Radar,
    /// `ackermann_msgs/AckermannDriveStamped`: the one action is the steering angle (rad).
    Ackermann,
    /// `std_msgs/Float64MultiArray`: the action vector.
    Array,
}

impl OutputMode {
    /// The `output` parameter's values.
    pub const NAMES: &str = "radar, ackermann or float64_multi_array";

    /// The mode of `output` (`""` = the type of `io`), and its default topic.
    pub fn resolve(output: &str, io: &str) -> Option<(Self, &'static str)> {
        match (output, io) {
            ("", "float64_multi_array") => Some((Self::Array, topics::CMD_RAW.name())),
            ("" | "radar", _) => Some((Self::Radar, topics::CMD_RAW.name())),
            ("ackermann", _) => Some((Self::Ackermann, ACKERMANN_TOPIC)),
            ("float64_multi_array", _) => Some((Self::Array, FORWARD_COMMAND_TOPIC)),
            _ => None,
        }
    }

    /// The parameter value naming this mode.
    pub fn name(self) -> &'static str {
        match self {
            Self::Radar => "radar",
            Self::Ackermann => "ackermann",
            Self::Array => "float64_multi_array",
        }
    }
}

/// The Ackermann drive command for `cmd`: its first (only) value as the steering angle, at
/// `speed`; no rate, acceleration or jerk limit (zero).
pub fn ackermann(cmd: &Command, speed: f32) -> AckermannDriveStamped {
    AckermannDriveStamped {
        header: cmd.header.clone(),
        drive: AckermannDrive {
            steering_angle: cmd.values.first().copied().unwrap_or(0.0) as f32,
            speed,
            ..AckermannDrive::default()
        },
    }
}

/// The action vector of `cmd`, laid out as a plain vector (what a forward command controller
/// takes: one value per joint, in its order).
pub fn array(cmd: &Command) -> Float64MultiArray {
    Float64MultiArray::vector("action", cmd.values.clone())
}

/// The publisher of the chosen adapter.
#[derive(Debug)]
pub enum Output {
    /// `radar_msgs/Command`.
    Radar(Publisher<Command>),
    /// `ackermann_msgs/AckermannDriveStamped`, at a fixed speed.
    Ackermann(Publisher<AckermannDriveStamped>, f32),
    /// `std_msgs/Float64MultiArray`.
    Array(Publisher<Float64MultiArray>),
}

fn open<M: RosMessage>(node: &mut Node, topic: &str) -> Result<Publisher<M>, RuntimeError> {
    node.publisher_on::<M>(topic, Qos::DEFAULT)
}

impl Output {
    /// Publishes in `mode` on `topic` (remappable); Ackermann commands carry `speed` (m/s).
    pub fn open(
        node: &mut Node,
        mode: OutputMode,
        topic: &str,
        speed: f64,
    ) -> Result<Self, RuntimeError> {
        Ok(match mode {
            OutputMode::Radar => Self::Radar(node.publisher_on(topic, topics::CMD_RAW.qos())?),
            OutputMode::Ackermann => Self::Ackermann(open(node, topic)?, speed as f32),
            OutputMode::Array => Self::Array(open(node, topic)?),
        })
    }

    /// Publishes `cmd` in the adapter's type.
    pub fn publish(&self, cmd: &Command) -> Result<(), RuntimeError> {
        match self {
            Self::Radar(p) => p.publish(cmd),
            Self::Ackermann(p, speed) => p.publish(&ackermann(cmd, *speed)),
            Self::Array(p) => p.publish(&array(cmd)),
        }
    }

    /// The resolved topic.
    pub fn topic(&self) -> &str {
        match self {
            Self::Radar(p) => p.topic(),
            Self::Ackermann(p, _) => p.topic(),
            Self::Array(p) => p.topic(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use radar_msgs::builtin_interfaces::Time;
    use radar_msgs::std_msgs::Header;

    #[test]
    fn modes_and_their_default_topics() {
        let r = OutputMode::resolve;
        assert_eq!(r("", "radar"), Some((OutputMode::Radar, "/radar/cmd/raw")));
        // `io:=float64_multi_array` alone keeps its historical output on /radar/cmd/raw.
        assert_eq!(
            r("", "float64_multi_array"),
            Some((OutputMode::Array, "/radar/cmd/raw"))
        );
        assert_eq!(
            r("float64_multi_array", "radar"),
            Some((OutputMode::Array, FORWARD_COMMAND_TOPIC))
        );
        assert_eq!(
            r("ackermann", "float64_multi_array"),
            Some((OutputMode::Ackermann, ACKERMANN_TOPIC))
        );
        assert_eq!(r("twist", "radar"), None);
    }

    #[test]
    fn adapters_carry_the_action_and_the_stamp() {
        let cmd = Command {
            header: Header::at(Time { sec: 5, nanosec: 7 }),
            values: vec![-0.125],
            fallback: true,
            ..Command::default()
        };
        let a = ackermann(&cmd, 8.5);
        assert_eq!(a.header.stamp, Time { sec: 5, nanosec: 7 });
        assert_eq!((a.drive.steering_angle, a.drive.speed), (-0.125, 8.5));
        assert_eq!(a.drive.steering_angle_velocity, 0.0);
        let f = array(&cmd);
        assert_eq!(f.data, vec![-0.125]);
        assert_eq!(f.layout.dim[0].size, 1);
    }
}
