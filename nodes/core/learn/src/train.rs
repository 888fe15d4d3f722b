//! PPO, PPO-Lagrangian, RARL, RSRL and RADAR on vectorised environments (Schulman et al. 2017; the Lagrangian
//! form of Ray et al. 2019 / Stooke et al. 2020).
//!
//! Per update: `rollout_len` environment steps from `num_envs` members, GAE(λ) with a
//! bootstrap at the time-limit truncation (episodes never terminate, SPEC §1), advantage
//! normalisation, the clipped surrogate, value losses, one Adam over every variable with a
//! global gradient-norm clip, `epochs` passes of shuffled minibatches.
//!
//! PPO-Lagrangian: a cost critic gives A_c, and the policy ascends the normalised
//! A_r − β·A_c. We combine advantages rather than critics of r − βc so that the reward and
//! cost critics stay valid while β moves. After the policy update the dual step is
//! β ← max(0, β + η_β (Ĵc − d)), with Ĵc the mean cost of the episodes that ended in the
//! rollout (or the per-step mean times the horizon when none ended).
//!
//! The network acts in normalised units: its mean is mapped affinely from [−1, 1] onto the
//! actuator range, and the export folds that map into the `pi.mean` layer, so the frozen
//! policy computes exactly the deployed action of `radar-policy-v1`.
//!
//! Adversarial methods (`rarl`, `rsrl`, `radar`; see [`crate::adversary`]): the rollout is
//! collected under the learned adversary of `cfg.adversary`. Per step the adversary decides
//! (every L steps) from the true state, the previous action and perturbation; a sensor
//! perturbation is added to the attackable readings before the victim sees (and normalises)
//! them, an actuator perturbation is added to the victim's clipped command. The victim learns
//! from the attacked trajectory. Per update (Algorithm 1): rollout, the adversary's N_adv PPO
//! phases, the victim's PPO(-Lagrangian) update, the dual step. `rsrl` and `radar` use the
//! Lagrangian (unless `lagrangian.schedule = none`), `rarl` does not. The final evaluation
//! ([`Trainer::evaluate`]) stays nominal (unattacked). The victim's value bootstrap at a
//! truncation uses the clean final observation (the next perturbation is not decided yet).
//! `adversary.kind` decides whether a run is attacked, so `-p adversary.kind=none` turns
//! `radar` into `ppo_lag` and `-p adversary.kind=lstm` attacks `ppo`.
//!
//! Determinism: libtorch runs single-threaded, exploration noise and minibatch order come from
//! the run's own ChaCha stream, so the same seed and config give identical weights.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use radar_attacks::{AttackKind, AttackSpec, Summary};
use radar_envs::vec_env::VecStep;
use radar_envs::{AnyEnv, Env, EnvParams, EnvSpec, VecEnv};
use radar_policy_runtime::{FrozenPolicy, PolicyMeta, Tensor as FrozenTensor, TensorMap};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use tch::{Device, Kind, Tensor};

use crate::adam::Adam;
use crate::adversary::{
    Adversary, AdversaryLearner, AdversaryStats, LearnerState, MemberStep, member_states,
    step_members,
};
use crate::config::{BetaSchedule, CostCritic, Method, TrainConfig, linear_ramp};
use crate::cpo::{self, CpoBatch, CpoStats};
use crate::mlp_grad::{self, LossConsts};
use crate::sa;
use crate::smoothing::{SmoothingCertificate, certificate};
use crate::{ActorCritic, ActorCriticConfig, ExportInfo, LearnError, ObsNormalizer, frozen_parts};
use radar_attacks::Target;
use radar_whitebox::{PgdAttack, WhiteBoxKind};

/// Seeds of evaluation episodes are offset by this from the training seed (disjoint streams).
pub const EVAL_SEED_OFFSET: u64 = 1_000_003;

/// One update's statistics (the progress line, `TrainingStats` messages).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct UpdateStats {
    /// Update index (1-based).
    pub iteration: u64,
    /// Environment steps so far.
    pub steps: u64,
    /// Mean return of the episodes that ended in this rollout (NaN if none).
    pub mean_return: f64,
    /// Mean cost of those episodes (NaN if none).
    pub mean_cost: f64,
    /// Episodes that ended in this rollout.
    pub episodes: usize,
    /// β after the dual update.
    pub beta: f64,
    /// Ĵc, the cost estimate the dual step used: the mean cost of the episodes that ended in
    /// this rollout, else the rollout's per-step cost rate × the horizon.
    #[serde(default)]
    pub jc: f64,
    /// Mean clipped-surrogate loss (`cpo`: minus the reward-surrogate gain of its step).
    pub policy_loss: f64,
    /// Mean value loss.
    pub value_loss: f64,
    /// Mean cost-value loss (0 without a cost critic).
    pub cost_value_loss: f64,
    /// Mean approximate KL(old ‖ new) (`cpo`: the exact mean KL of the accepted step).
    pub approx_kl: f64,
    /// Fraction of samples whose ratio was clipped.
    pub clip_fraction: f64,
    /// Policy entropy.
    pub entropy: f64,
    /// Environment steps per second of this update (rollout and learning).
    pub steps_per_second: f64,
    /// Seconds spent collecting the rollout.
    pub rollout_seconds: f64,
    /// Seconds from the end of the rollout to the end of both updates (by default the
    /// adversary's update runs on its own thread beside the victim's; see
    /// [`Trainer::set_learner_threads`]).
    pub learn_seconds: f64,
    /// Seconds the adversary's updates took (0 without an adversary); on their own thread they
    /// overlap the victim's update.
    pub adversary_seconds: f64,
    /// The adversary's update (all zero without an adversary).
    pub adversary: AdversaryStats,
    /// `sa_ppo`: mean SA regulariser Σ_j((μ_j(ŝ)−μ_j(s))/σ_j)² over the update's minibatches,
    /// at the current ε (0 for other methods).
    #[serde(default)]
    pub sa_regulariser: f64,
    /// `sa_ppo`: the ramped ε of this update (0 for other methods).
    #[serde(default)]
    pub sa_epsilon: f64,
    /// `pgd_at` / `radar_step`: the bound of the per-step `pgd` attack on this update's rollout
    /// (ramped by `adversary.warmup`; 0 for other methods).
    #[serde(default)]
    pub pgd_epsilon: f64,
    /// `cpo`: what the policy step did (`None` for other methods).
    #[serde(default)]
    pub cpo: Option<CpoStats>,
}

/// Trainer state that is not in tensors (checkpointed as JSON).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct TrainerState {
    steps: u64,
    iteration: u64,
    beta: f64,
    rng: rand_chacha::ChaCha8Rng,
    norm: ObsNormalizer,
    lane_states: Option<Vec<([f64; 6], usize)>>,
    env_rngs: Vec<rand_chacha::ChaCha8Rng>,
    ep_ret: Vec<f64>,
    ep_cost: Vec<f64>,
    wall_seconds: f64,
    #[serde(default)]
    adversary: Option<LearnerState>,
    /// The run's identity (absent in checkpoints of older versions): a resume must be the
    /// same run — same seed, configuration (but `total_steps`, which a resume may extend) and
    /// benchmark parameters — or its provenance would be a lie.
    #[serde(default)]
    identity: Option<RunIdentity>,
}

/// What makes two runs the same run, for resuming.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct RunIdentity {
    seed: u64,
    config: serde_json::Value,
    env_params: serde_json::Value,
}

impl RunIdentity {
    fn of(cfg: &TrainConfig, env_params: &EnvParams, seed: u64) -> Self {
        let mut config = serde_json::to_value(cfg).unwrap_or_default();
        if let Some(map) = config.as_object_mut() {
            map.remove("total_steps");
        }
        RunIdentity {
            seed,
            config,
            env_params: serde_json::to_value(env_params).unwrap_or_default(),
        }
    }

