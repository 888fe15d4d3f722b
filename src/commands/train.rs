//! `radar train` (SPEC §5.3) and `radar policy info`.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::{Context as _, bail};
use clap::{Args, Subcommand};
use radar_envs::EnvParams;
use radar_envs::{Env as _, EnvKind};
use radar_learn::Trainer;
use radar_learn::config::{Method, TrainConfig};
use radar_learn::train::checkpoint_dir;
use radar_params::{apply_overrides, load_ros_yaml};
use radar_policy_runtime::FrozenPolicy;
use serde::Serialize;

use crate::output::{write_atomic, write_json};

/// The columns of `training.csv`, one row per update: the victim's return and cost of the
/// episodes that ended in the update's rollout, β and the Ĵc the dual step used, the losses,
/// and the training adversary's mean reward per step (−r + κc) and policy std in units of ε
/// (NaN without a learned adversary).
pub const TRAINING_CSV_HEADER: &str = "iteration,steps,mean_return,mean_cost,episodes,beta,jc,policy_loss,value_loss,cost_value_loss,approx_kl,clip_fraction,entropy,steps_per_second,adversary_mean_reward,adversary_std\n";

/// The commit this binary was built from.
pub const COMMIT: &str = env!("RADAR_COMMIT");

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Benchmark: lane_keeping or voltage_control.
    #[arg(long)]
    env: EnvKind,
    /// Method: ppo, ppo_lag, pgd_at, rarl, rsrl, radar, radar_step, cpo, sa_ppo or rs_rl.
    #[arg(long, value_parser = parse_method)]
    method: Method,
    /// Environment steps (overrides total_steps).
    #[arg(long)]
    steps: Option<u64>,
    /// Seed of everything random in the run.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Method parameter file (ROS 2 layout, e.g. params/methods/ppo.yaml); default: the
    /// built-in defaults of the method (the same values).
    #[arg(long)]
    params: Option<PathBuf>,
    /// Benchmark parameter file (e.g. params/lane_keeping.yaml); default: SPEC values.
    #[arg(long)]
    env_params: Option<PathBuf>,
    /// Override one training parameter, e.g. `-p lr=1e-4 -p lagrangian.schedule=fixed:0.1`.
    #[arg(short = 'p', value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Output directory: policy.json, policy.safetensors, summary.json, training.csv and
    /// checkpoint/.
    #[arg(long)]
    out: PathBuf,
    /// Record the run as a rosbag2 MCAP bag in DIR (open it in Foxglove or `radar bag echo`):
    /// radar_msgs/TrainingStats on /radar/training/stats after every update, one episode of
    /// the current policy every --record-every updates and the final evaluation episodes, on
    /// the live graph's topics with sim-time stamps.
    #[arg(long, value_name = "DIR")]
    record: Option<PathBuf>,
    /// With --record: record one episode of the current policy every K updates (0: none).
    #[arg(long, value_name = "K", default_value_t = 10, requires = "record")]
    record_every: u64,
    /// Continue from OUT/checkpoint (same config and seed).
    #[arg(long)]
    resume: bool,
    /// Replace a finished run in OUT.
    #[arg(long)]
    force: bool,
    /// No progress lines.
    #[arg(long, short)]
    quiet: bool,
}

fn parse_method(s: &str) -> Result<Method, String> {
    s.parse()
}

#[derive(Debug, Subcommand)]
pub enum PolicyCommand {
    /// Describe a frozen policy (policy.json or its directory): benchmark, method, sizes,
    /// layers, normalisation, provenance and metrics.
    Info {
        /// policy.json, or the directory holding it.
        file: PathBuf,
    },
    /// Write a benchmark's built-in controller (lane keeping: the tuned linear state feedback;
    /// voltage control: the droop controller) as a frozen policy, one linear layer, so every
    /// attack and tool that takes a policy (`radar eval`, `radar launch`, the bench scripts)
    /// takes it too.
    Builtin {
        /// Benchmark: lane_keeping or voltage_control.
        #[arg(long)]
        env: EnvKind,
        /// Output directory (policy.json, policy.safetensors).
        #[arg(long)]
        out: PathBuf,
    },
}

