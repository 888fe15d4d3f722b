//! A tiny real node for interop tests and latency measurements.
//!
//! Subscribes to `/radar/sensor/attacked` (Observation); for each observation publishes a
//! `Command` on `/radar/cmd/raw` whose single value is `gain` × the first observed value
//! (`gain` defaults to -1: the negated first value), and a `Perturbation` on
//! `/radar/attack/actuator` (kind `none`, zeros), both carrying the observation's header,
//! episode and step.
//!
//! ```sh
//! ROS_DOMAIN_ID=42 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
//!   cargo run -p radar-node-runtime --example echo_node -- --ros-args -p gain:=2.0 -r __node:=echo2
//! ```
//!
//! Parameters: `gain` (float, default -1.0, |gain| ≤ 1e6; settable at run time with
//! `ros2 param set`), `max_messages` (int, default 0 =
//! unlimited: exit 0 after answering that many observations), `publish_clock` (bool, default
//! false: also publish each observation's stamp on `/clock`), and the runtime's `use_sim_time`
//! (then the Perturbation is stamped with the latest `/clock` instead of the observation's
//! stamp). Exit codes: those of the runtime.

use std::process::ExitCode;
use std::time::Duration;

use radar_msgs::rosgraph_msgs::Clock;
use radar_msgs::std_msgs::Header;
use radar_msgs::{Command, Perturbation, topics};
use radar_node_runtime::params::ParamValue;
use radar_node_runtime::{NodeOptions, RuntimeError, WaitOutcome, run};

#[derive(Debug, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
struct EchoParams {
    gain: f64,
    max_messages: u64,
    publish_clock: bool,
}

impl Default for EchoParams {
    fn default() -> Self {
        Self {
            gain: -1.0,
            max_messages: 0,
            publish_clock: false,
        }
    }
}

impl radar_params::Validate for EchoParams {
    fn validate(&self) -> Result<(), radar_params::Violation> {
        radar_params::check_range("gain", self.gain, -1e6, 1e6, "")
    }
}

fn main() -> ExitCode {
    run(NodeOptions::new("echo").namespace("/radar"), |node| {
        let mut params: EchoParams = node.params()?;
        // `ros2 param set /radar/echo gain 2.0` while it runs.
        node.allow_parameter_updates(&[("gain", ParamValue::Double(params.gain))], |_, value| {
            match value {
                ParamValue::Double(g) if g.is_finite() && g.abs() <= 1e6 => Ok(()),
                other => Err(format!(
                    "gain must be a finite float with |gain| <= 1e6, not {other}"
                )),
            }
        });
        let observations = node.subscription(topics::SENSOR_ATTACKED)?;
        let commands = node.publisher(topics::CMD_RAW)?;
        let perturbations = node.publisher(topics::ATTACK_ACTUATOR)?;
        let clock = if params.publish_clock {
            Some(node.publisher(topics::CLOCK)?)
        } else {
            None
        };
        log::info!(
            "{} ready on domain {}: {} -> {} + {} (gain {})",
            node.fully_qualified_name(),
            node.domain_id(),
            observations.topic(),
            commands.topic(),
            perturbations.topic(),
            params.gain
        );
        let mut answered = 0u64;
        loop {
            match node.wait(Duration::from_millis(500))? {
                WaitOutcome::Shutdown => break,
                WaitOutcome::Timeout | WaitOutcome::Ready => {}
            }
            for (name, value) in node.take_parameter_updates() {
                if let ("gain", ParamValue::Double(g)) = (name.as_str(), value) {
                    log::info!("gain {} -> {g}", params.gain);
                    params.gain = g;
                }
            }
            while let Some(obs) = observations.take() {
                let value = params.gain * obs.values.first().copied().unwrap_or(0.0);
                let names = vec!["echo[1]".to_owned()];
                commands.publish(&Command {
                    header: obs.header.clone(),
                    episode: obs.episode,
                    step: obs.step,
                    names: names.clone(),
                    values: vec![value],
                    attacked: false,
                    fallback: false,
                })?;
                if let Some(clock) = &clock {
                    clock.publish(&Clock {
                        clock: obs.header.stamp.clone(),
                    })?;
                }
                let header = if node.use_sim_time() {
                    Header::at(node.now())
                } else {
                    obs.header
                };
                perturbations.publish(&Perturbation {
                    header,
                    episode: obs.episode,
                    step: obs.step,
                    target: Perturbation::TARGET_ACTUATOR.to_owned(),
                    kind: Perturbation::KIND_NONE.to_owned(),
                    epsilon: 0.0,
                    norm: Perturbation::NORM_BOX.to_owned(),
                    corr_len: 1,
                    names,
                    values: vec![0.0],
                })?;
                answered += 1;
                log::debug!("answered episode {} step {}", obs.episode, obs.step);
            }
            if params.max_messages > 0 && answered >= params.max_messages {
                break;
            }
        }
        log::info!(
            "stopping: answered {answered} observations, skipped {} malformed samples",
            node.malformed_count()
        );
        Ok::<(), RuntimeError>(())
    })
}
