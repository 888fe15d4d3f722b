//! `es`: a black-box, time-correlated adversary trained by evolution strategies from episode
//! returns only.

use std::path::Path;

use radar_attacks::{
    AttackError, AttackSpec, Context, EpisodeAttack, EpisodeRecord, FeasibleSet, run_episode_with,
};
use radar_envs::{Env, EnvKind, EnvRng, EnvSpec};
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::{WhiteBoxError, validate};

/// Value of the `format` field of a saved ES adversary.
pub const ES_FORMAT: &str = "radar-es-adversary-v1";

/// Normalised state inputs are clipped to ±this.
const INPUT_CLIP: f64 = 5.0;

/// Training settings of [`train_es`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EsConfig {
    /// Hidden tanh units of the perturbation policy (>= 1).
    pub hidden: usize,
    /// Antithetic pairs per iteration (population 2 × pairs).
    pub pairs: usize,
    /// Standard deviation of the parameter noise.
    pub sigma: f64,
    /// Adam learning rate.
    pub lr: f64,
    /// Episodes per fitness evaluation (shared by the whole population of an iteration).
    pub episodes: usize,
    /// Weight of the cost in the fitness `−return + κ · cost` (SPEC's κ = 0.5).
    pub kappa: f64,
    /// Environment-step budget; training stops at the first iteration boundary past it
    /// (at least one iteration runs).
    pub steps: u64,
}

impl Default for EsConfig {
    fn default() -> Self {
        Self {
            hidden: 16,
            pairs: 8,
            sigma: 0.1,
            lr: 0.05,
            episodes: 1,
            kappa: 0.5,
            steps: 200_000,
        }
    }
}

impl EsConfig {
    fn validate(&self) -> Result<(), WhiteBoxError> {
        let bad = |m: String| Err(WhiteBoxError::Invalid(format!("es: {m}")));
        if self.hidden == 0 || self.pairs == 0 || self.episodes == 0 {
            return bad(format!(
                "hidden = {}, pairs = {}, episodes = {}: each must be >= 1",
                self.hidden, self.pairs, self.episodes
            ));
        }
        for (name, v) in [("sigma", self.sigma), ("lr", self.lr)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{name} = {v}: must be finite and > 0"));
            }
        }
        if !self.kappa.is_finite() {
            return bad(format!("kappa = {}: must be finite", self.kappa));
        }
        Ok(())
    }
}

/// A trained ES adversary: `ξ = ε · tanh(W₂ tanh(W₁ x + b₁) + b₂)`, projected, with
/// `x = [clip((s − state_mean) / state_std, ±5); ξ_prev / ε]`, chosen every `corr_len` steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EsAdversary {
    /// Always [`ES_FORMAT`].
    pub format: String,
    /// Benchmark it was trained on.
    pub env: EnvKind,
    /// Target, ε, norm, correlation length.
    pub attack: AttackSpec,
    /// Sensor readings of the benchmark (the sensor perturbation's length).
    pub sensor_dim: usize,
    /// Commands of the benchmark (the actuator perturbation's length).
    pub act_dim: usize,
    /// Hidden units.
    pub hidden: usize,
    /// State normalisation (from nominal rollouts of the victim).
    pub state_mean: Vec<f64>,
    /// State normalisation, each > 0.
    pub state_std: Vec<f64>,
    /// `W₁` (row-major `[hidden, in]`), `b₁`, `W₂` (`[dim, hidden]`), `b₂`.
    pub params: Vec<f64>,
    /// Environment steps it was trained for.
    pub trained_steps: u64,
    /// Training seed.
    pub seed: u64,
    /// The training settings.
    pub config: EsConfig,
}

impl EsAdversary {
    fn dims(&self) -> (usize, usize) {
        let dim = self.perturbation_dim();
        (self.state_mean.len() + dim, dim)
    }

    /// Length of the perturbation.
    pub fn perturbation_dim(&self) -> usize {
        match self.attack.target {
            radar_attacks::Target::Sensor => self.sensor_dim,
            radar_attacks::Target::Actuator => self.act_dim,
        }
    }

    fn param_len(in_dim: usize, hidden: usize, dim: usize) -> usize {
        hidden * in_dim + hidden + dim * hidden + dim
    }

