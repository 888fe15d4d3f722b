//! Learned adversaries and the methods that train against them (`rarl`, `rsrl`, `radar`):
//! learning against a fixed controller, feasibility of the outputs, both benchmarks and
//! targets, determinism, exact resume, adversary files.

#![allow(
    clippy::unwrap_used,
    reason = "test helpers: a failed unwrap is a failed test"
)]

use radar_adversary_runtime::{AdversaryState, LearnedAdversary};
use radar_attacks::params::OrDefault;
use radar_attacks::{Norm, Target};
use radar_envs::controllers::LaneLinear;
use radar_envs::lane::{LaneKeeping, LaneParams};
use radar_envs::{Env, EnvKind, EnvRng};
use radar_learn::config::{AdversaryConfig, AdversaryKind, CostCritic, Method, TrainConfig};
use radar_learn::{Adversary, EnvParams, Trainer, train_adversary_with};
use radar_policy_runtime::safetensors_bytes;
use rand::{Rng, SeedableRng};

fn small(method: Method, steps: u64) -> TrainConfig {
    let base = TrainConfig::for_method(method);
    TrainConfig {
        total_steps: steps,
        num_envs: 4,
        rollout_len: 512,
        hidden: vec![32, 32],
        epochs: 2,
        adversary: AdversaryConfig {
            hidden: 32,
            epochs: 2,
            minibatch: 128,
            seq_len: 8,
            ..base.adversary.clone()
        },
        ..base
    }
}

fn weights(t: &Trainer) -> Vec<u8> {
    let (_, tensors) = t.frozen("test", serde_json::Value::Null).unwrap();
    safetensors_bytes(&tensors).unwrap()
}

fn train(cfg: &TrainConfig, env: EnvKind, seed: u64) -> Trainer {
    let mut t = Trainer::new(cfg.clone(), EnvParams::defaults(env), seed).unwrap();
    while !t.done() {
        t.update().unwrap();
    }
    t
}

fn tmp(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("radar-adv-{name}-{}", std::process::id()))
}

/// Mean return of LaneLinear on `episodes` lane episodes under `adv` as deployed (the runtime,
/// deterministic), or unattacked.
fn lane_return(adv: Option<&Adversary>, episodes: usize, seed: u64) -> f64 {
    let adv = adv.map(|a| a.frozen().unwrap());
    let adv = adv.as_ref();
    let ctl = LaneLinear::default();
    let mut env = LaneKeeping::new(LaneParams::default());
    let mut rng = EnvRng::seed_from_u64(seed);
    let mut total = 0.0;
    let mut obs = vec![0.0; 3];
    let mut a = vec![0.0; 1];
    for _ in 0..episodes {
        env.reset(&mut rng);
        let mut st = adv.map(|x| AdversaryState::new(x, false, 0));
        loop {
            env.observe(None, &mut obs);
            ctl.act(&obs, &mut a);
            let xi = match (adv, st.as_mut()) {
                (Some(x), Some(s)) => {
                    let nominal = x.nominal(&obs, &a);
                    let xi = s.perturbation(x, env.state(), &nominal).unwrap();
                    s.record_action(x, &a);
                    Some(xi)
                }
                _ => None,
            };
            let info = env.step(&a, xi.as_deref()).unwrap();
            total += info.reward;
            if info.truncated {
                break;
            }
        }
    }
    total / episodes as f64
}

