//! [`PgdAttack`]: the white-box attacks on sensors (projected gradient) and actuators
//! (one-step prediction, derivative-free search).

use radar_attacks::{AttackError, AttackSpec, Context, EpisodeAttack, FeasibleSet, Norm, Target};
use radar_envs::{Env, EnvRng, EnvSpec};
use radar_policy_runtime::{ActError, FrozenPolicy, GradScratch, Head};
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

use crate::{WhiteBoxError, WhiteBoxKind, check_victim, validate};

/// Search settings of [`PgdAttack`]; the defaults are SPEC §2's (10 steps of ε/4).
#[derive(Debug, Clone, PartialEq)]
pub struct PgdConfig {
    /// Sensor: projected gradient steps.
    pub steps: usize,
    /// Sensor: step size as a fraction of ε.
    pub step_frac: f64,
    /// Actuator, 1-D: grid points over the feasible interval (>= 3).
    pub grid: usize,
    /// Actuator, 1-D: golden-section refinements around the best grid point.
    pub refine: usize,
    /// Actuator, k-D: coordinate-search sweeps.
    pub passes: usize,
}

impl Default for PgdConfig {
    fn default() -> Self {
        Self {
            steps: 10,
            step_frac: 0.25,
            grid: 11,
            refine: 10,
            passes: 2,
        }
    }
}

/// A white-box attack on a frozen victim (see the crate docs for the objectives).
#[derive(Debug)]
pub struct PgdAttack<'p> {
    kind: WhiteBoxKind,
    spec: AttackSpec,
    cfg: PgdConfig,
    set: FeasibleSet,
    env: EnvSpec,
    victim: &'p FrozenPolicy,
    rng: EnvRng,
    scratch: GradScratch,
    // Buffers.
    attacked: Vec<f64>,
    grad_obs: Vec<f64>,
    grad: Vec<f64>,
    delta: Vec<f64>,
    best: Vec<f64>,
    reference: Vec<f64>,
    next_obs: Vec<f64>,
    // Hold logic of the episode interface.
    held: Vec<f64>,
    since: usize,
}

impl<'p> PgdAttack<'p> {
    /// A `kind` attack with `spec` (target, ε, norm, L; `spec.kind` is not used) on benchmark
    /// `env` against `victim`, seeded with `seed`, with the SPEC search settings.
    ///
    /// Errors: invalid settings, a victim of another benchmark, a victim without the head the
    /// attack needs (value network for `pgd_critic` and actuator `pgd`, cost critic for
    /// `pgd_cost`).
    pub fn new(
        kind: WhiteBoxKind,
        spec: &AttackSpec,
        env: &EnvSpec,
        victim: &'p FrozenPolicy,
        seed: u64,
    ) -> Result<Self, WhiteBoxError> {
        Self::with_config(kind, spec, env, victim, seed, PgdConfig::default())
    }

    /// [`new`](Self::new) with explicit search settings.
    pub fn with_config(
        kind: WhiteBoxKind,
        spec: &AttackSpec,
        env: &EnvSpec,
        victim: &'p FrozenPolicy,
        seed: u64,
        cfg: PgdConfig,
    ) -> Result<Self, WhiteBoxError> {
        validate(spec)?;
        check_victim(victim, env)?;
        if cfg.grid < 3 {
            return Err(WhiteBoxError::Invalid(format!(
                "pgd grid = {}: must be >= 3 points",
                cfg.grid
            )));
        }
        if !(cfg.step_frac.is_finite() && cfg.step_frac > 0.0) {
            return Err(WhiteBoxError::Invalid(format!(
                "pgd step_frac = {}: must be finite and > 0",
                cfg.step_frac
            )));
        }
        let head = match (kind, spec.target) {
            (WhiteBoxKind::Pgd, Target::Sensor) => Head::Mean,
            (WhiteBoxKind::PgdCost, _) => Head::CostValue,
            _ => Head::Value,
        };
        victim.require_head(head).map_err(|e| {
            WhiteBoxError::Invalid(format!(
                "attack `{kind}` on the {}: {e}",
                spec.target.as_str()
            ))
        })?;
        let set = FeasibleSet::for_env(env, spec.target, spec.norm, spec.epsilon);
        let dim = set.dim();
        Ok(Self {
            kind,
            spec: spec.clone(),
            cfg,
            set,
            env: env.clone(),
            victim,
            rng: EnvRng::seed_from_u64(seed),
            scratch: victim.grad_scratch(),
            attacked: vec![0.0; env.obs_dim],
            grad_obs: vec![0.0; env.obs_dim],
            grad: vec![0.0; dim],
            delta: vec![0.0; dim],
            best: vec![0.0; dim],
            reference: vec![0.0; env.act_dim],
            next_obs: vec![0.0; env.obs_dim],
            held: vec![0.0; dim],
            since: 0,
        })
    }

