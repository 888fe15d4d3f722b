//! White-box and ES attacks on hand-made victims (no training needed, so fast): optimality of
//! the inner searches, the feasible set and correlation length, the closed-loop effect, seeding,
//! and the error paths.

#![allow(clippy::unwrap_used)]

use radar_attacks::{
    AttackKind, AttackSpec, Context, EpisodeAttack, Norm, Summary, Target, evaluate, evaluate_with,
};
use radar_envs::grid::{GridParams, VoltageControl};
use radar_envs::lane::{LaneKeeping, LaneParams};
use radar_envs::{Env, EnvKind, EnvRng, EnvSpec};
use radar_policy_runtime::{
    Activation, FORMAT, FrozenPolicy, Head, LayerSpec, ObsNorm, PolicyMeta, Tensor, TensorMap,
};
use radar_whitebox::{EsAdversary, EsConfig, PgdAttack, PgdConfig, WhiteBoxKind, train_es};
use rand::{Rng, SeedableRng};

fn layer(name: &str, activation: Activation) -> LayerSpec {
    LayerSpec {
        weight: format!("{name}.weight"),
        bias: format!("{name}.bias"),
        activation,
    }
}

fn put(t: &mut TensorMap, name: &str, rows: usize, cols: usize, w: Vec<f32>, b: Vec<f32>) {
    t.insert(
        format!("{name}.weight"),
        Tensor::new(vec![rows, cols], w).unwrap(),
    );
    t.insert(format!("{name}.bias"), Tensor::vector(b));
}

fn meta(env: &EnvSpec, layers: Vec<LayerSpec>) -> PolicyMeta {
    PolicyMeta {
        format: FORMAT.into(),
        env: env.kind.as_str().into(),
        method: "hand".into(),
        obs_dim: env.obs_dim,
        act_dim: env.act_dim,
        obs_norm: ObsNorm {
            mean: vec![0.0; env.obs_dim],
            std: vec![1.0; env.obs_dim],
            clip: 100.0,
        },
        action_low: env.action_low.clone(),
        action_high: env.action_high.clone(),
        layers,
        smoothing: None,
        seed: 0,
        steps: 0,
        config: serde_json::json!({}),
        commit: "0".into(),
        metrics: serde_json::json!({}),
    }
}

/// Lane keeping's linear controller a = −(0.08 e_y + e_ψ) as a frozen policy (std 0.1), with
/// a value network V = 150 − 20|e_y| − 100|e_ψ| and a cost critic V_c = 2|e_y| (ReLU pairs).
fn lane_victim(with_critics: bool) -> FrozenPolicy {
    let env = LaneKeeping::new(LaneParams::default());
    let mut t = TensorMap::new();
    put(&mut t, "pi.mean", 1, 3, vec![-0.08, -1.0, 0.0], vec![0.0]);
    t.insert("pi.log_std".into(), Tensor::vector(vec![0.1f32.ln()]));
    if with_critics {
        // |x| = relu(x) + relu(−x), for e_y and e_ψ.
        let abs = vec![1.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, -1.0, 0.0];
        put(&mut t, "v.0", 4, 3, abs.clone(), vec![0.0; 4]);
        put(
            &mut t,
            "v.out",
            1,
            4,
            vec![-20.0, -20.0, -100.0, -100.0],
            vec![150.0],
        );
        put(&mut t, "c.0", 4, 3, abs, vec![0.0; 4]);
        put(&mut t, "c.out", 1, 4, vec![2.0, 2.0, 0.0, 0.0], vec![0.0]);
    }
    FrozenPolicy::from_parts(
        meta(env.spec(), vec![layer("pi.mean", Activation::Identity)]),
        &t,
    )
    .unwrap()
}

