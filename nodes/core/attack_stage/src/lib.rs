//! The attack stage the `sensor_attack` and `actuator_attack` nodes run (DDS-facing, no
//! science of its own: the attacks are `radar_attacks` and `radar_adversary_runtime`).
//!
//! Both attack nodes take the same attack parameters; only the node whose target matches the
//! attack's target perturbs (the other passes its signal through and reports a zero `none`
//! perturbation), so the graph consumes the attack's random stream exactly as the in-process
//! loop does. Seeding: the attack stream is `Attack::new(spec, env, seed)` with the node's
//! `seed` parameter (the launcher passes the episode seed), reset at the start of every
//! episode, as `radar_attacks::run_episode` does.
//!
//! Attacks that need the plant keep their own copy of it, built from the same benchmark
//! parameters and reset from the same seeded stream (`EnvRng::seed_from_u64(seed)`, one reset
//! per episode, in order) as the sim:
//!
//! - `bias` runs its probe rollouts of the victim (`policy`, the same frozen policy as the
//!   policy node, its fallback when it fails) on the copy at each episode start, as
//!   `radar_attacks::run_episode` does in process;
//! - `lstm` / `mlp` (a saved adversary, `adversary_dir`, run by `radar_adversary_runtime`) read
//!   the true state from the copy, which steps with each applied command: the actuator stage
//!   applies its own output, the sensor stage follows `/radar/cmd/attacked` and holds an
//!   observation until the command of the previous step has been applied. Learned attacks need
//!   lockstep (in real time the plant is not stepped once per command).
//!
//! Lockstep robustness: a stage answers a repeated (episode, step) with the output it already
//! sent, without advancing its random stream, hidden state or plant copy, so a sim that
//! re-sends a lost step gets the same numbers back.

use std::time::Duration;

use radar_adversary_runtime::{AdversaryState, LearnedAdversary};
use radar_attacks::params::OrDefault;
use radar_attacks::{Attack, AttackKind, AttackSpec, Context, Norm, Target};
use radar_envs::{AnyEnv, Env, EnvRng, EnvSpec};
use radar_msgs::topics::Topic;
use radar_msgs::{Command, Observation, Perturbation, RosMessage, topics};
use radar_node_runtime::{Node, RuntimeError, WaitOutcome};
use radar_params::{Validate, Violation};
use radar_policy_runtime::FrozenPolicy;
use rand::SeedableRng;

/// Exit code: the attack settings are invalid (or a file they name cannot be used).
pub const EXIT_ATTACK: u8 = 20;
/// Exit code: the downstream node did not appear within `startup_timeout_s`.
pub const EXIT_STARTUP: u8 = 21;

/// Parameters of both attack nodes.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Benchmark: `lane_keeping` or `voltage_control`.
    pub env: String,
    /// Benchmark parameters file (ROS 2 YAML); `""` = SPEC defaults.
    pub env_params: String,
    /// Attack kind: `none`, `random`, `bias`, `ou`, or a saved learned adversary `lstm` / `mlp`
    /// (`adversary_dir`).
    pub kind: String,
    /// `sensor` or `actuator`; `default` (or `""`) = the benchmark's SPEC default (learned:
    /// from the file).
    pub target: String,
    /// Bound ε in the target's units, or `default` (a negative number too) = the SPEC default
    /// (learned: from the file). `params/attacks/*.yaml` write it so.
    pub epsilon: OrDefault<f64>,
    /// `box` or `l2` (learned: from the file).
    pub norm: String,
    /// Correlation length L (steps) (learned: from the file).
    pub corr_len: u32,
    /// Seed of the attack's random stream and of the plant copy's episode stream (the sim's).
    pub seed: u64,
    /// Seconds to wait for the downstream node (exit 21).
    pub startup_timeout_s: f64,
    /// `lstm` / `mlp`: the directory of `adversary.json` + `adversary.safetensors`.
    pub adversary_dir: String,
    /// `bias`: the victim's `policy.json` for the probe rollouts.
    pub policy: String,
    /// `bias`: steps of each probe rollout. Default 20.
    pub probe_steps: u32,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            env: "lane_keeping".into(),
            env_params: String::new(),
            kind: "none".into(),
            target: "default".into(),
            epsilon: OrDefault::default(),
            norm: "box".into(),
            corr_len: 1,
            seed: 0,
            startup_timeout_s: 30.0,
            adversary_dir: String::new(),
            policy: String::new(),
            probe_steps: 20,
        }
    }
}

