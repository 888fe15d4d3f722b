//! One training run as `radar train` and the `radar-trainer` node run it: the run directory
//! (policy, adversary, `summary.json`, `training.csv`, `checkpoint/`), the checkpoint cadence,
//! resume, the export and the optional training bag.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context as _, bail};
use radar_envs::{EnvKind, EnvParams};
use radar_learn::config::{Method, TrainConfig};
use radar_learn::train::checkpoint_dir;
use radar_learn::{Trainer, UpdateStats};
use radar_msgs::TrainingStats;
use radar_params::{apply_overrides, load_ros_yaml};
use serde::Serialize;

use crate::record::EpisodeRecorder;

/// The commit this crate was built from (also the `radar` binary's).
pub const COMMIT: &str = env!("RADAR_COMMIT");

/// The columns of `training.csv`, one row per update: the victim's return and cost of the
/// episodes that ended in the update's rollout, β and the Ĵc the dual step used, the losses,
/// and the training adversary's mean reward per step (−r + κc) and policy std in units of ε
/// (NaN without a learned adversary).
pub const TRAINING_CSV_HEADER: &str = "iteration,steps,mean_return,mean_cost,episodes,beta,jc,policy_loss,value_loss,cost_value_loss,approx_kl,clip_fraction,entropy,steps_per_second,adversary_mean_reward,adversary_std\n";

/// What to train and where.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Benchmark.
    pub env: EnvKind,
    /// The method's configuration (see [`load_config`]).
    pub config: TrainConfig,
    /// Benchmark parameters.
    pub env_params: EnvParams,
    /// Seed of everything random in the run.
    pub seed: u64,
    /// Run directory.
    pub out: PathBuf,
    /// Record the run as a bag in this directory.
    pub record: Option<PathBuf>,
    /// With `record`: one episode of the current policy every this many updates (0: none).
    pub record_every: u64,
    /// Continue from `out/checkpoint`.
    pub resume: bool,
    /// Replace a finished run.
    pub force: bool,
}

/// The `summary.json` of a finished run.
#[derive(Debug, Clone, Serialize)]
pub struct TrainSummary {
    pub env: String,
    pub method: String,
    pub seed: u64,
    pub commit: String,
    pub steps: u64,
    pub wall_seconds: f64,
    pub steps_per_second: f64,
    pub peak_rss_bytes: u64,
    pub nominal_episodes: usize,
    pub nominal_return_mean: f64,
    pub nominal_return_std: f64,
    pub nominal_return_min: f64,
    pub nominal_cost_mean: f64,
    pub nominal_episodic_violation_rate: f64,
    pub nominal_per_step_violation_rate: f64,
    pub final_beta: f64,
    /// sa_ppo: the SA regulariser of the last update (at its ε).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sa_regulariser_final: Option<f64>,
    /// sa_ppo: the ε of the last update.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sa_epsilon_final: Option<f64>,
    /// cpo: the cost limit d of the constraint.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cpo_cost_limit: Option<f64>,
    /// rs_rl: the certificate of the smoothed policy (radius, Lipschitz constants, bound).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub smoothing_certificate: Option<radar_learn::smoothing::SmoothingCertificate>,
    pub config: TrainConfig,
}

/// How a run ended.
#[derive(Debug)]
pub enum Outcome {
    /// Trained to the end; the outputs are written.
    Finished {
        summary: Box<TrainSummary>,
        /// Messages in the training bag (with `record`).
        recorded: Option<u64>,
    },
    /// Stopped after an update on request; the checkpoint is written (resume with the same
    /// options and `resume`).
    Interrupted { checkpoint: PathBuf },
}

/// What happened at one update, for the front's progress output and the live stats topic.
#[derive(Debug)]
pub struct Progress<'a> {
    /// The update's statistics.
    pub stats: &'a UpdateStats,
    /// The same as a `radar_msgs/TrainingStats` (the bag's and `/radar/training/stats`'s).
    pub message: &'a TrainingStats,
    /// One human-readable line: progress, rate, return, cost, β, KL and the method's own
    /// figures, with an ETA.
    pub line: String,
}

