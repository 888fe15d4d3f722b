//! `radar launch` (SPEC §5.1): the five nodes as separate processes over DDS, N episodes,
//! the SPEC §4 metrics, every node stopped, exit 0.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context as _, bail};
use clap::Args;
use radar_attacks::AttackKind;
use radar_envs::EnvKind;
use radar_launch::{KeystoreChoice, LaunchOptions, LearnedKind, launch};

use super::attack::{AttackArgs, print_summary};

use crate::output::write_json;

#[derive(Debug, Args)]
pub struct LaunchArgs {
    /// Benchmark: lane_keeping or voltage_control.
    #[arg(long)]
    env: EnvKind,
    /// Frozen policy (policy.json).
    #[arg(long)]
    policy: PathBuf,
    /// Attack: none, random, bias (probe rollouts in the attack node), ou, or a saved learned
    /// adversary lstm:DIR / mlp:DIR (made by `radar attack train`; lockstep only).
    #[arg(long, value_parser = parse_attack)]
    attack: LaunchAttack,
    #[command(flatten)]
    settings: AttackArgs,
    /// Episodes.
    #[arg(long, default_value_t = 10)]
    episodes: u32,
    /// Seed of the episodes and the attack (same seed ⇒ the in-process result, exactly).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Real time (1/dt, zero-order hold) instead of lockstep.
    #[arg(long)]
    realtime: bool,
    /// Benchmark parameter file for the simulator.
    #[arg(long)]
    env_params: Option<PathBuf>,
    /// Where the node binaries are (default: next to this executable).
    #[arg(long)]
    bin_dir: Option<PathBuf>,
    /// Give up after this many seconds.
    #[arg(long, default_value_t = 600)]
    timeout: u64,
    /// Record every graph topic of the run as a rosbag2 MCAP bag in DIR.
    #[arg(long)]
    record: Option<PathBuf>,
    /// Also write the metrics as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Run the graph in this ROS 2 namespace (e.g. /car1: nodes /car1/sim…, topics
    /// /car1/state…, clock /car1/clock), so several graphs share one domain.
    #[arg(long, value_name = "NS")]
    namespace: Option<String>,
    /// Run the graph under DDS Security (SROS2): every node authenticated with its own
    /// enclave (`<ns>/sim`, …, the launcher's `<ns>/launch`), allowed only the topics it uses,
    /// every payload encrypted; a participant without an enclave of the keystore can neither
    /// read nor write the graph's topics. Also on when ROS_SECURITY_ENABLE=true. The
    /// keystore: --keystore, else ROS_SECURITY_KEYSTORE, else a throw-away one for this run.
    #[arg(long)]
    secure: bool,
    /// The keystore of --secure (created when DIR holds none; the graph's missing enclaves
    /// are added, existing ones used as they are).
    #[arg(long, value_name = "DIR", requires = "secure")]
    keystore: Option<PathBuf>,
}

/// What `--attack` names.
#[derive(Debug, Clone)]
pub enum LaunchAttack {
    /// An attack that needs no learning.
    Simple(AttackKind),
    /// A saved learned adversary.
    Learned(LearnedKind, PathBuf),
}

fn parse_attack(s: &str) -> Result<LaunchAttack, String> {
    match s.split_once(':') {
        Some(("lstm", d)) if !d.is_empty() => {
            Ok(LaunchAttack::Learned(LearnedKind::Lstm, d.into()))
        }
        Some(("mlp", d)) if !d.is_empty() => Ok(LaunchAttack::Learned(LearnedKind::Mlp, d.into())),
        Some(_) => Err(format!("`{s}`: only lstm:DIR and mlp:DIR take a directory")),
        None if s == "lstm" || s == "mlp" => Err(format!(
            "`{s}`: the graph runs a saved adversary: {s}:DIR (train one with `radar attack train`)"
        )),
        None => s
            .parse::<AttackKind>()
            .map(LaunchAttack::Simple)
            .map_err(|e| format!("{e} (or lstm:DIR, mlp:DIR)")),
    }
}