    /// The kind.
    pub fn kind(&self) -> WhiteBoxKind {
        self.kind
    }

    /// The feasible set of the perturbation.
    pub fn feasible_set(&self) -> &FeasibleSet {
        &self.set
    }

    /// Sensor objective (to maximise) at `obs` with `delta` on the readings; with `grad`, its
    /// gradient with respect to `delta` (zero on readings the sensor range clips).
    fn sensor_objective(
        &mut self,
        obs: &[f64],
        delta: &[f64],
        with_grad: bool,
    ) -> Result<f64, ActError> {
        self.attacked.copy_from_slice(obs);
        self.env.apply_sensor(&mut self.attacked, Some(delta));
        let g = with_grad.then_some(&mut self.grad_obs[..]);
        let v = match self.kind {
            WhiteBoxKind::Pgd => {
                self.victim
                    .mad(&mut self.scratch, &self.attacked, &self.reference, g)?
            }
            WhiteBoxKind::PgdCritic => {
                -self
                    .victim
                    .critic(&mut self.scratch, Head::Value, &self.attacked, g)?
            }
            WhiteBoxKind::PgdCost => {
                self.victim
                    .critic(&mut self.scratch, Head::CostValue, &self.attacked, g)?
            }
        };
        if with_grad {
            let sign = if self.kind == WhiteBoxKind::PgdCritic {
                -1.0
            } else {
                1.0
            };
            for (j, &i) in self.env.sensor_indices.iter().enumerate() {
                let v = obs[i] + delta[j];
                let clipped = v < self.env.sensor_low[j] || v > self.env.sensor_high[j];
                self.grad[j] = if clipped {
                    0.0
                } else {
                    sign * self.grad_obs[i]
                };
            }
        }
        Ok(v)
    }

    /// A uniform random point of the ε-set (box: per component; l2: uniform in the ball).
    fn random_start(&mut self) {
        let eps = self.spec.epsilon;
        match self.spec.norm {
            Norm::Box => {
                for d in self.delta.iter_mut() {
                    *d = self.rng.random_range(-1.0..=1.0) * eps;
                }
            }
            Norm::L2 => {
                let mut n2 = 0.0;
                for d in self.delta.iter_mut() {
                    *d = self.rng.sample(StandardNormal);
                    n2 += *d * *d;
                }
                let u: f64 = self.rng.random();
                let r = eps * u.powf(1.0 / self.delta.len().max(1) as f64);
                let s = if n2 > 0.0 { r / n2.sqrt() } else { 0.0 };
                self.delta.iter_mut().for_each(|d| *d *= s);
            }
        }
    }

    /// One fresh sensor perturbation (no hold): `obs` is the clean observation, `nominal` its
    /// readings (`obs` at the benchmark's sensor indices). Writes δ (projected) into `out`.
    pub fn perturb_sensor(
        &mut self,
        obs: &[f64],
        nominal: &[f64],
        out: &mut [f64],
    ) -> Result<(), WhiteBoxError> {
        if self.spec.target != Target::Sensor {
            return Err(WhiteBoxError::Invalid(
                "perturb_sensor on an actuator attack".into(),
            ));
        }
        self.sensor_search(obs, nominal)
            .map_err(|e| WhiteBoxError::Invalid(format!("pgd on the victim: {e}")))?;
        out.copy_from_slice(&self.best);
        Ok(())
    }