    /// The first difference between `self` (the checkpoint's) and `other` (this run's).
    fn difference(&self, other: &RunIdentity) -> Option<String> {
        if self.seed != other.seed {
            return Some(format!(
                "it was written with seed {}, this run has seed {}",
                self.seed, other.seed
            ));
        }
        for (what, a, b) in [
            ("configuration", &self.config, &other.config),
            ("benchmark parameters", &self.env_params, &other.env_params),
        ] {
            if let Some((key, x, y)) = first_difference("", a, b) {
                return Some(format!(
                    "its {what} differ at `{key}`: {x} in the checkpoint, {y} in this run"
                ));
            }
        }
        None
    }
}

/// The first differing leaf of two JSON values: (dotted key, left, right).
fn first_difference(
    at: &str,
    a: &serde_json::Value,
    b: &serde_json::Value,
) -> Option<(String, String, String)> {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            keys.into_iter().find_map(|k| {
                let key = if at.is_empty() {
                    k.clone()
                } else {
                    format!("{at}.{k}")
                };
                match (x.get(k), y.get(k)) {
                    (Some(p), Some(q)) => first_difference(&key, p, q),
                    (p, q) => Some((key, show(p), show(q))),
                }
            })
        }
        _ if a == b => None,
        _ => Some((at.to_owned(), a.to_string(), b.to_string())),
    }
}

fn show(v: Option<&serde_json::Value>) -> String {
    v.map_or_else(|| "(absent)".to_owned(), ToString::to_string)
}

/// A training run.
#[derive(Debug)]
pub struct Trainer {
    cfg: TrainConfig,
    env_params: EnvParams,
    spec: EnvSpec,
    seed: u64,
    venv: VecEnv<AnyEnv>,
    ac: ActorCritic,
    adam: Adam,
    norm: ObsNormalizer,
    rng: rand_chacha::ChaCha8Rng,
    beta: f64,
    steps: u64,
    iteration: u64,
    act_scale: Vec<f64>,
    act_offset: Vec<f64>,
    obs: Vec<f64>,
    ep_ret: Vec<f64>,
    ep_cost: Vec<f64>,
    wall_seconds: f64,
    adv: Option<AdversaryLearner>,
    /// `rs_rl`: σ of the Gaussian noise added to the raw observations in training.
    obs_noise: Option<f64>,
    /// Run a learned adversary's update beside the victim's ([`crate::learner_threads`]).
    parallel: bool,
    /// The Rust loss and gradient ([`crate::mlp_grad`]) for every method but `cpo` and
    /// `sa_ppo`; `None`: libtorch's autograd.
    fast: Option<FastGrad>,
}

/// The Rust gradient path's layout and buffers.
#[derive(Debug)]
struct FastGrad {
    layout: mlp_grad::Layout,
    ws: mlp_grad::Workspace,
    grad: Vec<f32>,
}

impl FastGrad {
    /// The Rust path for `ac` with optimiser `adam`, when it applies to `method`.
    fn for_method(
        method: Method,
        ac: &ActorCritic,
        adam: &Adam,
    ) -> Result<Option<Self>, LearnError> {
        if matches!(method, Method::Cpo | Method::SaPpo) {
            return Ok(None);
        }
        let c = ac.config();
        let shape = mlp_grad::Shape {
            obs_dim: c.obs_dim,
            act_dim: c.act_dim,
            pi_hidden: &c.pi_hidden,
            v_hidden: &c.v_hidden,
            activation: c.activation,
            cost_head: c.cost_critic.then_some(c.cost_head_on_value_trunk),
        };
        let layout = mlp_grad::Layout::new(|name| adam.slot(name), adam.len(), &shape)
            .map_err(|e| LearnError::Input(format!("internal bug: actor-critic layout: {e}")))?;
        Ok(Some(FastGrad {
            layout,
            ws: mlp_grad::Workspace::default(),
            grad: vec![0.0; adam.len()],
        }))
    }
}

/// Rollout storage for one update (time-major: index `t * n + i`).
#[derive(Debug, Default)]
struct Rollout {
    obs: Vec<f32>,
    act: Vec<f32>,
    logp: Vec<f32>,
    val: Vec<f32>,
    cval: Vec<f32>,
    rew: Vec<f64>,
    cost: Vec<f64>,
    truncated: Vec<bool>,
    /// V and Vc of the state a truncated step reached (bootstrap), else 0.
    boot_val: Vec<f32>,
    boot_cval: Vec<f32>,
    /// V and Vc of the state after the last step, per member.
    last_val: Vec<f32>,
    last_cval: Vec<f32>,
    finished: Vec<(f64, f64)>,
}

fn to_tensor(data: &[f32], shape: &[i64]) -> Result<Tensor, LearnError> {
    Ok(Tensor::from_slice(data).f_view(shape)?)
}

fn to_vec(t: &Tensor) -> Result<Vec<f32>, LearnError> {
    Ok(Vec::<f32>::try_from(
        &t.f_to_kind(Kind::Float)?.f_flatten(0, -1)?,
    )?)
}