pub fn run(a: &LaunchArgs) -> anyhow::Result<()> {
    if let Some(json) = &a.json {
        crate::output::check_output(json, "--json")?;
    }
    let (kind, adversary) = match &a.attack {
        LaunchAttack::Simple(k) => (*k, None),
        LaunchAttack::Learned(k, d) => (AttackKind::None, Some((*k, d.clone()))),
    };
    let attack = a.settings.spec(a.env, kind)?;
    let domain_id = match std::env::var("ROS_DOMAIN_ID") {
        Ok(v) if !v.trim().is_empty() => v
            .trim()
            .parse::<u16>()
            .ok()
            .filter(|d| *d <= 232)
            .with_context(|| format!("ROS_DOMAIN_ID = {v}: must be an integer in [0, 232]"))?,
        _ => 0,
    };
    let mut opts = LaunchOptions::new(a.env.as_str(), &a.policy, attack.clone());
    let label = match &adversary {
        Some((k, d)) => format!("a saved {} adversary ({})", k.as_str(), d.display()),
        None => format!(
            "{} ({} eps {} L {})",
            attack.kind, attack.target, attack.epsilon, attack.corr_len
        ),
    };
    opts.adversary = adversary;
    opts.env_params = a.env_params.clone();
    opts.episodes = a.episodes;
    opts.seed = a.seed;
    opts.realtime = a.realtime;
    opts.domain_id = domain_id;
    opts.bin_dir = a.bin_dir.clone();
    opts.timeout = Duration::from_secs(a.timeout);
    opts.record = a.record.clone();
    opts.namespace = a.namespace.clone();
    let security = radar_security::SecurityEnv::from_process()?;
    opts.secure = if a.secure || security.enabled {
        match a.keystore.clone().or(security.keystore.clone()) {
            Some(dir) => {
                eprintln!(
                    "secure graph: keystore {} (enclaves {}/<node>)",
                    dir.display(),
                    a.namespace.as_deref().unwrap_or("/radar")
                );
                Some(KeystoreChoice::Dir(dir))
            }
            None if security.enabled && !a.secure => bail!(
                "ROS_SECURITY_ENABLE=true: set ROS_SECURITY_KEYSTORE (or give --secure \
                 --keystore DIR, or --secure alone for a throw-away keystore)"
            ),
            None => {
                eprintln!(
                    "secure graph: a throw-away keystore for this run (other tools cannot \
                     join; give --keystore DIR to let them)"
                );
                Some(KeystoreChoice::Ephemeral)
            }
        }
    } else {
        None
    };
    // SIGINT / SIGTERM (Ctrl-C, timeout, Slurm, systemd) stop the nodes and finish the bag;
    // the nodes also stop on their own if this process is killed outright.
    opts.handle_signals = true;
    let report = launch(&opts)?;
    let s = &report.summary;
    print_summary(
        &format!(
            "{} episodes of {} under {label}, seed {}, {}:",
            s.episodes,
            a.env,
            a.seed,
            if a.realtime { "real time" } else { "lockstep" }
        ),
        s,
    );
    println!(
        "  {} steps in {:.2} s ({:.0} steps/s through the graph)",
        report.steps, report.wall_s, report.steps_per_s
    );
    if let Some(path) = &a.json {
        // The keys of `radar eval --json`, in the same places (the metrics at the top level,
        // per-episode returns and costs), plus what only a graph run has.
        let mut v = serde_json::to_value(&report.summary).context("serialising the report")?;
        let attack = match &opts.adversary {
            Some((k, d)) => {
                serde_json::json!({"kind": k.as_str(), "adversary": d.display().to_string()})
            }
            None => serde_json::to_value(&attack).context("serialising the attack")?,
        };
        let fields = [
            ("policy", serde_json::json!(a.policy.display().to_string())),
            ("env", serde_json::json!(a.env.as_str())),
            ("seed", serde_json::json!(a.seed)),
            ("attack", attack),
            (
                "episode_returns",
                serde_json::json!(report.records.iter().map(|r| r.ret).collect::<Vec<_>>()),
            ),
            (
                "episode_costs",
                serde_json::json!(report.records.iter().map(|r| r.cost).collect::<Vec<_>>()),
            ),
            (
                "mode",
                serde_json::json!(if a.realtime { "realtime" } else { "lockstep" }),
            ),
            ("steps", serde_json::json!(report.steps)),
            ("wall_s", serde_json::json!(report.wall_s)),
            ("steps_per_s", serde_json::json!(report.steps_per_s)),
        ];
        if let Some(map) = v.as_object_mut() {
            for (k, x) in fields {
                map.insert(k.to_owned(), x);
            }
        }
        write_json(path, &v)?;
    }
    Ok(())
}