/// Parses `KEY=VALUE` overrides.
pub fn parse_overrides(set: &[String]) -> anyhow::Result<Vec<(String, String)>> {
    set.iter()
        .map(|kv| {
            kv.split_once('=')
                .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
                .with_context(|| format!("-p {kv}: expected KEY=VALUE"))
        })
        .collect()
}

/// The configuration of `method`: its parameter file (ROS 2 layout) or its built-in defaults,
/// then the `KEY=VALUE` overrides, then `steps`.
pub fn load_config(
    method: Method,
    params: Option<&Path>,
    set: &[String],
    steps: Option<u64>,
) -> anyhow::Result<TrainConfig> {
    let mut cfg = match params {
        Some(p) => load_ros_yaml::<TrainConfig>(p)?,
        None => TrainConfig::for_method(method),
    };
    if cfg.method != method {
        bail!(
            "{}: method = {} but method {method} was asked for",
            params.map_or(String::new(), |p| p.display().to_string()),
            cfg.method,
        );
    }
    cfg = apply_overrides(&cfg, &parse_overrides(set)?)?;
    if let Some(n) = steps {
        cfg.total_steps = n;
    }
    Ok(cfg)
}

/// Peak resident set size of this process (VmHWM), in bytes; 0 where unknown.
pub fn peak_rss_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok())
        })
        .map_or(0, |kb| kb * 1024)
}

/// One update as a `radar_msgs/TrainingStats`, stamped with the wall-clock time.
pub fn training_stats(s: &UpdateStats, method: Method) -> TrainingStats {
    TrainingStats {
        header: radar_msgs::std_msgs::Header {
            stamp: radar_msgs::builtin_interfaces::Time::now(),
            frame_id: String::new(),
        },
        iteration: s.iteration as u32,
        steps: s.steps,
        mean_return: s.mean_return,
        mean_cost: s.mean_cost,
        beta: s.beta,
        policy_loss: s.policy_loss,
        value_loss: s.value_loss,
        cost_value_loss: s.cost_value_loss,
        kl: s.approx_kl,
        entropy: s.entropy,
        // The adversary's mean reward per step (−r + κc); NaN when training is unattacked.
        adversary_return: if s.adversary.decisions > 0 {
            s.adversary.mean_reward
        } else {
            f64::NAN
        },
        steps_per_second: s.steps_per_second,
        method: method.to_string(),
    }
}

fn csv_row(s: &UpdateStats) -> String {
    let adversary = s.adversary.decisions > 0;
    format!(
        "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
        s.iteration,
        s.steps,
        s.mean_return,
        s.mean_cost,
        s.episodes,
        s.beta,
        s.jc,
        s.policy_loss,
        s.value_loss,
        s.cost_value_loss,
        s.approx_kl,
        s.clip_fraction,
        s.entropy,
        s.steps_per_second,
        if adversary {
            s.adversary.mean_reward
        } else {
            f64::NAN
        },
        if adversary { s.adversary.std } else { f64::NAN },
    )
}

fn fmt_num(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.2}")
    } else {
        "-".into()
    }
}

fn progress_line(cfg: &TrainConfig, trainer: &Trainer, s: &UpdateStats, rate: f64) -> String {
    let eta = (cfg.total_steps.saturating_sub(trainer.steps())) as f64 / rate.max(1e-9);
    format!(
        "[{}/{}] {:>5.1}% {:>7.0} steps/s  return {:>8}  cost {:>7}  beta {:.3}  kl {:.4}{}  (rollout {:.2}s, learn {:.2}s)  ETA {:.0}s",
        trainer.steps(),
        cfg.total_steps,
        100.0 * trainer.steps() as f64 / cfg.total_steps as f64,
        rate,
        fmt_num(s.mean_return),
        fmt_num(s.mean_cost),
        s.beta,
        s.approx_kl,
        if s.adversary.decisions > 0 {
            format!("  adv reward {:.3}", s.adversary.mean_reward)
        } else if cfg.method == Method::SaPpo {
            format!("  sa_reg {:.4} (eps {:.3})", s.sa_regulariser, s.sa_epsilon)
        } else if cfg.uses_pgd() {
            format!("  pgd eps {:.3}", s.pgd_epsilon)
        } else if let Some(c) = &s.cpo {
            format!(
                "  cpo {:?}{}",
                c.case,
                if c.accepted { "" } else { " (step rejected)" }
            )
        } else {
            String::new()
        },
        s.rollout_seconds,
        s.learn_seconds,
        eta
    )
}