impl Trainer {
    /// A fresh run.
    pub fn new(cfg: TrainConfig, env_params: EnvParams, seed: u64) -> Result<Self, LearnError> {
        use radar_params::Validate as _;
        cfg.validate()
            .map_err(|v| LearnError::Config(format!("{} = {}: {}", v.path, v.value, v.rule)))?;
        crate::torch_single_thread();
        let params = env_params.clone();
        let mut venv = VecEnv::new(cfg.num_envs, seed, |_| params.make(false));
        let spec = venv.envs()[0].spec().clone();
        let obs = venv.reset().to_vec();
        let ac_cfg = ActorCriticConfig {
            pi_hidden: cfg.hidden.clone(),
            v_hidden: cfg.hidden.clone(),
            init_log_std: cfg.init_log_std,
            cost_critic: cfg.uses_cost_critic(),
            cost_head_on_value_trunk: cfg.cost_critic == CostCritic::Shared,
            ..ActorCriticConfig::new(spec.obs_dim, spec.act_dim)
        };
        let ac = ActorCritic::new(ac_cfg, Device::Cpu, seed as i64)?;
        let mut vars: Vec<(String, Tensor)> = ac.var_store().variables().into_iter().collect();
        if cfg.method == Method::Cpo {
            // CPO steps the policy by its own natural-gradient update; Adam fits the critics.
            vars.retain(|(n, _)| !n.starts_with("pi."));
        }
        let adam = Adam::new(vars, cfg.lr)?;
        let fast = FastGrad::for_method(cfg.method, &ac, &adam)?;
        let norm = ObsNormalizer::new(spec.obs_dim, cfg.obs_clip)?;
        let act_scale = spec
            .action_low
            .iter()
            .zip(&spec.action_high)
            .map(|(l, h)| 0.5 * (h - l))
            .collect();
        let act_offset = spec
            .action_low
            .iter()
            .zip(&spec.action_high)
            .map(|(l, h)| 0.5 * (h + l))
            .collect();
        let beta = match cfg.lagrangian.schedule {
            BetaSchedule::Fixed(v) => v,
            BetaSchedule::Adaptive => cfg.lagrangian.beta_init,
            BetaSchedule::None => 0.0,
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(u64::MAX);
        let n = cfg.num_envs;
        let obs_noise = cfg.obs_noise_for(spec.kind);
        let adv = if cfg.uses_adversary() {
            Some(AdversaryLearner::new(&cfg, &spec, n, seed)?)
        } else {
            None
        };
        Ok(Trainer {
            cfg,
            env_params,
            spec,
            seed,
            venv,
            ac,
            adam,
            norm,
            rng,
            beta,
            steps: 0,
            iteration: 0,
            act_scale,
            act_offset,
            obs,
            ep_ret: vec![0.0; n],
            ep_cost: vec![0.0; n],
            wall_seconds: 0.0,
            adv,
            obs_noise,
            parallel: crate::learner_threads() > 1,
            fast,
        })
    }

    /// Spreads updates over `threads` threads (1 or more; see [`crate::learner_threads`],
    /// whose value a new trainer starts with): with 2 or more, a learned adversary's update
    /// runs beside the victim's. The result is the same either way.
    pub fn set_learner_threads(&mut self, threads: usize) {
        self.parallel = threads > 1;
    }

    /// Computes the policy's and critics' gradients through libtorch's autograd instead of
    /// the Rust path (the reference it is tested against; slower). No effect on `cpo` and
    /// `sa_ppo`, which always use libtorch.
    pub fn use_torch_gradient(&mut self) {
        self.fast = None;
    }

    /// Environment steps trained.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Current β.
    pub fn beta(&self) -> f64 {
        self.beta
    }

    /// Seconds spent in `update` so far (across resumes).
    pub fn wall_seconds(&self) -> f64 {
        self.wall_seconds
    }

    /// The configuration.
    pub fn config(&self) -> &TrainConfig {
        &self.cfg
    }

    /// The adversary being trained against (with its current normaliser), if the method has
    /// one.
    pub fn adversary(&mut self) -> Option<&Adversary> {
        self.adv.as_mut().map(|a| a.adversary())
    }

    /// Writes the adversary (`adversary.json`, `adversary.safetensors`) into `dir`; an error
    /// when the method has none.
    pub fn save_adversary(&mut self, dir: &Path) -> Result<(), LearnError> {
        match self.adversary() {
            Some(a) => a.save(dir),
            None => Err(LearnError::Config(format!(
                "method {} trains without an adversary",
                self.cfg.method
            ))),
        }
    }

    /// True when training has reached `total_steps`.
    pub fn done(&self) -> bool {
        self.steps >= self.cfg.total_steps
    }

    fn normalise_into(&self, raw: &[f64], out: &mut Vec<f32>) -> Result<(), LearnError> {
        let od = self.spec.obs_dim;
        let mut buf = vec![0.0; od];
        for row in raw.chunks(od) {
            self.norm.normalize(row, &mut buf)?;
            out.extend(buf.iter().map(|&x| x as f32));
        }
        Ok(())
    }

    fn critics(&self, obs: &Tensor) -> Result<(Vec<f32>, Vec<f32>), LearnError> {
        tch::no_grad(|| {
            let (v, c) = self.ac.values(obs)?;
            let v = to_vec(&v)?;
            let c = match c {
                Some(c) => to_vec(&c)?,
                None => vec![0.0; v.len()],
            };
            Ok((v, c))
        })
    }

    /// `pgd_at` / `radar_step`: the bound of the per-step `pgd` attack on the next rollout, the
    /// adversary group's ε ramped by `adversary.warmup` ([`linear_ramp`]); 0 for every other
    /// method.
    pub fn pgd_epsilon(&self) -> f64 {
        if !self.cfg.uses_pgd() {
            return 0.0;
        }
        let a = &self.cfg.adversary;
        linear_ramp(
            a.epsilon_for(self.spec.kind),
            a.warmup,
            self.steps,
            self.cfg.total_steps,
        )
    }

    /// One rollout; `pgd_epsilon` is the bound of the per-step `pgd` attack on it (0: none).
    fn collect(&mut self, pgd_epsilon: f64) -> Result<Rollout, LearnError> {
        let (n, od, ad) = (self.cfg.num_envs, self.spec.obs_dim, self.spec.act_dim);
        let t_len = self.cfg.rollout_len / n;
        let mut ro = Rollout::default();
        let log_std: Vec<f32> = to_vec(self.ac.log_std())?;
        let std: Vec<f32> = log_std.iter().map(|l| l.exp()).collect();
        let log_norm = 0.5 * (2.0 * std::f64::consts::PI).ln();
        let mut env_actions = vec![0.0; n * ad];
        let mut attacked: VecStep;
        let mut step_obs = Vec::with_capacity(n * od);
        let mut member = MemberStep::default();
        let mut seen = self.obs.clone();
        // pgd_at / radar_step: the per-step white-box attack on a snapshot of the current
        // policy (pure Rust), chosen afresh for every sample.
        // Its bound warms up over the first `adversary.warmup` of training; no attack at 0.
        let victim = if pgd_epsilon > 0.0 {
            let (meta, tensors) = self.frozen("", serde_json::Value::Null)?;
            Some(FrozenPolicy::from_parts(meta, &tensors)?)
        } else {
            None
        };
        let pgd_spec = AttackSpec {
            target: self.cfg.adversary.target_for(self.spec.kind),
            epsilon: pgd_epsilon,
            norm: self.cfg.adversary.norm,
            corr_len: 1,
            ..AttackSpec::defaults_for(self.spec.kind, AttackKind::None)
        };
        let pgd_err = |e: radar_whitebox::WhiteBoxError| LearnError::Input(format!("pgd: {e}"));
        let mut pgd = match &victim {
            Some(v) => Some(
                PgdAttack::new(
                    WhiteBoxKind::Pgd,
                    &pgd_spec,
                    &self.spec,
                    v,
                    self.seed ^ self.iteration.wrapping_mul(0x9e37_79b9_7f4a_7c15),
                )
                .map_err(pgd_err)?,
            ),
            None => None,
        };
        let mut delta = vec![0.0; self.spec.sensor_dim()];
        for _ in 0..t_len {
            seen.copy_from_slice(&self.obs);
            if let Some(p) = pgd.as_mut()
                && pgd_spec.target == Target::Sensor
            {
                for i in 0..n {
                    let row = &mut seen[i * od..(i + 1) * od];
                    let clean = row.to_vec();
                    let nominal = radar_attacks::nominal(&self.spec, Target::Sensor, &clean, &[]);
                    p.perturb_sensor(&clean, &nominal, &mut delta)
                        .map_err(pgd_err)?;
                    self.spec.apply_sensor(row, Some(&delta));
                }
            }
            if let Some(adv) = self.adv.as_mut() {
                let (states, ts) = member_states(&self.venv);
                adv.decide(&states, &ts)?;
                if adv.target() == Target::Sensor {
                    for i in 0..n {
                        let row = &mut seen[i * od..(i + 1) * od];
                        let nominal = radar_attacks::nominal(&self.spec, Target::Sensor, row, &[]);
                        let xi = adv.xi_for(i, &nominal);
                        self.spec.apply_sensor(row, Some(&xi));
                    }
                }
            }
            if let Some(sigma) = self.obs_noise {
                // rs_rl: the policy learns on the noisy copies its smoothed deployment averages.
                for x in seen.iter_mut() {
                    let e: f64 = StandardNormal.sample(&mut self.rng);
                    *x += sigma * e;
                }
            }
            self.norm.update_batch(&seen)?;
            step_obs.clear();
            self.normalise_into(&seen, &mut step_obs)?;
            let obs_t = to_tensor(&step_obs, &[n as i64, od as i64])?;
            let mean = tch::no_grad(|| to_vec(&self.ac.mean(&obs_t)?))?;
            let (v, c) = self.critics(&obs_t)?;
            for i in 0..n {
                let mut logp = 0.0f64;
                for k in 0..ad {
                    let eps: f64 = StandardNormal.sample(&mut self.rng);
                    let u = f64::from(mean[i * ad + k]) + f64::from(std[k]) * eps;
                    ro.act.push(u as f32);
                    logp += -0.5 * eps * eps - f64::from(log_std[k]) - log_norm;
                    env_actions[i * ad + k] = self.act_offset[k] + self.act_scale[k] * u;
                }
                ro.logp.push(logp as f32);
            }
            ro.obs.extend_from_slice(&step_obs);
            ro.val.extend_from_slice(&v);
            ro.cval.extend_from_slice(&c);
            let out: &VecStep = if let Some(adv) = self.adv.as_mut() {
                let xi = if adv.target() == Target::Actuator {
                    let mut xi = Vec::with_capacity(n * ad);
                    for i in 0..n {
                        let a = &env_actions[i * ad..(i + 1) * ad];
                        let nominal = radar_attacks::nominal(&self.spec, Target::Actuator, &[], a);
                        xi.extend(adv.xi_for(i, &nominal));
                    }
                    Some(xi)
                } else {
                    None
                };
                step_members(&mut self.venv, &env_actions, xi.as_deref(), &mut member)?;
                adv.observe_step(&member.info, &env_actions, &member.final_states)?;
                attacked = VecStep {
                    obs: std::mem::take(&mut member.obs),
                    final_obs: std::mem::take(&mut member.final_obs),
                    info: std::mem::take(&mut member.info),
                };
                &attacked
            } else if let Some(p) = pgd.as_mut()
                && pgd_spec.target == Target::Actuator
            {
                let mut xi = vec![0.0; n * ad];
                for i in 0..n {
                    let a = &env_actions[i * ad..(i + 1) * ad];
                    let nominal = radar_attacks::nominal(&self.spec, Target::Actuator, &[], a);
                    p.perturb_actuator(
                        &self.venv.envs()[i],
                        &nominal,
                        &mut xi[i * ad..(i + 1) * ad],
                    )
                    .map_err(pgd_err)?;
                }
                step_members(&mut self.venv, &env_actions, Some(&xi), &mut member)?;
                attacked = VecStep {
                    obs: std::mem::take(&mut member.obs),
                    final_obs: std::mem::take(&mut member.final_obs),
                    info: std::mem::take(&mut member.info),
                };
                &attacked
            } else {
                self.venv
                    .step(&env_actions, None)
                    .map_err(|e| LearnError::Input(format!("environment step: {e}")))?
            };
            let any_trunc = out.info.iter().any(|i| i.truncated);
            for (i, info) in out.info.iter().enumerate() {
                ro.rew.push(info.reward);
                ro.cost.push(info.cost);
                ro.truncated.push(info.truncated);
                self.ep_ret[i] += info.reward;
                self.ep_cost[i] += info.cost;
                if info.truncated {
                    ro.finished.push((self.ep_ret[i], self.ep_cost[i]));
                    self.ep_ret[i] = 0.0;
                    self.ep_cost[i] = 0.0;
                }
            }
            let final_obs = out.final_obs.clone();
            let truncs: Vec<bool> = out.info.iter().map(|i| i.truncated).collect();
            self.obs.copy_from_slice(&out.obs);
            if any_trunc {
                let mut fo = Vec::with_capacity(n * od);
                self.normalise_into(&final_obs, &mut fo)?;
                let (bv, bc) = self.critics(&to_tensor(&fo, &[n as i64, od as i64])?)?;
                for i in 0..n {
                    let (x, y) = if truncs[i] {
                        (bv[i], bc[i])
                    } else {
                        (0.0, 0.0)
                    };
                    ro.boot_val.push(x);
                    ro.boot_cval.push(y);
                }
            } else {
                ro.boot_val.extend(std::iter::repeat_n(0.0, n));
                ro.boot_cval.extend(std::iter::repeat_n(0.0, n));
            }
        }
        let mut last = Vec::with_capacity(n * od);
        self.normalise_into(&self.obs, &mut last)?;
        let (lv, lc) = self.critics(&to_tensor(&last, &[n as i64, od as i64])?)?;
        ro.last_val = lv;
        ro.last_cval = lc;
        self.steps += (t_len * n) as u64;
        Ok(ro)
    }

    /// GAE(λ) over a time-major signal; returns (advantages, returns).
    fn gae(
        &self,
        ro: &Rollout,
        signal: &[f64],
        val: &[f32],
        boot: &[f32],
        last: &[f32],
    ) -> (Vec<f64>, Vec<f64>) {
        let n = self.cfg.num_envs;
        let t_len = signal.len() / n;
        let (g, lam) = (self.cfg.gamma, self.cfg.gae_lambda);
        let mut adv = vec![0.0; signal.len()];
        for (i, &last_i) in last.iter().enumerate().take(n) {
            let mut next_adv = 0.0;
            for t in (0..t_len).rev() {
                let k = t * n + i;
                let next_val = if ro.truncated[k] {
                    f64::from(boot[k])
                } else if t + 1 == t_len {
                    f64::from(last_i)
                } else {
                    f64::from(val[k + n])
                };
                // A truncation ends the episode: bootstrap its value, cut the GAE chain.
                let carry = if ro.truncated[k] { 0.0 } else { next_adv };
                let delta = signal[k] + g * next_val - f64::from(val[k]);
                next_adv = delta + g * lam * carry;
                adv[k] = next_adv;
            }
        }
        let ret = adv
            .iter()
            .zip(val)
            .map(|(a, v)| a + f64::from(*v))
            .collect();
        (adv, ret)
    }

    /// Collects one rollout and performs one PPO(-Lagrangian) update and the dual step.
    ///
    /// Algorithm 1 runs the adversary's N_adv PPO phases on the rollout, then the victim's
    /// update. Neither reads what the other changes (the adversary learns from its own stored
    /// decisions and rewards, the victim from the stored rollout; they share no variables,
    /// optimiser or random stream), so they run at once on two threads with the same result as
    /// one after the other: on two cores RADAR's adversary costs little more than its rollout.
    pub fn update(&mut self) -> Result<UpdateStats, LearnError> {
        let t0 = Instant::now();
        let pgd_epsilon = self.pgd_epsilon();
        let ro = self.collect(pgd_epsilon)?;
        let rollout_seconds = t0.elapsed().as_secs_f64();
        // The adversary's N_adv phases, timed on whichever thread runs them.
        let adversary_update = |a: &mut AdversaryLearner| {
            let t = Instant::now();
            a.update().map(|stats| (stats, t.elapsed().as_secs_f64()))
        };
        let mut adv = self.adv.take();
        // Set when the adversary's update beside the victim's has ended.
        let adversary_done = AtomicBool::new(false);
        let result = match adv.as_mut() {
            Some(a) if self.parallel => std::thread::scope(|s| {
                let done = &adversary_done;
                let handle = s.spawn(move || {
                    let r = adversary_update(a);
                    done.store(true, Ordering::Release);
                    r
                });
                let victim = self.learn(&ro, Some(done));
                let adversary = handle.join().unwrap_or_else(|_| {
                    Err(LearnError::Config("the adversary update panicked".into()))
                });
                victim.and_then(|v| Ok((v, adversary?)))
            }),
            Some(a) => {
                adversary_update(a).and_then(|adversary| Ok((self.learn(&ro, None)?, adversary)))
            }
            None => self
                .learn(&ro, None)
                .map(|v| (v, (AdversaryStats::default(), 0.0))),
        };
        self.adv = adv;
        let (mut stats, (adversary, adversary_seconds)) = result?;
        let secs = t0.elapsed().as_secs_f64();
        self.wall_seconds += secs;
        stats.adversary = adversary;
        stats.adversary_seconds = adversary_seconds;
        stats.steps_per_second = self.cfg.rollout_len as f64 / secs;
        stats.rollout_seconds = rollout_seconds;
        stats.learn_seconds = secs - rollout_seconds;
        stats.pgd_epsilon = pgd_epsilon;
        Ok(stats)
    }

    /// The victim's update on a collected rollout (PPO(-Lagrangian) and the dual step, or CPO);
    /// the timing and adversary fields of the result are filled in by [`Trainer::update`].
    /// `adversary_done`: the flag of an adversary update running beside this one. Each gradient
    /// step splits its halves over two threads when learner threads allow it and no adversary
    /// update still runs beside (then the split would only contend with it for the cores:
    /// measured slower); the split never changes a bit of the result.
    fn learn(
        &mut self,
        ro: &Rollout,
        adversary_done: Option<&AtomicBool>,
    ) -> Result<UpdateStats, LearnError> {
        let (adv_r, ret_r) = self.gae(ro, &ro.rew, &ro.val, &ro.boot_val, &ro.last_val);
        let lagrangian = self.ac.has_cost_critic();
        let (adv_c, ret_c) = if lagrangian {
            self.gae(ro, &ro.cost, &ro.cval, &ro.boot_cval, &ro.last_cval)
        } else {
            (vec![0.0; adv_r.len()], vec![0.0; adv_r.len()])
        };
        if self.cfg.method == Method::Cpo {
            return self.cpo_learn(ro, &adv_r, &ret_r, &adv_c, &ret_c);
        }
        let beta = if lagrangian { self.beta } else { 0.0 };
        let mut adv: Vec<f64> = adv_r
            .iter()
            .zip(&adv_c)
            .map(|(r, c)| r - beta * c)
            .collect();
        let b = adv.len();
        let mean = adv.iter().sum::<f64>() / b as f64;
        let std = (adv.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / b as f64).sqrt();
        adv.iter_mut().for_each(|a| *a = (*a - mean) / (std + 1e-8));

        let (od, ad) = (self.spec.obs_dim as i64, self.spec.act_dim as i64);
        // One row per sample: obs, action, old log-probability, advantage, return, cost return;
        // a minibatch is one `index_select` of rows and views of its columns.
        let width = od + ad + 4;
        let mut rows = Vec::with_capacity(b * width as usize);
        for i in 0..b {
            let (o, a) = (i * od as usize, i * ad as usize);
            rows.extend_from_slice(&ro.obs[o..o + od as usize]);
            rows.extend_from_slice(&ro.act[a..a + ad as usize]);
            rows.extend([ro.logp[i], adv[i] as f32, ret_r[i] as f32, ret_c[i] as f32]);
        }
        // The Rust gradient serves every method here but sa_ppo (its regulariser's PGD runs
        // through libtorch's autograd; `FastGrad::for_method` leaves it out); the table goes to
        // libtorch only for that path.
        let rows_t = if self.fast.is_some() {
            None
        } else {
            Some(to_tensor(&rows, &[b as i64, width])?)
        };

        let mut idx: Vec<i64> = (0..b as i64).collect();
        let mb = self.cfg.minibatch;
        let clip = self.cfg.clip_range;
        let (mut pl, mut vl, mut cl, mut kl, mut cf, mut count) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        // sa_ppo: the regulariser's ε for this update (None for every other method).
        let sa_eps = sa_eps_of(&self.cfg, self.steps);
        let mut sr = 0.0;
        let mut log_ratios = vec![0f32; mb];
        let k = LossConsts {
            clip: clip as f32,
            vf_coef: self.cfg.vf_coef as f32,
            ent_coef: self.cfg.ent_coef as f32,
        };
        for _ in 0..self.cfg.epochs {
            idx.shuffle(&mut self.rng);
            for chunk in idx.chunks(mb) {
                let n = chunk.len();
                if let (Some(f), None) = (self.fast.as_mut(), &rows_t) {
                    f.ws.split =
                        self.parallel && adversary_done.is_none_or(|d| d.load(Ordering::Acquire));
                    let batch = mlp_grad::Minibatch {
                        rows: &rows,
                        index: chunk,
                    };
                    let params = self.adam.params()?;
                    let l = f.ws.loss_and_grad(params, &f.layout, batch, k, &mut f.grad);
                    self.adam.step_with(&f.grad, self.cfg.max_grad_norm)?;
                    pl += l.policy;
                    vl += l.value;
                    cl += l.cost;
                    let (kk, c) = ratio_stats(f.ws.log_ratios(), clip);
                    kl += kk;
                    cf += c;
                    count += 1.0;
                    continue;
                }
                let Some(rows_t) = &rows_t else {
                    continue;
                };
                let batch = rows_t.f_index_select(0, &Tensor::from_slice(chunk))?;
                let t = torch_loss(&self.ac, &batch, (od, ad), k)?;
                let mut loss = t.total;
                if let Some(c) = &t.cost {
                    cl += c.f_double_value(&[])?;
                }
                if let Some(eps) = sa_eps {
                    let o = batch.f_narrow(1, 0, od)?;
                    let reg = sa::regulariser(&self.ac, &o, eps, &self.cfg.sa, &mut self.rng)?;
                    sr += reg.f_double_value(&[])?;
                    loss += reg * self.cfg.sa.kappa;
                }
                self.adam.step(&loss, self.cfg.max_grad_norm)?;
                pl += t.policy.f_double_value(&[])?;
                vl += t.value.f_double_value(&[])?;
                // Diagnostics from the minibatch's log-ratios, in Rust (a handful of libtorch
                // reductions per minibatch cost more than the numbers are worth).
                t.log_ratio.f_detach()?.f_copy_data(&mut log_ratios, n)?;
                let (kk, c) = ratio_stats(&log_ratios[..n], clip);
                kl += kk;
                cf += c;
                count += 1.0;
            }
        }
        let (mean_return, mean_cost, jc) = episode_means(ro, self.spec.horizon);
        let d = self.spec.cost_threshold * self.cfg.lagrangian.threshold_scale;
        if lagrangian {
            self.beta = dual_update(
                self.cfg.lagrangian.schedule,
                self.beta,
                self.cfg.lagrangian.eta,
                jc,
                d,
            );
        }
        self.iteration += 1;
        Ok(UpdateStats {
            iteration: self.iteration,
            steps: self.steps,
            mean_return,
            mean_cost,
            episodes: ro.finished.len(),
            beta: self.beta,
            jc,
            policy_loss: pl / count,
            value_loss: vl / count,
            cost_value_loss: cl / count,
            approx_kl: kl / count,
            clip_fraction: cf / count,
            entropy: self.ac.entropy()?.f_double_value(&[])?,
            steps_per_second: 0.0,
            rollout_seconds: 0.0,
            learn_seconds: 0.0,
            adversary_seconds: 0.0,
            adversary: AdversaryStats::default(),
            sa_regulariser: sr / count,
            sa_epsilon: sa_eps.unwrap_or(0.0),
            pgd_epsilon: 0.0,
            cpo: None,
        })
    }

    /// The cost limit d of a `cpo` run (`cpo.cost_limit`, or the benchmark's threshold times
    /// `lagrangian.threshold_scale`).
    pub fn cpo_cost_limit(&self) -> f64 {
        match self.cfg.cpo.cost_limit {
            radar_attacks::params::OrDefault::Value(d) => d,
            radar_attacks::params::OrDefault::Default(_) => {
                self.spec.cost_threshold * self.cfg.lagrangian.threshold_scale
            }
        }
    }

    /// The CPO update (see [`crate::cpo`]): one constrained natural-gradient policy step on the
    /// whole rollout, then `epochs` passes of Adam minibatches on the reward and cost critics.
    fn cpo_learn(
        &mut self,
        ro: &Rollout,
        adv_r: &[f64],
        ret_r: &[f64],
        adv_c: &[f64],
        ret_c: &[f64],
    ) -> Result<UpdateStats, LearnError> {
        let b = adv_r.len();
        let mean_r = adv_r.iter().sum::<f64>() / b as f64;
        let std_r = (adv_r.iter().map(|a| (a - mean_r).powi(2)).sum::<f64>() / b as f64).sqrt();
        let mean_c = adv_c.iter().sum::<f64>() / b as f64;
        let f32s = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
        let norm_r: Vec<f32> = adv_r
            .iter()
            .map(|a| ((a - mean_r) / (std_r + 1e-8)) as f32)
            .collect();
        let centred_c: Vec<f32> = adv_c.iter().map(|a| (a - mean_c) as f32).collect();
        let (od, ad) = (self.spec.obs_dim as i64, self.spec.act_dim as i64);
        let obs = to_tensor(&ro.obs, &[b as i64, od])?;
        let act = to_tensor(&ro.act, &[b as i64, ad])?;
        let old_logp = to_tensor(&ro.logp, &[b as i64])?;
        let adv_r_t = to_tensor(&norm_r, &[b as i64])?;
        let adv_c_t = to_tensor(&centred_c, &[b as i64])?;
        let (mean_return, mean_cost, jc) = episode_means(ro, self.spec.horizon);
        let d = self.cpo_cost_limit();
        let margin = (jc - d) / self.spec.horizon as f64;
        let batch = CpoBatch {
            obs: &obs,
            act: &act,
            old_logp: &old_logp,
            adv_r: &adv_r_t,
            adv_c: &adv_c_t,
        };
        let step = cpo::policy_step(&self.ac, &batch, margin, &self.cfg.cpo)?;
        let ret_t = to_tensor(&f32s(ret_r), &[b as i64])?;
        let cret_t = to_tensor(&f32s(ret_c), &[b as i64])?;
        let mut idx: Vec<i64> = (0..b as i64).collect();
        let (mut vl, mut cl, mut count) = (0.0, 0.0, 0.0);
        for _ in 0..self.cfg.epochs {
            idx.shuffle(&mut self.rng);
            for chunk in idx.chunks(self.cfg.minibatch) {
                let ix = Tensor::from_slice(chunk);
                let o = obs.f_index_select(0, &ix)?;
                let (v, c) = self.ac.values(&o)?;
                let c = c.ok_or_else(|| LearnError::Config("cpo needs a cost critic".into()))?;
                let value_loss = (v - ret_t.f_index_select(0, &ix)?)
                    .f_square()?
                    .f_mean(Kind::Float)?;
                let cost_loss = (c - cret_t.f_index_select(0, &ix)?)
                    .f_square()?
                    .f_mean(Kind::Float)?;
                let loss = (&value_loss + &cost_loss) * self.cfg.vf_coef;
                self.adam.step(&loss, self.cfg.max_grad_norm)?;
                vl += value_loss.f_double_value(&[])?;
                cl += cost_loss.f_double_value(&[])?;
                count += 1.0;
            }
        }
        self.iteration += 1;
        Ok(UpdateStats {
            iteration: self.iteration,
            steps: self.steps,
            mean_return,
            mean_cost,
            episodes: ro.finished.len(),
            beta: self.beta,
            jc,
            policy_loss: -step.reward_surrogate_change,
            value_loss: vl / count,
            cost_value_loss: cl / count,
            approx_kl: step.kl,
            clip_fraction: 0.0,
            entropy: self.ac.entropy()?.f_double_value(&[])?,
            steps_per_second: 0.0,
            rollout_seconds: 0.0,
            learn_seconds: 0.0,
            adversary_seconds: 0.0,
            adversary: AdversaryStats::default(),
            sa_regulariser: 0.0,
            sa_epsilon: 0.0,
            pgd_epsilon: 0.0,
            cpo: Some(step),
        })
    }

    /// `sa_ppo`'s regulariser measured on the policy as it is now: the raw observations `raw`
    /// (rows of `obs_dim`) are normalised with the run's normaliser, the inner maximisation
    /// runs `sa.pgd_steps` PGD steps at bound `epsilon` (normalised units) from random starts
    /// drawn from `seed` (no SGLD noise), and the batch mean of
    /// Σ_j((μ_j(ŝ)−μ_j(s))/σ_j)² is returned. Works for every method's policy (to compare them).
    pub fn sa_regulariser(&self, raw: &[f64], epsilon: f64, seed: u64) -> Result<f64, LearnError> {
        let od = self.spec.obs_dim;
        if raw.is_empty() || !raw.len().is_multiple_of(od) {
            return Err(LearnError::Input(format!(
                "{} observation values are not whole rows of obs_dim = {od}",
                raw.len()
            )));
        }
        let mut normed = Vec::with_capacity(raw.len());
        self.normalise_into(raw, &mut normed)?;
        let obs = to_tensor(&normed, &[(raw.len() / od) as i64, od as i64])?;
        let cfg = crate::config::SaConfig {
            sgld_noise: 0.0,
            ..self.cfg.sa.clone()
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        Ok(sa::regulariser(&self.ac, &obs, epsilon, &cfg, &mut rng)?.f_double_value(&[])?)
    }

    /// `rs_rl`: the certificate of the deployed smoothed policy ([`crate::smoothing`]); `None`
    /// for every other method.
    pub fn smoothing_certificate(&self) -> Option<SmoothingCertificate> {
        self.obs_noise.map(|sigma| {
            certificate(
                sigma,
                self.cfg.smoothing.samples,
                &self.spec.action_low,
                &self.spec.action_high,
                self.cfg.smoothing.tolerance,
            )
        })
    }

    /// The frozen policy (metadata and tensors), with the action map folded into `pi.mean`.
    pub fn frozen(
        &self,
        commit: &str,
        metrics: serde_json::Value,
    ) -> Result<(PolicyMeta, TensorMap), LearnError> {
        let info = ExportInfo {
            env: self.spec.kind.to_string(),
            method: self.cfg.method.to_string(),
            action_low: self.spec.action_low.clone(),
            action_high: self.spec.action_high.clone(),
            smoothing: self.obs_noise.map(|sigma| radar_policy_runtime::Smoothing {
                sigma,
                samples: self.cfg.smoothing.samples,
            }),
            seed: self.seed,
            steps: self.steps,
            config: serde_json::json!({ "train": &self.cfg, "env": &self.env_params }),
            commit: commit.to_string(),
            metrics,
        };
        let (meta, mut tensors) = frozen_parts(&self.ac, &self.norm, info)?;
        fold_action_map(&mut tensors, &self.act_scale, &self.act_offset)?;
        FrozenPolicy::from_parts(meta.clone(), &tensors)?;
        Ok((meta, tensors))
    }

    /// Evaluates the frozen policy on `episodes` seeded nominal episodes (evaluation seeds, and
    /// the grid's evaluation days).
    pub fn evaluate(&self, episodes: usize) -> Result<Summary, LearnError> {
        let (meta, tensors) = self.frozen("", serde_json::Value::Null)?;
        let policy = FrozenPolicy::from_parts(meta, &tensors)?;
        evaluate_policy(
            &policy,
            &self.env_params,
            episodes,
            self.seed + EVAL_SEED_OFFSET,
        )
    }

    /// Writes a checkpoint (weights, optimiser, normaliser, RNGs, counters) into `dir`,
    /// atomically: a crash mid-write leaves the previous checkpoint intact.
    pub fn save_checkpoint(&self, dir: &Path) -> Result<(), LearnError> {
        std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
        let lane_states = self.lane_states();
        let state = TrainerState {
            steps: self.steps,
            iteration: self.iteration,
            beta: self.beta,
            rng: self.rng.clone(),
            norm: self.norm.clone(),
            lane_states,
            env_rngs: self.venv.rngs().to_vec(),
            ep_ret: self.ep_ret.clone(),
            ep_cost: self.ep_cost.clone(),
            wall_seconds: self.wall_seconds,
            adversary: self.adv.as_ref().map(AdversaryLearner::state),
            identity: Some(RunIdentity::of(&self.cfg, &self.env_params, self.seed)),
        };
        let mut named: Vec<(String, Tensor)> =
            self.ac.var_store().variables().into_iter().collect();
        named.extend(self.adam.state());
        if let Some(a) = &self.adv {
            named.extend(a.tensors());
        }
        named.sort_by(|a, b| a.0.cmp(&b.0));
        let tmp_t = dir.join("checkpoint.ot.tmp");
        Tensor::save_multi(&named, &tmp_t)?;
        let tmp_s = dir.join("checkpoint.json.tmp");
        let json = serde_json::to_vec_pretty(&state)
            .map_err(|e| LearnError::Input(format!("internal bug: checkpoint state: {e}")))?;
        std::fs::write(&tmp_s, json).map_err(|e| io_err(&tmp_s, e))?;
        std::fs::rename(&tmp_t, dir.join("checkpoint.ot")).map_err(|e| io_err(dir, e))?;
        std::fs::rename(&tmp_s, dir.join("checkpoint.json")).map_err(|e| io_err(dir, e))?;
        Ok(())
    }

    fn lane_states(&self) -> Option<Vec<([f64; 6], usize)>> {
        self.venv
            .envs()
            .iter()
            .map(|e| match e {
                AnyEnv::Lane(l) => Some((l.state_array(), l.t())),
                AnyEnv::Grid(_) => None,
            })
            .collect()
    }

    /// Restores a checkpoint written by [`Trainer::save_checkpoint`] into a trainer built with
    /// the same config, benchmark and seed. Lane keeping resumes bit-exactly; voltage control
    /// restarts the episodes in flight (the power-flow warm starts are not checkpointed).
    pub fn load_checkpoint(&mut self, dir: &Path) -> Result<(), LearnError> {
        self.restore(dir, false)
    }

    /// [`Trainer::load_checkpoint`] for continuing the same run (`radar train --resume`): a
    /// checkpoint written with another seed, configuration (but `total_steps`, which a resume
    /// may extend) or benchmark parameters is refused, naming the first difference, so a
    /// resumed run never carries another run's weights under its own provenance. (Loading a
    /// checkpoint into another configuration on purpose — fine-tuning a PPO policy with SA-PPO,
    /// say — is [`Trainer::load_checkpoint`].)
    pub fn resume(&mut self, dir: &Path) -> Result<(), LearnError> {
        self.restore(dir, true)
    }

    fn restore(&mut self, dir: &Path, same_run: bool) -> Result<(), LearnError> {
        let json_path = dir.join("checkpoint.json");
        let text = std::fs::read(&json_path).map_err(|e| io_err(&json_path, e))?;
        let state: TrainerState = serde_json::from_slice(&text).map_err(|e| {
            LearnError::Input(format!("{}: not a checkpoint: {e}", json_path.display()))
        })?;
        if same_run
            && let Some(id) = &state.identity
            && let Some(diff) =
                id.difference(&RunIdentity::of(&self.cfg, &self.env_params, self.seed))
        {
            return Err(LearnError::Input(format!(
                "{}: not this run's checkpoint: {diff}; resume with the run's own settings, or \
                 start a new run in another --out",
                json_path.display()
            )));
        }
        let ot = dir.join("checkpoint.ot");
        let named = Tensor::load_multi(&ot)
            .map_err(|e| LearnError::Input(format!("{}: {e}", ot.display())))?;
        let mut vars = self.ac.var_store().variables();
        tch::no_grad(|| -> Result<(), LearnError> {
            for (name, var) in vars.iter_mut() {
                let src = named.iter().find(|(n, _)| n == name).ok_or_else(|| {
                    LearnError::Input(format!("{}: lacks variable {name}", ot.display()))
                })?;
                if src.1.size() != var.size() {
                    return Err(LearnError::Input(format!(
                        "{}: variable {name} has shape {:?}, the network needs {:?}",
                        ot.display(),
                        src.1.size(),
                        var.size()
                    )));
                }
                var.f_copy_(&src.1)?;
            }
            Ok(())
        })?;
        self.adam.load_state(&named)?;
        match (self.adv.as_mut(), state.adversary) {
            (Some(a), Some(s)) => a.load(&named, s, &ot, state.lane_states.is_none())?,
            (None, None) => {}
            (Some(_), None) => {
                return Err(LearnError::Input(format!(
                    "{}: written by a run without an adversary",
                    json_path.display()
                )));
            }
            (None, Some(_)) => {
                return Err(LearnError::Input(format!(
                    "{}: written by a run with an adversary",
                    json_path.display()
                )));
            }
        }
        if state.env_rngs.len() != self.cfg.num_envs || state.ep_ret.len() != self.cfg.num_envs {
            return Err(LearnError::Input(format!(
                "{}: written for {} environments, this run has {}",
                json_path.display(),
                state.env_rngs.len(),
                self.cfg.num_envs
            )));
        }
        self.steps = state.steps;
        self.iteration = state.iteration;
        self.beta = state.beta;
        self.rng = state.rng;
        self.norm = state.norm;
        self.ep_ret = state.ep_ret;
        self.ep_cost = state.ep_cost;
        self.wall_seconds = state.wall_seconds;
        self.venv.set_rngs(state.env_rngs);
        match state.lane_states {
            Some(states) => {
                for (env, (s, t)) in self.venv.envs_mut().iter_mut().zip(states) {
                    if let AnyEnv::Lane(l) = env {
                        l.restore(s, t)
                            .map_err(|e| LearnError::Input(format!("checkpoint state: {e}")))?;
                    }
                }
                self.obs = self.venv.observe_all().to_vec();
            }
            None => {
                self.obs = self.venv.reset().to_vec();
                self.ep_ret.fill(0.0);
                self.ep_cost.fill(0.0);
            }
        }
        Ok(())
    }
}

/// The fixture of the gradient-step timings: a fresh `radar` trainer on lane keeping (Table
/// 2's 2×256 networks with a cost head), a fixed table of `b` plausible sample rows (the
/// values matter only for the clip branches), the loss constants and the parameters.
struct StepFixture {
    t: Trainer,
    rows: Vec<f32>,
    b: usize,
    width: usize,
    k: LossConsts,
    p: Vec<f32>,
}

fn step_fixture(b: usize) -> Result<StepFixture, LearnError> {
    crate::torch_single_thread();
    let cfg = TrainConfig::for_method(Method::Radar);
    let t = Trainer::new(
        cfg,
        EnvParams::defaults(radar_envs::EnvKind::LaneKeeping),
        1,
    )?;
    if t.fast.is_none() {
        return Err(LearnError::Input(
            "internal bug: radar has no Rust gradient path".into(),
        ));
    }
    let (od, ad) = (t.spec.obs_dim, t.spec.act_dim);
    let width = od + ad + 4;
    let rows: Vec<f32> = (0..b * width)
        .map(|i| {
            ((i * 37 % 101) as f32 / 101.0 - 0.5) * if i % width == od + ad { 0.1 } else { 2.0 }
        })
        .collect();
    let k = LossConsts {
        clip: t.cfg.clip_range as f32,
        vf_coef: t.cfg.vf_coef as f32,
        ent_coef: t.cfg.ent_coef as f32,
    };
    let p = t.adam.params()?.to_vec();
    Ok(StepFixture {
        t,
        rows,
        b,
        width,
        k,
        p,
    })
}

impl StepFixture {
    /// `n` sample indices into the table.
    fn index(&self, n: usize) -> Vec<i64> {
        (0..n).map(|i| (i * 3 % self.b) as i64).collect()
    }

    /// The Rust path's parameter layout (present: checked in [`step_fixture`]).
    fn layout(&self) -> &mlp_grad::Layout {
        &self
            .t
            .fast
            .as_ref()
            .expect("checked in step_fixture")
            .layout
    }

    /// A gradient buffer for the layout.
    fn grad_buffer(&self) -> Vec<f32> {
        vec![0f32; self.layout().total]
    }

    /// Milliseconds per Rust step over 20 steps on the samples `index`.
    fn rust_ms(&self, ws: &mut mlp_grad::Workspace, grad: &mut [f32], index: &[i64]) -> f64 {
        let layout = self.layout();
        let clock = Instant::now();
        for _ in 0..20 {
            let mb = mlp_grad::Minibatch {
                rows: &self.rows,
                index,
            };
            ws.loss_and_grad(&self.p, layout, mb, self.k, grad);
        }
        clock.elapsed().as_secs_f64() * 50.0
    }
}

/// Times one PPO minibatch step's loss and gradient (64 samples, Table 2's 2×256 networks with
/// a cost head, lane keeping's sizes) through the Rust path on one thread, through the Rust
/// path split over two ([`crate::learner_threads`]) and through libtorch's autograd: the best
/// of `rounds` × 20 steps each way, milliseconds per step, in that order.
pub fn gradient_step_milliseconds(rounds: usize) -> Result<(f64, f64, f64), LearnError> {
    let fx = step_fixture(256)?;
    let t = &fx.t;
    let (od, ad) = (t.spec.obs_dim, t.spec.act_dim);
    let index = fx.index(64);
    let mut ws = mlp_grad::Workspace::default();
    let mut grad = fx.grad_buffer();
    let table = to_tensor(&fx.rows, &[fx.b as i64, fx.width as i64])?;
    let vars: Vec<Tensor> = t.ac.var_store().variables().into_values().collect();
    let (mut rust, mut split, mut torch) = (f64::MAX, f64::MAX, f64::MAX);
    for _ in 0..rounds.max(1) {
        for (on, best) in [(false, &mut rust), (true, &mut split)] {
            ws.split = on;
            *best = best.min(fx.rust_ms(&mut ws, &mut grad, &index));
        }
        let clock = Instant::now();
        for _ in 0..20 {
            let batch = table.f_index_select(0, &Tensor::from_slice(&index))?;
            let l = torch_loss(&t.ac, &batch, (od as i64, ad as i64), fx.k)?;
            Tensor::f_run_backward(&[&l.total], &vars, false, false)?;
        }
        torch = torch.min(clock.elapsed().as_secs_f64() * 50.0);
    }
    Ok((rust, split, torch))
}

/// Milliseconds per Rust PPO gradient step (one thread, the networks of
/// [`gradient_step_milliseconds`]) on a minibatch of `samples` rows and on one of 64, best of
/// `rounds` × 20 steps each, taken in turn: the measure of what training several seeds as one
/// batch of networks could save (a minibatch of K × 64 rows through one set of weights is the
/// most K seeds' steps could share).
pub fn gradient_step_scaling(samples: usize, rounds: usize) -> Result<(f64, f64), LearnError> {
    let fx = step_fixture(1024)?;
    let mut ws = mlp_grad::Workspace::default();
    let mut grad = fx.grad_buffer();
    let (small, large) = (fx.index(64), fx.index(samples.max(1)));
    let (mut t64, mut tn) = (f64::MAX, f64::MAX);
    for _ in 0..rounds.max(1) {
        t64 = t64.min(fx.rust_ms(&mut ws, &mut grad, &small));
        tn = tn.min(fx.rust_ms(&mut ws, &mut grad, &large));
    }
    Ok((tn, t64))
}

/// sa_ppo's regulariser ε at `steps` (None for every other method).
fn sa_eps_of(cfg: &TrainConfig, steps: u64) -> Option<f64> {
    (cfg.method == Method::SaPpo).then(|| sa::sa_epsilon(&cfg.sa, steps, cfg.total_steps))
}

/// PPO's minibatch loss through libtorch (the reference of [`crate::mlp_grad`]).
pub(crate) struct TorchLoss {
    /// Policy loss + vf_coef · (value loss + cost loss) − ent_coef · entropy.
    pub(crate) total: Tensor,
    pub(crate) policy: Tensor,
    pub(crate) value: Tensor,
    pub(crate) cost: Option<Tensor>,
    pub(crate) log_ratio: Tensor,
}

/// The loss of `batch`, rows of `Trainer::learn`'s sample table (observation, action,
/// behaviour log-likelihood, advantage, return, cost return), `dims` = (obs_dim, act_dim).
pub(crate) fn torch_loss(
    ac: &ActorCritic,
    batch: &Tensor,
    (od, ad): (i64, i64),
    k: LossConsts,
) -> Result<TorchLoss, LearnError> {
    let col = |j: i64| batch.f_select(1, od + ad + j);
    let o = batch.f_narrow(1, 0, od)?;
    let a = batch.f_narrow(1, od, ad)?;
    let lp = ac.log_prob(&o, &a)?;
    let log_ratio = &lp - &col(0)?;
    let ratio = log_ratio.f_exp()?;
    let adv_mb = col(1)?;
    let clip = f64::from(k.clip);
    let surr1 = &ratio * &adv_mb;
    let surr2 = ratio.f_clamp(1.0 - clip, 1.0 + clip)? * &adv_mb;
    let policy = -surr1.f_minimum(&surr2)?.f_mean(Kind::Float)?;
    let (v, c) = ac.values(&o)?;
    let value = (v - col(2)?).f_square()?.f_mean(Kind::Float)?;
    let vf = f64::from(k.vf_coef);
    let mut total = &policy + &value * vf;
    let cost = match c {
        Some(c) => {
            let cost = (c - col(3)?).f_square()?.f_mean(Kind::Float)?;
            total += &cost * vf;
            Some(cost)
        }
        None => None,
    };
    if k.ent_coef > 0.0 {
        total -= ac.entropy()? * f64::from(k.ent_coef);
    }
    Ok(TorchLoss {
        total,
        policy,
        value,
        cost,
        log_ratio,
    })
}

/// Schulman's low-variance estimator of KL(old ‖ new), mean of (ρ − 1) − log ρ, and the
/// fraction of samples with |ρ − 1| > clip, from the log-ratios log ρ.
fn ratio_stats(log_ratios: &[f32], clip: f64) -> (f64, f64) {
    let n = log_ratios.len().max(1) as f64;
    let (mut kl, mut clipped) = (0.0, 0.0);
    for lr in log_ratios {
        let lr = f64::from(*lr);
        let r = lr.exp();
        kl += (r - 1.0) - lr;
        if (r - 1.0).abs() > clip {
            clipped += 1.0;
        }
    }
    (kl / n, clipped / n)
}

/// The mean return and cost of the rollout's finished episodes (NaN when none ended) and Ĵc:
/// their mean cost, else the per-step cost rate × the horizon.
fn episode_means(ro: &Rollout, horizon: usize) -> (f64, f64, f64) {
    if ro.finished.is_empty() {
        let rate = ro.cost.iter().sum::<f64>() / ro.cost.len() as f64;
        (f64::NAN, f64::NAN, rate * horizon as f64)
    } else {
        let k = ro.finished.len() as f64;
        let c = ro.finished.iter().map(|f| f.1).sum::<f64>() / k;
        (ro.finished.iter().map(|f| f.0).sum::<f64>() / k, c, c)
    }
}

/// The dual step of the β schedules (SPEC §3): adaptive ascent, clamped at 0.
pub fn dual_update(schedule: BetaSchedule, beta: f64, eta: f64, jc: f64, d: f64) -> f64 {
    match schedule {
        BetaSchedule::Adaptive => (beta + eta * (jc - d)).max(0.0),
        BetaSchedule::Fixed(v) => v,
        BetaSchedule::None => 0.0,
    }
}

fn io_err(path: &Path, e: std::io::Error) -> LearnError {
    LearnError::Input(format!("{}: {e}", path.display()))
}

/// Folds `a = offset + scale · u` into the `pi.mean` layer (`W ← scale·W`, `b ← scale·b +
/// offset`, per output row).
fn fold_action_map(
    tensors: &mut TensorMap,
    scale: &[f64],
    offset: &[f64],
) -> Result<(), LearnError> {
    let take = |tensors: &mut TensorMap, name: &str| {
        tensors
            .remove(name)
            .ok_or_else(|| LearnError::Input(format!("internal bug: no tensor {name}")))
    };
    let (wshape, mut w) = take(tensors, "pi.mean.weight")?.into_parts();
    let (bshape, mut b) = take(tensors, "pi.mean.bias")?.into_parts();
    let cols = wshape.get(1).copied().unwrap_or(1);
    for (row, (s, o)) in scale.iter().zip(offset).enumerate() {
        for x in &mut w[row * cols..(row + 1) * cols] {
            *x = (f64::from(*x) * s) as f32;
        }
        b[row] = (f64::from(b[row]) * s + o) as f32;
    }
    let bad = |e| LearnError::Input(format!("internal bug: {e}"));
    tensors.insert(
        "pi.mean.weight".into(),
        FrozenTensor::new(wshape, w).map_err(bad)?,
    );
    tensors.insert(
        "pi.mean.bias".into(),
        FrozenTensor::new(bshape, b).map_err(bad)?,
    );
    Ok(())
}

/// Runs `episodes` nominal episodes of a frozen policy from `seed` (the grid on its evaluation
/// days) and summarises them (SPEC §4 metrics). A smoothed policy (`rs_rl`) acts as deployed:
/// the mean over its noisy copies, the noise drawn from a stream seeded by `seed`.
pub fn evaluate_policy(
    policy: &FrozenPolicy,
    env_params: &EnvParams,
    episodes: usize,
    seed: u64,
) -> Result<Summary, LearnError> {
    let mut env = env_params.make(true);
    let spec = AttackSpec::defaults_for(env_params.kind(), AttackKind::None);
    // As deployed: a smoothed (rs_rl) policy draws the deployment noise of `seed`.
    let mut actor = policy.deployed(seed);
    let (summary, _) = radar_attacks::evaluate(
        &mut env,
        |o, a| actor.act(o, a).map_err(|e| e.to_string()),
        &spec,
        episodes,
        seed,
    )
    .map_err(|e| LearnError::Input(e.to_string()))?;
    Ok(summary)
}

/// Where a run keeps its checkpoint.
pub fn checkpoint_dir(out: &Path) -> PathBuf {
    out.join("checkpoint")
}
