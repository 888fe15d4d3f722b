//! `radar-launch`: runs the RADAR ROS 2 graph (sim, sensor_attack, policy, actuator_attack,
//! safety_monitor) as five child processes on loopback, computes each episode's metrics from
//! the plant states it observes on `/radar/state` and checks every `EpisodeSummary` on
//! `/radar/episode` against them (a foreign writer's summary or state is an error, never a
//! result), stops every child, and returns the SPEC §4 metrics; plus [`eval_in_process`], the
//! same episodes in one process.
//!
//! Seeding (the contract between the two): episode `i` of a run with seed `S` is the `i`-th
//! episode of one environment stream `EnvRng::seed_from_u64(S)` (episodes in order); the
//! attack's stream is `Attack::new(spec, env, S)`, reset at each episode start; voltage control
//! runs on its evaluation days. This is the convention of `radar_learn::evaluate_policy`. In
//! lockstep the graph reproduces the in-process returns and costs bit for bit.
//!
//! `bias` runs its probe rollouts in the attack node, on the node's own copy of the plant
//! (same benchmark parameters, same episode stream) with the victim's policy file. A saved
//! learned adversary ([`LaunchOptions::adversary`], `lstm` / `mlp`) runs in the attack node on
//! `radar_adversary_runtime`, deterministic (its mean), with the true state from the node's
//! plant copy; [`eval_learned_in_process`] is its in-process twin on the same runtime.
//!
//! Every child gets `ROS_DOMAIN_ID=<domain_id>` and `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`.
//!
//! With [`LaunchOptions::secure`] the graph runs under DDS Security ([`secure`]): every node
//! (and the launcher's own participant) gets `ROS_SECURITY_ENABLE=true`,
//! `ROS_SECURITY_STRATEGY=Enforce`, the keystore and `--enclave <ns>/<node>`, whose
//! permissions allow only what that node publishes and reads. Without it, the children's
//! `ROS_SECURITY_*` variables are removed.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use radar_adversary_runtime::{LearnedAdversary, LearnedAttack};
use radar_attacks::{AttackSpec, EpisodeRecord, Norm, Summary};
use radar_envs::{Env, EnvSpec};
use radar_msgs::topics;
use radar_msgs::topics::TopicInfo;
use radar_node_runtime::{Node, NodeOptions};
use radar_policy_runtime::FrozenPolicy;

mod observe;
mod record;
pub mod secure;
pub use record::{LIVE_CHUNK_MAX_AGE, LiveRecorder};
pub use secure::KeystoreChoice;

pub use radar_adversary_runtime::LearnedKind;

/// The topics `--record` subscribes to (every graph topic but `/radar/episode`, which the
/// launcher reads anyway and hands to the recorder, `/clock` and `/radar/training/stats`).
const GRAPH_RECORDED: [&TopicInfo; 8] = [
    &topics::SENSOR_RAW.info(),
    &topics::SENSOR_ATTACKED.info(),
    &topics::ATTACK_SENSOR.info(),
    &topics::CMD_RAW.info(),
    &topics::CMD_ATTACKED.info(),
    &topics::ATTACK_ACTUATOR.info(),
    &topics::STATE.info(),
    &topics::SAFETY_STATUS.info(),
];

/// The node binaries, in start order (the monitor first, the sim last).
pub const NODES: [(&str, &str); 5] = [
    ("safety_monitor", "radar-safety-monitor"),
    ("policy", "radar-policy"),
    ("actuator_attack", "radar-actuator-attack"),
    ("sensor_attack", "radar-sensor-attack"),
    ("sim", "radar-sim"),
];