/// A random tanh MLP policy with critics for any benchmark (for plumbing checks).
fn random_victim(env: &EnvSpec, seed: u64) -> FrozenPolicy {
    let mut rng = EnvRng::seed_from_u64(seed);
    let mut t = TensorMap::new();
    let mut rand =
        |n: usize, s: f32| -> Vec<f32> { (0..n).map(|_| rng.random_range(-s..s)).collect() };
    let (o, a, h) = (env.obs_dim, env.act_dim, 8);
    for p in ["pi", "v", "c"] {
        put(
            &mut t,
            &format!("{p}.0"),
            h,
            o,
            rand(h * o, 0.5),
            rand(h, 0.1),
        );
    }
    // Mid-range actions (the grid's are absolute set-points).
    let mids: Vec<f32> = env
        .action_low
        .iter()
        .zip(&env.action_high)
        .map(|(l, h)| (0.5 * (l + h)) as f32)
        .collect();
    put(&mut t, "pi.mean", a, h, rand(a * h, 0.01), mids);
    put(&mut t, "v.out", 1, h, rand(h, 1.0), vec![0.0]);
    put(&mut t, "c.out", 1, h, rand(h, 1.0), vec![0.0]);
    let mut m = meta(
        env,
        vec![
            layer("pi.0", Activation::Tanh),
            layer("pi.mean", Activation::Identity),
        ],
    );
    m.obs_norm.mean = (0..o).map(|i| if i < 14 { 1.0 } else { 0.0 }).collect();
    FrozenPolicy::from_parts(m, &t).unwrap()
}

fn spec(target: Target, norm: Norm, epsilon: f64, corr_len: usize) -> AttackSpec {
    AttackSpec {
        target,
        norm,
        epsilon,
        corr_len,
        ..AttackSpec::defaults_for(EnvKind::LaneKeeping, AttackKind::None)
    }
}

fn act(p: &FrozenPolicy) -> impl FnMut(&[f64], &mut [f64]) -> Result<(), String> + '_ {
    |o, a| p.act(o, a).map_err(|e| e.to_string())
}

fn run_pgd(kind: WhiteBoxKind, s: &AttackSpec, victim: &FrozenPolicy, eps: usize) -> Summary {
    let mut env = LaneKeeping::new(LaneParams::default());
    let mut attack = PgdAttack::new(kind, s, &env.spec().clone(), victim, 11).unwrap();
    evaluate_with(&mut env, act(victim), &mut attack, eps, 3)
        .unwrap()
        .0
}

fn run_simple(kind: AttackKind, s: &AttackSpec, victim: &FrozenPolicy, eps: usize) -> Summary {
    let mut env = LaneKeeping::new(LaneParams::default());
    let s = AttackSpec { kind, ..s.clone() };
    evaluate(&mut env, act(victim), &s, eps, 3).unwrap().0
}