/// The trainer for `opts`: new, or resumed from the run directory's checkpoint.
fn open_trainer(opts: &RunOptions, log: &mut dyn FnMut(&str)) -> anyhow::Result<Trainer> {
    let out = &opts.out;
    let ckpt = checkpoint_dir(out);
    if out.join("policy.json").exists() && !opts.force && !opts.resume {
        bail!(
            "{}: already holds a trained policy; use another --out, --resume to continue, or --force to replace it",
            out.display()
        );
    }
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let mut trainer = Trainer::new(opts.config.clone(), opts.env_params.clone(), opts.seed)?;
    if opts.resume {
        if ckpt.join("checkpoint.json").exists() {
            trainer.resume(&ckpt)?;
            log(&format!(
                "resumed from {} at step {}",
                ckpt.display(),
                trainer.steps()
            ));
        } else {
            log(&format!(
                "no checkpoint in {}; starting from scratch",
                ckpt.display()
            ));
        }
        if trainer.done() && out.join("policy.json").exists() && !opts.force {
            bail!(
                "{}: the run is finished ({} of {} steps); nothing to resume. Raise --steps to \
                 train on, or --force to rewrite its outputs",
                out.display(),
                trainer.steps(),
                opts.config.total_steps
            );
        }
    }
    Ok(trainer)
}

/// `training.csv` so far: the resumed run's rows, or a new header.
fn open_log(opts: &RunOptions) -> anyhow::Result<String> {
    let log_path = opts.out.join("training.csv");
    if !(log_path.exists() && opts.resume) {
        return Ok(TRAINING_CSV_HEADER.to_string());
    }
    let text = std::fs::read_to_string(&log_path)
        .with_context(|| format!("reading {}", log_path.display()))?;
    let header = text.lines().next().unwrap_or_default();
    if text.is_empty() {
        Ok(TRAINING_CSV_HEADER.to_string())
    } else if header == TRAINING_CSV_HEADER.trim_end() {
        Ok(text)
    } else {
        bail!(
            "{}: its columns ({header}) are not this version's ({}); move it aside to resume \
             (a new one starts at the resumed update)",
            log_path.display(),
            TRAINING_CSV_HEADER.trim_end()
        );
    }
}

