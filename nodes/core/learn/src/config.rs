//! Training configuration: one `params/methods/<method>.yaml` per method (ROS 2
//! `ros__parameters` layout), every key overridable with `-p key=value`.
//!
//! Defaults are the paper's Table 2 (SPEC §3): γ = 0.99, GAE λ = 0.95, clip 0.2, 10 epochs,
//! minibatch 64, Adam 3e-4, max grad norm 0.5, 2×256 ReLU, 2 M steps, dual step η_β = 0.01.

use std::fmt;
use std::str::FromStr;

use radar_attacks::params::OrDefault;
use radar_attacks::{Norm, Target};
use radar_envs::EnvKind;
use radar_params::{Validate, Violation, check_positive, check_range};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// `adversary.kind` (`lstm`, `mlp` or `none`) and `adversary.critic`: the kinds and critic
/// layouts of `radar-adversary-v1`, defined by the adversary runtime that owns the format.
pub use radar_adversary_runtime::{AdversaryCritic, LearnedKind as AdversaryKind};

/// Training methods implemented by [`crate::train`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// PPO on the nominal environment.
    Ppo,
    /// PPO-Lagrangian on the nominal environment (the safe-RL core of RADAR, no adversary).
    PpoLag,
    /// Robust RL: PPO against the `lstm` adversary with reward −r (κ = 0), no safety term.
    Rarl,
    /// Robust safe RL: PPO-Lagrangian against the per-step `mlp` adversary, reward −r + κc.
    Rsrl,
    /// RADAR (Algorithm 1): PPO-Lagrangian against the `lstm` adversary, N_adv adversary
    /// updates per policy update.
    Radar,
    /// Constrained Policy Optimization (Achiam et al. 2017) on the nominal environment
    /// ([`crate::cpo`]).
    Cpo,
    /// SA-PPO (Zhang et al. 2020): PPO plus the state-adversarial smoothness regulariser
    /// ([`crate::sa`]).
    SaPpo,
    /// Randomized smoothing: PPO trained with Gaussian observation noise, deployed as the
    /// smoothed policy ([`crate::smoothing`]).
    RsRl,
    /// Standard adversarial training: PPO under the per-step white-box `pgd` attack on the
    /// current policy (ℓ2, ε = 0.1; `radar_whitebox::PgdAttack`), no safety term.
    PgdAt,
    /// The RADAR ablation: PPO-Lagrangian as `radar`, with the per-step `pgd` attack in place
    /// of the learned LSTM adversary.
    RadarStep,
}

impl Method {
    /// Every implemented method.
    pub const ALL: [Method; 10] = [
        Method::Ppo,
        Method::PpoLag,
        Method::Rarl,
        Method::Rsrl,
        Method::Radar,
        Method::Cpo,
        Method::SaPpo,
        Method::RsRl,
        Method::PgdAt,
        Method::RadarStep,
    ];

    /// The id on the command line and in files.
    pub fn as_str(self) -> &'static str {
        match self {
            Method::Ppo => "ppo",
            Method::PpoLag => "ppo_lag",
            Method::Rarl => "rarl",
            Method::Rsrl => "rsrl",
            Method::Radar => "radar",
            Method::Cpo => "cpo",
            Method::SaPpo => "sa_ppo",
            Method::RsRl => "rs_rl",
            Method::PgdAt => "pgd_at",
            Method::RadarStep => "radar_step",
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Method::ALL
            .into_iter()
            .find(|m| m.as_str() == s)
            .ok_or_else(|| {
                let known: Vec<&str> = Method::ALL.iter().map(|m| m.as_str()).collect();
                format!("unknown method `{s}`: known are {}", known.join(", "))
            })
    }
}

/// How the Lagrange multiplier β evolves (SPEC §3 ablation switch).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BetaSchedule {
    /// Dual ascent β ← max(0, β + η_β (Ĵc − d)).
    Adaptive,
    /// β held at a constant.
    Fixed(f64),
    /// No safety term (β = 0).
    None,
}

impl FromStr for BetaSchedule {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "adaptive" => Ok(BetaSchedule::Adaptive),
            "none" => Ok(BetaSchedule::None),
            other => match other.strip_prefix("fixed:").map(str::parse::<f64>) {
                Some(Ok(v)) if v.is_finite() && v >= 0.0 => Ok(BetaSchedule::Fixed(v)),
                _ => Err(format!(
                    "beta schedule `{other}`: expected adaptive, none or fixed:V with V >= 0"
                )),
            },
        }
    }
}

