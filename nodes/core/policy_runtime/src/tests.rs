//! Unit tests: hand-made tiny networks with outputs computed by hand, and the error paths.

use std::borrow::Cow;
use std::path::Path;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use safetensors::{Dtype, View};

use crate::*;

/// obs_dim 2, act_dim 1:
///   h = relu(W0 x + b0), W0 = [[1, -1], [0.5, 2]], b0 = [0, -1]
///   y = W1 h + b1,       W1 = [[2, -3]],           b1 = [0.5]
/// with mean [1, 0], std [2, 1], clip 10, bounds [-5, 5].
fn tiny() -> (PolicyMeta, TensorMap) {
    let meta = PolicyMeta {
        format: FORMAT.to_owned(),
        env: "lane_keeping".to_owned(),
        method: "radar".to_owned(),
        obs_dim: 2,
        act_dim: 1,
        obs_norm: ObsNorm {
            mean: vec![1.0, 0.0],
            std: vec![2.0, 1.0],
            clip: 10.0,
        },
        action_low: vec![-5.0],
        action_high: vec![5.0],
        layers: vec![
            LayerSpec {
                weight: "pi.0.weight".to_owned(),
                bias: "pi.0.bias".to_owned(),
                activation: Activation::Relu,
            },
            LayerSpec {
                weight: "pi.mean.weight".to_owned(),
                bias: "pi.mean.bias".to_owned(),
                activation: Activation::Identity,
            },
        ],
        smoothing: None,
        seed: 1,
        steps: 2_000_000,
        config: serde_json::json!({"lr": 3e-4}),
        commit: "0123abc".to_owned(),
        metrics: serde_json::json!({}),
    };
    let mut t = TensorMap::new();
    t.insert(
        "pi.0.weight".into(),
        Tensor::new(vec![2, 2], vec![1.0, -1.0, 0.5, 2.0]).unwrap(),
    );
    t.insert("pi.0.bias".into(), Tensor::vector(vec![0.0, -1.0]));
    t.insert(
        "pi.mean.weight".into(),
        Tensor::new(vec![1, 2], vec![2.0, -3.0]).unwrap(),
    );
    t.insert("pi.mean.bias".into(), Tensor::vector(vec![0.5]));
    (meta, t)
}

fn tiny_policy() -> FrozenPolicy {
    let (meta, t) = tiny();
    FrozenPolicy::from_parts(meta, &t).unwrap()
}

fn json_of(meta: &PolicyMeta) -> serde_json::Value {
    serde_json::to_value(meta).unwrap()
}

/// `from_bytes` on a JSON value and tensors; returns the error message.
fn load_err(json: &serde_json::Value, weights: &[u8]) -> String {
    let bytes = serde_json::to_vec(json).unwrap();
    FrozenPolicy::from_bytes(
        &bytes,
        Path::new("run/policy.json"),
        weights,
        Path::new("run/policy.safetensors"),
    )
    .unwrap_err()
    .to_string()
}

fn meta_err(mutate: impl FnOnce(&mut PolicyMeta)) -> String {
    let (mut meta, t) = tiny();
    mutate(&mut meta);
    FrozenPolicy::from_parts(meta, &t).unwrap_err().to_string()
}

fn tensor_err(mutate: impl FnOnce(&mut TensorMap)) -> String {
    let (meta, mut t) = tiny();
    mutate(&mut t);
    FrozenPolicy::from_parts(meta, &t).unwrap_err().to_string()
}

#[test]
fn hand_computed_actions() {
    let p = tiny_policy();
    // x = [(3-1)/2, 1] = [1, 1]; h = relu([0, 1.5]); y = -4.5 + 0.5 = -4.
    assert_eq!(p.act_vec(&[3.0, 1.0]).unwrap(), vec![-4.0]);
    // x = [0, -1]; h = relu([1, -3]) = [1, 0]; y = 2 + 0.5.
    assert_eq!(p.act_vec(&[1.0, -1.0]).unwrap(), vec![2.5]);
    // x = [2, -2]; h = relu([4, -4]) = [4, 0]; y = 8.5 -> clipped to the bound 5.
    assert_eq!(p.act_vec(&[5.0, -2.0]).unwrap(), vec![5.0]);
    // x = [0, 2]; h = relu([-2, 3]) = [0, 3]; y = -8.5 -> clipped to -5.
    assert_eq!(p.act_vec(&[1.0, 2.0]).unwrap(), vec![-5.0]);
}

