//! The batch interface (`radar grid solve`): the reference file in, the documented schema out.

// Test helpers are test code too (clippy.toml allows unwrap in tests, but only sees #[test] fns).
#![allow(clippy::unwrap_used)]

use radar_powerflow::cases::{CaseInput, CaseInputs, parse_cases, solutions_to_json};
use radar_powerflow::{CasesError, Network, Solver, solve_cases, solve_cases_json};
use serde_json::{Value, json};

const REFERENCE: &str = include_str!("../data/reference_public.json");

fn reference() -> Value {
    serde_json::from_str(REFERENCE).unwrap()
}

fn with(edit: impl FnOnce(&mut Value)) -> String {
    let mut v = reference();
    edit(&mut v);
    serde_json::to_string(&v).unwrap()
}

#[test]
fn reference_file_round_trips_within_tolerance() {
    let out: Value = serde_json::from_str(&solve_cases_json(REFERENCE).unwrap()).unwrap();
    let root = out.as_object().unwrap();
    assert_eq!(root.keys().collect::<Vec<_>>(), ["cases"]);
    let reference = reference();
    let want = reference["cases"].as_array().unwrap();
    let got = out["cases"].as_array().unwrap();
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(want) {
        let mut keys: Vec<&String> = g.as_object().unwrap().keys().collect();
        keys.sort();
        assert_eq!(
            keys,
            [
                "converged",
                "id",
                "iterations",
                "qg_mvar",
                "va_deg",
                "vm_pu"
            ]
        );
        let id = w["id"].as_str().unwrap();
        assert_eq!(g["id"], w["id"]);
        assert_eq!(g["converged"], json!(true), "{id}");
        assert!(g["iterations"].as_u64().unwrap() >= 1);
        for (field, tol) in [("vm_pu", 1e-6), ("va_deg", 1e-4), ("qg_mvar", 1e-4)] {
            let a = g[field].as_array().unwrap();
            let b = w["outputs"][field].as_array().unwrap();
            assert_eq!(a.len(), b.len(), "{id}.{field}");
            for (x, y) in a.iter().zip(b) {
                let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
                assert!((x - y).abs() < tol, "{id}.{field}: {x} vs {y}");
            }
        }
        assert_eq!(g["va_deg"][0], json!(0.0), "{id}: slack angle");
    }
}

