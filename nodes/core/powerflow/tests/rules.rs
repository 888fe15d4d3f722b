//! The documented rules that the reference cases cannot tell apart (gens 2 and 3 always share
//! equal setpoints and limits there): mean setpoint on a shared bus, proportional Q split,
//! all violators fixed in one round.

// Test helpers are test code too (clippy.toml allows unwrap in tests, but only sees #[test] fns).
#![allow(clippy::unwrap_used)]

use radar_powerflow::network::IEEE14_JSON;
use radar_powerflow::{Injections, Network, SolveOptions, Solver, Start};
use serde_json::{Value, json};

fn network(edit: impl FnOnce(&mut Value)) -> Network {
    let mut v: Value = serde_json::from_str(IEEE14_JSON).unwrap();
    edit(&mut v);
    Network::from_json_str(&v.to_string()).unwrap()
}

#[test]
fn shared_bus_is_regulated_at_the_mean_setpoint() {
    let net = Network::ieee14();
    let mut inj = net.base_injections();
    inj.vg_pu[2] = 1.00;
    inj.vg_pu[3] = 1.04;
    let sol = Solver::new(net)
        .solve(&inj, &SolveOptions::without_q_lims(), Start::Flat)
        .unwrap();
    assert!(sol.converged);
    assert_eq!(sol.vm_pu[5], (1.00 + 1.04) / 2.0);
    // Same as giving both the mean.
    let mut same = inj.clone();
    same.vg_pu[2] = 1.02;
    same.vg_pu[3] = 1.02;
    let net = Network::ieee14();
    let sol2 = Solver::new(net)
        .solve(&same, &SolveOptions::without_q_lims(), Start::Flat)
        .unwrap();
    assert_eq!(sol.vm_pu, sol2.vm_pu);
}

#[test]
fn bus_q_is_split_in_proportion_to_q_ranges() {
    // Generator 3 gets a wider range than generator 2 on the shared bus 5.
    let net = network(|v| {
        v["generators"][3]["qmin_pu"] = json!(-0.10);
        v["generators"][3]["qmax_pu"] = json!(0.50);
    });
    let inj = net.base_injections();
    let sol = Solver::new(net)
        .solve(&inj, &SolveOptions::without_q_lims(), Start::Flat)
        .unwrap();
    let (q2, q3) = (sol.qg_pu[2], sol.qg_pu[3]);
    let qbus = q2 + q3;
    let (min_sum, max_sum) = (-0.06 + -0.10, 0.24 + 0.50);
    let frac = (qbus - min_sum) / (max_sum - min_sum);
    assert!((q2 - (-0.06 + frac * 0.30)).abs() < 1e-12, "{q2}");
    assert!((q3 - (-0.10 + frac * 0.60)).abs() < 1e-12, "{q3}");
    assert!(q3 > q2);
}

#[test]
fn a_generator_is_fixed_at_the_limit_it_breaks_and_its_bus_becomes_pq() {
    let net = Network::ieee14();
    let mut inj = net.base_injections();
    inj.qd_pu.iter_mut().for_each(|q| *q *= 2.5);
    let mut solver = Solver::new(net);
    let off = solver
        .solve(&inj, &SolveOptions::without_q_lims(), Start::Flat)
        .unwrap();
    let on = solver
        .solve(&inj, &SolveOptions::default(), Start::Flat)
        .unwrap();
    assert!(on.converged && !on.gens_at_q_limit.is_empty());
    let gens = solver.network().generators();
    for &g in &on.gens_at_q_limit {
        let limit = if off.qg_pu[g] > gens[g].qmax_pu || on.qg_pu[g] == gens[g].qmax_pu {
            gens[g].qmax_pu
        } else {
            gens[g].qmin_pu
        };
        assert_eq!(on.qg_pu[g], limit, "gen {g}");
        // Its bus left PV: the voltage no longer sits at the setpoint.
        assert!((on.vm_pu[gens[g].bus] - inj.vg_pu[g]).abs() > 1e-6);
    }
    // The slack's Q is never limited.
    let s = solver.network().slack_gen();
    assert!(!on.gens_at_q_limit.contains(&s));
}

#[test]
fn every_violator_of_a_round_is_fixed_in_that_round() {
    // Round 1 is the unlimited solve. Every generator that breaks a limit there must end up
    // fixed after round 2 at the latest, so with k violators in round 1 the rounds are bounded by
    // the later discoveries, not by k.
    let net = Network::ieee14();
    let mut inj = net.base_injections();
    inj.qd_pu.iter_mut().for_each(|q| *q *= 3.0);
    let mut solver = Solver::new(net);
    let off = solver
        .solve(&inj, &SolveOptions::without_q_lims(), Start::Flat)
        .unwrap();
    let gens = solver.network().generators().to_vec();
    let first: Vec<usize> = gens
        .iter()
        .filter(|g| !g.slack && (off.qg_pu[g.id] > g.qmax_pu || off.qg_pu[g.id] < g.qmin_pu))
        .map(|g| g.id)
        .collect();
    assert!(first.len() >= 3, "{first:?}");
    let on = solver
        .solve(&inj, &SolveOptions::default(), Start::Flat)
        .unwrap();
    for g in &first {
        assert!(on.gens_at_q_limit.contains(g));
    }
    // One round for the unlimited solve, one per batch of newly found violators, none extra.
    let later = on.gens_at_q_limit.len() - first.len();
    assert!(
        on.rounds <= 2 + later,
        "rounds {} for {first:?} then {later} more",
        on.rounds
    );
}

#[test]
fn injections_of_another_network_size_are_rejected() {
    let net = Network::ieee14();
    let inj = Injections {
        pd_pu: vec![0.0; 30],
        qd_pu: vec![0.0; 30],
        pg_pu: vec![0.0; 6],
        vg_pu: vec![1.0; 6],
    };
    assert!(
        Solver::new(net)
            .solve(&inj, &SolveOptions::default(), Start::Flat)
            .is_err()
    );
}

#[test]
fn slack_limits_are_never_enforced() {
    // Give the slack a tiny Q range that the base case breaks.
    let net = network(|v| {
        v["generators"][5]["qmin_pu"] = json!(-0.01);
        v["generators"][5]["qmax_pu"] = json!(0.01);
    });
    let inj = net.base_injections();
    let sol = Solver::new(net)
        .solve(&inj, &SolveOptions::default(), Start::Flat)
        .unwrap();
    assert!(sol.converged);
    assert!(sol.qg_pu[5].abs() > 0.1, "slack Q {}", sol.qg_pu[5]);
    assert!(!sol.gens_at_q_limit.contains(&5));
    assert_eq!(sol.vm_pu[0], inj.vg_pu[5]);
}