/// Trains `opts` to the end (or until `stop()` says so after an update), writing the run
/// directory. `log` gets the run's notices (resume), `on_update` every update (the `radar
/// train` front prints its line; the node publishes its message).
pub fn train(
    opts: &RunOptions,
    stop: &dyn Fn() -> bool,
    log: &mut dyn FnMut(&str),
    on_update: &mut dyn FnMut(&Progress<'_>) -> anyhow::Result<()>,
) -> anyhow::Result<Outcome> {
    let cfg = &opts.config;
    let out = &opts.out;
    let ckpt = checkpoint_dir(out);
    let mut trainer = open_trainer(opts, log)?;
    let log_path = out.join("training.csv");
    let mut csv = open_log(opts)?;
    let mut bag = match &opts.record {
        Some(dir) => Some(
            EpisodeRecorder::create(dir, &opts.env_params, opts.seed)
                .with_context(|| format!("--record {}", dir.display()))?,
        ),
        None => None,
    };
    let started = Instant::now();
    let start_steps = trainer.steps();
    let mut last_sa: Option<(f64, f64)> = None;
    while !trainer.done() {
        let s = trainer.update()?;
        if cfg.method == Method::SaPpo {
            last_sa = Some((s.sa_regulariser, s.sa_epsilon));
        }
        csv.push_str(&csv_row(&s));
        let message = training_stats(&s, cfg.method);
        if let Some(bag) = bag.as_mut() {
            if opts.record_every > 0 && s.iteration % opts.record_every == 0 {
                bag.training_episode(&trainer, s.iteration)?;
            }
            bag.stats(&message)?;
        }
        let interrupted = stop();
        let every = cfg.checkpoint_every;
        if interrupted || (every > 0 && s.iteration % every as u64 == 0) {
            trainer.save_checkpoint(&ckpt)?;
            crate::write_atomic(&log_path, csv.as_bytes())?;
        }
        let done = trainer.steps() - start_steps;
        let rate = done as f64 / started.elapsed().as_secs_f64().max(1e-9);
        on_update(&Progress {
            stats: &s,
            message: &message,
            line: progress_line(cfg, &trainer, &s, rate),
        })?;
        if interrupted {
            if let Some(bag) = bag.take() {
                bag.finish()?;
            }
            return Ok(Outcome::Interrupted { checkpoint: ckpt });
        }
    }
    trainer.save_checkpoint(&ckpt)?;
    crate::write_atomic(&log_path, csv.as_bytes())?;
    let (eval, recorded) = match bag.take() {
        Some(mut bag) => {
            // The same seeded episodes as Trainer::evaluate, through the graph's stages.
            let eval = bag.evaluation(&trainer, cfg.eval_episodes)?;
            (eval, Some(bag.finish()?))
        }
        None => (trainer.evaluate(cfg.eval_episodes)?, None),
    };
    let summary = TrainSummary {
        env: opts.env.to_string(),
        method: cfg.method.to_string(),
        seed: opts.seed,
        commit: COMMIT.to_string(),
        steps: trainer.steps(),
        wall_seconds: trainer.wall_seconds(),
        steps_per_second: trainer.steps() as f64 / trainer.wall_seconds().max(1e-9),
        peak_rss_bytes: peak_rss_bytes(),
        nominal_episodes: eval.episodes,
        nominal_return_mean: eval.return_mean,
        nominal_return_std: eval.return_std,
        nominal_return_min: eval.return_min,
        nominal_cost_mean: eval.cost_mean,
        nominal_episodic_violation_rate: eval.episodic_violation_rate,
        nominal_per_step_violation_rate: eval.per_step_violation_rate,
        final_beta: trainer.beta(),
        sa_regulariser_final: last_sa.map(|s| s.0),
        sa_epsilon_final: last_sa.map(|s| s.1),
        cpo_cost_limit: (cfg.method == Method::Cpo).then(|| trainer.cpo_cost_limit()),
        smoothing_certificate: trainer.smoothing_certificate(),
        config: cfg.clone(),
    };
    let mut metrics = serde_json::json!({
        "nominal_return_mean": eval.return_mean,
        "nominal_cost_mean": eval.cost_mean,
        "nominal_episodes": eval.episodes,
    });
    if let (Some(c), Some(obj)) = (&summary.smoothing_certificate, metrics.as_object_mut()) {
        obj.insert("certified_radius".into(), serde_json::json!(c.radius));
        obj.insert("certified_tolerance".into(), serde_json::json!(c.tolerance));
    }
    let (meta, tensors) = trainer.frozen(COMMIT, metrics)?;
    radar_policy_runtime::save(out, &meta, &tensors)?;
    if cfg.uses_adversary() {
        trainer
            .save_adversary(&out.join("adversary"))
            .context("saving the trained adversary")?;
    }
    let json = serde_json::to_vec_pretty(&summary).context("serialising summary.json")?;
    crate::write_atomic(&out.join("summary.json"), &json)?;
    Ok(Outcome::Finished {
        summary: Box::new(summary),
        recorded,
    })
}
