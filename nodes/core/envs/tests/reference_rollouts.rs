//! SPEC §1 against an independent implementation: the reference rollouts in `data/lane/` and
//! `data/grid/rollouts/` must be matched to 1e-6 (relative, divided by max(1, |value|)).

#![allow(
    clippy::unwrap_used,
    reason = "test helpers: a failed unwrap is a failed test"
)]

use std::path::{Path, PathBuf};

use radar_envs::EnvKind;
use radar_envs::rollout::rollout_csv;

fn data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data").join(rel)
}

fn parse_csv(text: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let mut lines = text.lines();
    let header = lines
        .next()
        .expect("header")
        .split(',')
        .map(String::from)
        .collect();
    let rows = lines
        .filter(|l| !l.is_empty())
        .map(|l| {
            l.split(',')
                .map(|x| x.parse::<f64>().expect("number"))
                .collect()
        })
        .collect();
    (header, rows)
}

fn compare(env: EnvKind, dir: &str, stems: &[&str], skip_cols: &[&str]) {
    for stem in stems {
        let scenario = std::fs::read_to_string(data(&format!("{dir}/{stem}.json"))).unwrap();
        let expected =
            std::fs::read_to_string(data(&format!("{dir}/{stem}.expected.csv"))).unwrap();
        let got = rollout_csv(env, &scenario).unwrap_or_else(|e| panic!("{stem}: {e}"));
        let (h_exp, r_exp) = parse_csv(&expected);
        let (h_got, r_got) = parse_csv(&got);
        assert_eq!(h_got, h_exp, "{stem}: header");
        assert_eq!(r_got.len(), r_exp.len(), "{stem}: rows");
        let mut worst = 0.0f64;
        for (k, (a, b)) in r_got.iter().zip(&r_exp).enumerate() {
            for (j, (x, y)) in a.iter().zip(b).enumerate() {
                if skip_cols.contains(&h_exp[j].as_str()) {
                    continue;
                }
                let err = (x - y).abs() / y.abs().max(1.0);
                worst = worst.max(err);
                assert!(
                    err <= 1e-6,
                    "{stem} step {k} column {}: got {x}, expected {y} (rel err {err:e})",
                    h_exp[j]
                );
            }
        }
        eprintln!("{stem}: worst relative error {worst:e}");
    }
}

#[test]
fn lane_keeping_matches_the_reference_rollouts() {
    compare(
        EnvKind::LaneKeeping,
        "lane",
        &[
            "public00", "public01", "public02", "public03", "public04", "public05",
        ],
        &[],
    );
}

#[test]
fn voltage_control_matches_the_reference_rollouts() {
    compare(
        EnvKind::VoltageControl,
        "grid/rollouts",
        &["public00", "public01", "public02"],
        &[],
    );
}

#[test]
fn malformed_scenarios_are_errors_not_panics() {
    let cases = [
        (EnvKind::LaneKeeping, "{", "EOF"),
        (
            EnvKind::LaneKeeping,
            r#"{"init": {"e_y": 0}, "actions": []}"#,
            "init",
        ),
        (
            EnvKind::LaneKeeping,
            r#"{"init": {"e_y":0,"e_psi":0,"v_x":20,"v_y":0,"r":0,"delta":0}, "actions": [0, 0], "actuator_perturbation": [0]}"#,
            "expected 2 entries",
        ),
        (
            EnvKind::LaneKeeping,
            r#"{"init": {"e_y":0,"e_psi":0,"v_x":20,"v_y":0,"r":0,"delta":0}, "actions": [0], "typo": 1}"#,
            "unknown field `typo`",
        ),
        (
            EnvKind::VoltageControl,
            r#"{"profile": "realistic_000_d01.csv", "setpoints": [[1,1,1,1,1]]}"#,
            "expected 6 values, got 5",
        ),
        (
            EnvKind::VoltageControl,
            r#"{"profile": "no_such_day", "setpoints": [[1,1,1,1,1,1]]}"#,
            "no_such_day",
        ),
        (
            EnvKind::VoltageControl,
            r#"{"profile": "realistic_000_d01.csv", "load_scale": -1, "setpoints": []}"#,
            "load_scale",
        ),
    ];
    for (env, json, needle) in cases {
        let e = rollout_csv(env, json).unwrap_err().to_string();
        assert!(e.contains(needle), "{json}: {e}");
    }
}