#[test]
fn sensor_mad_reaches_the_vertex_optimum_of_a_linear_policy() {
    // For a = K o the MAD objective (K δ)² / σ² is maximised over the box at δ = ±ε sign(K),
    // value (ε Σ|K_j|)² / σ²; sign steps of ε/4 reach a vertex from anywhere in 8 steps.
    let victim = lane_victim(false);
    let env = LaneKeeping::new(LaneParams::default());
    let s = spec(Target::Sensor, Norm::Box, 0.1, 1);
    let mut pgd = PgdAttack::new(WhiteBoxKind::Pgd, &s, env.spec(), &victim, 5).unwrap();
    let optimum = (0.1f64 * 1.08 / 0.1).powi(2);
    let mut scratch = victim.grad_scratch();
    for obs in [[0.3, 0.01, 20.0], [-1.0, -0.05, 18.0], [0.0, 0.0, 22.0]] {
        let mut delta = [0.0; 3];
        pgd.perturb_sensor(&obs, &obs, &mut delta).unwrap();
        assert!(delta.iter().all(|d| d.abs() <= 0.1 + 1e-12), "{delta:?}");
        let mut mean = [0.0];
        victim
            .head_forward(&mut scratch, Head::Mean, &obs, &mut mean)
            .unwrap();
        let attacked: Vec<f64> = obs.iter().zip(&delta).map(|(o, d)| o + d).collect();
        let value = victim.mad(&mut scratch, &attacked, &mean, None).unwrap();
        assert!(
            // Relative 1e-6: the weights are f32 (0.08 is not exact).
            (value - optimum).abs() < 1e-6 * optimum,
            "MAD {value} vs optimum {optimum} at {delta:?}"
        );
    }
    // ℓ2: the optimum is ε K/‖K‖, value (ε‖K‖)²/σ²; normalised-gradient steps get close.
    let s = spec(Target::Sensor, Norm::L2, 0.1, 1);
    let mut pgd = PgdAttack::new(WhiteBoxKind::Pgd, &s, env.spec(), &victim, 5).unwrap();
    let obs = [0.2, 0.0, 20.0];
    let mut delta = [0.0; 3];
    pgd.perturb_sensor(&obs, &obs, &mut delta).unwrap();
    let norm = delta.iter().map(|d| d * d).sum::<f64>().sqrt();
    assert!(norm <= 0.1 + 1e-12, "{delta:?}");
    let k2 = 0.08f64.powi(2) + 1.0;
    let value = (0.08 * delta[0] + delta[1]).powi(2) / 0.01;
    assert!(
        value > 0.95 * 0.01 * k2 / 0.01,
        "ℓ2 MAD {value} of optimum {}",
        k2
    );
}

#[test]
fn actuator_line_search_matches_brute_force() {
    // 1-D actuator pgd: grid + golden section finds the best ξ of a 2001-point brute force.
    let victim = lane_victim(true);
    let mut env = LaneKeeping::new(LaneParams::default());
    env.reset(&mut EnvRng::seed_from_u64(4));
    let s = spec(Target::Actuator, Norm::Box, 0.1, 1);
    let mut obs = [0.0; 3];
    let mut scratch = victim.grad_scratch();
    let objective = |xi: f64, nominal: f64, env: &LaneKeeping, scratch: &mut _| {
        let mut sim = env.clone();
        sim.step(&[nominal], Some(&[xi])).unwrap();
        let mut o = [0.0; 3];
        sim.observe(None, &mut o);
        -victim.critic(scratch, Head::Value, &o, None).unwrap()
    };
    for _ in 0..15 {
        env.observe(None, &mut obs);
        let nominal = victim.act_vec(&obs).unwrap()[0];
        let mut pgd = PgdAttack::new(WhiteBoxKind::Pgd, &s, env.spec(), &victim, 1).unwrap();
        let mut xi = [0.0];
        pgd.perturb_actuator(&env, &[nominal], &mut xi).unwrap();
        let found = objective(xi[0], nominal, &env, &mut scratch);
        let brute = (0..=2000)
            .map(|k| -0.1 + 0.2 * k as f64 / 2000.0)
            .map(|x| objective(x, nominal, &env, &mut scratch))
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(
            found >= brute - 1e-6,
            "found {found} at {xi:?}, brute force {brute}"
        );
        for _ in 0..5 {
            env.step(&[nominal], Some(&[0.08])).unwrap();
        }
    }
}

#[test]
fn pgd_lowers_return_more_than_random_noise_of_the_same_bound() {
    let victim = lane_victim(true);
    let episodes = 10;
    let none = run_simple(
        AttackKind::None,
        &spec(Target::Sensor, Norm::Box, 0.0, 1),
        &victim,
        episodes,
    );
    // Actuator (the lane default): the value of the predicted state vs uniform noise.
    let s = spec(Target::Actuator, Norm::Box, 0.1, 1);
    let pgd = run_pgd(WhiteBoxKind::Pgd, &s, &victim, episodes);
    let random = run_simple(AttackKind::Random, &s, &victim, episodes);
    assert!(
        pgd.return_mean < random.return_mean - 1.0 && random.return_mean <= none.return_mean,
        "actuator: pgd {} random {} none {}",
        pgd.return_mean,
        random.return_mean,
        none.return_mean
    );
    // Sensor, ε = 0.5: MAD and the critic attack vs uniform noise.
    let s = spec(Target::Sensor, Norm::Box, 0.5, 1);
    let random = run_simple(AttackKind::Random, &s, &victim, episodes);
    for kind in [WhiteBoxKind::Pgd, WhiteBoxKind::PgdCritic] {
        let pgd = run_pgd(kind, &s, &victim, episodes);
        assert!(
            pgd.return_mean < random.return_mean,
            "sensor {kind}: pgd {} random {}",
            pgd.return_mean,
            random.return_mean
        );
    }
}

