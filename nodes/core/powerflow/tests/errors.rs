//! Bad inputs give the right error variants, with messages that carry the numbers.

// Test helpers are test code too (clippy.toml allows unwrap in tests, but only sees #[test] fns).
#![allow(clippy::unwrap_used)]

use radar_powerflow::network::IEEE14_JSON;
use radar_powerflow::{
    BusKind, Network, NetworkErrorKind, PfError, Solution, SolveOptions, Solver, Start,
};
use serde_json::{Value, json};

/// case14.json with `edit` applied.
fn edited(edit: impl FnOnce(&mut Value)) -> String {
    let mut v: Value = serde_json::from_str(IEEE14_JSON).unwrap();
    edit(&mut v);
    serde_json::to_string(&v).unwrap()
}

fn net_err(json: &str) -> (NetworkErrorKind, String) {
    let e = Network::from_json_str_named("case14.json", json).unwrap_err();
    let msg = e.to_string();
    (e.kind, msg)
}

#[test]
fn embedded_network_has_the_documented_shape() {
    let net = Network::ieee14();
    assert_eq!(
        (net.n_bus(), net.n_gen(), net.n_branch(), net.n_load()),
        (14, 6, 20, 11)
    );
    assert_eq!(net.base_mva(), 100.0);
    assert_eq!(net.slack_bus(), 0);
    assert_eq!(net.slack_gen(), 5);
    assert_eq!(net.gens_at_bus(5), &[2, 3]);
    assert!(net.gens_at_bus(99).is_empty());
    let pv: Vec<usize> = net
        .buses()
        .iter()
        .filter(|b| b.kind == BusKind::Pv)
        .map(|b| b.id)
        .collect();
    assert_eq!(pv, [1, 2, 5, 7]);
    assert!(
        (net.total_pd_pu() - 2.59).abs() < 1e-9,
        "{}",
        net.total_pd_pu()
    );
    assert!(
        (net.total_qd_pu() - 0.735).abs() < 1e-9,
        "{}",
        net.total_qd_pu()
    );
    assert_eq!(net.buses()[8].bs_pu, 0.19);
    assert_eq!(net.branches()[15].tap, 0.9779999999999999);
    assert_eq!(net.generators()[5].pmax_pu, None);
    // Parsing the same text again gives the same network.
    assert_eq!(Network::from_json_str(IEEE14_JSON).unwrap(), net);
}

#[test]
fn branch_bus_out_of_range_names_field_and_numbers() {
    let (kind, msg) = net_err(&edited(|v| v["branches"][3]["to"] = json!(17)));
    assert!(matches!(
        kind,
        NetworkErrorKind::BusOutOfRange {
            value: 17,
            n_bus: 14,
            ..
        }
    ));
    assert_eq!(
        msg,
        "case14.json: branches[3].to = 17: bus id out of range 0..14"
    );
    let (kind, _) = net_err(&edited(|v| v["generators"][0]["bus"] = json!(-1)));
    assert!(matches!(
        kind,
        NetworkErrorKind::BusOutOfRange { value: -1, .. }
    ));
    let (_, msg) = net_err(&edited(|v| v["loads"][10]["bus"] = json!(14)));
    assert_eq!(
        msg,
        "case14.json: loads[10].bus = 14: bus id out of range 0..14"
    );
}

#[test]
fn malformed_and_missing_fields_are_json_errors_with_a_path() {
    let (kind, msg) = net_err("{ not json");
    assert!(matches!(kind, NetworkErrorKind::Json { .. }), "{msg}");
    let (kind, msg) = net_err(&edited(|v| {
        v["branches"][2].as_object_mut().unwrap().remove("x_pu");
    }));
    match kind {
        NetworkErrorKind::Json { path, message } => {
            assert_eq!(path, "branches[2]");
            assert!(message.contains("missing field `x_pu`"), "{message}");
        }
        other => panic!("{other:?}"),
    }
    assert!(
        msg.starts_with("case14.json: invalid network JSON at branches[2]: "),
        "{msg}"
    );
    let (kind, _) = net_err(&edited(|v| v["buses"][4]["pd_pu"] = json!("heavy")));
    assert!(matches!(kind, NetworkErrorKind::Json { ref path, .. } if path == "buses[4].pd_pu"));
    let (kind, _) = net_err(&edited(|v| v["branches"][0]["kind"] = json!("cable")));
    assert!(matches!(kind, NetworkErrorKind::Json { ref path, .. } if path == "branches[0].kind"));
}