/// An `lstm` adversary trained against the fixed linear lane controller (actuator, ε = 0.1)
/// must push its return well below the unattacked one; the untrained adversary's mean output
/// is ~0, so this only passes if the adversary learned.
#[test]
fn lstm_adversary_learns_to_hurt_a_fixed_lane_controller() {
    let mut cfg = small(Method::Radar, 1);
    cfg.adversary.lr = 1e-3;
    cfg.adversary.epochs = 4;
    let ctl = LaneLinear::default();
    let victim = |o: &[f64], a: &mut [f64]| {
        ctl.act(o, a);
        Ok(())
    };
    let env = EnvParams::defaults(EnvKind::LaneKeeping);
    let clean = lane_return(None, 5, 77);
    let fresh = train_adversary_with(victim, &env, &cfg, 0, 3).unwrap();
    let untrained = lane_return(Some(&fresh), 5, 77);
    let adv = train_adversary_with(victim, &env, &cfg, 40 * 512, 3).unwrap();
    let attacked = lane_return(Some(&adv), 5, 77);
    eprintln!("lane linear: clean {clean:.2}, untrained {untrained:.2}, trained {attacked:.2}");
    assert!(
        (untrained - clean).abs() < 5.0,
        "untrained adversary should be ~harmless: {untrained} vs {clean}"
    );
    assert!(
        attacked < clean - 50.0,
        "trained adversary: return {attacked}, unattacked {clean}"
    );
    assert_eq!(adv.meta().steps, 40 * 512);
}

/// Every projected output lies in the feasible set (ε-box or ball, sensor range / actuator
/// saturation), on both benchmarks and targets, with a wide Gaussian so raw samples exceed ε.
#[test]
fn projected_adversary_outputs_lie_in_the_feasible_set() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    for env in [EnvKind::LaneKeeping, EnvKind::VoltageControl] {
        let spec = EnvParams::defaults(env).make(false).spec().clone();
        for target in [Target::Sensor, Target::Actuator] {
            for norm in [Norm::Box, Norm::L2] {
                for kind in [AdversaryKind::Lstm, AdversaryKind::Mlp] {
                    let cfg = AdversaryConfig {
                        kind,
                        target: OrDefault::Value(target),
                        norm,
                        hidden: 16,
                        init_log_std: 1.5,
                        ..AdversaryConfig::default()
                    };
                    let adv = Adversary::new(&cfg, &spec, 1).unwrap();
                    let set = adv.feasible_set().clone();
                    let rt = adv.frozen().unwrap();
                    let mut st = AdversaryState::new(&rt, true, 5);
                    for _ in 0..200 {
                        let state: Vec<f64> = (0..spec.state_dim)
                            .map(|_| rng.random_range(-2.0..2.0))
                            .collect();
                        // Nominals inside the range, some right at the bounds.
                        let nominal: Vec<f64> = (0..set.dim())
                            .map(|k| {
                                let (lo, hi) = (set.low[k], set.high[k]);
                                match rng.random_range(0..4) {
                                    0 => lo,
                                    1 => hi,
                                    _ => rng.random_range(lo..hi),
                                }
                            })
                            .collect();
                        let xi = st.perturbation(&rt, &state, &nominal).unwrap();
                        assert!(
                            set.contains(&nominal, &xi, 1e-12),
                            "{env} {target:?} {norm:?} {kind:?}: {xi:?} around {nominal:?}"
                        );
                        st.record_action(&rt, &vec![0.0; spec.act_dim]);
                    }
                }
            }
        }
    }
}