/// The built-in controller of `env` as a frozen policy: one identity layer on the raw
/// observation (normaliser mean 0, std 1), its output clipped to the action range as every
/// frozen policy's is — the controller's own law, with f32 weights.
pub fn builtin_policy(
    env: EnvKind,
) -> anyhow::Result<(
    radar_policy_runtime::PolicyMeta,
    radar_policy_runtime::TensorMap,
)> {
    use radar_policy_runtime::{Activation, Tensor, linear_policy};
    let spec = EnvParams::defaults(env).make(true).spec().clone();
    let (od, ad) = (spec.obs_dim, spec.act_dim);
    let mut w = vec![0f32; ad * od];
    let mut b = vec![0f32; ad];
    let (method, law) = match env {
        EnvKind::LaneKeeping => {
            let c = radar_envs::controllers::LaneLinear::default();
            w[0] = -c.k_y as f32;
            w[1] = -c.k_psi as f32;
            (
                "builtin_linear",
                serde_json::json!({"k_y": c.k_y, "k_psi": c.k_psi}),
            )
        }
        EnvKind::VoltageControl => {
            let c = radar_envs::controllers::GridDroop::default();
            let buses = radar_envs::controllers::GridDroop::LOAD_BUSES;
            for k in 0..ad {
                for &bus in &buses {
                    w[k * od + bus] = (-c.gain / buses.len() as f64) as f32;
                }
                b[k] = (c.base + c.gain) as f32;
            }
            (
                "builtin_droop",
                serde_json::json!({"base": c.base, "gain": c.gain}),
            )
        }
    };
    let (mut meta, tensors) = linear_policy(
        env.as_str(),
        method,
        Tensor::new(vec![ad, od], w)?,
        b,
        Activation::Identity,
        1e9,
        (&spec.action_low, &spec.action_high),
    );
    meta.config = law;
    meta.commit = COMMIT.to_string();
    Ok((meta, tensors))
}

#[derive(Debug, Serialize)]
struct TrainSummary {
    env: String,
    method: String,
    seed: u64,
    commit: String,
    steps: u64,
    wall_seconds: f64,
    steps_per_second: f64,
    peak_rss_bytes: u64,
    nominal_episodes: usize,
    nominal_return_mean: f64,
    nominal_return_std: f64,
    nominal_return_min: f64,
    nominal_cost_mean: f64,
    nominal_episodic_violation_rate: f64,
    nominal_per_step_violation_rate: f64,
    final_beta: f64,
    /// sa_ppo: the SA regulariser of the last update (at its ε).
    #[serde(skip_serializing_if = "Option::is_none")]
    sa_regulariser_final: Option<f64>,
    /// sa_ppo: the ε of the last update.
    #[serde(skip_serializing_if = "Option::is_none")]
    sa_epsilon_final: Option<f64>,
    /// cpo: the cost limit d of the constraint.
    #[serde(skip_serializing_if = "Option::is_none")]
    cpo_cost_limit: Option<f64>,
    /// rs_rl: the certificate of the smoothed policy (radius, Lipschitz constants, bound).
    #[serde(skip_serializing_if = "Option::is_none")]
    smoothing_certificate: Option<radar_learn::smoothing::SmoothingCertificate>,
    config: TrainConfig,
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

pub fn parse_overrides(set: &[String]) -> anyhow::Result<Vec<(String, String)>> {
    set.iter()
        .map(|kv| {
            kv.split_once('=')
                .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
                .with_context(|| format!("-p {kv}: expected KEY=VALUE"))
        })
        .collect()
}

fn load_config(a: &TrainArgs) -> anyhow::Result<TrainConfig> {
    let mut cfg = match &a.params {
        Some(p) => load_ros_yaml::<TrainConfig>(p)?,
        None => TrainConfig::for_method(a.method),
    };
    if cfg.method != a.method {
        bail!(
            "{}: method = {} but --method {} was given",
            a.params
                .as_deref()
                .map_or("".into(), |p| p.display().to_string()),
            cfg.method,
            a.method
        );
    }
    cfg = apply_overrides(&cfg, &parse_overrides(&a.set)?)?;
    if let Some(n) = a.steps {
        cfg.total_steps = n;
    }
    Ok(cfg)
}

fn fmt_num(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.2}")
    } else {
        "-".into()
    }
}