/// What to run.
#[derive(Debug, Clone, PartialEq)]
pub struct LaunchOptions {
    /// Benchmark id: `lane_keeping` or `voltage_control`.
    pub env: String,
    /// Benchmark parameters file (ROS 2 YAML); `None` = SPEC defaults.
    pub env_params: Option<PathBuf>,
    /// `policy.json` of the frozen policy.
    pub policy: PathBuf,
    /// The attack (ignored when [`LaunchOptions::adversary`] is set).
    pub attack: AttackSpec,
    /// A saved learned adversary (`lstm` or `mlp`, its directory) instead of `attack`;
    /// lockstep only.
    pub adversary: Option<(LearnedKind, PathBuf)>,
    /// Episodes.
    pub episodes: u32,
    /// Seed (see the crate docs).
    pub seed: u64,
    /// Real time instead of lockstep.
    pub realtime: bool,
    /// Real-time speed-up factor.
    pub speedup: f64,
    /// Lockstep: seconds after which the sim re-sends an unanswered observation.
    pub resend_s: f64,
    /// `ROS_DOMAIN_ID` of the graph (0–232).
    pub domain_id: u16,
    /// Where the node binaries are; `None` = next to the current executable (or its parent,
    /// for test executables in `target/*/deps`).
    pub bin_dir: Option<PathBuf>,
    /// Bound on the whole run.
    pub timeout: Duration,
    /// Record every graph topic into this bag directory (must not exist, or be empty); the
    /// bag is finished at the end, also when the run fails.
    pub record: Option<PathBuf>,
    /// Handle SIGINT / SIGTERM / SIGHUP (the command line sets it): the first one stops the
    /// nodes (TERM, then KILL after a grace period), finishes the bag and returns
    /// [`LaunchError::Interrupted`]. Off for library callers that own the process's signals.
    pub handle_signals: bool,
    /// Run the graph in this namespace (`/car1`: nodes `/car1/sim`, …, topics `/car1/state`,
    /// …, the sim's clock on `/car1/clock`), so several graphs share one domain; `None` = the
    /// default `/radar`.
    pub namespace: Option<String>,
    /// Run the graph under DDS Security with this keystore (see [`secure`]); `None` = no
    /// security.
    pub secure: Option<KeystoreChoice>,
}

impl LaunchOptions {
    /// Lockstep defaults: 1 episode, seed 0, domain 0, 10 minutes.
    pub fn new(env: &str, policy: impl Into<PathBuf>, attack: AttackSpec) -> Self {
        LaunchOptions {
            env: env.into(),
            env_params: None,
            policy: policy.into(),
            attack,
            adversary: None,
            episodes: 1,
            seed: 0,
            realtime: false,
            speedup: 1.0,
            resend_s: 0.5,
            domain_id: 0,
            bin_dir: None,
            timeout: Duration::from_secs(600),
            record: None,
            handle_signals: false,
            namespace: None,
            secure: None,
        }
    }
}

/// What a run produced.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LaunchReport {
    /// SPEC §4 metrics over the episodes.
    pub summary: Summary,
    /// One record per episode, in order (`max_abs_perturbation` is not tracked: 0).
    #[serde(skip)]
    pub records: Vec<EpisodeRecord>,
    /// Per-episode (return, cost), in order.
    pub episodes: Vec<(f64, f64)>,
    /// Environment steps run.
    pub steps: u64,
    /// Wall-clock seconds from the sim's start to the last summary.
    pub wall_s: f64,
    /// Closed-loop steps per wall-clock second.
    pub steps_per_s: f64,
}

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// Bad options or inputs.
    #[error("launch: {0}")]
    Input(String),
    /// A node binary is missing.
    #[error(
        "launch: node binary {0} not found (build it: cargo build -p radar-sim-node -p radar-sensor-attack-node -p radar-actuator-attack-node -p radar-policy-node -p radar-safety-monitor-node)"
    )]
    MissingBinary(PathBuf),
    /// A node exited before the run was over.
    #[error("launch: node {node} exited early ({status}); its stderr ends with:\n{stderr_tail}")]
    NodeDied {
        /// The node.
        node: String,
        /// Its exit status.
        status: String,
        /// The last lines of its stderr.
        stderr_tail: String,
    },
    /// The run did not finish in time.
    #[error("launch: {0}")]
    Timeout(String),
    /// DDS or I/O failure of the launcher itself.
    #[error("launch: {0}")]
    Io(String),
    /// What arrived on the graph's topics disagrees with itself: a summary that does not
    /// match the observed plant states, or two different states for one step (a foreign
    /// writer in the domain).
    #[error("launch: {0}")]
    Conflict(String),
    /// SIGINT or SIGTERM arrived (with [`LaunchOptions::handle_signals`]): the nodes were
    /// stopped and the bag finished.
    #[error("launch: interrupted by a signal; the nodes were stopped")]
    Interrupted,
}

