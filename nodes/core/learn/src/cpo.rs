//! Constrained Policy Optimization (Achiam, Held, Tamar & Abbeel 2017, "Constrained Policy
//! Optimization", ICML; the step of their §6 and the dual of their Appendix 10.2), written from
//! the paper.
//!
//! One policy step solves the linearised trust-region problem
//!
//! ```text
//! max_x  gᵀx   s.t.   ½ xᵀ H x ≤ δ,   c + bᵀx ≤ 0
//! ```
//!
//! with `g` the gradient of the reward surrogate `mean(ρ·Â_r)`, `b` the gradient of the cost
//! surrogate `mean(ρ·Â_c)` (ρ the probability ratio to the rollout policy), `H` the Fisher
//! matrix (the Hessian of the mean KL(old ‖ new), by double backpropagation, plus `damping·I`)
//! and `c = (Ĵc − d) / T` the constraint margin per step (the surrogate is a per-step mean, T
//! the horizon). `H⁻¹g` and `H⁻¹b` come from [`conjugate_gradient`]. With `q = gᵀH⁻¹g`,
//! `r = gᵀH⁻¹b`, `s = bᵀH⁻¹b`, the Lagrange dual (minimised over λ, ν ≥ 0) is
//!
//! ```text
//! D(λ, ν) = (q − 2νr + ν²s) / (2λ) + λδ − νc,     x* = H⁻¹(g − ν* b) / λ*
//! ```
//!
//! whose inner minimum over ν is ν*(λ) = max(0, (λc + r)/s); [`solve_dual`] picks λ* from the
//! two branches (ν > 0 and ν = 0) and returns the case (see [`CpoCase`]). When the trust region
//! holds no feasible point it returns the infeasible **recovery** step
//! `x = −√(2δ/s) H⁻¹b`, which purely decreases the cost surrogate. A backtracking line search
//! then shrinks the step until the measured mean KL is at most δ and the cost surrogate
//! satisfies the constraint (`c + Δ_c ≤ 0` when the current policy is feasible; `Δ_c ≤ 0`, a
//! decrease, when it is not), and, in the feasible case, the reward surrogate did not
//! decrease. A step that never passes is rejected and the policy stays put.

use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

use crate::config::CpoConfig;
use crate::{ActorCritic, LearnError};

/// Guards divisions by quantities that can vanish.
const EPS: f64 = 1e-8;

/// Which case of the dual a CPO step fell into.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CpoCase {
    /// The constraint cannot bind inside the trust region (the current policy is feasible and
    /// the constraint boundary misses the trust region, or the cost gradient vanishes): the
    /// natural-gradient (TRPO) step `√(2δ/q) H⁻¹g`.
    #[default]
    Unconstrained,
    /// The current policy is feasible and the constraint boundary cuts the trust region.
    Feasible,
    /// The current policy is infeasible, but part of the trust region is feasible.
    Infeasible,
    /// The current policy is infeasible and the whole trust region too: the recovery step
    /// `−√(2δ/s) H⁻¹b`, which only decreases the cost.
    Recovery,
}

/// The solution of the dual: the step is `x = coef_g·H⁻¹g + coef_b·H⁻¹b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CpoDual {
    /// The case.
    pub case: CpoCase,
    /// λ* (0 in recovery).
    pub lambda: f64,
    /// ν* (the recovery step length `√(2δ/s)` in recovery).
    pub nu: f64,
    /// Coefficient of `H⁻¹g` in the step.
    pub coef_g: f64,
    /// Coefficient of `H⁻¹b` in the step.
    pub coef_b: f64,
}

