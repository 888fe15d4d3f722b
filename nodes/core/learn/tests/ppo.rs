//! PPO and PPO-Lagrangian on the benchmarks: learning, determinism, resume, the dual step and
//! the frozen export.

#![allow(
    clippy::unwrap_used,
    reason = "test helpers: a failed unwrap is a failed test"
)]

use radar_envs::EnvKind;
use radar_learn::config::{BetaSchedule, Method, TrainConfig};
use radar_learn::train::dual_update;
use radar_learn::{EnvParams, Trainer};
use radar_policy_runtime::{FrozenPolicy, safetensors_bytes};

fn small(method: Method, steps: u64) -> TrainConfig {
    TrainConfig {
        total_steps: steps,
        hidden: vec![64, 64],
        epochs: 4,
        ..TrainConfig::for_method(method)
    }
}

fn train(cfg: &TrainConfig, env: EnvKind, seed: u64) -> Trainer {
    let mut t = Trainer::new(cfg.clone(), EnvParams::defaults(env), seed).unwrap();
    while !t.done() {
        t.update().unwrap();
    }
    t
}

fn weights(t: &Trainer) -> Vec<u8> {
    let (_, tensors) = t.frozen("test", serde_json::Value::Null).unwrap();
    safetensors_bytes(&tensors).unwrap()
}

/// The fast version of the learning check (the full one, 200 000 steps at Table 2 settings
/// reaching ≥ 150, is in the README): zero steering averages below 0 per episode, and PPO
/// must get well above it within 30 000 steps.
#[test]
fn ppo_learns_lane_keeping() {
    let cfg = TrainConfig {
        hidden: vec![256, 256],
        epochs: 10,
        ..small(Method::Ppo, 30_720)
    };
    let t = train(&cfg, EnvKind::LaneKeeping, 1);
    let eval = t.evaluate(10).unwrap();
    assert!(
        eval.return_mean > 100.0,
        "nominal return after 30k steps: {eval:?}"
    );
}

#[test]
fn same_seed_same_weights_other_seed_other_weights() {
    let cfg = small(Method::PpoLag, 4096);
    let a = weights(&train(&cfg, EnvKind::LaneKeeping, 3));
    let b = weights(&train(&cfg, EnvKind::LaneKeeping, 3));
    let c = weights(&train(&cfg, EnvKind::LaneKeeping, 4));
    assert_eq!(
        a, b,
        "same seed and config must give identical policy.safetensors bytes"
    );
    assert_ne!(a, c);
}

