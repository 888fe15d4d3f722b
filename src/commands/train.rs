//! `radar train` (SPEC §5.3) and `radar policy info`.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::bail;
use clap::{Args, Subcommand};
use radar_envs::EnvKind;
use radar_envs::{Env as _, EnvParams};
use radar_learn::config::Method;
use radar_policy_runtime::FrozenPolicy;
use radar_trainer_node::{Outcome, RunOptions, load_config};

pub use radar_trainer_node::{COMMIT, parse_overrides};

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

fn config_of(a: &TrainArgs) -> anyhow::Result<radar_learn::config::TrainConfig> {
    load_config(a.method, a.params.as_deref(), &a.set, a.steps)
}

/// `radar train`: the trainer node's run ([`radar_trainer_node::train`]) from the command line,
/// progress on stderr, Ctrl-C stopping after the current update with a checkpoint.
pub fn run_train(a: &TrainArgs) -> anyhow::Result<()> {
    let opts = RunOptions {
        env: a.env,
        config: config_of(a)?,
        env_params: EnvParams::load(a.env, a.env_params.as_deref())?,
        seed: a.seed,
        out: a.out.clone(),
        record: a.record.clone(),
        record_every: a.record_every,
        resume: a.resume,
        force: a.force,
    };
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
    let quiet = a.quiet;
    let outcome = radar_trainer_node::train(
        &opts,
        &|| stop.load(Ordering::SeqCst),
        &mut |notice| {
            if !quiet {
                eprintln!("{notice}");
            }
        },
        &mut |progress| {
            if !quiet {
                eprintln!("{}", progress.line);
            }
            Ok(())
        },
    )?;
    match outcome {
        Outcome::Interrupted { checkpoint } => {
            eprintln!(
                "interrupted: checkpoint written to {}; continue with the same command plus --resume",
                checkpoint.display()
            );
            std::process::exit(130);
        }
        Outcome::Finished { summary, recorded } => {
            if let Some(count) = recorded
                && !quiet
            {
                eprintln!("recorded {count} messages");
            }
            println!(
                "trained {} on {} for {} steps in {:.1} s ({:.0} steps/s); nominal return {:.2} ± {:.2}, cost {:.2} over {} episodes",
                summary.method,
                summary.env,
                summary.steps,
                summary.wall_seconds,
                summary.steps_per_second,
                summary.nominal_return_mean,
                summary.nominal_return_std,
                summary.nominal_cost_mean,
                summary.nominal_episodes
            );
            println!("wrote {}", a.out.display());
            Ok(())
        }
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
