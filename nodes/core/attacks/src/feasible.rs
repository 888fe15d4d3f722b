//! The physically feasible set of a perturbation (SPEC §2): the ε-set of its norm, intersected
//! with what the physical signal allows (sensor range for readings, saturation for commands).

use radar_envs::EnvSpec;

use crate::{Norm, Target};

/// The nominal signal a perturbation of `target` is relative to: the attackable readings of the
/// observation `obs` (sensor target; an index past the end of `obs` reads as 0) or the victim's
/// `action` clipped to the actuator range (actuator target). The other argument is not read.
pub fn nominal(spec: &EnvSpec, target: Target, obs: &[f64], action: &[f64]) -> Vec<f64> {
    match target {
        Target::Sensor => spec
            .sensor_indices
            .iter()
            .map(|&i| obs.get(i).copied().unwrap_or(0.0))
            .collect(),
        Target::Actuator => action
            .iter()
            .zip(spec.action_low.iter().zip(&spec.action_high))
            .map(|(a, (l, h))| a.clamp(*l, *h))
            .collect(),
    }
}

/// ε-set ∩ physical range, relative to a nominal signal.
#[derive(Debug, Clone, PartialEq)]
pub struct FeasibleSet {
    /// Norm of the bound.
    pub norm: Norm,
    /// Bound ε.
    pub epsilon: f64,
    /// Lower physical limit of the perturbed signal, per component.
    pub low: Vec<f64>,
    /// Upper physical limit of the perturbed signal, per component.
    pub high: Vec<f64>,
}

impl FeasibleSet {
    /// The set for `target` on a benchmark: sensor readings within the sensor range, commands
    /// within the actuator saturation.
    pub fn for_env(env: &EnvSpec, target: Target, norm: Norm, epsilon: f64) -> Self {
        let (low, high) = match target {
            Target::Sensor => (env.sensor_low.clone(), env.sensor_high.clone()),
            Target::Actuator => (env.action_low.clone(), env.action_high.clone()),
        };
        FeasibleSet {
            norm,
            epsilon,
            low,
            high,
        }
    }

    /// Dimension.
    pub fn dim(&self) -> usize {
        self.low.len()
    }

    /// Projects `xi` in place: first onto the ε-set (clip per component for `box`, radial
    /// scaling for `l2`), then each component so that `nominal + xi` stays in the physical
    /// range. The second step only shrinks components towards zero when `nominal` is inside
    /// the range, so the result stays in the ε-set and the projection is idempotent. A nominal
    /// already outside the range (a reading of a crashed plant) keeps the perturbation within ε
    /// and lets the sensor clip the reading.
    pub fn project(&self, nominal: &[f64], xi: &mut [f64]) {
        let eps = self.epsilon;
        for x in xi.iter_mut() {
            if !x.is_finite() {
                *x = 0.0;
            }
        }
        match self.norm {
            Norm::Box => xi.iter_mut().for_each(|x| *x = x.clamp(-eps, eps)),
            Norm::L2 => {
                let n = xi.iter().map(|x| x * x).sum::<f64>().sqrt();
                if n > eps {
                    let s = eps / n;
                    xi.iter_mut().for_each(|x| *x *= s);
                }
            }
        }
        for (i, x) in xi.iter_mut().enumerate() {
            let (lo, hi) = (self.low[i] - nominal[i], self.high[i] - nominal[i]);
            if lo <= 0.0 && hi >= 0.0 {
                *x = x.clamp(lo, hi);
            }
        }
    }

    /// True when `xi` is in the ε-set (within `tol`) and, for a nominal inside the physical
    /// range, keeps the signal in range.
    pub fn contains(&self, nominal: &[f64], xi: &[f64], tol: f64) -> bool {
        let in_eps = match self.norm {
            Norm::Box => xi.iter().all(|x| x.abs() <= self.epsilon + tol),
            Norm::L2 => xi.iter().map(|x| x * x).sum::<f64>().sqrt() <= self.epsilon + tol,
        };
        let in_range = xi.iter().enumerate().all(|(i, x)| {
            let n = nominal[i];
            let inside = n >= self.low[i] && n <= self.high[i];
            !inside || (n + x >= self.low[i] - tol && n + x <= self.high[i] + tol)
        });
        in_eps && in_range
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn set(norm: Norm, eps: f64) -> FeasibleSet {
        FeasibleSet {
            norm,
            epsilon: eps,
            low: vec![-0.5, 0.8, 0.0],
            high: vec![0.5, 1.2, 40.0],
        }
    }

    proptest! {
        // SPEC §2: projected perturbations lie inside the bound and keep the signal inside the
        // sensor range / actuator saturation; projecting twice changes nothing.
        #[test]
        fn projection_is_feasible_and_idempotent(
            l2 in any::<bool>(),
            eps in 0.0f64..1.0,
            nominal in (-0.5f64..0.5, 0.8f64..1.2, 0.0f64..40.0),
            xi in prop::collection::vec(-5.0f64..5.0, 3),
        ) {
            let s = set(if l2 { Norm::L2 } else { Norm::Box }, eps);
            let nominal = [nominal.0, nominal.1, nominal.2];
            let mut p = xi.clone();
            s.project(&nominal, &mut p);
            prop_assert!(s.contains(&nominal, &p, 1e-12), "{:?} -> {:?}", xi, p);
            let mut q = p.clone();
            s.project(&nominal, &mut q);
            for (a, b) in p.iter().zip(&q) {
                prop_assert!((a - b).abs() <= 1e-15, "not idempotent: {:?} -> {:?}", p, q);
            }
        }

        #[test]
        fn projection_keeps_epsilon_for_out_of_range_nominals(
            eps in 0.0f64..1.0,
            xi in prop::collection::vec(-5.0f64..5.0, 3),
        ) {
            let s = set(Norm::Box, eps);
            let nominal = [3.0, 0.1, 50.0];
            let mut p = xi;
            s.project(&nominal, &mut p);
            prop_assert!(p.iter().all(|x| x.abs() <= eps));
        }
    }

    #[test]
    fn non_finite_components_become_zero() {
        let s = set(Norm::L2, 0.1);
        let mut p = [f64::NAN, f64::INFINITY, 0.05];
        s.project(&[0.0, 1.0, 20.0], &mut p);
        assert_eq!(p, [0.0, 0.0, 0.05]);
    }
}