#[test]
fn observation_clip_applies_after_normalisation() {
    let (mut meta, t) = tiny();
    meta.obs_norm.clip = 1.0;
    let p = FrozenPolicy::from_parts(meta, &t).unwrap();
    // x = [50, 0] -> clipped to [1, 0]; h = relu([1, -0.5]) = [1, 0]; y = 2.5.
    assert_eq!(p.act_vec(&[101.0, 0.0]).unwrap(), vec![2.5]);
    // +inf saturates like any large value; x = [-1, 0] -> h = relu([-1, -1.5]) = 0; y = 0.5.
    assert_eq!(p.act_vec(&[f64::NEG_INFINITY, 0.0]).unwrap(), vec![0.5]);
}

#[test]
fn tanh_and_multi_dim_bounds() {
    // obs_dim 1, act_dim 2: h = tanh(2 x), y = [h, -h] + [0, 1], bounds [-0.5, 0] .. [0.5, 2].
    let (mut meta, _) = tiny();
    meta.obs_dim = 1;
    meta.act_dim = 2;
    meta.obs_norm = ObsNorm {
        mean: vec![0.0],
        std: vec![1.0],
        clip: 5.0,
    };
    meta.action_low = vec![-0.5, 0.0];
    meta.action_high = vec![0.5, 2.0];
    meta.layers[0].activation = Activation::Tanh;
    let mut t = TensorMap::new();
    t.insert(
        "pi.0.weight".into(),
        Tensor::new(vec![1, 1], vec![2.0]).unwrap(),
    );
    t.insert("pi.0.bias".into(), Tensor::vector(vec![0.0]));
    t.insert(
        "pi.mean.weight".into(),
        Tensor::new(vec![2, 1], vec![1.0, -1.0]).unwrap(),
    );
    t.insert("pi.mean.bias".into(), Tensor::vector(vec![0.0, 1.0]));
    let p = FrozenPolicy::from_parts(meta, &t).unwrap();
    let a = p.act_vec(&[0.1]).unwrap();
    let h = f64::from((0.2f32).tanh());
    assert!(
        (a[0] - h).abs() < 1e-7 && (a[1] - (1.0 - h)).abs() < 1e-7,
        "{a:?}"
    );
    // tanh(20) ~ 1 -> [1, 0] clipped to [0.5, 0].
    let a = p.act_vec(&[10.0]).unwrap();
    assert!((a[0] - 0.5).abs() < 1e-12 && a[1].abs() < 1e-6, "{a:?}");
}

#[test]
fn act_with_own_scratch_matches_act_and_resizes() {
    let p = tiny_policy();
    let mut scratch = Scratch::default(); // wrong size on purpose: act_with must refit it
    let mut out = [0.0];
    p.act_with(&mut scratch, &[3.0, 1.0], &mut out).unwrap();
    assert_eq!(out, [-4.0]);
    let mut s2 = p.scratch();
    p.act_with(&mut s2, &[1.0, -1.0], &mut out).unwrap();
    assert_eq!(out, [2.5]);
}

#[test]
fn policy_is_send_sync_and_clone() {
    fn assert_send_sync<T: Send + Sync>() {}
    assert_send_sync::<FrozenPolicy>();
    let p = tiny_policy().clone();
    assert_eq!(p.act_vec(&[3.0, 1.0]).unwrap(), vec![-4.0]);
}

#[test]
fn act_rejects_bad_inputs() {
    let p = tiny_policy();
    let mut out = [0.0];
    assert_eq!(
        p.act(&[1.0], &mut out),
        Err(ActError::ObsDim {
            expected: 2,
            found: 1
        })
    );
    assert_eq!(
        p.act(&[1.0, 2.0], &mut [0.0, 0.0]),
        Err(ActError::ActDim {
            expected: 1,
            found: 2
        })
    );
    assert_eq!(
        p.act(&[1.0, f64::NAN], &mut out),
        Err(ActError::NanObservation { index: 1 })
    );
}

