//! The benchmark parameters of a run and building an environment from them: the one place
//! that turns "a benchmark name and an optional ROS 2 parameters file" into an [`AnyEnv`], for
//! the trainer, the CLI and every node.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::grid::{GridParams, VoltageControl};
use crate::lane::{LaneKeeping, LaneParams};
use crate::profiles::DaySet;
use crate::{AnyEnv, EnvKind};

/// The benchmark parameters of a run (tagged by `env` when serialised, as in a run's
/// `config.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "env", rename_all = "snake_case")]
pub enum EnvParams {
    /// Lane keeping.
    LaneKeeping(LaneParams),
    /// Voltage control.
    VoltageControl(GridParams),
}

/// Why an environment could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BuildError {
    /// The benchmark name is not one of [`EnvKind::ALL`].
    #[error("parameter env = `{value}`: {reason}")]
    UnknownEnv {
        /// The name as given.
        value: String,
        /// What is accepted.
        reason: String,
    },
    /// The parameters file is unreadable, malformed or out of range (names file, key, value).
    #[error(transparent)]
    Params(#[from] radar_params::ParamError),
}

impl EnvParams {
    /// SPEC defaults for a benchmark.
    pub fn defaults(kind: EnvKind) -> Self {
        match kind {
            EnvKind::LaneKeeping => EnvParams::LaneKeeping(LaneParams::default()),
            EnvKind::VoltageControl => EnvParams::VoltageControl(GridParams::default()),
        }
    }

    /// The parameters of benchmark `kind`: read from the ROS 2 parameters file `file`
    /// (validated), or the SPEC defaults when there is none.
    pub fn load(kind: EnvKind, file: Option<&Path>) -> Result<Self, radar_params::ParamError> {
        Ok(match (kind, file) {
            (kind, None) => EnvParams::defaults(kind),
            (EnvKind::LaneKeeping, Some(p)) => {
                EnvParams::LaneKeeping(radar_params::load_ros_yaml(p)?)
            }
            (EnvKind::VoltageControl, Some(p)) => {
                EnvParams::VoltageControl(radar_params::load_ros_yaml(p)?)
            }
        })
    }

    /// The benchmark.
    pub fn kind(&self) -> EnvKind {
        match self {
            EnvParams::LaneKeeping(_) => EnvKind::LaneKeeping,
            EnvParams::VoltageControl(_) => EnvKind::VoltageControl,
        }
    }

    /// A new environment; `eval` selects the grid's evaluation days (training days otherwise).
    pub fn make(&self, eval: bool) -> AnyEnv {
        match self {
            EnvParams::LaneKeeping(p) => AnyEnv::Lane(Box::new(LaneKeeping::new(p.clone()))),
            EnvParams::VoltageControl(p) => {
                let mut p = p.clone();
                p.episode.days = if eval { DaySet::Eval } else { DaySet::Train };
                AnyEnv::Grid(Box::new(VoltageControl::new(p)))
            }
        }
    }
}

/// Builds benchmark `env` (`lane_keeping` or `voltage_control`) for evaluation, with the
/// parameters file `params_file` (a ROS 2 parameters file of the benchmark; `""` = SPEC
/// defaults). Voltage control runs on its evaluation days, as every evaluation does. This is
/// what the nodes' `env` / `env_params` parameters mean.
pub fn build_env(env: &str, params_file: &str) -> Result<AnyEnv, BuildError> {
    let kind: EnvKind = env.parse().map_err(|e| BuildError::UnknownEnv {
        value: env.into(),
        reason: format!("{e}"),
    })?;
    let file = (!params_file.is_empty()).then(|| Path::new(params_file));
    Ok(EnvParams::load(kind, file)?.make(true))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Env;

    #[test]
    fn build_env_names_the_bad_benchmark_and_the_bad_file() {
        let e = build_env("cart_pole", "").unwrap_err();
        assert!(e.to_string().contains("env = `cart_pole`"), "{e}");
        let e = build_env("lane_keeping", "/no/such/params.yaml").unwrap_err();
        assert!(e.to_string().contains("/no/such/params.yaml"), "{e}");
    }

    #[test]
    fn build_env_evaluates_the_grid_on_its_evaluation_days() {
        let AnyEnv::Grid(g) = build_env("voltage_control", "").expect("grid") else {
            panic!("not the grid")
        };
        assert_eq!(g.params().episode.days, DaySet::Eval);
        let lane = build_env("lane_keeping", "").expect("lane");
        assert_eq!(lane.spec().kind, EnvKind::LaneKeeping);
        assert_eq!(
            EnvParams::load(EnvKind::VoltageControl, None).expect("defaults"),
            EnvParams::defaults(EnvKind::VoltageControl)
        );
    }
}