#[test]
fn only_id_flag_and_inputs_are_needed() {
    let input = json!({"cases": [
        {"id": "a", "enforce_q_lims": false, "inputs": reference()["cases"][0]["inputs"].clone()},
        {"id": "b", "enforce_q_lims": true, "inputs": reference()["cases"][3]["inputs"].clone(),
         "comment": "extra fields are ignored"}
    ]});
    let out: Value = serde_json::from_str(&solve_cases_json(&input.to_string()).unwrap()).unwrap();
    assert_eq!(out["cases"][0]["id"], "a");
    assert_eq!(out["cases"][1]["id"], "b");
    assert_eq!(
        out["cases"][1]["qg_mvar"][1],
        json!(40.0),
        "gen 1 fixed at Qmax"
    );
    let empty: Value =
        serde_json::from_str(&solve_cases_json(r#"{"cases": []}"#).unwrap()).unwrap();
    assert_eq!(empty, json!({"cases": []}));
}

#[test]
fn short_array_names_index_field_and_id() {
    let input = with(|v| {
        v["cases"][2]["inputs"]["pd_mw"]
            .as_array_mut()
            .unwrap()
            .pop();
    });
    let e = solve_cases_json(&input).unwrap_err();
    assert!(matches!(
        e,
        CasesError::Length {
            index: 2,
            field: "pd_mw",
            expected: 14,
            actual: 13,
            ..
        }
    ));
    let id = reference()["cases"][2]["id"].as_str().unwrap().to_owned();
    assert_eq!(
        e.to_string(),
        format!("cases[2].inputs.pd_mw: expected 14 values, got 13 (case id {id:?})")
    );
    let input = with(|v| v["cases"][5]["inputs"]["vg_pu"] = json!([1.0, 1.0]));
    assert!(matches!(
        solve_cases_json(&input).unwrap_err(),
        CasesError::Length {
            index: 5,
            field: "vg_pu",
            expected: 6,
            actual: 2,
            ..
        }
    ));
}

#[test]
fn json_problems_carry_the_path() {
    let cases = [
        ("{\"cases\": [", ""),
        (r#"{"case": []}"#, "."),
        (
            &*with(|v| {
                v["cases"][1]["inputs"]
                    .as_object_mut()
                    .unwrap()
                    .remove("qd_mvar");
            }),
            "cases[1].inputs",
        ),
        (
            &*with(|v| {
                v["cases"][4]
                    .as_object_mut()
                    .unwrap()
                    .remove("enforce_q_lims");
            }),
            "cases[4]",
        ),
        (
            &*with(|v| v["cases"][3]["inputs"]["pg_mw"][2] = json!("lots")),
            "cases[3].inputs.pg_mw[2]",
        ),
        (
            &*with(|v| v["cases"][0]["inputs"]["qd_mvar"][1] = Value::Null),
            "cases[0].inputs.qd_mvar[1]",
        ),
        (&*with(|v| v["cases"][6]["id"] = json!(6)), "cases[6].id"),
    ];
    for (input, want_path) in cases {
        match solve_cases_json(input).unwrap_err() {
            CasesError::Json { path, message } => {
                if !want_path.is_empty() {
                    assert_eq!(path, want_path, "{message}");
                }
            }
            other => panic!("{other:?}"),
        }
    }
    // A number too large for an f64 (JSON has no NaN or infinity).
    let input = with(|v| v["cases"][0]["inputs"]["pd_mw"][3] = json!(1.0));
    let input = input.replacen(
        "\"pd_mw\":[0.0,21.7,94.2,1.0",
        "\"pd_mw\":[0.0,21.7,94.2,1e999",
        1,
    );
    let e = solve_cases_json(&input).unwrap_err();
    assert!(
        matches!(e, CasesError::Json { ref path, .. } if path == "cases[0].inputs.pd_mw[3]"),
        "{e}"
    );
}

#[test]
fn typed_interface_rejects_non_finite_and_non_positive_values() {
    let mut cases = parse_cases(REFERENCE).unwrap();
    assert_eq!(cases.len(), 44);
    let mut solver = Solver::new(Network::ieee14());
    cases[7].inputs.qd_mvar[9] = f64::NAN;
    let e = solve_cases(&mut solver, &cases).unwrap_err();
    assert!(matches!(
        e,
        CasesError::NonFinite {
            index: 7,
            field: "qd_mvar",
            position: 9,
            ..
        }
    ));
    assert!(
        e.to_string()
            .starts_with("cases[7].inputs.qd_mvar[9] = NaN: must be finite"),
        "{e}"
    );
    let bad = CaseInput {
        id: "zero".into(),
        enforce_q_lims: true,
        inputs: CaseInputs {
            vg_pu: vec![1.0, 1.0, 0.0, 1.0, 1.0, 1.0],
            ..cases[0].inputs.clone()
        },
    };
    assert!(matches!(
        solve_cases(&mut solver, &[bad]).unwrap_err(),
        CasesError::NonPositiveSetpoint {
            index: 0,
            position: 2,
            ..
        }
    ));
}

#[test]
fn non_converged_cases_are_reported_not_errors() {
    let mut cases = parse_cases(REFERENCE).unwrap();
    cases.truncate(2);
    cases[1].inputs.pd_mw.iter_mut().for_each(|p| *p *= 10.0);
    let mut solver = Solver::new(Network::ieee14());
    let out = solve_cases(&mut solver, &cases).unwrap();
    assert!(out[0].converged);
    assert!(!out[1].converged);
    let text = solutions_to_json(&out);
    assert!(text.ends_with("}\n"));
    let v: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["cases"][1]["converged"], json!(false));
}
