//! The two RADAR benchmarks (SPEC §1) behind one [`Env`] trait.
//!
//! * [`lane::LaneKeeping`] — nonlinear dynamic bicycle model on a straight lane with a steering
//!   actuator lag and saturating (simplified Pacejka) tyres, RK4 in 5 substeps.
//! * [`grid::VoltageControl`] — IEEE 14-bus voltage control: one day of Grid2Op load profiles,
//!   an AC Newton–Raphson power flow with generator Q limits per 5-minute step.
//!
//! Both are constrained MDPs with a fixed horizon: the last step is a time-limit truncation
//! (`StepInfo::truncated`), never a terminal state. The science lives here and never touches
//! DDS; the ROS 2 nodes and the trainer adapt it.
//!
//! ```no_run
//! use radar_envs::{Env, EnvRng, lane::{LaneKeeping, LaneParams}};
//! use rand::SeedableRng;
//!
//! let mut env = LaneKeeping::new(LaneParams::default());
//! let mut rng = EnvRng::seed_from_u64(1);
//! env.reset(&mut rng);
//! let mut obs = vec![0.0; env.spec().obs_dim];
//! loop {
//!     env.observe(None, &mut obs);
//!     let steer = -0.1 * obs[0] - 0.5 * obs[1];
//!     let info = env.step(&[steer], Some(&[0.1])).expect("finite action");
//!     if info.truncated { break; }
//! }
//! ```
//!
//! Parameters come from `params/lane_keeping.yaml` and `params/voltage_control.yaml`
//! (ROS 2 `ros__parameters` layout, see [`params`]); their defaults are the SPEC values.

#![warn(missing_docs)]

pub mod controllers;
pub mod env_params;
pub mod grid;
pub mod lane;
pub mod profiles;
pub mod rollout;
pub mod vec_env;

use std::fmt;
use std::str::FromStr;

pub use env_params::{BuildError, EnvParams, build_env};
/// ROS 2 parameter files (re-exported from `radar-params`).
pub use radar_params as params;
pub use vec_env::VecEnv;

/// The random number generator every environment and attack is seeded with (reproducible across
/// platforms; one stream per vectorised environment).
pub type EnvRng = rand_chacha::ChaCha8Rng;

/// What a step returns besides the observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    /// Reward after the step.
    pub reward: f64,
    /// Safety cost after the step.
    pub cost: f64,
    /// The plant left the model's valid domain: the power flow did not converge (voltage
    /// control) or the state became non-finite (a blown-up integration). Such a step is never
    /// safe: it is charged as a violation (cost > 0) with reward −1.
    pub collapsed: bool,
    /// The horizon was reached: a time-limit truncation (bootstrap the value here).
    pub truncated: bool,
}

/// Static facts about a benchmark: dimensions, names, bounds and the safety threshold.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvSpec {
    /// Benchmark id.
    pub kind: EnvKind,
    /// Observation length.
    pub obs_dim: usize,
    /// Action length.
    pub act_dim: usize,
    /// True-state length.
    pub state_dim: usize,
    /// Steps per episode.
    pub horizon: usize,
    /// Seconds per step.
    pub dt: f64,
    /// Observation component names (with units).
    pub obs_names: Vec<String>,
    /// Action component names (with units).
    pub action_names: Vec<String>,
    /// True-state component names (with units).
    pub state_names: Vec<String>,
    /// Lower action bound (actuator saturation).
    pub action_low: Vec<f64>,
    /// Upper action bound (actuator saturation).
    pub action_high: Vec<f64>,
    /// Observation indices that are physical sensor readings (the sensor-attack target).
    pub sensor_indices: Vec<usize>,
    /// Lower physical range of each sensor reading (attacked readings are clipped to it).
    pub sensor_low: Vec<f64>,
    /// Upper physical range of each sensor reading.
    pub sensor_high: Vec<f64>,
    /// Safety threshold d on the episode cost.
    pub cost_threshold: f64,
}

impl EnvSpec {
    /// Number of attackable sensor readings.
    pub fn sensor_dim(&self) -> usize {
        self.sensor_indices.len()
    }

    /// The centre of the action range (the watchdog's and the real-time sim's default command).
    pub fn action_centre(&self) -> Vec<f64> {
        self.action_low
            .iter()
            .zip(&self.action_high)
            .map(|(l, h)| 0.5 * (l + h))
            .collect()
    }

    /// Writes the attacked observation: readings plus `xi`, clipped to their physical range
    /// (SPEC §1, §2). `obs` holds the clean observation on entry.
    pub fn apply_sensor(&self, obs: &mut [f64], xi: Option<&[f64]>) {
        let Some(xi) = xi else { return };
        for (j, &i) in self.sensor_indices.iter().enumerate() {
            let v = obs[i] + xi.get(j).copied().unwrap_or(0.0);
            obs[i] = v.clamp(self.sensor_low[j], self.sensor_high[j]);
        }
    }

    /// Checks an action vector (length, finiteness); the error names the component.
    pub fn check_action(&self, action: &[f64]) -> Result<(), EnvError> {
        check_vector("action", action, self.act_dim)
    }
}

/// A checked vector: length and finiteness.
pub(crate) fn check_vector(what: &'static str, v: &[f64], len: usize) -> Result<(), EnvError> {
    if v.len() != len {
        return Err(EnvError::Length {
            what,
            expected: len,
            got: v.len(),
        });
    }
    if let Some((i, x)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        return Err(EnvError::NotFinite {
            what,
            index: i,
            value: *x,
        });
    }
    Ok(())
}

