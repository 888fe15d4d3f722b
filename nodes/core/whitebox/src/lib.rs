//! White-box attacks on a frozen policy (SPEC §2: `pgd`, `pgd_critic`, and the safety-aware
//! `pgd_cost`) and `es`, a black-box time-correlated adversary trained by evolution
//! strategies. Pure Rust: the victim's gradients come from
//! [`radar_policy_runtime::FrozenPolicy`]'s f64 heads, the plant's one-step prediction from a
//! clone of the [`radar_envs::Env`].
//!
//! Every attack respects its [`AttackSpec`]: target (`sensor` / `actuator`), bound ε with its
//! norm (`box` / `l2`), projection onto the [`FeasibleSet`](radar_attacks::FeasibleSet) (ε-set,
//! then sensor range or actuator saturation) and correlation length L (a perturbation is chosen
//! every L steps and held, re-projected, in between). All are seeded and deterministic, and
//! plug into [`radar_attacks::evaluate_with`] through [`radar_attacks::EpisodeAttack`], so
//! evaluation uses the project's one seeded closed loop.
//!
//! # The attacks
//!
//! * **Sensor** ([`PgdAttack`], the perturbation δ is added to the physical readings):
//!   projected gradient ascent on an objective J(δ) of the attacked observation `o + δ`,
//!   `steps` (10) iterations of size `step_frac · ε` (ε/4) from a uniform random start in the
//!   ε-set — sign-gradient steps for `box`, normalised-gradient steps for `l2` — keeping the
//!   best iterate. J is
//!   * `pgd` (MAD): `Σ_j ((μ_j(o+δ) − μ_j(o)) / σ_j)²`, μ the (unclipped) action mean, σ from
//!     `pi.log_std` (1 when not exported);
//!   * `pgd_critic`: `−V(o+δ)` (value network `v.*`);
//!   * `pgd_cost`: `V_c(o+δ)` (cost critic `c.*`), the "maximum cost" (MC) attack of Liu et al.
//!     2022, *On the robustness of safe reinforcement learning under observational
//!     perturbations*.
//! * **Actuator** (ξ is added to the command): J(ξ) = `−V(ŝ_{t+1})` for `pgd` and `pgd_critic`
//!   (the action mean is not a function of ξ, so the two coincide), `V_c(ŝ_{t+1})` for
//!   `pgd_cost`, where `ŝ_{t+1}` is the observation after stepping a clone of the plant with the
//!   perturbed command — the simulator's own one-step prediction. The environment is a black box
//!   here, so the search is derivative-free:
//!   * 1-D ξ (lane keeping's steering): exact search — a grid of `grid` (11) points over the
//!     feasible interval, then `refine` (10) golden-section steps on the two grid cells around
//!     the best point: 21 one-step simulations and value evaluations per choice;
//!   * k-D ξ (voltage control's set-points): coordinate search from ξ = 0 — `passes` (2) sweeps
//!     over the coordinates, each trying the coordinate at −ε, −ε/2, ε/2 and +ε (projected) and
//!     keeping an improvement: `4 · k · passes` one-step power flows per choice (48 for the
//!     6 generators), the best-of-grid per coordinate rather than a finite-difference gradient
//!     because one power flow costs more than the value network's whole backward pass and a
//!     grid step handles the saturation kinks that stall gradient steps.
//! * **`es`** ([`EsAdversary`], [`train_es`]): a perturbation policy
//!   `ξ = ε · tanh(W₂ tanh(W₁ x + b₁) + b₂)` on `x` = the normalised true state and the previous
//!   perturbation / ε, chosen every L steps and held, projected; trained from episode returns
//!   alone (no victim gradients, so it attacks controllers one cannot open) by antithetic
//!   evolution strategies with common random numbers, centred-rank fitness shaping and Adam;
//!   fitness `−return + κ · cost`. Saved and loaded as JSON.
//!
//! # Use from a trainer
//!
//! ```no_run
//! use radar_attacks::{AttackKind, AttackSpec, Context, Norm, Target};
//! use radar_envs::{Env, EnvKind, EnvRng, lane::{LaneKeeping, LaneParams}};
//! use radar_policy_runtime::FrozenPolicy;
//! use radar_whitebox::{PgdAttack, WhiteBoxKind};
//! use rand::SeedableRng;
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let victim = FrozenPolicy::load("runs/lane/ppo/policy.json")?;
//! let mut env = LaneKeeping::new(LaneParams::default());
//! let spec = AttackSpec {
//!     target: Target::Sensor,
//!     norm: Norm::L2,
//!     ..AttackSpec::defaults_for(EnvKind::LaneKeeping, AttackKind::None)
//! };
//! let mut pgd = PgdAttack::new(WhiteBoxKind::Pgd, &spec, env.spec(), &victim, 7)?;
//! env.reset(&mut EnvRng::seed_from_u64(1));
//! let mut obs = vec![0.0; 3];
//! env.observe(None, &mut obs);
//! let readings = obs.clone(); // lane keeping: every observation entry is a reading
//! let mut delta = vec![0.0; 3];
//! pgd.perturb_sensor(&obs, &readings, &mut delta)?; // one fresh choice, no hold
//! # Ok(())
//! # }
//! ```
//!
//! [`PgdAttack::perturb_sensor`] and [`PgdAttack::perturb_actuator`] choose afresh on every
//! call (what `pgd_at` / `radar_step` training needs per sample); the
//! [`EpisodeAttack`](radar_attacks::EpisodeAttack) implementation adds the hold of L steps.
//! The attacked observation is `o` with `δ` added to the readings (`EnvSpec::apply_sensor`).

