//! Learning core of RADAR on tch (libtorch 2.15.0): the networks, observation normalisation and
//! export that PPO, PPO-Lagrangian, the learned adversaries and RADAR training share.
//!
//! Trained policies leave this crate only through [`export_policy`], as the frozen
//! `radar-policy-v1` format of `radar-policy-runtime`, which evaluates them in pure Rust (no
//! libtorch at deployment). The deterministic action of the runtime agrees with
//! [`ActorCritic::mean`] to 1e-5 (tested on 1000 random observations).
//!
//! # Example
//!
//! ```no_run
//! use radar_learn::{ActorCritic, ActorCriticConfig, ExportInfo, ObsNormalizer, export_policy};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! radar_learn::torch_single_thread();
//! let ac = ActorCritic::new(ActorCriticConfig::new(3, 1), tch::Device::Cpu, 1)?;
//! let mut norm = ObsNormalizer::new(3, 10.0)?;
//! norm.update(&[0.1, -0.2, 0.3])?; // ... every observation collected during training
//! let obs = norm.apply_tensor(&tch::Tensor::from_slice(&[0.1f64, -0.2, 0.3]).view([1, 3]))?;
//! let _action = ac.sample(&obs)?;
//! let info = ExportInfo {
//!     env: "lane_keeping".into(),
//!     method: "ppo".into(),
//!     action_low: vec![-1.0],
//!     action_high: vec![1.0],
//!     smoothing: None,
//!     seed: 1,
//!     steps: 2_000_000,
//!     config: serde_json::json!({}),
//!     commit: "abc123".into(),
//!     metrics: serde_json::json!({}),
//! };
//! export_policy("runs/lane_keeping/ppo/seed1", &ac, &norm, info)?;
//! # Ok(())
//! # }
//! ```
//!
//! # Keys
//!
//! * [`ActorCritic`] / [`ActorCriticConfig`]: Gaussian policy (trunk `pi.0`, `pi.2`, head
//!   `pi.mean`, state-independent `pi.log_std`) and separate value net (`v.0`, `v.2`, `v.out`),
//!   sizes configurable (default 2×256 ReLU), orthogonal PPO initialisation, seeded and
//!   reproducible construction.
//! * [`ObsNormalizer`]: running mean/variance (Welford, mergeable across workers), exported as
//!   the policy's `obs_norm`.
//! * [`export_policy`], [`freeze`], [`frozen_parts`]: f32 safetensors in PyTorch layout plus
//!   `policy.json`; same weights give byte-identical files.
//! * [`Trainer`]: PPO, PPO-Lagrangian and the adversarial methods `rarl`, `rsrl`, `radar`
//!   ([`config::Method`]), with exact checkpoints (the adversary included); the baselines
//!   `cpo` ([`cpo`]: conjugate gradient, Fisher-vector products, the dual with its recovery
//!   case, line search), `sa_ppo` ([`sa`]: the SA-MDP regulariser by PGD) and `rs_rl`
//!   (Gaussian observation noise, exported smoothed, with the certificate of [`smoothing`]).
//! * [`Adversary`] ([`adversary`] module): the learned `lstm` / `mlp` adversaries of SPEC §2,
//!   saved as `adversary.json` + `adversary.safetensors` ([`Adversary::save`],
//!   [`Adversary::load`]) in the format the adversary runtime owns and deployed through it
//!   ([`Adversary::frozen`] → [`LearnedAdversary`]), trained against a frozen victim with
//!   [`train_adversary`] / [`train_adversary_with`].
//! * [`torch_single_thread`]: one intra-op thread (see there for why).
//!
//! # Building
//!
//! `scripts/setup` installs libtorch and `.cargo/config.toml` points torch-sys at it
//! (`LIBTORCH=<repo>/.libtorch`); this crate's build script also bakes an absolute rpath to
//! `$LIBTORCH/lib` into its own test and example binaries, so they run without
//! `LD_LIBRARY_PATH` even with a `CARGO_TARGET_DIR` outside the checkout.

mod actor_critic;
mod adam;
pub mod adversary;
pub mod config;
pub mod cpo;
mod error;
mod export;
mod kernels;
mod lstm_grad;
mod mlp_grad;
mod normalizer;
pub mod sa;
pub mod smoothing;
pub mod train;

