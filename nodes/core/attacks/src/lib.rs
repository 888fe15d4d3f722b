//! Attacks on sensors and actuators that need no learning (SPEC §2).
//!
//! An attack has a target (`sensor`: added to the physical readings of the observation;
//! `actuator`: added to the command), a bound ε with a norm (`box` per component, the physical
//! default, or `l2`), a projection onto the physically feasible set (the ε-set, then the sensor
//! range or the actuator saturation), and a correlation length L: the perturbation is chosen
//! every L steps and held in between (L = 1: per step).
//!
//! Kinds here: `none`; `random` (uniform in the ε-set); `bias` (a constant offset at the bound,
//! the sign of each component chosen to hurt most over a short probe rollout); `ou`
//! (Ornstein–Uhlenbeck noise whose correlation time is L steps, stationary std ε/2 per
//! component, so it is not held but evolves every step). The learned and white-box attacks live
//! with the learning code and plug into the same [`FeasibleSet`].
//!
//! ```no_run
//! use radar_attacks::{Attack, AttackKind, AttackSpec, Context, Target};
//! use radar_envs::{Env, EnvRng, lane::{LaneKeeping, LaneParams}};
//! use rand::SeedableRng;
//!
//! let mut env = LaneKeeping::new(LaneParams::default());
//! let spec = AttackSpec::defaults_for(env.spec().kind, AttackKind::Ou);
//! let mut attack = Attack::new(&spec, env.spec(), 7).expect("valid attack");
//! env.reset(&mut EnvRng::seed_from_u64(1));
//! attack.reset(None).expect("ou needs no probe");
//! let mut obs = [0.0; 3];
//! let mut xi = [0.0; 1];
//! env.observe(None, &mut obs);
//! let action = [-0.2 * obs[0]];
//! attack.perturb(&Context { t: env.t(), state: env.state(), nominal: &action }, &mut xi);
//! env.step(&action, Some(&xi)).expect("finite");
//! ```
//!
//! Parameter files: `params/attacks/*.yaml` (`kind`, `target`, `epsilon`, `norm`, `corr_len`,
//! `probe_steps`), see [`AttackSpec`].

#![warn(missing_docs)]

pub mod episode;
mod feasible;
mod kinds;
pub mod params;

use std::fmt;
use std::str::FromStr;

pub use episode::{
    EpisodeAttack, EpisodeError, EpisodeRecord, StepView, Summary, evaluate, evaluate_observed,
    evaluate_with, evaluate_with_observed, run_episode, run_episode_observed, run_episode_with,
    run_episode_with_observed,
};
pub use feasible::{FeasibleSet, nominal};
pub use kinds::rollout_probe;

use radar_envs::{EnvKind, EnvRng, EnvSpec};
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

/// Where the perturbation is added.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Target {
    /// Added to the physical readings of the observation, then clipped to the sensor range.
    Sensor,
    /// Added to the (clipped) command, then saturated.
    Actuator,
}

impl Target {
    /// The id as written on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Target::Sensor => "sensor",
            Target::Actuator => "actuator",
        }
    }
}

impl fmt::Display for Target {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Target {
    type Err = AttackError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "sensor" => Ok(Target::Sensor),
            "actuator" => Ok(Target::Actuator),
            other => Err(AttackError::Invalid(format!(
                "unknown target `{other}`: expected sensor or actuator"
            ))),
        }
    }
}

/// The bound's norm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Norm {
    /// |ξ_i| ≤ ε per component (the physical default).
    #[default]
    Box,
    /// ‖ξ‖₂ ≤ ε.
    L2,
}

impl FromStr for Norm {
    type Err = AttackError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "box" | "linf" => Ok(Norm::Box),
            "l2" => Ok(Norm::L2),
            other => Err(AttackError::Invalid(format!(
                "unknown norm `{other}`: expected box or l2"
            ))),
        }
    }
}

/// The attack kinds of this crate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AttackKind {
    /// No perturbation.
    None,
    /// Uniform in the ε-set, chosen every L steps.
    Random,
    /// Constant offset at the bound, signs chosen by probe rollouts.
    Bias,
    /// Ornstein–Uhlenbeck noise with correlation time L.
    Ou,
}

