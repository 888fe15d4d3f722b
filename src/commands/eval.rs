//! `radar eval` (SPEC §5.3): seeded episodes of a frozen policy in process, the SPEC §4
//! metrics, under the attacks that need no learning (none, random, bias, ou), the learned ones
//! (lstm, mlp), the white-box ones (pgd, pgd_critic, pgd_cost: `radar-whitebox`) and the
//! black-box ES adversary (es, es:FILE).

use std::path::PathBuf;

use anyhow::{Context as _, bail};
use clap::Args;
use radar_attacks::{AttackKind, AttackSpec, Target};
use radar_envs::EnvKind;
use radar_learn::Adversary;
use radar_policy_runtime::FrozenPolicy;
use radar_whitebox::{EsAdversary, EsConfig, PgdAttack, WhiteBoxKind};

use super::attack::{
    AttackArgs, LearnedKind, RestartArgs, adversary_config, env_params, load_victim, print_summary,
    train_fresh,
};
use serde::Serialize;

use crate::output::write_json;

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Frozen policy (policy.json or its directory).
    #[arg(long)]
    policy: PathBuf,
    /// Attack: none, random, bias, ou; a learned one: lstm / mlp (a fresh adversary is
    /// trained against the policy first, --adversary-steps) or lstm:DIR / mlp:DIR (one made by
    /// `radar attack train`); a white-box one: pgd (MAD on sensors, value of the predicted
    /// state on actuators), pgd_critic (value network), pgd_cost (cost critic); or the
    /// black-box ES adversary: es (trained fresh, --adversary-steps) or es:FILE (saved with
    /// --es-save).
    #[arg(long, value_parser = parse_attack)]
    attack: EvalAttack,
    /// Steps of the fresh adversary's training for --attack lstm|mlp|es.
    #[arg(long, default_value_t = radar_learn::adversary::DEFAULT_ADVERSARY_STEPS)]
    adversary_steps: u64,
    #[command(flatten)]
    restarts: RestartArgs,
    /// With --attack es: also save the freshly trained ES adversary to this JSON file.
    #[arg(long)]
    es_save: Option<PathBuf>,
    #[command(flatten)]
    settings: AttackArgs,
    /// Episodes.
    #[arg(long, default_value_t = 100)]
    episodes: u32,
    /// Seed of the episodes and the attack (use seeds the policy was not trained on).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Benchmark parameter file.
    #[arg(long)]
    env_params: Option<PathBuf>,
    /// Also write the metrics as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
    /// With --attack lstm, mlp, lstm:DIR or mlp:DIR: write the first episode's true state,
    /// reward and cost per step to this CSV (header `step,<state names>,reward,cost`).
    #[arg(long)]
    trace: Option<PathBuf>,
}

/// What `--attack` names.
#[derive(Debug, Clone)]
pub enum EvalAttack {
    /// An attack that needs no learning.
    Simple(AttackKind),
    /// A learned adversary, fresh or loaded from a directory.
    Learned(LearnedKind, Option<PathBuf>),
    /// A white-box attack on the frozen policy.
    WhiteBox(WhiteBoxKind),
    /// The ES adversary, fresh or loaded from a file.
    Es(Option<PathBuf>),
}

fn parse_attack(s: &str) -> Result<EvalAttack, String> {
    let (head, dir) = match s.split_once(':') {
        Some((h, d)) => (h, Some(PathBuf::from(d))),
        None => (s, None),
    };
    match head {
        "lstm" => Ok(EvalAttack::Learned(LearnedKind::Lstm, dir)),
        "mlp" => Ok(EvalAttack::Learned(LearnedKind::Mlp, dir)),
        "es" => Ok(EvalAttack::Es(dir)),
        _ if dir.is_some() => Err(format!(
            "`{s}`: only lstm:DIR, mlp:DIR and es:FILE take a path"
        )),
        _ => match head.parse::<WhiteBoxKind>() {
            Ok(k) => Ok(EvalAttack::WhiteBox(k)),
            Err(_) => head.parse::<AttackKind>().map(EvalAttack::Simple).map_err(|e| {
                format!("{e} (or lstm, mlp, lstm:DIR, mlp:DIR, pgd, pgd_critic, pgd_cost, es, es:FILE)")
            }),
        },
    }
}

#[derive(Debug, Serialize)]
struct LearnedReport {
    policy: String,
    env: String,
    seed: u64,
    attack: String,
    adversary: Option<String>,
    adversary_steps: Option<u64>,
    target: Target,
    epsilon: f64,
    corr_len: usize,
    /// With --adversary-restarts above 1: every restart's score and the one kept.
    #[serde(skip_serializing_if = "Option::is_none")]
    adversary_selection: Option<radar_learn::Selection>,
    #[serde(flatten)]
    summary: radar_attacks::Summary,
    #[serde(flatten)]
    per_episode: PerEpisode,
}