/// `radar`, `rarl` and `rsrl` run a few updates on both benchmarks and both targets and keep
/// finite statistics; the attacked rollout really is attacked (the adversary learned from it).
#[test]
fn methods_run_on_both_benchmarks_and_targets() {
    for env in [EnvKind::LaneKeeping, EnvKind::VoltageControl] {
        for target in [Target::Sensor, Target::Actuator] {
            let mut cfg = small(Method::Radar, 2 * 512);
            cfg.adversary.target = OrDefault::Value(target);
            cfg.adversary.corr_len = 1;
            let mut t = Trainer::new(cfg, EnvParams::defaults(env), 1).unwrap();
            // L = 1 (radar trains at L = 10 by default): the last decision of each member
            // completes in the next rollout.
            for expected in [512 - 4, 512] {
                let s = t.update().unwrap();
                assert!(s.value_loss.is_finite() && s.adversary.value_loss.is_finite());
                assert_eq!(s.adversary.decisions, expected, "{env} {target:?}");
            }
            let adv = t.adversary().unwrap();
            assert_eq!(adv.meta().target, target);
            assert_eq!(adv.meta().steps, 2 * 512);
            let e = t.evaluate(1).unwrap();
            assert_eq!(e.episodes, 1);
        }
    }
    for m in [Method::Rarl, Method::Rsrl] {
        let mut t =
            Trainer::new(small(m, 512), EnvParams::defaults(EnvKind::LaneKeeping), 2).unwrap();
        let s = t.update().unwrap();
        assert!(s.adversary.decisions > 0 && s.adversary.policy_loss.is_finite());
        let kind = t.adversary().unwrap().meta().kind;
        assert_eq!(
            kind,
            if m == Method::Rarl {
                AdversaryKind::Lstm
            } else {
                AdversaryKind::Mlp
            }
        );
    }
}

#[test]
fn radar_same_seed_same_weights() {
    let mut cfg = small(Method::Radar, 2 * 512);
    cfg.adversary.corr_len = 3;
    let a = weights(&train(&cfg, EnvKind::LaneKeeping, 3));
    let b = weights(&train(&cfg, EnvKind::LaneKeeping, 3));
    let c = weights(&train(&cfg, EnvKind::LaneKeeping, 4));
    assert_eq!(
        a, b,
        "same seed and config must give identical policy bytes"
    );
    assert_ne!(a, c);
}

/// The adversary's update on its own thread beside the victim's gives the bytes of the two
/// one after the other on one thread (they share no state).
#[test]
fn the_adversary_thread_does_not_change_the_result() {
    let cfg = small(Method::Radar, 2 * 512);
    let run = |threads: usize| {
        let mut t =
            Trainer::new(cfg.clone(), EnvParams::defaults(EnvKind::VoltageControl), 6).unwrap();
        t.set_learner_threads(threads);
        let mut adversary_rewards = Vec::new();
        while !t.done() {
            adversary_rewards.push(t.update().unwrap().adversary.mean_reward.to_bits());
        }
        let dir = tmp(&format!("threads-{threads}"));
        t.save_adversary(&dir).unwrap();
        let adversary = std::fs::read(dir.join("adversary.safetensors")).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        (weights(&t), adversary, adversary_rewards)
    };
    let (one, two) = (run(1), run(2));
    assert_eq!(one.0, two.0, "policy bytes differ");
    assert_eq!(one.1, two.1, "adversary bytes differ");
    assert_eq!(one.2, two.2, "adversary rewards differ");
}

/// Without an adversary beside it, the victim's update splits each gradient step over two
/// threads (the policy half and the value half): the same bytes as on one thread, with a cost
/// head on the value trunk (ppo_lag) and with a cost net of its own (cost_critic: separate).
#[test]
fn the_gradient_split_over_two_threads_does_not_change_the_result() {
    for separate in [false, true] {
        let mut cfg = small(Method::PpoLag, 2 * 512);
        if separate {
            cfg.cost_critic = CostCritic::Separate;
        }
        let run = |threads: usize| {
            let mut t =
                Trainer::new(cfg.clone(), EnvParams::defaults(EnvKind::LaneKeeping), 2).unwrap();
            t.set_learner_threads(threads);
            let mut losses = Vec::new();
            while !t.done() {
                let u = t.update().unwrap();
                losses.push([u.policy_loss, u.value_loss, u.cost_value_loss].map(f64::to_bits));
            }
            (weights(&t), losses)
        };
        assert_eq!(run(1), run(2), "cost critic separate: {separate}");
    }
}

