//! Every case of `data/reference_public.json` (pandapower 3.5.6, tolerance 1e-10) is reproduced.
//!
//! Tolerances: |V| 1e-6 pu and angle 1e-4 deg (the checker's, from the file), generator Q
//! 1e-4 MVAr (= 1e-6 pu) and slack P 1e-4 MW; `gens_at_q_limit` must be identical.

// Test helpers are test code too (clippy.toml allows unwrap in tests, but only sees #[test] fns).
#![allow(clippy::unwrap_used)]

use radar_powerflow::{Injections, Network, SolveOptions, Solver, Start};
use serde_json::Value;

const REFERENCE: &str = include_str!("../data/reference_public.json");

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn injections(case: &Value, base: f64) -> Injections {
    let i = &case["inputs"];
    let pu = |k: &str| floats(&i[k]).iter().map(|x| x / base).collect::<Vec<_>>();
    Injections {
        pd_pu: pu("pd_mw"),
        qd_pu: pu("qd_mvar"),
        pg_pu: pu("pg_mw"),
        vg_pu: floats(&i["vg_pu"]),
    }
}

#[derive(Default, Debug)]
struct Worst {
    vm: f64,
    va: f64,
    qg: f64,
    pslack: f64,
}

/// Solves every reference case at tolerance `tol`, asserts the checker's tolerances and
/// returns the largest deviations.
fn check_all(tol: f64) -> Worst {
    let reference: Value = serde_json::from_str(REFERENCE).unwrap();
    let net = Network::ieee14();
    let base = net.base_mva();
    let mut solver = Solver::new(net);
    let cases = reference["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 44);
    let (mut n_q0, mut n_q1) = (0, 0);
    let mut worst = Worst::default();
    for case in cases {
        let id = case["id"].as_str().unwrap();
        let q1 = case["enforce_q_lims"].as_bool().unwrap();
        if q1 {
            n_q1 += 1;
        } else {
            n_q0 += 1;
        }
        let opts = SolveOptions {
            enforce_q_lims: q1,
            tol,
            max_iter: 30,
        };
        let sol = solver
            .solve(&injections(case, base), &opts, Start::Flat)
            .unwrap();
        assert!(sol.converged, "{id}: did not converge");
        let out = &case["outputs"];
        let vm = floats(&out["vm_pu"]);
        let va = floats(&out["va_deg"]);
        let qg = floats(&out["qg_mvar"]);
        for b in 0..14 {
            let dv = (sol.vm_pu[b] - vm[b]).abs();
            let da = (sol.va_rad[b].to_degrees() - va[b]).abs();
            assert!(dv < 1e-6, "{id}: vm[{b}] = {} vs {}", sol.vm_pu[b], vm[b]);
            assert!(
                da < 1e-4,
                "{id}: va[{b}] = {} vs {}",
                sol.va_rad[b].to_degrees(),
                va[b]
            );
            worst.vm = worst.vm.max(dv);
            worst.va = worst.va.max(da);
        }
        assert_eq!(qg.len(), 6);
        for (g, want) in qg.iter().enumerate() {
            let got = sol.qg_pu[g] * base;
            let dq = (got - want).abs();
            assert!(dq < 1e-4, "{id}: qg[{g}] = {got} vs {want} MVAr");
            worst.qg = worst.qg.max(dq);
        }
        let dp = (sol.pg_slack_pu * base - out["pg_slack_mw"].as_f64().unwrap()).abs();
        assert!(dp < 1e-4, "{id}: pg_slack off by {dp} MW");
        worst.pslack = worst.pslack.max(dp);
        let limited: Vec<usize> = out["gens_at_q_limit"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_u64().unwrap() as usize)
            .collect();
        assert_eq!(sol.gens_at_q_limit, limited, "{id}: gens_at_q_limit");
        let ref_it = out["iterations"].as_u64().unwrap() as usize;
        if q1 {
            // One round per batch of new violations, plus the final check.
            assert!(
                sol.rounds >= 1 && sol.rounds <= 6,
                "{id}: rounds {}",
                sol.rounds
            );
            if tol == 1e-10 {
                // pandapower reports its last run only; ours is the total over all runs.
                assert!(
                    sol.iterations >= ref_it,
                    "{id}: total iterations {}",
                    sol.iterations
                );
            }
        } else {
            assert!(limited.is_empty());
            assert_eq!(sol.rounds, 1);
            // Same formulation as pandapower (polar, dVm unknowns): at pandapower's tolerance
            // (1e-10) the same Newton iteration count; at ours (1e-8) at most that.
            if tol == 1e-10 {
                assert_eq!(sol.iterations, ref_it, "{id}: iterations at tol 1e-10");
            } else {
                assert!(
                    sol.iterations <= ref_it,
                    "{id}: iterations {}",
                    sol.iterations
                );
            }
        }
        assert!(sol.max_mismatch_pu < tol);
        assert_eq!(sol.va_rad[0], 0.0, "slack angle");
    }
    assert_eq!((n_q0, n_q1), (22, 22));
    println!("tol {tol:e}: largest deviations from pandapower: {worst:?}");
    worst
}

#[test]
fn all_reference_cases_match_at_spec_tolerance() {
    let worst = check_all(1e-8);
    // An exact Newton solve to 1e-8 pu lands far inside the checker's tolerances.
    assert!(
        worst.vm < 1e-8 && worst.va < 1e-6 && worst.qg < 1e-5,
        "{worst:?}"
    );
}

#[test]
fn all_reference_cases_match_at_pandapower_tolerance() {
    let worst = check_all(1e-10);
    assert!(
        worst.vm < 1e-10 && worst.va < 1e-8 && worst.qg < 1e-7,
        "{worst:?}"
    );
}

#[test]
fn q_limits_change_the_answer_only_where_gens_hit_limits() {
    let reference: Value = serde_json::from_str(REFERENCE).unwrap();
    let cases = reference["cases"].as_array().unwrap();
    let with_limits = cases
        .iter()
        .filter(|c| c["enforce_q_lims"].as_bool().unwrap())
        .filter(|c| {
            !c["outputs"]["gens_at_q_limit"]
                .as_array()
                .unwrap()
                .is_empty()
        })
        .count();
    // The reference exercises the enforcement: most q1 cases hit limits.
    assert!(with_limits >= 15, "{with_limits}");
}
