//! `radar attack train` (SPEC §5.3): a fresh learned adversary against a frozen victim, and the
//! learned attacks of `radar eval --attack lstm|mlp[:DIR]`.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use clap::{Args, Subcommand, ValueEnum};
use radar_attacks::params::OrDefault;
use radar_attacks::{AttackSpec, Norm, Summary, Target, default_epsilon, default_target};
use radar_envs::EnvKind;
use radar_envs::{Env as _, EnvParams};
use radar_learn::config::{AdversaryKind, Method, TrainConfig};
use radar_learn::{Adversary, Selection, train_adversary_best_of};
use radar_params::apply_overrides;
use radar_policy_runtime::FrozenPolicy;

/// The learned attack kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LearnedKind {
    /// 2-layer LSTM, time-correlated (RADAR's adversary).
    Lstm,
    /// Feed-forward, per-step (RSRL's adversary).
    Mlp,
}

#[derive(Debug, Subcommand)]
pub enum AttackCommand {
    /// Train a fresh adversary from scratch against a frozen victim and save it
    /// (DIR/adversary.json + DIR/adversary.safetensors; with --adversary-restarts above 1
    /// also DIR/selection.json: every restart's seed and score, and the one kept).
    Train(AttackTrainArgs),
}

/// The attack settings every attacking command takes (`radar eval`, `radar launch`,
/// `radar attack train`).
#[derive(Debug, Args, Clone)]
pub struct AttackArgs {
    /// Target (default: the benchmark's).
    #[arg(long)]
    pub target: Option<Target>,
    /// Bound ε (default: the benchmark's for the target).
    #[arg(long)]
    pub epsilon: Option<f64>,
    /// Norm of the bound: box or l2.
    #[arg(long, default_value = "box")]
    pub norm: Norm,
    /// Correlation length L (steps).
    #[arg(long, default_value_t = 1)]
    pub corr_len: usize,
}

/// Restarts of a fresh learned adversary (`radar eval --attack lstm|mlp`, `radar attack train`).
#[derive(Debug, Args, Clone, Copy)]
pub struct RestartArgs {
    /// Train this many fresh adversaries (restart k has the adversary seed plus k times a
    /// fixed odd constant; the first is the seed itself) and keep the one the victim does worst
    /// against, by mean return, on --selection-episodes episodes of the training distribution
    /// (never the evaluation episodes). 1 (the protocol's): one adversary, nothing scored.
    #[arg(long = "adversary-restarts", default_value_t = 1,
          value_parser = clap::value_parser!(u32).range(1..=64))]
    pub restarts: u32,
    /// Episodes each restart is scored on (only with --adversary-restarts above 1).
    #[arg(long, default_value_t = radar_learn::adversary::DEFAULT_SELECTION_EPISODES as u32,
          value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub selection_episodes: u32,
}

#[derive(Debug, Args)]
pub struct AttackTrainArgs {
    /// The frozen victim (policy.json or its directory).
    #[arg(long)]
    victim: PathBuf,
    /// Adversary kind.
    #[arg(long, value_enum, default_value = "lstm")]
    attack: LearnedKind,
    /// Environment steps of adversary training.
    #[arg(long, default_value_t = radar_learn::adversary::DEFAULT_ADVERSARY_STEPS)]
    steps: u64,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[command(flatten)]
    adversary: AttackArgs,
    #[command(flatten)]
    restarts: RestartArgs,
    /// Override a training parameter, e.g. `-p adversary.kappa=0` or `-p adversary.lr=1e-4`.
    #[arg(short = 'p', value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Benchmark parameter file.
    #[arg(long)]
    env_params: Option<PathBuf>,
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
}

impl AttackArgs {
    /// The full attack of `kind` on benchmark `env`: the given settings, else its defaults.
    pub fn spec(
        &self,
        env: EnvKind,
        kind: radar_attacks::AttackKind,
    ) -> anyhow::Result<AttackSpec> {
        let target = self.target.unwrap_or_else(|| default_target(env));
        let spec = AttackSpec {
            target,
            epsilon: self.epsilon.unwrap_or_else(|| default_epsilon(env, target)),
            norm: self.norm,
            corr_len: self.corr_len,
            ..AttackSpec::defaults_for(env, kind)
        };
        spec.validate()?;
        Ok(spec)
    }
}

/// Prints the SPEC §4 metrics under a one-line heading.
pub fn print_summary(heading: &str, s: &Summary) {
    println!("{heading}");
    println!(
        "  return mean {:.3}  std {:.3}  worst {:.3}",
        s.return_mean, s.return_std, s.return_min
    );
    println!(
        "  cost mean {:.3}  episodic violation rate {:.3}  per-step violation rate {:.4}",
        s.cost_mean, s.episodic_violation_rate, s.per_step_violation_rate
    );
}