pub fn run_train(a: &TrainArgs) -> anyhow::Result<()> {
    let cfg = load_config(a)?;
    let env_params = EnvParams::load(a.env, a.env_params.as_deref())?;
    let out = &a.out;
    let ckpt = checkpoint_dir(out);
    if out.join("policy.json").exists() && !a.force && !a.resume {
        bail!(
            "{}: already holds a trained policy; use another --out, --resume to continue, or --force to replace it",
            out.display()
        );
    }
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let mut trainer = Trainer::new(cfg.clone(), env_params.clone(), a.seed)?;
    if a.resume {
        if ckpt.join("checkpoint.json").exists() {
            trainer.resume(&ckpt)?;
            if !a.quiet {
                eprintln!(
                    "resumed from {} at step {}",
                    ckpt.display(),
                    trainer.steps()
                );
            }
        } else if !a.quiet {
            eprintln!("no checkpoint in {}; starting from scratch", ckpt.display());
        }
        if trainer.done() && out.join("policy.json").exists() && !a.force {
            bail!(
                "{}: the run is finished ({} of {} steps); nothing to resume. Raise --steps to \
                 train on, or --force to rewrite its outputs",
                out.display(),
                trainer.steps(),
                cfg.total_steps
            );
        }
    }
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        // A second signal while finishing the update kills the process the usual way.
        let _ = ctrlc::set_handler(move || {
            if stop.swap(true, Ordering::SeqCst) {
                std::process::exit(130);
            }
        });
    }
    let log_path = out.join("training.csv");
    let mut log = if log_path.exists() && a.resume {
        let text = std::fs::read_to_string(&log_path)
            .with_context(|| format!("reading {}", log_path.display()))?;
        let header = text.lines().next().unwrap_or_default();
        if text.is_empty() {
            TRAINING_CSV_HEADER.to_string()
        } else if header == TRAINING_CSV_HEADER.trim_end() {
            text
        } else {
            bail!(
                "{}: its columns ({header}) are not this version's ({}); move it aside \
                 to resume (a new one starts at the resumed update)",
                log_path.display(),
                TRAINING_CSV_HEADER.trim_end()
            );
        }
    } else {
        TRAINING_CSV_HEADER.to_string()
    };
    let mut bag = match &a.record {
        Some(dir) => Some(
            EpisodeRecorder::create(dir, &env_params, a.seed)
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
        let adversary = s.adversary.decisions > 0;
        log.push_str(&format!(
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
        ));
        if let Some(bag) = bag.as_mut() {
            if a.record_every > 0 && s.iteration % a.record_every == 0 {
                bag.training_episode(&trainer, s.iteration)?;
            }
            bag.stats(&s, cfg.method)?;
        }
        let every = cfg.checkpoint_every;
        let interrupted = stop.load(Ordering::SeqCst);
        if interrupted || (every > 0 && s.iteration % every as u64 == 0) {
            trainer.save_checkpoint(&ckpt)?;
            write_atomic(&log_path, log.as_bytes())?;
        }
        if !a.quiet {
            let done = trainer.steps() - start_steps;
            let rate = done as f64 / started.elapsed().as_secs_f64().max(1e-9);
            let eta = (cfg.total_steps.saturating_sub(trainer.steps())) as f64 / rate.max(1e-9);
            eprintln!(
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
            );
        }
        if interrupted {
            if let Some(bag) = bag.take() {
                bag.finish()?;
            }
            eprintln!(
                "interrupted: checkpoint written to {}; continue with the same command plus --resume",
                ckpt.display()
            );
            std::process::exit(130);
        }
    }
    trainer.save_checkpoint(&ckpt)?;
    write_atomic(&log_path, log.as_bytes())?;
    let eval = match bag.take() {
        Some(mut bag) => {
            // The same seeded episodes as Trainer::evaluate, observed step by step.
            let eval = bag.evaluation(&trainer, cfg.eval_episodes)?;
            let count = bag.finish()?;
            if !a.quiet {
                eprintln!("recorded {count} messages");
            }
            eval
        }
        None => trainer.evaluate(cfg.eval_episodes)?,
    };
    let summary = TrainSummary {
        env: a.env.to_string(),
        method: cfg.method.to_string(),
        seed: a.seed,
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
    write_json(&out.join("summary.json"), &summary)?;
    println!(
        "trained {} on {} for {} steps in {:.1} s ({:.0} steps/s); nominal return {:.2} ± {:.2}, cost {:.2} over {} episodes",
        cfg.method,
        a.env,
        summary.steps,
        summary.wall_seconds,
        summary.steps_per_second,
        eval.return_mean,
        eval.return_std,
        eval.cost_mean,
        eval.episodes
    );
    println!("wrote {}", out.display());
    Ok(())
}

fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// `radar train --record`: the training bag. One timeline, sim time like the graph's sim
/// node: the recorded episodes follow each other (step `k` of the `n`-th recorded step is at
/// `n · dt`), and each TrainingStats is logged at the sim time reached when it was computed
/// (its header stamp is the wall-clock time).
struct EpisodeRecorder {
    bag: radar_bags::BagWriter,
    env_params: EnvParams,
    seed: u64,
    /// The benchmark's time step, s.
    dt: f64,
    /// Steps recorded so far (the sim clock, in steps of dt).
    steps: u64,
    /// Episodes recorded so far (each gets the next episode number).
    episodes: u32,
}

/// Running totals of the episode being recorded (what the safety monitor sums).
#[derive(Default)]
struct Totals {
    ret: f64,
    cost: f64,
    violating: u32,
    collapsed: u32,
    steps: u32,
}

impl EpisodeRecorder {
    fn create(dir: &Path, env_params: &EnvParams, seed: u64) -> anyhow::Result<Self> {
        let mut bag = radar_bags::BagWriter::create(dir, radar_bags::WriterOptions::default())?;
        use radar_bags::TopicSpec;
        use radar_msgs::topics as t;
        for spec in [
            TopicSpec::from_topic(&t::TRAINING_STATS),
            TopicSpec::from_topic(&t::SENSOR_RAW),
            TopicSpec::from_topic(&t::SENSOR_ATTACKED),
            TopicSpec::from_topic(&t::ATTACK_SENSOR),
            TopicSpec::from_topic(&t::CMD_RAW),
            TopicSpec::from_topic(&t::CMD_ATTACKED),
            TopicSpec::from_topic(&t::ATTACK_ACTUATOR),
            TopicSpec::from_topic(&t::STATE),
            TopicSpec::from_topic(&t::EPISODE),
            TopicSpec::from_topic(&t::CLOCK),
        ] {
            bag.add_topic(spec)?;
        }
        Ok(Self {
            bag,
            env_params: env_params.clone(),
            seed,
            dt: env_params.make(false).spec().dt,
            steps: 0,
            episodes: 0,
        })
    }

    /// The current sim time in ns.
    fn sim_ns(&self) -> u64 {
        (self.steps as f64 * self.dt * 1e9).round() as u64
    }

    /// Training statistics of one update, at the current sim time.
    fn stats(&mut self, s: &radar_learn::UpdateStats, method: Method) -> anyhow::Result<()> {
        let t = self.sim_ns();
        let msg = radar_msgs::TrainingStats {
            header: radar_msgs::std_msgs::Header {
                stamp: radar_msgs::builtin_interfaces::Time::from_nanos(now_ns() as i64),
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
        };
        self.bag
            .write(radar_msgs::topics::TRAINING_STATS.name(), &msg, t, t)
            .context("recording training statistics")?;
        Ok(())
    }

    /// One nominal episode of the trainer's current policy (its frozen snapshot), seeded by
    /// the training seed and `iteration`; training itself is untouched.
    fn training_episode(&mut self, trainer: &Trainer, iteration: u64) -> anyhow::Result<()> {
        let seed = self
            .seed
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(iteration);
        self.episodes_of(trainer, 1, false, seed)
            .with_context(|| format!("recording a training episode after update {iteration}"))?;
        Ok(())
    }

    /// The final evaluation: exactly `Trainer::evaluate`'s episodes (evaluation seeds and
    /// environment), recorded; returns their summary.
    fn evaluation(
        &mut self,
        trainer: &Trainer,
        episodes: usize,
    ) -> anyhow::Result<radar_attacks::Summary> {
        let seed = self.seed + radar_learn::train::EVAL_SEED_OFFSET;
        self.episodes_of(trainer, episodes, true, seed)
            .context("recording the final evaluation")
    }

    fn episodes_of(
        &mut self,
        trainer: &Trainer,
        episodes: usize,
        eval: bool,
        seed: u64,
    ) -> anyhow::Result<radar_attacks::Summary> {
        use radar_attacks::episode::{StepView, evaluate_observed};
        use radar_msgs::builtin_interfaces::Time;
        use radar_msgs::rosgraph_msgs::Clock;
        use radar_msgs::std_msgs::Header;
        use radar_msgs::{
            Command, EpisodeSummary, Observation, Perturbation, PlantState, topics as t,
        };

        let (meta, tensors) = trainer.frozen(COMMIT, serde_json::Value::Null)?;
        let policy = FrozenPolicy::from_parts(meta, &tensors)?;
        let mut env = self.env_params.make(eval);
        let spec = env.spec().clone();
        let attack = radar_attacks::AttackSpec::defaults_for(
            self.env_params.kind(),
            radar_attacks::AttackKind::None,
        );
        let env_name = spec.kind.as_str().to_owned();
        let sensor_names: Vec<String> = spec
            .sensor_indices
            .iter()
            .map(|&i| spec.obs_names[i].clone())
            .collect();
        let first_episode = self.episodes;
        let mut totals = Totals::default();
        let mut failed: Option<anyhow::Error> = None;
        let perturbation = |header: &Header,
                            e: u32,
                            k: u32,
                            target: &str,
                            names: &[String],
                            xi: Option<&[f64]>| Perturbation {
            header: header.clone(),
            episode: e,
            step: k,
            target: target.into(),
            kind: Perturbation::KIND_NONE.into(),
            epsilon: 0.0,
            norm: match attack.norm {
                radar_attacks::Norm::Box => Perturbation::NORM_BOX,
                radar_attacks::Norm::L2 => Perturbation::NORM_L2,
            }
            .into(),
            corr_len: attack.corr_len as u32,
            names: names.to_vec(),
            values: xi.map_or_else(|| vec![0.0; names.len()], <[f64]>::to_vec),
        };
        let (summary, _) = {
            let bag = &mut self.bag;
            let steps = &mut self.steps;
            let mut observe = |episode: usize, v: &StepView<'_>| {
                if failed.is_some() {
                    return;
                }
                let e = first_episode + episode as u32;
                let k = v.step as u32;
                let at = |n: u64| (n as f64 * spec.dt * 1e9).round() as u64;
                // The step's messages are stamped with the time the graph's sim publishes
                // them at: the observation before the step, the state after it.
                let (before, after) = (at(*steps), at(*steps + 1));
                let header = Header::at(Time::from_nanos(before as i64));
                let after_header = Header::at(Time::from_nanos(after as i64));
                let obs = |values: &[f64], attacked: bool| Observation {
                    header: header.clone(),
                    episode: e,
                    step: k,
                    env: env_name.clone(),
                    names: spec.obs_names.clone(),
                    values: values.to_vec(),
                    attacked,
                };
                let cmd = |values: Vec<f64>, attacked: bool| Command {
                    header: header.clone(),
                    episode: e,
                    step: k,
                    names: spec.action_names.clone(),
                    values,
                    attacked,
                    fallback: false,
                };
                let attacked_cmd = match v.actuator_perturbation {
                    Some(xi) => v
                        .action
                        .iter()
                        .enumerate()
                        .map(|(i, a)| a.clamp(spec.action_low[i], spec.action_high[i]) + xi[i])
                        .collect(),
                    None => v.action.to_vec(),
                };
                totals.ret += v.info.reward;
                totals.cost += v.info.cost;
                totals.violating += u32::from(v.info.cost > 0.0);
                totals.collapsed += u32::from(v.info.collapsed);
                totals.steps += 1;
                let write = || -> anyhow::Result<()> {
                    bag.write(
                        t::SENSOR_RAW.name(),
                        &obs(v.measured, false),
                        before,
                        before,
                    )?;
                    bag.write(
                        t::ATTACK_SENSOR.name(),
                        &perturbation(
                            &header,
                            e,
                            k,
                            Perturbation::TARGET_SENSOR,
                            &sensor_names,
                            v.sensor_perturbation,
                        ),
                        before,
                        before,
                    )?;
                    bag.write(
                        t::SENSOR_ATTACKED.name(),
                        &obs(
                            v.observed,
                            v.sensor_perturbation
                                .is_some_and(|x| x.iter().any(|&x| x != 0.0)),
                        ),
                        before,
                        before,
                    )?;
                    bag.write(
                        t::CMD_RAW.name(),
                        &cmd(v.action.to_vec(), false),
                        before,
                        before,
                    )?;
                    bag.write(
                        t::ATTACK_ACTUATOR.name(),
                        &perturbation(
                            &header,
                            e,
                            k,
                            Perturbation::TARGET_ACTUATOR,
                            &spec.action_names,
                            v.actuator_perturbation,
                        ),
                        before,
                        before,
                    )?;
                    bag.write(
                        t::CMD_ATTACKED.name(),
                        &cmd(attacked_cmd, v.actuator_perturbation.is_some()),
                        before,
                        before,
                    )?;
                    let state = PlantState {
                        header: after_header.clone(),
                        episode: e,
                        step: k,
                        env: env_name.clone(),
                        names: spec.state_names.clone(),
                        values: v.state.to_vec(),
                        reward: v.info.reward,
                        cost: v.info.cost,
                        collapsed: v.info.collapsed,
                        truncated: v.info.truncated,
                    };
                    bag.write(t::STATE.name(), &state, after, after)?;
                    bag.write(
                        t::CLOCK.name(),
                        &Clock {
                            clock: Time::from_nanos(after as i64),
                        },
                        after,
                        after,
                    )?;
                    if v.info.truncated {
                        let done = std::mem::take(&mut totals);
                        let summary = EpisodeSummary {
                            header: after_header.clone(),
                            episode: e,
                            steps: done.steps,
                            return_value: done.ret,
                            cost: done.cost,
                            violated: done.cost > spec.cost_threshold,
                            violating_steps: done.violating,
                            collapsed_steps: done.collapsed,
                            attack: attack.kind.as_str().into(),
                            seed,
                        };
                        bag.write(t::EPISODE.name(), &summary, after, after)?;
                    }
                    Ok(())
                };
                if let Err(err) = write() {
                    failed = Some(err.context(format!("recording episode {e} step {k}")));
                }
                *steps += 1;
            };
            evaluate_observed(
                &mut env,
                |o: &[f64], a: &mut [f64]| policy.act(o, a).map_err(|e| e.to_string()),
                &attack,
                episodes,
                seed,
                &mut observe,
            )
            .map_err(|e| anyhow::anyhow!("{e}"))?
        };
        if let Some(err) = failed {
            return Err(err);
        }
        self.episodes += episodes as u32;
        Ok(summary)
    }

    /// Finishes the bag; returns the number of messages recorded.
    fn finish(self) -> anyhow::Result<u64> {
        let meta = self.bag.finish().context("finishing the training bag")?;
        Ok(meta.message_count)
    }
}

fn policy_json(path: &Path) -> PathBuf {
    if path.is_dir() {
        path.join("policy.json")
    } else {
        path.to_path_buf()
    }
}

pub fn run_policy(cmd: PolicyCommand) -> anyhow::Result<()> {
    match cmd {
        PolicyCommand::Builtin { env, out } => {
            if out.join(radar_policy_runtime::JSON_FILE).exists() {
                bail!(
                    "{}: already holds a policy; choose another --out",
                    out.display()
                );
            }
            let (meta, tensors) = builtin_policy(env)?;
            let saved = radar_policy_runtime::save(&out, &meta, &tensors)?;
            println!("wrote {}", saved.json.display());
            Ok(())
        }
        PolicyCommand::Info { file } => {
            let json = policy_json(&file);
            let policy = FrozenPolicy::load(&json)?;
            let m = policy.meta();
            println!("{}", json.display());
            println!("  format       {}", m.format);
            println!("  env          {}", m.env);
            println!("  method       {}", m.method);
            println!("  obs_dim      {}   act_dim {}", m.obs_dim, m.act_dim);
            println!("  action range {:?} .. {:?}", m.action_low, m.action_high);
            println!(
                "  obs_norm     clip {}  mean {:?}",
                m.obs_norm.clip, m.obs_norm.mean
            );
            println!("               std  {:?}", m.obs_norm.std);
            println!("  layers");
            for l in &m.layers {
                println!("    {} + {} -> {:?}", l.weight, l.bias, l.activation);
            }
            match &m.smoothing {
                Some(s) => {
                    println!(
                        "  smoothing    sigma {} over {} samples",
                        s.sigma, s.samples
                    );
                    let tolerance = m
                        .metrics
                        .get("certified_tolerance")
                        .and_then(serde_json::Value::as_f64)
                        .unwrap_or(0.1);
                    let c = radar_learn::smoothing::certificate(
                        s.sigma,
                        s.samples,
                        &m.action_low,
                        &m.action_high,
                        tolerance,
                    );
                    println!(
                        "  certified    l2 radius {:.4} (raw observation units): no action moves by more than {} x its range; Lipschitz {:?} (Gaussian-smoothing bound (u-l)/(sigma sqrt(2 pi)), Salman et al. 2019); {}-sample estimate within {:?} at 99 %",
                        c.radius, c.tolerance, c.lipschitz, c.samples, c.mc_halfwidth_99
                    );
                }
                None => println!("  smoothing    none"),
            }
            println!("  seed {}  steps {}  commit {}", m.seed, m.steps, m.commit);
            println!("  metrics      {}", m.metrics);
            Ok(())
        }
    }
}
