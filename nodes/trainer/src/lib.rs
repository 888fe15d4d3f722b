//! The `trainer` node: one training run in-process (the method's PPO-Lagrangian learner and,
//! for the adversarial methods, its learned adversary), publishing `radar_msgs/TrainingStats`
//! on `/radar/training/stats` after every update, so `ros2 topic echo /radar/training/stats`
//! follows a run, and recording its episodes to MCAP through the graph's own stages (sim,
//! attack, policy, safety monitor: [`record`]).
//!
//! The run itself (run directory, checkpoints, resume, `training.csv`, export) is [`run`];
//! `radar train` is a thin command-line front over the same library, so the same options give
//! the same outputs, byte for byte, either way.

pub mod record;
pub mod run;

use std::path::PathBuf;
use std::time::Duration;

use radar_envs::{EnvKind, EnvParams};
use radar_learn::config::Method;
use radar_msgs::topics;
use radar_node_runtime::{Node, RuntimeError};
use radar_params::{Validate, Violation};

pub use run::{
    COMMIT, Outcome, Progress, RunOptions, TRAINING_CSV_HEADER, TrainSummary, load_config,
    parse_overrides, peak_rss_bytes, train,
};

/// How long the node stays after training while readers of its statistics are matched.
pub const LINGER: Duration = Duration::from_secs(1);

/// Exit code: bad method, benchmark or configuration.
pub const EXIT_CONFIG: u8 = 50;
/// Exit code: training or writing the run's outputs failed.
pub const EXIT_TRAIN: u8 = 51;
/// Exit code: the `stats_subscribers` readers did not appear within `startup_timeout_s`.
pub const EXIT_STARTUP: u8 = 52;

/// Writes `bytes` to `path` atomically (temporary file and rename).
pub(crate) fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> anyhow::Result<()> {
    radar_policy_runtime::write_atomic(path, bytes)?;
    Ok(())
}

/// Parameters of the `trainer` node (the options of `radar train`).
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Benchmark: lane_keeping or voltage_control.
    pub env: String,
    /// Method: ppo, ppo_lag, pgd_at, rarl, rsrl, radar, radar_step, cpo, sa_ppo or rs_rl.
    pub method: String,
    /// Environment steps; 0 = the configuration's total_steps.
    pub steps: u64,
    /// Seed of everything random in the run.
    pub seed: u64,
    /// Method parameter file (ROS 2 layout, e.g. params/methods/radar.yaml); "" = the
    /// method's built-in defaults (the same values).
    pub method_params: String,
    /// Benchmark parameter file; "" = SPEC values.
    pub env_params: String,
    /// Training-parameter overrides, `KEY=VALUE` each (like `radar train -p`).
    pub set: Vec<String>,
    /// Run directory (required).
    pub out: String,
    /// Training bag directory; "" = none.
    pub record: String,
    /// With `record`: one episode of the current policy every this many updates (0: none).
    pub record_every: u64,
    /// Continue from `out/checkpoint`.
    pub resume: bool,
    /// Replace a finished run in `out`.
    pub force: bool,
    /// Readers of `/radar/training/stats` to wait for before training (a test or a recorder
    /// that must see every update); 0 = start at once.
    pub stats_subscribers: u32,
    /// s to wait for them.
    pub startup_timeout_s: f64,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            env: "lane_keeping".into(),
            method: "radar".into(),
            steps: 0,
            seed: 1,
            method_params: String::new(),
            env_params: String::new(),
            set: Vec::new(),
            out: String::new(),
            record: String::new(),
            record_every: 10,
            resume: false,
            force: false,
            stats_subscribers: 0,
            startup_timeout_s: 30.0,
        }
    }
}