impl Validate for Params {
    fn validate(&self) -> Result<(), Violation> {
        if let OrDefault::Value(e) = self.epsilon
            && !e.is_finite()
        {
            return Err(Violation {
                path: "epsilon".into(),
                value: e.to_string(),
                rule: "must be finite, or `default`".into(),
            });
        }
        if self.corr_len == 0 {
            return Err(Violation {
                path: "corr_len".into(),
                value: "0".into(),
                rule: "must be >= 1 (steps)".into(),
            });
        }
        if self.probe_steps == 0 {
            return Err(Violation {
                path: "probe_steps".into(),
                value: "0".into(),
                rule: "must be >= 1 (steps)".into(),
            });
        }
        radar_params::check_range(
            "startup_timeout_s",
            self.startup_timeout_s,
            1e-3,
            1e6,
            "(s)",
        )
    }
}

impl Params {
    /// The attack spec these parameters describe on benchmark `env` (kinds that need no
    /// learning).
    pub fn spec(&self, env: &EnvSpec) -> Result<AttackSpec, String> {
        let kind: AttackKind = self.kind.parse().map_err(|e| format!("kind: {e}"))?;
        let mut spec = AttackSpec::defaults_for(env.kind, kind);
        match self.target.as_str() {
            "" | "default" => {}
            "sensor" => spec.target = Target::Sensor,
            "actuator" => spec.target = Target::Actuator,
            other => {
                return Err(format!(
                    "target = `{other}`: expected sensor, actuator or default"
                ));
            }
        }
        spec.epsilon = match self.epsilon {
            OrDefault::Value(e) if e >= 0.0 => e,
            _ => radar_attacks::default_epsilon(env.kind, spec.target),
        };
        spec.norm = self
            .norm
            .parse::<Norm>()
            .map_err(|e| format!("norm: {e}"))?;
        spec.corr_len = self.corr_len as usize;
        spec.probe_steps = self.probe_steps as usize;
        spec.validate().map_err(|e| e.to_string())?;
        Ok(spec)
    }
}

fn norm_str(n: Norm) -> &'static str {
    match n {
        Norm::Box => Perturbation::NORM_BOX,
        Norm::L2 => Perturbation::NORM_L2,
    }
}

/// The stage's copy of the plant: the sim's benchmark, reset from the sim's episode stream.
#[derive(Debug)]
struct Plant {
    env: AnyEnv,
    rng: EnvRng,
    /// The episode the copy is in (`None` before the first reset).
    episode: Option<u32>,
}

impl Plant {
    fn new(env: AnyEnv, seed: u64) -> Self {
        Plant {
            env,
            rng: EnvRng::seed_from_u64(seed),
            episode: None,
        }
    }

    /// Resets into `episode` (one reset per episode, in order, as the sim); true if it did.
    fn enter(&mut self, episode: u32) -> bool {
        let mut moved = false;
        while self.episode.is_none_or(|e| e < episode) {
            self.env.reset(&mut self.rng);
            self.episode = Some(self.episode.map_or(0, |e| e + 1));
            moved = true;
        }
        moved
    }

    fn position(&self) -> Option<(u32, u32)> {
        self.episode.map(|e| (e, self.env.t() as u32))
    }

    fn step(&mut self, applied: &[f64]) {
        if let Err(e) = self.env.step(applied, None) {
            log::error!("plant copy: {e} (the sim refuses the same command)");
        }
    }
}

/// What perturbs on this stage.
#[derive(Debug)]
enum Engine {
    /// `none`, `random`, `ou`.
    Simple(Box<Attack>),
    /// `bias`: probe rollouts of `policy` on the plant copy at each episode start.
    Bias {
        attack: Box<Attack>,
        policy: Box<FrozenPolicy>,
    },
    /// A saved learned adversary.
    Learned {
        adv: Box<LearnedAdversary>,
        st: Box<AdversaryState>,
    },
}

/// How the stage describes its attack on `/radar/attack/*`.
#[derive(Debug, Clone)]
struct Label {
    kind: String,
    epsilon: f64,
    norm: Norm,
    corr_len: usize,
}