#[test]
fn f32_overflow_is_an_error_not_a_nan_action() {
    let (meta, mut t) = tiny();
    // h = relu([3e38 x0 - 3e38 x1, ...]); with large x both products overflow to +-inf.
    t.insert(
        "pi.0.weight".into(),
        Tensor::new(vec![2, 2], vec![3e38, 3e38, 0.0, 0.0]).unwrap(),
    );
    t.insert(
        "pi.mean.weight".into(),
        Tensor::new(vec![1, 2], vec![3e38, -3e38]).unwrap(),
    );
    t.insert("pi.0.bias".into(), Tensor::vector(vec![0.0, 0.0]));
    let p = FrozenPolicy::from_parts(meta, &t).unwrap();
    // x = [5, 10]: W0 x = inf (overflow) -> relu inf; y = 3e38 * inf + (-3e38 * 0) = inf -> clips
    // to the bound, so this one is fine...
    assert_eq!(p.act_vec(&[11.0, 10.0]).unwrap(), vec![5.0]);
    // ...but inf - inf inside the network is NaN, reported as such.
    t.insert(
        "pi.0.weight".into(),
        Tensor::new(vec![2, 2], vec![3e38, 3e38, 3e38, 3e38]).unwrap(),
    );
    let (meta, _) = tiny();
    let p = FrozenPolicy::from_parts(meta, &t).unwrap();
    assert_eq!(
        p.act_vec(&[11.0, 10.0]),
        Err(ActError::NanAction { index: 0 })
    );
}

#[test]
fn smoothing_with_zero_noise_is_the_base_policy() {
    let p = tiny_policy();
    let s = Smoothing {
        sigma: 0.3,
        samples: 5,
    };
    let mut out = [0.0];
    p.act_smoothed(&[3.0, 1.0], s, &mut ZeroNoise, &mut out)
        .unwrap();
    assert_eq!(out, [-4.0]);
    // Unsmoothed policies ignore the noise source in act_deployed.
    p.act_deployed(&[3.0, 1.0], &mut ChaCha8Rng::seed_from_u64(1), &mut out)
        .unwrap();
    assert_eq!(out, [-4.0]);
}

/// A noise source that replays a fixed cycle, to compute a smoothed action by hand.
struct Replay(Vec<f64>, usize);
impl NoiseSource for Replay {
    fn fill_standard_normal(&mut self, out: &mut [f64]) {
        for v in out {
            *v = self.0[self.1 % self.0.len()];
            self.1 += 1;
        }
    }
}

#[test]
fn smoothing_averages_clipped_actions_of_raw_noisy_observations() {
    let (mut meta, t) = tiny();
    meta.smoothing = Some(Smoothing {
        sigma: 2.0,
        samples: 2,
    });
    let p = FrozenPolicy::from_parts(meta, &t).unwrap();
    // Sample 1: eps = [1, 0] -> o = [5, -2] (raw + 2 eps) -> 8.5 clipped to 5.
    // Sample 2: eps = [-1, -0.5] -> o = [1, -3] -> x = [0, -3], h = relu([3, -7]) = [3, 0],
    //           y = 6.5 -> 5. Mean = 5.
    let mut out = [0.0];
    p.act_deployed(
        &[3.0, -2.0],
        &mut Replay(vec![1.0, 0.0, -1.0, -0.5], 0),
        &mut out,
    )
    .unwrap();
    assert_eq!(out, [5.0]);
    // Sample 1: eps = [0, 0] -> [3, 1] -> -4. Sample 2: eps = [-1, -1] -> [1, -1] -> 2.5.
    p.act_deployed(
        &[3.0, 1.0],
        &mut Replay(vec![0.0, 0.0, -1.0, -1.0], 0),
        &mut out,
    )
    .unwrap();
    assert_eq!(out, [(-4.0 + 2.5) / 2.0]);
}