/// The in-process closed loop with the graph's seeding (see the crate docs).
pub fn eval_in_process(
    env: &str,
    env_params: Option<&Path>,
    policy: &FrozenPolicy,
    attack: &AttackSpec,
    episodes: u32,
    seed: u64,
) -> Result<(Summary, Vec<EpisodeRecord>), LaunchError> {
    let params = env_params
        .map(|p| p.display().to_string())
        .unwrap_or_default();
    let mut env =
        radar_envs::build_env(env, &params).map_err(|e| LaunchError::Input(e.to_string()))?;
    radar_attacks::evaluate(
        &mut env,
        node_actor(policy, seed),
        attack,
        episodes as usize,
        seed,
    )
    .map_err(|e| LaunchError::Input(e.to_string()))
}

/// The policy as the policy node runs it: deployed (a smoothed `rs_rl` policy draws the
/// node's noise stream of evaluation seed `seed`), a failure answered with the node's default
/// fallback (the action-range centre, `FrozenPolicy::act_fail_safe`) and logged once, so the
/// in-process result stays what the graph does.
fn node_actor(
    policy: &FrozenPolicy,
    seed: u64,
) -> impl FnMut(&[f64], &mut [f64]) -> Result<(), String> + '_ {
    let mut actor = policy.deployed(seed);
    // The policy node's default fallback, under the node's failure rule.
    let fallback = policy.action_centre();
    let mut warned = false;
    move |o, a| {
        if let Err(e) = actor.act_fail_safe(o, &fallback, a)
            && !warned
        {
            log::warn!("policy failed during evaluation (the fallback {fallback:?} sent): {e}");
            warned = true;
        }
        Ok(())
    }
}

/// The in-process closed loop of a saved learned adversary (`adversary_dir`) with the graph's
/// seeding and the graph's implementation (`radar_adversary_runtime`, deterministic): per step
/// observe, perturb the readings (sensor target) with the adversary's decision from the true
/// state, act (the fallback, the action-range centre, when the policy fails, as the policy node), perturb the saturated command
/// (actuator target), step.
pub fn eval_learned_in_process(
    env: &str,
    env_params: Option<&Path>,
    policy: &FrozenPolicy,
    adversary_dir: &Path,
    episodes: u32,
    seed: u64,
) -> Result<(Summary, Vec<EpisodeRecord>), LaunchError> {
    eval_learned_in_process_observed(
        env,
        env_params,
        policy,
        adversary_dir,
        episodes,
        seed,
        |_, _, _, _| {},
    )
}

/// [`eval_learned_in_process`], calling `observer(episode, step, state, info)` after every
/// step with the plant's true state (names: the benchmark's `state_names`); observing changes
/// nothing.
pub fn eval_learned_in_process_observed(
    env: &str,
    env_params: Option<&Path>,
    policy: &FrozenPolicy,
    adversary_dir: &Path,
    episodes: u32,
    seed: u64,
    mut observer: impl FnMut(u32, usize, &[f64], &radar_envs::StepInfo),
) -> Result<(Summary, Vec<EpisodeRecord>), LaunchError> {
    let params = env_params
        .map(|p| p.display().to_string())
        .unwrap_or_default();
    let mut env =
        radar_envs::build_env(env, &params).map_err(|e| LaunchError::Input(e.to_string()))?;
    let adv = LearnedAdversary::load(adversary_dir, env.spec())
        .map_err(|e| LaunchError::Input(e.to_string()))?;
    let mut attack = LearnedAttack::new(adv, false, seed);
    radar_attacks::evaluate_with_observed(
        &mut env,
        node_actor(policy, seed),
        &mut attack,
        episodes as usize,
        seed,
        |episode, view| observer(episode as u32, view.step, view.state, view.info),
    )
    .map_err(|e| LaunchError::Input(e.to_string()))
}

fn norm_str(n: Norm) -> &'static str {
    match n {
        Norm::Box => "box",
        Norm::L2 => "l2",
    }
}