/// One attack stage (sensor or actuator); DDS-free.
#[derive(Debug)]
pub struct AttackStage {
    own: Target,
    label: Label,
    env: EnvSpec,
    /// The attack, when it targets this stage.
    engine: Option<Engine>,
    /// The plant copy (bias, learned).
    plant: Option<Plant>,
    last: Option<(u32, u32)>,
    last_obs: Option<(Observation, Perturbation)>,
    last_cmd: Option<(Command, Perturbation)>,
    /// Sensor stage of a learned attack: an observation waiting for the previous step's
    /// command to reach the plant copy.
    pending: Option<Observation>,
    readings: Vec<f64>,
    xi: Vec<f64>,
    names: Vec<String>,
}

impl AttackStage {
    fn build(
        own: Target,
        label: Label,
        env: &EnvSpec,
        engine: Option<Engine>,
        plant: Option<Plant>,
    ) -> Self {
        let names: Vec<String> = match own {
            Target::Sensor => env
                .sensor_indices
                .iter()
                .map(|&i| env.obs_names[i].clone())
                .collect(),
            Target::Actuator => env.action_names.clone(),
        };
        let dim = names.len();
        AttackStage {
            own,
            label,
            env: env.clone(),
            engine,
            plant,
            last: None,
            last_obs: None,
            last_cmd: None,
            pending: None,
            readings: vec![0.0; dim],
            xi: vec![0.0; dim],
            names,
        }
    }

    fn label_of(spec: &AttackSpec) -> Label {
        Label {
            kind: spec.kind.as_str().into(),
            epsilon: spec.epsilon,
            norm: spec.norm,
            corr_len: spec.corr_len,
        }
    }

    /// The stage for target `own` under attack `spec` on benchmark `env`, seeded with `seed`.
    /// `bias` on this stage's target needs the plant and the victim: [`AttackStage::bias`].
    pub fn new(spec: &AttackSpec, env: &EnvSpec, own: Target, seed: u64) -> Result<Self, String> {
        if spec.kind == AttackKind::Bias && spec.target == own {
            return Err(
                "attack `bias` needs probe rollouts of the victim on a copy of the plant: build \
                 the stage with the benchmark and the policy (parameter `policy`)"
                    .into(),
            );
        }
        let engine = if spec.target == own {
            Some(Engine::Simple(Box::new(
                Attack::new(spec, env, seed).map_err(|e| e.to_string())?,
            )))
        } else {
            None
        };
        Ok(Self::build(own, Self::label_of(spec), env, engine, None))
    }

    /// A `bias` stage: its probe rollouts run `policy` on a copy of `env` reset from the sim's
    /// episode stream `seed`.
    pub fn bias(
        spec: &AttackSpec,
        env: AnyEnv,
        policy: FrozenPolicy,
        own: Target,
        seed: u64,
    ) -> Result<Self, String> {
        if spec.target != own {
            return Self::new(spec, env.spec(), own, seed);
        }
        let spec_env = env.spec().clone();
        if policy.obs_dim() != spec_env.obs_dim || policy.act_dim() != spec_env.act_dim {
            return Err(format!(
                "policy: {} observations and {} actions, benchmark {} has {} and {}",
                policy.obs_dim(),
                policy.act_dim(),
                spec_env.kind,
                spec_env.obs_dim,
                spec_env.act_dim
            ));
        }
        let attack = Attack::new(spec, &spec_env, seed).map_err(|e| e.to_string())?;
        Ok(Self::build(
            own,
            Self::label_of(spec),
            &spec_env,
            Some(Engine::Bias {
                attack: Box::new(attack),
                policy: Box::new(policy),
            }),
            Some(Plant::new(env, seed)),
        ))
    }

    /// A stage running the saved adversary `adv` (deterministic: its mean, as in-process
    /// evaluation), reading the true state from a copy of `env` reset from the sim's episode
    /// stream `seed`.
    pub fn learned(adv: LearnedAdversary, env: AnyEnv, own: Target, seed: u64) -> Self {
        let m = adv.meta();
        let label = Label {
            kind: m.kind.as_str().into(),
            epsilon: m.epsilon,
            norm: m.norm,
            corr_len: m.corr_len,
        };
        let spec_env = env.spec().clone();
        if m.target != own {
            return Self::build(own, label, &spec_env, None, None);
        }
        let st = AdversaryState::new(&adv, false, radar_adversary_runtime::state_seed(seed));
        Self::build(
            own,
            label,
            &spec_env,
            Some(Engine::Learned {
                adv: Box::new(adv),
                st: Box::new(st),
            }),
            Some(Plant::new(env, seed)),
        )
    }