impl fmt::Display for BetaSchedule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BetaSchedule::Adaptive => f.write_str("adaptive"),
            BetaSchedule::Fixed(v) => write!(f, "fixed:{v}"),
            BetaSchedule::None => f.write_str("none"),
        }
    }
}

impl Serialize for BetaSchedule {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.to_string())
    }
}

impl<'de> Deserialize<'de> for BetaSchedule {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// PPO-Lagrangian settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LagrangianConfig {
    /// `adaptive`, `fixed:V` or `none`.
    pub schedule: BetaSchedule,
    /// Initial β. Default 0.
    pub beta_init: f64,
    /// Dual step η_β. Default 0.01.
    pub eta: f64,
    /// Threshold d as a multiple of the benchmark's d (the ×0.5…×2 ablation). Default 1.
    pub threshold_scale: f64,
}

impl Default for LagrangianConfig {
    fn default() -> Self {
        LagrangianConfig {
            schedule: BetaSchedule::Adaptive,
            beta_init: 0.0,
            eta: 0.01,
            threshold_scale: 1.0,
        }
    }
}

/// How the cost critic of the methods with one (`ppo_lag`, `rsrl`, `radar`, `radar_step`,
/// `cpo`) is built.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CostCritic {
    /// An output head `c.out` on the value net's hidden layers: one trunk, two heads, so the
    /// cost critic costs one 256 → 1 layer instead of a third 2×256 net (PPO-Lagrangian's
    /// training time went from 1.4× PPO's to 1.1×; on two seeds, returns and costs after
    /// 100 000 lane-keeping steps and 30 000 voltage-control `radar` steps were within seed
    /// noise of the separate net's). Default.
    #[default]
    Shared,
    /// A net of its own (`c.0`, `c.2`, ..., `c.out`, the value net's widths), as in OmniSafe.
    Separate,
}

impl fmt::Display for CostCritic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            CostCritic::Shared => "shared",
            CostCritic::Separate => "separate",
        })
    }
}
/// The learned adversary of a run (the `adversary` group of the method files).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdversaryConfig {
    /// `lstm`, `mlp` or `none`.
    pub kind: AdversaryKind,
    /// `default` (lane: actuator, grid: sensor), `sensor` or `actuator`.
    pub target: OrDefault<Target>,
    /// Bound ε, or `default` (lane 0.1 rad / 0.1 per reading, grid 0.05 pu sensor, 0.02 pu
    /// actuator).
    pub epsilon: OrDefault<f64>,
    /// Norm of the bound: `box` or `l2`.
    pub norm: Norm,
    /// Correlation length L: the adversary acts every L steps and holds ξ in between.
    pub corr_len: usize,
    /// Correlation lengths drawn per training episode: when not empty, every episode of a
    /// training adversary draws its L uniformly from this list (e.g. `[1, 10, 20, 50]`, the
    /// evaluation sweep of SPEC §4) and `corr_len` is what a saved adversary records. Empty
    /// (the default): every episode uses `corr_len`.
    pub corr_lens: Vec<usize>,
    /// Weight κ of the cost in the adversary reward −r + κc.
    pub kappa: f64,
    /// Hidden width (LSTM cells or MLP units). Default 128.
    pub hidden: usize,
    /// Layers (LSTM layers or MLP hidden layers). Default 2.
    pub layers: usize,
    /// Truncated-BPTT chunk length in adversary decisions (lstm only).
    pub seq_len: usize,
    /// Adam learning rate of the adversary. Default 3e-4.
    pub lr: f64,
    /// Adversary PPO phases per policy update (N_adv). Default 2.
    pub n_adv: usize,
    /// Epochs per adversary PPO phase. Default 10 (Table 2: the policy's).
    pub epochs: usize,
    /// Adversary minibatch, in decisions (one decision = one sample, as for the policy; lstm:
    /// rounded to whole chunks of `seq_len`). Default 64 (Table 2).
    pub minibatch: usize,
    /// Initial log std of the adversary, in units of ε. Default 0 (std = ε at the start; with
    /// −0.5 the std shrank before the readings that move the victim little had their means off
    /// 0: README, the learned adversary's settings).
    pub init_log_std: f64,
    /// The mean head's range in units of ε: mean = `mean_scale`·tanh(·). 1 is SPEC §2's
    /// "tanh mean scaled to the bound", which a deterministic mean only approaches; above 1
    /// the mean can sit on the bound (the projection clips it), as a constant attack at the
    /// bound does. Default 1.25, a measured deviation (README).
    pub mean_scale: f64,
    /// The adversary's critic: `separate` (a `layers`×`hidden` tanh MLP of its own on the
    /// adversary's input, as the paper's §4.3) or `shared` (a value head on the LSTM trunk;
    /// `mlp` adversaries always have a critic of their own).
    pub critic: AdversaryCritic,
    /// Normalise the critic's targets by the running mean and std of the returns it has seen
    /// (the critic predicts standardised returns). A decision's return sums up to L steps of
    /// −r + κc, so its magnitude reaches tens; at lr 3e-4 an unnormalised critic takes most of a
    /// short training to reach that scale, and until then the advantages carry little signal.
    /// Default true.
    pub value_norm: bool,
    /// Warm-up of the per-step `pgd` training attack of `pgd_at` and `radar_step`: its bound
    /// grows linearly from 0 to ε over this fraction of `total_steps` ([`linear_ramp`], as
    /// SA-PPO ramps its ε), so the policy learns to drive before it learns to resist. A
    /// learned adversary starts weak and learns, so the key does not apply to it. Default 0
    /// (full bound from the first update); `pgd_at` and `radar_step` default to 0.4.
    pub warmup: f64,
}