#[test]
fn a_resumed_checkpoint_gives_the_uninterrupted_result() {
    let cfg = small(Method::PpoLag, 3 * 2048);
    let straight = weights(&train(&cfg, EnvKind::LaneKeeping, 5));
    let dir = std::env::temp_dir().join(format!("radar-resume-{}", std::process::id()));
    let mut first =
        Trainer::new(cfg.clone(), EnvParams::defaults(EnvKind::LaneKeeping), 5).unwrap();
    first.update().unwrap();
    first.save_checkpoint(&dir).unwrap();
    drop(first);
    let mut resumed = Trainer::new(cfg, EnvParams::defaults(EnvKind::LaneKeeping), 5).unwrap();
    resumed.load_checkpoint(&dir).unwrap();
    assert_eq!(resumed.steps(), 2048);
    while !resumed.done() {
        resumed.update().unwrap();
    }
    assert_eq!(weights(&resumed), straight);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_checkpoint_of_another_run_is_refused() {
    let dir = std::env::temp_dir().join(format!("radar-ckpt-mismatch-{}", std::process::id()));
    let mut t = Trainer::new(
        small(Method::Ppo, 2048),
        EnvParams::defaults(EnvKind::LaneKeeping),
        1,
    )
    .unwrap();
    t.update().unwrap();
    t.save_checkpoint(&dir).unwrap();
    let other = TrainConfig {
        hidden: vec![32],
        ..small(Method::Ppo, 2048)
    };
    let mut u = Trainer::new(other, EnvParams::defaults(EnvKind::LaneKeeping), 1).unwrap();
    let err = u.load_checkpoint(&dir).unwrap_err().to_string();
    assert!(err.contains("shape") || err.contains("entries"), "{err}");
    // Resuming is stricter: the first difference of the run's identity is named.
    let err = u.resume(&dir).unwrap_err().to_string();
    assert!(
        err.contains("differ at `hidden`: [64,64] in the checkpoint, [32] in this run"),
        "{err}"
    );
    std::fs::write(dir.join("checkpoint.json"), b"{truncated").unwrap();
    assert!(
        u.load_checkpoint(&dir)
            .unwrap_err()
            .to_string()
            .contains("not a checkpoint")
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// SPEC §3: β ← max(0, β + η_β(Ĵc − d)). A scripted cost stream above d raises β; once the
/// costs fall below d it comes back down to 0 and stays there.
#[test]
fn dual_ascent_follows_the_cost_stream() {
    let (eta, d) = (0.01, 10.0);
    let mut beta = 0.0;
    let mut trace = Vec::new();
    for jc in [30.0, 25.0, 20.0, 15.0, 12.0] {
        beta = dual_update(BetaSchedule::Adaptive, beta, eta, jc, d);
        trace.push(beta);
    }
    assert!(
        trace.windows(2).all(|w| w[1] > w[0]),
        "rises while Jc > d: {trace:?}"
    );
    assert!((beta - 0.52).abs() < 1e-12);
    for jc in [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0] {
        beta = dual_update(BetaSchedule::Adaptive, beta, eta, jc, d);
        trace.push(beta);
    }
    assert_eq!(beta, 0.0, "falls back to 0 and is clamped there: {trace:?}");
    assert_eq!(
        dual_update(BetaSchedule::Fixed(0.1), 3.0, eta, 100.0, d),
        0.1
    );
    assert_eq!(dual_update(BetaSchedule::None, 3.0, eta, 100.0, d), 0.0);
}

/// The Lagrangian trainer moves β with the episode costs: a policy that starts out leaving the
/// lane (cost ≫ d) must see β rise above 0.
#[test]
fn ppo_lagrangian_raises_beta_when_costs_exceed_the_threshold() {
    let cfg = TrainConfig {
        lagrangian: radar_learn::config::LagrangianConfig {
            eta: 0.01,
            ..Default::default()
        },
        ..small(Method::PpoLag, 4 * 2048)
    };
    let t = train(&cfg, EnvKind::LaneKeeping, 2);
    assert!(t.beta() > 0.0, "beta stayed at {}", t.beta());
}

/// The export folds the [−1, 1] → actuator map into `pi.mean`; the frozen policy must act
/// inside the actuator range and reproduce itself after a save/load round trip.
#[test]
fn frozen_policy_round_trips_on_both_benchmarks() {
    for env in [EnvKind::LaneKeeping, EnvKind::VoltageControl] {
        let mut t = Trainer::new(small(Method::Ppo, 2048), EnvParams::defaults(env), 1).unwrap();
        t.update().unwrap();
        let (meta, tensors) = t.frozen("c0ffee", serde_json::json!({"x": 1})).unwrap();
        let dir = std::env::temp_dir().join(format!("radar-frozen-{env}-{}", std::process::id()));
        radar_policy_runtime::save(&dir, &meta, &tensors).unwrap();
        let p = FrozenPolicy::load_dir(&dir).unwrap();
        assert_eq!(p.meta().env, env.to_string());
        assert_eq!(p.meta().commit, "c0ffee");
        let obs = vec![0.5; p.obs_dim()];
        let a = p.act_vec(&obs).unwrap();
        for (k, x) in a.iter().enumerate() {
            assert!(*x >= meta.action_low[k] && *x <= meta.action_high[k]);
        }
        // The untrained grid policy sits near the middle of [0.95, 1.05], not at a bound.
        if env == EnvKind::VoltageControl {
            assert!(a.iter().all(|x| (x - 1.0).abs() < 0.04), "{a:?}");
        }
        let eval = t.evaluate(2).unwrap();
        assert_eq!(eval.episodes, 2);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

/// The determinism of SPEC §5.3 for the baselines cpo, sa_ppo and rs_rl (their extra random
/// draws — PGD starts, observation noise — come from the run's seeded stream).
#[test]
fn baselines_same_seed_same_weights() {
    for m in [Method::Cpo, Method::SaPpo, Method::RsRl] {
        let cfg = TrainConfig {
            hidden: vec![32, 32],
            epochs: 2,
            ..small(m, 2 * 2048)
        };
        let a = weights(&train(&cfg, EnvKind::LaneKeeping, 3));
        let b = weights(&train(&cfg, EnvKind::LaneKeeping, 3));
        let c = weights(&train(&cfg, EnvKind::LaneKeeping, 4));
        assert_eq!(a, b, "{m}: same seed and config must give identical bytes");
        assert_ne!(a, c, "{m}");
    }
}