    /// Whether this stage perturbs.
    pub fn active(&self) -> bool {
        self.engine.is_some()
    }

    /// Whether the stage must see the applied commands (`/radar/cmd/attacked`): the sensor
    /// stage of a learned attack.
    pub fn needs_applied_commands(&self) -> bool {
        self.own == Target::Sensor && matches!(self.engine, Some(Engine::Learned { .. }))
    }

    /// Whether (episode, step) is new (true), or already answered / older (false).
    fn is_new(&self, episode: u32, step: u32) -> bool {
        self.last.is_none_or(|last| (episode, step) > last)
    }

    /// Takes (episode, step) as the current step; resets the attack on a new episode.
    fn admit(&mut self, episode: u32, step: u32) {
        let new_episode = self.last.is_none_or(|(e, _)| e != episode);
        self.last = Some((episode, step));
        if !new_episode {
            return;
        }
        if let Some(p) = self.plant.as_mut() {
            p.enter(episode);
        }
        match self.engine.as_mut() {
            Some(Engine::Simple(a)) => {
                if let Err(e) = a.reset(None) {
                    log::error!("attack reset: {e}");
                }
            }
            Some(Engine::Bias { attack, policy }) => {
                let Some(plant) = self.plant.as_ref() else {
                    return;
                };
                let steps = attack.spec().probe_steps;
                let target = attack.spec().target;
                // The victim as in-process evaluation runs it: the policy node's fallback (the
                // action-range centre) when it fails.
                let centre = policy.action_centre();
                let mut act = |o: &[f64], a: &mut [f64]| {
                    if policy.act(o, a).is_err() {
                        a.copy_from_slice(&centre);
                    }
                };
                let mut probe = radar_attacks::rollout_probe(&plant.env, &mut act, target, steps);
                if let Err(e) = attack.reset(Some(&mut probe)) {
                    log::error!("bias reset: {e}");
                }
            }
            Some(Engine::Learned { st, .. }) => st.reset(),
            None => {}
        }
    }

    fn perturbation(
        &self,
        header: &radar_msgs::std_msgs::Header,
        episode: u32,
        step: u32,
    ) -> Perturbation {
        let active = self.active();
        Perturbation {
            header: header.clone(),
            episode,
            step,
            target: match self.own {
                Target::Sensor => Perturbation::TARGET_SENSOR,
                Target::Actuator => Perturbation::TARGET_ACTUATOR,
            }
            .into(),
            kind: if active {
                self.label.kind.clone()
            } else {
                Perturbation::KIND_NONE.into()
            },
            epsilon: if active { self.label.epsilon } else { 0.0 },
            norm: norm_str(self.label.norm).into(),
            corr_len: self.label.corr_len as u32,
            names: self.names.clone(),
            values: if active {
                self.xi.clone()
            } else {
                vec![0.0; self.names.len()]
            },
        }
    }

    /// ξ for this step into `self.xi` (nominal in `self.readings`); a learned adversary that
    /// fails gives ξ = 0 (logged).
    fn choose(&mut self, t: usize) {
        let state: &[f64] = self.plant.as_ref().map_or(&[], |p| p.env.state());
        let simple = match self.engine.as_mut() {
            Some(Engine::Simple(a)) => Some(a.as_mut()),
            Some(Engine::Bias { attack, .. }) => Some(attack.as_mut()),
            _ => None,
        };
        if let Some(a) = simple {
            let ctx = Context {
                t,
                state,
                nominal: &self.readings,
            };
            a.perturb(&ctx, &mut self.xi);
            return;
        }
        match self.engine.as_mut() {
            Some(Engine::Simple(_) | Engine::Bias { .. }) => {}
            Some(Engine::Learned { adv, st }) => {
                match st.perturbation(adv, state, &self.readings) {
                    Ok(x) => self.xi.copy_from_slice(&x),
                    Err(e) => {
                        log::error!("learned adversary: {e}; no perturbation");
                        self.xi.fill(0.0);
                    }
                }
            }
            None => {}
        }
    }