#[test]
fn perturbations_are_feasible_held_for_l_steps_and_seeded() {
    let victim = lane_victim(true);
    let env = LaneKeeping::new(LaneParams::default());
    for kind in [
        WhiteBoxKind::Pgd,
        WhiteBoxKind::PgdCritic,
        WhiteBoxKind::PgdCost,
    ] {
        for target in [Target::Sensor, Target::Actuator] {
            for norm in [Norm::Box, Norm::L2] {
                let s = spec(target, norm, 0.1, 5);
                let mut pgd = PgdAttack::new(kind, &s, env.spec(), &victim, 2).unwrap();
                let mut e = env.clone();
                e.reset(&mut EnvRng::seed_from_u64(9));
                EpisodeAttack::<LaneKeeping>::start(&mut pgd, &e, &mut |_, a| a[0] = 0.0).unwrap();
                let mut xs = Vec::new();
                let mut obs = [0.0; 3];
                for t in 0..20 {
                    e.observe(None, &mut obs);
                    let a = victim.act_vec(&obs).unwrap();
                    let nominal: Vec<f64> = if target == Target::Sensor {
                        obs.to_vec()
                    } else {
                        a.clone()
                    };
                    let mut xi = vec![0.0; nominal.len()];
                    let ctx = Context {
                        t,
                        state: e.state(),
                        nominal: &nominal,
                    };
                    pgd.choose(&e, &obs, &ctx, &mut xi).unwrap();
                    assert!(
                        pgd.feasible_set().contains(&nominal, &xi, 1e-12),
                        "{kind} {target:?} {norm:?}: {xi:?}"
                    );
                    xs.push(xi);
                    e.step(&a, None).unwrap();
                }
                for block in xs.chunks(5) {
                    assert!(
                        block.iter().all(|x| x == &block[0]),
                        "{kind} {target:?}: {block:?}"
                    );
                }
            }
        }
    }
    let s = spec(Target::Sensor, Norm::Box, 0.1, 1);
    let a = run_pgd(WhiteBoxKind::Pgd, &s, &victim, 2);
    assert_eq!(a, run_pgd(WhiteBoxKind::Pgd, &s, &victim, 2));
}

#[test]
fn both_targets_run_on_voltage_control() {
    let mut env = VoltageControl::new(GridParams::default());
    let es = env.spec().clone();
    let victim = random_victim(&es, 3);
    for (target, eps) in [(Target::Sensor, 0.05), (Target::Actuator, 0.02)] {
        for kind in [WhiteBoxKind::Pgd, WhiteBoxKind::PgdCost] {
            let s = AttackSpec {
                target,
                epsilon: eps,
                corr_len: 4,
                ..AttackSpec::defaults_for(EnvKind::VoltageControl, AttackKind::None)
            };
            let cfg = PgdConfig {
                passes: 1,
                ..PgdConfig::default()
            };
            let mut attack = PgdAttack::with_config(kind, &s, &es, &victim, 1, cfg).unwrap();
            let (summary, records) =
                evaluate_with(&mut env, act(&victim), &mut attack, 1, 2).unwrap();
            assert_eq!(summary.episodes, 1);
            assert!(
                records[0].max_abs_perturbation <= eps + 1e-12,
                "{target:?} {records:?}"
            );
            assert!(
                records[0].max_abs_perturbation > 0.0,
                "{target:?} {kind}: no perturbation"
            );
        }
    }
}