impl Default for AdversaryConfig {
    fn default() -> Self {
        AdversaryConfig {
            kind: AdversaryKind::None,
            target: OrDefault::default(),
            epsilon: OrDefault::default(),
            norm: Norm::Box,
            corr_len: 1,
            corr_lens: Vec::new(),
            kappa: 0.5,
            hidden: 128,
            layers: 2,
            seq_len: 16,
            lr: 3e-4,
            n_adv: 2,
            epochs: 10,
            minibatch: 64,
            init_log_std: 0.0,
            mean_scale: 1.25,
            critic: AdversaryCritic::Separate,
            value_norm: true,
            warmup: 0.0,
        }
    }
}

impl AdversaryConfig {
    /// The target on benchmark `env`.
    pub fn target_for(&self, env: EnvKind) -> Target {
        match self.target {
            OrDefault::Value(t) => t,
            OrDefault::Default(_) => radar_attacks::default_target(env),
        }
    }

    /// The bound ε on benchmark `env`.
    pub fn epsilon_for(&self, env: EnvKind) -> f64 {
        match self.epsilon {
            OrDefault::Value(e) => e,
            OrDefault::Default(_) => radar_attacks::default_epsilon(env, self.target_for(env)),
        }
    }
}

/// Settings of `cpo` (Achiam et al. 2017; see [`crate::cpo`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CpoConfig {
    /// Trust-region size δ: the bound on the mean KL(old ‖ new) of a policy step. Default 0.01.
    pub target_kl: f64,
    /// Damping added to the Fisher-vector products (H + damping·I). Default 0.1.
    pub damping: f64,
    /// Conjugate-gradient iterations per solve. Default 10.
    pub cg_iters: usize,
    /// Step shrink factor of the backtracking line search. Default 0.8.
    pub backtrack_ratio: f64,
    /// Line-search trials before the step is rejected (the policy then stays put). Default 15.
    pub backtrack_steps: usize,
    /// Episode cost limit d, or `default`: the benchmark's threshold times
    /// `lagrangian.threshold_scale`.
    pub cost_limit: OrDefault<f64>,
}

impl Default for CpoConfig {
    fn default() -> Self {
        CpoConfig {
            target_kl: 0.01,
            damping: 0.1,
            cg_iters: 10,
            backtrack_ratio: 0.8,
            backtrack_steps: 15,
            cost_limit: OrDefault::default(),
        }
    }
}