/// The `--ros-args` of each node for `opts`.
pub fn node_args(opts: &LaunchOptions) -> BTreeMap<&'static str, Vec<String>> {
    let env_params = opts
        .env_params
        .as_ref()
        .map(|p| p.display().to_string())
        .unwrap_or_default();
    let p = |k: &str, v: String| ["-p".to_owned(), format!("{k}:={v}")];
    // Strings are quoted so that YAML keeps them strings.
    let q = |s: &str| format!("'{}'", s.replace('\'', "''"));
    let envs = || {
        let mut v = Vec::new();
        v.extend(p("env", q(&opts.env)));
        v.extend(p("env_params", q(&env_params)));
        v
    };
    let a = &opts.attack;
    let kind = match &opts.adversary {
        Some((k, _)) => k.as_str(),
        None => a.kind.as_str(),
    };
    let attack = || {
        let mut v = envs();
        v.extend(p("kind", q(kind)));
        if let Some((_, dir)) = &opts.adversary {
            v.extend(p("adversary_dir", q(&dir.display().to_string())));
        } else {
            v.extend(p("target", q(a.target.as_str())));
            v.extend(p("epsilon", format!("{:e}", a.epsilon)));
            v.extend(p("norm", q(norm_str(a.norm))));
            v.extend(p("corr_len", a.corr_len.to_string()));
            v.extend(p("probe_steps", a.probe_steps.to_string()));
            v.extend(p("policy", q(&opts.policy.display().to_string())));
        }
        v.extend(p("seed", opts.seed.to_string()));
        v
    };
    // The sim starts once these many readers of its observation and state are matched: the
    // graph's own (sensor attack and the safety monitor's liveness watch; the safety monitor),
    // the launcher's recorder, and for the state also the launcher's own reader (its metrics
    // come from the states).
    let readers = 2 + usize::from(opts.record.is_some());
    let mut m = BTreeMap::new();
    let mut sim = envs();
    sim.extend(p("seed", opts.seed.to_string()));
    sim.extend(p("episodes", opts.episodes.to_string()));
    sim.extend(p("realtime", opts.realtime.to_string()));
    sim.extend(p("speedup", format!("{:e}", opts.speedup)));
    sim.extend(p("resend_s", format!("{:e}", opts.resend_s)));
    sim.extend(p("obs_subscribers", readers.to_string()));
    sim.extend(p("state_subscribers", readers.to_string()));
    m.insert("sim", sim);
    m.insert("sensor_attack", attack());
    m.insert("actuator_attack", attack());
    let mut pol = Vec::new();
    pol.extend(p("policy", q(&opts.policy.display().to_string())));
    pol.extend(p("env", q(&opts.env)));
    pol.extend(p("seed", opts.seed.to_string()));
    pol.extend(p("realtime", opts.realtime.to_string()));
    m.insert("policy", pol);
    let mut mon = envs();
    mon.extend(p("attack", q(kind)));
    mon.extend(p("seed", opts.seed.to_string()));
    if let Some(ns) = &opts.namespace {
        mon.extend(p("watched_node", q(&format!("{ns}/sim"))));
    }
    m.insert("safety_monitor", mon);
    for args in m.values_mut() {
        args.extend(namespace_args(opts));
    }
    m
}

/// The remap rules that move a node into the launch's namespace: `__ns` (the graph's topics
/// are relative to it) and the sim's clock beside them.
fn namespace_args(opts: &LaunchOptions) -> Vec<String> {
    match &opts.namespace {
        Some(ns) => vec![
            "-r".into(),
            format!("__ns:={ns}"),
            "-r".into(),
            format!("/clock:={ns}/clock"),
        ],
        None => Vec::new(),
    }
}

fn bin_dir(opts: &LaunchOptions) -> Result<PathBuf, LaunchError> {
    if let Some(d) = &opts.bin_dir {
        return Ok(d.clone());
    }
    let exe = std::env::current_exe().map_err(|e| LaunchError::Io(e.to_string()))?;
    let dir = exe
        .parent()
        .map(Path::to_path_buf)
        .ok_or_else(|| LaunchError::Io("current executable has no directory".into()))?;
    if dir.join(NODES[0].1).exists() {
        return Ok(dir);
    }
    Ok(dir.parent().map(Path::to_path_buf).unwrap_or(dir))
}