    /// Sensor stage: the attacked observation and the perturbation. `None`: an older step, or
    /// (learned) held until the previous command reached the plant copy
    /// ([`AttackStage::on_applied_command`] then answers). A repeat of the last step gets the
    /// same answer again.
    pub fn on_observation(&mut self, obs: &Observation) -> Option<(Observation, Perturbation)> {
        if !self.is_new(obs.episode, obs.step) {
            return self
                .last_obs
                .as_ref()
                .filter(|_| self.last == Some((obs.episode, obs.step)))
                .cloned();
        }
        if self.needs_applied_commands()
            && let Some(p) = self.plant.as_mut()
        {
            if obs.step == 0 {
                p.enter(obs.episode);
            }
            if p.position() != Some((obs.episode, obs.step)) {
                self.pending = Some(obs.clone());
                return None;
            }
        }
        self.answer_observation(obs)
    }

    fn answer_observation(&mut self, obs: &Observation) -> Option<(Observation, Perturbation)> {
        self.pending = None;
        self.admit(obs.episode, obs.step);
        let mut out = obs.clone();
        if self.engine.is_some()
            && self.own == Target::Sensor
            && obs.values.len() == self.env.obs_dim
        {
            for (j, &i) in self.env.sensor_indices.iter().enumerate() {
                self.readings[j] = obs.values[i];
            }
            self.choose(obs.step as usize);
            self.env.apply_sensor(&mut out.values, Some(&self.xi));
            out.attacked = true;
        }
        let p = self.perturbation(&obs.header, obs.episode, obs.step);
        self.last_obs = Some((out.clone(), p.clone()));
        Some((out, p))
    }

    /// Sensor stage of a learned attack: the command the plant applied (from
    /// `/radar/cmd/attacked`). Steps the plant copy (once per step: repeats and other steps are
    /// ignored) and feeds the victim's action back to the adversary; answers an observation
    /// that was waiting for it.
    pub fn on_applied_command(&mut self, cmd: &Command) -> Option<(Observation, Perturbation)> {
        let key = (cmd.episode, cmd.step);
        let plant = self.plant.as_mut()?;
        if self.last != Some(key) || plant.position() != Some(key) {
            return None;
        }
        if cmd.values.len() != self.env.act_dim {
            log::error!(
                "applied command of episode {} step {} has {} values, the plant {}",
                cmd.episode,
                cmd.step,
                cmd.values.len(),
                self.env.act_dim
            );
            return None;
        }
        if let Some(Engine::Learned { adv, st }) = self.engine.as_mut() {
            // Off-target actuator stages pass the victim's action through unchanged.
            st.record_action(adv, &cmd.values);
        }
        plant.step(&cmd.values);
        let pending = self.pending.take()?;
        if plant.position() == Some((pending.episode, pending.step)) || pending.step == 0 {
            if pending.step == 0 {
                plant.enter(pending.episode);
            }
            self.answer_observation(&pending)
        } else {
            self.pending = Some(pending);
            None
        }
    }

    /// Actuator stage: the attacked command (saturated action + ξ, which the plant applies as
    /// is) and the perturbation (`None`: an older step). A repeat of the last step gets the
    /// same answer again.
    pub fn on_command(&mut self, cmd: &Command) -> Option<(Command, Perturbation)> {
        if !self.is_new(cmd.episode, cmd.step) {
            return self
                .last_cmd
                .as_ref()
                .filter(|_| self.last == Some((cmd.episode, cmd.step)))
                .cloned();
        }
        self.admit(cmd.episode, cmd.step);
        let mut out = cmd.clone();
        if self.engine.is_some()
            && self.own == Target::Actuator
            && cmd.values.len() == self.env.act_dim
        {
            for (k, c) in self.readings.iter_mut().enumerate() {
                *c = cmd.values[k].clamp(self.env.action_low[k], self.env.action_high[k]);
            }
            if let Some(p) = self.plant.as_ref()
                && p.position() != Some((cmd.episode, cmd.step))
            {
                log::error!(
                    "plant copy at {:?}, command for episode {} step {}: the true state is \
                     out of step",
                    p.position(),
                    cmd.episode,
                    cmd.step
                );
            }
            self.choose(cmd.step as usize);
            if let Some(Engine::Learned { adv, st }) = self.engine.as_mut() {
                st.record_action(adv, &cmd.values);
            }
            for (k, v) in out.values.iter_mut().enumerate() {
                *v = self.readings[k] + self.xi[k];
            }
            out.attacked = true;
            if let Some(p) = self.plant.as_mut()
                && matches!(self.engine, Some(Engine::Learned { .. }))
            {
                p.step(&out.values);
            }
        }
        let p = self.perturbation(&cmd.header, cmd.episode, cmd.step);
        self.last_cmd = Some((out.clone(), p.clone()));
        Some((out, p))
    }
}

