//! The tch networks, their export and the pure-Rust runtime agree; exports are deterministic.

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns; a panic is the failure report

use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard, PoisonError};

use radar_learn::{
    ActorCritic, ActorCriticConfig, ExportInfo, ObsNormalizer, export_policy, freeze,
};
use radar_policy_runtime::{Activation, FrozenPolicy};
use tch::{Device, Kind, Tensor};

/// torch's generator and thread settings are process-global: tests in this binary take turns.
static TORCH: Mutex<()> = Mutex::new(());

fn torch() -> MutexGuard<'static, ()> {
    let guard = TORCH.lock().unwrap_or_else(PoisonError::into_inner);
    radar_learn::torch_single_thread();
    guard
}

fn tmp(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("learn")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Deterministic standard normals without touching torch's generator (splitmix64 + Box-Muller).
struct Normals(u64);
impl Normals {
    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        ((z >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

const OBS_DIM: usize = 5;
const SCALE: [f64; OBS_DIM] = [1.0, 10.0, 0.1, 3.0, 100.0];
const OFFSET: [f64; OBS_DIM] = [0.0, -5.0, 0.3, 2.0, 50.0];

fn observations(rng: &mut Normals, n: usize, spread: f64) -> Vec<f64> {
    (0..n * OBS_DIM)
        .map(|i| OFFSET[i % OBS_DIM] + spread * SCALE[i % OBS_DIM] * rng.normal())
        .collect()
}

fn info(low: Vec<f64>, high: Vec<f64>) -> ExportInfo {
    ExportInfo {
        env: "lane_keeping".into(),
        method: "ppo".into(),
        action_low: low,
        action_high: high,
        smoothing: None,
        seed: 42,
        steps: 123_456,
        config: serde_json::json!({"lr": 3e-4, "hidden": [256, 256]}),
        commit: "0000000".into(),
        metrics: serde_json::json!({"return": 1.5}),
    }
}

fn trained_normalizer(rng: &mut Normals) -> ObsNormalizer {
    let mut norm = ObsNormalizer::new(OBS_DIM, 5.0).unwrap();
    norm.update_batch(&observations(rng, 500, 1.0)).unwrap();
    norm
}

#[test]
fn runtime_matches_tch_forward_on_1000_observations() {
    let _t = torch();
    let cfg = ActorCriticConfig {
        // PyTorch's default init gives O(1) outputs, so 1e-5 is a meaningful tolerance
        // (the orthogonal PPO init scales the head by 0.01).
        orthogonal_init: false,
        ..ActorCriticConfig::new(OBS_DIM, 2)
    };
    let ac = ActorCritic::new(cfg, Device::Cpu, 42).unwrap();
    let mut rng = Normals(1);
    let norm = trained_normalizer(&mut rng);
    let (low, high) = (vec![-0.5, -2.0], vec![0.5, 2.0]);
    let dir = tmp("agreement");
    export_policy(&dir, &ac, &norm, info(low.clone(), high.clone())).unwrap();
    let policy = FrozenPolicy::load_dir(&dir).unwrap();
    let in_memory = freeze(&ac, &norm, info(low.clone(), high.clone())).unwrap();

    // Wider than the training data, so the observation clip (±5 std) is exercised too.
    let n = 1000;
    let obs = observations(&mut rng, n, 3.0);
    let x = Tensor::from_slice(&obs).view([n as i64, OBS_DIM as i64]);
    let expected = tch::no_grad(|| -> Result<Vec<f64>, radar_learn::LearnError> {
        let mean = ac.mean(&norm.apply_tensor(&x)?)?;
        let lo = Tensor::from_slice(&low).view([1, 2]);
        let hi = Tensor::from_slice(&high).view([1, 2]);
        let clipped = mean
            .to_kind(Kind::Double)
            .clamp_tensor(Some(&lo), Some(&hi));
        Ok(Vec::<f64>::try_from(&clipped.flatten(0, -1))?)
    })
    .unwrap();

    let (mut max_err, mut clipped0, mut raw1) = (0.0f64, 0, Vec::new());
    let mut action = [0.0; 2];
    for (row, want) in obs.chunks_exact(OBS_DIM).zip(expected.chunks_exact(2)) {
        policy.act(row, &mut action).unwrap();
        assert_eq!(in_memory.act_vec(row).unwrap(), action.to_vec());
        for (a, w) in action.iter().zip(want) {
            max_err = max_err.max((a - w).abs());
        }
        clipped0 += usize::from(action[0].abs() == 0.5);
        raw1.push(action[1]);
    }
    let max_abs = raw1.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    println!("max |runtime - tch| = {max_err:.3e} over {n} observations (max |a1| = {max_abs:.3})");
    assert!(max_err < 1e-5, "max error {max_err}");
    // The comparison is not vacuous: dim 0 is clipped sometimes, dim 1 varies at O(0.1+).
    assert!(
        clipped0 > 10 && clipped0 < n - 10,
        "dim 0 clipped {clipped0} times"
    );
    let m = raw1.iter().sum::<f64>() / n as f64;
    let sd = (raw1.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / n as f64).sqrt();
    assert!(sd > 0.05, "dim 1 spread {sd}");
}

#[test]
fn default_network_layout_and_names() {
    let _t = torch();
    let ac = ActorCritic::new(ActorCriticConfig::new(3, 1), Device::Cpu, 0).unwrap();
    let shapes: Vec<(String, Vec<usize>)> = ac
        .tensors()
        .unwrap()
        .into_iter()
        .map(|(k, v)| (k, v.shape().to_vec()))
        .collect();
    let expected: Vec<(String, Vec<usize>)> = [
        ("pi.0.bias", vec![256]),
        ("pi.0.weight", vec![256, 3]),
        ("pi.2.bias", vec![256]),
        ("pi.2.weight", vec![256, 256]),
        ("pi.log_std", vec![1]),
        ("pi.mean.bias", vec![1]),
        ("pi.mean.weight", vec![1, 256]),
        ("v.0.bias", vec![256]),
        ("v.0.weight", vec![256, 3]),
        ("v.2.bias", vec![256]),
        ("v.2.weight", vec![256, 256]),
        ("v.out.bias", vec![1]),
        ("v.out.weight", vec![1, 256]),
    ]
    .into_iter()
    .map(|(k, s)| (k.to_owned(), s))
    .collect();
    assert_eq!(shapes, expected);
    let layers = ac.frozen_layers();
    let names: Vec<_> = layers
        .iter()
        .map(|l| (l.weight.as_str(), l.bias.as_str(), l.activation))
        .collect();
    assert_eq!(
        names,
        [
            ("pi.0.weight", "pi.0.bias", Activation::Relu),
            ("pi.2.weight", "pi.2.bias", Activation::Relu),
            ("pi.mean.weight", "pi.mean.bias", Activation::Identity),
        ]
    );
    // Orthogonal init: W Wᵀ = 2 I for the square hidden layer (gain √2), zero biases.
    let t = ac.tensors().unwrap();
    let w = &t["pi.2.weight"];
    let w = Tensor::from_slice(w.data()).view([256, 256]);
    let eye = Tensor::eye(256, (Kind::Float, Device::Cpu)) * 2.0;
    let dev = f64::try_from((w.matmul(&w.tr()) - eye).abs().max()).unwrap();
    assert!(dev < 1e-4, "{dev}");
    assert!(t["pi.0.bias"].data().iter().all(|b| *b == 0.0));
    let value = ac
        .value(&Tensor::zeros([4, 3], (Kind::Float, Device::Cpu)))
        .unwrap();
    assert_eq!(value.size(), [4]);
}

#[test]
fn configurable_sizes_and_tanh() {
    let _t = torch();
    let cfg = ActorCriticConfig {
        pi_hidden: vec![8, 16, 4],
        v_hidden: vec![32],
        activation: Activation::Tanh,
        ..ActorCriticConfig::new(2, 3)
    };
    let ac = ActorCritic::new(cfg, Device::Cpu, 3).unwrap();
    let layers = ac.frozen_layers();
    let w: Vec<_> = layers.iter().map(|l| l.weight.as_str()).collect();
    assert_eq!(
        w,
        [
            "pi.0.weight",
            "pi.2.weight",
            "pi.4.weight",
            "pi.mean.weight"
        ]
    );
    let t = ac.tensors().unwrap();
    assert_eq!(t["v.out.weight"].shape(), [1, 32]);
    assert_eq!(t["pi.mean.weight"].shape(), [3, 4]);
    let err = ActorCritic::new(
        ActorCriticConfig {
            pi_hidden: vec![8, 0],
            ..ActorCriticConfig::new(2, 3)
        },
        Device::Cpu,
        3,
    )
    .unwrap_err();
    assert_eq!(
        err.to_string(),
        "invalid configuration: pi_hidden[1] must be >= 1, got 0"
    );
    let err = ac
        .mean(&Tensor::zeros([1, 5], (Kind::Float, Device::Cpu)))
        .unwrap_err();
    assert!(
        err.to_string()
            .contains("last dimension must be obs_dim = 2"),
        "{err}"
    );
}

#[test]
fn gaussian_log_prob_and_entropy() {
    let _t = torch();
    let cfg = ActorCriticConfig {
        init_log_std: -0.5,
        ..ActorCriticConfig::new(3, 2)
    };
    let ac = ActorCritic::new(cfg, Device::Cpu, 5).unwrap();
    let obs = Tensor::from_slice(&[0.1f32, 0.2, -0.3, 1.0, 0.0, 2.0]).view([2, 3]);
    let mean = ac.mean(&obs).unwrap();
    let ln2pi = (2.0 * std::f64::consts::PI).ln();
    // At the mean: log p = -Σ log_std - d/2 ln 2π = 1 - ln 2π.
    let lp =
        Vec::<f64>::try_from(&ac.log_prob(&obs, &mean).unwrap().to_kind(Kind::Double)).unwrap();
    for v in lp {
        assert!((v - (1.0 - ln2pi)).abs() < 1e-5, "{v}");
    }
    // One std away in each dim: -½·2 lower.
    let shifted = &mean + ac.log_std().exp();
    let lp =
        Vec::<f64>::try_from(&ac.log_prob(&obs, &shifted).unwrap().to_kind(Kind::Double)).unwrap();
    assert!((lp[0] - (1.0 - ln2pi - 1.0)).abs() < 1e-5, "{lp:?}");
    let h = f64::try_from(ac.entropy().unwrap()).unwrap();
    assert!((h - (-1.0 + (1.0 + ln2pi))).abs() < 1e-5, "{h}");
    let a = ac.sample(&obs).unwrap();
    assert_eq!(a.size(), [2, 2]);
}

#[test]
fn export_is_byte_deterministic() {
    let _t = torch();
    let mut rng = Normals(9);
    let norm = trained_normalizer(&mut rng);
    let build =
        |seed| ActorCritic::new(ActorCriticConfig::new(OBS_DIM, 2), Device::Cpu, seed).unwrap();
    let (a, b, c) = (build(7), build(7), build(8));
    let bounds = || info(vec![-1.0; 2], vec![1.0; 2]);
    let dirs = [tmp("det_a1"), tmp("det_a2"), tmp("det_b"), tmp("det_c")];
    export_policy(&dirs[0], &a, &norm, bounds()).unwrap();
    export_policy(&dirs[1], &a, &norm, bounds()).unwrap();
    export_policy(&dirs[2], &b, &norm, bounds()).unwrap();
    export_policy(&dirs[3], &c, &norm, bounds()).unwrap();
    let read = |d: &PathBuf, f| std::fs::read(d.join(f)).unwrap();
    for f in ["policy.safetensors", "policy.json"] {
        assert_eq!(
            read(&dirs[0], f),
            read(&dirs[1], f),
            "{f}: same net exported twice"
        );
        assert_eq!(
            read(&dirs[0], f),
            read(&dirs[2], f),
            "{f}: same seed rebuilt"
        );
    }
    assert_ne!(
        read(&dirs[0], "policy.safetensors"),
        read(&dirs[3], "policy.safetensors")
    );
    // policy.json carries the normaliser.
    let meta = FrozenPolicy::load_dir(&dirs[0]).unwrap().meta().clone();
    assert_eq!(meta.obs_norm, norm.to_obs_norm());
    assert_eq!(meta.obs_norm.clip, 5.0);
}

#[test]
fn export_rejects_mismatched_normaliser_and_bounds() {
    let _t = torch();
    let ac = ActorCritic::new(ActorCriticConfig::new(3, 1), Device::Cpu, 1).unwrap();
    let norm = ObsNormalizer::new(4, 10.0).unwrap();
    let err = freeze(&ac, &norm, info(vec![-1.0], vec![1.0])).unwrap_err();
    assert!(
        err.to_string()
            .contains("normaliser dim 4 does not match the network's obs_dim 3"),
        "{err}"
    );
    let norm = ObsNormalizer::new(3, 10.0).unwrap();
    let err = freeze(&ac, &norm, info(vec![1.0], vec![-1.0])).unwrap_err();
    assert!(
        err.to_string()
            .contains("field `action_low[0]`: must be <= action_high[0], got 1 > -1"),
        "{err}"
    );
}

#[test]
fn normalizer_tensor_path_matches_slice_path() {
    let _t = torch();
    let mut rng = Normals(3);
    let norm = trained_normalizer(&mut rng);
    let obs = observations(&mut rng, 50, 4.0);
    let got = norm
        .apply_tensor(&Tensor::from_slice(&obs).view([50, OBS_DIM as i64]))
        .unwrap();
    assert_eq!(got.kind(), Kind::Float);
    let got = Vec::<f32>::try_from(&got.flatten(0, -1)).unwrap();
    let mut want = [0.0; OBS_DIM];
    for (row, g) in obs.chunks_exact(OBS_DIM).zip(got.chunks_exact(OBS_DIM)) {
        norm.normalize(row, &mut want).unwrap();
        for (w, g) in want.iter().zip(g) {
            assert_eq!(*w as f32, *g);
        }
    }
}