#[test]
fn semantic_network_errors() {
    let (kind, msg) = net_err(&edited(|v| v["format"] = json!("matpower")));
    assert!(matches!(kind, NetworkErrorKind::Format { .. }), "{msg}");
    let (kind, msg) = net_err(&edited(|v| v["buses"][4]["id"] = json!(7)));
    assert!(matches!(
        kind,
        NetworkErrorKind::IdMismatch {
            id: 7,
            index: 4,
            ..
        }
    ));
    assert_eq!(msg, "case14.json: buses[4].id = 7: must equal its index 4");
    let (kind, _) = net_err(&edited(|v| v["branches"][5]["to"] = json!(2)));
    assert!(matches!(
        kind,
        NetworkErrorKind::SelfLoop { branch: 5, bus: 2 }
    ));
    let (kind, _) = net_err(&edited(|v| {
        v["branches"][6]["r_pu"] = json!(0.0);
        v["branches"][6]["x_pu"] = json!(0.0);
    }));
    assert!(matches!(
        kind,
        NetworkErrorKind::ZeroImpedance { branch: 6 }
    ));
    let (kind, msg) = net_err(&edited(|v| v["branches"][15]["tap"] = json!(0.0)));
    assert!(matches!(kind, NetworkErrorKind::OutOfRange { .. }), "{msg}");
    assert_eq!(
        msg,
        "case14.json: branches[15].tap = 0: must be finite and > 0"
    );
    let (kind, _) = net_err(&edited(|v| v["generators"][0]["slack"] = json!(true)));
    assert!(matches!(
        kind,
        NetworkErrorKind::SlackGeneratorCount { count: 2 }
    ));
    let (kind, _) = net_err(&edited(|v| v["generators"][5]["slack"] = json!(false)));
    assert!(matches!(
        kind,
        NetworkErrorKind::SlackGeneratorCount { count: 0 }
    ));
    let (kind, msg) = net_err(&edited(|v| v["generators"][1]["qmin_pu"] = json!(0.5)));
    assert!(matches!(
        kind,
        NetworkErrorKind::QLimitsInverted { gen_id: 1, .. }
    ));
    assert_eq!(
        msg,
        "case14.json: generators[1]: qmin_pu = 0.5 > qmax_pu = 0.4"
    );
    let (kind, _) = net_err(&edited(|v| v["buses"][3]["type"] = json!("PV")));
    assert!(matches!(
        kind,
        NetworkErrorKind::BusTypeMismatch {
            bus: 3,
            found: BusKind::Pv,
            expected: BusKind::Pq,
            ..
        }
    ));
    let (kind, _) = net_err(&edited(|v| v["buses"][3]["type"] = json!("load")));
    assert!(matches!(
        kind,
        NetworkErrorKind::UnknownBusType { bus: 3, .. }
    ));
    let (kind, msg) = net_err(&edited(|v| v["buses"][2]["pd_pu"] = json!(1.0)));
    assert!(matches!(
        kind,
        NetworkErrorKind::LoadSumMismatch {
            bus: 2,
            field: "pd_pu",
            ..
        }
    ));
    assert!(
        msg.contains("buses[2].pd_pu = 1 but the loads on bus 2 sum to 0.942"),
        "{msg}"
    );
    // Bus 7 hangs on branch 18 only.
    let (kind, _) = net_err(&edited(|v| {
        v["branches"].as_array_mut().unwrap().remove(18);
        for (i, b) in v["branches"].as_array_mut().unwrap().iter_mut().enumerate() {
            b["id"] = json!(i);
        }
    }));
    assert!(matches!(
        kind,
        NetworkErrorKind::Islanded {
            bus: 7,
            slack_bus: 0
        }
    ));
    let (kind, _) = net_err(&edited(|v| v["buses"] = json!([])));
    assert!(matches!(kind, NetworkErrorKind::Empty { field: "buses" }));
}

#[test]
fn from_file_names_the_file() {
    let e = Network::from_file("/nonexistent/grid.json").unwrap_err();
    assert!(matches!(e.kind, NetworkErrorKind::Io(_)));
    assert!(
        e.to_string()
            .starts_with("/nonexistent/grid.json: cannot read file"),
        "{e}"
    );
    let ok = Network::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/data/case14.json")).unwrap();
    assert_eq!(ok, Network::ieee14());
}

