//! On-disk behaviour: save/load round trips, deterministic bytes, I/O errors, corruption
//! fuzzing, and agreement with a naive f64 reference on random networks.

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns; a panic is the failure report

use std::path::{Path, PathBuf};

use proptest::prelude::*;
use radar_policy_runtime::{
    Activation, FORMAT, FrozenPolicy, LayerSpec, ObsNorm, PolicyError, PolicyMeta, Tensor,
    TensorMap, save,
};

fn tmp(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("policy_runtime")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// A random-ish MLP `obs_dim -> hidden... -> act_dim` from a deterministic formula.
fn mlp(
    obs_dim: usize,
    hidden: &[usize],
    act_dim: usize,
    acts: &[Activation],
    salt: f32,
) -> (PolicyMeta, TensorMap) {
    let mut tensors = TensorMap::new();
    let mut layers = Vec::new();
    let dims: Vec<usize> = std::iter::once(obs_dim)
        .chain(hidden.iter().copied())
        .chain([act_dim])
        .collect();
    for (k, w) in dims.windows(2).enumerate() {
        let (i, o) = (w[0], w[1]);
        let name = if k == hidden.len() {
            "pi.mean".to_owned()
        } else {
            format!("pi.{}", 2 * k)
        };
        let weight: Vec<f32> = (0..o * i)
            .map(|n| ((n as f32 * 0.618 + salt + k as f32).sin()) / (i as f32).sqrt())
            .collect();
        let bias: Vec<f32> = (0..o)
            .map(|n| 0.1 * (n as f32 * 1.3 + salt).cos())
            .collect();
        tensors.insert(
            format!("{name}.weight"),
            Tensor::new(vec![o, i], weight).unwrap(),
        );
        tensors.insert(format!("{name}.bias"), Tensor::vector(bias));
        layers.push(LayerSpec {
            weight: format!("{name}.weight"),
            bias: format!("{name}.bias"),
            activation: if k == hidden.len() {
                Activation::Identity
            } else {
                acts[k % acts.len()]
            },
        });
    }
    // Unreferenced tensors a trainer writes too.
    tensors.insert("pi.log_std".into(), Tensor::vector(vec![-0.5; act_dim]));
    tensors.insert(
        "v.out.weight".into(),
        Tensor::new(vec![1, obs_dim], vec![0.25; obs_dim]).unwrap(),
    );
    let meta = PolicyMeta {
        format: FORMAT.to_owned(),
        env: "lane_keeping".to_owned(),
        method: "ppo".to_owned(),
        obs_dim,
        act_dim,
        obs_norm: ObsNorm {
            mean: (0..obs_dim).map(|i| 0.1 * i as f64).collect(),
            std: (0..obs_dim).map(|i| 1.0 + 0.5 * i as f64).collect(),
            clip: 10.0,
        },
        action_low: vec![-2.0; act_dim],
        action_high: vec![2.0; act_dim],
        layers,
        smoothing: None,
        seed: 7,
        steps: 1000,
        config: serde_json::json!({"hidden": hidden}),
        commit: "deadbeef".to_owned(),
        metrics: serde_json::json!({"return": 12.5}),
    };
    (meta, tensors)
}

/// Straightforward f64 evaluation of the spec, as the reference.
fn reference(meta: &PolicyMeta, t: &TensorMap, obs: &[f64]) -> Vec<f64> {
    let n = &meta.obs_norm;
    let mut x: Vec<f64> = obs
        .iter()
        .zip(&n.mean)
        .zip(&n.std)
        .map(|((o, m), s)| ((o - m) / s).clamp(-n.clip, n.clip))
        .collect();
    for l in &meta.layers {
        let w = &t[&l.weight];
        let b = &t[&l.bias];
        let (rows, cols) = (w.shape()[0], w.shape()[1]);
        x = (0..rows)
            .map(|r| {
                let z = f64::from(b.data()[r])
                    + (0..cols)
                        .map(|c| f64::from(w.data()[r * cols + c]) * x[c])
                        .sum::<f64>();
                match l.activation {
                    Activation::Relu => z.max(0.0),
                    Activation::Tanh => z.tanh(),
                    Activation::Identity => z,
                }
            })
            .collect();
    }
    x.iter()
        .zip(meta.action_low.iter().zip(&meta.action_high))
        .map(|(v, (lo, hi))| v.clamp(*lo, *hi))
        .collect()
}

#[test]
fn save_load_roundtrip_is_exact() {
    let (meta, t) = mlp(3, &[16, 16], 2, &[Activation::Relu, Activation::Tanh], 0.3);
    let dir = tmp("roundtrip");
    let saved = save(&dir, &meta, &t).unwrap();
    assert_eq!(saved.json, dir.join("policy.json"));
    let loaded = FrozenPolicy::load(&saved.json).unwrap();
    let by_dir = FrozenPolicy::load_dir(&dir).unwrap();
    assert_eq!(loaded.meta(), &meta);
    let in_mem = FrozenPolicy::from_parts(meta.clone(), &t).unwrap();
    for i in 0..50 {
        let obs = [i as f64 * 0.1 - 2.0, (i as f64).sin(), 3.0 - i as f64 * 0.2];
        let a = loaded.act_vec(&obs).unwrap();
        assert_eq!(a, in_mem.act_vec(&obs).unwrap());
        assert_eq!(a, by_dir.act_vec(&obs).unwrap());
        let r = reference(&meta, &t, &obs);
        for (x, y) in a.iter().zip(&r) {
            assert!((x - y).abs() < 1e-5, "{a:?} vs {r:?}");
        }
    }
}

#[test]
fn saved_bytes_are_deterministic() {
    let (meta, t) = mlp(4, &[8], 1, &[Activation::Relu], 1.0);
    let (a, b) = (tmp("det_a"), tmp("det_b"));
    save(&a, &meta, &t).unwrap();
    // Insert the same tensors in another order: the map (and the file) does not care.
    let shuffled: TensorMap = t.clone().into_iter().rev().collect();
    save(&b, &meta, &shuffled).unwrap();
    for f in ["policy.json", "policy.safetensors"] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f}"
        );
    }
    // Overwriting in place works and leaves no temporary files behind.
    save(&a, &meta, &t).unwrap();
    let mut names: Vec<_> = std::fs::read_dir(&a)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    names.sort();
    assert_eq!(names, ["policy.json", "policy.safetensors"]);
}

