//! Warm starts: same answers as flat starts, in fewer iterations; solver reuse leaks no state.

// Test helpers are test code too (clippy.toml allows unwrap in tests, but only sees #[test] fns).
#![allow(clippy::unwrap_used)]

use radar_powerflow::{Injections, Network, Solution, SolveOptions, Solver, Start};
use serde_json::Value;

const REFERENCE: &str = include_str!("../data/reference_public.json");

fn case(id: &str) -> Injections {
    let v: Value = serde_json::from_str(REFERENCE).unwrap();
    let c = v["cases"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["id"] == id)
        .unwrap();
    let f = |k: &str, s: f64| -> Vec<f64> {
        c["inputs"][k]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap() / s)
            .collect()
    };
    Injections {
        pd_pu: f("pd_mw", 100.0),
        qd_pu: f("qd_mvar", 100.0),
        pg_pu: f("pg_mw", 100.0),
        vg_pu: f("vg_pu", 1.0),
    }
}

fn scaled(inj: &Injections, s: f64) -> Injections {
    Injections {
        pd_pu: inj.pd_pu.iter().map(|p| p * s).collect(),
        qd_pu: inj.qd_pu.iter().map(|q| q * s).collect(),
        ..inj.clone()
    }
}

/// Both solutions meet the 1e-8 pu tolerance, so they agree to about that.
fn assert_same(a: &Solution, b: &Solution, what: &str) {
    assert!(a.converged && b.converged, "{what}");
    assert_eq!(a.gens_at_q_limit, b.gens_at_q_limit, "{what}");
    for i in 0..a.vm_pu.len() {
        assert!((a.vm_pu[i] - b.vm_pu[i]).abs() < 1e-7, "{what}: vm[{i}]");
        assert!(
            (a.va_rad[i] - b.va_rad[i]).abs().to_degrees() < 1e-5,
            "{what}: va[{i}]"
        );
    }
    for g in 0..a.qg_pu.len() {
        assert!((a.qg_pu[g] - b.qg_pu[g]).abs() < 1e-6, "{what}: qg[{g}]");
    }
}

#[test]
fn warm_start_from_a_nearby_case_is_faster_and_agrees() {
    for (id, q) in [
        ("base_q0", false),
        ("pub003_q1", true),
        ("g2o_default_q1", true),
        ("pub013_q1", true),
    ] {
        let opts = SolveOptions {
            enforce_q_lims: q,
            ..SolveOptions::default()
        };
        let inj = case(id);
        let near = scaled(&inj, 1.01);
        let mut solver = Solver::new(Network::ieee14());
        let first = solver.solve(&inj, &opts, Start::Flat).unwrap();
        let warm = solver.solve(&near, &opts, Start::Warm(&first)).unwrap();
        let flat = Solver::new(Network::ieee14())
            .solve(&near, &opts, Start::Flat)
            .unwrap();
        assert_same(&warm, &flat, id);
        assert!(
            warm.iterations < flat.iterations,
            "{id}: warm {} vs flat {}",
            warm.iterations,
            flat.iterations
        );
        // Without the chained path (a warm solution this solver did not return last) it agrees too;
        // with Q limits binding, round 1 restarts from the setpoints, so the gain is smaller.
        let mut other = Solver::new(Network::ieee14());
        let unchained = other.solve(&near, &opts, Start::Warm(&first)).unwrap();
        assert_same(&unchained, &flat, id);
        assert!(
            unchained.iterations <= flat.iterations,
            "{id}: {}",
            unchained.iterations
        );
    }
}

#[test]
fn warm_start_from_its_own_solution_needs_no_iteration() {
    let inj = case("pub007_q0");
    let opts = SolveOptions::without_q_lims();
    let mut solver = Solver::new(Network::ieee14());
    let sol = solver.solve(&inj, &opts, Start::Flat).unwrap();
    let again = solver.solve(&inj, &opts, Start::Warm(&sol)).unwrap();
    assert!(again.converged);
    assert_eq!(again.iterations, 0);
    assert_eq!(again.vm_pu, sol.vm_pu);
    assert_eq!(again.va_rad, sol.va_rad);
}