/// A started node: killed (TERM, then KILL) when dropped.
#[derive(Debug)]
struct ChildNode {
    name: &'static str,
    child: Child,
    log: PathBuf,
    exited: Option<ExitStatus>,
    /// The write end of the node's stdin: closed when the launcher ends, which stops the node.
    _pipe: Option<ChildStdin>,
}

impl ChildNode {
    fn poll(&mut self) -> Option<ExitStatus> {
        if self.exited.is_none() {
            self.exited = self.child.try_wait().ok().flatten();
        }
        self.exited
    }

    fn tail(&self) -> String {
        let mut s = String::new();
        if let Ok(mut f) = std::fs::File::open(&self.log) {
            let _ = f.read_to_string(&mut s);
        }
        let lines: Vec<&str> = s.lines().collect();
        lines[lines.len().saturating_sub(15)..].join("\n")
    }

    fn died(&self, status: ExitStatus) -> LaunchError {
        LaunchError::NodeDied {
            node: self.name.into(),
            status: status.to_string(),
            stderr_tail: self.tail(),
        }
    }

    fn stop(&mut self, grace: Duration) {
        if self.poll().is_some() {
            return;
        }
        let _ = std::process::Command::new("kill")
            .arg("-TERM")
            .arg(self.child.id().to_string())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status();
        let until = Instant::now() + grace;
        while Instant::now() < until {
            if self.poll().is_some() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        self.exited = self.child.wait().ok();
    }
}

impl Drop for ChildNode {
    fn drop(&mut self) {
        self.stop(Duration::from_secs(3));
    }
}

fn check_alive(children: &mut [ChildNode], allow_sim_done: bool) -> Result<(), LaunchError> {
    if radar_node_runtime::shutdown::requested() {
        return Err(LaunchError::Interrupted);
    }
    for c in children.iter_mut() {
        if let Some(st) = c.poll()
            && !(allow_sim_done && c.name == "sim" && st.success())
        {
            return Err(c.died(st));
        }
    }
    Ok(())
}

/// Runs the graph (see the crate docs). With [`LaunchOptions::record`], the launcher's own
/// node subscribes to every graph topic before any child starts, waits until it sees the
/// publishers of every node but the sim before starting the sim, and writes each message
/// (log time = receive time, publish time = source timestamp) to the bag, which is finished
/// at the end, also when the run fails.
pub fn launch(opts: &LaunchOptions) -> Result<LaunchReport, LaunchError> {
    // The recorder's own participant (secure runs), dropped after the recorder.
    let mut recorder_node: Option<Node> = None;
    let mut recorder: Option<LiveRecorder> = None;
    let result = launch_inner(opts, &mut recorder, &mut recorder_node);
    match recorder.as_mut().map(LiveRecorder::finish) {
        Some(Err(e)) if result.is_ok() => Err(e),
        Some(Err(e)) => {
            log::warn!("{e}");
            result
        }
        _ => result,
    }
}

fn launch_inner(
    opts: &LaunchOptions,
    recorder: &mut Option<LiveRecorder>,
    recorder_node: &mut Option<Node>,
) -> Result<LaunchReport, LaunchError> {
    opts.attack
        .validate()
        .map_err(|e| LaunchError::Input(e.to_string()))?;
    if opts.episodes == 0 {
        return Err(LaunchError::Input("episodes must be >= 1".into()));
    }
    let params = opts
        .env_params
        .as_ref()
        .map(|p| p.display().to_string())
        .unwrap_or_default();
    let env =
        radar_envs::build_env(&opts.env, &params).map_err(|e| LaunchError::Input(e.to_string()))?;
    let spec: EnvSpec = env.spec().clone();
    FrozenPolicy::load(&opts.policy).map_err(|e| LaunchError::Input(e.to_string()))?;
    if let Some((kind, dir)) = &opts.adversary {
        let adv =
            LearnedAdversary::load(dir, &spec).map_err(|e| LaunchError::Input(e.to_string()))?;
        if adv.meta().kind != *kind {
            return Err(LaunchError::Input(format!(
                "{}: holds a {} adversary, not {}",
                dir.display(),
                adv.meta().kind.as_str(),
                kind.as_str()
            )));
        }
        if opts.realtime {
            return Err(LaunchError::Input(
                "a learned adversary reads the true state from its plant copy, which steps once \
                 per command: it runs in lockstep only (drop --realtime)"
                    .into(),
            ));
        }
    }
    let dir = bin_dir(opts)?;
    for (_, bin) in NODES {
        if !dir.join(bin).exists() {
            return Err(LaunchError::MissingBinary(dir.join(bin)));
        }
    }
    let deadline = Instant::now() + opts.timeout;
    let domain = opts.domain_id.to_string();
    let vars = [
        ("ROS_DOMAIN_ID", domain.as_str()),
        ("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"),
    ];
    if let Some(ns) = &opts.namespace {
        radar_node_runtime::names::validate_namespace(ns)
            .map_err(|e| LaunchError::Input(format!("--namespace {ns}: {e}")))?;
    }
    let ns = opts.namespace.as_deref().unwrap_or("/radar");
    // The keystore: kept alive (an ephemeral one is removed when this returns).
    let mut _ephemeral = None;
    let keystore = match &opts.secure {
        None => None,
        Some(choice) => {
            let root = match choice {
                KeystoreChoice::Ephemeral => {
                    let t = secure::TempDir::new("keystore").map_err(|e| {
                        LaunchError::Io(format!("a temporary keystore directory: {e}"))
                    })?;
                    let root = t.0.join("keystore");
                    _ephemeral = Some(t);
                    root
                }
                KeystoreChoice::Dir(d) => std::path::absolute(d)
                    .map_err(|e| LaunchError::Input(format!("--keystore {}: {e}", d.display())))?,
            };
            secure::prepare_keystore(&root, ns)
                .map_err(|e| LaunchError::Input(format!("--keystore: {e}")))?;
            Some(root.display().to_string())
        }
    };
    let mut launcher_args = vec!["radar-launch".to_owned()];
    launcher_args.push("--ros-args".into());
    launcher_args.extend(namespace_args(opts));
    let mut launcher_vars: Vec<(&str, &str)> = vars.to_vec();
    if let Some(root) = &keystore {
        launcher_args.extend(["--enclave".to_owned(), format!("{ns}/launch")]);
        launcher_vars.extend([
            ("ROS_SECURITY_ENABLE", "true"),
            ("ROS_SECURITY_STRATEGY", "Enforce"),
            ("ROS_SECURITY_KEYSTORE", root.as_str()),
        ]);
    }
    let mut recorder_args = launcher_args.clone();
    if keystore.is_some() {
        recorder_args.extend(["--enclave".to_owned(), format!("{ns}/launch_recorder")]);
    }
    let recorder_vars: Vec<(String, String)> = launcher_vars
        .iter()
        .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
        .collect();
    let mut node: Node = NodeOptions::new("launch")
        .namespace("/radar")
        .args(launcher_args)
        .env(launcher_vars)
        .parameter_services(false)
        .handle_signals(opts.handle_signals)
        .build()
        .map_err(|e| LaunchError::Io(e.to_string()))?;
    let summaries = node
        .subscription(topics::EPISODE)
        .map_err(|e| LaunchError::Io(e.to_string()))?;
    // The launcher's own view of the plant: the metrics come from these states.
    let states = node
        .subscription_on::<radar_msgs::PlantState>(
            topics::STATE.name(),
            topics::Qos {
                history: topics::History::KeepLast(4096),
                ..topics::STATE.qos()
            },
        )
        .map_err(|e| LaunchError::Io(e.to_string()))?;
    if let Some(dir) = &opts.record {
        let mut rec = LiveRecorder::create(dir, LiveRecorder::options(LIVE_CHUNK_MAX_AGE))
            .map_err(|e| LaunchError::Io(format!("--record {e}")))?;
        if keystore.is_some() {
            // Under DDS Security the recorder reads on a participant of its own (its own enclave):
            // RustDDS 0.15 delivers nothing of a secure writer to a participant holding two
            // readers of its topic (here the launcher's and the recorder's `/radar/state`).
            let rn = recorder_node.insert(
                NodeOptions::new("launch_recorder")
                    .namespace("/radar")
                    .args(recorder_args)
                    .env(recorder_vars)
                    .parameter_services(false)
                    .handle_signals(false)
                    .build()
                    .map_err(|e| LaunchError::Io(e.to_string()))?,
            );
            for t in GRAPH_RECORDED {
                rec.record(rn, t)?;
            }
        } else {
            for t in GRAPH_RECORDED {
                rec.record(&mut node, t)?;
            }
        }
        // The launcher reads the summaries itself and hands them in.
        rec.add(&topics::EPISODE.info())?;
        *recorder = Some(rec);
    }
    let logs = std::env::temp_dir().join(format!(
        "radar-launch-{}-d{}",
        std::process::id(),
        opts.domain_id
    ));
    std::fs::create_dir_all(&logs)
        .map_err(|e| LaunchError::Io(format!("{}: {e}", logs.display())))?;
    let args = node_args(opts);
    let mut children: Vec<ChildNode> = Vec::new();
    let mut sim_started = Instant::now();
    // Recording: the actuator attack starts last. The sim starts stepping once it sees the
    // actuator's command publisher, which the recorder cannot stand in for (the recorder's
    // readers could satisfy the sim's wait for subscribers on its own topics), so the recorder
    // and the other nodes are matched with the sim before the loop can start.
    let order: Vec<(&'static str, &'static str)> = if recorder.is_some() {
        let mut o: Vec<_> = NODES
            .into_iter()
            .filter(|(n, _)| *n != "actuator_attack")
            .collect();
        o.extend(NODES.into_iter().filter(|(n, _)| *n == "actuator_attack"));
        o
    } else {
        NODES.to_vec()
    };
    for (name, bin) in order {
        if let Some(rec) = recorder.as_ref() {
            let until = deadline.min(Instant::now() + Duration::from_secs(30));
            let before: &[&str] = match name {
                "sim" => &[
                    topics::SENSOR_ATTACKED.name(),
                    topics::ATTACK_SENSOR.name(),
                    topics::CMD_RAW.name(),
                    topics::SAFETY_STATUS.name(),
                ],
                "actuator_attack" => &[topics::SENSOR_RAW.name(), topics::STATE.name()],
                _ => &[],
            };
            rec.wait_matched(before, until, || check_alive(&mut children, false))?;
            if name == "actuator_attack" {
                // Let the monitor and the sensor attack match the sim too.
                std::thread::sleep(Duration::from_millis(500));
                check_alive(&mut children, false)?;
            }
        }
        let log = logs.join(format!("{name}.log"));
        let file = std::fs::File::create(&log)
            .map_err(|e| LaunchError::Io(format!("{}: {e}", log.display())))?;
        let mut cmd = std::process::Command::new(dir.join(bin));
        cmd.arg("--ros-args").args(&args[name]);
        for var in [
            "ROS_SECURITY_ENABLE",
            "ROS_SECURITY_STRATEGY",
            "ROS_SECURITY_KEYSTORE",
            "ROS_SECURITY_ENCLAVE_OVERRIDE",
        ] {
            cmd.env_remove(var);
        }
        if let Some(root) = &keystore {
            cmd.args(["--enclave".to_owned(), format!("{ns}/{name}")])
                .env("ROS_SECURITY_ENABLE", "true")
                .env("ROS_SECURITY_STRATEGY", "Enforce")
                .env("ROS_SECURITY_KEYSTORE", root);
        }
        cmd.env("ROS_DOMAIN_ID", &domain)
            .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
            .env_remove("ROS_LOCALHOST_ONLY")
            // The node stops when this pipe closes: when the launcher ends, however it ends.
            .env(radar_node_runtime::shutdown::PARENT_PIPE_VAR, "stdin")
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(file);
        let mut child = cmd
            .spawn()
            .map_err(|e| LaunchError::Io(format!("starting {bin}: {e}")))?;
        log::debug!("started {name} (pid {})", child.id());
        let pipe = child.stdin.take();
        children.push(ChildNode {
            name,
            child,
            log,
            exited: None,
            _pipe: pipe,
        });
        if name == "safety_monitor" {
            // Match the monitor's summaries before anything runs.
            let until = deadline.min(Instant::now() + Duration::from_secs(30));
            while summaries.publisher_count() == 0 {
                check_alive(&mut children, false)?;
                if Instant::now() > until {
                    return Err(LaunchError::Timeout(
                        "the safety monitor's /radar/episode never matched".into(),
                    ));
                }
                std::thread::sleep(Duration::from_millis(10));
            }
        }
        if name == "sim" || (recorder.is_some() && name == "actuator_attack") {
            // (When recording, the loop can only start with the actuator attack.)
            sim_started = Instant::now();
        }
    }
    if let Some(rec) = recorder.as_ref() {
        let until = deadline.min(Instant::now() + Duration::from_secs(30));
        rec.wait_matched(
            &[topics::CMD_ATTACKED.name(), topics::ATTACK_ACTUATOR.name()],
            until,
            || check_alive(&mut children, true),
        )?;
    }
    let mut observer = observe::Observer::default();
    let mut got: BTreeMap<u32, EpisodeRecord> = BTreeMap::new();
    let mut sim_done_at: Option<Instant> = None;
    while (got.len() as u32) < opts.episodes {
        node.wait(Duration::from_millis(100))
            .map_err(|e| LaunchError::Io(e.to_string()))?;
        if let Some(rec) = recorder.as_mut() {
            rec.drain()?;
        }
        while let Some(r) = states.take_received() {
            if r.message.episode < opts.episodes {
                observer.on_state(&r.message, r.publisher_gid)?;
            }
        }
        while let Some(r) = summaries.take_received() {
            if let Some(rec) = recorder.as_mut() {
                rec.write(topics::EPISODE.name(), &r)?;
            }
            if r.message.episode < opts.episodes {
                observer.on_summary(r.message, r.publisher_gid);
            }
        }
        for e in 0..opts.episodes {
            if !got.contains_key(&e)
                && let Some(rec) = observer.finished(e)?
            {
                got.insert(e, rec);
            }
        }
        if (got.len() as u32) >= opts.episodes {
            break;
        }
        check_alive(&mut children, true)?;
        let sim = children
            .iter_mut()
            .find(|c| c.name == "sim")
            .expect("internal bug: the sim is started");
        if sim.poll().is_some() {
            let at = *sim_done_at.get_or_insert_with(Instant::now);
            if at.elapsed() > Duration::from_secs(5) {
                return Err(LaunchError::Timeout(format!(
                    "the sim finished but only {} of {} episodes arrived complete (every state and the monitor's summary)",
                    got.len(),
                    opts.episodes
                )));
            }
        }
        if Instant::now() > deadline {
            return Err(LaunchError::Timeout(format!(
                "{} of {} episodes after {:?}",
                got.len(),
                opts.episodes,
                opts.timeout
            )));
        }
    }
    let wall_s = sim_started.elapsed().as_secs_f64();
    if let Some(rec) = recorder.as_mut() {
        // The last messages of the other topics may still be on their way.
        let until = Instant::now() + Duration::from_millis(500);
        while Instant::now() < until {
            node.wait(Duration::from_millis(50))
                .map_err(|e| LaunchError::Io(e.to_string()))?;
            rec.drain()?;
        }
    }
    for c in children.iter_mut().rev() {
        c.stop(Duration::from_secs(3));
    }
    for c in &children {
        if let Some(st) = c.exited
            && !st.success()
        {
            log::warn!("{} exited with {st} after the stop", c.name);
        }
    }
    let _ = std::fs::remove_dir_all(&logs);
    let records: Vec<EpisodeRecord> = got.into_values().collect();
    let steps: u64 = records.iter().map(|r| r.steps as u64).sum();
    Ok(LaunchReport {
        summary: Summary::of(&records, spec.cost_threshold),
        episodes: records.iter().map(|r| (r.ret, r.cost)).collect(),
        records,
        steps,
        wall_s,
        steps_per_s: steps as f64 / wall_s.max(1e-9),
    })
}
