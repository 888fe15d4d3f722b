//! The `policy` node: a frozen policy (`policy.json` + `policy.safetensors`) answering each
//! attacked observation with a command, plus a real-time watchdog that sends a safe fallback
//! action when observations stop.

use std::time::{Duration, Instant};

use radar_envs::Env;
use radar_msgs::std_msgs::Float64MultiArray;
use radar_msgs::{Observation, topics};
use radar_node_runtime::{Node, RuntimeError, WaitOutcome};
use radar_params::{Validate, Violation};
use radar_policy_runtime::FrozenPolicy;
pub use radar_stages::policy::PolicyStage;

/// Exit code: the policy could not be loaded.
pub const EXIT_POLICY: u8 = 30;
/// Exit code: the downstream node did not appear within `startup_timeout_s`.
pub const EXIT_STARTUP: u8 = 31;

/// Parameters of the `policy` node.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Path of `policy.json` (required).
    pub policy: String,
    /// Benchmark (for the fallback's action-range centre and the command names); `""` = use
    /// the policy's own action bounds.
    pub env: String,
    /// Real-time mode: the watchdog is armed. Default false.
    pub realtime: bool,
    /// Watchdog: seconds without an observation before the fallback is sent. Default 0.5.
    pub watchdog_timeout_s: f64,
    /// Fallback action; empty = the centre of the action range.
    pub fallback: Vec<f64>,
    /// `radar` (radar_msgs) or `float64_multi_array` (std_msgs/Float64MultiArray in and out).
    pub io: String,
    /// Seconds to wait for the downstream node (exit 31). Default 30.
    pub startup_timeout_s: f64,
    /// Seed of a smoothed policy's noise (`radar_policy_runtime::deployment_noise`); the
    /// evaluation seed, so the graph acts as `radar eval` does. Default 0.
    pub seed: u64,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            policy: String::new(),
            env: String::new(),
            realtime: false,
            watchdog_timeout_s: 0.5,
            fallback: Vec::new(),
            io: "radar".into(),
            startup_timeout_s: 30.0,
            seed: 0,
        }
    }
}

impl Validate for Params {
    fn validate(&self) -> Result<(), Violation> {
        if self.policy.is_empty() {
            return Err(Violation {
                path: "policy".into(),
                value: "\"\"".into(),
                rule: "required: path of policy.json".into(),
            });
        }
        if !matches!(self.io.as_str(), "radar" | "float64_multi_array") {
            return Err(Violation {
                path: "io".into(),
                value: self.io.clone(),
                rule: "must be radar or float64_multi_array".into(),
            });
        }
        radar_params::check_range(
            "watchdog_timeout_s",
            self.watchdog_timeout_s,
            1e-3,
            1e6,
            "(s)",
        )?;
        radar_params::check_range(
            "startup_timeout_s",
            self.startup_timeout_s,
            1e-3,
            1e6,
            "(s)",
        )
    }
}

/// The node's body.
pub fn run_node(node: &mut Node) -> Result<(), RuntimeError> {
    let p: Params = node.params()?;
    let policy = FrozenPolicy::load(&p.policy)
        .map_err(|e| RuntimeError::fault(EXIT_POLICY, e.to_string()))?;
    let names = if p.env.is_empty() {
        (0..policy.act_dim()).map(|i| format!("a{i}")).collect()
    } else {
        radar_envs::build_env(&p.env, "")
            .map_err(|e| RuntimeError::fault(EXIT_POLICY, e.to_string()))?
            .spec()
            .action_names
            .clone()
    };
    let mut stage = PolicyStage::new(policy, p.fallback.clone(), names)
        .map_err(|e| RuntimeError::fault(EXIT_POLICY, e))?
        .with_seed(p.seed);
    let startup = Duration::from_secs_f64(p.startup_timeout_s);
    let watchdog = Duration::from_secs_f64(p.watchdog_timeout_s);
    if p.io == "float64_multi_array" {
        let obs = node.subscription_on::<Float64MultiArray>(
            topics::SENSOR_ATTACKED.name(),
            topics::SENSOR_ATTACKED.qos(),
        )?;
        let cmd =
            node.publisher_on::<Float64MultiArray>(topics::CMD_RAW.name(), topics::CMD_RAW.qos())?;
        let tick = if p.realtime {
            watchdog
        } else {
            Duration::from_millis(500)
        };
        let mut last_time = Instant::now();
        let mut tripped = false;
        while node.wait(tick)? != WaitOutcome::Shutdown {
            while let Some(o) = obs.take() {
                let (action, _) = stage.act_on_array(&o);
                cmd.publish(&Float64MultiArray::vector("action", action))?;
                last_time = Instant::now();
                if tripped {
                    log::info!("observations are back; watchdog released");
                    tripped = false;
                }
            }
            // The watchdog, as in the radar_msgs mode: a stopped input gets the fallback.
            if p.realtime && last_time.elapsed() >= watchdog {
                if !tripped {
                    log::warn!(
                        "watchdog: no observation on {} for {} s; sending the fallback action",
                        obs.topic(),
                        p.watchdog_timeout_s
                    );
                    tripped = true;
                }
                cmd.publish(&Float64MultiArray::vector(
                    "action",
                    stage.fallback().to_vec(),
                ))?;
            }
        }
        return Ok(());
    }
    let obs = node.subscription(topics::SENSOR_ATTACKED)?;
    let cmd = node.publisher(topics::CMD_RAW)?;
    if !cmd.wait_for_subscriptions(1, startup) {
        return Err(RuntimeError::fault(
            EXIT_STARTUP,
            format!(
                "no subscriber on {} after {} s",
                cmd.topic(),
                p.startup_timeout_s
            ),
        ));
    }
    let mut last_obs: Option<Observation> = None;
    let mut last_time = Instant::now();
    let mut tripped = false;
    loop {
        let timeout = if p.realtime {
            watchdog
        } else {
            Duration::from_millis(500)
        };
        if node.wait(timeout)? == WaitOutcome::Shutdown {
            return Ok(());
        }
        while let Some(o) = obs.take() {
            cmd.publish(&stage.on_observation(&o))?;
            last_obs = Some(o);
            last_time = Instant::now();
            if tripped {
                log::info!("observations are back; watchdog released");
                tripped = false;
            }
        }
        if p.realtime && last_time.elapsed() >= watchdog {
            if !tripped {
                log::warn!(
                    "watchdog: no observation on {} for {} s; sending the fallback action",
                    obs.topic(),
                    p.watchdog_timeout_s
                );
                tripped = true;
            }
            cmd.publish(&stage.fallback_command(last_obs.as_ref()))?;
            last_time = Instant::now();
        }
    }
}
