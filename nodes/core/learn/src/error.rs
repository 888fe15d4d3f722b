//! [`LearnError`], the error type of this crate.

/// Errors of the learning core.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LearnError {
    /// A network or normaliser configuration is invalid.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// An input tensor or slice has the wrong shape or contents.
    #[error("invalid input: {0}")]
    Input(String),
    /// libtorch reported an error.
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    /// Building or writing the frozen policy failed.
    #[error(transparent)]
    Policy(#[from] radar_policy_runtime::PolicyError),
    /// Building the deployed adversary failed.
    #[error(transparent)]
    Adversary(#[from] radar_adversary_runtime::AdversaryError),
}
