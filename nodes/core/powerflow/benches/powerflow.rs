//! Criterion benches of the IEEE 14-bus power flow.
//!
//! * `powerflow/solve/flat_*`: one solve from a flat start (`base` = the IEEE base case, where no
//!   Q limit binds; `g2o` = Grid2Op's default state, where 4 generators hit their limits).
//!   `flat_q_off` is the figure to compare with lightsim2grid (`scripts/bench-lightsim2grid`).
//! * `powerflow/solve/warm_*`: one solve warm-started from the previous solution along a slowly
//!   varying load sequence (≈ 1 % per step, like consecutive 5-minute profile rows).
//! * `powerflow/env_step/warm_q_on`: what an environment step costs: build the injections from a
//!   load row and setpoints, one warm-started solve with Q limits on, and a voltage-deviation sum.
//! * `powerflow/reference/all_44_flat`: the 44 reference cases, flat start each.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use radar_powerflow::{Injections, Network, Solution, SolveOptions, Solver, Start};
use serde_json::Value;

const REFERENCE: &str = include_str!("../data/reference_public.json");

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

/// (id, enforce_q_lims, injections) of every reference case.
fn reference_cases(base: f64) -> Vec<(String, bool, Injections)> {
    let reference: Value = serde_json::from_str(REFERENCE).expect("reference JSON");
    reference["cases"]
        .as_array()
        .expect("cases")
        .iter()
        .map(|c| {
            let i = &c["inputs"];
            let pu = |k: &str| floats(&i[k]).iter().map(|x| x / base).collect::<Vec<_>>();
            (
                c["id"].as_str().expect("id").to_owned(),
                c["enforce_q_lims"].as_bool().expect("flag"),
                Injections {
                    pd_pu: pu("pd_mw"),
                    qd_pu: pu("qd_mvar"),
                    pg_pu: pu("pg_mw"),
                    vg_pu: floats(&i["vg_pu"]),
                },
            )
        })
        .collect()
}

fn case(cases: &[(String, bool, Injections)], id: &str) -> Injections {
    cases
        .iter()
        .find(|c| c.0 == id)
        .map(|c| c.2.clone())
        .expect("case id")
}

/// `n` injections with all loads scaled by a slow wave around `inj`'s (±3 %, ~1 % per step).
fn load_sequence(inj: &Injections, n: usize) -> Vec<Injections> {
    (0..n)
        .map(|k| {
            let s = 1.0 + 0.03 * (k as f64 * std::f64::consts::TAU / n as f64).sin();
            Injections {
                pd_pu: inj.pd_pu.iter().map(|p| p * s).collect(),
                qd_pu: inj.qd_pu.iter().map(|q| q * s).collect(),
                ..inj.clone()
            }
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let net = Network::ieee14();
    let base_mva = net.base_mva();
    let cases = reference_cases(base_mva);
    let base = net.base_injections();
    let g2o = case(&cases, "g2o_default_q1");
    let q_on = SolveOptions::default();
    let q_off = SolveOptions::without_q_lims();
    let mut solver = Solver::new(net);

    let mut group = c.benchmark_group("powerflow/solve");
    let mut out = Solution::default();
    for (name, inj, opts) in [
        ("flat_q_off", &base, &q_off),
        ("flat_q_on", &base, &q_on),
        ("flat_q_off_g2o", &g2o, &q_off),
        ("flat_q_on_g2o", &g2o, &q_on),
    ] {
        group.bench_function(name, |b| {
            b.iter(|| {
                solver
                    .solve_into(black_box(inj), opts, Start::Flat, &mut out)
                    .expect("valid input");
                black_box(out.vm_pu[3])
            })
        });
    }
    for (name, inj, opts) in [("warm_q_off", &g2o, &q_off), ("warm_q_on", &g2o, &q_on)] {
        let seq = load_sequence(inj, 64);
        let mut prev = solver
            .solve(&seq[0], opts, Start::Flat)
            .expect("valid input");
        let mut next = prev.clone();
        let mut k = 0;
        group.bench_function(name, |b| {
            b.iter(|| {
                k = (k + 1) % seq.len();
                solver
                    .solve_into(black_box(&seq[k]), opts, Start::Warm(&prev), &mut next)
                    .expect("valid input");
                std::mem::swap(&mut prev, &mut next);
                black_box(prev.vm_pu[3])
            })
        });
    }
    group.finish();

    // An environment step: loads of one profile row, 5 generator-bus setpoints from an action
    // (bus 5 = mean of generators 2 and 3), solve warm with Q limits on, a reward-like sum.
    let rows = load_sequence(&g2o, 288);
    let mut inj = g2o.clone();
    let mut prev = solver
        .solve(&rows[0], &q_on, Start::Flat)
        .expect("valid input");
    let mut next = prev.clone();
    let mut k = 0;
    c.bench_function("powerflow/env_step/warm_q_on", |b| {
        b.iter(|| {
            k = (k + 1) % rows.len();
            let row = &rows[k];
            inj.pd_pu.copy_from_slice(&row.pd_pu);
            inj.qd_pu.copy_from_slice(&row.qd_pu);
            let action = black_box([1.03, 1.02, 1.04, 1.04, 1.05]);
            inj.vg_pu[..5].copy_from_slice(&action);
            solver
                .solve_into(&inj, &q_on, Start::Warm(&prev), &mut next)
                .expect("valid input");
            std::mem::swap(&mut prev, &mut next);
            let dev: f64 = prev.vm_pu.iter().map(|v| (v - 1.0).abs()).sum();
            black_box((prev.converged, dev))
        })
    });

    c.bench_function("powerflow/reference/all_44_flat", |b| {
        b.iter(|| {
            for (_, q1, inj) in &cases {
                let opts = if *q1 { &q_on } else { &q_off };
                solver
                    .solve_into(inj, opts, Start::Flat, &mut out)
                    .expect("valid input");
                black_box(out.vm_pu[3]);
            }
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(std::time::Duration::from_secs(1))
        .measurement_time(std::time::Duration::from_secs(3));
    targets = bench
}
criterion_main!(benches);