/// Solves the CPO dual for `q = gᵀH⁻¹g`, `r = gᵀH⁻¹b`, `s = bᵀH⁻¹b`, the margin `c` (the
/// constraint is `c + bᵀx ≤ 0`) and the trust region `½xᵀHx ≤ delta` (see the module docs).
pub fn solve_dual(q: f64, r: f64, s: f64, c: f64, delta: f64) -> CpoDual {
    let trpo = |case| {
        let lambda = (q / (2.0 * delta)).sqrt();
        CpoDual {
            case,
            lambda,
            nu: 0.0,
            coef_g: 1.0 / (lambda + EPS),
            coef_b: 0.0,
        }
    };
    // A vanishing cost gradient: nothing to trade off (and no direction that lowers the cost);
    // the line search still refuses a step that raises the cost surrogate of an infeasible
    // policy.
    if s <= EPS {
        return trpo(CpoCase::Unconstrained);
    }
    let a = (q - r * r / s).max(0.0);
    let b = 2.0 * delta - c * c / s;
    if c < 0.0 && b < 0.0 {
        return trpo(CpoCase::Unconstrained);
    }
    if c >= 0.0 && b < 0.0 {
        let nu = (2.0 * delta / s).sqrt();
        return CpoDual {
            case: CpoCase::Recovery,
            lambda: 0.0,
            nu,
            coef_g: 0.0,
            coef_b: -nu,
        };
    }
    // Branch a: λc + r > 0 (ν* > 0); branch b: λc + r ≤ 0 (ν* = 0). Each branch's objective is
    // convex in λ > 0; its minimiser is projected onto the branch's interval.
    let inf = f64::INFINITY;
    let (la, lb): ((f64, f64), (f64, f64)) = if c == 0.0 {
        if r > 0.0 {
            ((0.0, inf), (inf, inf))
        } else {
            ((inf, inf), (0.0, inf))
        }
    } else {
        let l0 = (-r / c).max(0.0);
        if c < 0.0 {
            ((0.0, l0), (l0, inf))
        } else {
            ((l0, inf), (0.0, l0))
        }
    };
    let proj = |x: f64, (lo, hi): (f64, f64)| x.clamp(lo, hi);
    let d_a = |l: f64| 0.5 * (a / (l + EPS) + b * l) - r * c / s;
    let d_b = |l: f64| 0.5 * (q / (l + EPS) + 2.0 * delta * l);
    // An interval with hi ≤ lo is empty (e.g. branch a when c < 0 and r ≤ 0: ν* = 0 always).
    let cand_a = (la.1 > la.0).then(|| proj((a / b.max(EPS)).sqrt(), la));
    let cand_b = (lb.1 > lb.0).then(|| proj((q / (2.0 * delta)).sqrt(), lb));
    let lambda = match (cand_a, cand_b) {
        (Some(x), Some(y)) => {
            if d_a(x) <= d_b(y) {
                x
            } else {
                y
            }
        }
        (Some(x), None) => x,
        (None, Some(y)) => y,
        (None, None) => (q / (2.0 * delta)).sqrt(),
    };
    let nu = ((lambda * c + r) / s).max(0.0);
    CpoDual {
        case: if c < 0.0 {
            CpoCase::Feasible
        } else {
            CpoCase::Infeasible
        },
        lambda,
        nu,
        coef_g: 1.0 / (lambda + EPS),
        coef_b: -nu / (lambda + EPS),
    }
}

/// Conjugate gradient for `A x = b` with `A` symmetric positive definite, given only the
/// products `avp(p) = A p` (Hestenes & Stiefel 1952): at most `iters` iterations, stopping early
/// once the squared residual is below `residual_tol`. Starts from `x = 0`.
pub fn conjugate_gradient(
    mut avp: impl FnMut(&Tensor) -> Result<Tensor, LearnError>,
    b: &Tensor,
    iters: usize,
    residual_tol: f64,
) -> Result<Tensor, LearnError> {
    let mut x = b.f_zeros_like()?;
    let mut r = b.f_detach()?;
    let mut p = r.shallow_clone();
    let mut rr = r.f_dot(&r)?.f_double_value(&[])?;
    for _ in 0..iters {
        if rr < residual_tol {
            break;
        }
        let ap = avp(&p)?;
        let pap = p.f_dot(&ap)?.f_double_value(&[])?;
        if pap <= 0.0 || !pap.is_finite() {
            break;
        }
        let alpha = rr / pap;
        x = x.f_add(&p.f_mul_scalar(alpha)?)?;
        r = r.f_sub(&ap.f_mul_scalar(alpha)?)?;
        let rr_new = r.f_dot(&r)?.f_double_value(&[])?;
        p = r.f_add(&p.f_mul_scalar(rr_new / rr)?)?;
        rr = rr_new;
    }
    Ok(x)
}