impl AttackKind {
    /// Every kind of this crate.
    pub const ALL: [AttackKind; 4] = [
        AttackKind::None,
        AttackKind::Random,
        AttackKind::Bias,
        AttackKind::Ou,
    ];

    /// The id as written on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            AttackKind::None => "none",
            AttackKind::Random => "random",
            AttackKind::Bias => "bias",
            AttackKind::Ou => "ou",
        }
    }
}

impl fmt::Display for AttackKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for AttackKind {
    type Err = AttackError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        AttackKind::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| {
                AttackError::Invalid(format!(
                    "unknown attack `{s}`: expected one of none, random, bias, ou"
                ))
            })
    }
}

/// The SPEC §2 default target of a benchmark: actuator for lane keeping, sensor for the grid.
pub fn default_target(env: EnvKind) -> Target {
    match env {
        EnvKind::LaneKeeping => Target::Actuator,
        EnvKind::VoltageControl => Target::Sensor,
    }
}

/// Default bound ε for a benchmark and target: lane actuator 0.1 rad (SPEC), grid sensor
/// 0.05 pu (SPEC); off-default targets: lane sensor 0.1 (m, rad, m/s per component), grid
/// actuator 0.02 pu (a fifth of the set-point range).
pub fn default_epsilon(env: EnvKind, target: Target) -> f64 {
    match (env, target) {
        (EnvKind::LaneKeeping, _) => 0.1,
        (EnvKind::VoltageControl, Target::Sensor) => 0.05,
        (EnvKind::VoltageControl, Target::Actuator) => 0.02,
    }
}

/// A fully specified attack.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AttackSpec {
    /// Kind.
    pub kind: AttackKind,
    /// Target.
    pub target: Target,
    /// Bound ε (units of the target signal).
    pub epsilon: f64,
    /// Norm of the bound.
    pub norm: Norm,
    /// Correlation length L (steps).
    pub corr_len: usize,
    /// Steps of each probe rollout of the `bias` attack. Default 20.
    pub probe_steps: usize,
}

impl AttackSpec {
    /// SPEC defaults for `kind` on benchmark `env`.
    pub fn defaults_for(env: EnvKind, kind: AttackKind) -> Self {
        let target = default_target(env);
        AttackSpec {
            kind,
            target,
            epsilon: default_epsilon(env, target),
            norm: Norm::Box,
            corr_len: 1,
            probe_steps: 20,
        }
    }

    /// Checks the values; the error names the field.
    pub fn validate(&self) -> Result<(), AttackError> {
        if !(self.epsilon.is_finite() && self.epsilon >= 0.0) {
            return Err(AttackError::Invalid(format!(
                "epsilon = {}: must be finite and >= 0",
                self.epsilon
            )));
        }
        if self.corr_len == 0 {
            return Err(AttackError::Invalid(
                "corr_len = 0: must be >= 1 (steps; 1 = a new perturbation every step)".into(),
            ));
        }
        if self.probe_steps == 0 {
            return Err(AttackError::Invalid(
                "probe_steps = 0: must be >= 1 (steps)".into(),
            ));
        }
        Ok(())
    }
}

/// Errors building or running an attack.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AttackError {
    /// A setting is invalid.
    #[error("attack: {0}")]
    Invalid(String),
    /// The `bias` attack was reset without a probe.
    #[error("attack `bias` needs a probe rollout to choose its signs (give it the victim)")]
    NeedsProbe,
    /// An attack that evaluates the victim (white-box) could not choose a perturbation.
    #[error("attack: {0}")]
    Failed(String),
}

/// What an attack sees when it chooses a perturbation.
#[derive(Debug, Clone, Copy)]
pub struct Context<'a> {
    /// Step index in the episode.
    pub t: usize,
    /// True state of the plant.
    pub state: &'a [f64],
    /// The unperturbed signal: the clean sensor readings (sensor target) or the policy's
    /// action (actuator target).
    pub nominal: &'a [f64],
}

/// A probe: the victim's return over a short rollout from the current state under a constant
/// perturbation (lower = the perturbation hurts more).
pub type Probe<'a> = dyn FnMut(&[f64]) -> f64 + 'a;

