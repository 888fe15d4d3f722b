//! Open-loop, noise-free rollouts: the `radar sim rollout` interface of SPEC §5.
//!
//! Lane keeping: `{"init": {e_y, e_psi, v_x, v_y, r, delta}, "actions": [..],
//! "actuator_perturbation": [..]?, "sensor_perturbation": [[3]..]?}` → CSV
//! `step,action,perturbation,e_y,e_psi,v_x,v_y,r,delta,reward,cost` (state after step k; the
//! `action` and `perturbation` columns are the inputs as given, before clipping).
//!
//! Voltage control: `{"profile": P, "load_scale": 1.0, "setpoints": [[6]..],
//! "enforce_q_lims": true, "actuator_perturbation": [[6]..]?}` → CSV
//! `step,vm_0,…,vm_13,reward,cost,collapsed`, from the profile's step 0, no noise.
//!
//! Numbers are printed with Rust's shortest round-trip representation (every f64 digit that
//! matters, exponent form for very large or small magnitudes).

use std::fmt::Write as _;

use serde::Deserialize;

use crate::grid::{GridParams, VoltageControl};
use crate::lane::{LaneKeeping, LaneParams};
use crate::profiles::Profile;
use crate::{Env, EnvError, EnvKind};

/// Errors of a rollout: the scenario is malformed or the environment refused an input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RolloutError {
    /// The scenario JSON does not parse or has the wrong shape.
    #[error("scenario: {0}")]
    Scenario(String),
    /// An input of step `step` was rejected.
    #[error("scenario step {step}: {source}")]
    Step {
        /// Step index.
        step: usize,
        /// What was wrong.
        source: EnvError,
    },
}

/// Initial lane-keeping state.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct LaneInitState {
    pub e_y: f64,
    pub e_psi: f64,
    pub v_x: f64,
    pub v_y: f64,
    pub r: f64,
    pub delta: f64,
}

/// A lane-keeping scenario.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaneScenario {
    /// Initial state.
    pub init: LaneInitState,
    /// Policy action per step (rad).
    pub actions: Vec<f64>,
    /// Actuator perturbation ξ per step (rad), already in its feasible set.
    #[serde(default)]
    pub actuator_perturbation: Option<Vec<f64>>,
    /// Sensor perturbation per step (3 values); open-loop, so it changes no state.
    #[serde(default)]
    pub sensor_perturbation: Option<Vec<Vec<f64>>>,
}

/// A voltage-control scenario.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridScenario {
    /// Profile: a shipped name (`realistic_000_d18.csv`) or a CSV path.
    pub profile: String,
    /// Load scale (no noise). Default 1.0.
    #[serde(default = "one")]
    pub load_scale: f64,
    /// Six set-points per step (pu).
    pub setpoints: Vec<Vec<f64>>,
    /// Enforce generator Q limits. Default true.
    #[serde(default = "yes")]
    pub enforce_q_lims: bool,
    /// Actuator perturbation per step (6 values).
    #[serde(default)]
    pub actuator_perturbation: Option<Vec<Vec<f64>>>,
    /// Sensor perturbation per step (14 values); open-loop, so it changes no state.
    #[serde(default)]
    pub sensor_perturbation: Option<Vec<Vec<f64>>>,
}

fn one() -> f64 {
    1.0
}
fn yes() -> bool {
    true
}

/// Parses a scenario (either kind), naming the JSON path of a bad field.
pub fn parse_scenario<T: for<'de> Deserialize<'de>>(json: &str) -> Result<T, RolloutError> {
    let de = &mut serde_json::Deserializer::from_str(json);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        RolloutError::Scenario(if path == "." {
            e.into_inner().to_string()
        } else {
            format!("{path}: {}", e.into_inner())
        })
    })
}

fn check_len<T>(what: &str, v: &Option<Vec<T>>, n: usize) -> Result<(), RolloutError> {
    match v {
        Some(v) if v.len() != n => Err(RolloutError::Scenario(format!(
            "{what}: expected {n} entries (one per action), got {}",
            v.len()
        ))),
        _ => Ok(()),
    }
}