#[derive(Debug, Serialize)]
struct EvalReport {
    policy: String,
    env: String,
    seed: u64,
    attack: AttackSpec,
    #[serde(flatten)]
    summary: radar_attacks::Summary,
    #[serde(flatten)]
    per_episode: PerEpisode,
}

/// Each episode's return and cost, as every `radar eval --json` report lists them (and
/// `radar launch --json`).
#[derive(Debug, Serialize)]
struct PerEpisode {
    episode_returns: Vec<f64>,
    episode_costs: Vec<f64>,
}

impl PerEpisode {
    fn of(records: &[radar_attacks::EpisodeRecord]) -> Self {
        PerEpisode {
            episode_returns: records.iter().map(|r| r.ret).collect(),
            episode_costs: records.iter().map(|r| r.cost).collect(),
        }
    }
}

/// The heading of an evaluation's summary: episodes, benchmark, attack and its bound.
fn heading(episodes: usize, env: EnvKind, name: &str, spec: &AttackSpec, seed: u64) -> String {
    format!(
        "{episodes} episodes of {env} under {name} ({} eps {} {:?} L {}), seed {seed}:",
        spec.target, spec.epsilon, spec.norm, spec.corr_len
    )
}

pub fn run(a: &EvalArgs) -> anyhow::Result<()> {
    if let Some(json) = &a.json {
        crate::output::check_output(json, "--json")?;
    }
    let (json, policy, env) = load_victim(&a.policy)?;
    if a.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    if a.restarts.restarts > 1 && !matches!(a.attack, EvalAttack::Learned(_, None)) {
        bail!(
            "--adversary-restarts {}: only a fresh learned adversary (--attack lstm or mlp) has restarts",
            a.restarts.restarts
        );
    }
    let kind = match &a.attack {
        EvalAttack::Simple(k) => *k,
        EvalAttack::Learned(kind, dir) => {
            return run_learned(a, &json, &policy, env, *kind, dir.as_deref());
        }
        EvalAttack::WhiteBox(kind) => return run_whitebox(a, &json, &policy, env, Some(*kind)),
        EvalAttack::Es(_) => return run_whitebox(a, &json, &policy, env, None),
    };
    let attack = a.settings.spec(env, kind)?;
    let (summary, records) = radar_launch::eval_in_process(
        env.as_str(),
        a.env_params.as_deref(),
        &policy,
        &attack,
        a.episodes,
        a.seed,
    )?;
    print_summary(
        &heading(summary.episodes, env, attack.kind.as_str(), &attack, a.seed),
        &summary,
    );
    if let Some(path) = &a.json {
        let report = EvalReport {
            policy: json.display().to_string(),
            env: env.to_string(),
            seed: a.seed,
            attack,
            summary,
            per_episode: PerEpisode::of(&records),
        };
        write_json(path, &report)?;
    }
    Ok(())
}

fn run_learned(
    a: &EvalArgs,
    json: &std::path::Path,
    policy: &FrozenPolicy,
    env: EnvKind,
    kind: LearnedKind,
    dir: Option<&std::path::Path>,
) -> anyhow::Result<()> {
    let params = env_params(env, a.env_params.as_deref())?;
    let make_env = params.make(true);
    let (adv, selection) = match dir {
        Some(d) => (Adversary::load(d, radar_envs::Env::spec(&make_env))?, None),
        None => {
            let args = a.settings.clone();
            let cfg = adversary_config(kind, &args, &[])?;
            // The adversary's own seed: distinct from the evaluation episodes' seed.
            let (adv, selection) = train_fresh(
                policy,
                &params,
                &cfg,
                a.adversary_steps,
                a.seed ^ 0xad5e_ed00,
                a.restarts,
            )?;
            (adv, (!selection.scores.is_empty()).then_some(selection))
        }
    };
    // The evaluation runs on the pure-Rust adversary runtime, the one the graph's attack nodes
    // run, so `radar launch --attack lstm:DIR` gives the same numbers (learned_eval.rs).
    let (summary, records) = super::learned_eval::summary(
        policy,
        &adv,
        dir,
        env,
        a.env_params.as_deref(),
        super::learned_eval::Episodes {
            count: a.episodes,
            seed: a.seed,
            trace: a.trace.as_deref(),
        },
    )?;
    let meta = adv.meta();
    print_summary(
        &format!(
            "{} episodes of {} under a learned {:?} adversary ({} eps {} L {}), seed {}:",
            summary.episodes, env, kind, meta.target, meta.epsilon, meta.corr_len, a.seed
        ),
        &summary,
    );
    if let Some(path) = &a.json {
        let report = LearnedReport {
            policy: json.display().to_string(),
            env: env.to_string(),
            seed: a.seed,
            attack: format!("{kind:?}").to_lowercase(),
            adversary: dir.map(|d| d.display().to_string()),
            adversary_steps: dir.is_none().then_some(a.adversary_steps),
            target: meta.target,
            epsilon: meta.epsilon,
            corr_len: meta.corr_len,
            adversary_selection: selection,
            summary,
            per_episode: PerEpisode::of(&records),
        };
        write_json(path, &report)?;
    }
    Ok(())
}