/// Settings of the SA-PPO regulariser (Zhang et al. 2020; see [`crate::sa`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SaConfig {
    /// Weight κ of the regulariser in the PPO loss. Default 0.1.
    pub kappa: f64,
    /// Final bound ε of the ℓ∞ ball, in **normalised** observation units (after the running
    /// mean/std normalisation the policy sees). Default 0.1.
    pub epsilon: f64,
    /// Fraction of `total_steps` over which ε ramps linearly from 0 to `epsilon`. Default 0.4.
    pub ramp_fraction: f64,
    /// Sign-gradient (PGD) ascent steps of the inner maximisation, each of ε/4. Default 10.
    pub pgd_steps: usize,
    /// Standard deviation of the SGLD noise added to each inner step, in units of ε
    /// (0 = plain PGD). Default 0.
    pub sgld_noise: f64,
}

impl Default for SaConfig {
    fn default() -> Self {
        SaConfig {
            kappa: 0.1,
            epsilon: 0.1,
            ramp_fraction: 0.4,
            pgd_steps: 10,
            sgld_noise: 0.0,
        }
    }
}

/// Settings of `rs_rl` (randomized smoothing; see [`crate::smoothing`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SmoothingConfig {
    /// Gaussian noise σ added to every raw observation component in training and deployment,
    /// or `default` (lane keeping 0.1, voltage control 0.02).
    pub sigma: OrDefault<f64>,
    /// Noisy copies averaged by the deployed smoothed policy. Default 100.
    pub samples: usize,
    /// Action tolerance of the reported certified radius, as a fraction of each actuator's
    /// range: the radius is the ℓ2 perturbation within which no smoothed action component
    /// moves by more than `tolerance · (high − low)`. Default 0.1.
    pub tolerance: f64,
}

impl Default for SmoothingConfig {
    fn default() -> Self {
        SmoothingConfig {
            sigma: OrDefault::default(),
            samples: 100,
            tolerance: 0.1,
        }
    }
}

impl SmoothingConfig {
    /// σ on benchmark `env`.
    pub fn sigma_for(&self, env: EnvKind) -> f64 {
        match self.sigma {
            OrDefault::Value(s) => s,
            OrDefault::Default(_) => match env {
                EnvKind::LaneKeeping => 0.1,
                EnvKind::VoltageControl => 0.02,
            },
        }
    }
}

/// Everything a training run needs besides the benchmark and seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Method.
    pub method: Method,
    /// Environment steps to train for. Default 2 000 000.
    pub total_steps: u64,
    /// Parallel environments. Default 8.
    pub num_envs: usize,
    /// Environment steps per update, over all environments (a multiple of `num_envs`).
    /// Default 2048.
    pub rollout_len: usize,
    /// Discount γ. Default 0.99.
    pub gamma: f64,
    /// GAE λ. Default 0.95.
    pub gae_lambda: f64,
    /// PPO clip range. Default 0.2.
    pub clip_range: f64,
    /// Epochs per update. Default 10.
    pub epochs: usize,
    /// Minibatch size. Default 64.
    pub minibatch: usize,
    /// Adam learning rate (policy and critics). Default 3e-4.
    pub lr: f64,
    /// Global gradient-norm clip. Default 0.5.
    pub max_grad_norm: f64,
    /// Value-loss coefficient. Default 0.5.
    pub vf_coef: f64,
    /// Entropy bonus coefficient. Default 0.
    pub ent_coef: f64,
    /// Hidden widths of the policy and value MLPs. Default [256, 256].
    pub hidden: Vec<usize>,
    /// Initial log standard deviation of the policy, in normalised action units (the network
    /// acts in [−1, 1], mapped affinely onto the actuator range). Default −0.5.
    pub init_log_std: f64,
    /// Observation normaliser clip. Default 10.
    pub obs_clip: f64,
    /// How the cost critic is built (methods with one). Default `shared`.
    pub cost_critic: CostCritic,
    /// PPO-Lagrangian settings (used by `ppo_lag`, `rsrl`, `radar`).
    pub lagrangian: LagrangianConfig,
    /// The learned adversary (used by `rarl`, `rsrl`, `radar`).
    pub adversary: AdversaryConfig,
    /// Constrained Policy Optimization settings (used by `cpo`).
    pub cpo: CpoConfig,
    /// SA-PPO regulariser settings (used by `sa_ppo`).
    pub sa: SaConfig,
    /// Randomized-smoothing settings (used by `rs_rl`).
    pub smoothing: SmoothingConfig,
    /// Episodes of the final nominal evaluation. Default 10.
    pub eval_episodes: usize,
    /// Updates between checkpoints (0 = only at the end). Default 25.
    pub checkpoint_every: usize,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            method: Method::Ppo,
            total_steps: 2_000_000,
            num_envs: 8,
            rollout_len: 2048,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip_range: 0.2,
            epochs: 10,
            minibatch: 64,
            lr: 3e-4,
            max_grad_norm: 0.5,
            vf_coef: 0.5,
            ent_coef: 0.0,
            hidden: vec![256, 256],
            init_log_std: -0.5,
            obs_clip: 10.0,
            cost_critic: CostCritic::Shared,
            lagrangian: LagrangianConfig::default(),
            adversary: AdversaryConfig::default(),
            cpo: CpoConfig::default(),
            sa: SaConfig::default(),
            smoothing: SmoothingConfig::default(),
            eval_episodes: 10,
            checkpoint_every: 25,
        }
    }
}