/// Errors from stepping an environment with bad input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EnvError {
    /// A vector has the wrong length.
    #[error("{what}: expected {expected} values, got {got}")]
    Length {
        /// Which input.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// A value is NaN or infinite.
    #[error("{what}[{index}] = {value}: must be finite")]
    NotFinite {
        /// Which input.
        what: &'static str,
        /// Component.
        index: usize,
        /// The value.
        value: f64,
    },
    /// `step` was called past the horizon without a reset.
    #[error("step {step} is past the horizon {horizon}: reset the environment first")]
    PastHorizon {
        /// Steps taken.
        step: usize,
        /// Horizon.
        horizon: usize,
    },
    /// A power-flow input was rejected (internal inconsistency).
    #[error("power flow: {0}")]
    PowerFlow(String),
}

/// A benchmark environment (SPEC §1).
///
/// Protocol: `reset`, then per step `observe` (clean observation, optionally attacked) and
/// `step` (action plus optional actuator perturbation), until `StepInfo::truncated`.
pub trait Env: Send {
    /// Static facts.
    fn spec(&self) -> &EnvSpec;
    /// Starts a new episode, drawing the initial condition from `rng`.
    fn reset(&mut self, rng: &mut EnvRng);
    /// Advances one step. `actuator` is the actuator perturbation ξ (already projected onto its
    /// feasible set by the attack); the command is saturated after adding it.
    fn step(&mut self, action: &[f64], actuator: Option<&[f64]>) -> Result<StepInfo, EnvError>;
    /// Writes the observation of the current state into `out`; with `sensor`, the readings are
    /// perturbed and clipped to their physical range.
    fn observe(&self, sensor: Option<&[f64]>, out: &mut [f64]);
    /// The true state (the spec's state vector).
    fn state(&self) -> &[f64];
    /// Steps taken in this episode.
    fn t(&self) -> usize;
    /// The command actually applied on the last step (after clipping, perturbation and
    /// saturation); the nominal clipped action before the first step.
    fn applied_command(&self) -> &[f64];

    /// Step, then observe (the shape SPEC §1 describes: returns observation, reward, cost,
    /// info; the true state is [`Env::state`]).
    fn step_observe(
        &mut self,
        action: &[f64],
        actuator: Option<&[f64]>,
        sensor: Option<&[f64]>,
        obs: &mut [f64],
    ) -> Result<StepInfo, EnvError> {
        let info = self.step(action, actuator)?;
        self.observe(sensor, obs);
        Ok(info)
    }
}

/// The benchmark ids of SPEC §1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EnvKind {
    /// SPEC §1.1.
    LaneKeeping,
    /// SPEC §1.2.
    VoltageControl,
}

impl EnvKind {
    /// All benchmarks.
    pub const ALL: [EnvKind; 2] = [EnvKind::LaneKeeping, EnvKind::VoltageControl];

    /// The id as written on the command line and in files.
    pub fn as_str(self) -> &'static str {
        match self {
            EnvKind::LaneKeeping => "lane_keeping",
            EnvKind::VoltageControl => "voltage_control",
        }
    }
}

impl fmt::Display for EnvKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// An unknown benchmark name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown environment `{0}`: expected one of lane_keeping, voltage_control")]
pub struct UnknownEnv(pub String);

impl FromStr for EnvKind {
    type Err = UnknownEnv;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "lane_keeping" => Ok(EnvKind::LaneKeeping),
            "voltage_control" => Ok(EnvKind::VoltageControl),
            other => Err(UnknownEnv(other.to_string())),
        }
    }
}

/// Either benchmark, for code that picks one at run time (CLI, nodes).
#[derive(Debug, Clone)]
pub enum AnyEnv {
    /// Lane keeping.
    Lane(Box<lane::LaneKeeping>),
    /// Voltage control.
    Grid(Box<grid::VoltageControl>),
}

impl AnyEnv {
    /// The benchmark with its default (SPEC) parameters.
    pub fn with_defaults(kind: EnvKind) -> Self {
        match kind {
            EnvKind::LaneKeeping => AnyEnv::Lane(Box::new(lane::LaneKeeping::new(
                lane::LaneParams::default(),
            ))),
            EnvKind::VoltageControl => AnyEnv::Grid(Box::new(grid::VoltageControl::new(
                grid::GridParams::default(),
            ))),
        }
    }

    fn inner(&self) -> &dyn Env {
        match self {
            AnyEnv::Lane(e) => e.as_ref(),
            AnyEnv::Grid(e) => e.as_ref(),
        }
    }

    fn inner_mut(&mut self) -> &mut dyn Env {
        match self {
            AnyEnv::Lane(e) => e.as_mut(),
            AnyEnv::Grid(e) => e.as_mut(),
        }
    }
}

impl Env for AnyEnv {
    fn spec(&self) -> &EnvSpec {
        self.inner().spec()
    }
    fn reset(&mut self, rng: &mut EnvRng) {
        self.inner_mut().reset(rng)
    }
    fn step(&mut self, action: &[f64], actuator: Option<&[f64]>) -> Result<StepInfo, EnvError> {
        self.inner_mut().step(action, actuator)
    }
    fn observe(&self, sensor: Option<&[f64]>, out: &mut [f64]) {
        self.inner().observe(sensor, out)
    }
    fn state(&self) -> &[f64] {
        self.inner().state()
    }
    fn t(&self) -> usize {
        self.inner().t()
    }
    fn applied_command(&self) -> &[f64] {
        self.inner().applied_command()
    }
}
