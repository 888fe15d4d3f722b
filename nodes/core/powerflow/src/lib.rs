//! AC power flow for the IEEE 14-bus grid in Grid2Op's `l2rpn_case14_sandbox` layout: full
//! Newton–Raphson in polar form, with generator reactive limits enforced the way pandapower
//! (`enforce_q_lims=True`) and MATPOWER (`qlim = 1`) do.
//!
//! The network ships inside the crate ([`Network::ieee14`], from `data/case14.json`); any file in
//! that schema can be read with [`Network::from_json_str`] / [`Network::from_file`] (schema,
//! branch model and provenance: `data/README.md`). A [`Solver`] owns the network's admittance
//! matrix and all work buffers; Newton iterations do not allocate.
//!
//! ```no_run
//! use radar_powerflow::{Network, SolveOptions, Solver, Start};
//!
//! let net = Network::ieee14();
//! let mut inj = net.base_injections(); // loads and generator settings, pu on base_mva
//! let mut solver = Solver::new(net);
//! let opts = SolveOptions::default(); // Q limits on, tol 1e-8 pu, 30 iterations
//! let sol = solver.solve(&inj, &opts, Start::Flat).expect("valid input");
//! assert!(sol.converged);
//! println!("|V| = {:?}, at Q limit: {:?}", sol.vm_pu, sol.gens_at_q_limit);
//!
//! // Next step: loads up 1 %, warm start from the last solution (fewer iterations).
//! inj.pd_pu.iter_mut().for_each(|p| *p *= 1.01);
//! let next = solver.solve(&inj, &opts, Start::Warm(&sol)).expect("valid input");
//! assert!(next.converged);
//! ```
//!
//! # Rules
//!
//! * **Equations.** Unknowns: the angle of every non-slack bus and |V| of every PQ bus. Converged
//!   when the largest absolute P/Q mismatch (P at PV and PQ buses, Q at PQ buses) is below
//!   [`SolveOptions::tol`] (1e-8 pu); at most [`SolveOptions::max_iter`] (30) Newton iterations
//!   per Newton run. Non-convergence is `Ok` with [`Solution::converged`] `= false`;
//!   [`PfError`] is only for bad input (lengths, NaN, setpoints ≤ 0).
//! * **Start.** [`Start::Flat`]: |V| = 1 pu, angle 0. [`Start::Warm`]: |V| and angles of a
//!   previous solution. Either way every generator bus starts at its setpoint and the slack
//!   angle is 0.
//! * **Shared generator bus.** A bus with several generators (bus 5 carries generators 2 and 3)
//!   is regulated at the **mean** of their voltage setpoints. The environment layer relies on
//!   this. pandapower refuses different setpoints on one bus; the reference cases always give
//!   equal ones.
//! * **Generator Q.** The reactive power a bus supplies, `Q_bus = Q_inj + Qd`, is split over its
//!   generators in proportion to their Q ranges:
//!   `Qg_i = Qmin_i + (Q_bus − ΣQmin)/(ΣQmax − ΣQmin)·(Qmax_i − Qmin_i)` (equal shares if the
//!   ranges add up to 0). A bus with one generator gives it all of `Q_bus`.
//! * **Q limits** ([`SolveOptions::enforce_q_lims`]). Solve. Then compute every non-slack
//!   generator's Qg on a PV bus and find **all** of them with `Qg > Qmax` or `Qg < Qmin` (strict,
//!   no tolerance). Fix each of those at the limit it broke, as a negative load on its bus, and
//!   switch their buses to PQ. A generator that shares such a bus without breaking a limit keeps
//!   its current Q, fixed. Solve again from the last solution. Repeat until a solve finds no new
//!   violation. Buses never go back to PV, and the slack's limits are never enforced. If any
//!   solve fails to converge, the result is `converged = false`. With the flag off, Q is
//!   unlimited. [`Solution::gens_at_q_limit`] lists the generators fixed at a limit, and
//!   [`Solution::iterations`] counts the iterations of all rounds.
//! * **Chained warm starts.** A solve warm-started from the solution this solver returned last
//!   starts each Q-limit round from that solve's matching round, shifted by the change since
//!   then, rather than from the previous round's solution. This saves iterations in environment
//!   loops. Only the starting points change: every round is still solved to the tolerance, so the
//!   answer agrees with a flat-start solve to within the tolerance. If such a round fails to
//!   converge, it is redone from the plain start.
//!
//! # Numerics
//!
//! Ybus is stored as real CSR arrays (G, B). Every iteration computes bus powers and Jacobian
//! terms in one pass over its nonzeros, using rectangular voltages. The Jacobian is factored by a
//! sparse LU whose pattern (fill-in included, minimum-degree bus order) is analysed once for each
//! set of bus roles. It pivots on the diagonal. If a pivot is weak (below 1e-3 of its column),
//! the step is redone with a dense partial-pivoting LU on an `nalgebra::DMatrix`.
//!
//! The [`cases`] module is the batch interface behind `radar grid solve`.

pub mod cases;
mod lu;
pub mod network;
pub mod solver;

pub use cases::{CaseInput, CaseInputs, CaseOutput, CasesError, solve_cases, solve_cases_json};
pub use network::{
    Branch, BranchKind, Bus, BusKind, Generator, Load, Network, NetworkError, NetworkErrorKind,
};
pub use solver::{Injections, PfError, Solution, SolveOptions, Solver, Start};