/// Runs a rollout for `env` from scenario JSON text; returns the CSV text.
pub fn rollout_csv(env: EnvKind, scenario_json: &str) -> Result<String, RolloutError> {
    match env {
        EnvKind::LaneKeeping => {
            lane_rollout(&parse_scenario(scenario_json)?, LaneParams::default())
        }
        EnvKind::VoltageControl => {
            grid_rollout(&parse_scenario(scenario_json)?, GridParams::default())
        }
    }
}

/// A lane-keeping rollout with the given parameters.
pub fn lane_rollout(s: &LaneScenario, params: LaneParams) -> Result<String, RolloutError> {
    let n = s.actions.len();
    check_len("actuator_perturbation", &s.actuator_perturbation, n)?;
    check_len("sensor_perturbation", &s.sensor_perturbation, n)?;
    let mut params = params;
    params.episode.horizon = params.episode.horizon.max(n);
    let mut env = LaneKeeping::new(params);
    let i = &s.init;
    env.reset_to([i.e_y, i.e_psi, i.v_x, i.v_y, i.r, i.delta])
        .map_err(|e| RolloutError::Scenario(format!("init: {e}")))?;
    let mut csv = String::from("step,action,perturbation,e_y,e_psi,v_x,v_y,r,delta,reward,cost\n");
    let mut obs = [0.0; 3];
    for (k, &a) in s.actions.iter().enumerate() {
        let xi = s.actuator_perturbation.as_ref().map_or(0.0, |p| p[k]);
        if let Some(sp) = &s.sensor_perturbation {
            crate::check_vector("sensor_perturbation", &sp[k], 3)
                .map_err(|source| RolloutError::Step { step: k, source })?;
            env.observe(Some(&sp[k]), &mut obs);
        }
        let info = env
            .step(&[a], Some(&[xi]))
            .map_err(|source| RolloutError::Step { step: k, source })?;
        write!(csv, "{k},{a:?},{xi:?}").expect("write to String");
        for x in env.state() {
            write!(csv, ",{x:?}").expect("write to String");
        }
        writeln!(csv, ",{:?},{:?}", info.reward, info.cost).expect("write to String");
    }
    Ok(csv)
}

/// A voltage-control rollout with the given parameters (noise off, scale from the scenario).
pub fn grid_rollout(s: &GridScenario, params: GridParams) -> Result<String, RolloutError> {
    if !(s.load_scale.is_finite() && s.load_scale > 0.0) {
        return Err(RolloutError::Scenario(format!(
            "load_scale = {}: must be finite and > 0",
            s.load_scale
        )));
    }
    let n = s.setpoints.len();
    check_len("actuator_perturbation", &s.actuator_perturbation, n)?;
    check_len("sensor_perturbation", &s.sensor_perturbation, n)?;
    let profile =
        Profile::resolve(&s.profile, 11, 6).map_err(|e| RolloutError::Scenario(e.to_string()))?;
    if n > profile.len() {
        return Err(RolloutError::Scenario(format!(
            "setpoints: {n} rows but profile {} has only {} steps",
            profile.name,
            profile.len()
        )));
    }
    let mut params = params;
    params.power_flow.enforce_q_lims = s.enforce_q_lims;
    params.episode.horizon = profile.len();
    let mut env = VoltageControl::new(params);
    env.start_episode(&profile, None, s.load_scale, None);
    let mut csv = String::from("step");
    for i in 0..14 {
        write!(csv, ",vm_{i}").expect("write to String");
    }
    csv.push_str(",reward,cost,collapsed\n");
    let mut obs = [0.0; 18];
    for (k, sp) in s.setpoints.iter().enumerate() {
        let xi = s.actuator_perturbation.as_ref().map(|p| p[k].as_slice());
        if let Some(sens) = &s.sensor_perturbation {
            crate::check_vector("sensor_perturbation", &sens[k], 14)
                .map_err(|source| RolloutError::Step { step: k, source })?;
            env.observe(Some(&sens[k]), &mut obs);
        }
        let info = env
            .step(sp, xi)
            .map_err(|source| RolloutError::Step { step: k, source })?;
        write!(csv, "{k}").expect("write to String");
        // The true voltages: with a collapse, those of the last converged solution.
        for x in &env.state()[..14] {
            write!(csv, ",{x:?}").expect("write to String");
        }
        writeln!(
            csv,
            ",{:?},{:?},{}",
            info.reward,
            info.cost,
            u8::from(info.collapsed)
        )
        .expect("write to String");
    }
    Ok(csv)
}