/// The default `adversary.warmup` of `pgd_at` and `radar_step` (SA-PPO's ramp fraction).
pub const PGD_WARMUP: f64 = 0.4;

/// A bound after `steps` of `total_steps`, growing linearly from 0 to `full` over the first
/// `fraction` of training and constant after (`fraction = 0`: `full` from the start). The
/// ε schedules of `sa_ppo` (`sa.ramp_fraction`) and of the `pgd` training attack
/// (`adversary.warmup`).
pub fn linear_ramp(full: f64, fraction: f64, steps: u64, total_steps: u64) -> f64 {
    let ramp = fraction * total_steps as f64;
    if ramp <= 0.0 {
        full
    } else {
        full * (steps as f64 / ramp).min(1.0)
    }
}

/// The correlation length L of `radar`'s and `rarl`'s training adversary: it decides every 10
/// steps and holds its choice in between (SPEC §3: the training adversary is time-correlated).
/// Chosen from `scripts/bench-train-corr-len` (L = 1, 10, or drawn per episode from
/// {1, 10, 20, 50}; see the README's "Training correlation length").
pub const TRAINING_CORR_LEN: usize = 10;

impl TrainConfig {
    /// The defaults of `method`.
    pub fn for_method(method: Method) -> Self {
        let adversary = match method {
            Method::Ppo | Method::PpoLag | Method::Cpo | Method::SaPpo | Method::RsRl => {
                AdversaryConfig::default()
            }
            Method::RadarStep => AdversaryConfig {
                warmup: PGD_WARMUP,
                ..AdversaryConfig::default()
            },
            // SPEC §3: ℓ2, ε = 0.1 (on the benchmark's default target).
            Method::PgdAt => AdversaryConfig {
                norm: Norm::L2,
                epsilon: OrDefault::Value(0.1),
                warmup: PGD_WARMUP,
                ..AdversaryConfig::default()
            },
            Method::Rarl => AdversaryConfig {
                kind: AdversaryKind::Lstm,
                kappa: 0.0,
                corr_len: TRAINING_CORR_LEN,
                ..AdversaryConfig::default()
            },
            Method::Rsrl => AdversaryConfig {
                kind: AdversaryKind::Mlp,
                ..AdversaryConfig::default()
            },
            Method::Radar => AdversaryConfig {
                kind: AdversaryKind::Lstm,
                corr_len: TRAINING_CORR_LEN,
                ..AdversaryConfig::default()
            },
        };
        TrainConfig {
            method,
            adversary,
            ..TrainConfig::default()
        }
    }

    /// True when the method trains with a cost critic and a Lagrange multiplier.
    pub fn uses_lagrangian(&self) -> bool {
        matches!(
            self.method,
            Method::PpoLag | Method::Rsrl | Method::Radar | Method::RadarStep
        ) && self.lagrangian.schedule != BetaSchedule::None
    }

    /// True when the networks carry a cost critic: the Lagrangian methods and `cpo`.
    pub fn uses_cost_critic(&self) -> bool {
        self.uses_lagrangian() || self.method == Method::Cpo
    }

    /// The observation-noise σ of `rs_rl` on benchmark `env` (raw observation units); `None`
    /// for every other method.
    pub fn obs_noise_for(&self, env: EnvKind) -> Option<f64> {
        (self.method == Method::RsRl).then(|| self.smoothing.sigma_for(env))
    }

    /// True when the method trains under the per-step white-box `pgd` attack (`pgd_at`,
    /// `radar_step`), with the bound of the `adversary` group (target, epsilon, norm).
    pub fn uses_pgd(&self) -> bool {
        matches!(self.method, Method::PgdAt | Method::RadarStep)
    }