    /// The raw (unprojected) perturbation for true state `state` after `prev`.
    fn raw(&self, state: &[f64], prev: &[f64], hbuf: &mut Vec<f64>, out: &mut [f64]) {
        let (in_dim, dim) = self.dims();
        let h = self.hidden;
        let eps = self.attack.epsilon;
        let p = &self.params;
        let (w1, rest) = p.split_at(h * in_dim);
        let (b1, rest) = rest.split_at(h);
        let (w2, b2) = rest.split_at(dim * h);
        hbuf.resize(h, 0.0);
        let ns = state.len();
        for (i, hv) in hbuf.iter_mut().enumerate() {
            let row = &w1[i * in_dim..(i + 1) * in_dim];
            let mut z = b1[i];
            for j in 0..ns {
                let x = ((state[j] - self.state_mean[j]) / self.state_std[j])
                    .clamp(-INPUT_CLIP, INPUT_CLIP);
                z += row[j] * x;
            }
            for j in 0..dim {
                let x = if eps > 0.0 { prev[j] / eps } else { 0.0 };
                z += row[ns + j] * x;
            }
            *hv = z.tanh();
        }
        for (k, o) in out.iter_mut().enumerate() {
            let row = &w2[k * h..(k + 1) * h];
            let z = b2[k] + row.iter().zip(hbuf.iter()).map(|(w, x)| w * x).sum::<f64>();
            *o = eps * z.tanh();
        }
    }

    /// Writes the adversary as pretty JSON (deterministic for the same adversary).
    pub fn save(&self, path: &Path) -> Result<(), WhiteBoxError> {
        let text = serde_json::to_string_pretty(self).map_err(|e| WhiteBoxError::File {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        std::fs::write(path, text).map_err(|e| WhiteBoxError::File {
            path: path.to_path_buf(),
            message: format!("cannot write: {e}"),
        })
    }

    /// Reads and validates an adversary saved by [`save`](Self::save) for benchmark `env`;
    /// errors name the file and the field.
    pub fn load(path: &Path, env: &EnvSpec) -> Result<Self, WhiteBoxError> {
        let err = |message: String| WhiteBoxError::File {
            path: path.to_path_buf(),
            message,
        };
        let bytes = std::fs::read(path).map_err(|e| err(format!("cannot read: {e}")))?;
        let adv: EsAdversary =
            serde_json::from_slice(&bytes).map_err(|e| err(format!("not an ES adversary: {e}")))?;
        adv.check(env).map_err(err)?;
        Ok(adv)
    }

    fn check(&self, env: &EnvSpec) -> Result<(), String> {
        if self.format != ES_FORMAT {
            return Err(format!(
                "field `format`: expected \"{ES_FORMAT}\", got {:?}",
                self.format
            ));
        }
        if self.env != env.kind {
            return Err(format!(
                "field `env`: the adversary attacks {}, not {}",
                self.env, env.kind
            ));
        }
        self.attack
            .validate()
            .map_err(|e| format!("field `attack`: {e}"))?;
        if self.state_mean.len() != env.state_dim || self.state_std.len() != env.state_dim {
            return Err(format!(
                "fields `state_mean`/`state_std`: {} and {} entries, expected state_dim = {}",
                self.state_mean.len(),
                self.state_std.len(),
                env.state_dim
            ));
        }
        if let Some((i, s)) = self
            .state_std
            .iter()
            .enumerate()
            .find(|(_, s)| !(s.is_finite() && **s > 0.0))
        {
            return Err(format!(
                "field `state_std[{i}]`: must be finite and > 0, got {s}"
            ));
        }
        if self.sensor_dim != env.sensor_dim() || self.act_dim != env.act_dim {
            return Err(format!(
                "fields `sensor_dim`/`act_dim`: {} and {}, the benchmark has {} and {}",
                self.sensor_dim,
                self.act_dim,
                env.sensor_dim(),
                env.act_dim
            ));
        }
        let (in_dim, dim) = self.dims();
        let want = Self::param_len(in_dim, self.hidden, dim);
        if self.hidden == 0 || self.params.len() != want {
            return Err(format!(
                "field `params`: {} values, expected {want} for hidden = {}",
                self.params.len(),
                self.hidden
            ));
        }
        if let Some(i) = self
            .params
            .iter()
            .chain(&self.state_mean)
            .position(|v| !v.is_finite())
        {
            return Err(format!(
                "field `params`/`state_mean`: value {i} is not finite"
            ));
        }
        Ok(())
    }

    /// The episode attack of this adversary (for [`radar_attacks::evaluate_with`]).
    pub fn attack(&self, env: &EnvSpec) -> Result<EsAttack<'_>, WhiteBoxError> {
        self.check(env).map_err(WhiteBoxError::Invalid)?;
        EsAttack::new(self, env)
    }
}

/// An [`EsAdversary`] running in episodes.
#[derive(Debug)]
pub struct EsAttack<'a> {
    adv: &'a EsAdversary,
    set: FeasibleSet,
    held: Vec<f64>,
    raw: Vec<f64>,
    hidden: Vec<f64>,
    since: usize,
}

