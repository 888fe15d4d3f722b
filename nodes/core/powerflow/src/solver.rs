//! Newton–Raphson AC power flow (polar form) with generator reactive-limit enforcement.

use nalgebra::{Complex, DMatrix, DVector};

use crate::lu;
use crate::network::Network;

/// Marks "no row/column" in the bus → Jacobian index maps.
const NONE: usize = usize::MAX;

/// Power-flow inputs for one solve, per unit on the network's `base_mva`.
#[derive(Debug, Clone, PartialEq)]
pub struct Injections {
    /// Active load per bus.
    pub pd_pu: Vec<f64>,
    /// Reactive load per bus.
    pub qd_pu: Vec<f64>,
    /// Active generation per generator (the slack generator's entry is ignored).
    pub pg_pu: Vec<f64>,
    /// Voltage setpoint per generator (> 0). A bus is regulated at the mean of the setpoints of
    /// the generators on it.
    pub vg_pu: Vec<f64>,
}

/// Solver settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveOptions {
    /// Enforce generator reactive limits (pandapower `enforce_q_lims`, MATPOWER `qlim = 1`).
    pub enforce_q_lims: bool,
    /// Convergence threshold on the largest absolute P/Q mismatch, pu (finite, > 0).
    pub tol: f64,
    /// Newton iterations allowed per Newton run (each Q-limit round is one run).
    pub max_iter: usize,
}

impl Default for SolveOptions {
    /// Q limits enforced, `tol = 1e-8` pu, `max_iter = 30`.
    fn default() -> Self {
        SolveOptions {
            enforce_q_lims: true,
            tol: 1e-8,
            max_iter: 30,
        }
    }
}

impl SolveOptions {
    /// The defaults with Q limits off (Q unlimited, as Grid2Op's pandapower backend does).
    pub fn without_q_lims() -> Self {
        SolveOptions {
            enforce_q_lims: false,
            ..SolveOptions::default()
        }
    }
}

/// Initial point of the Newton iterations.
#[derive(Debug, Clone, Copy)]
pub enum Start<'a> {
    /// |V| = 1 pu and angle 0 everywhere, then every generator bus at its setpoint.
    Flat,
    /// |V| and angles of a previous solution (of the same network); generator buses are still set
    /// to their current setpoints.
    Warm(&'a Solution),
}

/// Result of a solve. Non-convergence is reported here (`converged = false`, the fields hold the
/// last iterate), not as an error.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Solution {
    /// Whether every Newton run met the tolerance.
    pub converged: bool,
    /// Newton iterations, summed over all Q-limit rounds.
    pub iterations: usize,
    /// Number of Newton runs (1 + the Q-limit rounds that found new violations).
    pub rounds: usize,
    /// Bus voltage magnitudes, pu.
    pub vm_pu: Vec<f64>,
    /// Bus voltage angles, radians (slack bus = 0).
    pub va_rad: Vec<f64>,
    /// Reactive output per generator, pu (fixed ones at their limit; the slack included).
    pub qg_pu: Vec<f64>,
    /// Active output of the slack generator, pu.
    pub pg_slack_pu: f64,
    /// Ids of the generators whose Q was fixed at a violated limit, ascending (Q limits on only).
    pub gens_at_q_limit: Vec<usize>,
    /// Largest absolute P/Q mismatch at the returned point, pu.
    pub max_mismatch_pu: f64,
}

impl Solution {
    /// Bus voltage angles in degrees.
    pub fn va_deg(&self) -> Vec<f64> {
        self.va_rad.iter().map(|a| a.to_degrees()).collect()
    }
}

