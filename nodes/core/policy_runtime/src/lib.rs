//! Frozen RADAR policies (`radar-policy-v1`), loaded, validated and evaluated in pure Rust.
//!
//! This crate is the deployment side of the learning stack: it has no libtorch in its
//! dependency tree, so ROS 2 nodes, attack tools and evaluators can run trained controllers with
//! nalgebra alone. The trainer (`radar-learn`) writes policies with [`save`].
//!
//! # The format
//!
//! A policy is a directory holding two files:
//!
//! * `policy.safetensors`: f32 tensors in PyTorch layout (weight `[out, in]`, bias `[out]`).
//!   Tensors not named by `layers` (value net, `pi.log_std`, ...) may be present and are
//!   ignored by the controller; the white-box attack heads read `v.*`, `c.*` and `pi.log_std`
//!   when present (see [`Head`]).
//! * `policy.json`, described by [`PolicyMeta`]:
//!
//! ```json
//! {"format": "radar-policy-v1", "env": "lane_keeping", "method": "radar",
//!  "obs_dim": 3, "act_dim": 1,
//!  "obs_norm": {"mean": [0, 0, 0], "std": [1, 1, 1], "clip": 10.0},
//!  "action_low": [-1.0], "action_high": [1.0],
//!  "layers": [{"weight": "pi.0.weight", "bias": "pi.0.bias", "activation": "relu"},
//!             {"weight": "pi.mean.weight", "bias": "pi.mean.bias", "activation": "identity"}],
//!  "smoothing": null,
//!  "seed": 1, "steps": 2000000, "config": {}, "commit": "abc123", "metrics": {}}
//! ```
//!
//! The deployed action is `clip(f(clip((o - mean) / std, -clip, clip)), action_low,
//! action_high)`, `f` applying `layers` in order (activations `relu`, `tanh`, `identity`).
//! With `"smoothing": {"sigma": s, "samples": n}` the deployed policy is the randomised
//! smoothing of that action: the mean of the clipped actions at `n` copies of the **raw**
//! observation plus `N(0, s²)` noise (raw units, so `sigma` is measured in the same units as the
//! attacker's perturbation budget). Noise always comes from a caller-supplied [`NoiseSource`]
//! (any seeded [`rand::Rng`]), never from a global RNG.
//!
//! # Example
//!
//! ```no_run
//! use radar_policy_runtime::FrozenPolicy;
//! use rand::SeedableRng;
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let policy = FrozenPolicy::load("runs/lane_keeping/radar/seed1/policy.json")?;
//! let obs = vec![0.1; policy.obs_dim()];
//! let mut action = vec![0.0; policy.act_dim()];
//! policy.act(&obs, &mut action)?; // deterministic (mean) action, allocation-free
//! let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
//! policy.act_deployed(&obs, &mut rng, &mut action)?; // smoothed when the policy says so
//! # Ok(())
//! # }
//! ```
//!
//! # Keys
//!
//! * [`FrozenPolicy::load`] / [`FrozenPolicy::load_dir`]: read and fully validate; every error
//!   ([`PolicyError`]) names the file, the field (`obs_norm.std[2]`, `layers[1].weight`) and the
//!   value. Truncated or corrupt files give errors, never panics.
//! * [`FrozenPolicy::act`] (deterministic), [`FrozenPolicy::act_deployed`] (honours
//!   `smoothing`), [`FrozenPolicy::act_smoothed`] (explicit parameters),
//!   [`FrozenPolicy::act_with`] (caller-owned [`Scratch`] for lock-free sharing across threads).
//!   Computation is f32 like the trainer; a 2×256 MLP takes a few microseconds.
//! * [`save`]: validate then write both files atomically; same inputs give identical bytes.
//! * Differentiable heads for white-box attacks: [`FrozenPolicy::mad`] (the SA-PPO / MAD
//!   objective and its gradient), [`FrozenPolicy::critic`] (value network `v.*` or cost critic
//!   `c.*`, with gradient), [`FrozenPolicy::head_vjp`] (any vector-Jacobian product of a
//!   [`Head`]), all with respect to the raw observation, in f64, allocation-free with a
//!   [`GradScratch`]. The critics are optional tensors: [`FrozenPolicy::require_head`] says
//!   whether a policy has one.
//! * [`PolicyMeta`], [`ObsNorm`], [`LayerSpec`], [`Activation`], [`Smoothing`]: the schema.

mod error;
mod grad;
mod noise;
mod policy;
mod spec;
mod tensor;
mod write;

pub use error::{ActError, PolicyError};
pub use grad::{GradScratch, Head};
pub use noise::{NoiseSource, ZeroNoise, deployment_noise};
pub use policy::{DeployedActor, FrozenPolicy, Scratch, parse_meta};
pub use spec::{
    Activation, FORMAT, JSON_FILE, LayerSpec, MAX_SMOOTHING_SAMPLES, ObsNorm, PolicyMeta,
    Smoothing, WEIGHTS_FILE,
};
pub use tensor::{ShapeMismatch, Tensor, TensorMap};
pub use write::{
    SavedPolicy, json_bytes, linear_policy, safetensors_bytes, save, save_linear_test_policy,
    write_atomic,
};

#[cfg(test)]
mod tests;
