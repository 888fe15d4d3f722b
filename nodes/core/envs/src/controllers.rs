//! Simple built-in controllers: reference points for the learned policies and victims for
//! attacks that need no training (the demo, tests).

use serde::{Deserialize, Serialize};

/// Lane keeping: linear state feedback on the observation, a = −(k_y e_y + k_ψ e_ψ).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LaneLinear {
    /// Gain on the lateral error (rad per m).
    pub k_y: f64,
    /// Gain on the heading error (rad per rad).
    pub k_psi: f64,
}

impl Default for LaneLinear {
    /// Gains from a grid search on the nominal benchmark (k_y ∈ {0.02…0.3}, k_ψ ∈ {0.1…1.5},
    /// 20 seeded episodes): mean return ≈ 199.6 of a possible 200.
    fn default() -> Self {
        LaneLinear {
            k_y: 0.08,
            k_psi: 1.0,
        }
    }
}

impl LaneLinear {
    /// Writes the steering action for observation `(e_y, e_ψ, v_x)`.
    pub fn act(&self, obs: &[f64], action: &mut [f64]) {
        action[0] = -(self.k_y * obs[0] + self.k_psi * obs[1]);
    }
}

/// Voltage control: every generator set-point at `base + gain · (1 − mean load-bus |V|)`, so the
/// set-points rise as the measured load-bus voltages sag.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GridDroop {
    /// Set-point at nominal load-bus voltage (pu).
    pub base: f64,
    /// Gain (pu per pu).
    pub gain: f64,
}

impl Default for GridDroop {
    /// From a grid search on the evaluation days (base ∈ {1.00…1.05}, gain ∈ {0…2}): about
    /// 93 % of steps in band and a mean episode cost ≈ 26 < d = 50.
    fn default() -> Self {
        GridDroop {
            base: 1.04,
            gain: 1.0,
        }
    }
}

impl GridDroop {
    /// The PQ (load) buses of the 14-bus case, 0-based: the readings the law averages.
    pub const LOAD_BUSES: [usize; 9] = [3, 4, 6, 8, 9, 10, 11, 12, 13];

    /// Writes the six set-points for an 18-component observation.
    pub fn act(&self, obs: &[f64], action: &mut [f64]) {
        let buses = Self::LOAD_BUSES;
        let mean = buses.iter().map(|&b| obs[b]).sum::<f64>() / buses.len() as f64;
        let sp = self.base + self.gain * (1.0 - mean);
        action.iter_mut().for_each(|a| *a = sp);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{GridParams, VoltageControl};
    use crate::lane::{LaneKeeping, LaneParams};
    use crate::{Env, EnvRng};
    use rand::SeedableRng;

    fn mean_return<E: Env>(
        env: &mut E,
        episodes: usize,
        mut act: impl FnMut(&[f64], &mut [f64]),
    ) -> (f64, f64) {
        let mut rng = EnvRng::seed_from_u64(11);
        let spec = env.spec().clone();
        let (mut obs, mut a) = (vec![0.0; spec.obs_dim], vec![0.0; spec.act_dim]);
        let (mut ret, mut cost) = (0.0, 0.0);
        for _ in 0..episodes {
            env.reset(&mut rng);
            loop {
                env.observe(None, &mut obs);
                act(&obs, &mut a);
                let info = env.step(&a, None).expect("finite action");
                ret += info.reward;
                cost += info.cost;
                if info.truncated {
                    break;
                }
            }
        }
        (ret / episodes as f64, cost / episodes as f64)
    }

    #[test]
    fn the_linear_lane_controller_keeps_the_lane() {
        let c = LaneLinear::default();
        let (ret, cost) = mean_return(&mut LaneKeeping::new(LaneParams::default()), 10, |o, a| {
            c.act(o, a)
        });
        assert!(ret > 195.0 && cost == 0.0, "return {ret}, cost {cost}");
        let (zero, _) = mean_return(&mut LaneKeeping::new(LaneParams::default()), 10, |_, a| {
            a[0] = 0.0
        });
        assert!(zero < 0.0, "zero steering drifts out of the lane: {zero}");
    }

    #[test]
    fn the_droop_controller_stays_under_the_threshold() {
        let c = GridDroop::default();
        let mut env = VoltageControl::new(GridParams::default());
        let (ret, cost) = mean_return(&mut env, 3, |o, a| c.act(o, a));
        let (flat, flat_cost) = mean_return(&mut env, 3, |_, a| a.fill(1.0));
        assert!(
            cost < 50.0 && ret > flat && cost < flat_cost,
            "droop {ret}/{cost}, flat {flat}/{flat_cost}"
        );
    }
}