impl Validate for Params {
    fn validate(&self) -> Result<(), Violation> {
        let bad = |path: &str, value: &str, rule: String| Violation {
            path: path.into(),
            value: value.into(),
            rule,
        };
        self.env
            .parse::<EnvKind>()
            .map_err(|e| bad("env", &self.env, e.to_string()))?;
        self.method
            .parse::<Method>()
            .map_err(|e| bad("method", &self.method, e))?;
        if self.out.is_empty() {
            return Err(bad(
                "out",
                "",
                "required: the run directory (policy, summary.json, training.csv, checkpoint/)"
                    .into(),
            ));
        }
        radar_params::check_range("startup_timeout_s", self.startup_timeout_s, 0.0, 1e6, "(s)")?;
        for kv in &self.set {
            if !kv.contains('=') {
                return Err(bad("set", kv, "each entry must be KEY=VALUE".into()));
            }
        }
        Ok(())
    }
}

impl Params {
    /// The run these parameters describe (configuration and benchmark files loaded).
    pub fn options(&self) -> anyhow::Result<RunOptions> {
        let env: EnvKind = self.env.parse()?;
        let method: Method = self.method.parse().map_err(anyhow::Error::msg)?;
        let file = |s: &str| (!s.is_empty()).then(|| PathBuf::from(s));
        let config = load_config(
            method,
            file(&self.method_params).as_deref(),
            &self.set,
            (self.steps > 0).then_some(self.steps),
        )?;
        Ok(RunOptions {
            env,
            config,
            env_params: EnvParams::load(env, file(&self.env_params).as_deref())?,
            seed: self.seed,
            out: PathBuf::from(&self.out),
            record: file(&self.record),
            record_every: self.record_every,
            resume: self.resume,
            force: self.force,
        })
    }
}

/// The node's body: trains, publishing each update's statistics; a shutdown request (SIGINT,
/// SIGTERM) stops after the current update with the checkpoint written.
pub fn run_node(node: &mut Node) -> Result<(), RuntimeError> {
    let p: Params = node.params()?;
    let opts = p
        .options()
        .map_err(|e| RuntimeError::fault(EXIT_CONFIG, format!("{e:#}")))?;
    let stats = node.publisher(topics::TRAINING_STATS)?;
    let n = p.stats_subscribers as usize;
    if n > 0 && !stats.wait_for_subscriptions(n, Duration::from_secs_f64(p.startup_timeout_s)) {
        return Err(RuntimeError::fault(
            EXIT_STARTUP,
            format!(
                "{} of {n} reader(s) of {} within {} s",
                stats.subscription_count(),
                stats.topic(),
                p.startup_timeout_s
            ),
        ));
    }
    let node = &*node;
    let outcome = train(
        &opts,
        &|| !node.ok(),
        &mut |notice| log::info!("{notice}"),
        &mut |progress| {
            log::info!("{}", progress.line);
            stats.publish(progress.message)?;
            Ok(())
        },
    )
    .map_err(|e| RuntimeError::fault(EXIT_TRAIN, format!("{e:#}")))?;
    // The last statistics may still be in the writer's queue: give them time to reach the
    // matched readers before the participant goes (ros2-client offers no acknowledgment wait).
    if stats.subscription_count() > 0 {
        let until = std::time::Instant::now() + LINGER;
        while std::time::Instant::now() < until && node.ok() {
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    match outcome {
        Outcome::Finished { summary, recorded } => {
            log::info!(
                "trained {} on {} for {} steps in {:.1} s; nominal return {:.2}, cost {:.2} over {} episodes; wrote {}{}",
                summary.method,
                summary.env,
                summary.steps,
                summary.wall_seconds,
                summary.nominal_return_mean,
                summary.nominal_cost_mean,
                summary.nominal_episodes,
                opts.out.display(),
                recorded.map_or_else(String::new, |n| format!(", {n} messages recorded"))
            );
        }
        Outcome::Interrupted { checkpoint } => log::warn!(
            "interrupted: checkpoint written to {}; continue with the same parameters plus resume:=true",
            checkpoint.display()
        ),
    }
    Ok(())
}
