//! RADAR's shared ROS 2 node runtime: the one crate that talks DDS.
//!
//! Every RADAR node binary is built on it. It gives a node, on top of ros2-client 0.12 and
//! RustDDS:
//!
//! * **`--ros-args`** as rcl parses them ([`args`]): `-r`/`--remap` (topic remaps, `__ns:=`,
//!   `__node:=`, `node:` prefixes), `-p`/`--param` (YAML-typed, dotted names),
//!   `--params-file` (the `<node>:`/`/**:` → `ros__parameters` layout, wildcards,
//!   node-specific values winning, see [`params`]), `--log-level`, `--` and several sections.
//!   Everything is validated at startup; errors name the argument and never panic.
//! * **Environment** ([`env`](mod@env)): `ROS_DOMAIN_ID` (0–232) and `ROS_AUTOMATIC_DISCOVERY_RANGE`;
//!   `LOCALHOST` builds a loopback-only participant (RustDDS `with_only_networks(127.0.0.1)`:
//!   no multicast socket, only 127.0.0.1 announced, unicast SPDP to 127.0.0.1).
//! * **DDS Security** as rcl configures it: `ROS_SECURITY_ENABLE=true` secures the participant
//!   with the enclave of `--ros-args --enclave NAME` in `ROS_SECURITY_KEYSTORE` (RustDDS's
//!   builtin plugins); `ROS_SECURITY_STRATEGY=Enforce` makes a missing file an error naming it
//!   (exit 2), `Permissive` runs unsecured with a warning ([`radar_security::env`]).
//! * **Typed topics**: [`Node::publisher`]/[`Node::subscription`] take a
//!   `radar_msgs::topics::Topic<M>`; the QoS conversion lives in one place ([`qos`]) and is
//!   always explicit. Samples are exactly `M::to_cdr()` (DDS topic `rt/x/y`, type
//!   `pkg::msg::dds_::T_`, CDR_LE + XCDR1); received ones are decoded, and malformed ones are
//!   logged with their topic, counted and skipped.
//! * **Time**: `use_sim_time` follows `/clock` as `rosgraph_msgs/msg/Clock` ([`Node::now`]);
//!   publish it with `node.publisher(topics::CLOCK)`.
//! * **Logging** ([`logging`]): the `log` facade to stderr (rcutils format) and `/rosout`.
//! * **Shutdown** ([`shutdown`]): SIGINT/SIGTERM/SIGHUP set a flag and wake waits; the node
//!   returns and exits 0. Exit codes: [`error::exit_code`].
//! * **Discovery info**: `ros_discovery_info` is published (ros2-client), so `ros2 node list`
//!   sees the node; matched endpoints are counted ([`Publisher::subscription_count`],
//!   [`Publisher::wait_for_subscriptions`]) and QoS incompatibilities logged with the topic.
//! * **Parameter services** as rclcpp serves them (`ros2 param list/get/describe/set`, with
//!   rmw_cyclonedds's request header) and `/parameter_events`: the node's whole parameter
//!   struct is declared read-only, and the keys a node allows ([`Node::allow_parameter_updates`])
//!   can be set at run time, each request checked by the node.
//!
//! ```no_run
//! use std::time::Duration;
//! use radar_msgs::{Command, topics};
//! use radar_node_runtime::{NodeOptions, WaitOutcome, run};
//!
//! fn main() -> std::process::ExitCode {
//!     run(NodeOptions::new("echo").namespace("/radar"), |node| {
//!         let observations = node.subscription(topics::SENSOR_ATTACKED)?;
//!         let commands = node.publisher(topics::CMD_RAW)?;
//!         while node.wait(Duration::from_millis(500))? != WaitOutcome::Shutdown {
//!             while let Some(obs) = observations.take() {
//!                 let value = -obs.values.first().copied().unwrap_or(0.0);
//!                 commands.publish(&Command { values: vec![value], ..Command::default() })?;
//!             }
//!         }
//!         Ok(())
//!     })
//! }
//! ```
//!
//! Keys: arguments in [`args`], parameters files in [`params`], environment in [`env`](mod@env), exit
//! codes in [`error`]. Run every test and demo with `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`
//! and its own `ROS_DOMAIN_ID`.
#![warn(missing_docs)]

pub mod args;
pub mod env;
pub mod error;
mod graph;
pub mod logging;
pub mod names;
mod node;
mod param_server;
pub mod params;
pub mod qos;
pub mod shutdown;

pub use args::{RosArgs, Severity};
pub use env::{DdsEnv, DiscoveryRange};
pub use error::{RuntimeError, exit_code};
pub use node::{CDR_LE_HEADER, Node, NodeOptions, Publisher, Received, Subscription, WaitOutcome};
pub use params::{NodeParams, ParamValue};

/// Builds the node from `options`, runs `body` on it and turns the outcome into the exit code:
/// 0 when `body` returns `Ok` (also after a shutdown signal), else the error's
/// [`RuntimeError::exit_code`] after logging it. Errors while building (bad arguments,
/// environment or parameters) exit 2.
pub fn run<F>(options: NodeOptions, body: F) -> std::process::ExitCode
where
    F: FnOnce(&mut Node) -> Result<(), RuntimeError>,
{
    let code = match options.build() {
        Err(e) => {
            log::error!("{e}");
            e.exit_code()
        }
        Ok(mut node) => {
            let code = match body(&mut node) {
                Ok(()) => exit_code::OK,
                Err(e) => {
                    log::error!("{e}");
                    e.exit_code()
                }
            };
            drop(node);
            code
        }
    };
    log::logger().flush();
    std::process::ExitCode::from(code)
}
