//! The `policy` node: a frozen policy (`policy.json` + `policy.safetensors`) answering each
//! attacked observation with a command, plus a real-time watchdog that sends a safe fallback
//! action when observations stop. The command goes out through one output adapter
//! ([`output`]: radar_msgs, Ackermann drive or a forward command controller's array) and the
//! node's health on `/diagnostics` ([`health`]).

pub mod health;
pub mod output;

use std::time::{Duration, Instant};

use radar_envs::Env;
use radar_msgs::std_msgs::{Float64MultiArray, Header};
use radar_msgs::topics::{self, TopicName};
use radar_msgs::{Command, Observation};
use radar_node_runtime::params::{ParamValue, ParamsError};
use radar_node_runtime::{Node, RuntimeError, Subscription, WaitOutcome};
use radar_params::{ParamError, Validate, Violation};
use radar_policy_runtime::FrozenPolicy;
use radar_stages::diagnostics::{Updater, UpdaterParams};
pub use radar_stages::policy::PolicyStage;
use radar_stages::policy::check_fallback;

use health::Health;
use output::{Output, OutputMode};

/// History depth of an outside sensor input (REP 2003's sensor-data profile keeps 5).
pub const SENSOR_DATA_DEPTH: u32 = 5;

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
    /// Input: `radar` (radar_msgs/Observation) or `float64_multi_array`
    /// (std_msgs/Float64MultiArray); with `output` unset, also the output's type.
    pub io: String,
    /// Output adapter: `radar` (radar_msgs/Command), `ackermann`
    /// (ackermann_msgs/AckermannDriveStamped, lane keeping only) or `float64_multi_array`;
    /// `""` = the type of `io`, on `/radar/cmd/raw`.
    pub output: String,
    /// The output's topic; `""` = the adapter's default (see [`output`]). Remappable.
    pub output_topic: String,
    /// Speed sent with every Ackermann steering angle (m/s). Default 0.
    pub ackermann_speed: f64,
    /// `/diagnostics` reporting (`diagnostic_updater.period`, s).
    pub diagnostic_updater: UpdaterParams,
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
            output: String::new(),
            output_topic: String::new(),
            ackermann_speed: 0.0,
            diagnostic_updater: UpdaterParams::default(),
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
        if OutputMode::resolve(&self.output, &self.io).is_none() {
            return Err(Violation {
                path: "output".into(),
                value: self.output.clone(),
                rule: format!("must be {} (or unset: the type of io)", OutputMode::NAMES),
            });
        }
        if self.output == "ackermann" && !self.env.is_empty() && self.env != LANE_KEEPING {
            return Err(ackermann_misfit(&format!("env is {}", self.env)));
        }
        if !self.output_topic.is_empty()
            && let Err(e) = TopicName::new(self.output_topic.as_str())
        {
            return Err(Violation {
                path: "output_topic".into(),
                value: self.output_topic.clone(),
                rule: format!("must be a topic name ({e})"),
            });
        }
        radar_params::check_range("ackermann_speed", self.ackermann_speed, -1e3, 1e3, "(m/s)")?;
        self.diagnostic_updater.validate()?;
        check_watchdog(self.watchdog_timeout_s)?;
        radar_params::check_range(
            "startup_timeout_s",
            self.startup_timeout_s,
            1e-3,
            1e6,
            "(s)",
        )
    }
}

/// The one benchmark whose action is a steering angle.
const LANE_KEEPING: &str = "lane_keeping";

fn ackermann_misfit(why: &str) -> Violation {
    Violation {
        path: "output".into(),
        value: "ackermann".into(),
        rule: format!(
            "ackermann steers: it needs a lane_keeping policy with one action (the steering \
             angle, rad), but {why}"
        ),
    }
}

/// Refuses `output:=ackermann` for a policy that does not steer, as a parameter error.
fn check_adapter(node: &Node, mode: OutputMode, policy: &FrozenPolicy) -> Result<(), RuntimeError> {
    let meta = policy.meta();
    if mode != OutputMode::Ackermann || (meta.env == LANE_KEEPING && meta.act_dim == 1) {
        return Ok(());
    }
    let v = ackermann_misfit(&format!(
        "the policy is for {} with {} action(s)",
        meta.env, meta.act_dim
    ));
    let fqn = node.fully_qualified_name();
    Err(RuntimeError::Params(ParamsError::Invalid {
        error: ParamError::Invalid {
            source_name: format!("parameters of {fqn}"),
            path: format!("{fqn}.ros__parameters.{}", v.path),
            value: v.value,
            rule: v.rule,
        },
        origin: node
            .parameters()
            .values()
            .get("output")
            .map(|p| p.origin.clone()),
    }))
}

/// The node's input.
enum Input {
    Radar(Subscription<Observation>),
    Array(Subscription<Float64MultiArray>),
}

impl Input {
    fn topic(&self) -> &str {
        match self {
            Self::Radar(s) => s.topic(),
            Self::Array(s) => s.topic(),
        }
    }
}

/// The watchdog's timeout rule, at start-up and for a run-time update.
fn check_watchdog(timeout_s: f64) -> Result<(), Violation> {
    radar_params::check_range("watchdog_timeout_s", timeout_s, 1e-3, 1e6, "(s)")
}

