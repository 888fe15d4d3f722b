//! What an adversary learned is what the pure-Rust runtime (radar-adversary-runtime, the owner
//! of `radar-adversary-v1`) deploys: a tiny `lstm` (lane keeping, actuator) and `mlp` (voltage
//! control, sensor) adversary are trained, exported in memory (`Adversary::frozen`) and saved,
//! and over multi-step attacked episodes the runtime's perturbations equal, to 1e-5, the
//! training network's mean (libtorch, `Adversary::mean_step`) held and projected as the format
//! specifies; the in-memory export and the saved files give the same perturbations exactly.

#![allow(
    clippy::unwrap_used,
    reason = "test helpers: a failed unwrap is a failed test"
)]

use radar_adversary_runtime::{AdversaryState, LearnedAdversary};
use radar_attacks::Target;
use radar_envs::{Env, EnvKind, EnvRng};
use radar_learn::config::{AdversaryConfig, AdversaryKind, Method, TrainConfig};
use radar_learn::{Adversary, EnvParams, train_adversary_with};
use rand::SeedableRng;

fn victim(o: &[f64], a: &mut [f64]) -> Result<(), String> {
    for (k, v) in a.iter_mut().enumerate() {
        *v = -0.3 * o[k % o.len()];
    }
    Ok(())
}

fn trained(
    env: EnvKind,
    kind: AdversaryKind,
    corr_len: usize,
    mean_scale: f64,
) -> (EnvParams, Adversary) {
    let base = TrainConfig::for_method(Method::Radar);
    let cfg = TrainConfig {
        num_envs: 2,
        rollout_len: 64,
        adversary: AdversaryConfig {
            kind,
            corr_len,
            hidden: 128,
            layers: 2,
            epochs: 1,
            minibatch: 32,
            seq_len: 4,
            mean_scale,
            ..base.adversary.clone()
        },
        ..base
    };
    let params = EnvParams::defaults(env);
    let adv = train_adversary_with(victim, &params, &cfg, 128, 9).unwrap();
    (params, adv)
}

fn agree(env_kind: EnvKind, kind: AdversaryKind, corr_len: usize, steps: usize, scale: f64) {
    let (params, adv) = trained(env_kind, kind, corr_len, scale);
    assert_eq!(adv.meta().mean_scale, scale);
    let dir = std::env::temp_dir().join(format!(
        "radar-adv-runtime-{}-{}-{}",
        std::process::id(),
        env_kind.as_str(),
        corr_len
    ));
    adv.save(&dir).unwrap();
    let mut env = params.make(true);
    let spec = env.spec().clone();
    let rt = LearnedAdversary::load(&dir, &spec).unwrap();
    let frozen = adv.frozen().unwrap();
    assert_eq!(
        frozen.meta(),
        rt.meta(),
        "the in-memory export is the saved file"
    );
    assert!(adv.meta().input_norm.count > 0, "the normaliser saw data");
    let sensor = adv.meta().target == Target::Sensor;
    let corr_len = adv.meta().corr_len;
    let mut rng = EnvRng::seed_from_u64(4);
    let mut r_st = AdversaryState::new(&rt, false, 77);
    let mut f_st = AdversaryState::new(&frozen, false, 77);
    let (mut obs, mut act) = (vec![0.0; spec.obs_dim], vec![0.0; spec.act_dim]);
    let mut worst = 0.0f64;
    let mut moved = false;
    for episode in 0..2 {
        env.reset(&mut rng);
        r_st.reset();
        f_st.reset();
        let mut hidden = Vec::new();
        let mut prev_a = vec![0.0; spec.act_dim];
        let mut prev_xi = vec![0.0; adv.meta().xi_dim];
        let mut held = Vec::new();
        for t in 0..steps {
            env.observe(None, &mut obs);
            let state = env.state().to_vec();
            if !sensor {
                victim(&obs, &mut act).unwrap();
            }
            let nominal = rt.nominal(&obs, &act);
            if t % corr_len == 0 {
                let raw: Vec<f64> = [state.as_slice(), &prev_a, &prev_xi].concat();
                held = adv.mean_step(&raw, &mut hidden).unwrap();
            }
            let x_t = adv.project(&held, &nominal);
            let x_r = r_st.perturbation(&rt, &state, &nominal).unwrap();
            assert_eq!(x_r, f_st.perturbation(&frozen, &state, &nominal).unwrap());
            for (a, b) in x_t.iter().zip(&x_r) {
                worst = worst.max((a - b).abs());
                assert!(
                    (a - b).abs() <= 1e-5,
                    "{env_kind} {kind} episode {episode} step {t}: {x_t:?} vs {x_r:?}"
                );
            }
            moved |= x_t.iter().any(|x| x.abs() > 1e-4);
            let xi = if sensor {
                spec.apply_sensor(&mut obs, Some(&x_r));
                victim(&obs, &mut act).unwrap();
                None
            } else {
                Some(x_r.clone())
            };
            r_st.record_action(&rt, &act);
            f_st.record_action(&frozen, &act);
            prev_a = radar_attacks::nominal(&spec, Target::Actuator, &[], &act);
            prev_xi = x_r;
            if env.step(&act, xi.as_deref()).unwrap().truncated {
                break;
            }
        }
    }
    assert!(moved, "{env_kind} {kind}: the adversary perturbs");
    eprintln!("{env_kind} {kind}: largest difference {worst:e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_deployed_lstm_actuator_adversary_computes_what_was_trained() {
    // A mean range beyond the bound (`adversary.mean_scale`) travels in the format too.
    agree(EnvKind::LaneKeeping, AdversaryKind::Lstm, 3, 60, 1.5);
}

#[test]
fn a_deployed_mlp_sensor_adversary_computes_what_was_trained() {
    agree(EnvKind::VoltageControl, AdversaryKind::Mlp, 1, 24, 1.0);
}