#[test]
fn smoothing_is_reproducible_with_a_seeded_rng() {
    let p = tiny_policy();
    let s = Smoothing {
        sigma: 0.5,
        samples: 64,
    };
    let run = |seed| {
        let mut out = [0.0];
        p.act_smoothed(
            &[3.0, 1.0],
            s,
            &mut ChaCha8Rng::seed_from_u64(seed),
            &mut out,
        )
        .unwrap();
        out[0]
    };
    assert_eq!(run(3), run(3));
    assert_ne!(run(3), run(4));
    assert!((-5.0..=5.0).contains(&run(5)));
    let bad = Smoothing {
        sigma: -1.0,
        samples: 1,
    };
    let err = p
        .act_smoothed(&[3.0, 1.0], bad, &mut ZeroNoise, &mut [0.0])
        .unwrap_err();
    assert!(
        err.to_string()
            .contains("sigma must be finite and > 0, got -1"),
        "{err}"
    );
}

#[test]
fn json_roundtrip_and_null_smoothing() {
    let (meta, _) = tiny();
    let bytes = json_bytes(&meta).unwrap();
    let text = String::from_utf8(bytes.clone()).unwrap();
    assert!(text.contains("\"smoothing\": null"), "{text}");
    assert!(text.ends_with("}\n"));
    assert_eq!(parse_meta(&bytes, Path::new("p.json")).unwrap(), meta);
    // `smoothing` may be omitted when reading.
    let mut v = json_of(&meta);
    v.as_object_mut().unwrap().remove("smoothing");
    let parsed = parse_meta(&serde_json::to_vec(&v).unwrap(), Path::new("p.json")).unwrap();
    assert_eq!(parsed.smoothing, None);
}