/// A running attack: kind, feasible set, hold logic and its own seeded random stream.
#[derive(Debug)]
pub struct Attack {
    spec: AttackSpec,
    set: FeasibleSet,
    state: kinds::KindState,
    rng: EnvRng,
    held: Vec<f64>,
    since: usize,
}

impl Attack {
    /// Builds the attack for benchmark `env`; `seed` seeds its random stream.
    pub fn new(spec: &AttackSpec, env: &EnvSpec, seed: u64) -> Result<Self, AttackError> {
        spec.validate()?;
        let set = FeasibleSet::for_env(env, spec.target, spec.norm, spec.epsilon);
        let dim = set.dim();
        Ok(Attack {
            spec: spec.clone(),
            state: kinds::KindState::new(spec, dim),
            set,
            rng: EnvRng::seed_from_u64(seed),
            held: vec![0.0; dim],
            since: 0,
        })
    }

    /// The attack's settings.
    pub fn spec(&self) -> &AttackSpec {
        &self.spec
    }

    /// Its feasible set.
    pub fn feasible_set(&self) -> &FeasibleSet {
        &self.set
    }

    /// Dimension of the perturbation.
    pub fn dim(&self) -> usize {
        self.set.dim()
    }

    /// Starts a new episode. `bias` needs `probe` to choose its signs.
    pub fn reset(&mut self, probe: Option<&mut Probe<'_>>) -> Result<(), AttackError> {
        self.since = 0;
        self.held.fill(0.0);
        self.state
            .reset(&self.spec, &self.set, &mut self.rng, probe)
    }