/// Bad solver input (non-convergence is not an error, see [`Solution::converged`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PfError {
    /// A vector has the wrong length.
    #[error("{field}: expected {expected} values, got {actual}")]
    Length {
        /// The field, e.g. `pd_pu` or `warm_start.vm_pu`.
        field: &'static str,
        /// Length required (buses or generators of the network).
        expected: usize,
        /// Length given.
        actual: usize,
    },
    /// A value is NaN or infinite.
    #[error("{field}[{index}] = {value}: must be finite")]
    NonFinite {
        /// The field.
        field: &'static str,
        /// Index in it.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A voltage (setpoint or warm-start magnitude) that is not > 0.
    #[error("{field}[{index}] = {value}: must be > 0")]
    NonPositive {
        /// The field.
        field: &'static str,
        /// Index in it.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A solver option out of range.
    #[error("options.{name} = {value}: {requirement}")]
    InvalidOption {
        /// The option.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must satisfy.
        requirement: &'static str,
    },
}

fn check_vec(field: &'static str, v: &[f64], expected: usize) -> Result<(), PfError> {
    if v.len() != expected {
        return Err(PfError::Length {
            field,
            expected,
            actual: v.len(),
        });
    }
    if let Some((index, &value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        return Err(PfError::NonFinite {
            field,
            index,
            value,
        });
    }
    Ok(())
}

fn check_positive(field: &'static str, v: &[f64]) -> Result<(), PfError> {
    match v.iter().enumerate().find(|(_, x)| **x <= 0.0) {
        Some((index, &value)) => Err(PfError::NonPositive {
            field,
            index,
            value,
        }),
        None => Ok(()),
    }
}

/// Current role of a bus in the Newton equations.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    Slack,
    Pv,
    Pq,
}

/// Unknown numbering and symbolic LU for one set of bus roles.
#[derive(Debug, Clone)]
struct Config {
    /// `is_pq` per bus (the slack is fixed, every other bus is PV or PQ).
    key: Vec<bool>,
    col_th: Vec<usize>,
    col_v: Vec<usize>,
    dim: usize,
    sym: lu::Symbolic,
    /// Per Ybus nonzero (i, k): value-array positions of dP_i/dθ_k, dQ_i/dθ_k, dP_i/d|V_k|,
    /// dQ_i/d|V_k| (the sink slot where that row or column does not exist).
    jpos: Vec<[u32; 4]>,
}

/// Converged state of one Q-limit round.
#[derive(Debug, Clone, Default)]
struct RoundState {
    key: Vec<bool>,
    vm: Vec<f64>,
    va: Vec<f64>,
}

/// The rounds of the last converged solve, for chained warm starts: when a solve is warm-started
/// from the very solution this solver returned last (`final_*` compare equal), each Q-limit round
/// starts from the matching round of that solve instead of from the previous round's solution.
/// Only the starting points change; every round is still solved to the tolerance.
#[derive(Debug, Clone, Default)]
struct Chain {
    rounds: Vec<RoundState>,
    len: usize,
    final_vm: Vec<f64>,
    final_va: Vec<f64>,
    valid: bool,
}

impl Chain {
    fn continues(&self, sol: &Solution) -> bool {
        self.valid && self.len > 0 && sol.vm_pu == self.final_vm && sol.va_rad == self.final_va
    }

    fn record(&mut self, r: usize, key: &[bool], vm: &[f64], va: &[f64]) {
        if self.rounds.len() <= r {
            self.rounds.push(RoundState::default());
        }
        let st = &mut self.rounds[r];
        st.key.clear();
        st.key.extend_from_slice(key);
        st.vm.clear();
        st.vm.extend_from_slice(vm);
        st.va.clear();
        st.va.extend_from_slice(va);
        self.len = r + 1;
    }

    fn finish(&mut self, vm: &[f64], va: &[f64]) {
        self.final_vm.clear();
        self.final_vm.extend_from_slice(vm);
        self.final_va.clear();
        self.final_va.extend_from_slice(va);
        self.valid = true;
    }
}

/// Most role configurations kept (2^(PV buses) can exist; a handful are met in practice).
const MAX_CONFIGS: usize = 64;

/// Minimum-degree elimination order of the bus graph given by the CSR pattern, without `skip`.
fn min_degree_order(n: usize, row_ptr: &[usize], col: &[usize], skip: usize) -> Vec<usize> {
    let mut adj: Vec<Vec<bool>> = vec![vec![false; n]; n];
    for i in 0..n {
        for &k in &col[row_ptr[i]..row_ptr[i + 1]] {
            if k != i && i != skip && k != skip {
                adj[i][k] = true;
            }
        }
    }
    let mut done = vec![false; n];
    done[skip] = true;
    let mut order = Vec::with_capacity(n.saturating_sub(1));
    for _ in 0..n.saturating_sub(1) {
        let degree = |i: usize| (0..n).filter(|&k| !done[k] && adj[i][k]).count();
        let Some(v) = (0..n).filter(|&i| !done[i]).min_by_key(|&i| (degree(i), i)) else {
            break;
        };
        let nbrs: Vec<usize> = (0..n).filter(|&k| !done[k] && adj[v][k]).collect();
        for &x in &nbrs {
            for &y in &nbrs {
                if x != y {
                    adj[x][y] = true;
                }
            }
        }
        done[v] = true;
        order.push(v);
    }
    order
}

/// Power-flow solver for one network: owns the bus admittance matrix (as real CSR arrays) and all
/// work buffers, so that Newton iterations do not allocate (the symbolic LU of a new set of bus
/// roles is built, and cached, on first use).
///
/// Sized for small networks like IEEE 14: assembly and symbolic analysis use dense `n × n`
/// scratch (fine up to a few hundred buses).
///
/// One `Solver` is not shareable across threads while solving (`&mut self`); clone it, or make
/// one per thread.
#[derive(Debug, Clone)]
pub struct Solver {
    net: Network,
    n: usize,
    // Ybus = G + jB in CSR form, rows sorted by column, diagonal always present.
    row_ptr: Vec<usize>,
    col: Vec<usize>,
    g: Vec<f64>,
    b: Vec<f64>,
    // Per-generator constants.
    gen_bus: Vec<usize>,
    gen_qmin: Vec<f64>,
    gen_qmax: Vec<f64>,
    // Per-bus constants for the Q split.
    bus_qmin: Vec<f64>,
    bus_qmax: Vec<f64>,
    // Per-bus state.
    role: Vec<Role>,
    vm: Vec<f64>,
    va: Vec<f64>,
    e: Vec<f64>,
    f: Vec<f64>,
    p: Vec<f64>,
    q: Vec<f64>,
    p_spec: Vec<f64>,
    q_spec: Vec<f64>,
    vset: Vec<f64>,
    col_th: Vec<usize>,
    col_v: Vec<usize>,
    // Per-nonzero terms of the last power evaluation: a = Re, c = Im of conj(Y_ik)·V_i·conj(V_k).
    a_nz: Vec<f64>,
    c_nz: Vec<f64>,
    // Per-generator Q-limit state.
    gen_fixed: Vec<bool>,
    gen_qfix: Vec<f64>,
    at_limit: Vec<bool>,
    // Fill-reducing elimination order of the buses (minimum degree, slack excluded).
    order: Vec<usize>,
    // Symbolic factorisations, one per set of bus roles met so far.
    configs: Vec<Config>,
    cur: usize,
    key: Vec<bool>,
    // Chained warm starts.
    chain_prev: Chain,
    chain_cur: Chain,
    backup_vm: Vec<f64>,
    backup_va: Vec<f64>,
    // Newton system: Jacobian values in the layout of the current config (+ sink slot); dense
    // matrix for the partial-pivoting fallback.
    dim: usize,
    dense_fallbacks: usize,
    force_dense: bool,
    vals: Vec<f64>,
    inv_vm: Vec<f64>,
    jac: DMatrix<f64>,
    rhs: DVector<f64>,
    perm: Vec<usize>,
}

impl Solver {
    /// Builds the admittance matrix and the work buffers for `net`.
    pub fn new(net: Network) -> Self {
        let n = net.n_bus();
        let mut y = vec![Complex::new(0.0, 0.0); n * n];
        let mut pattern = vec![false; n * n];
        for i in 0..n {
            pattern[i * n + i] = true;
        }
        for br in net.branches() {
            let ys = Complex::new(1.0, 0.0) / Complex::new(br.r_pu, br.x_pu);
            let t = Complex::from_polar(br.tap, br.shift_deg.to_radians());
            let bc = Complex::new(0.0, br.b_pu / 2.0);
            let (fb, tb) = (br.from, br.to);
            y[fb * n + fb] += (ys + bc) / t.norm_sqr();
            y[tb * n + tb] += ys + bc;
            y[fb * n + tb] += -ys / t.conj();
            y[tb * n + fb] += -ys / t;
            pattern[fb * n + tb] = true;
            pattern[tb * n + fb] = true;
        }
        for (i, bus) in net.buses().iter().enumerate() {
            y[i * n + i] += Complex::new(bus.gs_pu, bus.bs_pu);
        }
        let mut row_ptr = Vec::with_capacity(n + 1);
        let (mut col, mut g, mut b) = (Vec::new(), Vec::new(), Vec::new());
        row_ptr.push(0);
        for i in 0..n {
            for k in 0..n {
                if pattern[i * n + k] {
                    col.push(k);
                    g.push(y[i * n + k].re);
                    b.push(y[i * n + k].im);
                }
            }
            row_ptr.push(col.len());
        }
        let nnz = col.len();
        let gens = net.generators();
        let gen_bus: Vec<usize> = gens.iter().map(|g| g.bus).collect();
        let gen_qmin: Vec<f64> = gens.iter().map(|g| g.qmin_pu).collect();
        let gen_qmax: Vec<f64> = gens.iter().map(|g| g.qmax_pu).collect();
        let mut bus_qmin = vec![0.0; n];
        let mut bus_qmax = vec![0.0; n];
        for gn in gens {
            bus_qmin[gn.bus] += gn.qmin_pu;
            bus_qmax[gn.bus] += gn.qmax_pu;
        }
        let ng = gens.len();
        let max_dim = 2 * n.saturating_sub(1);
        let order = min_degree_order(n, &row_ptr, &col, net.slack_bus());
        Solver {
            n,
            row_ptr,
            col,
            g,
            b,
            gen_bus,
            gen_qmin,
            gen_qmax,
            bus_qmin,
            bus_qmax,
            role: vec![Role::Pq; n],
            vm: vec![1.0; n],
            va: vec![0.0; n],
            e: vec![1.0; n],
            f: vec![0.0; n],
            p: vec![0.0; n],
            q: vec![0.0; n],
            p_spec: vec![0.0; n],
            q_spec: vec![0.0; n],
            vset: vec![1.0; n],
            col_th: vec![NONE; n],
            col_v: vec![NONE; n],
            a_nz: vec![0.0; nnz],
            c_nz: vec![0.0; nnz],
            gen_fixed: vec![false; ng],
            gen_qfix: vec![0.0; ng],
            at_limit: vec![false; ng],
            order,
            configs: Vec::new(),
            cur: 0,
            key: vec![false; n],
            chain_prev: Chain::default(),
            chain_cur: Chain::default(),
            backup_vm: vec![1.0; n],
            backup_va: vec![0.0; n],
            dim: 0,
            dense_fallbacks: 0,
            force_dense: false,
            vals: Vec::new(),
            inv_vm: vec![1.0; n],
            jac: DMatrix::zeros(max_dim.max(1), max_dim.max(1)),
            rhs: DVector::zeros(max_dim.max(1)),
            perm: vec![0; max_dim.max(1)],
            net,
        }
    }

    /// The network this solver was built for.
    pub fn network(&self) -> &Network {
        &self.net
    }

    /// Bus admittance matrix entry `Y[i][k]` (zero outside the sparsity pattern or the range).
    pub fn ybus(&self, i: usize, k: usize) -> Complex<f64> {
        if i >= self.n {
            return Complex::new(0.0, 0.0);
        }
        (self.row_ptr[i]..self.row_ptr[i + 1])
            .find(|&idx| self.col[idx] == k)
            .map_or(Complex::new(0.0, 0.0), |idx| {
                Complex::new(self.g[idx], self.b[idx])
            })
    }

    /// Solves the power flow. See the crate docs for the rules (setpoint of a shared bus, Q-limit
    /// algorithm, tolerance).
    pub fn solve(
        &mut self,
        inj: &Injections,
        opts: &SolveOptions,
        start: Start<'_>,
    ) -> Result<Solution, PfError> {
        let mut out = Solution::default();
        self.solve_into(inj, opts, start, &mut out)?;
        Ok(out)
    }

    /// Like [`Solver::solve`], writing into `out` and reusing its vectors (no allocation once
    /// `out` has been filled once). `out` is left unchanged on error.
    pub fn solve_into(
        &mut self,
        inj: &Injections,
        opts: &SolveOptions,
        start: Start<'_>,
        out: &mut Solution,
    ) -> Result<(), PfError> {
        self.validate(inj, opts, &start)?;
        let chained = match start {
            Start::Warm(sol) => self.chain_prev.continues(sol),
            Start::Flat => false,
        };
        self.setup(inj, start);

        let mut iterations = 0;
        let mut rounds = 0;
        let mut converged;
        let mut chain_ok = chained;
        loop {
            self.index_unknowns();
            chain_ok = chain_ok && self.predict_start(rounds);
            let (mut ok, mut it) = self.newton(opts.tol, opts.max_iter);
            if chain_ok && !ok {
                // The predicted start failed: redo the round from the plain one.
                chain_ok = false;
                self.vm.copy_from_slice(&self.backup_vm);
                self.va.copy_from_slice(&self.backup_va);
                let (ok2, it2) = self.newton(opts.tol, opts.max_iter);
                ok = ok2;
                it += it2;
            }
            iterations += it;
            converged = ok;
            if ok {
                self.chain_cur.record(rounds, &self.key, &self.vm, &self.va);
            }
            rounds += 1;
            if !ok || !opts.enforce_q_lims || !self.fix_violations(inj) {
                break;
            }
        }
        if converged {
            self.chain_cur.finish(&self.vm, &self.va);
            std::mem::swap(&mut self.chain_prev, &mut self.chain_cur);
        } else {
            self.chain_prev.valid = false;
        }

        self.write_solution(inj, converged, iterations, rounds, out);
        Ok(())
    }

    /// Warm start along a chain (see [`Chain`]): moves the start of round `r` to the previous
    /// solve's round-`r` solution shifted by what changed since (round 0: that solution itself;
    /// round r > 0: last solution + (previous round r − previous round r − 1)). Returns `false`
    /// (start untouched) when the previous solve took a different path. Keeps the plain start in
    /// the backup buffers.
    fn predict_start(&mut self, r: usize) -> bool {
        let prev = &self.chain_prev;
        if r >= prev.len || prev.rounds[r].key != self.key {
            return false;
        }
        self.backup_vm.copy_from_slice(&self.vm);
        self.backup_va.copy_from_slice(&self.va);
        let cur = &prev.rounds[r];
        if r == 0 {
            self.vm.copy_from_slice(&cur.vm);
            self.va.copy_from_slice(&cur.va);
        } else {
            let before = &prev.rounds[r - 1];
            for i in 0..self.n {
                self.vm[i] += cur.vm[i] - before.vm[i];
                self.va[i] += cur.va[i] - before.va[i];
            }
        }
        for i in 0..self.n {
            if self.role[i] != Role::Pq {
                self.vm[i] = self.vset[i];
            } else if self.vm[i].is_nan() || self.vm[i] <= 0.0 {
                self.vm[i] = self.backup_vm[i];
            }
        }
        self.va[self.net.slack_bus()] = 0.0;
        true
    }

    fn validate(
        &self,
        inj: &Injections,
        opts: &SolveOptions,
        start: &Start<'_>,
    ) -> Result<(), PfError> {
        let (n, ng) = (self.n, self.gen_bus.len());
        check_vec("pd_pu", &inj.pd_pu, n)?;
        check_vec("qd_pu", &inj.qd_pu, n)?;
        check_vec("pg_pu", &inj.pg_pu, ng)?;
        check_vec("vg_pu", &inj.vg_pu, ng)?;
        check_positive("vg_pu", &inj.vg_pu)?;
        if !(opts.tol.is_finite() && opts.tol > 0.0) {
            return Err(PfError::InvalidOption {
                name: "tol",
                value: opts.tol,
                requirement: "must be finite and > 0",
            });
        }
        if let Start::Warm(sol) = start {
            check_vec("warm_start.vm_pu", &sol.vm_pu, n)?;
            check_vec("warm_start.va_rad", &sol.va_rad, n)?;
            check_positive("warm_start.vm_pu", &sol.vm_pu)?;
        }
        Ok(())
    }

    /// Bus roles from the network, specified injections, setpoints and the initial point.
    fn setup(&mut self, inj: &Injections, start: Start<'_>) {
        let n = self.n;
        let slack_gen = self.net.slack_gen();
        for i in 0..n {
            self.p_spec[i] = -inj.pd_pu[i];
            self.q_spec[i] = -inj.qd_pu[i];
            self.vset[i] = 0.0;
            self.role[i] = Role::Pq;
        }
        for (gi, &bus) in self.gen_bus.iter().enumerate() {
            if gi != slack_gen {
                self.p_spec[bus] += inj.pg_pu[gi];
            }
            self.vset[bus] += inj.vg_pu[gi];
            self.role[bus] = Role::Pv;
        }
        for i in 0..n {
            let count = self.net.gens_at_bus(i).len();
            if count > 1 {
                // Mean of the setpoints of the generators sharing the bus.
                self.vset[i] /= count as f64;
            }
        }
        self.role[self.net.slack_bus()] = Role::Slack;
        self.gen_fixed.fill(false);
        self.at_limit.fill(false);

        match start {
            Start::Flat => {
                self.vm.fill(1.0);
                self.va.fill(0.0);
            }
            Start::Warm(sol) => {
                self.vm.copy_from_slice(&sol.vm_pu);
                self.va.copy_from_slice(&sol.va_rad);
            }
        }
        for i in 0..n {
            if self.role[i] != Role::Pq {
                self.vm[i] = self.vset[i];
            }
        }
        self.va[self.net.slack_bus()] = 0.0;
    }

    /// Selects (building it on first use) the unknown numbering and symbolic LU of the current
    /// bus roles. Unknowns are numbered bus by bus in the fill-reducing order: the angle of each
    /// non-slack bus, followed by its magnitude if it is PQ.
    fn index_unknowns(&mut self) {
        for i in 0..self.n {
            self.key[i] = self.role[i] == Role::Pq;
        }
        let found = self.configs.iter().position(|c| c.key == self.key);
        let idx = match found {
            Some(idx) => idx,
            None => {
                if self.configs.len() >= MAX_CONFIGS {
                    self.configs.clear();
                }
                let config = self.build_config();
                if self.vals.len() < config.sym.nnz + 1 {
                    self.vals.resize(config.sym.nnz + 1, 0.0);
                }
                self.configs.push(config);
                self.configs.len() - 1
            }
        };
        self.cur = idx;
        let c = &self.configs[idx];
        self.col_th.copy_from_slice(&c.col_th);
        self.col_v.copy_from_slice(&c.col_v);
        self.dim = c.dim;
    }

    fn build_config(&self) -> Config {
        let n = self.n;
        let mut col_th = vec![NONE; n];
        let mut col_v = vec![NONE; n];
        let mut k = 0;
        for &bus in &self.order {
            col_th[bus] = k;
            k += 1;
            if self.role[bus] == Role::Pq {
                col_v[bus] = k;
                k += 1;
            }
        }
        let dim = k;
        let mut pat = vec![false; dim * dim];
        for i in 0..n {
            for &j in &self.col[self.row_ptr[i]..self.row_ptr[i + 1]] {
                for r in [col_th[i], col_v[i]] {
                    for c in [col_th[j], col_v[j]] {
                        if r != NONE && c != NONE {
                            pat[r * dim + c] = true;
                        }
                    }
                }
            }
        }
        let sym = lu::Symbolic::new(dim, pat);
        let mut jpos = Vec::with_capacity(self.col.len());
        for i in 0..n {
            for &j in &self.col[self.row_ptr[i]..self.row_ptr[i + 1]] {
                let at = |r: usize, c: usize| {
                    if r == NONE || c == NONE {
                        sym.sink()
                    } else {
                        sym.position(r, c)
                    }
                };
                jpos.push([
                    at(col_th[i], col_th[j]),
                    at(col_v[i], col_th[j]),
                    at(col_th[i], col_v[j]),
                    at(col_v[i], col_v[j]),
                ]);
            }
        }
        Config {
            key: self.key.clone(),
            col_th,
            col_v,
            dim,
            sym,
            jpos,
        }
    }

    /// Rectangular voltages and bus powers `P + jQ = V·conj(Y·V)` at the current point; returns the
    /// largest absolute mismatch (NaN-propagating: a NaN gives an infinite result).
    fn evaluate(&mut self) -> f64 {
        for i in 0..self.n {
            let (s, c) = self.va[i].sin_cos();
            self.e[i] = self.vm[i] * c;
            self.f[i] = self.vm[i] * s;
            self.inv_vm[i] = 1.0 / self.vm[i];
        }
        let mut worst: f64 = 0.0;
        for i in 0..self.n {
            let (ei, fi) = (self.e[i], self.f[i]);
            let (mut pi, mut qi) = (0.0, 0.0);
            let range = self.row_ptr[i]..self.row_ptr[i + 1];
            let cols = &self.col[range.clone()];
            let gs = &self.g[range.clone()];
            let bs = &self.b[range.clone()];
            let a_out = &mut self.a_nz[range.clone()];
            let c_out = &mut self.c_nz[range];
            for ((((&k, &g), &b), a_o), c_o) in cols.iter().zip(gs).zip(bs).zip(a_out).zip(c_out) {
                let (ek, fk) = (self.e[k], self.f[k]);
                let re = ei * ek + fi * fk;
                let im = fi * ek - ei * fk;
                let a = g * re + b * im;
                let c = g * im - b * re;
                *a_o = a;
                *c_o = c;
                pi += a;
                qi += c;
            }
            self.p[i] = pi;
            self.q[i] = qi;
            match self.role[i] {
                Role::Slack => {}
                Role::Pv => worst = fmax_nan(worst, pi - self.p_spec[i]),
                Role::Pq => {
                    worst = fmax_nan(worst, pi - self.p_spec[i]);
                    worst = fmax_nan(worst, qi - self.q_spec[i]);
                }
            }
        }
        worst
    }

    /// One Newton run from the current point. Returns (converged, iterations).
    fn newton(&mut self, tol: f64, max_iter: usize) -> (bool, usize) {
        let mut worst = self.evaluate();
        let mut it = 0;
        // `worst` is never NaN (see `fmax_nan`).
        while worst >= tol {
            if it == max_iter || !worst.is_finite() {
                return (false, it);
            }
            self.build_jacobian();
            let sym = &self.configs[self.cur].sym;
            if !self.force_dense && lu::factor_static(&mut self.vals, sym) {
                lu::solve_static(&self.vals, sym, self.rhs.as_mut_slice());
            } else {
                // A weak diagonal pivot: redo this step with partial pivoting.
                self.dense_fallbacks += 1;
                self.build_jacobian();
                let (dim, ld) = (self.dim, self.jac.nrows());
                let sym = &self.configs[self.cur].sym;
                sym.to_dense(&self.vals, self.jac.as_mut_slice(), ld);
                if !lu::factor(self.jac.as_mut_slice(), ld, dim, &mut self.perm) {
                    return (false, it);
                }
                lu::solve(
                    self.jac.as_slice(),
                    ld,
                    dim,
                    &self.perm,
                    self.rhs.as_mut_slice(),
                );
            }
            let dx = self.rhs.as_slice();
            for i in 0..self.n {
                let ct = self.col_th[i];
                if ct != NONE {
                    self.va[i] -= dx[ct];
                }
                let cv = self.col_v[i];
                if cv != NONE {
                    self.vm[i] -= dx[cv];
                }
            }
            it += 1;
            worst = self.evaluate();
        }
        (true, it)
    }

    /// Fills the Jacobian values and the mismatch right-hand side from the last
    /// [`Self::evaluate`] (polar form, unknowns θ and |V|):
    /// off-diagonal `dP_i/dθ_k = c`, `dQ_i/dθ_k = −a`, `dP_i/d|V_k| = a/|V_k|`, `dQ_i/d|V_k| = c/|V_k|`
    /// with `a + jc = conj(Y_ik)·V_i·conj(V_k)`; diagonal `dP_i/dθ_i = c_ii − Q_i`,
    /// `dQ_i/dθ_i = P_i − a_ii`, `dP_i/d|V_i| = (P_i + a_ii)/|V_i|`, `dQ_i/d|V_i| = (Q_i + c_ii)/|V_i|`.
    fn build_jacobian(&mut self) {
        let config = &self.configs[self.cur];
        let v = &mut self.vals[..config.sym.nnz + 1];
        v.fill(0.0);
        let rhs = self.rhs.as_mut_slice();
        for i in 0..self.n {
            let rp = self.col_th[i];
            if rp == NONE {
                continue;
            }
            let rq = self.col_v[i];
            rhs[rp] = self.p[i] - self.p_spec[i];
            if rq != NONE {
                rhs[rq] = self.q[i] - self.q_spec[i];
            }
            let range = self.row_ptr[i]..self.row_ptr[i + 1];
            let cols = &self.col[range.clone()];
            let jpos = &config.jpos[range.clone()];
            let a_nz = &self.a_nz[range.clone()];
            let c_nz = &self.c_nz[range];
            for (((&k, pos), &a), &c) in cols.iter().zip(jpos).zip(a_nz).zip(c_nz) {
                let [p_th, q_th, p_v, q_v] = pos.map(|p| p as usize);
                let inv = self.inv_vm[k];
                if k == i {
                    let (pi, qi) = (self.p[i], self.q[i]);
                    v[p_th] = c - qi;
                    v[q_th] = pi - a;
                    v[p_v] = (pi + a) * inv;
                    v[q_v] = (qi + c) * inv;
                } else {
                    v[p_th] = c;
                    v[q_th] = -a;
                    v[p_v] = a * inv;
                    v[q_v] = c * inv;
                }
            }
        }
    }

    /// Reactive output of generator `gi` at the current point, by the per-bus split rule.
    fn gen_q(&self, gi: usize, qd: &[f64]) -> f64 {
        let bus = self.gen_bus[gi];
        let gens = self.net.gens_at_bus(bus);
        let qbus = self.q[bus] + qd[bus];
        if gens.len() == 1 {
            return qbus;
        }
        let range = self.bus_qmax[bus] - self.bus_qmin[bus];
        if range > 0.0 {
            self.gen_qmin[gi]
                + (qbus - self.bus_qmin[bus]) / range * (self.gen_qmax[gi] - self.gen_qmin[gi])
        } else {
            qbus / gens.len() as f64
        }
    }

    /// Q-limit check after a converged run: fixes every violating generator of a PV bus at its
    /// limit and turns its bus into PQ. Returns whether anything changed.
    fn fix_violations(&mut self, inj: &Injections) -> bool {
        let slack_gen = self.net.slack_gen();
        let mut any = false;
        for gi in 0..self.gen_bus.len() {
            let bus = self.gen_bus[gi];
            if gi == slack_gen || self.gen_fixed[gi] || self.role[bus] != Role::Pv {
                continue;
            }
            let qg = self.gen_q(gi, &inj.qd_pu);
            let limit = if qg > self.gen_qmax[gi] {
                self.gen_qmax[gi]
            } else if qg < self.gen_qmin[gi] {
                self.gen_qmin[gi]
            } else {
                continue;
            };
            self.gen_qfix[gi] = limit;
            self.gen_fixed[gi] = true;
            self.at_limit[gi] = true;
            any = true;
        }
        if !any {
            return false;
        }
        // Switch the buses of the violators to PQ. A non-violating generator sharing such a bus
        // keeps its current Q (fixed), as in MATPOWER/pandapower.
        for gi in 0..self.gen_bus.len() {
            let bus = self.gen_bus[gi];
            if self.at_limit[gi] && self.role[bus] == Role::Pv {
                self.role[bus] = Role::Pq;
                let mut q_gen = 0.0;
                for &gj in self.net.gens_at_bus(bus) {
                    if !self.gen_fixed[gj] {
                        self.gen_qfix[gj] = self.gen_q(gj, &inj.qd_pu);
                        self.gen_fixed[gj] = true;
                    }
                    q_gen += self.gen_qfix[gj];
                }
                self.q_spec[bus] = q_gen - inj.qd_pu[bus];
            }
        }
        true
    }

    fn write_solution(
        &self,
        inj: &Injections,
        converged: bool,
        iterations: usize,
        rounds: usize,
        out: &mut Solution,
    ) {
        let slack_bus = self.net.slack_bus();
        let slack_gen = self.net.slack_gen();
        out.converged = converged;
        out.iterations = iterations;
        out.rounds = rounds;
        out.vm_pu.clear();
        out.vm_pu.extend_from_slice(&self.vm);
        out.va_rad.clear();
        out.va_rad.extend_from_slice(&self.va);
        out.qg_pu.clear();
        for gi in 0..self.gen_bus.len() {
            let q = if self.gen_fixed[gi] {
                self.gen_qfix[gi]
            } else {
                self.gen_q(gi, &inj.qd_pu)
            };
            out.qg_pu.push(q);
        }
        let mut pg_slack = self.p[slack_bus] + inj.pd_pu[slack_bus];
        for &gi in self.net.gens_at_bus(slack_bus) {
            if gi != slack_gen {
                pg_slack -= inj.pg_pu[gi];
            }
        }
        out.pg_slack_pu = pg_slack;
        out.gens_at_q_limit.clear();
        out.gens_at_q_limit
            .extend((0..self.gen_bus.len()).filter(|&gi| self.at_limit[gi]));
        out.max_mismatch_pu = self.current_mismatch();
    }

    fn current_mismatch(&self) -> f64 {
        let mut worst: f64 = 0.0;
        for i in 0..self.n {
            match self.role[i] {
                Role::Slack => {}
                Role::Pv => worst = fmax_nan(worst, self.p[i] - self.p_spec[i]),
                Role::Pq => {
                    worst = fmax_nan(worst, self.p[i] - self.p_spec[i]);
                    worst = fmax_nan(worst, self.q[i] - self.q_spec[i]);
                }
            }
        }
        worst
    }
}

/// `max(acc, |x|)`, with NaN turned into +inf so that it is never taken for convergence.
#[inline]
fn fmax_nan(acc: f64, x: f64) -> f64 {
    let m = x.abs();
    if m.is_nan() {
        f64::INFINITY
    } else if m > acc {
        m
    } else {
        acc
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const REFERENCE: &str = include_str!("../data/reference_public.json");

    fn reference_injections() -> Vec<(bool, Injections)> {
        let v: serde_json::Value = serde_json::from_str(REFERENCE).unwrap();
        v["cases"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| {
                let f = |k: &str, s: f64| -> Vec<f64> {
                    c["inputs"][k]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|x| x.as_f64().unwrap() / s)
                        .collect()
                };
                (
                    c["enforce_q_lims"].as_bool().unwrap(),
                    Injections {
                        pd_pu: f("pd_mw", 100.0),
                        qd_pu: f("qd_mvar", 100.0),
                        pg_pu: f("pg_mw", 100.0),
                        vg_pu: f("vg_pu", 1.0),
                    },
                )
            })
            .collect()
    }

    #[test]
    fn sparse_lu_is_sparse_and_never_falls_back_on_the_reference_cases() {
        let mut s = Solver::new(Network::ieee14());
        for (q1, inj) in reference_injections() {
            let opts = SolveOptions {
                enforce_q_lims: q1,
                ..SolveOptions::default()
            };
            assert!(s.solve(&inj, &opts, Start::Flat).unwrap().converged);
        }
        assert_eq!(s.dense_fallbacks, 0);
        // All-PV (dim 22) and several PV -> PQ switches were met.
        assert!(s.configs.len() >= 5, "{}", s.configs.len());
        for c in &s.configs {
            let dense = c.dim * c.dim * c.dim / 3;
            assert!(
                c.sym.flops() * 8 < dense,
                "dim {}: {} multiply-adds",
                c.dim,
                c.sym.flops()
            );
        }
        // Buses in minimum-degree order, the slack left out.
        assert_eq!(s.order.len(), 13);
        assert!(!s.order.contains(&0));
    }

    #[test]
    fn dense_fallback_gives_the_same_answers() {
        let mut sparse = Solver::new(Network::ieee14());
        let mut dense = Solver::new(Network::ieee14());
        dense.force_dense = true;
        for (q1, inj) in reference_injections() {
            let opts = SolveOptions {
                enforce_q_lims: q1,
                ..SolveOptions::default()
            };
            let a = sparse.solve(&inj, &opts, Start::Flat).unwrap();
            let b = dense.solve(&inj, &opts, Start::Flat).unwrap();
            assert!(b.converged);
            assert_eq!(a.iterations, b.iterations);
            assert_eq!(a.gens_at_q_limit, b.gens_at_q_limit);
            for (x, y) in a.vm_pu.iter().zip(&b.vm_pu) {
                assert!((x - y).abs() < 1e-12);
            }
        }
        assert!(dense.dense_fallbacks > 40);
    }

    #[test]
    fn ybus_has_the_pi_model_entries() {
        let s = Solver::new(Network::ieee14());
        // Line 0-1: ys = 1/(0.01938 + j0.05917), b = 0.0528.
        let ys = Complex::new(1.0, 0.0) / Complex::new(0.01938, 0.05917);
        assert!((s.ybus(0, 1) + ys).norm() < 1e-12);
        // Transformer 3-6 (tap 0.978 on bus 3): Yft = -ys/t.
        let yt = Complex::new(1.0, 0.0) / Complex::new(0.0, 0.20912);
        assert!((s.ybus(3, 6) + yt / 0.978).norm() < 1e-9);
        assert!((s.ybus(6, 3) + yt / 0.978).norm() < 1e-9);
        // Bus 8 carries the 0.19 pu capacitor.
        let row_sum: Complex<f64> = (0..14).map(|k| s.ybus(8, k)).sum();
        let tap_terms = yt_sum_bus8();
        assert!((row_sum - Complex::new(0.0, 0.19) - tap_terms).norm() < 1e-9);
        assert_eq!(s.ybus(0, 13), Complex::new(0.0, 0.0));
        assert_eq!(s.ybus(99, 0), Complex::new(0.0, 0.0));
    }

    /// Row sum of bus 8 without its shunt: only the off-nominal tap of branch 16 (3-8, tap 0.969,
    /// bus 8 on the to side) leaves a residue, ys·(1 − 1/t) with ys = 1/(j0.55618).
    fn yt_sum_bus8() -> Complex<f64> {
        let ys = Complex::new(1.0, 0.0) / Complex::new(0.0, 0.55618);
        ys * (1.0 - 1.0 / 0.969)
    }
}