#[test]
fn schema_errors_name_file_field_and_value() {
    let (meta, t) = tiny();
    let weights = safetensors_bytes(&t).unwrap();

    let mut v = json_of(&meta);
    v["layers"][1]["activation"] = "gelu".into();
    let e = load_err(&v, &weights);
    assert!(
        e.starts_with("run/policy.json: field `layers[1].activation`: unknown variant `gelu`"),
        "{e}"
    );

    let mut v = json_of(&meta);
    v["obs_norm"]["scale"] = 1.0.into();
    let e = load_err(&v, &weights);
    assert!(
        e.contains("field `obs_norm.scale`: unknown field `scale`"),
        "{e}"
    );

    let mut v = json_of(&meta);
    v.as_object_mut().unwrap().remove("commit");
    let e = load_err(&v, &weights);
    assert!(e.contains("missing field `commit`"), "{e}");

    let mut v = json_of(&meta);
    v["obs_dim"] = (-3).into();
    let e = load_err(&v, &weights);
    assert!(e.contains("field `obs_dim`") && e.contains("-3"), "{e}");

    let e = FrozenPolicy::from_bytes(
        b"{\"format\": ",
        Path::new("x/policy.json"),
        &weights,
        Path::new("w"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.starts_with("x/policy.json: "), "{e}");

    // Free-form parts accept anything.
    let mut v = json_of(&meta);
    v["config"] = serde_json::json!({"nested": {"a": [1, 2, null]}});
    v["metrics"] = serde_json::json!([1.5]);
    let bytes = serde_json::to_vec(&v).unwrap();
    FrozenPolicy::from_bytes(&bytes, Path::new("p.json"), &weights, Path::new("w")).unwrap();
}

#[test]
fn value_errors_name_field_and_value() {
    let e = meta_err(|m| m.format = "radar-policy-v2".into());
    assert_eq!(
        e,
        "policy.json: field `format`: expected \"radar-policy-v1\", got \"radar-policy-v2\""
    );
    let e = meta_err(|m| m.obs_norm.std[1] = 0.0);
    assert_eq!(
        e,
        "policy.json: field `obs_norm.std[1]`: must be > 0, got 0"
    );
    let e = meta_err(|m| m.obs_norm.std[0] = -2.5);
    assert_eq!(
        e,
        "policy.json: field `obs_norm.std[0]`: must be > 0, got -2.5"
    );
    let e = meta_err(|m| m.obs_norm.mean.push(0.0));
    assert_eq!(
        e,
        "policy.json: field `obs_norm.mean`: has 3 entries, expected obs_dim = 2"
    );
    let e = meta_err(|m| m.obs_norm.mean[0] = f64::NAN);
    assert_eq!(
        e,
        "policy.json: field `obs_norm.mean[0]`: must be finite, got NaN"
    );
    let e = meta_err(|m| m.obs_norm.clip = 0.0);
    assert_eq!(
        e,
        "policy.json: field `obs_norm.clip`: must be finite and > 0, got 0"
    );
    let e = meta_err(|m| m.action_low[0] = 6.0);
    assert_eq!(
        e,
        "policy.json: field `action_low[0]`: must be <= action_high[0], got 6 > 5"
    );
    let e = meta_err(|m| m.action_high = vec![]);
    assert_eq!(
        e,
        "policy.json: field `action_high`: has 0 entries, expected act_dim = 1"
    );
    let e = meta_err(|m| m.act_dim = 0);
    assert_eq!(e, "policy.json: field `act_dim`: must be >= 1, got 0");
    let e = meta_err(|m| m.layers.clear());
    assert_eq!(
        e,
        "policy.json: field `layers`: must list at least one layer"
    );
    let e = meta_err(|m| {
        m.smoothing = Some(Smoothing {
            sigma: 0.1,
            samples: 0,
        })
    });
    assert_eq!(
        e,
        "policy.json: field `smoothing`: samples must be in [1, 1000000], got 0"
    );
}

#[test]
fn tensor_errors_name_tensor_field_and_value() {
    let e = tensor_err(|t| {
        t.remove("pi.mean.bias");
    });
    assert_eq!(
        e,
        "policy.safetensors: tensor `pi.mean.bias` (named by `layers[1].bias`): not found \
         (tensors present: pi.0.bias, pi.0.weight, pi.mean.weight)"
    );
    let e = tensor_err(|t| {
        t.insert(
            "pi.0.weight".into(),
            Tensor::new(vec![2, 3], vec![0.0; 6]).unwrap(),
        );
    });
    assert_eq!(
        e,
        "policy.safetensors: tensor `pi.0.weight` (named by `layers[0].weight`): shape [2, 3] has \
         in = 3, but its input is obs_dim = 2"
    );
    let e = tensor_err(|t| {
        t.insert(
            "pi.mean.weight".into(),
            Tensor::new(vec![1, 3], vec![0.0; 3]).unwrap(),
        );
    });
    assert!(
        e.contains("in = 3, but its input is the output of layers[0] = 2"),
        "{e}"
    );
    let e = tensor_err(|t| {
        t.insert(
            "pi.mean.weight".into(),
            Tensor::new(vec![2, 2], vec![0.0; 4]).unwrap(),
        );
        t.insert("pi.mean.bias".into(), Tensor::vector(vec![0.0; 2]));
    });
    assert!(
        e.contains("the last layer must output act_dim = 1, got out = 2"),
        "{e}"
    );
    let e = tensor_err(|t| {
        t.insert("pi.0.bias".into(), Tensor::vector(vec![0.0; 3]));
    });
    assert!(
        e.contains("`pi.0.bias` (named by `layers[0].bias`): shape [3], expected [2]"),
        "{e}"
    );
    let e = tensor_err(|t| {
        t.insert("pi.0.weight".into(), Tensor::vector(vec![0.0; 4]));
    });
    assert!(e.contains("shape [4] is not 2-D [out, in]"), "{e}");
    let e = tensor_err(|t| {
        t.insert(
            "pi.0.weight".into(),
            Tensor::new(vec![2, 2], vec![0.0, 0.0, f32::INFINITY, 0.0]).unwrap(),
        );
    });
    assert!(
        e.contains("element 2 (row-major) is inf, weights must be finite"),
        "{e}"
    );
}

/// An f64 tensor, to write files with the wrong dtype.
struct F64Tensor(Vec<usize>, Vec<f64>);
impl View for &F64Tensor {
    fn dtype(&self) -> Dtype {
        Dtype::F64
    }
    fn shape(&self) -> &[usize] {
        &self.0
    }
    fn data(&self) -> Cow<'_, [u8]> {
        Cow::Owned(self.1.iter().flat_map(|v| v.to_le_bytes()).collect())
    }
    fn data_len(&self) -> usize {
        self.1.len() * 8
    }
}