#[test]
fn save_refuses_invalid_policies() {
    let (mut meta, t) = mlp(2, &[4], 1, &[Activation::Relu], 0.0);
    meta.obs_dim = 3;
    let dir = tmp("invalid");
    let err = save(&dir, &meta, &t).unwrap_err();
    assert!(matches!(err, PolicyError::Invalid { .. }), "{err}");
    assert!(!dir.exists());
}

#[test]
fn missing_files_are_named() {
    let dir = tmp("missing");
    let err = FrozenPolicy::load_dir(&dir).unwrap_err().to_string();
    assert!(
        err.starts_with(&format!(
            "{}: cannot read: ",
            dir.join("policy.json").display()
        )),
        "{err}"
    );
    let (meta, t) = mlp(2, &[4], 1, &[Activation::Relu], 0.0);
    save(&dir, &meta, &t).unwrap();
    std::fs::remove_file(dir.join("policy.safetensors")).unwrap();
    let err = FrozenPolicy::load_dir(&dir).unwrap_err().to_string();
    assert!(
        err.starts_with(&format!(
            "{}: cannot read: ",
            dir.join("policy.safetensors").display()
        )),
        "{err}"
    );
}

#[test]
fn python_style_json_with_integer_floats_parses() {
    // Hand-written by another tool: integers where floats are expected, keys in any order.
    let (_, t) = mlp(1, &[2], 1, &[Activation::Relu], 0.0);
    let json = r#"{"layers": [{"activation": "relu", "weight": "pi.0.weight", "bias": "pi.0.bias"},
        {"weight": "pi.mean.weight", "bias": "pi.mean.bias", "activation": "identity"}],
        "format": "radar-policy-v1", "env": "grid", "method": "ppo_lag", "obs_dim": 1, "act_dim": 1,
        "obs_norm": {"mean": [0], "std": [1], "clip": 5}, "action_low": [-1], "action_high": [1],
        "smoothing": {"sigma": 0.1, "samples": 8}, "seed": 3, "steps": 10, "config": null,
        "commit": "", "metrics": {}}"#;
    let weights = radar_policy_runtime::safetensors_bytes(&t).unwrap();
    let p = FrozenPolicy::from_bytes(
        json.as_bytes(),
        Path::new("p.json"),
        &weights,
        Path::new("w"),
    )
    .unwrap();
    assert!(p.is_smoothed());
    assert_eq!(p.meta().obs_norm.clip, 5.0);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Truncating or corrupting either file yields an error or a valid policy, never a panic.
    #[test]
    fn corrupt_files_never_panic(cut in 0usize..4096, flips in proptest::collection::vec((0usize..4096, any::<u8>()), 0..4), in_json in any::<bool>()) {
        let (meta, t) = mlp(3, &[5], 2, &[Activation::Tanh], 0.7);
        let mut json = radar_policy_runtime::json_bytes(&meta).unwrap();
        let mut weights = radar_policy_runtime::safetensors_bytes(&t).unwrap();
        let target = if in_json { &mut json } else { &mut weights };
        for (pos, byte) in flips {
            if !target.is_empty() {
                let n = target.len();
                target[pos % n] = byte;
            }
        }
        let cut = cut % (target.len() + 1);
        target.truncate(cut);
        if let Ok(p) = FrozenPolicy::from_bytes(&json, Path::new("p.json"), &weights, Path::new("w")) {
            let _ = p.act_vec(&[0.5, -0.5, 1.0]);
        }
    }

    /// The nalgebra f32 path agrees with the f64 reference and respects the action bounds.
    #[test]
    fn agrees_with_reference(obs in proptest::collection::vec(-50.0f64..50.0, 3), salt in -3.0f32..3.0) {
        let (meta, t) = mlp(3, &[7, 5], 2, &[Activation::Relu, Activation::Tanh], salt);
        let p = FrozenPolicy::from_parts(meta.clone(), &t).unwrap();
        let a = p.act_vec(&obs).unwrap();
        let r = reference(&meta, &t, &obs);
        for (x, y) in a.iter().zip(&r) {
            prop_assert!((x - y).abs() < 1e-4, "{:?} vs {:?}", a, r);
            prop_assert!((-2.0..=2.0).contains(x));
        }
    }
}
