//! Export of a trained [`ActorCritic`] + [`ObsNormalizer`] to the frozen `radar-policy-v1` format.

use std::path::Path;

use radar_policy_runtime::{FORMAT, FrozenPolicy, PolicyMeta, SavedPolicy, Smoothing, TensorMap};

use crate::{ActorCritic, LearnError, ObsNormalizer};

/// The provenance and deployment fields of `policy.json` that the networks do not determine.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportInfo {
    /// Environment name, e.g. `lane_keeping`.
    pub env: String,
    /// Training method, e.g. `ppo`, `radar`.
    pub method: String,
    /// Per-dimension action bounds applied to the deployed action.
    pub action_low: Vec<f64>,
    /// Per-dimension action bounds applied to the deployed action.
    pub action_high: Vec<f64>,
    /// Randomised smoothing of the deployed policy, if any.
    pub smoothing: Option<Smoothing>,
    /// Training seed.
    pub seed: u64,
    /// Environment steps trained.
    pub steps: u64,
    /// Training configuration (free-form JSON).
    pub config: serde_json::Value,
    /// Trainer commit.
    pub commit: String,
    /// Evaluation metrics (free-form JSON).
    pub metrics: serde_json::Value,
}

/// The frozen metadata and tensors for `ac` and `norm`, validated by the runtime (so the
/// result is exactly what [`FrozenPolicy::load`] would accept). The tensors include the value
/// net and `pi.log_std`; the runtime ignores them.
pub fn frozen_parts(
    ac: &ActorCritic,
    norm: &ObsNormalizer,
    info: ExportInfo,
) -> Result<(PolicyMeta, TensorMap), LearnError> {
    let cfg = ac.config();
    if norm.dim() != cfg.obs_dim {
        return Err(LearnError::Input(format!(
            "normaliser dim {} does not match the network's obs_dim {}",
            norm.dim(),
            cfg.obs_dim
        )));
    }
    let meta = PolicyMeta {
        format: FORMAT.to_owned(),
        env: info.env,
        method: info.method,
        obs_dim: cfg.obs_dim,
        act_dim: cfg.act_dim,
        obs_norm: norm.to_obs_norm(),
        action_low: info.action_low,
        action_high: info.action_high,
        layers: ac.frozen_layers(),
        smoothing: info.smoothing,
        seed: info.seed,
        steps: info.steps,
        config: info.config,
        commit: info.commit,
        metrics: info.metrics,
    };
    let tensors = ac.tensors()?;
    FrozenPolicy::from_parts(meta.clone(), &tensors)?;
    Ok((meta, tensors))
}

/// The frozen policy in memory (no files), e.g. for evaluation during training.
pub fn freeze(
    ac: &ActorCritic,
    norm: &ObsNormalizer,
    info: ExportInfo,
) -> Result<FrozenPolicy, LearnError> {
    let (meta, tensors) = frozen_parts(ac, norm, info)?;
    Ok(FrozenPolicy::from_parts(meta, &tensors)?)
}

/// Writes `dir/policy.json` and `dir/policy.safetensors`. Deterministic: the same weights,
/// normaliser and info give byte-identical files.
pub fn export_policy(
    dir: impl AsRef<Path>,
    ac: &ActorCritic,
    norm: &ObsNormalizer,
    info: ExportInfo,
) -> Result<SavedPolicy, LearnError> {
    let (meta, tensors) = frozen_parts(ac, norm, info)?;
    Ok(radar_policy_runtime::save(dir, &meta, &tensors)?)
}