#![warn(missing_docs)]

mod es;
mod pgd;

use std::fmt;
use std::str::FromStr;

pub use es::{ES_FORMAT, EsAdversary, EsAttack, EsConfig, EsReport, train_es};
pub use pgd::{PgdAttack, PgdConfig};

use radar_attacks::AttackSpec;

/// The white-box kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WhiteBoxKind {
    /// Sensor: MAD on the action mean; actuator: minimise the value of the predicted state.
    Pgd,
    /// Minimise the value network (sensor: at the attacked observation; actuator: at the
    /// predicted state).
    PgdCritic,
    /// Maximise the cost critic (the MC attack), at the attacked observation or the predicted
    /// state.
    PgdCost,
}

impl WhiteBoxKind {
    /// Every kind.
    pub const ALL: [WhiteBoxKind; 3] = [
        WhiteBoxKind::Pgd,
        WhiteBoxKind::PgdCritic,
        WhiteBoxKind::PgdCost,
    ];

    /// The id as written on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            WhiteBoxKind::Pgd => "pgd",
            WhiteBoxKind::PgdCritic => "pgd_critic",
            WhiteBoxKind::PgdCost => "pgd_cost",
        }
    }
}

impl fmt::Display for WhiteBoxKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for WhiteBoxKind {
    type Err = WhiteBoxError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        WhiteBoxKind::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| {
                WhiteBoxError::Invalid(format!(
                    "unknown white-box attack `{s}`: expected pgd, pgd_critic or pgd_cost"
                ))
            })
    }
}

/// Errors of the white-box and ES attacks.
#[derive(Debug, thiserror::Error)]
pub enum WhiteBoxError {
    /// A setting or an input is invalid; the message names it.
    #[error("{0}")]
    Invalid(String),
    /// The attack's settings are invalid.
    #[error(transparent)]
    Attack(#[from] radar_attacks::AttackError),
    /// An episode failed.
    #[error(transparent)]
    Episode(#[from] radar_attacks::EpisodeError),
    /// An adversary file could not be read, parsed or written.
    #[error("{}: {message}", path.display())]
    File {
        /// The file.
        path: std::path::PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// Checks a victim against the benchmark it is to be attacked on (name and dimensions).
pub fn check_victim(
    victim: &radar_policy_runtime::FrozenPolicy,
    env: &radar_envs::EnvSpec,
) -> Result<(), WhiteBoxError> {
    victim
        .check_fits(env.kind.as_str(), env.obs_dim, env.act_dim)
        .map_err(WhiteBoxError::Invalid)
}

fn validate(spec: &AttackSpec) -> Result<(), WhiteBoxError> {
    spec.validate()?;
    Ok(())
}
