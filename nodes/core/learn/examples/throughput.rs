//! Training throughput of the methods at Table 2 settings: the benchmark behind the README's
//! speed figures.
//!
//! `cargo run --release -p radar-learn --example throughput -- [ENV] [UPDATES] [REPS] [METHOD...]`
//!
//! - `ENV`: `lane_keeping`, `voltage_control` or `both` (default `both`);
//! - `UPDATES`: updates per run (default 6, i.e. 6 × 2048 environment steps);
//! - `REPS`: runs per method (default 3), taken round-robin over the methods so that a slow
//!   spell of a shared machine hits every method alike;
//! - `METHOD...`: default `ppo ppo_lag rarl rsrl radar`.
//!
//! Every run trains from the same seed. It prints, per method, the median, lowest and highest
//! environment steps/s over the runs, the median time relative to PPO's (when PPO is among the
//! methods), and the median seconds in rollouts, in updates, and of the adversary's update on
//! its own thread (it overlaps the victim's update). It then times one gradient step of the
//! policy and critics through the Rust path that training takes and through libtorch's
//! autograd (the reference it is checked against), and the same Rust step on the minibatches
//! of 2 and of 5 seeds stacked as one (128 and 320 samples): what training several seeds as
//! one batch of networks could save at most. With a method that trains against the
//! learned adversary among them, it also times one adversary gradient step through the Rust
//! path that training takes and through libtorch's autograd (the reference it is checked
//! against).

use radar_envs::EnvKind;
use radar_learn::config::{Method, TrainConfig};
use radar_learn::{EnvParams, Trainer};

/// One run's figures.
#[derive(Debug, Clone, Copy)]
struct Run {
    steps_per_second: f64,
    rollout: f64,
    learn: f64,
    adversary: f64,
}

fn run(env: EnvKind, method: Method, updates: u64) -> Result<Run, Box<dyn std::error::Error>> {
    let cfg = TrainConfig::for_method(method);
    let cfg = TrainConfig {
        total_steps: updates * cfg.rollout_len as u64,
        ..cfg
    };
    let mut t = Trainer::new(cfg, EnvParams::defaults(env), 1)?;
    let (mut rollout, mut learn, mut adversary) = (0.0, 0.0, 0.0);
    while !t.done() {
        let s = t.update()?;
        rollout += s.rollout_seconds;
        learn += s.learn_seconds;
        adversary += s.adversary_seconds;
    }
    Ok(Run {
        steps_per_second: t.steps() as f64 / t.wall_seconds(),
        rollout,
        learn,
        adversary,
    })
}

fn median(mut x: Vec<f64>) -> f64 {
    x.sort_by(f64::total_cmp);
    let n = x.len();
    if n % 2 == 1 {
        x[n / 2]
    } else {
        0.5 * (x[n / 2 - 1] + x[n / 2])
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let envs = match args.first().map(String::as_str) {
        None | Some("both") => vec![EnvKind::LaneKeeping, EnvKind::VoltageControl],
        Some(s) => vec![s.parse().map_err(|e| format!("{e:?}"))?],
    };
    let updates: u64 = args.get(1).map_or(Ok(6), |s| s.parse())?;
    let reps: usize = args.get(2).map_or(Ok(3), |s| s.parse())?;
    if updates == 0 || reps == 0 {
        return Err("UPDATES and REPS must be at least 1".into());
    }
    let methods: Vec<Method> = if args.len() > 3 {
        args[3..]
            .iter()
            .map(|s| s.parse())
            .collect::<Result<_, _>>()?
    } else {
        vec![
            Method::Ppo,
            Method::PpoLag,
            Method::Rarl,
            Method::Rsrl,
            Method::Radar,
        ]
    };
    println!(
        "{updates} updates x 2048 steps per run, {reps} runs per method, libtorch threads: {}",
        std::env::var("RADAR_TORCH_THREADS").unwrap_or_else(|_| "1".into())
    );
    for env in envs {
        let mut runs: Vec<Vec<Run>> = vec![Vec::new(); methods.len()];
        for rep in 0..reps {
            for (m, out) in methods.iter().zip(runs.iter_mut()) {
                let r = run(env, *m, updates)?;
                eprintln!(
                    "  {env} {m} run {}: {:.0} steps/s",
                    rep + 1,
                    r.steps_per_second
                );
                out.push(r);
            }
        }
        let med = |rs: &[Run], f: fn(&Run) -> f64| median(rs.iter().map(f).collect());
        let ppo_time = methods
            .iter()
            .position(|m| *m == Method::Ppo)
            .map(|i| med(&runs[i], |r| 1.0 / r.steps_per_second));
        println!("{env}:");
        for (m, rs) in methods.iter().zip(&runs) {
            let sps: Vec<f64> = rs.iter().map(|r| r.steps_per_second).collect();
            let lo = sps.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = sps.iter().copied().fold(0.0, f64::max);
            let ratio = ppo_time.map_or(String::new(), |p| {
                format!(
                    ", time vs ppo {:.2}x",
                    med(rs, |r| 1.0 / r.steps_per_second) / p
                )
            });
            println!(
                "  {m:>8}: median {:>5.0} steps/s (range {lo:.0}-{hi:.0}){ratio}; \
                 rollout {:.2} s, updates {:.2} s, adversary thread {:.2} s",
                median(sps.clone()),
                med(rs, |r| r.rollout),
                med(rs, |r| r.learn),
                med(rs, |r| r.adversary),
            );
        }
    }
    let (rust, split, torch) = radar_learn::train::gradient_step_milliseconds(15)?;
    println!(
        "policy and critics' gradient step (2x256 nets + cost head, 64 samples, best of 15 x 20): \
         Rust {rust:.2} ms ({split:.2} ms split over two threads), libtorch autograd {torch:.2} ms \
         ({:.2}x)",
        torch / rust
    );
    for k in [2, 5] {
        let (large, small) = radar_learn::train::gradient_step_scaling(64 * k, 15)?;
        println!(
            "  the same step on {} samples (the minibatches of {k} seeds as one batch): \
             {large:.2} ms against {small:.2} ms for 64, {:.2}x the time for {k}x the samples \
             (the most batching {k} seeds could save: {:.0} % of their gradient time)",
            64 * k,
            large / small,
            (1.0 - large / (k as f64 * small)) * 100.0
        );
    }
    if methods
        .iter()
        .any(|m| TrainConfig::for_method(*m).uses_adversary())
    {
        let (rust, torch) = radar_learn::adversary::gradient_step_milliseconds(15)?;
        println!(
            "adversary gradient step (lstm 2x128, 64 decisions, best of 15 x 20): \
             Rust {rust:.2} ms, libtorch autograd {torch:.2} ms ({:.2}x)",
            torch / rust
        );
    }
    Ok(())
}
