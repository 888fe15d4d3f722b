//! `params/attacks/*.yaml`: an attack as a ROS 2 parameter file.

use radar_envs::EnvKind;
use radar_envs::params::{Validate, Violation};
use serde::{Deserialize, Serialize};

use crate::{AttackKind, AttackSpec, Norm, Target, default_epsilon, default_target};

/// The literal `default`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DefaultTag {
    /// Take the benchmark's default.
    Default,
}

/// A value, or `default` for the benchmark's default.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum OrDefault<T> {
    /// The benchmark's default.
    Default(DefaultTag),
    /// An explicit value.
    Value(T),
}

impl<T> Default for OrDefault<T> {
    fn default() -> Self {
        OrDefault::Default(DefaultTag::Default)
    }
}

/// An attack parameter file; `resolve` fills the benchmark defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AttackParams {
    /// Kind: none, random, bias or ou.
    pub kind: AttackKind,
    /// Target, or `default` (lane: actuator, grid: sensor).
    pub target: OrDefault<Target>,
    /// Bound ε, or `default`.
    pub epsilon: OrDefault<f64>,
    /// Norm of the bound.
    pub norm: Norm,
    /// Correlation length L (steps).
    pub corr_len: usize,
    /// Probe rollout length of `bias` (steps).
    pub probe_steps: usize,
}

impl Default for AttackParams {
    fn default() -> Self {
        AttackParams {
            kind: AttackKind::None,
            target: OrDefault::default(),
            epsilon: OrDefault::default(),
            norm: Norm::Box,
            corr_len: 1,
            probe_steps: 20,
        }
    }
}

impl AttackParams {
    /// The attack on benchmark `env`.
    pub fn resolve(&self, env: EnvKind) -> AttackSpec {
        let target = match self.target {
            OrDefault::Value(t) => t,
            OrDefault::Default(_) => default_target(env),
        };
        AttackSpec {
            kind: self.kind,
            target,
            epsilon: match self.epsilon {
                OrDefault::Value(e) => e,
                OrDefault::Default(_) => default_epsilon(env, target),
            },
            norm: self.norm,
            corr_len: self.corr_len,
            probe_steps: self.probe_steps,
        }
    }
}

impl Validate for AttackParams {
    fn validate(&self) -> Result<(), Violation> {
        if let OrDefault::Value(e) = self.epsilon
            && !(e.is_finite() && e >= 0.0)
        {
            return Err(Violation {
                path: "epsilon".into(),
                value: e.to_string(),
                rule: "must be finite and >= 0 (or `default`)".into(),
            });
        }
        if self.corr_len == 0 {
            return Err(Violation {
                path: "corr_len".into(),
                value: "0".into(),
                rule: "must be >= 1 (steps)".into(),
            });
        }
        if self.probe_steps == 0 {
            return Err(Violation {
                path: "probe_steps".into(),
                value: "0".into(),
                rule: "must be >= 1 (steps)".into(),
            });
        }
        Ok(())
    }
}
