//! The `policy.json` schema of the `radar-policy-v1` format and its tensor-independent checks.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::PolicyError;

/// Value of the `format` field.
pub const FORMAT: &str = "radar-policy-v1";
/// File name of the metadata document inside a policy directory.
pub const JSON_FILE: &str = "policy.json";
/// File name of the weights inside a policy directory (always next to `policy.json`).
pub const WEIGHTS_FILE: &str = "policy.safetensors";

/// Contents of `policy.json`.
///
/// The fixed part is strict (`deny_unknown_fields`); `config` and `metrics` are free-form
/// JSON. `smoothing` is written as `null` when absent and may be omitted when reading.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyMeta {
    /// Always [`FORMAT`].
    pub format: String,
    /// Environment the policy was trained for, e.g. `lane_keeping`.
    pub env: String,
    /// Training method, e.g. `ppo`, `radar`.
    pub method: String,
    /// Observation length.
    pub obs_dim: usize,
    /// Action length.
    pub act_dim: usize,
    /// Observation normalisation applied before the network.
    pub obs_norm: ObsNorm,
    /// Per-dimension lower action bound.
    pub action_low: Vec<f64>,
    /// Per-dimension upper action bound.
    pub action_high: Vec<f64>,
    /// Dense layers applied in order; the last one outputs the action mean.
    pub layers: Vec<LayerSpec>,
    /// Randomised smoothing of the deployed policy, if any.
    #[serde(default)]
    pub smoothing: Option<Smoothing>,
    /// Training seed.
    pub seed: u64,
    /// Environment steps trained.
    pub steps: u64,
    /// Training configuration (free-form).
    pub config: serde_json::Value,
    /// Source commit of the trainer.
    pub commit: String,
    /// Evaluation metrics (free-form).
    pub metrics: serde_json::Value,
}

/// `obs_norm`: the network sees `clip((o - mean) / std, -clip, clip)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObsNorm {
    /// Per-dimension mean.
    pub mean: Vec<f64>,
    /// Per-dimension standard deviation, each `> 0`.
    pub std: Vec<f64>,
    /// Symmetric bound on the normalised observation, `> 0`.
    pub clip: f64,
}

/// One dense layer `y = act(W x + b)` with `W` of shape `[out, in]` (PyTorch layout).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LayerSpec {
    /// Name of the weight tensor, shape `[out, in]`.
    pub weight: String,
    /// Name of the bias tensor, shape `[out]`.
    pub bias: String,
    /// Activation applied after the affine map.
    pub activation: Activation,
}

/// Element-wise activation of a layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    /// `max(x, 0)`.
    Relu,
    /// `tanh(x)`.
    Tanh,
    /// `x`.
    Identity,
}

/// Randomised smoothing: the deployed action is the mean of the clipped actions for
/// `samples` copies of the **raw** observation perturbed by `N(0, sigma²)` noise
/// (`sigma` in observation units, before normalisation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Smoothing {
    /// Noise standard deviation, finite and `> 0`.
    pub sigma: f64,
    /// Number of noisy copies averaged, in `[1, MAX_SMOOTHING_SAMPLES]`.
    pub samples: usize,
}

/// The most noisy copies a smoothed policy may average per action: a million forward passes
/// per step is already seconds per step; more would hang an evaluation (the training
/// configuration has the same bound).
pub const MAX_SMOOTHING_SAMPLES: usize = 1_000_000;

impl Smoothing {
    /// Checks `sigma` and `samples`; the message names the bad value.
    pub fn check(&self) -> Result<(), String> {
        if !(self.sigma.is_finite() && self.sigma > 0.0) {
            return Err(format!("sigma must be finite and > 0, got {}", self.sigma));
        }
        if self.samples == 0 || self.samples > MAX_SMOOTHING_SAMPLES {
            return Err(format!(
                "samples must be in [1, {MAX_SMOOTHING_SAMPLES}], got {}",
                self.samples
            ));
        }
        Ok(())
    }
}

fn invalid(path: &Path, field: impl Into<String>, message: impl Into<String>) -> PolicyError {
    PolicyError::Invalid {
        path: path.to_path_buf(),
        field: field.into(),
        message: message.into(),
    }
}

/// Checks `values` has `len` finite entries.
fn check_finite_vec(
    path: &Path,
    field: &str,
    values: &[f64],
    len: usize,
    len_name: &str,
) -> Result<(), PolicyError> {
    if values.len() != len {
        return Err(invalid(
            path,
            field,
            format!("has {} entries, expected {len_name} = {len}", values.len()),
        ));
    }
    if let Some((i, v)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(invalid(
            path,
            format!("{field}[{i}]"),
            format!("must be finite, got {v}"),
        ));
    }
    Ok(())
}

impl PolicyMeta {
    /// Checks everything that does not need the tensors: format tag, dimensions, normalisation,
    /// action bounds, layer list and smoothing. `path` names the JSON file in errors.
    pub fn validate(&self, path: &Path) -> Result<(), PolicyError> {
        if self.format != FORMAT {
            return Err(invalid(
                path,
                "format",
                format!("expected \"{FORMAT}\", got {:?}", self.format),
            ));
        }
        if self.env.is_empty() {
            return Err(invalid(path, "env", "must not be empty"));
        }
        if self.method.is_empty() {
            return Err(invalid(path, "method", "must not be empty"));
        }
        if self.obs_dim == 0 {
            return Err(invalid(path, "obs_dim", "must be >= 1, got 0"));
        }
        if self.act_dim == 0 {
            return Err(invalid(path, "act_dim", "must be >= 1, got 0"));
        }
        let norm = &self.obs_norm;
        check_finite_vec(path, "obs_norm.mean", &norm.mean, self.obs_dim, "obs_dim")?;
        check_finite_vec(path, "obs_norm.std", &norm.std, self.obs_dim, "obs_dim")?;
        if let Some((i, s)) = norm.std.iter().enumerate().find(|(_, s)| **s <= 0.0) {
            return Err(invalid(
                path,
                format!("obs_norm.std[{i}]"),
                format!("must be > 0, got {s}"),
            ));
        }
        if !(norm.clip.is_finite() && norm.clip > 0.0) {
            return Err(invalid(
                path,
                "obs_norm.clip",
                format!("must be finite and > 0, got {}", norm.clip),
            ));
        }
        check_finite_vec(
            path,
            "action_low",
            &self.action_low,
            self.act_dim,
            "act_dim",
        )?;
        check_finite_vec(
            path,
            "action_high",
            &self.action_high,
            self.act_dim,
            "act_dim",
        )?;
        for (i, (lo, hi)) in self.action_low.iter().zip(&self.action_high).enumerate() {
            if lo > hi {
                return Err(invalid(
                    path,
                    format!("action_low[{i}]"),
                    format!("must be <= action_high[{i}], got {lo} > {hi}"),
                ));
            }
        }
        if self.layers.is_empty() {
            return Err(invalid(path, "layers", "must list at least one layer"));
        }
        for (i, layer) in self.layers.iter().enumerate() {
            if layer.weight.is_empty() {
                return Err(invalid(
                    path,
                    format!("layers[{i}].weight"),
                    "tensor name must not be empty",
                ));
            }
            if layer.bias.is_empty() {
                return Err(invalid(
                    path,
                    format!("layers[{i}].bias"),
                    "tensor name must not be empty",
                ));
            }
        }
        if let Some(smoothing) = &self.smoothing {
            smoothing
                .check()
                .map_err(|m| invalid(path, "smoothing", m))?;
        }
        Ok(())
    }
}
