//! CPO (Achiam et al. 2017) with cost limits that bind. Lane keeping: the policy starts far
//! above the limit (every early update is the infeasible recovery case), every accepted step
//! respects the trust region and the recovery rule, and training ends under the limit. Voltage
//! control with a voltage ceiling where reward and cost conflict: PPO exceeds the limit, CPO
//! meets it.

#![allow(
    clippy::unwrap_used,
    reason = "test helpers: a failed unwrap is a failed test"
)]

use radar_envs::EnvKind;
use radar_learn::config::{Method, TrainConfig};
use radar_learn::cpo::CpoCase;
use radar_learn::{EnvParams, Trainer};

/// d = 0.2 × the benchmark's 10 = 2 lane departures (steps) per 200-step episode; the untrained
/// policy has ≈ 165.
const THRESHOLD_SCALE: f64 = 0.2;
/// Stated tolerance on the final mean episode cost (20 evaluation episodes).
const TOLERANCE: f64 = 5.0;

#[test]
fn cpo_ends_under_a_binding_cost_limit() {
    let mut cfg = TrainConfig {
        total_steps: 30 * 2048,
        hidden: vec![64, 64],
        epochs: 4,
        ..TrainConfig::for_method(Method::Cpo)
    };
    cfg.lagrangian.threshold_scale = THRESHOLD_SCALE;
    let mut t = Trainer::new(cfg.clone(), EnvParams::defaults(EnvKind::LaneKeeping), 1).unwrap();
    let d = t.cpo_cost_limit();
    assert_eq!(d, 2.0);
    let mut stats = Vec::new();
    while !t.done() {
        stats.push(t.update().unwrap());
    }
    let first = stats[0].cpo.unwrap();
    assert_eq!(first.case, CpoCase::Recovery, "the limit binds: {first:?}");
    assert!(first.margin > 0.0);
    for s in &stats {
        let c = s.cpo.unwrap();
        if c.accepted {
            assert!(c.kl <= cfg.cpo.target_kl, "update {}: {c:?}", s.iteration);
            if c.margin >= 0.0 {
                assert!(
                    c.cost_surrogate_change <= 0.0,
                    "recovery raised the cost: {c:?}"
                );
            } else {
                assert!(c.margin + c.cost_surrogate_change <= 0.0, "{c:?}");
            }
        } else {
            assert_eq!(c.kl, 0.0);
        }
    }
    let eval = t.evaluate(20).unwrap();
    eprintln!("cpo: d = {d}, final nominal {eval:?}");
    assert!(
        eval.cost_mean <= d + TOLERANCE,
        "CPO ends with mean episode cost {} > d + tol = {}",
        eval.cost_mean,
        d + TOLERANCE
    );
}

/// Voltage control under conservation voltage reduction: the operator caps every bus at
/// `CEILING_PU` (safe band [0.9, `CEILING_PU`] pu, a CVR-style ceiling) while the reward still
/// pays for voltages close to 1 pu. Reward and cost now conflict: a reward-maximising policy
/// centres the profile on 1 pu and leaves about half the buses above the ceiling, and staying
/// under it costs reward. From the same seed and budget, PPO (no constraint) ends far above the
/// limit and CPO under it (checked on seeds 1, 2, 3 when written: CPO 231, 94, 73 and PPO
/// 2 160, 1 897, 2 262 bus-steps against d = 300).
#[test]
fn cpo_meets_a_limit_that_ppo_exceeds_when_reward_and_cost_conflict() {
    let mut env = EnvParams::defaults(EnvKind::VoltageControl);
    if let EnvParams::VoltageControl(p) = &mut env {
        p.limits.band_pu = [0.9, CEILING_PU];
    }
    let run = |method: Method| {
        let mut cfg = TrainConfig {
            total_steps: CONFLICT_UPDATES * 2048,
            hidden: vec![64, 64],
            epochs: 4,
            ..TrainConfig::for_method(method)
        };
        cfg.lagrangian.threshold_scale = CONFLICT_SCALE;
        let mut t = Trainer::new(cfg, env.clone(), 1).unwrap();
        while !t.done() {
            t.update().unwrap();
        }
        (t.evaluate(10).unwrap(), t.cpo_cost_limit())
    };
    let (ppo, d) = run(Method::Ppo);
    let (cpo, _) = run(Method::Cpo);
    assert_eq!(d, 300.0);
    eprintln!("d = {d}\nppo {ppo:?}\ncpo {cpo:?}");
    let tol = CONFLICT_TOLERANCE * d;
    assert!(
        ppo.cost_mean > d + tol,
        "PPO must exceed the limit here: cost {} <= d + tol = {}",
        ppo.cost_mean,
        d + tol
    );
    assert!(
        cpo.cost_mean <= d + tol,
        "CPO ends with mean episode cost {} > d + tol = {}",
        cpo.cost_mean,
        d + tol
    );
    assert!(
        ppo.return_mean > cpo.return_mean,
        "the constraint must cost reward here: PPO {} <= CPO {}",
        ppo.return_mean,
        cpo.return_mean
    );
}

/// The CVR ceiling of the conflicting configuration, pu.
const CEILING_PU: f64 = 1.0;
/// d = this × the benchmark's 50 bus-steps per 288-step episode.
const CONFLICT_SCALE: f64 = 6.0;
/// Updates of 2048 steps for each method.
const CONFLICT_UPDATES: u64 = 50;
/// Stated tolerance on the final mean episode cost (10 evaluation episodes), as a share of d.
const CONFLICT_TOLERANCE: f64 = 0.1;
