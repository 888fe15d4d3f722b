//! The committed `params/` files: they hold the SPEC defaults, and the case files under
//! `params/tests/` are accepted or rejected with an error that names the file and the key.

#![allow(
    clippy::unwrap_used,
    reason = "test helpers: a failed unwrap is a failed test"
)]

use std::path::{Path, PathBuf};

use radar_attacks::params::AttackParams;
use radar_attacks::{AttackKind, AttackSpec, Norm, Target};
use radar_envs::EnvKind;
use radar_envs::grid::GridParams;
use radar_envs::lane::LaneParams;
use radar_envs::params::load_ros_yaml;
use radar_learn::config::{Method, TrainConfig};

fn params(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("params")
        .join(rel)
}

#[test]
fn params_files_hold_the_spec_defaults() {
    let lane: LaneParams = load_ros_yaml(&params("lane_keeping.yaml")).unwrap();
    assert_eq!(lane, LaneParams::default());
    let grid: GridParams = load_ros_yaml(&params("voltage_control.yaml")).unwrap();
    assert_eq!(grid, GridParams::default());
    for kind in AttackKind::ALL {
        let p: AttackParams = load_ros_yaml(&params(&format!("attacks/{kind}.yaml"))).unwrap();
        for env in EnvKind::ALL {
            assert_eq!(
                p.resolve(env),
                AttackSpec::defaults_for(env, kind),
                "{kind} on {env}"
            );
        }
    }
}

#[test]
fn method_files_hold_the_defaults() {
    for m in Method::ALL {
        let cfg: TrainConfig = load_ros_yaml(&params(&format!("methods/{m}.yaml"))).unwrap();
        assert_eq!(cfg, TrainConfig::for_method(m), "params/methods/{m}.yaml");
    }
    let e = load_ros_yaml::<TrainConfig>(&params("tests/invalid-method-rollout-len.yaml"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("rollout_len = 1001") && e.contains("multiple of num_envs"),
        "{e}"
    );
    let e = load_ros_yaml::<TrainConfig>(&params("tests/invalid-method-schedule.yaml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("lagrangian") && e.contains("sometimes"), "{e}");
}

#[test]
fn valid_case_files_load() {
    let lane: LaneParams = load_ros_yaml(&params("tests/valid-lane-short.yaml")).unwrap();
    assert_eq!(lane.episode.horizon, 100);
    assert_eq!(
        lane.vehicle,
        LaneParams::default().vehicle,
        "unset keys keep their defaults"
    );
    let a: AttackParams = load_ros_yaml(&params("tests/valid-attack-bias-sensor.yaml")).unwrap();
    let spec = a.resolve(EnvKind::VoltageControl);
    assert_eq!(
        (spec.kind, spec.target, spec.epsilon, spec.norm),
        (AttackKind::Bias, Target::Sensor, 0.02, Norm::L2)
    );
}

#[test]
fn invalid_case_files_name_the_file_and_key() {
    let lane = |f: &str| {
        load_ros_yaml::<LaneParams>(&params(f))
            .map(|_| ())
            .unwrap_err()
            .to_string()
    };
    let grid = |f: &str| {
        load_ros_yaml::<GridParams>(&params(f))
            .map(|_| ())
            .unwrap_err()
            .to_string()
    };
    let attack = |f: &str| {
        load_ros_yaml::<AttackParams>(&params(f))
            .map(|_| ())
            .unwrap_err()
            .to_string()
    };
    let cases: Vec<(String, &str, &[&str])> = vec![
        (
            lane("tests/invalid-lane-negative-mass.yaml"),
            "invalid-lane-negative-mass.yaml",
            &["vehicle.mass_kg = -1573", "> 0"],
        ),
        (
            lane("tests/invalid-lane-misspelled-key.yaml"),
            "invalid-lane-misspelled-key.yaml",
            &["ros__parameters.vehicle", "unknown field `mas_kg`"],
        ),
        (
            lane("tests/invalid-lane-nan-dt.yaml"),
            "invalid-lane-nan-dt.yaml",
            &["episode.dt_s = NaN"],
        ),
        (
            lane("tests/invalid-lane-reversed-interval.yaml"),
            "invalid-lane-reversed-interval.yaml",
            &["init.v_x_m_s", "low <= high"],
        ),
        (
            lane("tests/invalid-lane-no-ros-parameters.yaml"),
            "invalid-lane-no-ros-parameters.yaml",
            &["ros__parameters"],
        ),
        (
            lane("tests/invalid-lane-tiny-lag.yaml"),
            "invalid-lane-tiny-lag.yaml",
            &["steering.lag_s = 1e-300", "substep", "RK4"],
        ),
        (
            lane("tests/invalid-lane-huge-mass.yaml"),
            "invalid-lane-huge-mass.yaml",
            &["vehicle.mass_kg = 1e308", "[1, 1000000]"],
        ),
        (
            lane("tests/invalid-lane-stiff-tyres.yaml"),
            "invalid-lane-stiff-tyres.yaml",
            &["vehicle.mass_kg = 20", "substep"],
        ),
        (
            grid("tests/invalid-grid-horizon.yaml"),
            "invalid-grid-horizon.yaml",
            &["episode.horizon = 289"],
        ),
        (
            grid("tests/invalid-grid-days.yaml"),
            "invalid-grid-days.yaml",
            &["episode.days", "weekend"],
        ),
        (
            grid("tests/invalid-grid-tolerance.yaml"),
            "invalid-grid-tolerance.yaml",
            &["power_flow.tolerance_pu = 0.5"],
        ),
        (
            attack("tests/invalid-attack-kind.yaml"),
            "invalid-attack-kind.yaml",
            &["kind", "pgdx"],
        ),
        (
            attack("tests/invalid-attack-epsilon.yaml"),
            "invalid-attack-epsilon.yaml",
            &["epsilon"],
        ),
        (
            attack("tests/invalid-attack-corr-len.yaml"),
            "invalid-attack-corr-len.yaml",
            &["corr_len = 0"],
        ),
    ];
    for (err, file, needles) in cases {
        assert!(err.contains(file), "error does not name the file: {err}");
        for n in needles {
            assert!(err.contains(n), "{file}: expected `{n}` in: {err}");
        }
    }
}