/// The policy's variables (`pi.*`, `pi.log_std` included), sorted by name: the parameters CPO
/// steps in.
pub(crate) fn policy_vars(ac: &ActorCritic) -> Vec<Tensor> {
    let mut vars: Vec<(String, Tensor)> = ac
        .var_store()
        .variables()
        .into_iter()
        .filter(|(n, _)| n.starts_with("pi."))
        .collect();
    vars.sort_by(|a, b| a.0.cmp(&b.0));
    vars.into_iter().map(|(_, t)| t).collect()
}

fn flat_grad(
    y: &Tensor,
    vars: &[Tensor],
    keep_graph: bool,
    create_graph: bool,
) -> Result<Tensor, LearnError> {
    let grads = Tensor::f_run_backward(&[y], vars, keep_graph, create_graph)?;
    let parts = grads
        .iter()
        .map(|g| g.f_reshape([-1]))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Tensor::f_cat(&parts, 0)?)
}

fn flat_params(vars: &[Tensor]) -> Result<Tensor, LearnError> {
    let parts = vars
        .iter()
        .map(|v| v.f_detach()?.f_reshape([-1]))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Tensor::f_cat(&parts, 0)?)
}

fn set_params(vars: &mut [Tensor], flat: &Tensor) -> Result<(), LearnError> {
    tch::no_grad(|| {
        let mut off = 0;
        for v in vars.iter_mut() {
            let n = v.numel() as i64;
            let src = flat.f_narrow(0, off, n)?.f_view(v.size().as_slice())?;
            v.f_copy_(&src)?;
            off += n;
        }
        Ok(())
    })
}

/// One rollout's data for a CPO policy step (every tensor over the whole batch).
pub(crate) struct CpoBatch<'a> {
    /// Normalised observations `[B, obs_dim]`.
    pub obs: &'a Tensor,
    /// Actions taken `[B, act_dim]` (network units).
    pub act: &'a Tensor,
    /// Their log-probabilities under the rollout policy `[B]`.
    pub old_logp: &'a Tensor,
    /// Reward advantages (normalised) `[B]`.
    pub adv_r: &'a Tensor,
    /// Cost advantages (centred, in cost units) `[B]`.
    pub adv_c: &'a Tensor,
}

/// What a CPO policy step did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct CpoStats {
    /// The case of the dual.
    pub case: CpoCase,
    /// The constraint margin per step `c = (Ĵc − d)/T`.
    pub margin: f64,
    /// True when the line search accepted a step.
    pub accepted: bool,
    /// Line-search shrinks before acceptance (or the trials spent when rejected).
    pub backtracks: usize,
    /// Mean KL(old ‖ new) of the step taken (0 when rejected).
    pub kl: f64,
    /// Change of the reward surrogate.
    pub reward_surrogate_change: f64,
    /// Change of the cost surrogate.
    pub cost_surrogate_change: f64,
}