#[test]
fn file_errors_dtype_and_corruption() {
    let (meta, t) = tiny();
    let json = json_of(&meta);
    let named: Vec<(String, F64Tensor)> = t
        .iter()
        .map(|(k, v)| {
            (
                k.clone(),
                F64Tensor(
                    v.shape().to_vec(),
                    v.data().iter().map(|&x| f64::from(x)).collect(),
                ),
            )
        })
        .collect();
    let bytes = safetensors::serialize(named.iter().map(|(k, v)| (k.as_str(), v)), None).unwrap();
    let e = load_err(&json, &bytes);
    assert_eq!(
        e,
        "run/policy.safetensors: tensor `pi.0.weight` (named by `layers[0].weight`): dtype is F64, expected F32"
    );

    // Extra tensors of any dtype are ignored.
    let mixed = mixed_file(&t);
    let bytes_json = serde_json::to_vec(&json).unwrap();
    let p =
        FrozenPolicy::from_bytes(&bytes_json, Path::new("p.json"), &mixed, Path::new("w")).unwrap();
    assert_eq!(p.act_vec(&[3.0, 1.0]).unwrap(), vec![-4.0]);

    let good = safetensors_bytes(&t).unwrap();
    let e = load_err(&json, &good[..good.len() - 3]);
    assert!(
        e.starts_with("run/policy.safetensors: not a valid safetensors file: "),
        "{e}"
    );
    let e = load_err(&json, &good[..5]);
    assert!(
        e.starts_with("run/policy.safetensors: not a valid safetensors file: "),
        "{e}"
    );
    let e = load_err(&json, b"");
    assert!(
        e.starts_with("run/policy.safetensors: not a valid safetensors file: "),
        "{e}"
    );
    let mut bad_header = good.clone();
    bad_header[0] = 0xff;
    let e = load_err(&json, &bad_header);
    assert!(
        e.starts_with("run/policy.safetensors: not a valid safetensors file: "),
        "{e}"
    );
}

/// A file with the tiny policy's f32 tensors plus an unreferenced F64 tensor.
fn mixed_file(t: &TensorMap) -> Vec<u8> {
    enum Any<'a> {
        F32(&'a Tensor),
        F64(F64Tensor),
    }
    impl View for &Any<'_> {
        fn dtype(&self) -> Dtype {
            match self {
                Any::F32(t) => t.dtype(),
                Any::F64(_) => Dtype::F64,
            }
        }
        fn shape(&self) -> &[usize] {
            match self {
                Any::F32(t) => View::shape(t),
                Any::F64(t) => t.0.as_slice(),
            }
        }
        fn data(&self) -> Cow<'_, [u8]> {
            match self {
                Any::F32(t) => View::data(t),
                Any::F64(t) => Cow::Owned(t.1.iter().flat_map(|v| v.to_le_bytes()).collect()),
            }
        }
        fn data_len(&self) -> usize {
            match self {
                Any::F32(t) => View::data_len(t),
                Any::F64(t) => t.1.len() * 8,
            }
        }
    }
    let mut items: Vec<(String, Any<'_>)> =
        t.iter().map(|(k, v)| (k.clone(), Any::F32(v))).collect();
    items.push((
        "v.extra".into(),
        Any::F64(F64Tensor(vec![2], vec![1.0, 2.0])),
    ));
    safetensors::serialize(items.iter().map(|(k, v)| (k.as_str(), v)), None).unwrap()
}