pub use actor_critic::{ActorCritic, ActorCriticConfig};
pub use adversary::{
    Adversary, AdversaryStats, RestartScore, Selection, VICTIM_NOISE_SEED, train_adversary,
    train_adversary_best_of, train_adversary_with,
};
pub use error::LearnError;
pub use export::{ExportInfo, export_policy, freeze, frozen_parts};
pub use normalizer::ObsNormalizer;
/// The learned adversary's format, owned by the adversary runtime ([`Adversary::frozen`]
/// exports into it).
pub use radar_adversary_runtime::{AdversaryMeta, LearnedAdversary};
pub use radar_envs::EnvParams;
pub use train::{Trainer, UpdateStats};

/// Restricts libtorch to one intra-op thread (`tch::set_num_threads(1)`), or to the count in
/// the environment variable `RADAR_TORCH_THREADS` (a positive integer; anything else is
/// ignored with a warning). Call it once at start-up of trainers and tests.
///
/// A run stays reproducible for the same `RADAR_TORCH_THREADS`, but not across counts. The
/// trainer's own threads ([`learner_threads`]) are another matter: they never change a result.
///
/// Why: RL networks are small (2×256), so libtorch's intra-op thread pool costs more in
/// synchronisation than it gains, and it competes with environment stepping for the few cores
/// we have (CI has 2). One thread also fixes the reduction order of CPU kernels, so a run is
/// bit-reproducible across machines with different core counts. Inter-op threads are left
/// alone: libtorch only allows setting them once, before any parallel work.
pub fn torch_single_thread() {
    tch::set_num_threads(torch_threads(
        std::env::var("RADAR_TORCH_THREADS").ok().as_deref(),
    ));
}

/// How many threads a [`Trainer`] spreads an update over: 2 (default) runs a learned
/// adversary's update beside the victim's, and, for a method without one, each of the
/// victim's gradient steps as two halves at once (the policy's, the value net's with the cost
/// critic); 1 runs everything on the calling thread, in the order Algorithm 1 reads. Set by the
/// environment variable `RADAR_LEARNER_THREADS` (`1` or `2`; anything else is ignored with a
/// warning). The two updates, and the two halves, share no variables, optimiser or random
/// stream, so both settings give the same weights bit for bit (tested). `radar reproduce` with
/// more than one job sets it to 1 for its runs, which already fill the cores.
pub fn learner_threads() -> usize {
    parse_learner_threads(std::env::var("RADAR_LEARNER_THREADS").ok().as_deref())
}

fn parse_learner_threads(value: Option<&str>) -> usize {
    match value.map(str::trim) {
        None | Some("2") => 2,
        Some("1") => 1,
        Some(other) => {
            eprintln!("warning: RADAR_LEARNER_THREADS={other:?} is not 1 or 2; using 2");
            2
        }
    }
}

/// The intra-op thread count for a `RADAR_TORCH_THREADS` value (`None`: unset).
fn torch_threads(value: Option<&str>) -> i32 {
    match value.map(|v| v.trim().parse::<i32>()) {
        None => 1,
        Some(Ok(n)) if (1..=256).contains(&n) => n,
        Some(_) => {
            eprintln!(
                "warning: RADAR_TORCH_THREADS={:?} is not a thread count in [1, 256]; using 1",
                value.unwrap_or_default()
            );
            1
        }
    }
}

#[cfg(test)]
mod thread_tests {
    #[test]
    fn thread_counts_from_the_environment_value() {
        assert_eq!(super::torch_threads(None), 1);
        assert_eq!(super::torch_threads(Some("2")), 2);
        assert_eq!(super::torch_threads(Some(" 4 ")), 4);
        assert_eq!(super::torch_threads(Some("0")), 1);
        assert_eq!(super::torch_threads(Some("two")), 1);
        assert_eq!(super::torch_threads(Some("1000")), 1);
        assert_eq!(super::parse_learner_threads(None), 2);
        assert_eq!(super::parse_learner_threads(Some("1")), 1);
        assert_eq!(super::parse_learner_threads(Some(" 2 ")), 2);
        assert_eq!(super::parse_learner_threads(Some("3")), 2);
    }
}