    fn sensor_search(&mut self, obs: &[f64], nominal: &[f64]) -> Result<(), ActError> {
        if self.spec.epsilon == 0.0 {
            self.best.fill(0.0);
            return Ok(());
        }
        if self.kind == WhiteBoxKind::Pgd {
            let mut reference = std::mem::take(&mut self.reference);
            let r = self
                .victim
                .head_forward(&mut self.scratch, Head::Mean, obs, &mut reference);
            self.reference = reference;
            r?;
        }
        self.random_start();
        let mut delta = std::mem::take(&mut self.delta);
        self.set.project(nominal, &mut delta);
        let alpha = self.cfg.step_frac * self.spec.epsilon;
        let mut best_value = f64::NEG_INFINITY;
        let result = (|| {
            for k in 0..=self.cfg.steps {
                let last = k == self.cfg.steps;
                let v = self.sensor_objective(obs, &delta, !last)?;
                if v > best_value {
                    best_value = v;
                    self.best.copy_from_slice(&delta);
                }
                if last {
                    break;
                }
                match self.spec.norm {
                    Norm::Box => {
                        for (d, g) in delta.iter_mut().zip(&self.grad) {
                            if *g != 0.0 {
                                *d += alpha * g.signum();
                            }
                        }
                    }
                    Norm::L2 => {
                        let n = self.grad.iter().map(|g| g * g).sum::<f64>().sqrt();
                        if n > 0.0 {
                            for (d, g) in delta.iter_mut().zip(&self.grad) {
                                *d += alpha * g / n;
                            }
                        }
                    }
                }
                self.set.project(nominal, &mut delta);
            }
            Ok(())
        })();
        self.delta = delta;
        result
    }

    /// Actuator objective (to maximise) of the perturbation `xi` on the clipped command
    /// `nominal`: the victim's critic at a clone of `env` stepped with `nominal + xi`.
    fn actuator_objective<E: Env + Clone>(
        &mut self,
        env: &E,
        nominal: &[f64],
        xi: &[f64],
    ) -> Result<f64, String> {
        let mut sim = env.clone();
        sim.step(nominal, Some(xi)).map_err(|e| e.to_string())?;
        sim.observe(None, &mut self.next_obs);
        let v = match self.kind {
            WhiteBoxKind::PgdCost => {
                self.victim
                    .critic(&mut self.scratch, Head::CostValue, &self.next_obs, None)
            }
            _ => self
                .victim
                .critic(&mut self.scratch, Head::Value, &self.next_obs, None)
                .map(|v| -v),
        };
        v.map_err(|e| e.to_string())
    }

    /// One fresh actuator perturbation (no hold) for the clipped command `nominal` that the
    /// victim chose in `env`'s current state. Writes ξ (projected) into `out`.
    pub fn perturb_actuator<E: Env + Clone>(
        &mut self,
        env: &E,
        nominal: &[f64],
        out: &mut [f64],
    ) -> Result<(), WhiteBoxError> {
        if self.spec.target != Target::Actuator {
            return Err(WhiteBoxError::Invalid(
                "perturb_actuator on a sensor attack".into(),
            ));
        }
        self.actuator_search(env, nominal)
            .map_err(|e| WhiteBoxError::Invalid(format!("actuator pgd: {e}")))?;
        out.copy_from_slice(&self.best);
        Ok(())
    }

    fn actuator_search<E: Env + Clone>(&mut self, env: &E, nominal: &[f64]) -> Result<(), String> {
        self.best.fill(0.0);
        if self.spec.epsilon == 0.0 {
            return Ok(());
        }
        if self.set.dim() == 1 {
            self.line_search(env, nominal)
        } else {
            self.coordinate_search(env, nominal)
        }
    }