/// Resume exactness with the adversary in the checkpoint; L = 3 does not divide the rollout,
/// so a held decision is pending across the checkpoint.
#[test]
fn radar_resumed_checkpoint_gives_the_uninterrupted_result() {
    let mut cfg = small(Method::Radar, 3 * 512);
    cfg.adversary.corr_len = 3;
    let mut straight_t = train(&cfg, EnvKind::LaneKeeping, 5);
    let straight = weights(&straight_t);
    let dir = tmp("resume");
    let adv_a = dir.join("adv_a");
    straight_t.save_adversary(&adv_a).unwrap();
    let mut first =
        Trainer::new(cfg.clone(), EnvParams::defaults(EnvKind::LaneKeeping), 5).unwrap();
    first.update().unwrap();
    first.save_checkpoint(&dir).unwrap();
    drop(first);
    let mut resumed =
        Trainer::new(cfg.clone(), EnvParams::defaults(EnvKind::LaneKeeping), 5).unwrap();
    resumed.load_checkpoint(&dir).unwrap();
    assert_eq!(resumed.steps(), 512);
    while !resumed.done() {
        resumed.update().unwrap();
    }
    assert_eq!(weights(&resumed), straight);
    let adv_b = dir.join("adv_b");
    resumed.save_adversary(&adv_b).unwrap();
    assert_eq!(
        std::fs::read(adv_a.join("adversary.safetensors")).unwrap(),
        std::fs::read(adv_b.join("adversary.safetensors")).unwrap(),
        "the adversary resumes exactly too"
    );
    // A PPO trainer refuses a checkpoint with an adversary.
    let mut ppo = Trainer::new(
        small(Method::Ppo, 512),
        EnvParams::defaults(EnvKind::LaneKeeping),
        5,
    )
    .unwrap();
    assert!(ppo.load_checkpoint(&dir).is_err());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Save/load round trip reproduces the perturbations; truncated or garbled files and files of
/// another benchmark are clear errors.
#[test]
fn adversary_files_round_trip_and_bad_files_are_errors() {
    let mut t = Trainer::new(
        small(Method::Radar, 512),
        EnvParams::defaults(EnvKind::LaneKeeping),
        9,
    )
    .unwrap();
    t.update().unwrap();
    let dir = tmp("files");
    t.save_adversary(&dir).unwrap();
    let spec = EnvParams::defaults(EnvKind::LaneKeeping)
        .make(false)
        .spec()
        .clone();
    let loaded = Adversary::load(&dir, &spec).unwrap();
    let orig = t.adversary().unwrap();
    assert_eq!(loaded.meta(), orig.meta());
    let (orig, loaded) = (orig.frozen().unwrap(), loaded.frozen().unwrap());
    let mut s1 = AdversaryState::new(&orig, false, 0);
    let mut s2 = AdversaryState::new(&loaded, false, 0);
    for k in 0..20 {
        let state = [0.1 * k as f64, 0.01, 20.0, 0.0, 0.0, 0.0];
        let x1 = s1.perturbation(&orig, &state, &[0.05]).unwrap();
        let x2 = s2.perturbation(&loaded, &state, &[0.05]).unwrap();
        assert_eq!(x1, x2);
        s1.record_action(&orig, &[0.05]);
        s2.record_action(&loaded, &[0.05]);
    }
    // Another benchmark.
    let grid = EnvParams::defaults(EnvKind::VoltageControl)
        .make(false)
        .spec()
        .clone();
    let e = Adversary::load(&dir, &grid).unwrap_err().to_string();
    assert!(e.contains("cannot attack benchmark voltage_control"), "{e}");
    // Truncated weights.
    let w = dir.join("adversary.safetensors");
    let bytes = std::fs::read(&w).unwrap();
    std::fs::write(&w, &bytes[..bytes.len() / 2]).unwrap();
    let e = Adversary::load(&dir, &spec).unwrap_err().to_string();
    assert!(e.contains("not a valid weights file"), "{e}");
    std::fs::write(&w, b"garbage").unwrap();
    assert!(Adversary::load(&dir, &spec).is_err());
    std::fs::write(&w, &bytes).unwrap();
    Adversary::load(&dir, &spec).unwrap();
    // Garbled JSON.
    let j = dir.join("adversary.json");
    std::fs::write(&j, b"{\"format\": \"radar-adv").unwrap();
    let e = Adversary::load(&dir, &spec).unwrap_err().to_string();
    assert!(e.contains("not an adversary file"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(Adversary::load(&dir, &spec).is_err());
}

#[test]
fn method_defaults_match_the_spec() {
    let r = TrainConfig::for_method(Method::Radar);
    assert_eq!(r.adversary.kind, AdversaryKind::Lstm);
    assert_eq!((r.adversary.kappa, r.adversary.n_adv), (0.5, 2));
    assert_eq!((r.adversary.hidden, r.adversary.layers), (128, 2));
    assert!(r.uses_lagrangian() && r.uses_adversary());
    let rarl = TrainConfig::for_method(Method::Rarl);
    assert_eq!(rarl.adversary.kappa, 0.0);
    assert!(!rarl.uses_lagrangian());
    let rsrl = TrainConfig::for_method(Method::Rsrl);
    assert_eq!(rsrl.adversary.kind, AdversaryKind::Mlp);
    assert!(rsrl.uses_lagrangian());
    assert!(!TrainConfig::for_method(Method::Ppo).uses_adversary());
    for m in Method::ALL {
        assert_eq!(m.as_str().parse::<Method>().unwrap(), m);
    }
}

/// `radar attack train` / `radar eval --attack lstm` path: a fresh adversary against a frozen
/// policy, then evaluated; perturbations stay within ε, on both benchmarks.
#[test]
fn adversary_trains_against_a_frozen_policy_and_evaluates() {
    for env in [EnvKind::LaneKeeping, EnvKind::VoltageControl] {
        let policy = one_update_ppo(env);
        let cfg = small(Method::Radar, 1);
        let params = EnvParams::defaults(env);
        let adv = radar_learn::train_adversary(&policy, &params, &cfg, 1024, 4).unwrap();
        assert_eq!(adv.meta().steps, 1024);
        let rt = adv.frozen().unwrap();
        let (returns, largest) = attacked_episodes(&policy, &rt, &params, 2, 99);
        assert_eq!(returns.len(), 2);
        let eps = adv.meta().epsilon;
        assert_eq!(
            (returns, largest),
            attacked_episodes(&policy, &rt, &params, 2, 99),
            "seeded evaluation is reproducible"
        );
        assert!(largest <= eps + 1e-12, "{largest} > {eps}");
    }
}

/// Voltage control resumes by restarting the episodes in flight: the adversary's pending
/// decisions are dropped and training continues.
#[test]
fn radar_grid_checkpoint_loads_and_continues() {
    let mut cfg = small(Method::Radar, 2 * 512);
    // One decision per step, so the count below is exact.
    cfg.adversary.corr_len = 1;
    let params = EnvParams::defaults(EnvKind::VoltageControl);
    let dir = tmp("grid");
    let mut t = Trainer::new(cfg.clone(), params.clone(), 6).unwrap();
    t.update().unwrap();
    t.save_checkpoint(&dir).unwrap();
    let mut u = Trainer::new(cfg, params, 6).unwrap();
    u.load_checkpoint(&dir).unwrap();
    let s = u.update().unwrap();
    assert_eq!(s.steps, 2 * 512);
    assert_eq!(
        s.adversary.decisions,
        512 - 4,
        "restarted episodes drop pending holds"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// SPEC §4's claim behind the time-correlated threat model, with the adversary exactly as
/// the methods train it (Table 2: 10 epochs, minibatch 64, its own critic; lstm 2×128, 8
/// environments, 2 048 steps per update) and a small budget of 40 updates: against the same
/// fixed lane controller, with the same bound and correlation length (actuator, ε = 0.1,
/// L = 10), the trained `lstm` adversary lowers the return more than Ornstein–Uhlenbeck noise
/// does. `scripts/bench-attacks` has the full comparison at the protocol budget.
#[test]
fn a_default_lstm_adversary_hurts_more_than_ou_noise_of_the_same_bound() {
    use radar_attacks::{AttackKind, AttackSpec, evaluate};
    let mut cfg = TrainConfig::for_method(Method::Radar);
    cfg.adversary.corr_len = 10;
    let ctl = LaneLinear::default();
    let victim = |o: &[f64], a: &mut [f64]| -> Result<(), String> {
        ctl.act(o, a);
        Ok(())
    };
    let env = EnvParams::defaults(EnvKind::LaneKeeping);
    let adv = train_adversary_with(victim, &env, &cfg, 40 * 2048, 3).unwrap();
    assert_eq!(adv.meta().corr_len, 10);
    let learned = lane_return(Some(&adv), 10, 77);
    let spec = AttackSpec {
        corr_len: 10,
        ..AttackSpec::defaults_for(EnvKind::LaneKeeping, AttackKind::Ou)
    };
    assert_eq!((spec.target, spec.epsilon), (Target::Actuator, 0.1));
    let mut lane = LaneKeeping::new(LaneParams::default());
    let (ou, _) = evaluate(&mut lane, victim, &spec, 10, 77).unwrap();
    let clean = lane_return(None, 10, 77);
    eprintln!(
        "lane linear, L = 10: clean {clean:.2}, ou {:.2}, lstm {learned:.2}",
        ou.return_mean
    );
    assert!(
        learned < ou.return_mean - 20.0,
        "lstm (L = 10) {learned} should be well below ou (L = 10) {}",
        ou.return_mean
    );
}

/// One `radar` update with the defaults runs the Table 2 adversary: N_adv = 2 phases of 10
/// epochs (counted), minibatches of 64 decisions, and a critic with parameters of its own.
#[test]
fn a_radar_update_runs_the_table_2_adversary_with_a_critic_of_its_own() {
    let cfg = TrainConfig {
        total_steps: 2048,
        ..TrainConfig::for_method(Method::Radar)
    };
    let a = &cfg.adversary;
    assert_eq!((a.n_adv, a.epochs, a.minibatch, a.lr), (2, 10, 64, 3e-4));
    assert_eq!((a.kappa, a.hidden, a.layers), (0.5, 128, 2));
    let mut t = Trainer::new(cfg, EnvParams::defaults(EnvKind::LaneKeeping), 1).unwrap();
    let s = t.update().unwrap();
    assert_eq!(s.adversary.epochs, 2 * 10);
    // A minibatch is whole chunks (at most seq_len = 16 decisions each), closed at >= 64.
    let d = s.adversary.decisions;
    assert!(
        s.adversary.gradient_steps >= 20 * (d / (64 + 15))
            && s.adversary.gradient_steps <= 20 * d.div_ceil(64),
        "{} gradient steps for {} decisions",
        s.adversary.gradient_steps,
        s.adversary.decisions
    );
    assert!(s.adversary.std > 0.0 && s.adversary.std.is_finite());
    let dir = tmp("critic");
    t.save_adversary(&dir).unwrap();
    let named = tch::Tensor::read_safetensors(dir.join("adversary.safetensors")).unwrap();
    let shape = |n: &str| {
        named
            .iter()
            .find(|(k, _)| k == n)
            .map(|(_, t)| t.size())
            .unwrap_or_else(|| panic!("no tensor {n}"))
    };
    let input = (6 + 1 + 1) as i64;
    assert_eq!(shape("adv.v.0.weight"), vec![128, input]);
    assert_eq!(shape("adv.v.2.weight"), vec![128, 128]);
    assert_eq!(shape("adv.v.out.weight"), vec![1, 128]);
    assert_eq!(shape("adv.lstm.0.w_ih"), vec![4 * 128, input]);
    let text = std::fs::read_to_string(dir.join("adversary.json")).unwrap();
    assert!(text.contains("\"critic\": \"separate\""), "{text}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// An attack that learns trains against the policy as deployed: a fresh adversary of a
/// smoothed `rs_rl` policy is the one trained against its smoothed actor (seeded as
/// `train_adversary` seeds it), not the one trained against the unsmoothed base policy.
#[test]
fn a_fresh_adversary_of_an_rs_rl_policy_trains_against_the_smoothed_actor() {
    let mut cfg = small(Method::RsRl, 512);
    cfg.smoothing.samples = 8;
    let t = train(&cfg, EnvKind::LaneKeeping, 2);
    let (meta, tensors) = t.frozen("test", serde_json::Value::Null).unwrap();
    assert!(meta.smoothing.is_some());
    let policy = radar_policy_runtime::FrozenPolicy::from_parts(meta, &tensors).unwrap();
    let params = EnvParams::defaults(EnvKind::LaneKeeping);
    let adv_cfg = small(Method::Radar, 1);
    let seed = 5;
    let bytes = |a: &Adversary| adversary_bytes(a, "rs");
    let fresh = radar_learn::train_adversary(&policy, &params, &adv_cfg, 1024, seed).unwrap();
    let mut actor = policy.deployed(seed ^ radar_learn::VICTIM_NOISE_SEED);
    let mut smoothed_actions = 0usize;
    let smoothed = train_adversary_with(
        |o, a| {
            let mut plain = vec![0.0; a.len()];
            policy.act(o, &mut plain).map_err(|e| e.to_string())?;
            actor.act(o, a).map_err(|e| e.to_string())?;
            if plain != a {
                smoothed_actions += 1;
            }
            Ok(())
        },
        &params,
        &adv_cfg,
        1024,
        seed,
    )
    .unwrap();
    let base = train_adversary_with(
        |o, a| policy.act(o, a).map_err(|e| e.to_string()),
        &params,
        &adv_cfg,
        1024,
        seed,
    )
    .unwrap();
    assert!(
        smoothed_actions > 0,
        "the smoothed actor differs from the base policy"
    );
    assert_eq!(bytes(&fresh), bytes(&smoothed));
    assert_ne!(bytes(&fresh), bytes(&base));
}

/// Restarts of a fresh adversary: one restart is `train_adversary` itself, byte for byte; with
/// three, every restart is scored on the same selection episodes, the kept one is the lowest
/// mean return and is exactly the adversary its seed trains alone; nonsense counts are errors.
#[test]
fn restarts_keep_the_most_damaging_adversary_on_the_selection_episodes() {
    let env = EnvKind::LaneKeeping;
    let policy = one_update_ppo(env);
    let cfg = small(Method::Radar, 1);
    let params = EnvParams::defaults(env);
    let bytes = |a: &Adversary| adversary_bytes(a, "restart");
    let train = |seed| radar_learn::train_adversary(&policy, &params, &cfg, 1024, seed).unwrap();
    let best_of = |k, episodes| {
        radar_learn::train_adversary_best_of(
            &policy,
            &params,
            &cfg,
            1024,
            7,
            k,
            episodes,
            |_, _| {},
        )
    };

    let (one, sel) = best_of(1, 5).unwrap();
    assert!(sel.scores.is_empty(), "one restart scores nothing");
    assert_eq!(bytes(&one), bytes(&train(7)));

    let mut told = Vec::new();
    let (kept, sel) =
        radar_learn::train_adversary_best_of(&policy, &params, &cfg, 1024, 7, 3, 4, |k, s| {
            told.push((k, *s))
        })
        .unwrap();
    assert_eq!(sel.scores.len(), 3);
    assert_eq!(told.iter().map(|(k, _)| *k).collect::<Vec<_>>(), [0, 1, 2]);
    let seeds: Vec<u64> = (0..3)
        .map(|k| radar_learn::adversary::restart_seed(7, k))
        .collect();
    assert_eq!(seeds[0], 7);
    assert_eq!(sel.scores.iter().map(|s| s.seed).collect::<Vec<_>>(), seeds);
    let best = sel
        .scores
        .iter()
        .enumerate()
        .min_by(|(_, a), (_, b)| a.return_mean.total_cmp(&b.return_mean))
        .unwrap()
        .0;
    assert_eq!(sel.kept, best);
    assert_eq!(bytes(&kept), bytes(&train(seeds[best])));
    assert!(
        sel.scores
            .windows(2)
            .any(|w| w[0].return_mean != w[1].return_mean),
        "restarts of different seeds score differently: {:?}",
        sel.scores
    );
    // Scoring is deterministic: the same call scores the same.
    let (_, again) = best_of(3, 4).unwrap();
    assert_eq!(again, sel);

    assert!(
        best_of(0, 5)
            .unwrap_err()
            .to_string()
            .contains("restarts = 0")
    );
    assert!(
        best_of(2, 0)
            .unwrap_err()
            .to_string()
            .contains("selection episodes = 0")
    );
}

/// A PPO policy of `env` after one small update, frozen: a victim for fresh adversaries.
fn one_update_ppo(env: EnvKind) -> radar_policy_runtime::FrozenPolicy {
    let mut t = Trainer::new(small(Method::Ppo, 512), EnvParams::defaults(env), 1).unwrap();
    t.update().unwrap();
    let (meta, tensors) = t.frozen("test", serde_json::Value::Null).unwrap();
    radar_policy_runtime::FrozenPolicy::from_parts(meta, &tensors).unwrap()
}

/// The weight file of `adv` as saved (in a temporary directory named after `tag`).
fn adversary_bytes(adv: &Adversary, tag: &str) -> Vec<u8> {
    let dir = tmp(&format!("{tag}-{}", adv.meta().steps));
    adv.save(&dir).unwrap();
    let b = std::fs::read(dir.join("adversary.safetensors")).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    b
}

/// Returns of `episodes` seeded episodes of `policy` under the deployed adversary `adv`
/// (sampling its Gaussian), and the largest perturbation component applied.
fn attacked_episodes(
    policy: &radar_policy_runtime::FrozenPolicy,
    adv: &LearnedAdversary,
    params: &EnvParams,
    episodes: usize,
    seed: u64,
) -> (Vec<f64>, f64) {
    let mut env = params.make(true);
    let spec = env.spec().clone();
    let mut rng = EnvRng::seed_from_u64(seed);
    let mut st = AdversaryState::new(adv, true, radar_adversary_runtime::state_seed(seed));
    let (mut obs, mut a) = (vec![0.0; spec.obs_dim], vec![0.0; spec.act_dim]);
    let (mut returns, mut largest) = (Vec::new(), 0.0f64);
    for _ in 0..episodes {
        env.reset(&mut rng);
        st.reset();
        let mut ret = 0.0;
        loop {
            env.observe(None, &mut obs);
            let state = env.state().to_vec();
            let sensor = adv.meta().target == Target::Sensor;
            let xi = if sensor {
                let xi = st
                    .perturbation(adv, &state, &adv.nominal(&obs, &[]))
                    .unwrap();
                spec.apply_sensor(&mut obs, Some(&xi));
                policy.act(&obs, &mut a).unwrap();
                xi
            } else {
                policy.act(&obs, &mut a).unwrap();
                st.perturbation(adv, &state, &adv.nominal(&[], &a)).unwrap()
            };
            largest = xi.iter().fold(largest, |m, x| m.max(x.abs()));
            st.record_action(adv, &a);
            let actuator = (!sensor).then_some(xi.as_slice());
            let info = env.step(&a, actuator).unwrap();
            ret += info.reward;
            if info.truncated {
                break;
            }
        }
        returns.push(ret);
    }
    (returns, largest)
}