/// Mean KL(old ‖ new) of the diagonal Gaussians, the old ones given by `old_mean`, `old_log_std`.
fn mean_kl(
    ac: &ActorCritic,
    obs: &Tensor,
    old_mean: &Tensor,
    old_log_std: &Tensor,
) -> Result<Tensor, LearnError> {
    let mean = ac.mean(obs)?;
    let ls = ac.log_std();
    let var_old = old_log_std.f_mul_scalar(2.0)?.f_exp()?;
    let var_new = ls.f_mul_scalar(2.0)?.f_exp()?;
    let diff2 = old_mean.f_sub(&mean)?.f_square()?;
    let per = ls
        .f_sub(old_log_std)?
        .f_add(&(diff2.f_add(&var_old)?).f_div(&var_new.f_mul_scalar(2.0)?)?)?
        .f_sub_scalar(0.5)?;
    Ok(per
        .f_sum_dim_intlist(-1, false, Kind::Float)?
        .f_mean(Kind::Float)?)
}

fn surrogates(ac: &ActorCritic, batch: &CpoBatch<'_>) -> Result<(Tensor, Tensor), LearnError> {
    let ratio = ac
        .log_prob(batch.obs, batch.act)?
        .f_sub(batch.old_logp)?
        .f_exp()?;
    let lr = ratio.f_mul(batch.adv_r)?.f_mean(Kind::Float)?;
    let lc = ratio.f_mul(batch.adv_c)?.f_mean(Kind::Float)?;
    Ok((lr, lc))
}

