//! A batch of N environments stepped together, for training.
//!
//! Each environment has its own random stream (ChaCha stream `i` of the batch seed), so a batch
//! of N is reproducible and its members are independent. Episodes reset automatically at the
//! horizon; the observation of the state reached by the truncated step is kept in
//! [`VecStep::final_obs`] so the learner can bootstrap its value there (SPEC §1).

use rand::SeedableRng;

use crate::{Env, EnvError, EnvRng, StepInfo};

/// The result of one batched step. Slices are indexed `[env * dim + k]`.
#[derive(Debug, Clone, Default)]
pub struct VecStep {
    /// Clean observation of the next step (after an automatic reset for truncated members).
    pub obs: Vec<f64>,
    /// Clean observation of the state the step reached (before any reset).
    pub final_obs: Vec<f64>,
    /// Per-member step info.
    pub info: Vec<StepInfo>,
}

/// N environments of one kind.
#[derive(Debug)]
pub struct VecEnv<E: Env> {
    envs: Vec<E>,
    rngs: Vec<EnvRng>,
    obs_dim: usize,
    act_dim: usize,
    out: VecStep,
}

impl<E: Env> VecEnv<E> {
    /// Builds `n` members with `make(i)` and seeds member `i` with stream `i` of `seed`.
    pub fn new(n: usize, seed: u64, mut make: impl FnMut(usize) -> E) -> Self {
        let envs: Vec<E> = (0..n).map(&mut make).collect();
        let rngs = (0..n)
            .map(|i| {
                let mut r = EnvRng::seed_from_u64(seed);
                r.set_stream(i as u64);
                r
            })
            .collect();
        let (obs_dim, act_dim) = envs
            .first()
            .map_or((0, 0), |e| (e.spec().obs_dim, e.spec().act_dim));
        VecEnv {
            envs,
            rngs,
            obs_dim,
            act_dim,
            out: VecStep {
                obs: vec![0.0; n * obs_dim],
                final_obs: vec![0.0; n * obs_dim],
                info: Vec::with_capacity(n),
            },
        }
    }

    /// Number of members.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// True for an empty batch.
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// The members.
    pub fn envs(&self) -> &[E] {
        &self.envs
    }

    /// The members, mutably (restoring checkpoints).
    pub fn envs_mut(&mut self) -> &mut [E] {
        &mut self.envs
    }

    /// The members' random streams (checkpoints).
    pub fn rngs(&self) -> &[EnvRng] {
        &self.rngs
    }

    /// Replaces the members' random streams (restoring checkpoints); ignored on a length
    /// mismatch.
    pub fn set_rngs(&mut self, rngs: Vec<EnvRng>) {
        if rngs.len() == self.rngs.len() {
            self.rngs = rngs;
        }
    }

    /// Observes every member again (after restoring states); returns the clean observations.
    pub fn observe_all(&mut self) -> &[f64] {
        for (i, env) in self.envs.iter().enumerate() {
            env.observe(
                None,
                &mut self.out.obs[i * self.obs_dim..(i + 1) * self.obs_dim],
            );
        }
        &self.out.obs
    }

    /// Resets every member; returns the clean observations.
    pub fn reset(&mut self) -> &[f64] {
        for (i, (env, rng)) in self.envs.iter_mut().zip(&mut self.rngs).enumerate() {
            env.reset(rng);
            env.observe(
                None,
                &mut self.out.obs[i * self.obs_dim..(i + 1) * self.obs_dim],
            );
        }
        &self.out.obs
    }

    /// Steps every member with `actions` (`n × act_dim`) and optional actuator perturbations
    /// (`n × act_dim`); truncated members are reset.
    pub fn step(
        &mut self,
        actions: &[f64],
        actuator: Option<&[f64]>,
    ) -> Result<&VecStep, EnvError> {
        let (n, od, ad) = (self.envs.len(), self.obs_dim, self.act_dim);
        if actions.len() != n * ad {
            return Err(EnvError::Length {
                what: "batched actions",
                expected: n * ad,
                got: actions.len(),
            });
        }
        if let Some(x) = actuator
            && x.len() != n * ad
        {
            return Err(EnvError::Length {
                what: "batched actuator perturbations",
                expected: n * ad,
                got: x.len(),
            });
        }
        self.out.info.clear();
        for (i, (env, rng)) in self.envs.iter_mut().zip(&mut self.rngs).enumerate() {
            let xi = actuator.map(|x| &x[i * ad..(i + 1) * ad]);
            let info = env.step(&actions[i * ad..(i + 1) * ad], xi)?;
            let slot = i * od..(i + 1) * od;
            env.observe(None, &mut self.out.final_obs[slot.clone()]);
            if info.truncated {
                env.reset(rng);
                env.observe(None, &mut self.out.obs[slot]);
            } else {
                self.out.obs[slot.clone()].copy_from_slice(&self.out.final_obs[slot]);
            }
            self.out.info.push(info);
        }
        Ok(&self.out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lane::{LaneKeeping, LaneParams};

    #[test]
    fn members_are_independent_and_reproducible() {
        let make = |_| LaneKeeping::new(LaneParams::default());
        let mut a = VecEnv::new(4, 9, make);
        let mut b = VecEnv::new(4, 9, make);
        let oa = a.reset().to_vec();
        let ob = b.reset().to_vec();
        assert_eq!(oa, ob);
        assert_ne!(oa[0..3], oa[3..6], "members draw different initial states");
    }

    #[test]
    fn truncation_resets_and_keeps_the_final_observation() {
        let mut p = LaneParams::default();
        p.episode.horizon = 3;
        let mut v = VecEnv::new(2, 1, |_| LaneKeeping::new(p.clone()));
        v.reset();
        for k in 0..3 {
            let out = v.step(&[0.0, 0.0], None).unwrap();
            assert_eq!(out.info[0].truncated, k == 2);
            if k == 2 {
                assert_ne!(out.obs[0..3], out.final_obs[0..3]);
            } else {
                assert_eq!(out.obs, out.final_obs);
            }
        }
        assert!(v.step(&[0.0], None).is_err(), "wrong batch length");
    }
}