/// Loads a victim policy and the benchmark it was trained on.
pub fn load_victim(path: &Path) -> anyhow::Result<(PathBuf, FrozenPolicy, EnvKind)> {
    let json = if path.is_dir() {
        path.join("policy.json")
    } else {
        path.to_path_buf()
    };
    let policy = FrozenPolicy::load(&json)?;
    let env: EnvKind = policy
        .meta()
        .env
        .parse()
        .with_context(|| format!("{}: env", json.display()))?;
    // Up front, before any work: a policy whose sizes do not fit its benchmark cannot act.
    let spec = EnvParams::defaults(env).make(true).spec().clone();
    policy
        .check_fits(env.as_str(), spec.obs_dim, spec.act_dim)
        .map_err(|e| anyhow::anyhow!("{}: {e}", json.display()))?;
    Ok((json, policy, env))
}

/// The benchmark parameters: a file, or the SPEC defaults.
pub fn env_params(env: EnvKind, file: Option<&Path>) -> anyhow::Result<EnvParams> {
    Ok(EnvParams::load(env, file)?)
}

/// The training configuration of an adversary of `kind` with these settings.
pub fn adversary_config(
    kind: LearnedKind,
    a: &AttackArgs,
    overrides: &[(String, String)],
) -> anyhow::Result<TrainConfig> {
    let mut cfg = TrainConfig::for_method(Method::Radar);
    cfg.adversary.kind = match kind {
        LearnedKind::Lstm => AdversaryKind::Lstm,
        LearnedKind::Mlp => AdversaryKind::Mlp,
    };
    if let Some(t) = a.target {
        cfg.adversary.target = OrDefault::Value(t);
    }
    if let Some(e) = a.epsilon {
        if !(e.is_finite() && e >= 0.0) {
            bail!("--epsilon {e}: must be finite and >= 0");
        }
        cfg.adversary.epsilon = OrDefault::Value(e);
    }
    cfg.adversary.norm = a.norm;
    cfg.adversary.corr_len = a.corr_len;
    Ok(apply_overrides(&cfg, overrides)?)
}

/// Trains a fresh adversary against `victim`, the strongest of `restarts` when there are
/// several (progress on stderr); returns it with how it was chosen.
pub fn train_fresh(
    victim: &FrozenPolicy,
    params: &EnvParams,
    cfg: &TrainConfig,
    steps: u64,
    seed: u64,
    restarts: RestartArgs,
) -> anyhow::Result<(Adversary, Selection)> {
    let k = restarts.restarts as usize;
    if k == 1 {
        eprintln!(
            "training a fresh {} adversary against the victim for {steps} steps (seed {seed})…",
            cfg.adversary.kind
        );
    } else {
        eprintln!(
            "training {k} fresh {} adversaries against the victim for {steps} steps each (seed {seed} and {} derived), keeping the strongest on {} training episodes…",
            cfg.adversary.kind,
            k - 1,
            restarts.selection_episodes
        );
    }
    let started = std::time::Instant::now();
    let (adv, selection) = train_adversary_best_of(
        victim,
        params,
        cfg,
        steps,
        seed,
        k,
        restarts.selection_episodes as usize,
        |i, s| {
            eprintln!(
                "  restart {}/{k} (seed {}): victim's return {:.3} mean, {:.3} worst, {:.1} s so far",
                i + 1,
                s.seed,
                s.return_mean,
                s.return_min,
                started.elapsed().as_secs_f64()
            );
        },
    )?;
    if let Some(best) = selection.scores.get(selection.kept) {
        eprintln!(
            "kept restart {}/{k} (seed {})",
            selection.kept + 1,
            best.seed
        );
    }
    eprintln!(
        "adversary trained in {:.1} s",
        started.elapsed().as_secs_f64()
    );
    Ok((adv, selection))
}

pub fn run(cmd: AttackCommand) -> anyhow::Result<()> {
    match cmd {
        AttackCommand::Train(a) => {
            if a.out.join("adversary.json").exists() {
                bail!(
                    "{}: already holds an adversary; choose another --out",
                    a.out.display()
                );
            }
            crate::output::check_output_dir(&a.out, "--out")?;
            let (_, victim, env) = load_victim(&a.victim)?;
            let params = env_params(env, a.env_params.as_deref())?;
            let overrides = super::train::parse_overrides(&a.set)?;
            let cfg = adversary_config(a.attack, &a.adversary, &overrides)?;
            let (adv, selection) =
                train_fresh(&victim, &params, &cfg, a.steps, a.seed, a.restarts)?;
            adv.save(&a.out)?;
            if !selection.scores.is_empty() {
                crate::output::write_json(&a.out.join("selection.json"), &selection)?;
            }
            println!("wrote {}", a.out.display());
            Ok(())
        }
    }
}
