//! The runtime's critic values and gradients agree with the trainer's tch networks and
//! autograd (value network and cost critic of an exported actor-critic, through the
//! observation normaliser and its clip).

#![allow(clippy::unwrap_used)]

use radar_learn::{ActorCritic, ActorCriticConfig, ExportInfo, ObsNormalizer, freeze};
use radar_policy_runtime::Head;
use tch::{Device, Kind, Tensor};

#[test]
fn critic_values_and_gradients_match_tch_autograd() {
    radar_learn::torch_single_thread();
    let cfg = ActorCriticConfig {
        orthogonal_init: false,
        cost_critic: true,
        pi_hidden: vec![32, 32],
        v_hidden: vec![32, 32],
        ..ActorCriticConfig::new(4, 2)
    };
    let ac = ActorCritic::new(cfg, Device::Cpu, 5).unwrap();
    let mut norm = ObsNormalizer::new(4, 3.0).unwrap();
    let data: Vec<f64> = (0..400)
        .map(|i| ((i * 37 % 101) as f64 / 101.0 - 0.5) * (1.0 + (i % 4) as f64))
        .collect();
    norm.update_batch(&data).unwrap();
    let info = ExportInfo {
        env: "lane_keeping".into(),
        method: "ppo".into(),
        action_low: vec![-1.0; 2],
        action_high: vec![1.0; 2],
        smoothing: None,
        seed: 5,
        steps: 0,
        config: serde_json::json!({}),
        commit: "0".into(),
        metrics: serde_json::json!({}),
    };
    let policy = freeze(&ac, &norm, info).unwrap();
    let mut s = policy.grad_scratch();
    let mut grad = [0.0; 4];
    let mut checked = 0;
    for k in 0..50 {
        // Some observations beyond the clip (±3 std), where the gradient is zero.
        let obs: Vec<f64> = (0..4)
            .map(|j| ((k * 7 + j * 13) % 29) as f64 / 29.0 * 8.0 - 4.0)
            .collect();
        for head in [Head::Value, Head::CostValue] {
            let x = Tensor::from_slice(&obs)
                .view([1, 4])
                .set_requires_grad(true);
            let n = norm.apply_tensor(&x).unwrap();
            let y = match head {
                Head::Value => ac.value(&n).unwrap(),
                _ => ac.cost_value(&n).unwrap(),
            };
            y.sum(Kind::Float).backward();
            let want_v = y.double_value(&[0]);
            let want_g = Vec::<f64>::try_from(&x.grad().to_kind(Kind::Double).view([4])).unwrap();
            let v = policy.critic(&mut s, head, &obs, Some(&mut grad)).unwrap();
            assert!(
                (v - want_v).abs() < 1e-4 * (1.0 + want_v.abs()),
                "{head:?}: {v} vs {want_v}"
            );
            let scale = want_g.iter().map(|g| g.abs()).fold(1e-3, f64::max);
            for (g, w) in grad.iter().zip(&want_g) {
                assert!(
                    (g - w).abs() < 1e-4 * scale,
                    "{head:?} at {obs:?}: {grad:?} vs {want_g:?}"
                );
            }
            checked += usize::from(want_g.iter().any(|g| *g != 0.0));
        }
    }
    assert!(checked > 50, "only {checked} non-zero gradients compared");
}