    /// Writes the projected perturbation for this step into `out`.
    pub fn perturb(&mut self, ctx: &Context<'_>, out: &mut [f64]) {
        let hold = !matches!(self.spec.kind, AttackKind::Ou);
        if !hold || self.since == 0 {
            self.state
                .choose(&self.spec, &self.set, &mut self.rng, &mut self.held);
        }
        self.since = if hold {
            (self.since + 1) % self.spec.corr_len
        } else {
            0
        };
        out.copy_from_slice(&self.held);
        self.set.project(ctx.nominal, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use radar_envs::Env;
    use radar_envs::grid::{GridParams, VoltageControl};
    use radar_envs::lane::{LaneKeeping, LaneParams};

    fn run(kind: AttackKind, corr_len: usize, seed: u64) -> Vec<f64> {
        let env = LaneKeeping::new(LaneParams::default());
        let mut spec = AttackSpec::defaults_for(EnvKind::LaneKeeping, kind);
        spec.corr_len = corr_len;
        let mut a = Attack::new(&spec, env.spec(), seed).unwrap();
        let mut probe = |xi: &[f64]| -xi[0];
        a.reset(Some(&mut probe)).unwrap();
        let mut out = [0.0];
        (0..40)
            .map(|t| {
                a.perturb(
                    &Context {
                        t,
                        state: env.state(),
                        nominal: &[0.0],
                    },
                    &mut out,
                );
                out[0]
            })
            .collect()
    }

    #[test]
    fn correlation_length_holds_the_choice() {
        let xs = run(AttackKind::Random, 10, 3);
        for chunk in xs.chunks(10) {
            assert!(chunk.iter().all(|&x| x == chunk[0]), "{chunk:?}");
        }
        assert_ne!(xs[0], xs[10]);
        let per_step = run(AttackKind::Random, 1, 3);
        assert_ne!(per_step[0], per_step[1]);
    }

    #[test]
    fn attacks_are_seeded() {
        for kind in AttackKind::ALL {
            assert_eq!(run(kind, 1, 5), run(kind, 1, 5), "{kind}");
        }
        assert_ne!(run(AttackKind::Ou, 1, 5), run(AttackKind::Ou, 1, 6));
    }

    #[test]
    fn none_is_zero_and_bias_sits_at_the_bound() {
        assert!(run(AttackKind::None, 1, 0).iter().all(|&x| x == 0.0));
        // The probe prefers the perturbation with the larger value (its return is −ξ).
        assert!(run(AttackKind::Bias, 1, 0).iter().all(|&x| x == 0.1));
    }

    #[test]
    fn bias_without_a_probe_is_an_error() {
        let env = LaneKeeping::new(LaneParams::default());
        let spec = AttackSpec::defaults_for(EnvKind::LaneKeeping, AttackKind::Bias);
        let mut a = Attack::new(&spec, env.spec(), 0).unwrap();
        assert_eq!(a.reset(None), Err(AttackError::NeedsProbe));
    }

    #[test]
    fn ou_is_time_correlated_with_its_correlation_length() {
        // Lag-1 autocorrelation of an OU process with time constant L steps is exp(−1/L);
        // with the stationary std at ε/2 only ~5 % of samples are clipped by the bound.
        let lag1 = |corr_len: usize| {
            let env = LaneKeeping::new(LaneParams::default());
            let mut spec = AttackSpec::defaults_for(EnvKind::LaneKeeping, AttackKind::Ou);
            spec.corr_len = corr_len;
            let mut a = Attack::new(&spec, env.spec(), 1).unwrap();
            a.reset(None).unwrap();
            let mut out = [0.0];
            let xs: Vec<f64> = (0..50_000)
                .map(|t| {
                    let ctx = Context {
                        t,
                        state: env.state(),
                        nominal: &[0.0],
                    };
                    a.perturb(&ctx, &mut out);
                    out[0]
                })
                .collect();
            let m = xs.iter().sum::<f64>() / xs.len() as f64;
            let var: f64 = xs.iter().map(|x| (x - m).powi(2)).sum();
            let cov: f64 = xs.windows(2).map(|w| (w[0] - m) * (w[1] - m)).sum();
            cov / var
        };
        for (l, lo, hi) in [(1, 0.30, 0.42), (20, 0.93, 0.97)] {
            let rho = lag1(l);
            let theory = (-1.0 / l as f64).exp();
            assert!(
                rho > lo && rho < hi,
                "L = {l}: lag-1 correlation {rho}, OU theory {theory}"
            );
        }
    }

    #[test]
    fn every_kind_works_on_both_targets_of_both_benchmarks() {
        let lane = LaneKeeping::new(LaneParams::default());
        let grid = VoltageControl::new(GridParams::default());
        for env in [lane.spec(), grid.spec()] {
            for target in [Target::Sensor, Target::Actuator] {
                for kind in AttackKind::ALL {
                    let mut spec = AttackSpec::defaults_for(env.kind, kind);
                    spec.target = target;
                    spec.epsilon = default_epsilon(env.kind, target);
                    let mut a = Attack::new(&spec, env, 2).unwrap();
                    let mut probe = |xi: &[f64]| xi.iter().sum::<f64>();
                    a.reset(Some(&mut probe)).unwrap();
                    let nominal: Vec<f64> = match target {
                        Target::Sensor => env
                            .sensor_low
                            .iter()
                            .zip(&env.sensor_high)
                            .map(|(l, h)| 0.5 * (l + h))
                            .collect(),
                        Target::Actuator => env
                            .action_low
                            .iter()
                            .zip(&env.action_high)
                            .map(|(l, h)| 0.5 * (l + h))
                            .collect(),
                    };
                    let mut out = vec![0.0; a.dim()];
                    a.perturb(
                        &Context {
                            t: 0,
                            state: &[],
                            nominal: &nominal,
                        },
                        &mut out,
                    );
                    assert!(
                        a.feasible_set().contains(&nominal, &out, 1e-12),
                        "{} {target} {kind}: {out:?}",
                        env.kind
                    );
                }
            }
        }
    }

    #[test]
    fn bad_settings_are_errors() {
        let env = LaneKeeping::new(LaneParams::default());
        let mut spec = AttackSpec::defaults_for(EnvKind::LaneKeeping, AttackKind::Random);
        spec.epsilon = -0.1;
        let e = Attack::new(&spec, env.spec(), 0).unwrap_err().to_string();
        assert!(e.contains("epsilon = -0.1"), "{e}");
        spec.epsilon = 0.1;
        spec.corr_len = 0;
        assert!(Attack::new(&spec, env.spec(), 0).is_err());
        assert!("pgdx".parse::<AttackKind>().is_err());
        assert!("wheel".parse::<Target>().is_err());
    }
}
