//! Speed of SPEC §4's per-step `pgd` evaluation: 100 seeded lane-keeping episodes against a
//! 2×256 ReLU victim (the trainer's default size, random weights) with value network, for
//! the sensor (MAD, 10 gradient steps per choice) and the actuator (one-step prediction, 22
//! simulations per choice) targets, plus the unattacked baseline. Prints seconds per
//! evaluation and microseconds per attacked step.
//!
//! `cargo run --release -p radar-whitebox --example pgd_speed`

use std::time::Instant;

use radar_attacks::{AttackKind, AttackSpec, Target, evaluate, evaluate_with};
use radar_envs::lane::{LaneKeeping, LaneParams};
use radar_envs::{Env, EnvKind, EnvRng};
use radar_policy_runtime::{
    Activation, FORMAT, FrozenPolicy, LayerSpec, ObsNorm, PolicyMeta, Tensor, TensorMap,
};
use radar_whitebox::{PgdAttack, WhiteBoxKind};
use rand::{Rng, SeedableRng};

fn victim() -> Result<FrozenPolicy, Box<dyn std::error::Error>> {
    let mut rng = EnvRng::seed_from_u64(1);
    let mut t = TensorMap::new();
    let mut put = |name: &str,
                   rows: usize,
                   cols: usize,
                   t: &mut TensorMap|
     -> Result<(), Box<dyn std::error::Error>> {
        let s = (2.0 / cols as f32).sqrt();
        let w = (0..rows * cols).map(|_| rng.random_range(-s..s)).collect();
        t.insert(format!("{name}.weight"), Tensor::new(vec![rows, cols], w)?);
        t.insert(format!("{name}.bias"), Tensor::vector(vec![0.0; rows]));
        Ok(())
    };
    for p in ["pi", "v"] {
        put(&format!("{p}.0"), 256, 3, &mut t)?;
        put(&format!("{p}.2"), 256, 256, &mut t)?;
    }
    put("pi.mean", 1, 256, &mut t)?;
    put("v.out", 1, 256, &mut t)?;
    t.insert("pi.log_std".into(), Tensor::vector(vec![-0.5]));
    let layer = |n: &str, activation| LayerSpec {
        weight: format!("{n}.weight"),
        bias: format!("{n}.bias"),
        activation,
    };
    let meta = PolicyMeta {
        format: FORMAT.into(),
        env: "lane_keeping".into(),
        method: "bench".into(),
        obs_dim: 3,
        act_dim: 1,
        obs_norm: ObsNorm {
            mean: vec![0.0, 0.0, 20.0],
            std: vec![1.0, 0.1, 3.0],
            clip: 10.0,
        },
        action_low: vec![-0.5],
        action_high: vec![0.5],
        layers: vec![
            layer("pi.0", Activation::Relu),
            layer("pi.2", Activation::Relu),
            layer("pi.mean", Activation::Identity),
        ],
        smoothing: None,
        seed: 0,
        steps: 0,
        config: serde_json::json!({}),
        commit: "0".into(),
        metrics: serde_json::json!({}),
    };
    Ok(FrozenPolicy::from_parts(meta, &t)?)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let victim = victim()?;
    let episodes = 100;
    let mut env = LaneKeeping::new(LaneParams::default());
    let es = env.spec().clone();
    let steps = (episodes * es.horizon) as f64;
    let act = |o: &[f64], a: &mut [f64]| victim.act(o, a).map_err(|e| e.to_string());
    let base = AttackSpec::defaults_for(EnvKind::LaneKeeping, AttackKind::None);
    let t0 = Instant::now();
    evaluate(&mut env, act, &base, episodes, 1)?;
    let none = t0.elapsed().as_secs_f64();
    println!("lane_keeping, 2x256 victim, {episodes} episodes ({steps} steps)");
    println!("  none:          {none:7.3} s");
    for target in [Target::Sensor, Target::Actuator] {
        let spec = AttackSpec {
            target,
            ..base.clone()
        };
        let mut attack = PgdAttack::new(WhiteBoxKind::Pgd, &spec, &es, &victim, 1)?;
        let t0 = Instant::now();
        let (summary, _) = evaluate_with(&mut env, act, &mut attack, episodes, 1)?;
        let s = t0.elapsed().as_secs_f64();
        println!(
            "  pgd {:<9} {s:7.3} s  ({:.1} us per attacked step; return mean {:.2})",
            target.as_str(),
            1e6 * (s - none) / steps,
            summary.return_mean
        );
    }
    Ok(())
}
