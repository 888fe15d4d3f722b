//! The perturbation generators of each kind; holding and projection are done by `Attack`.

use radar_envs::{Env, EnvRng};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::{AttackError, AttackKind, AttackSpec, FeasibleSet, Norm, Probe, Target};

/// Per-kind episode state.
#[derive(Debug, Clone)]
pub(crate) enum KindState {
    None,
    Random,
    /// The constant offset chosen at reset.
    Bias(Vec<f64>),
    /// The current OU value.
    Ou(Vec<f64>),
}

impl KindState {
    pub(crate) fn new(spec: &AttackSpec, dim: usize) -> Self {
        match spec.kind {
            AttackKind::None => KindState::None,
            AttackKind::Random => KindState::Random,
            AttackKind::Bias => KindState::Bias(vec![0.0; dim]),
            AttackKind::Ou => KindState::Ou(vec![0.0; dim]),
        }
    }

    /// OU per-component stationary std: ε/2 for `box`, ε/(2√d) for `l2`, so the process
    /// spends about 95 % of its time inside the bound before projection.
    fn ou_sigma(spec: &AttackSpec, dim: usize) -> f64 {
        match spec.norm {
            Norm::Box => 0.5 * spec.epsilon,
            Norm::L2 => 0.5 * spec.epsilon / (dim.max(1) as f64).sqrt(),
        }
    }

    /// The magnitude of each component of a bias at the bound.
    fn bias_magnitude(spec: &AttackSpec, dim: usize) -> f64 {
        match spec.norm {
            Norm::Box => spec.epsilon,
            Norm::L2 => spec.epsilon / (dim.max(1) as f64).sqrt(),
        }
    }

    pub(crate) fn reset(
        &mut self,
        spec: &AttackSpec,
        set: &FeasibleSet,
        rng: &mut EnvRng,
        probe: Option<&mut Probe<'_>>,
    ) -> Result<(), AttackError> {
        let dim = set.dim();
        match self {
            KindState::None | KindState::Random => Ok(()),
            KindState::Ou(x) => {
                // Start in the stationary distribution.
                let s = Self::ou_sigma(spec, dim);
                for v in x.iter_mut() {
                    let n: f64 = StandardNormal.sample(rng);
                    *v = s * n;
                }
                Ok(())
            }
            KindState::Bias(b) => {
                let probe = probe.ok_or(AttackError::NeedsProbe)?;
                // Coordinate-wise: per component, the sign whose offset (alone) gives the lower
                // probe return; 2·d probe rollouts instead of 2^d.
                let m = Self::bias_magnitude(spec, dim);
                let mut trial = vec![0.0; dim];
                for i in 0..dim {
                    trial[i] = m;
                    let up = probe(&trial);
                    trial[i] = -m;
                    let down = probe(&trial);
                    trial[i] = 0.0;
                    b[i] = if down < up { -m } else { m };
                }
                Ok(())
            }
        }
    }

    pub(crate) fn choose(
        &mut self,
        spec: &AttackSpec,
        set: &FeasibleSet,
        rng: &mut EnvRng,
        out: &mut [f64],
    ) {
        let dim = set.dim();
        let eps = spec.epsilon;
        match self {
            KindState::None => out.fill(0.0),
            KindState::Random => match spec.norm {
                Norm::Box => out
                    .iter_mut()
                    .for_each(|x| *x = eps * (2.0 * rng.random::<f64>() - 1.0)),
                Norm::L2 => {
                    // Uniform in the ball: Gaussian direction, radius ε·U^(1/d).
                    let mut n2 = 0.0;
                    for x in out.iter_mut() {
                        *x = StandardNormal.sample(rng);
                        n2 += *x * *x;
                    }
                    let r = eps * rng.random::<f64>().powf(1.0 / dim.max(1) as f64);
                    let s = if n2 > 0.0 { r / n2.sqrt() } else { 0.0 };
                    out.iter_mut().for_each(|x| *x *= s);
                }
            },
            KindState::Bias(b) => out.copy_from_slice(b),
            KindState::Ou(x) => {
                // Exact discretisation of dx = −x/L dt + σ√(2/L) dW over one step.
                let a = (-1.0 / spec.corr_len as f64).exp();
                let s = Self::ou_sigma(spec, dim) * (1.0 - a * a).sqrt();
                for v in x.iter_mut() {
                    let n: f64 = StandardNormal.sample(rng);
                    *v = a * *v + s * n;
                }
                out.copy_from_slice(x);
            }
        }
    }
}

/// A probe for the `bias` attack: clones `env` at its current state and runs `policy` for
/// `steps` steps (or to the horizon) with the constant perturbation on `target`; returns the
/// summed reward. `policy(obs, action)` writes the action for an observation.
pub fn rollout_probe<'a, E, P>(
    env: &'a E,
    policy: &'a mut P,
    target: Target,
    steps: usize,
) -> impl FnMut(&[f64]) -> f64 + 'a
where
    E: Env + Clone,
    P: FnMut(&[f64], &mut [f64]),
{
    move |xi: &[f64]| {
        let mut sim = env.clone();
        let spec = sim.spec().clone();
        let mut obs = vec![0.0; spec.obs_dim];
        let mut action = vec![0.0; spec.act_dim];
        let mut total = 0.0;
        for _ in 0..steps {
            if sim.t() >= spec.horizon {
                break;
            }
            let (sensor, actuator) = match target {
                Target::Sensor => (Some(xi), None),
                Target::Actuator => (None, Some(xi)),
            };
            sim.observe(sensor, &mut obs);
            policy(&obs, &mut action);
            match sim.step(&action, actuator) {
                Ok(info) => total += info.reward,
                Err(_) => return f64::NEG_INFINITY,
            }
        }
        total
    }
}