#[test]
fn chained_warm_starts_along_a_load_profile_match_flat_solves() {
    // An environment-like loop: ±5 % load wave, setpoints moving, Q limits on, ping-pong buffers.
    let base = case("g2o_default_q1");
    let opts = SolveOptions::default();
    let mut solver = Solver::new(Network::ieee14());
    let mut reference = Solver::new(Network::ieee14());
    let mut prev = solver.solve(&base, &opts, Start::Flat).unwrap();
    let mut next = Solution::default();
    let (mut warm_it, mut flat_it) = (0, 0);
    let mut limit_sets = std::collections::BTreeSet::new();
    for k in 1..60 {
        let s = 1.0 + 0.05 * (k as f64 * 0.2).sin();
        let mut inj = scaled(&base, s);
        let v = 1.0 + 0.03 * (k as f64 * 0.13).cos();
        inj.vg_pu[..5].iter_mut().for_each(|x| *x = v);
        solver
            .solve_into(&inj, &opts, Start::Warm(&prev), &mut next)
            .unwrap();
        let flat = reference.solve(&inj, &opts, Start::Flat).unwrap();
        assert_same(&next, &flat, &format!("step {k}"));
        warm_it += next.iterations;
        flat_it += flat.iterations;
        limit_sets.insert(next.gens_at_q_limit.clone());
        std::mem::swap(&mut prev, &mut next);
    }
    assert!(
        limit_sets.len() >= 2,
        "the loop should cross Q-limit changes: {limit_sets:?}"
    );
    assert!(
        (warm_it as f64) < 0.8 * flat_it as f64,
        "warm {warm_it} vs flat {flat_it} iterations"
    );
}

#[test]
fn a_solver_carries_no_state_between_flat_solves() {
    let opts = SolveOptions::default();
    let mut solver = Solver::new(Network::ieee14());
    let a1 = solver
        .solve(&case("pub000_q1"), &opts, Start::Flat)
        .unwrap();
    let _ = solver
        .solve(&case("pub012_q1"), &opts, Start::Flat)
        .unwrap();
    let _ = solver
        .solve(
            &case("pub005_q0"),
            &SolveOptions::without_q_lims(),
            Start::Flat,
        )
        .unwrap();
    let a2 = solver
        .solve(&case("pub000_q1"), &opts, Start::Flat)
        .unwrap();
    assert_eq!(a1, a2);
    let fresh = Solver::new(Network::ieee14())
        .solve(&case("pub000_q1"), &opts, Start::Flat)
        .unwrap();
    assert_eq!(a1, fresh);
}

#[test]
fn q_limits_off_and_on_differ_exactly_when_a_limit_binds() {
    let mut solver = Solver::new(Network::ieee14());
    let inj = case("base_q1");
    let off = solver
        .solve(&inj, &SolveOptions::without_q_lims(), Start::Flat)
        .unwrap();
    let on = solver
        .solve(&inj, &SolveOptions::default(), Start::Flat)
        .unwrap();
    assert!(on.gens_at_q_limit.is_empty());
    assert_eq!(on.vm_pu, off.vm_pu);
    assert_eq!(on.rounds, 1);
    let inj = case("pub000_q1");
    let off = solver
        .solve(&inj, &SolveOptions::without_q_lims(), Start::Flat)
        .unwrap();
    let on = solver
        .solve(&inj, &SolveOptions::default(), Start::Flat)
        .unwrap();
    assert_eq!(on.gens_at_q_limit, [0, 1, 2, 3, 4]);
    assert!(off.qg_pu[0] > 0.5 && (on.qg_pu[0] - 0.5).abs() == 0.0);
    assert!(on.rounds >= 2);
    assert!(
        on.vm_pu[1] < off.vm_pu[1] - 1e-3,
        "bus 1 sags once generator 0 hits Qmax"
    );
}