/// Builds the stage for `own` from the node's parameters.
pub fn stage_from_params(p: &Params, own: Target) -> Result<AttackStage, RuntimeError> {
    let fault = |e: String| RuntimeError::fault(EXIT_ATTACK, e);
    let env = radar_envs::build_env(&p.env, &p.env_params).map_err(|e| fault(e.to_string()))?;
    let stage = match p.kind.as_str() {
        "lstm" | "mlp" => {
            if p.adversary_dir.is_empty() {
                return Err(fault(format!(
                    "kind = {}: parameter adversary_dir (the saved adversary's directory) is \
                     required",
                    p.kind
                )));
            }
            let adv = LearnedAdversary::load(&p.adversary_dir, env.spec())
                .map_err(|e| fault(format!("adversary_dir = {}: {e}", p.adversary_dir)))?;
            if adv.meta().kind.as_str() != p.kind {
                return Err(fault(format!(
                    "kind = {}: {} holds a {} adversary",
                    p.kind,
                    p.adversary_dir,
                    adv.meta().kind.as_str()
                )));
            }
            AttackStage::learned(adv, env, own, p.seed)
        }
        _ => {
            let spec = p.spec(env.spec()).map_err(fault)?;
            if spec.kind == AttackKind::Bias && spec.target == own {
                if p.policy.is_empty() {
                    return Err(fault(
                        "kind = bias: parameter policy (the victim's policy.json, for the probe \
                         rollouts) is required"
                            .into(),
                    ));
                }
                let policy = FrozenPolicy::load(&p.policy)
                    .map_err(|e| fault(format!("policy = {}: {e}", p.policy)))?;
                AttackStage::bias(&spec, env, policy, own, p.seed).map_err(fault)?
            } else {
                AttackStage::new(&spec, env.spec(), own, p.seed).map_err(fault)?
            }
        }
    };
    log::info!(
        "{} stage: {} (epsilon {}, corr_len {}, seed {}){}",
        own.as_str(),
        stage.label.kind,
        stage.label.epsilon,
        stage.label.corr_len,
        p.seed,
        if stage.active() {
            ""
        } else {
            ", passing through"
        }
    );
    Ok(stage)
}