/// The node's body.
pub fn run_node(node: &mut Node) -> Result<(), RuntimeError> {
    let p: Params = node.params()?;
    let policy = FrozenPolicy::load(&p.policy)
        .map_err(|e| RuntimeError::fault(EXIT_POLICY, e.to_string()))?;
    let (mode, default_topic) = OutputMode::resolve(&p.output, &p.io)
        .ok_or_else(|| RuntimeError::other("internal bug: output was validated"))?;
    check_adapter(node, mode, &policy)?;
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
    let input = if p.io == "float64_multi_array" {
        // An outside sensor: REP 2003's sensor-data profile (best effort matches reliable
        // publishers too); `qos_overrides` can change it.
        Input::Array(node.subscription_on(
            topics::SENSOR_ATTACKED.name(),
            topics::Qos::best_effort(SENSOR_DATA_DEPTH),
        )?)
    } else {
        Input::Radar(node.subscription(topics::SENSOR_ATTACKED)?)
    };
    let topic = if p.output_topic.is_empty() {
        default_topic
    } else {
        p.output_topic.as_str()
    };
    let out = Output::open(node, mode, topic, p.ackermann_speed)?;
    let diagnostics = node.publisher(topics::DIAGNOSTICS)?;
    // The graph's own pairing waits for the actuator attack, so that no command is lost.
    let startup = Duration::from_secs_f64(p.startup_timeout_s);
    if matches!(input, Input::Radar(_))
        && mode == OutputMode::Radar
        && let Output::Radar(cmd) = &out
        && !cmd.wait_for_subscriptions(1, startup)
    {
        return Err(RuntimeError::fault(
            EXIT_STARTUP,
            format!(
                "no subscriber on {} after {} s",
                cmd.topic(),
                p.startup_timeout_s
            ),
        ));
    }
    // `ros2 param set` may change these two while the node runs, each checked as at start-up.
    {
        let policy = stage.policy().clone();
        node.allow_parameter_updates(
            &[
                (
                    "fallback",
                    ParamValue::DoubleArray(stage.fallback().to_vec()),
                ),
                (
                    "watchdog_timeout_s",
                    ParamValue::Double(p.watchdog_timeout_s),
                ),
            ],
            move |name, value| match (name, value) {
                ("fallback", ParamValue::DoubleArray(f)) => check_fallback(&policy, f),
                ("watchdog_timeout_s", ParamValue::Double(t)) => {
                    check_watchdog(*t).map_err(|v| format!("{} = {}: {}", v.path, v.value, v.rule))
                }
                _ => Err(format!("{name} cannot change at run time")),
            },
        );
    }
    let mut watchdog_s = p.watchdog_timeout_s;
    let mut watchdog = Duration::from_secs_f64(watchdog_s);
    let mut tick = if p.realtime {
        watchdog
    } else {
        Duration::from_millis(500)
    };
    let mut health = Health::new(
        input.topic(),
        format!("{} on {}", mode.name(), out.topic()),
        p.realtime.then_some(watchdog),
    );
    let mut updater = Updater::new(
        &node.fully_qualified_name(),
        p.diagnostic_updater.period(),
        Instant::now(),
    );
    let mut last_obs: Option<Observation> = None;
    let mut last_time = Instant::now();
    let mut tripped = false;
    loop {
        let now = Instant::now();
        if updater.due(&health.levels(stage.failures()), now) {
            let statuses = health.statuses(stage.failures(), stage.last_failure(), now);
            diagnostics.publish(&updater.report(statuses, node.now(), now))?;
            health.reported(stage.failures());
        }
        let wait = tick
            .min(updater.until_next(now))
            .max(Duration::from_millis(1));
        if node.wait(wait)? == WaitOutcome::Shutdown {
            return Ok(());
        }
        for (name, value) in node.take_parameter_updates() {
            match (name.as_str(), value) {
                ("fallback", ParamValue::DoubleArray(f)) => {
                    log::info!(
                        "fallback {:?} -> {f:?} (parameter update)",
                        stage.fallback()
                    );
                    stage
                        .set_fallback(f)
                        .map_err(|e| RuntimeError::other(format!("internal bug: {e}")))?;
                }
                ("watchdog_timeout_s", ParamValue::Double(t)) => {
                    log::info!("watchdog_timeout_s {watchdog_s} -> {t} (parameter update)");
                    watchdog_s = t;
                    watchdog = Duration::from_secs_f64(t);
                    if p.realtime {
                        tick = watchdog;
                        health.set_watchdog(watchdog);
                    }
                }
                _ => {}
            }
        }
        loop {
            let cmd: Command = match &input {
                Input::Radar(sub) => match sub.take() {
                    Some(o) => {
                        let c = stage.on_observation(&o);
                        last_obs = Some(o);
                        c
                    }
                    None => break,
                },
                Input::Array(sub) => match sub.take() {
                    Some(a) => stage.on_array(&a, Header::at(node.now())),
                    None => break,
                },
            };
            out.publish(&cmd)?;
            last_time = Instant::now();
            health.on_input(last_time);
            if tripped {
                log::info!("observations are back; watchdog released");
                tripped = false;
            }
        }
        if p.realtime && last_time.elapsed() >= watchdog {
            if !tripped {
                log::warn!(
                    "watchdog: no observation on {} for {} s; sending the fallback action",
                    input.topic(),
                    watchdog_s
                );
            }
            health.on_watchdog(!tripped);
            tripped = true;
            let mut cmd = stage.fallback_command(last_obs.as_ref());
            if last_obs.is_none() {
                cmd.header = Header::at(node.now());
            }
            out.publish(&cmd)?;
            last_time = Instant::now();
        }
    }
}
