//! Error types: [`PolicyError`] for loading, validating and saving; [`ActError`] for inference.

use std::path::PathBuf;

/// Why a frozen policy could not be read, validated or written.
///
/// Every variant names the file it concerns; validation errors also name the field (a
/// JSON path such as `obs_norm.std[2]` or `layers[1].weight`) and the offending value.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PolicyError {
    /// The file could not be read.
    #[error("{}: cannot read: {source}", path.display())]
    Read {
        /// File that failed.
        path: PathBuf,
        /// Underlying I/O error.
        source: std::io::Error,
    },
    /// The file (or its directory) could not be written.
    #[error("{}: cannot write: {source}", path.display())]
    Write {
        /// File that failed.
        path: PathBuf,
        /// Underlying I/O error.
        source: std::io::Error,
    },
    /// `policy.json` is not valid JSON or does not match the `radar-policy-v1` schema
    /// (unknown or missing field, wrong type, unknown activation, ...).
    #[error("{}: field `{field}`: {source}", path.display())]
    Json {
        /// The JSON file.
        path: PathBuf,
        /// JSON path of the offending field (`.` for the document itself).
        field: String,
        /// Parser message, with line and column.
        source: serde_json::Error,
    },
    /// A field of `policy.json` parsed but holds an invalid value.
    #[error("{}: field `{field}`: {message}", path.display())]
    Invalid {
        /// The JSON file.
        path: PathBuf,
        /// JSON path of the offending field.
        field: String,
        /// What is wrong, including the value found.
        message: String,
    },
    /// The safetensors file is truncated, corrupt or otherwise unreadable.
    #[error("{}: not a valid safetensors file: {source}", path.display())]
    Safetensors {
        /// The safetensors file.
        path: PathBuf,
        /// Parser error.
        source: safetensors::SafeTensorError,
    },
    /// A tensor named by `policy.json` is missing or has the wrong dtype, shape or values.
    #[error("{}: tensor `{tensor}` (named by `{field}`): {message}", path.display())]
    Tensor {
        /// The safetensors file (or `policy.safetensors` for in-memory tensors).
        path: PathBuf,
        /// Tensor name.
        tensor: String,
        /// Field of `policy.json` that references the tensor, e.g. `layers[0].weight`.
        field: String,
        /// What is wrong, including the value found.
        message: String,
    },
    /// Serialising the policy for writing failed.
    #[error("{}: cannot serialise: {message}", path.display())]
    Serialize {
        /// File being produced.
        path: PathBuf,
        /// What failed.
        message: String,
    },
}

/// Why [`FrozenPolicy::act`](crate::FrozenPolicy::act) and friends rejected a call.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ActError {
    /// The observation slice has the wrong length.
    #[error("observation has {found} entries, policy expects obs_dim = {expected}")]
    ObsDim {
        /// `obs_dim` of the policy.
        expected: usize,
        /// Length passed.
        found: usize,
    },
    /// The output slice has the wrong length.
    #[error("action buffer has {found} entries, policy produces act_dim = {expected}")]
    ActDim {
        /// `act_dim` of the policy.
        expected: usize,
        /// Length passed.
        found: usize,
    },
    /// An observation entry is NaN (infinities are fine: they saturate at the clip).
    #[error("observation[{index}] is NaN")]
    NanObservation {
        /// Index of the first NaN entry.
        index: usize,
    },
    /// The network produced NaN (f32 overflow inside the network).
    #[error("action[{index}] is NaN: the network overflowed f32 for this observation")]
    NanAction {
        /// Index of the first NaN entry.
        index: usize,
    },
    /// A differentiable head (value network, cost critic) is not in the policy's weights or is
    /// malformed.
    #[error("the policy has no usable {head}: {detail}")]
    MissingHead {
        /// Which head, e.g. `value network`.
        head: &'static str,
        /// Which tensors were looked for, or what is wrong with them.
        detail: String,
    },
    /// Smoothing parameters passed explicitly are invalid.
    #[error("invalid smoothing: {0}")]
    Smoothing(String),
}