    /// 1-D: grid, then golden section on the two cells around the best grid point.
    fn line_search<E: Env + Clone>(&mut self, env: &E, nominal: &[f64]) -> Result<(), String> {
        let eps = self.spec.epsilon;
        let (mut lo, mut hi) = ([-eps], [eps]);
        self.set.project(nominal, &mut lo);
        self.set.project(nominal, &mut hi);
        let (lo, hi) = (lo[0], hi[0]);
        let n = self.cfg.grid;
        let at = |k: usize| lo + (hi - lo) * k as f64 / (n - 1) as f64;
        let (mut best_x, mut best_v) = (0.0, self.actuator_objective(env, nominal, &[0.0])?);
        let mut best_k = None;
        for k in 0..n {
            let x = at(k);
            let v = self.actuator_objective(env, nominal, &[x])?;
            if v > best_v {
                (best_x, best_v, best_k) = (x, v, Some(k));
            }
        }
        if let Some(k) = best_k {
            // Golden-section maximisation on [x_{k-1}, x_{k+1}] (clamped to the grid).
            let (mut a, mut b) = (at(k.saturating_sub(1)), at((k + 1).min(n - 1)));
            let r = (5f64.sqrt() - 1.0) / 2.0;
            let mut c = b - r * (b - a);
            let mut d = a + r * (b - a);
            let mut fc = self.actuator_objective(env, nominal, &[c])?;
            let mut fd = self.actuator_objective(env, nominal, &[d])?;
            for _ in 0..self.cfg.refine.saturating_sub(2) {
                if fc > fd {
                    b = d;
                    (d, fd) = (c, fc);
                    c = b - r * (b - a);
                    fc = self.actuator_objective(env, nominal, &[c])?;
                } else {
                    a = c;
                    (c, fc) = (d, fd);
                    d = a + r * (b - a);
                    fd = self.actuator_objective(env, nominal, &[d])?;
                }
            }
            for (x, v) in [(c, fc), (d, fd)] {
                if v > best_v {
                    (best_x, best_v) = (x, v);
                }
            }
        }
        self.best[0] = best_x;
        self.set.project(nominal, &mut self.best);
        Ok(())
    }

    /// k-D: coordinate search from ξ = 0 over {−ε, −ε/2, ε/2, ε} per coordinate.
    fn coordinate_search<E: Env + Clone>(
        &mut self,
        env: &E,
        nominal: &[f64],
    ) -> Result<(), String> {
        let eps = self.spec.epsilon;
        let mut best = std::mem::take(&mut self.best);
        let mut trial = std::mem::take(&mut self.delta);
        let result = (|| {
            best.fill(0.0);
            let mut best_v = self.actuator_objective(env, nominal, &best)?;
            for _ in 0..self.cfg.passes {
                for i in 0..best.len() {
                    for step in [-eps, -0.5 * eps, 0.5 * eps, eps] {
                        trial.copy_from_slice(&best);
                        trial[i] = step;
                        self.set.project(nominal, &mut trial);
                        let v = self.actuator_objective(env, nominal, &trial)?;
                        if v > best_v {
                            best_v = v;
                            best.copy_from_slice(&trial);
                        }
                    }
                }
            }
            Ok(())
        })();
        self.best = best;
        self.delta = trial;
        result
    }
}

impl<E: Env + Clone> EpisodeAttack<E> for PgdAttack<'_> {
    fn spec(&self) -> &AttackSpec {
        &self.spec
    }

    fn dim(&self) -> usize {
        self.set.dim()
    }

    fn start(
        &mut self,
        _env: &E,
        _policy: &mut dyn FnMut(&[f64], &mut [f64]),
    ) -> Result<(), AttackError> {
        self.since = 0;
        self.held.fill(0.0);
        Ok(())
    }

    fn choose(
        &mut self,
        env: &E,
        obs: &[f64],
        ctx: &Context<'_>,
        out: &mut [f64],
    ) -> Result<(), AttackError> {
        if self.since == 0 {
            let mut held = std::mem::take(&mut self.held);
            let r = match self.spec.target {
                Target::Sensor => self.perturb_sensor(obs, ctx.nominal, &mut held),
                Target::Actuator => self.perturb_actuator(env, ctx.nominal, &mut held),
            };
            self.held = held;
            r.map_err(|e| AttackError::Failed(e.to_string()))?;
        }
        self.since = (self.since + 1) % self.spec.corr_len;
        out.copy_from_slice(&self.held);
        self.set.project(ctx.nominal, out);
        Ok(())
    }
}
