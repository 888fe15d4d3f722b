//! Inference latency of a frozen 2×256 ReLU MLP (the default RADAR actor). Target: ≤ 10 µs
//! per deterministic action. Run with `cargo bench -p radar-policy-runtime`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use radar_policy_runtime::{
    Activation, FORMAT, FrozenPolicy, LayerSpec, ObsNorm, PolicyMeta, Smoothing, Tensor, TensorMap,
};
use rand::SeedableRng;

fn policy(obs_dim: usize, act_dim: usize, hidden: Activation) -> FrozenPolicy {
    let dims = [obs_dim, 256, 256, act_dim];
    let names = ["pi.0", "pi.2", "pi.mean"];
    let mut tensors = TensorMap::new();
    let mut layers = Vec::new();
    for (k, name) in names.iter().enumerate() {
        let (i, o) = (dims[k], dims[k + 1]);
        let w = (0..o * i)
            .map(|n| ((n as f32) * 0.37).sin() / (i as f32).sqrt())
            .collect();
        tensors.insert(
            format!("{name}.weight"),
            Tensor::new(vec![o, i], w).expect("bench: shape"),
        );
        tensors.insert(format!("{name}.bias"), Tensor::vector(vec![0.01; o]));
        layers.push(LayerSpec {
            weight: format!("{name}.weight"),
            bias: format!("{name}.bias"),
            activation: if k + 1 == names.len() {
                Activation::Identity
            } else {
                hidden
            },
        });
    }
    let meta = PolicyMeta {
        format: FORMAT.into(),
        env: "bench".into(),
        method: "ppo".into(),
        obs_dim,
        act_dim,
        obs_norm: ObsNorm {
            mean: vec![0.0; obs_dim],
            std: vec![1.0; obs_dim],
            clip: 10.0,
        },
        action_low: vec![-1.0; act_dim],
        action_high: vec![1.0; act_dim],
        layers,
        smoothing: None,
        seed: 0,
        steps: 0,
        config: serde_json::Value::Null,
        commit: String::new(),
        metrics: serde_json::Value::Null,
    };
    FrozenPolicy::from_parts(meta, &tensors).expect("bench: valid policy")
}

fn bench(c: &mut Criterion) {
    for (obs_dim, act_dim) in [(3, 1), (64, 8)] {
        let p = policy(obs_dim, act_dim, Activation::Relu);
        let obs: Vec<f64> = (0..obs_dim).map(|i| (i as f64 * 0.3).cos()).collect();
        let mut out = vec![0.0; act_dim];
        c.bench_function(&format!("act 2x256 obs{obs_dim} act{act_dim}"), |b| {
            b.iter(|| {
                p.act(black_box(&obs), black_box(&mut out))
                    .expect("bench: act")
            })
        });
        let mut scratch = p.scratch();
        c.bench_function(&format!("act_with 2x256 obs{obs_dim} act{act_dim}"), |b| {
            b.iter(|| {
                p.act_with(&mut scratch, black_box(&obs), black_box(&mut out))
                    .expect("bench: act_with")
            })
        });
    }
    // tanh keeps every hidden unit non-zero: the dense worst case of the column-skipping kernel.
    let p = policy(3, 1, Activation::Tanh);
    let mut out = [0.0];
    c.bench_function("act 2x256 tanh obs3 act1", |b| {
        b.iter(|| {
            p.act(black_box(&[0.1, 0.2, 0.3]), black_box(&mut out))
                .expect("bench: act")
        })
    });
    let p = policy(3, 1, Activation::Relu);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let s = Smoothing {
        sigma: 0.1,
        samples: 32,
    };
    c.bench_function("act_smoothed 2x256 obs3 act1 samples32", |b| {
        b.iter(|| {
            p.act_smoothed(black_box(&[0.1, 0.2, 0.3]), s, &mut rng, &mut out)
                .expect("bench: smoothed")
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