/// One CPO policy step on `batch` with margin `c` (see the module docs). The policy's variables
/// are updated in place (or left unchanged when the line search rejects every trial).
pub(crate) fn policy_step(
    ac: &ActorCritic,
    batch: &CpoBatch<'_>,
    c: f64,
    cfg: &CpoConfig,
) -> Result<CpoStats, LearnError> {
    let mut vars = policy_vars(ac);
    let old = flat_params(&vars)?;
    let (old_mean, old_log_std) = tch::no_grad(|| -> Result<_, LearnError> {
        Ok((ac.mean(batch.obs)?, ac.log_std().f_detach()?.copy()))
    })?;
    let (lr, lc) = surrogates(ac, batch)?;
    let (lr0, lc0) = (lr.f_double_value(&[])?, lc.f_double_value(&[])?);
    let g = flat_grad(&lr, &vars, true, false)?;
    let b = flat_grad(&lc, &vars, false, false)?;
    // Fisher-vector products: the gradient of (∇KL · p), ∇KL built once with its graph.
    let kl = mean_kl(ac, batch.obs, &old_mean, &old_log_std)?;
    let kl_grad = flat_grad(&kl, &vars, true, true)?;
    let damping = cfg.damping;
    let mut fvp = |p: &Tensor| -> Result<Tensor, LearnError> {
        let gp = kl_grad.f_dot(&p.f_detach()?)?;
        let hp = flat_grad(&gp, &vars, true, false)?;
        Ok(hp.f_add(&p.f_mul_scalar(damping)?)?)
    };
    let v = conjugate_gradient(&mut fvp, &g, cfg.cg_iters, 1e-10)?;
    let w = conjugate_gradient(&mut fvp, &b, cfg.cg_iters, 1e-10)?;
    let q = g.f_dot(&v)?.f_double_value(&[])?;
    let r = g.f_dot(&w)?.f_double_value(&[])?;
    let s = b.f_dot(&w)?.f_double_value(&[])?;
    let dual = solve_dual(q, r, s, c, cfg.target_kl);
    let step = v
        .f_mul_scalar(dual.coef_g)?
        .f_add(&w.f_mul_scalar(dual.coef_b)?)?;
    drop(kl_grad);
    let mut stats = CpoStats {
        case: dual.case,
        margin: c,
        ..CpoStats::default()
    };
    let feasible = c < 0.0;
    let mut frac = 1.0;
    for j in 0..cfg.backtrack_steps {
        let trial = old.f_add(&step.f_mul_scalar(frac)?)?;
        set_params(&mut vars, &trial)?;
        let (kl, dr, dc) = tch::no_grad(|| -> Result<_, LearnError> {
            let kl = mean_kl(ac, batch.obs, &old_mean, &old_log_std)?.f_double_value(&[])?;
            let (lr, lc) = surrogates(ac, batch)?;
            Ok((
                kl,
                lr.f_double_value(&[])? - lr0,
                lc.f_double_value(&[])? - lc0,
            ))
        })?;
        let cost_ok = if feasible { c + dc <= 0.0 } else { dc <= 0.0 };
        let reward_ok = !feasible || dr >= 0.0;
        stats.backtracks = j;
        if kl.is_finite() && kl <= cfg.target_kl && cost_ok && reward_ok {
            stats.accepted = true;
            stats.kl = kl;
            stats.reward_surrogate_change = dr;
            stats.cost_surrogate_change = dc;
            return Ok(stats);
        }
        frac *= cfg.backtrack_ratio;
    }
    set_params(&mut vars, &old)?;
    stats.backtracks = cfg.backtrack_steps;
    Ok(stats)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    /// Brute force over the trust-region ellipse of a 2-D problem: the best objective among
    /// the feasible points of a fine polar grid (None when none is feasible).
    fn brute_force(h: [[f64; 2]; 2], g: [f64; 2], b: [f64; 2], c: f64, delta: f64) -> Option<f64> {
        // H = L Lᵀ; x = L⁻ᵀ y with ‖y‖ ≤ √(2δ).
        let l11 = h[0][0].sqrt();
        let l21 = h[1][0] / l11;
        let l22 = (h[1][1] - l21 * l21).sqrt();
        let radius = (2.0 * delta).sqrt();
        let mut best: Option<f64> = None;
        for i in 0..=400 {
            for k in 0..1440 {
                let rho = radius * f64::from(i) / 400.0;
                let th = 2.0 * std::f64::consts::PI * f64::from(k) / 1440.0;
                let (y1, y2) = (rho * th.cos(), rho * th.sin());
                // Solve Lᵀ x = y.
                let x2 = y2 / l22;
                let x1 = (y1 - l21 * x2) / l11;
                if c + b[0] * x1 + b[1] * x2 <= 0.0 {
                    let f = g[0] * x1 + g[1] * x2;
                    best = Some(best.map_or(f, |m: f64| m.max(f)));
                }
            }
        }
        best
    }

    fn solve(
        h: [[f64; 2]; 2],
        g: [f64; 2],
        b: [f64; 2],
        c: f64,
        delta: f64,
    ) -> (CpoDual, [f64; 2]) {
        let det = h[0][0] * h[1][1] - h[0][1] * h[1][0];
        let inv = [
            [h[1][1] / det, -h[0][1] / det],
            [-h[1][0] / det, h[0][0] / det],
        ];
        let mv = |m: [[f64; 2]; 2], x: [f64; 2]| {
            [
                m[0][0] * x[0] + m[0][1] * x[1],
                m[1][0] * x[0] + m[1][1] * x[1],
            ]
        };
        let dot = |x: [f64; 2], y: [f64; 2]| x[0] * y[0] + x[1] * y[1];
        let (v, w) = (mv(inv, g), mv(inv, b));
        let dual = solve_dual(dot(g, v), dot(g, w), dot(b, w), c, delta);
        let x = [
            dual.coef_g * v[0] + dual.coef_b * w[0],
            dual.coef_g * v[1] + dual.coef_b * w[1],
        ];
        (dual, x)
    }

    /// Hand-made problems, one per case: the dual's case is the expected one, its step is
    /// feasible, and its objective matches a brute-force search of the trust region.
    #[test]
    fn dual_cases_match_brute_force() {
        let h = [[2.0, 0.5], [0.5, 1.0]];
        let delta = 0.05;
        let cases = [
            // Feasible, the boundary far outside the trust region: natural step.
            ([1.0, 0.3], [0.2, 1.0], -5.0, CpoCase::Unconstrained),
            // Feasible, the boundary cuts the trust region.
            ([1.0, 0.3], [0.2, 1.0], -0.05, CpoCase::Feasible),
            // Feasible, the cost decreases along the reward gradient: the constraint is slack.
            ([1.0, 0.3], [-1.0, -0.3], -0.05, CpoCase::Feasible),
            // Infeasible, a feasible part of the trust region remains.
            ([1.0, 0.3], [0.2, 1.0], 0.05, CpoCase::Infeasible),
        ];
        for (g, b, c, want) in cases {
            let (dual, x) = solve(h, g, b, c, delta);
            assert_eq!(dual.case, want, "g {g:?} b {b:?} c {c}: {dual:?}");
            let kl =
                0.5 * (h[0][0] * x[0] * x[0] + 2.0 * h[0][1] * x[0] * x[1] + h[1][1] * x[1] * x[1]);
            assert!(kl <= delta * (1.0 + 1e-6), "{want:?}: ½xᵀHx = {kl} > δ");
            assert!(
                c + b[0] * x[0] + b[1] * x[1] <= 1e-9,
                "{want:?}: step infeasible"
            );
            let f = g[0] * x[0] + g[1] * x[1];
            let best = brute_force(h, g, b, c, delta).unwrap();
            assert!(
                (f - best).abs() <= 2e-3 * best.abs().max(1e-3),
                "{want:?}: objective {f}, brute force {best}"
            );
        }
    }

    /// Infeasible with the whole trust region infeasible: the recovery step is the steepest
    /// cost descent within the trust region, `bᵀx = −√(2δs)`, and ignores g.
    #[test]
    fn infeasible_trust_region_gives_the_recovery_step() {
        let h = [[2.0, 0.5], [0.5, 1.0]];
        let (g, b, c, delta) = ([1.0, 0.3], [0.2, 1.0], 1.0, 0.05);
        assert_eq!(brute_force(h, g, b, c, delta), None);
        let (dual, x) = solve(h, g, b, c, delta);
        assert_eq!(dual.case, CpoCase::Recovery);
        assert_eq!(dual.coef_g, 0.0);
        let det = 2.0 - 0.25;
        let w = [
            (1.0 * 0.2 - 0.5 * 1.0) / det,
            (-0.5 * 0.2 + 2.0 * 1.0) / det,
        ];
        let s = b[0] * w[0] + b[1] * w[1];
        let bx = b[0] * x[0] + b[1] * x[1];
        assert!((bx + (2.0 * delta * s).sqrt()).abs() < 1e-12, "bᵀx = {bx}");
        // A vanishing cost gradient falls back to the natural step.
        let (dual, _) = solve(h, g, [0.0, 0.0], 1.0, delta);
        assert_eq!(dual.case, CpoCase::Unconstrained);
    }

    #[test]
    fn conjugate_gradient_solves_an_spd_system() {
        let n = 12;
        let m = Tensor::from_slice(
            &(0..n * n)
                .map(|i| ((i * 7919 % 97) as f64 / 97.0) - 0.5)
                .collect::<Vec<_>>(),
        )
        .view([n as i64, n as i64]);
        let a = m.matmul(&m.tr()) + Tensor::eye(n as i64, (Kind::Double, tch::Device::Cpu)) * 0.5;
        let x_true =
            Tensor::from_slice(&(0..n).map(|i| (i as f64 - 5.0) / 3.0).collect::<Vec<_>>());
        let b = a.mv(&x_true);
        let x = conjugate_gradient(|p| Ok(a.mv(p)), &b, n, 1e-20).unwrap();
        let err = (&x - &x_true).abs().max().double_value(&[]);
        assert!(err < 1e-8, "max error {err}");
        // Fewer iterations than the dimension leave a larger residual than n iterations.
        let x3 = conjugate_gradient(|p| Ok(a.mv(p)), &b, 3, 1e-20).unwrap();
        let err3 = (&x3 - &x_true).abs().max().double_value(&[]);
        assert!(err3 > err, "3 iterations: {err3}");
    }
}
