//! Property tests: for random loads (each bus × U[0.8, 1.2]) and setpoints, a converged solution
//! satisfies the power-flow equations, checked by an independent complex-arithmetic evaluation
//! built from the branch list (not the solver's Ybus), and the Q-limit rules hold.

use nalgebra::Complex;
use proptest::prelude::*;
use radar_powerflow::{Injections, Network, Solution, SolveOptions, Solver, Start};

type C = Complex<f64>;

/// S_i = V_i · conj(Σ_k Y_ik V_k) with Y assembled branch by branch (pi model, tap on from side).
fn bus_powers(net: &Network, sol: &Solution) -> Vec<C> {
    let n = net.n_bus();
    let v: Vec<C> = (0..n)
        .map(|i| C::from_polar(sol.vm_pu[i], sol.va_rad[i]))
        .collect();
    let mut current = vec![C::new(0.0, 0.0); n];
    for br in net.branches() {
        let ys = C::new(1.0, 0.0) / C::new(br.r_pu, br.x_pu);
        let t = C::from_polar(br.tap, br.shift_deg.to_radians());
        let half_b = C::new(0.0, br.b_pu / 2.0);
        let (f, k) = (br.from, br.to);
        current[f] += (ys + half_b) / (t * t.conj()) * v[f] - ys / t.conj() * v[k];
        current[k] += (ys + half_b) * v[k] - ys / t * v[f];
    }
    for (i, bus) in net.buses().iter().enumerate() {
        current[i] += C::new(bus.gs_pu, bus.bs_pu) * v[i];
    }
    (0..n).map(|i| v[i] * current[i].conj()).collect()
}

fn check_solution(net: &Network, inj: &Injections, opts: &SolveOptions, sol: &Solution) {
    assert!(sol.converged);
    let s = bus_powers(net, sol);
    let gens = net.generators();
    let slack = net.slack_bus();
    let tol = opts.tol + 1e-12; // rounding differs between the two evaluations
    for (i, si) in s.iter().enumerate() {
        let at_bus = net.gens_at_bus(i);
        let pg: f64 = at_bus
            .iter()
            .filter(|&&g| !gens[g].slack)
            .map(|&g| inj.pg_pu[g])
            .sum();
        let qg: f64 = at_bus.iter().map(|&g| sol.qg_pu[g]).sum();
        if i == slack {
            assert!((sol.pg_slack_pu + pg - inj.pd_pu[i] - si.re).abs() < 1e-9);
            assert_eq!(sol.va_rad[i], 0.0);
        } else {
            assert!(
                (pg - inj.pd_pu[i] - si.re).abs() < tol,
                "P mismatch at bus {i}"
            );
        }
        // Generator Q (split included) adds up to the bus injection: exact at PQ buses within
        // the tolerance, and by construction elsewhere.
        assert!(
            (qg - inj.qd_pu[i] - si.im).abs() < tol,
            "Q mismatch at bus {i}"
        );
        if !at_bus.is_empty() {
            let limited = at_bus.iter().any(|g| sol.gens_at_q_limit.contains(g));
            let mean = at_bus.iter().map(|&g| inj.vg_pu[g]).sum::<f64>() / at_bus.len() as f64;
            if !limited {
                // PV bus (or slack) at the mean of its generators' setpoints.
                assert!(
                    (sol.vm_pu[i] - mean).abs() < 1e-15,
                    "bus {i} not at its setpoint"
                );
            }
        }
    }
    for g in gens {
        let q = sol.qg_pu[g.id];
        if sol.gens_at_q_limit.contains(&g.id) {
            assert!(opts.enforce_q_lims && !g.slack);
            assert!(
                q == g.qmin_pu || q == g.qmax_pu,
                "gen {} fixed at {q}",
                g.id
            );
        } else if opts.enforce_q_lims && !g.slack {
            assert!(
                g.qmin_pu <= q && q <= g.qmax_pu,
                "gen {} at {q} outside its limits",
                g.id
            );
        }
    }
    assert!(sol.max_mismatch_pu < opts.tol);
}

fn inputs() -> impl Strategy<Value = (Vec<f64>, Vec<f64>, bool, bool)> {
    (
        prop::collection::vec(0.8..1.2f64, 14),
        prop::collection::vec(0.95..1.05f64, 6),
        any::<bool>(),
        any::<bool>(),
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn converged_solutions_satisfy_the_equations((scales, vg, q_on, same_bus5) in inputs()) {
        let net = Network::ieee14();
        let mut inj = net.base_injections();
        // Grid2Op-like reactive loads (Q/P ~ 0.7), so limits bind in many draws.
        for (i, s) in scales.iter().enumerate() {
            inj.pd_pu[i] *= s;
            inj.qd_pu[i] = inj.qd_pu[i] * s + 0.4 * inj.pd_pu[i];
        }
        inj.vg_pu.copy_from_slice(&vg);
        if same_bus5 {
            inj.vg_pu[3] = inj.vg_pu[2];
        }
        let opts = SolveOptions { enforce_q_lims: q_on, ..SolveOptions::default() };
        let mut solver = Solver::new(net.clone());
        let sol = solver.solve(&inj, &opts, Start::Flat).unwrap();
        check_solution(&net, &inj, &opts, &sol);
        // A warm start from a perturbed point reaches a solution too.
        let mut near = inj.clone();
        near.pd_pu.iter_mut().for_each(|p| *p *= 1.02);
        let warm = solver.solve(&near, &opts, Start::Warm(&sol)).unwrap();
        check_solution(&net, &near, &opts, &warm);
    }

    #[test]
    fn mismatch_is_below_tolerance_for_scaled_base_loads(s in 0.8..1.2f64, q_on: bool) {
        let net = Network::ieee14();
        let mut inj = net.base_injections();
        inj.pd_pu.iter_mut().for_each(|p| *p *= s);
        inj.qd_pu.iter_mut().for_each(|q| *q *= s);
        let opts = SolveOptions { enforce_q_lims: q_on, ..SolveOptions::default() };
        let sol = Solver::new(net.clone()).solve(&inj, &opts, Start::Flat).unwrap();
        check_solution(&net, &inj, &opts, &sol);
    }
}