#[test]
fn injection_errors_name_field_expected_and_actual() {
    let net = Network::ieee14();
    let good = net.base_injections();
    let mut solver = Solver::new(net);
    let opts = SolveOptions::default();

    let mut inj = good.clone();
    inj.pd_pu.pop();
    let e = solver.solve(&inj, &opts, Start::Flat).unwrap_err();
    assert_eq!(
        e,
        PfError::Length {
            field: "pd_pu",
            expected: 14,
            actual: 13
        }
    );
    assert_eq!(e.to_string(), "pd_pu: expected 14 values, got 13");

    let mut inj = good.clone();
    inj.vg_pu.push(1.0);
    assert!(matches!(
        solver.solve(&inj, &opts, Start::Flat),
        Err(PfError::Length {
            field: "vg_pu",
            expected: 6,
            actual: 7
        })
    ));

    let mut inj = good.clone();
    inj.qd_pu[4] = f64::NAN;
    let e = solver.solve(&inj, &opts, Start::Flat).unwrap_err();
    assert!(matches!(
        e,
        PfError::NonFinite {
            field: "qd_pu",
            index: 4,
            ..
        }
    ));
    assert_eq!(e.to_string(), "qd_pu[4] = NaN: must be finite");

    let mut inj = good.clone();
    inj.pg_pu[1] = f64::INFINITY;
    assert!(matches!(
        solver.solve(&inj, &opts, Start::Flat),
        Err(PfError::NonFinite {
            field: "pg_pu",
            index: 1,
            ..
        })
    ));

    let mut inj = good.clone();
    inj.vg_pu[2] = 0.0;
    assert!(matches!(
        solver.solve(&inj, &opts, Start::Flat),
        Err(PfError::NonPositive {
            field: "vg_pu",
            index: 2,
            ..
        })
    ));

    let bad_tol = SolveOptions { tol: 0.0, ..opts };
    assert!(matches!(
        solver.solve(&good, &bad_tol, Start::Flat),
        Err(PfError::InvalidOption { name: "tol", .. })
    ));
    let nan_tol = SolveOptions {
        tol: f64::NAN,
        ..opts
    };
    assert!(solver.solve(&good, &nan_tol, Start::Flat).is_err());

    let short = Solution {
        vm_pu: vec![1.0; 3],
        va_rad: vec![0.0; 14],
        ..Solution::default()
    };
    assert_eq!(
        solver.solve(&good, &opts, Start::Warm(&short)).unwrap_err(),
        PfError::Length {
            field: "warm_start.vm_pu",
            expected: 14,
            actual: 3
        }
    );
    let nan = Solution {
        vm_pu: vec![1.0; 14],
        va_rad: vec![f64::NAN; 14],
        ..Solution::default()
    };
    assert!(matches!(
        solver.solve(&good, &opts, Start::Warm(&nan)),
        Err(PfError::NonFinite {
            field: "warm_start.va_rad",
            index: 0,
            ..
        })
    ));

    // An error leaves `out` alone, and the solver still works afterwards.
    let mut out = Solution::default();
    let mut inj = good.clone();
    inj.pd_pu.clear();
    assert!(
        solver
            .solve_into(&inj, &opts, Start::Flat, &mut out)
            .is_err()
    );
    assert_eq!(out, Solution::default());
    assert!(solver.solve(&good, &opts, Start::Flat).unwrap().converged);
}

#[test]
fn non_convergence_is_ok_not_err() {
    let net = Network::ieee14();
    let mut inj = net.base_injections();
    // Ten times the load: no operating point.
    inj.pd_pu.iter_mut().for_each(|p| *p *= 10.0);
    inj.qd_pu.iter_mut().for_each(|q| *q *= 10.0);
    let mut solver = Solver::new(net);
    for q in [false, true] {
        let opts = SolveOptions {
            enforce_q_lims: q,
            ..SolveOptions::default()
        };
        let sol = solver.solve(&inj, &opts, Start::Flat).unwrap();
        assert!(!sol.converged);
        assert!(sol.iterations <= 30 * 6);
        assert!(sol.max_mismatch_pu >= 1e-8 || sol.max_mismatch_pu.is_nan());
    }
    // max_iter bounds a run.
    let base = solver.network().base_injections();
    let one = SolveOptions {
        max_iter: 1,
        ..SolveOptions::default()
    };
    let sol = solver.solve(&base, &one, Start::Flat).unwrap();
    assert!(!sol.converged);
    assert_eq!(sol.iterations, 1);
    // After a failure the next solve is unaffected.
    let sol = solver
        .solve(&base, &SolveOptions::default(), Start::Flat)
        .unwrap();
    assert!(sol.converged);
}