#[test]
fn batched_smoothing_matches_sample_by_sample() {
    // Wider random-ish net so matrixmultiply's gemm path (batches > 5 columns) is exercised,
    // with sample counts below, at and above the 64-column batch.
    let (mut meta, _) = tiny();
    meta.obs_norm.clip = 3.0;
    let mut t = TensorMap::new();
    let w0: Vec<f32> = (0..16 * 2).map(|n| ((n as f32) * 0.7).sin()).collect();
    let w1: Vec<f32> = (0..16).map(|n| ((n as f32) * 1.3).cos() * 0.5).collect();
    t.insert("pi.0.weight".into(), Tensor::new(vec![16, 2], w0).unwrap());
    t.insert("pi.0.bias".into(), Tensor::vector(vec![0.05; 16]));
    t.insert(
        "pi.mean.weight".into(),
        Tensor::new(vec![1, 16], w1).unwrap(),
    );
    t.insert("pi.mean.bias".into(), Tensor::vector(vec![-0.1]));
    let p = FrozenPolicy::from_parts(meta, &t).unwrap();
    let obs = [0.7, -0.4];
    for samples in [1, 5, 6, 64, 65, 200] {
        let s = Smoothing {
            sigma: 0.8,
            samples,
        };
        let mut out = [0.0];
        p.act_smoothed(&obs, s, &mut ChaCha8Rng::seed_from_u64(9), &mut out)
            .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut eps = [0.0; 2];
        let mut sum = 0.0;
        for _ in 0..samples {
            rng.fill_standard_normal(&mut eps);
            let noisy = [obs[0] + 0.8 * eps[0], obs[1] + 0.8 * eps[1]];
            sum += p.act_vec(&noisy).unwrap()[0];
        }
        let expected = sum / samples as f64;
        assert!(
            (out[0] - expected).abs() < 1e-6,
            "samples {samples}: {} vs {expected}",
            out[0]
        );
    }
}

#[test]
fn smoothing_samples_are_bounded() {
    let ok = Smoothing {
        sigma: 0.1,
        samples: crate::MAX_SMOOTHING_SAMPLES,
    };
    assert!(ok.check().is_ok());
    for samples in [0, crate::MAX_SMOOTHING_SAMPLES + 1, 1_000_000_000_000] {
        let e = Smoothing {
            sigma: 0.1,
            samples,
        }
        .check()
        .expect_err("out of range");
        assert!(e.contains("samples must be in [1, 1000000]"), "{e}");
    }
}

#[test]
fn act_fail_safe_writes_the_fallback_when_the_policy_cannot_act() {
    let (meta, t) = crate::linear_policy(
        "voltage_control",
        "test",
        Tensor::new(vec![1, 2], vec![1.0, 2.0]).expect("shape"),
        vec![0.0],
        Activation::Tanh,
        10.0,
        (&[0.95], &[1.05]),
    );
    let p = FrozenPolicy::from_parts(meta, &t).expect("valid");
    assert_eq!(p.action_centre(), vec![1.0]);
    let mut out = [0.0];
    let mut noise = crate::ZeroNoise;
    let e = p.act_fail_safe(&[f64::NAN, 0.0], &mut noise, &p.action_centre(), &mut out);
    assert!(e.is_err());
    assert_eq!(out, [1.0], "1 pu, not a 0 pu blackout");
    p.act_fail_safe(&[0.0, 0.0], &mut noise, &[1.0], &mut out)
        .expect("acts");
    assert!((0.95..=1.05).contains(&out[0]));
}

/// The one fit check names the first field that does not fit the benchmark.
#[test]
fn check_fits_names_the_first_field_that_does_not_fit() {
    let p = tiny_policy();
    let (env, od, ad) = (p.meta().env.clone(), p.obs_dim(), p.act_dim());
    assert_eq!(p.check_fits(&env, od, ad), Ok(()));
    let e = p.check_fits("voltage_control", od, ad).unwrap_err();
    assert!(
        e.contains("field `env`") && e.contains("voltage_control"),
        "{e}"
    );
    let e = p.check_fits(&env, od + 1, ad).unwrap_err();
    assert!(e.contains(&format!("field `obs_dim` = {od}")), "{e}");
    let e = p.check_fits(&env, od, ad + 2).unwrap_err();
    assert!(e.contains(&format!("field `act_dim` = {ad}")), "{e}");
}
