//! RADAR's ROS 2 messages in Rust: the `radar_msgs` types, CDR, schemas and the topic graph.
//!
//! The message definitions live in `msgs/radar_msgs/msg/*.msg`, a ROS 2 interface package
//! that colcon builds; they are the source of truth. This crate mirrors them field for
//! field (a test parses every `.msg` file and fails on any difference) and adds what the
//! Rust nodes and tools need without a ROS installation:
//!
//! * [`msg`]: `Observation`, `Command`, `Perturbation`, `PlantState`, `SafetyStatus`,
//!   `EpisodeSummary`, `TrainingStats`; plus the standard types they use,
//!   [`builtin_interfaces::Time`], [`std_msgs::Header`], [`rosgraph_msgs::Clock`] and
//!   [`std_msgs::Float64MultiArray`]; and the standard types of the nodes' adapters to other
//!   stacks, [`diagnostic_msgs::DiagnosticArray`] (on `/diagnostics`) and
//!   [`ackermann_msgs::AckermannDriveStamped`]. All are serde types and implement
//!   [`RosMessage`].
//! * [`cdr`]: the plain XCDR1 encoding ROS 2 uses on the wire and in bags, byte-exact with
//!   Fast-CDR and rosbags (checked against golden files rosbags made). Decoding never panics.
//! * [`schema`]: the `ros2msg` schema text MCAP and rosbag2 store for each type.
//! * [`topics`]: every topic's name, type and QoS; nothing else names a topic.
//! * [`registry`]: every known type by name, with [`decode_to_json`] for inspection tools.
//! * [`msgdef`]: a `.msg` parser.
//!
//! ```no_run
//! use radar_msgs::{Observation, RosMessage, decode_to_json, topics};
//!
//! let obs = Observation {
//!     env: "lane_keeping".into(),
//!     names: vec!["lateral_offset[m]".into()],
//!     values: vec![0.12],
//!     ..Observation::default()
//! };
//! let bytes = obs.to_cdr(); // 00 01 00 00, then the payload
//! assert_eq!(Observation::from_cdr(&bytes)?, obs);
//!
//! let topic = topics::SENSOR_RAW; // "/radar/sensor/raw", Observation, reliable keep-last 10
//! let json = decode_to_json(topic.type_name(), &bytes)?;
//! println!("{json}");
//! let schema = Observation::schema_text(); // for an MCAP `ros2msg` schema record
//! # let _ = schema;
//! # Ok::<(), radar_msgs::MsgError>(())
//! ```
#![warn(missing_docs)]

pub mod ackermann_msgs;
pub mod builtin_interfaces;
pub mod cdr;
pub mod diagnostic_msgs;
mod error;
pub mod message;
pub mod msg;
pub mod msgdef;
pub mod registry;
pub mod rosgraph_msgs;
pub mod schema;
pub mod std_msgs;
pub mod topics;

#[cfg(test)]
mod proptests;

pub use error::MsgError;
pub use message::{Byte, ConstantDesc, FieldDesc, RosMessage, RosType};
pub use msg::{
    Command, EpisodeSummary, JudgedStep, Observation, Perturbation, PlantState, SafetyStatus,
    TrainingStats,
};
pub use registry::{TypeInfo, TypeVisitor, decode_to_json, json_to_cdr, type_info, visit};
