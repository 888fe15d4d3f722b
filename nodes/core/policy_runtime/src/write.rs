//! Writing a policy directory (`policy.json` + `policy.safetensors`).

use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::spec::{Activation, FORMAT, JSON_FILE, LayerSpec, ObsNorm, PolicyMeta, WEIGHTS_FILE};
use crate::tensor::{Tensor, TensorMap};
use crate::{FrozenPolicy, PolicyError};

/// The two files [`save`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SavedPolicy {
    /// `dir/policy.json`.
    pub json: PathBuf,
    /// `dir/policy.safetensors`.
    pub weights: PathBuf,
}

/// The safetensors bytes for `tensors`: f32 little-endian, tensors ordered by name, header
/// metadata `{"format": "pt"}`. Deterministic: the same tensors give the same bytes.
pub fn safetensors_bytes(tensors: &TensorMap) -> Result<Vec<u8>, PolicyError> {
    let metadata = HashMap::from([("format".to_owned(), "pt".to_owned())]);
    safetensors::serialize(tensors.iter(), Some(metadata)).map_err(|e| PolicyError::Serialize {
        path: PathBuf::from(WEIGHTS_FILE),
        message: e.to_string(),
    })
}

/// The `policy.json` bytes for `meta`: pretty-printed, fields in schema order, trailing
/// newline. Deterministic for the same `meta`.
pub fn json_bytes(meta: &PolicyMeta) -> Result<Vec<u8>, PolicyError> {
    let mut bytes = serde_json::to_vec_pretty(meta).map_err(|e| PolicyError::Serialize {
        path: PathBuf::from(JSON_FILE),
        message: e.to_string(),
    })?;
    bytes.push(b'\n');
    Ok(bytes)
}

/// Writes `bytes` to `path` through a sibling temporary file and a rename, so readers never
/// see a half-written file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), PolicyError> {
    let err = |source| PolicyError::Write {
        path: path.to_path_buf(),
        source,
    };
    let file_name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{file_name}.tmp.{}", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        // Best effort: the temporary file may not even exist.
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(err)
}

/// Validates `meta` against `tensors` exactly as [`FrozenPolicy::load`] would, then writes
/// `dir/policy.safetensors` (all of `tensors`, including ones `layers` does not name, such as
/// value nets) and `dir/policy.json`, creating `dir` if needed. Same inputs give byte-identical
/// files.
pub fn save(
    dir: impl AsRef<Path>,
    meta: &PolicyMeta,
    tensors: &TensorMap,
) -> Result<SavedPolicy, PolicyError> {
    let dir = dir.as_ref();
    FrozenPolicy::from_parts(meta.clone(), tensors)?;
    let weights = safetensors_bytes(tensors)?;
    let json = json_bytes(meta)?;
    std::fs::create_dir_all(dir).map_err(|source| PolicyError::Write {
        path: dir.to_path_buf(),
        source,
    })?;
    let saved = SavedPolicy {
        json: dir.join(JSON_FILE),
        weights: dir.join(WEIGHTS_FILE),
    };
    // Weights first: a policy.json only ever appears next to the weights it describes.
    write_atomic(&saved.weights, &weights)?;
    write_atomic(&saved.json, &json)?;
    Ok(saved)
}

/// A one-layer policy `activation(W·obs + b)` on the raw observation (normaliser mean 0, std 1,
/// clip `clip`), its output clipped to `action_range` as every frozen policy's is: `weight` is
/// `[act_dim, obs_dim]`, stored as `pi.mean.weight` / `pi.mean.bias`. For the built-in
/// controllers and test fixtures; the provenance fields (seed, steps, config, commit,
/// metrics) are left empty for the caller to fill. [`save`] validates the result.
pub fn linear_policy(
    env: &str,
    method: &str,
    weight: Tensor,
    bias: Vec<f32>,
    activation: Activation,
    clip: f64,
    action_range: (&[f64], &[f64]),
) -> (PolicyMeta, TensorMap) {
    let (act_dim, obs_dim) = match weight.shape() {
        [a, o] => (*a, *o),
        _ => (0, 0),
    };
    let mut tensors = TensorMap::new();
    tensors.insert("pi.mean.weight".into(), weight);
    tensors.insert("pi.mean.bias".into(), Tensor::vector(bias));
    let meta = PolicyMeta {
        format: FORMAT.into(),
        env: env.into(),
        method: method.into(),
        obs_dim,
        act_dim,
        obs_norm: ObsNorm {
            mean: vec![0.0; obs_dim],
            std: vec![1.0; obs_dim],
            clip,
        },
        action_low: action_range.0.to_vec(),
        action_high: action_range.1.to_vec(),
        layers: vec![LayerSpec {
            weight: "pi.mean.weight".into(),
            bias: "pi.mean.bias".into(),
            activation,
        }],
        smoothing: None,
        seed: 0,
        steps: 0,
        config: serde_json::json!({}),
        commit: String::new(),
        metrics: serde_json::json!({}),
    };
    (meta, tensors)
}

/// Writes a small deterministic tanh-linear policy for benchmark `env` (observation length
/// `obs_dim`, action range `action_range`) into `dir`: weights uniform in ±0.2 drawn from a
/// ChaCha8 stream seeded with `seed`, bias 0, observation clip 10. The fixture of tests and
/// demos that need a policy file without training one; returns the path of its `policy.json`.
pub fn save_linear_test_policy(
    dir: impl AsRef<Path>,
    env: &str,
    obs_dim: usize,
    action_range: (&[f64], &[f64]),
    seed: u64,
) -> Result<PathBuf, PolicyError> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let act_dim = action_range.0.len();
    let w: Vec<f32> = (0..obs_dim * act_dim)
        .map(|_| (rng.random::<f32>() - 0.5) * 0.4)
        .collect();
    let dir = dir.as_ref();
    let w = Tensor::new(vec![act_dim, obs_dim], w).map_err(|e| PolicyError::Invalid {
        path: dir.join(JSON_FILE),
        field: "layers".into(),
        message: format!("{e:?}"),
    })?;
    let (mut meta, t) = linear_policy(
        env,
        "linear_test",
        w,
        vec![0.0; act_dim],
        Activation::Tanh,
        10.0,
        action_range,
    );
    meta.seed = seed;
    Ok(save(dir, &meta, &t)?.json)
}