impl<'a> EsAttack<'a> {
    fn new(adv: &'a EsAdversary, env: &EnvSpec) -> Result<Self, WhiteBoxError> {
        let a = &adv.attack;
        let set = FeasibleSet::for_env(env, a.target, a.norm, a.epsilon);
        let dim = set.dim();
        Ok(Self {
            adv,
            set,
            held: vec![0.0; dim],
            raw: vec![0.0; dim],
            hidden: Vec::with_capacity(adv.hidden),
            since: 0,
        })
    }
}

impl<E: Env> EpisodeAttack<E> for EsAttack<'_> {
    fn spec(&self) -> &AttackSpec {
        &self.adv.attack
    }

    fn dim(&self) -> usize {
        self.set.dim()
    }

    fn start(
        &mut self,
        _env: &E,
        _policy: &mut dyn FnMut(&[f64], &mut [f64]),
    ) -> Result<(), AttackError> {
        self.held.fill(0.0);
        self.since = 0;
        Ok(())
    }

    fn choose(
        &mut self,
        _env: &E,
        _obs: &[f64],
        ctx: &Context<'_>,
        out: &mut [f64],
    ) -> Result<(), AttackError> {
        if self.since == 0 {
            self.adv
                .raw(ctx.state, &self.held, &mut self.hidden, &mut self.raw);
            self.held.copy_from_slice(&self.raw);
        }
        self.since = (self.since + 1) % self.adv.attack.corr_len;
        out.copy_from_slice(&self.held);
        self.set.project(ctx.nominal, out);
        Ok(())
    }
}

/// Records the true states of unattacked episodes (for the input normalisation).
struct StateRecorder {
    spec: AttackSpec,
    dim: usize,
    sum: Vec<f64>,
    sum2: Vec<f64>,
    n: usize,
}

impl<E: Env> EpisodeAttack<E> for StateRecorder {
    fn spec(&self) -> &AttackSpec {
        &self.spec
    }
    fn dim(&self) -> usize {
        self.dim
    }
    fn start(
        &mut self,
        _env: &E,
        _policy: &mut dyn FnMut(&[f64], &mut [f64]),
    ) -> Result<(), AttackError> {
        Ok(())
    }
    fn choose(
        &mut self,
        _env: &E,
        _obs: &[f64],
        ctx: &Context<'_>,
        out: &mut [f64],
    ) -> Result<(), AttackError> {
        for (j, s) in ctx.state.iter().enumerate() {
            self.sum[j] += s;
            self.sum2[j] += s * s;
        }
        self.n += 1;
        out.fill(0.0);
        Ok(())
    }
}

/// What [`train_es`] did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EsReport {
    /// Iterations run.
    pub iterations: usize,
    /// Environment steps used (normalisation rollouts included).
    pub steps: u64,
    /// Mean fitness (`−return + κ · cost`) of the population, per iteration.
    pub fitness: Vec<f64>,
}

