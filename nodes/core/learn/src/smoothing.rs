//! The certificate of the randomized-smoothing baseline `rs_rl`.
//!
//! The deployed `rs_rl` policy is the smoothed policy of `radar-policy-runtime`
//! (`FrozenPolicy::act_smoothed`): per action component k,
//! `ā_k(o) = E_{ε∼N(0, I)}[h_k(o + σε)]` with `h_k = clip(f_k(·), l_k, u_k)` the base policy's
//! clipped action, estimated by the mean over `samples` noisy copies of the **raw**
//! observation.
//!
//! **Bound used** (the Gaussian-smoothing Lipschitz bound of Salman et al. 2019, "Provably
//! Robust Deep Learning via Adversarially Trained Smoothed Classifiers", NeurIPS, Appendix A,
//! Lemma 1, applied per output component as Kumar, Levine & Feizi 2022, "Policy Smoothing for
//! Provably Robust Reinforcement Learning", ICLR, do for smoothed policies): for any measurable
//! `h: ℝⁿ → [l, u]`, `ā = E[h(· + σε)]` is `L = (u − l)/(σ√(2π))`-Lipschitz in ℓ2:
//!
//! `|ā(o + δ) − ā(o)| ≤ (u − l)·‖δ‖₂ / (σ√(2π))`.
//!
//! Proof sketch (the constant for the range [l, u]): `∇ā(o)·e = E[h(o + σε)(εᵀe)]/σ` for a
//! unit vector e; writing h = (l+u)/2 + g with |g| ≤ (u−l)/2 and `E[εᵀe] = 0`, this is at most
//! `(u − l)/2 · E|Z|/σ = (u − l)/(σ√(2π))` for Z ∼ N(0, 1).
//!
//! Assumptions: (1) the action range is clipped, i.e. each component of the base policy is
//! bounded in [l_k, u_k], which the frozen format guarantees (`action_low`, `action_high`);
//! (2) the noise is isotropic Gaussian with the same σ on every **raw** observation component
//! (before normalisation, as the runtime adds it), so the radius is in raw observation units;
//! (3) the bound holds for the exact expectation. The deployed mean over N samples deviates from
//! it by at most `(u − l)·√(ln(2/α)/(2N))` with probability 1 − α per component (Hoeffding),
//! reported as `mc_halfwidth_99` for α = 0.01.
//!
//! The **certified radius** reported for a tolerance τ (a fraction of each actuator range) is
//! the ℓ2 radius within which no smoothed action component can move by more than τ·(u − l):
//! `R = τ·(u − l)/L = τ·σ·√(2π)`, the same for every component.

use serde::{Deserialize, Serialize};

/// The certificate of a smoothed policy (see the module docs for the bound).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SmoothingCertificate {
    /// Noise σ (raw observation units).
    pub sigma: f64,
    /// Noisy copies averaged at deployment.
    pub samples: usize,
    /// Per action component, the ℓ2 Lipschitz constant `(u − l)/(σ√(2π))` of the smoothed
    /// action.
    pub lipschitz: Vec<f64>,
    /// The tolerance τ of the radius, as a fraction of each actuator range.
    pub tolerance: f64,
    /// The certified ℓ2 radius `τ·σ·√(2π)`: within it no smoothed action component moves by
    /// more than `τ·(u − l)`.
    pub radius: f64,
    /// Per action component, the 99 % Hoeffding half-width `(u − l)·√(ln(200)/(2N))` of the
    /// N-sample estimate around the exact smoothed action.
    pub mc_halfwidth_99: Vec<f64>,
}

/// The certificate for noise `sigma`, action bounds `low`/`high`, tolerance `tolerance` and
/// `samples` noisy copies.
pub fn certificate(
    sigma: f64,
    samples: usize,
    low: &[f64],
    high: &[f64],
    tolerance: f64,
) -> SmoothingCertificate {
    let root_2pi = (2.0 * std::f64::consts::PI).sqrt();
    let ranges: Vec<f64> = low.iter().zip(high).map(|(l, u)| u - l).collect();
    let hoeffding = ((2.0f64 / 0.01).ln() / (2.0 * samples.max(1) as f64)).sqrt();
    SmoothingCertificate {
        sigma,
        samples,
        lipschitz: ranges.iter().map(|w| w / (sigma * root_2pi)).collect(),
        tolerance,
        radius: tolerance * sigma * root_2pi,
        mc_halfwidth_99: ranges.iter().map(|w| w * hoeffding).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn radius_and_lipschitz_constants_agree() {
        let c = certificate(0.1, 100, &[-0.5, 0.95], &[0.5, 1.05], 0.1);
        for (k, w) in [1.0, 0.1].iter().enumerate() {
            // Moving by the radius changes the action by at most τ·(u − l).
            assert!((c.lipschitz[k] * c.radius - 0.1 * w).abs() < 1e-12);
        }
        assert!((c.radius - 0.1 * 0.1 * (2.0 * std::f64::consts::PI).sqrt()).abs() < 1e-15);
        assert!(c.mc_halfwidth_99[0] > c.mc_halfwidth_99[1]);
    }
}
