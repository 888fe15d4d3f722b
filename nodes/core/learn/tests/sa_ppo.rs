//! SA-PPO (Zhang et al. 2020): the regulariser it adds is driven down by its training and is
//! larger for plain PPO policies.

#![allow(
    clippy::unwrap_used,
    reason = "test helpers: a failed unwrap is a failed test"
)]

use radar_envs::EnvKind;
use radar_learn::config::{Method, SaConfig, TrainConfig};
use radar_learn::{EnvParams, Trainer};
use rand::{Rng, SeedableRng};

const EPS: f64 = 0.1;

fn cfg(method: Method, steps: u64) -> TrainConfig {
    TrainConfig {
        total_steps: steps,
        hidden: vec![64, 64],
        epochs: 4,
        sa: SaConfig {
            kappa: 1.0,
            epsilon: EPS,
            ramp_fraction: 0.0,
            ..SaConfig::default()
        },
        ..TrainConfig::for_method(method)
    }
}

/// Fixed lane-keeping observations (e_y, e_ψ, v_x) inside the initial-state ranges and beyond.
fn probe() -> Vec<f64> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(77);
    (0..256)
        .flat_map(|_| {
            [
                rng.random_range(-1.2..1.2),
                rng.random_range(-0.1..0.1),
                rng.random_range(15.0..25.0),
            ]
        })
        .collect()
}

fn reg(t: &Trainer) -> f64 {
    t.sa_regulariser(&probe(), EPS, 5).unwrap()
}

/// From one PPO policy (checkpoint after 15 updates; a checkpoint does not record the method),
/// 6 more updates of sa_ppo lower the regulariser, 6 more of ppo leave it well above that.
#[test]
fn sa_ppo_drives_the_regulariser_down_and_ppo_does_not() {
    let pre = 15 * 2048;
    let dir = std::env::temp_dir().join(format!("radar-sa-{}", std::process::id()));
    let mut base = Trainer::new(
        cfg(Method::Ppo, pre),
        EnvParams::defaults(EnvKind::LaneKeeping),
        1,
    )
    .unwrap();
    while !base.done() {
        base.update().unwrap();
    }
    base.save_checkpoint(&dir).unwrap();
    let start = reg(&base);
    let cont = |m: Method| {
        let mut t = Trainer::new(
            cfg(m, pre + 6 * 2048),
            EnvParams::defaults(EnvKind::LaneKeeping),
            1,
        )
        .unwrap();
        t.load_checkpoint(&dir).unwrap();
        let mut trace = vec![reg(&t)];
        let mut recorded = Vec::new();
        while !t.done() {
            let s = t.update().unwrap();
            recorded.push(s.sa_regulariser);
            trace.push(reg(&t));
        }
        (trace, recorded)
    };
    let (sa, sa_rec) = cont(Method::SaPpo);
    let (ppo, ppo_rec) = cont(Method::Ppo);
    std::fs::remove_dir_all(&dir).unwrap();
    eprintln!("regulariser at eps {EPS}: PPO start {start:.4}; sa_ppo {sa:.4?}; ppo {ppo:.4?}");
    assert_eq!(sa[0], start, "the checkpoint restores the PPO policy");
    assert!(start > 0.05, "the PPO policy is sensitive: {start}");
    let sa_end = *sa.last().unwrap();
    let ppo_end = *ppo.last().unwrap();
    assert!(sa_end < 0.5 * start, "sa_ppo: {sa:?}");
    assert!(ppo_end > 2.0 * sa_end, "ppo {ppo:?} vs sa_ppo {sa:?}");
    // The value recorded in UpdateStats falls during sa_ppo training; ppo records none.
    assert!(sa_rec.last().unwrap() < &sa_rec[0], "{sa_rec:?}");
    assert!(ppo_rec.iter().all(|r| *r == 0.0));
}

/// Trained from scratch on the same budget and seed, the sa_ppo policy has the smaller
/// regulariser.
#[test]
fn sa_ppo_policies_are_smoother_than_ppo_policies() {
    let run = |m| {
        let mut t = Trainer::new(
            cfg(m, 15 * 2048),
            EnvParams::defaults(EnvKind::LaneKeeping),
            2,
        )
        .unwrap();
        while !t.done() {
            t.update().unwrap();
        }
        reg(&t)
    };
    let (ppo, sa) = (run(Method::Ppo), run(Method::SaPpo));
    eprintln!("from scratch: ppo {ppo:.4}, sa_ppo {sa:.4}");
    assert!(ppo > 1.5 * sa, "ppo {ppo} vs sa_ppo {sa}");
}
