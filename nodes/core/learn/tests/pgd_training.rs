//! `pgd_at` and `radar_step` train under the per-step white-box `pgd` attack: with a zero bound
//! on the actuator they are exactly their unattacked counterparts (`ppo`, and `radar_step` ≡
//! PPO-Lagrangian; on the sensor a zero perturbation still projects the readings onto the
//! sensor range, so there is no such identity), with a bound the policy ends elsewhere; both
//! are seeded.

#![allow(
    clippy::unwrap_used,
    reason = "tests: a failed unwrap is a failed test"
)]

use radar_attacks::Target;
use radar_attacks::params::OrDefault;
use radar_envs::EnvKind;
use radar_learn::config::{Method, TrainConfig};
use radar_learn::{EnvParams, Trainer};
use radar_policy_runtime::safetensors_bytes;

fn cfg(method: Method, epsilon: f64, target: Target) -> TrainConfig {
    let mut c = TrainConfig {
        total_steps: 2048,
        rollout_len: 1024,
        hidden: vec![32, 32],
        epochs: 2,
        ..TrainConfig::for_method(method)
    };
    c.adversary.epsilon = OrDefault::Value(epsilon);
    c.adversary.target = OrDefault::Value(target);
    c
}

fn weights(c: &TrainConfig, env: EnvKind, seed: u64) -> Vec<u8> {
    let mut t = Trainer::new(c.clone(), EnvParams::defaults(env), seed).unwrap();
    while !t.done() {
        t.update().unwrap();
    }
    let (_, tensors) = t.frozen("test", serde_json::Value::Null).unwrap();
    safetensors_bytes(&tensors).unwrap()
}

#[test]
fn pgd_at_is_ppo_without_a_bound_and_differs_with_one() {
    for (env, target) in [
        (EnvKind::LaneKeeping, Target::Sensor),
        (EnvKind::LaneKeeping, Target::Actuator),
        (EnvKind::VoltageControl, Target::Sensor),
    ] {
        let mut ppo = cfg(Method::Ppo, 0.1, target);
        ppo.adversary = TrainConfig::for_method(Method::Ppo).adversary;
        let base = weights(&ppo, env, 5);
        if target == Target::Actuator {
            let zero = weights(&cfg(Method::PgdAt, 0.0, target), env, 5);
            assert_eq!(
                base, zero,
                "{env:?} {target:?}: a zero bound attacks nothing"
            );
        }
        let attacked = cfg(Method::PgdAt, 0.1, target);
        let a = weights(&attacked, env, 5);
        assert_ne!(
            base, a,
            "{env:?} {target:?}: the attack changes what is learned"
        );
        assert_eq!(a, weights(&attacked, env, 5), "seeded");
    }
}

#[test]
fn radar_step_is_ppo_lagrangian_without_a_bound() {
    let mut lag = cfg(Method::PpoLag, 0.0, Target::Actuator);
    lag.adversary = TrainConfig::for_method(Method::PpoLag).adversary;
    let base = weights(&lag, EnvKind::LaneKeeping, 9);
    let zero = weights(
        &cfg(Method::RadarStep, 0.0, Target::Actuator),
        EnvKind::LaneKeeping,
        9,
    );
    assert_eq!(base, zero);
    let a = weights(
        &cfg(Method::RadarStep, 0.1, Target::Actuator),
        EnvKind::LaneKeeping,
        9,
    );
    assert_ne!(base, a);
}

/// `adversary.warmup`: the pgd bound grows linearly from 0 over that fraction of training, then
/// holds; an update at bound 0 is exactly PPO's (nothing is attacked, nothing extra drawn).
#[test]
fn the_pgd_bound_warms_up_from_zero() {
    let mut c = cfg(Method::PgdAt, 0.1, Target::Actuator);
    c.total_steps = 8192;
    c.adversary.warmup = 0.5;
    let mut t = Trainer::new(c.clone(), EnvParams::defaults(EnvKind::LaneKeeping), 5).unwrap();
    let mut bounds = Vec::new();
    while !t.done() {
        bounds.push(t.update().unwrap().pgd_epsilon);
    }
    let want = [0.0, 0.025, 0.05, 0.075, 0.1, 0.1, 0.1, 0.1];
    assert_eq!(bounds.len(), want.len());
    for (got, want) in bounds.iter().zip(want) {
        assert!((got - want).abs() < 1e-12, "{bounds:?}");
    }
    // The first update, at bound 0, is PPO's; the second, attacked, is not.
    let first_two = |c: &TrainConfig| {
        let mut t = Trainer::new(c.clone(), EnvParams::defaults(EnvKind::LaneKeeping), 5).unwrap();
        let mut out = Vec::new();
        for _ in 0..2 {
            t.update().unwrap();
            let (_, tensors) = t.frozen("test", serde_json::Value::Null).unwrap();
            out.push(safetensors_bytes(&tensors).unwrap());
        }
        out
    };
    let mut ppo = c.clone();
    ppo.method = Method::Ppo;
    ppo.adversary = TrainConfig::for_method(Method::Ppo).adversary;
    let (p, a) = (first_two(&ppo), first_two(&c));
    assert_eq!(p[0], a[0], "bound 0 attacks nothing");
    assert_ne!(p[1], a[1], "the warmed-up bound attacks");
    // Without a warm-up the first update is already attacked.
    c.adversary.warmup = 0.0;
    assert_ne!(p[0], first_two(&c)[0]);
}