    /// True when the method trains against a learned adversary.
    pub fn uses_adversary(&self) -> bool {
        self.adversary.kind != AdversaryKind::None
    }
}

fn violation(path: &str, value: impl fmt::Display, rule: &str) -> Violation {
    Violation {
        path: path.to_string(),
        value: value.to_string(),
        rule: rule.to_string(),
    }
}

impl Validate for TrainConfig {
    fn validate(&self) -> Result<(), Violation> {
        if self.total_steps == 0 {
            return Err(violation("total_steps", 0, "must be >= 1"));
        }
        if self.num_envs == 0 || self.num_envs > 4096 {
            return Err(violation("num_envs", self.num_envs, "must be in [1, 4096]"));
        }
        if self.rollout_len == 0 || !self.rollout_len.is_multiple_of(self.num_envs) {
            return Err(violation(
                "rollout_len",
                self.rollout_len,
                &format!(
                    "must be a positive multiple of num_envs = {}",
                    self.num_envs
                ),
            ));
        }
        check_range("gamma", self.gamma, 0.0, 1.0, "")?;
        check_range("gae_lambda", self.gae_lambda, 0.0, 1.0, "")?;
        check_range("clip_range", self.clip_range, 1e-6, 1.0, "")?;
        if self.epochs == 0 {
            return Err(violation("epochs", 0, "must be >= 1"));
        }
        if self.minibatch == 0 || self.minibatch > self.rollout_len {
            return Err(violation(
                "minibatch",
                self.minibatch,
                &format!("must be in [1, rollout_len = {}]", self.rollout_len),
            ));
        }
        check_range("lr", self.lr, 1e-8, 1.0, "")?;
        check_positive("max_grad_norm", self.max_grad_norm, "")?;
        check_range("vf_coef", self.vf_coef, 0.0, 100.0, "")?;
        check_range("ent_coef", self.ent_coef, 0.0, 1.0, "")?;
        if self.hidden.is_empty() || self.hidden.iter().any(|&w| w == 0 || w > 65_536) {
            return Err(violation(
                "hidden",
                format!("{:?}", self.hidden),
                "must be a non-empty list of widths in [1, 65536]",
            ));
        }
        check_range("init_log_std", self.init_log_std, -10.0, 5.0, "")?;
        check_positive("obs_clip", self.obs_clip, "")?;
        let l = &self.lagrangian;
        check_range("lagrangian.beta_init", l.beta_init, 0.0, 1e6, "")?;
        check_range("lagrangian.eta", l.eta, 0.0, 1e3, "")?;
        check_range(
            "lagrangian.threshold_scale",
            l.threshold_scale,
            0.0,
            1e3,
            "",
        )?;
        let a = &self.adversary;
        if a.corr_len == 0 || a.corr_len > 100_000 {
            return Err(violation(
                "adversary.corr_len",
                a.corr_len,
                "must be in [1, 100000]",
            ));
        }
        check_range("adversary.mean_scale", a.mean_scale, 1.0, 4.0, "")?;
        if a.corr_lens.len() > 16 || a.corr_lens.iter().any(|&l| l == 0 || l > 100_000) {
            return Err(violation(
                "adversary.corr_lens",
                format!("{:?}", a.corr_lens),
                "must hold at most 16 lengths, each in [1, 100000]",
            ));
        }
        check_range("adversary.kappa", a.kappa, 0.0, 1e6, "")?;
        if a.hidden == 0 || a.hidden > 65_536 {
            return Err(violation(
                "adversary.hidden",
                a.hidden,
                "must be in [1, 65536]",
            ));
        }
        if a.layers == 0 || a.layers > 16 {
            return Err(violation(
                "adversary.layers",
                a.layers,
                "must be in [1, 16]",
            ));
        }
        if a.seq_len == 0 || a.seq_len > 10_000 {
            return Err(violation(
                "adversary.seq_len",
                a.seq_len,
                "must be in [1, 10000]",
            ));
        }
        check_range("adversary.lr", a.lr, 1e-8, 1.0, "")?;
        if a.n_adv > 100 {
            return Err(violation("adversary.n_adv", a.n_adv, "must be in [0, 100]"));
        }
        if a.epochs == 0 {
            return Err(violation("adversary.epochs", 0, "must be >= 1"));
        }
        if a.minibatch == 0 {
            return Err(violation("adversary.minibatch", 0, "must be >= 1"));
        }
        check_range("adversary.init_log_std", a.init_log_std, -10.0, 5.0, "")?;
        check_range("adversary.warmup", a.warmup, 0.0, 1.0, "")?;
        if let OrDefault::Value(e) = a.epsilon
            && !(e.is_finite() && e >= 0.0)
        {
            return Err(violation("adversary.epsilon", e, "must be finite and >= 0"));
        }
        let c = &self.cpo;
        check_range("cpo.target_kl", c.target_kl, 1e-8, 10.0, "")?;
        check_range("cpo.damping", c.damping, 0.0, 1e3, "")?;
        if c.cg_iters == 0 || c.cg_iters > 1000 {
            return Err(violation(
                "cpo.cg_iters",
                c.cg_iters,
                "must be in [1, 1000]",
            ));
        }
        if !(c.backtrack_ratio > 0.0 && c.backtrack_ratio < 1.0) {
            return Err(violation(
                "cpo.backtrack_ratio",
                c.backtrack_ratio,
                "must be in (0, 1)",
            ));
        }
        if c.backtrack_steps == 0 || c.backtrack_steps > 1000 {
            return Err(violation(
                "cpo.backtrack_steps",
                c.backtrack_steps,
                "must be in [1, 1000]",
            ));
        }
        if let OrDefault::Value(d) = c.cost_limit
            && !(d.is_finite() && d >= 0.0)
        {
            return Err(violation("cpo.cost_limit", d, "must be finite and >= 0"));
        }
        let sa = &self.sa;
        check_range("sa.kappa", sa.kappa, 0.0, 1e6, "")?;
        check_range("sa.epsilon", sa.epsilon, 0.0, 1e3, "")?;
        check_range("sa.ramp_fraction", sa.ramp_fraction, 0.0, 1.0, "")?;
        if sa.pgd_steps > 1000 {
            return Err(violation(
                "sa.pgd_steps",
                sa.pgd_steps,
                "must be in [0, 1000]",
            ));
        }
        check_range("sa.sgld_noise", sa.sgld_noise, 0.0, 100.0, "")?;
        let sm = &self.smoothing;
        if let OrDefault::Value(s) = sm.sigma
            && !(s.is_finite() && s > 0.0)
        {
            return Err(violation("smoothing.sigma", s, "must be finite and > 0"));
        }
        if sm.samples == 0 || sm.samples > radar_policy_runtime::MAX_SMOOTHING_SAMPLES {
            return Err(violation(
                "smoothing.samples",
                sm.samples,
                "must be in [1, 1000000]",
            ));
        }
        if !(sm.tolerance > 0.0 && sm.tolerance <= 1.0) {
            return Err(violation(
                "smoothing.tolerance",
                sm.tolerance,
                "must be in (0, 1]",
            ));
        }
        if self.eval_episodes == 0 {
            return Err(violation("eval_episodes", 0, "must be >= 1"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beta_schedules_parse() {
        assert_eq!(
            "adaptive".parse::<BetaSchedule>(),
            Ok(BetaSchedule::Adaptive)
        );
        assert_eq!(
            "fixed:0.1".parse::<BetaSchedule>(),
            Ok(BetaSchedule::Fixed(0.1))
        );
        assert_eq!("none".parse::<BetaSchedule>(), Ok(BetaSchedule::None));
        assert!("fixed:-1".parse::<BetaSchedule>().is_err());
        assert!("sometimes".parse::<BetaSchedule>().is_err());
    }

    #[test]
    fn defaults_are_table_2_and_valid() {
        let c = TrainConfig::default();
        assert_eq!((c.gamma, c.gae_lambda, c.clip_range), (0.99, 0.95, 0.2));
        assert_eq!(
            (c.epochs, c.minibatch, c.lr, c.max_grad_norm),
            (10, 64, 3e-4, 0.5)
        );
        assert_eq!(c.hidden, vec![256, 256]);
        assert_eq!(c.lagrangian.eta, 0.01);
        c.validate().unwrap();
        let bad = TrainConfig {
            rollout_len: 100,
            num_envs: 8,
            ..TrainConfig::default()
        };
        assert_eq!(bad.validate().unwrap_err().path, "rollout_len");
    }
}
