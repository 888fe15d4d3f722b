//! The state-adversarial regulariser of SA-PPO (Zhang, Chen, Xiao, Li, Liu, Boning & Hsieh 2020,
//! "Robust Deep Reinforcement Learning against Adversarial Perturbations on State
//! Observations", NeurIPS), written from the paper.
//!
//! For the Gaussian policy with a state-independent σ shared by all states,
//! KL(π(·|s) ‖ π(·|ŝ)) = ½ Σ_j ((μ_j(ŝ) − μ_j(s))/σ_j)², so the regulariser added to the PPO loss
//! is
//!
//! ```text
//! κ · mean_s max_{‖δ‖∞ ≤ ε} Σ_j ((μ_j(s + δ) − μ_j(s)) / σ_j)²
//! ```
//!
//! (twice the KL; the constant goes into κ). `s` are the **normalised** observations of the
//! minibatch, so ε is in normalised units. The inner maximum is approximated by projected sign
//! gradient ascent from a uniform random start in the ε-ball: [`SaConfig::pgd_steps`] steps of
//! ε/4, optionally with Gaussian (SGLD) noise of [`SaConfig::sgld_noise`]·ε per step. σ is
//! detached in the regulariser (the policy must not shrink it by widening its noise); the
//! gradient flows through both μ(ŝ) and μ(s), with δ held fixed. ε grows linearly from 0 over
//! the first [`SaConfig::ramp_fraction`] of training ([`sa_epsilon`]), as SA-PPO schedules it.
//! The random starts and SGLD noise come from the run's seeded stream.

use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal, Uniform};
use tch::{Kind, Tensor};

use crate::config::SaConfig;
use crate::{ActorCritic, LearnError};

/// ε after `steps` of `total_steps`: linear from 0 to `cfg.epsilon` over the first
/// `cfg.ramp_fraction` of training, then constant (`ramp_fraction = 0`: constant from the start).
pub fn sa_epsilon(cfg: &SaConfig, steps: u64, total_steps: u64) -> f64 {
    crate::config::linear_ramp(cfg.epsilon, cfg.ramp_fraction, steps, total_steps)
}

/// Σ_j ((μ_j(obs + δ) − μ_j(obs))/σ_j)² averaged over the batch, with the graph to the policy.
fn divergence(
    ac: &ActorCritic,
    obs: &Tensor,
    delta: &Tensor,
    clean_mean: &Tensor,
    inv_std: &Tensor,
) -> Result<Tensor, LearnError> {
    let adv_mean = ac.mean(&obs.f_add(delta)?)?;
    Ok(adv_mean
        .f_sub(clean_mean)?
        .f_mul(inv_std)?
        .f_square()?
        .f_sum_dim_intlist(-1, false, Kind::Float)?
        .f_mean(Kind::Float)?)
}

/// The regulariser on the batch `obs` (normalised, `[B, obs_dim]`) at bound `epsilon`: the
/// inner maximisation by PGD, then the value at the perturbation found, as a tensor with its
/// graph to the policy (add `κ ·` it to the loss). `epsilon = 0` gives exactly 0 and draws
/// nothing from `rng`.
pub(crate) fn regulariser(
    ac: &ActorCritic,
    obs: &Tensor,
    epsilon: f64,
    cfg: &SaConfig,
    rng: &mut ChaCha8Rng,
) -> Result<Tensor, LearnError> {
    let inv_std = ac.log_std().f_detach()?.f_neg()?.f_exp()?;
    let shape = obs.size();
    let numel = obs.numel();
    let start: Vec<f32> = if epsilon > 0.0 {
        let u = Uniform::new_inclusive(-epsilon, epsilon)
            .map_err(|e| LearnError::Config(format!("sa.epsilon = {epsilon}: {e}")))?;
        (0..numel).map(|_| u.sample(rng) as f32).collect()
    } else {
        vec![0.0; numel]
    };
    let mut delta = Tensor::from_slice(&start).f_view(shape.as_slice())?;
    let clean = tch::no_grad(|| ac.mean(obs))?;
    let alpha = epsilon / 4.0;
    if epsilon > 0.0 {
        for _ in 0..cfg.pgd_steps {
            let d = delta.f_detach()?.f_set_requires_grad(true)?;
            let div = divergence(ac, obs, &d, &clean, &inv_std)?;
            let grad = Tensor::f_run_backward(&[&div], &[&d], false, false)?;
            let sign = grad
                .first()
                .ok_or_else(|| LearnError::Input("internal bug: no PGD gradient".into()))?
                .f_sign()?;
            let mut next = delta.f_add(&sign.f_mul_scalar(alpha)?)?;
            if cfg.sgld_noise > 0.0 {
                let noise: Vec<f32> = (0..numel)
                    .map(|_| {
                        let z: f64 = StandardNormal.sample(rng);
                        (z * cfg.sgld_noise * epsilon) as f32
                    })
                    .collect();
                next = next.f_add(&Tensor::from_slice(&noise).f_view(shape.as_slice())?)?;
            }
            delta = next.f_clamp(-epsilon, epsilon)?.f_detach()?;
        }
    }
    let clean_graph = ac.mean(obs)?;
    divergence(ac, obs, &delta, &clean_graph, &inv_std)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn epsilon_ramps_linearly_then_holds() {
        let cfg = SaConfig {
            epsilon: 0.2,
            ramp_fraction: 0.25,
            ..SaConfig::default()
        };
        let total = 1000;
        assert_eq!(sa_epsilon(&cfg, 0, total), 0.0);
        assert!((sa_epsilon(&cfg, 125, total) - 0.1).abs() < 1e-12);
        assert!((sa_epsilon(&cfg, 250, total) - 0.2).abs() < 1e-12);
        assert_eq!(sa_epsilon(&cfg, 900, total), 0.2);
        let increments: Vec<f64> = (0..=5)
            .map(|k| sa_epsilon(&cfg, k * 50, total))
            .collect::<Vec<_>>()
            .windows(2)
            .map(|w| w[1] - w[0])
            .collect();
        assert!(
            increments.iter().all(|d| (d - 0.04).abs() < 1e-12),
            "{increments:?}"
        );
        let flat = SaConfig {
            ramp_fraction: 0.0,
            ..cfg
        };
        assert_eq!(sa_epsilon(&flat, 0, total), 0.2);
    }
}