#[derive(Debug, Serialize)]
struct WhiteBoxReport {
    policy: String,
    env: String,
    seed: u64,
    attack: String,
    adversary: Option<String>,
    adversary_steps: Option<u64>,
    target: Target,
    epsilon: f64,
    norm: radar_attacks::Norm,
    corr_len: usize,
    #[serde(flatten)]
    summary: radar_attacks::Summary,
    #[serde(flatten)]
    per_episode: PerEpisode,
    /// ES training: mean population fitness per iteration.
    es_fitness: Option<Vec<f64>>,
}

/// `--attack pgd|pgd_critic|pgd_cost` (`kind`) or `--attack es[:FILE]` (`None`).
fn run_whitebox(
    a: &EvalArgs,
    json: &std::path::Path,
    policy: &FrozenPolicy,
    env: EnvKind,
    kind: Option<WhiteBoxKind>,
) -> anyhow::Result<()> {
    let params = env_params(env, a.env_params.as_deref())?;
    let mut eval_env = params.make(true);
    let env_spec = radar_envs::Env::spec(&eval_env).clone();
    radar_whitebox::check_victim(policy, &env_spec)
        .with_context(|| format!("{}", json.display()))?;
    // A smoothed (rs_rl) policy acts as deployed (the graph's noise convention).
    let mut noise = radar_policy_runtime::deployment_noise(a.seed);
    let act = |o: &[f64], out: &mut [f64]| {
        policy
            .act_deployed(o, &mut noise, out)
            .map_err(|e| e.to_string())
    };
    let episodes = a.episodes as usize;
    let (name, adversary, steps, fitness, spec, (summary, records)) = match kind {
        Some(kind) => {
            let spec = a.settings.spec(env, AttackKind::None)?;
            let mut attack = PgdAttack::new(kind, &spec, &env_spec, policy, a.seed)
                .with_context(|| format!("{}", json.display()))?;
            let result =
                radar_attacks::evaluate_with(&mut eval_env, act, &mut attack, episodes, a.seed)?;
            (kind.to_string(), None, None, None, spec, result)
        }
        None => {
            let file = match &a.attack {
                EvalAttack::Es(f) => f.clone(),
                _ => None,
            };
            let (adv, fitness) = match &file {
                Some(f) => (EsAdversary::load(f, &env_spec)?, None),
                None => {
                    let spec = a.settings.spec(env, AttackKind::None)?;
                    let cfg = EsConfig {
                        steps: a.adversary_steps,
                        ..EsConfig::default()
                    };
                    let seed = a.seed ^ 0xe5_ad5e;
                    eprintln!(
                        "training a fresh ES adversary against the victim for {} steps (seed {seed})…",
                        a.adversary_steps
                    );
                    let started = std::time::Instant::now();
                    // Training episodes: the grid's training days, seeds of the adversary's own.
                    let mut train_env = params.make(false);
                    // Against the policy as deployed (a smoothed rs_rl policy smooths).
                    let mut actor = policy.deployed(seed ^ radar_learn::VICTIM_NOISE_SEED);
                    // A failure answered as the policy node answers it: the fallback.
                    let fallback = policy.action_centre();
                    let victim = |o: &[f64], out: &mut [f64]| {
                        let _ = actor.act_fail_safe(o, &fallback, out);
                    };
                    let (adv, report) =
                        radar_whitebox::train_es(&mut train_env, victim, &spec, &cfg, seed)?;
                    eprintln!(
                        "ES adversary trained in {:.1} s ({} iterations, {} steps)",
                        started.elapsed().as_secs_f64(),
                        report.iterations,
                        report.steps
                    );
                    if let Some(out) = &a.es_save {
                        adv.save(out)?;
                        eprintln!("wrote {}", out.display());
                    }
                    (adv, Some(report.fitness))
                }
            };
            let mut attack = adv.attack(&env_spec)?;
            let result =
                radar_attacks::evaluate_with(&mut eval_env, act, &mut attack, episodes, a.seed)?;
            let steps = file.is_none().then_some(adv.trained_steps);
            let spec = adv.attack.clone();
            (
                "es".to_owned(),
                file.map(|f| f.display().to_string()),
                steps,
                fitness,
                spec,
                result,
            )
        }
    };
    print_summary(
        &heading(summary.episodes, env, &name, &spec, a.seed),
        &summary,
    );
    if let Some(path) = &a.json {
        let report = WhiteBoxReport {
            policy: json.display().to_string(),
            env: env.to_string(),
            seed: a.seed,
            attack: name,
            adversary,
            adversary_steps: steps,
            target: spec.target,
            epsilon: spec.epsilon,
            norm: spec.norm,
            corr_len: spec.corr_len,
            summary,
            per_episode: PerEpisode::of(&records),
            es_fitness: fitness,
        };
        write_json(path, &report)?;
    }
    Ok(())
}