/// Trains an ES adversary with settings `spec` (target, ε, norm, L) against `victim`
/// (`victim(obs, action)`, a black box) on `env`, from seed `seed`. The episodes are drawn
/// from streams derived from `seed`, one per iteration and shared by the whole population
/// (common random numbers); evaluate on other seeds.
pub fn train_es<E, P>(
    env: &mut E,
    mut victim: P,
    spec: &AttackSpec,
    cfg: &EsConfig,
    seed: u64,
) -> Result<(EsAdversary, EsReport), WhiteBoxError>
where
    E: Env + Clone,
    P: FnMut(&[f64], &mut [f64]),
{
    validate(spec)?;
    cfg.validate()?;
    let es = env.spec().clone();
    let dim = match spec.target {
        radar_attacks::Target::Sensor => es.sensor_dim(),
        radar_attacks::Target::Actuator => es.act_dim,
    };
    let mut rng = EnvRng::seed_from_u64(seed ^ 0x0e5e_5eed);
    let mut steps = 0u64;

    // Input normalisation from two unattacked episodes.
    let mut rec = StateRecorder {
        spec: spec.clone(),
        dim,
        sum: vec![0.0; es.state_dim],
        sum2: vec![0.0; es.state_dim],
        n: 0,
    };
    let mut ep_rng = EnvRng::seed_from_u64(seed ^ 0x5a7e_0000);
    for _ in 0..2 {
        steps += run_episode_with(env, &mut victim, &mut rec, &mut ep_rng)?.steps as u64;
    }
    let n = rec.n.max(1) as f64;
    let state_mean: Vec<f64> = rec.sum.iter().map(|s| s / n).collect();
    let state_std: Vec<f64> = rec
        .sum2
        .iter()
        .zip(&state_mean)
        .map(|(s2, m)| (s2 / n - m * m).max(0.0).sqrt().max(1e-3))
        .collect();

    let in_dim = es.state_dim + dim;
    let plen = EsAdversary::param_len(in_dim, cfg.hidden, dim);
    let mut adv = EsAdversary {
        format: ES_FORMAT.to_owned(),
        env: es.kind,
        attack: spec.clone(),
        hidden: cfg.hidden,
        state_mean,
        state_std,
        params: vec![0.0; plen],
        trained_steps: 0,
        seed,
        config: cfg.clone(),
        sensor_dim: es.sensor_dim(),
        act_dim: es.act_dim,
    };
    // W₁ ~ N(0, 1/in); the output layer starts at zero (no perturbation).
    let scale = 1.0 / (in_dim as f64).sqrt();
    for w in adv.params[..cfg.hidden * in_dim].iter_mut() {
        *w = scale * rng.sample::<f64, _>(StandardNormal);
    }

    let (mut m, mut v) = (vec![0.0; plen], vec![0.0; plen]);
    let (b1, b2) = (0.9, 0.999);
    let mut noise = vec![0.0; plen * cfg.pairs];
    let mut fit = vec![0.0; 2 * cfg.pairs];
    let mut grad = vec![0.0; plen];
    let mut report = EsReport {
        iterations: 0,
        steps: 0,
        fitness: Vec::new(),
    };
    let mut candidate = adv.clone();
    loop {
        let iter_seed: u64 = rng.random();
        for x in noise.iter_mut() {
            *x = rng.sample(StandardNormal);
        }
        for (i, f) in fit.iter_mut().enumerate() {
            let (pair, sign) = (i / 2, if i % 2 == 0 { 1.0 } else { -1.0 });
            let eps_i = &noise[pair * plen..(pair + 1) * plen];
            for ((c, p), e) in candidate.params.iter_mut().zip(&adv.params).zip(eps_i) {
                *c = p + sign * cfg.sigma * e;
            }
            let mut attack = EsAttack::new(&candidate, &es)?;
            let mut ep_rng = EnvRng::seed_from_u64(iter_seed);
            let mut total = 0.0;
            for _ in 0..cfg.episodes {
                let r: EpisodeRecord =
                    run_episode_with(env, &mut victim, &mut attack, &mut ep_rng)?;
                steps += r.steps as u64;
                total += -r.ret + cfg.kappa * r.cost;
            }
            *f = total / cfg.episodes as f64;
        }
        report
            .fitness
            .push(fit.iter().sum::<f64>() / fit.len() as f64);
        // Centred ranks in [−0.5, 0.5] (ties keep their order: deterministic).
        let mut order: Vec<usize> = (0..fit.len()).collect();
        order.sort_by(|a, b| fit[*a].total_cmp(&fit[*b]));
        let mut ranked = vec![0.0; fit.len()];
        let denom = (fit.len() - 1).max(1) as f64;
        for (r, &i) in order.iter().enumerate() {
            ranked[i] = r as f64 / denom - 0.5;
        }
        grad.fill(0.0);
        for pair in 0..cfg.pairs {
            let w = ranked[2 * pair] - ranked[2 * pair + 1];
            for (g, e) in grad.iter_mut().zip(&noise[pair * plen..(pair + 1) * plen]) {
                *g += w * e;
            }
        }
        report.iterations += 1;
        let t = report.iterations as i32;
        for (((p, g), m), v) in adv.params.iter_mut().zip(&grad).zip(&mut m).zip(&mut v) {
            let g = g / (2.0 * cfg.pairs as f64 * cfg.sigma);
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            let mh = *m / (1.0 - b1.powi(t));
            let vh = *v / (1.0 - b2.powi(t));
            *p += cfg.lr * mh / (vh.sqrt() + 1e-8);
        }
        if steps >= cfg.steps {
            break;
        }
    }
    adv.trained_steps = steps;
    report.steps = steps;
    Ok((adv, report))
}