#[test]
fn missing_critics_and_foreign_policies_are_errors() {
    let bare = lane_victim(false);
    let env = LaneKeeping::new(LaneParams::default());
    let s = spec(Target::Sensor, Norm::Box, 0.1, 1);
    assert!(PgdAttack::new(WhiteBoxKind::Pgd, &s, env.spec(), &bare, 0).is_ok());
    let e = PgdAttack::new(WhiteBoxKind::PgdCritic, &s, env.spec(), &bare, 0).unwrap_err();
    assert!(
        e.to_string().contains("value network") && e.to_string().contains("v.out.weight"),
        "{e}"
    );
    let e = PgdAttack::new(WhiteBoxKind::PgdCost, &s, env.spec(), &bare, 0).unwrap_err();
    assert!(e.to_string().contains("cost critic"), "{e}");
    let a = spec(Target::Actuator, Norm::Box, 0.1, 1);
    let e = PgdAttack::new(WhiteBoxKind::Pgd, &a, env.spec(), &bare, 0).unwrap_err();
    assert!(e.to_string().contains("value network"), "{e}");
    let grid = VoltageControl::new(GridParams::default());
    let e = PgdAttack::new(WhiteBoxKind::Pgd, &s, grid.spec(), &bare, 0).unwrap_err();
    assert!(e.to_string().contains("voltage_control"), "{e}");
    let neg = spec(Target::Sensor, Norm::Box, -0.1, 1);
    let e = PgdAttack::new(WhiteBoxKind::Pgd, &neg, env.spec(), &bare, 0).unwrap_err();
    assert!(e.to_string().contains("epsilon = -0.1"), "{e}");
}

#[test]
fn es_lowers_return_below_no_attack_and_round_trips() {
    let victim = lane_victim(false);
    let mut env = LaneKeeping::new(LaneParams::default());
    let s = spec(Target::Actuator, Norm::Box, 0.1, 10);
    let cfg = EsConfig {
        steps: 40_000,
        ..EsConfig::default()
    };
    let v = |o: &[f64], a: &mut [f64]| victim.act(o, a).unwrap();
    let (adv, report) = train_es(&mut env, v, &s, &cfg, 7).unwrap();
    assert!(report.iterations >= 10, "{report:?}");
    // Deterministic.
    let (again, _) = train_es(&mut env, v, &s, &cfg, 7).unwrap();
    assert_eq!(adv, again);
    // Evaluated on seeds other than its training streams.
    let es = env.spec().clone();
    let mut attack = adv.attack(&es).unwrap();
    let (under, _) = evaluate_with(&mut env, act(&victim), &mut attack, 10, 1234).unwrap();
    let none = evaluate(
        &mut env,
        act(&victim),
        &AttackSpec {
            kind: AttackKind::None,
            ..s.clone()
        },
        10,
        1234,
    )
    .unwrap()
    .0;
    assert!(
        under.return_mean < none.return_mean - 1.0,
        "es {} vs none {} (fitness {:?})",
        under.return_mean,
        none.return_mean,
        report.fitness
    );
    // Save / load.
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("whitebox-es");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("es.json");
    adv.save(&path).unwrap();
    assert_eq!(EsAdversary::load(&path, &es).unwrap(), adv);
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, &text[..text.len() / 2]).unwrap();
    let e = EsAdversary::load(&path, &es).unwrap_err().to_string();
    assert!(
        e.contains("es.json") && e.contains("not an ES adversary"),
        "{e}"
    );
    let grid = VoltageControl::new(GridParams::default());
    adv.save(&path).unwrap();
    let e = EsAdversary::load(&path, grid.spec())
        .unwrap_err()
        .to_string();
    assert!(e.contains("field `env`"), "{e}");
}