/// The body both attack nodes share: take the raw signal `M`, hand it to the stage, publish
/// the attacked signal and the perturbation; when the stage needs them
/// ([`AttackStage::needs_applied_commands`]), also follow `/radar/cmd/attacked` through
/// `on_applied`.
pub fn run_stage<M: RosMessage + 'static>(
    node: &mut Node,
    target: Target,
    raw: Topic<M>,
    attacked: Topic<M>,
    perturbation: Topic<Perturbation>,
    mut on_message: impl FnMut(&mut AttackStage, &M) -> Option<(M, Perturbation)>,
    mut on_applied: impl FnMut(&mut AttackStage, &Command) -> Option<(M, Perturbation)>,
) -> Result<(), RuntimeError> {
    let p: Params = node.params()?;
    let mut stage = stage_from_params(&p, target)?;
    let raw = node.subscription(raw)?;
    let applied = if stage.needs_applied_commands() {
        Some(node.subscription(topics::CMD_ATTACKED)?)
    } else {
        None
    };
    let out = node.publisher(attacked)?;
    let pert = node.publisher(perturbation)?;
    if !out.wait_for_subscriptions(1, Duration::from_secs_f64(p.startup_timeout_s)) {
        return Err(RuntimeError::fault(
            EXIT_STARTUP,
            format!(
                "no subscriber on {} after {} s",
                out.topic(),
                p.startup_timeout_s
            ),
        ));
    }
    while node.wait(Duration::from_millis(500))? != WaitOutcome::Shutdown {
        loop {
            let mut any = false;
            if let Some(c) = applied.as_ref().and_then(|s| s.take()) {
                any = true;
                if let Some((a, x)) = on_applied(&mut stage, &c) {
                    pert.publish(&x)?;
                    out.publish(&a)?;
                }
            }
            if let Some(m) = raw.take() {
                any = true;
                if let Some((a, x)) = on_message(&mut stage, &m) {
                    pert.publish(&x)?;
                    out.publish(&a)?;
                }
            }
            if !any {
                break;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use radar_envs::EnvKind;

    fn env() -> AnyEnv {
        AnyEnv::with_defaults(EnvKind::VoltageControl)
    }

    fn obs_at(env: &AnyEnv, step: u32, v: f64) -> Observation {
        Observation {
            episode: 0,
            step,
            values: vec![v; env.spec().obs_dim],
            ..Observation::default()
        }
    }

    #[test]
    fn sensor_random_stays_in_bound_and_is_idempotent() {
        let env = env();
        let spec = AttackSpec::defaults_for(EnvKind::VoltageControl, AttackKind::Random);
        let mut s = AttackStage::new(&spec, env.spec(), Target::Sensor, 1).expect("valid");
        let obs = obs_at(&env, 0, 1.0);
        let (a, p) = s.on_observation(&obs).expect("first");
        assert!(a.attacked);
        assert_eq!(p.kind, "random");
        assert_eq!(p.values.len(), env.spec().sensor_dim());
        assert!(p.values.iter().all(|x| x.abs() <= spec.epsilon + 1e-12));
        for (j, &i) in env.spec().sensor_indices.iter().enumerate() {
            let expect =
                (1.0 + p.values[j]).clamp(env.spec().sensor_low[j], env.spec().sensor_high[j]);
            assert_eq!(a.values[i], expect);
        }
        // A re-sent step gets the same answer and does not advance the random stream.
        assert_eq!(s.on_observation(&obs), Some((a.clone(), p.clone())));
        let next = s.on_observation(&obs_at(&env, 1, 1.0)).expect("next");
        let mut fresh = AttackStage::new(&spec, env.spec(), Target::Sensor, 1).expect("valid");
        fresh.on_observation(&obs).expect("first");
        assert_eq!(fresh.on_observation(&obs_at(&env, 1, 1.0)), Some(next));
        assert_ne!(p.values, fresh.last_obs.expect("answered").1.values);
        // An older step is dropped.
        assert_eq!(s.on_observation(&obs), None);
    }

    #[test]
    fn actuator_repeats_do_not_advance_the_stream() {
        let env = env();
        let mut spec = AttackSpec::defaults_for(EnvKind::VoltageControl, AttackKind::Ou);
        spec.target = Target::Actuator;
        let cmd = |step| Command {
            step,
            values: vec![0.5; env.spec().act_dim],
            ..Command::default()
        };
        let mut s = AttackStage::new(&spec, env.spec(), Target::Actuator, 2).expect("valid");
        let mut with_repeats = Vec::new();
        for k in 0..5 {
            let first = s.on_command(&cmd(k)).expect("new");
            assert_eq!(
                s.on_command(&cmd(k)),
                Some(first.clone()),
                "step {k} re-sent"
            );
            with_repeats.push(first);
        }
        let mut r = AttackStage::new(&spec, env.spec(), Target::Actuator, 2).expect("valid");
        let plain: Vec<_> = (0..5)
            .map(|k| r.on_command(&cmd(k)).expect("new"))
            .collect();
        assert_eq!(with_repeats, plain);
    }

    #[test]
    fn off_target_passes_through() {
        let env = env();
        let spec = AttackSpec::defaults_for(EnvKind::VoltageControl, AttackKind::Ou);
        let mut s = AttackStage::new(&spec, env.spec(), Target::Actuator, 1).expect("valid");
        let cmd = Command {
            values: vec![1.0; env.spec().act_dim],
            ..Command::default()
        };
        let (c, p) = s.on_command(&cmd).expect("first");
        assert_eq!(c, cmd);
        assert_eq!(p.kind, "none");
        assert!(p.values.iter().all(|&x| x == 0.0));
    }

    #[test]
    fn bias_probes_its_plant_copy_like_the_in_process_loop() {
        let env = AnyEnv::with_defaults(EnvKind::LaneKeeping);
        let dir = std::env::temp_dir().join(format!("radar-bias-stage-{}", std::process::id()));
        let json = radar_policy_runtime::save_linear_test_policy(
            &dir,
            env.spec().kind.as_str(),
            env.spec().obs_dim,
            (&env.spec().action_low, &env.spec().action_high),
            3,
        )
        .expect("policy");
        let policy = FrozenPolicy::load(&json).expect("load");
        let spec = AttackSpec::defaults_for(EnvKind::LaneKeeping, AttackKind::Bias);
        let e = AttackStage::new(&spec, env.spec(), Target::Actuator, 1).unwrap_err();
        assert!(e.contains("policy"), "{e}");
        let seed = 8;
        let mut s = AttackStage::bias(&spec, env.clone(), policy, Target::Actuator, seed)
            .expect("bias stage");
        // In process: the same episode stream, the same probe.
        let reference = FrozenPolicy::load(&json).expect("load");
        let mut act = |o: &[f64], a: &mut [f64]| {
            if reference.act(o, a).is_err() {
                a.fill(0.0);
            }
        };
        let mut attack = Attack::new(&spec, env.spec(), seed).expect("attack");
        let mut rng = EnvRng::seed_from_u64(seed);
        let mut copy = env.clone();
        for episode in 0..2 {
            copy.reset(&mut rng);
            let mut probe = radar_attacks::rollout_probe(&copy, &mut act, spec.target, 20);
            attack.reset(Some(&mut probe)).expect("probe");
            let mut want = [0.0];
            attack.perturb(
                &Context {
                    t: 0,
                    state: copy.state(),
                    nominal: &[0.0],
                },
                &mut want,
            );
            let cmd = Command {
                episode,
                values: vec![0.0],
                ..Command::default()
            };
            let (c, p) = s.on_command(&cmd).expect("answered");
            assert_eq!(p.kind, "bias");
            assert_eq!(p.values, want.to_vec(), "episode {episode}");
            assert_eq!(p.values[0].abs(), spec.epsilon);
            assert_eq!(c.values[0], want[0]);
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn learned_sensor_stage_follows_the_plant_and_is_idempotent() {
        use radar_adversary_runtime::{LearnedKind, write_random};
        let env = AnyEnv::with_defaults(EnvKind::LaneKeeping);
        let spec = env.spec().clone();
        let dir = std::env::temp_dir().join(format!("radar-lstm-stage-{}", std::process::id()));
        write_random(&dir, &spec, LearnedKind::Lstm, Target::Sensor, 16, 2, 2, 4).expect("write");
        let adv = LearnedAdversary::load(&dir, &spec).expect("load");
        let seed = 6;
        let mut s = AttackStage::learned(adv.clone(), env.clone(), Target::Sensor, seed);
        assert!(s.needs_applied_commands());
        // The reference: the in-process loop's order on its own plant.
        let mut st = AdversaryState::new(&adv, false, radar_adversary_runtime::state_seed(seed));
        let mut plant = env.clone();
        plant.reset(&mut EnvRng::seed_from_u64(seed));
        let mut o = vec![0.0; spec.obs_dim];
        for step in 0..6u32 {
            plant.observe(None, &mut o);
            let want = st
                .perturbation(&adv, plant.state(), &adv.nominal(&o, &[]))
                .expect("xi");
            let obs = Observation {
                step,
                values: o.clone(),
                ..Observation::default()
            };
            let got = if step == 0 {
                s.on_observation(&obs).expect("first step answers at once")
            } else {
                // Held until the previous command reached the stage's plant copy.
                assert_eq!(s.on_observation(&obs), None, "step {step} waits");
                let prev = Command {
                    step: step - 1,
                    values: vec![0.01 * f64::from(step - 1)],
                    ..Command::default()
                };
                let got = s.on_applied_command(&prev).expect("released");
                assert_eq!(s.on_applied_command(&prev), None, "a repeat steps nothing");
                got
            };
            assert_eq!(got.1.values, want, "step {step}");
            assert_eq!(got.1.kind, "lstm");
            assert_eq!(
                s.on_observation(&obs),
                Some(got.clone()),
                "re-sent step {step}"
            );
            let a = [0.01 * f64::from(step)];
            st.record_action(&adv, &a);
            plant.step(&a, None).expect("finite");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn learned_kinds_need_their_files() {
        let mut p = Params {
            kind: "lstm".into(),
            ..Params::default()
        };
        let e = stage_from_params(&p, Target::Actuator)
            .unwrap_err()
            .to_string();
        assert!(e.contains("adversary_dir"), "{e}");
        p.adversary_dir = "/nonexistent/adv".into();
        let e = stage_from_params(&p, Target::Actuator)
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/adv/adversary.json"), "{e}");
        p.kind = "bias".into();
        let e = stage_from_params(&p, Target::Actuator)
            .unwrap_err()
            .to_string();
        assert!(e.contains("parameter policy"), "{e}");
    }
}
