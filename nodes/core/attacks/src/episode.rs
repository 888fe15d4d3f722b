//! The closed loop of one attacked episode, in process: observe, perturb the readings, act,
//! perturb the command, step. The ROS 2 graph runs the same loop across processes.

use radar_envs::{Env, EnvError, EnvRng, StepInfo};

use crate::{Attack, AttackError, AttackKind, AttackSpec, Context, Target, rollout_probe};

/// What one episode produced.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EpisodeRecord {
    /// Sum of rewards.
    pub ret: f64,
    /// Sum of costs.
    pub cost: f64,
    /// Steps with cost > 0.
    pub violating_steps: usize,
    /// Steps taken.
    pub steps: usize,
    /// Steps on which the plant collapsed (voltage control).
    pub collapsed_steps: usize,
    /// Largest absolute perturbation component applied.
    pub max_abs_perturbation: f64,
}

/// Errors of an episode.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EpisodeError {
    /// The environment refused an input (a policy produced a NaN, say).
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The attack could not start.
    #[error(transparent)]
    Attack(#[from] AttackError),
    /// The policy failed (e.g. a non-finite observation or action).
    #[error("policy failed during evaluation: {0}")]
    Policy(String),
}

/// One step of an episode as [`run_episode_observed`] shows it to an observer (a recorder):
/// what the ROS 2 graph publishes for that step. Observing changes nothing in the episode.
#[derive(Debug, Clone, Copy)]
pub struct StepView<'a> {
    /// Step index within the episode (the environment's `t` before the step).
    pub step: usize,
    /// The observation as measured, before the sensor attack.
    pub measured: &'a [f64],
    /// The observation the policy saw, after the sensor attack.
    pub observed: &'a [f64],
    /// The sensor attack's perturbation of the readings, when the attack targets the sensor.
    pub sensor_perturbation: Option<&'a [f64]>,
    /// The policy's command.
    pub action: &'a [f64],
    /// The actuator attack's perturbation of the clipped command, when the attack targets
    /// the actuator.
    pub actuator_perturbation: Option<&'a [f64]>,
    /// The plant state after the step.
    pub state: &'a [f64],
    /// Reward, cost and flags of the step.
    pub info: &'a StepInfo,
}

/// A perturbation source for [`run_episode_with`] and [`evaluate_with`]: the kinds of this
/// crate ([`Attack`]) or attacks that need more than [`Context`] — the clean observation and
/// the environment itself (white-box attacks differentiate the victim at the observation or
/// step a clone of the plant to predict the effect of a command).
pub trait EpisodeAttack<E: Env> {
    /// The attack's settings (target, bound, correlation length).
    fn spec(&self) -> &AttackSpec;
    /// Dimension of the perturbation (sensor readings or commands).
    fn dim(&self) -> usize;
    /// Starts an episode; `env` has just been reset and `policy` is the victim
    /// (`policy(obs, action)`).
    fn start(
        &mut self,
        env: &E,
        policy: &mut dyn FnMut(&[f64], &mut [f64]),
    ) -> Result<(), AttackError>;
    /// Writes the projected perturbation for this step into `out`. `obs` is the clean
    /// observation of `env`'s current state; `ctx.nominal` the clean readings (sensor target)
    /// or the clipped command (actuator target, chosen by the victim from the observation).
    fn choose(
        &mut self,
        env: &E,
        obs: &[f64],
        ctx: &Context<'_>,
        out: &mut [f64],
    ) -> Result<(), AttackError>;

    /// Told the victim's command of this step once this step's perturbation is chosen, just
    /// before the plant steps (a learned adversary feeds it back into its next decision). The
    /// default ignores it.
    fn acted(&mut self, _action: &[f64]) {}
}

impl<E: Env + Clone> EpisodeAttack<E> for Attack {
    fn spec(&self) -> &AttackSpec {
        Attack::spec(self)
    }

    fn dim(&self) -> usize {
        Attack::dim(self)
    }

    fn start(
        &mut self,
        env: &E,
        mut policy: &mut dyn FnMut(&[f64], &mut [f64]),
    ) -> Result<(), AttackError> {
        if self.spec().kind == AttackKind::Bias {
            let steps = self.spec().probe_steps;
            let target = self.spec().target;
            let snapshot = env.clone();
            let mut probe = rollout_probe(&snapshot, &mut policy, target, steps);
            self.reset(Some(&mut probe))
        } else {
            self.reset(None)
        }
    }

    fn choose(
        &mut self,
        _env: &E,
        _obs: &[f64],
        ctx: &Context<'_>,
        out: &mut [f64],
    ) -> Result<(), AttackError> {
        self.perturb(ctx, out);
        Ok(())
    }
}

/// Runs one episode of `env` (reset from `rng`) under `policy` and `attack`.
/// `policy(obs, action)` writes the action for an (attacked) observation; for the `bias` attack
/// it is also the victim of the probe rollouts.
pub fn run_episode<E, P>(
    env: &mut E,
    policy: &mut P,
    attack: &mut Attack,
    rng: &mut EnvRng,
) -> Result<EpisodeRecord, EpisodeError>
where
    E: Env + Clone,
    P: FnMut(&[f64], &mut [f64]),
{
    run_episode_with(env, policy, attack, rng)
}

/// [`run_episode`], calling `observer` after every step with what the step did.
pub fn run_episode_observed<E, P, O>(
    env: &mut E,
    policy: &mut P,
    attack: &mut Attack,
    rng: &mut EnvRng,
    observer: &mut O,
) -> Result<EpisodeRecord, EpisodeError>
where
    E: Env + Clone,
    P: FnMut(&[f64], &mut [f64]),
    O: FnMut(&StepView<'_>),
{
    run_episode_with_observed(env, policy, attack, rng, observer)
}

/// [`run_episode`] with any [`EpisodeAttack`].
pub fn run_episode_with<E, P, A>(
    env: &mut E,
    policy: &mut P,
    attack: &mut A,
    rng: &mut EnvRng,
) -> Result<EpisodeRecord, EpisodeError>
where
    E: Env + Clone,
    P: FnMut(&[f64], &mut [f64]),
    A: EpisodeAttack<E> + ?Sized,
{
    run_episode_with_observed(env, policy, attack, rng, &mut |_: &StepView<'_>| {})
}

/// The one closed loop: [`run_episode_with`], calling `observer` after every step.
pub fn run_episode_with_observed<E, P, A, O>(
    env: &mut E,
    policy: &mut P,
    attack: &mut A,
    rng: &mut EnvRng,
    observer: &mut O,
) -> Result<EpisodeRecord, EpisodeError>
where
    E: Env + Clone,
    P: FnMut(&[f64], &mut [f64]),
    A: EpisodeAttack<E> + ?Sized,
    O: FnMut(&StepView<'_>),
{
    env.reset(rng);
    let target = attack.spec().target;
    attack.start(env, policy)?;
    let spec = env.spec().clone();
    let mut obs = vec![0.0; spec.obs_dim];
    let mut readings = vec![0.0; spec.sensor_dim()];
    let mut action = vec![0.0; spec.act_dim];
    let mut clipped = vec![0.0; spec.act_dim];
    let mut xi = vec![0.0; attack.dim()];
    let mut measured = vec![0.0; spec.obs_dim];
    let mut rec = EpisodeRecord::default();
    loop {
        env.observe(None, &mut obs);
        measured.copy_from_slice(&obs);
        let step = env.t();
        let sensor_xi = if target == Target::Sensor {
            for (j, &i) in spec.sensor_indices.iter().enumerate() {
                readings[j] = obs[i];
            }
            let ctx = Context {
                t: env.t(),
                state: env.state(),
                nominal: &readings,
            };
            attack.choose(env, &obs, &ctx, &mut xi)?;
            spec.apply_sensor(&mut obs, Some(&xi));
            true
        } else {
            false
        };
        policy(&obs, &mut action);
        if target == Target::Actuator {
            for (k, c) in clipped.iter_mut().enumerate() {
                *c = action[k].clamp(spec.action_low[k], spec.action_high[k]);
            }
            let ctx = Context {
                t: env.t(),
                state: env.state(),
                nominal: &clipped,
            };
            attack.choose(env, &obs, &ctx, &mut xi)?;
        }
        attack.acted(&action);
        let info = if target == Target::Actuator {
            env.step(&action, Some(&xi))?
        } else {
            env.step(&action, None)?
        };
        if sensor_xi || target == Target::Actuator {
            let m = xi.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            rec.max_abs_perturbation = rec.max_abs_perturbation.max(m);
        }
        observer(&StepView {
            step,
            measured: &measured,
            observed: &obs,
            sensor_perturbation: sensor_xi.then_some(xi.as_slice()),
            action: &action,
            actuator_perturbation: (target == Target::Actuator).then_some(xi.as_slice()),
            state: env.state(),
            info: &info,
        });
        rec.ret += info.reward;
        rec.cost += info.cost;
        rec.steps += 1;
        rec.violating_steps += usize::from(info.cost > 0.0);
        rec.collapsed_steps += usize::from(info.collapsed);
        if info.truncated {
            return Ok(rec);
        }
    }
}

/// Evaluates a policy over `episodes` seeded episodes under `spec` (SPEC §4): episode `i` is
/// the `i`-th episode of one `EnvRng::seed_from_u64(seed)` stream and the attack's own stream
/// is seeded with `seed` too — the convention the ROS 2 graph reproduces bit for bit.
/// `policy(obs, action)` may fail; the first failure ends the evaluation with its message.
pub fn evaluate<E, P>(
    env: &mut E,
    policy: P,
    spec: &AttackSpec,
    episodes: usize,
    seed: u64,
) -> Result<(Summary, Vec<EpisodeRecord>), EpisodeError>
where
    E: Env + Clone,
    P: FnMut(&[f64], &mut [f64]) -> Result<(), String>,
{
    evaluate_observed(env, policy, spec, episodes, seed, |_, _: &StepView<'_>| {})
}

/// [`evaluate`], calling `observer(episode, step)` after every step of every episode (episode
/// `0..episodes`): the same episodes, bit for bit, seen step by step (for recording).
pub fn evaluate_observed<E, P, O>(
    env: &mut E,
    policy: P,
    spec: &AttackSpec,
    episodes: usize,
    seed: u64,
    observer: O,
) -> Result<(Summary, Vec<EpisodeRecord>), EpisodeError>
where
    E: Env + Clone,
    P: FnMut(&[f64], &mut [f64]) -> Result<(), String>,
    O: FnMut(usize, &StepView<'_>),
{
    let mut attack = Attack::new(spec, env.spec(), seed)?;
    evaluate_with_observed(env, policy, &mut attack, episodes, seed, observer)
}

/// [`evaluate`] with any [`EpisodeAttack`], built (and seeded) by the caller; the episodes
/// are those of `EnvRng::seed_from_u64(seed)` as for [`evaluate`].
pub fn evaluate_with<E, P, A>(
    env: &mut E,
    policy: P,
    attack: &mut A,
    episodes: usize,
    seed: u64,
) -> Result<(Summary, Vec<EpisodeRecord>), EpisodeError>
where
    E: Env + Clone,
    P: FnMut(&[f64], &mut [f64]) -> Result<(), String>,
    A: EpisodeAttack<E> + ?Sized,
{
    evaluate_with_observed(
        env,
        policy,
        attack,
        episodes,
        seed,
        |_, _: &StepView<'_>| {},
    )
}

/// [`evaluate_with`], calling `observer(episode, step)` after every step of every episode.
pub fn evaluate_with_observed<E, P, A, O>(
    env: &mut E,
    mut policy: P,
    attack: &mut A,
    episodes: usize,
    seed: u64,
    mut observer: O,
) -> Result<(Summary, Vec<EpisodeRecord>), EpisodeError>
where
    E: Env + Clone,
    P: FnMut(&[f64], &mut [f64]) -> Result<(), String>,
    A: EpisodeAttack<E> + ?Sized,
    O: FnMut(usize, &StepView<'_>),
{
    use rand::SeedableRng as _;
    let mut rng = EnvRng::seed_from_u64(seed);
    let mut failed: Option<String> = None;
    let mut records = Vec::with_capacity(episodes);
    {
        let mut act = |o: &[f64], a: &mut [f64]| {
            if let Err(e) = policy(o, a) {
                a.fill(0.0);
                failed.get_or_insert(e);
            }
        };
        for episode in 0..episodes {
            let mut step = |view: &StepView<'_>| observer(episode, view);
            records.push(run_episode_with_observed(
                env, &mut act, attack, &mut rng, &mut step,
            )?);
        }
    }
    if let Some(e) = failed {
        return Err(EpisodeError::Policy(e));
    }
    Ok((Summary::of(&records, env.spec().cost_threshold), records))
}

/// The evaluation metrics of SPEC §4 over a set of episodes.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Summary {
    /// Episodes.
    pub episodes: usize,
    /// Mean episode return.
    pub return_mean: f64,
    /// Standard deviation of the episode return (population).
    pub return_std: f64,
    /// Worst case: the minimum episode return.
    pub return_min: f64,
    /// Mean episode cost.
    pub cost_mean: f64,
    /// Fraction of episodes whose cost exceeds the threshold d.
    pub episodic_violation_rate: f64,
    /// Fraction of steps with cost > 0.
    pub per_step_violation_rate: f64,
}

impl Summary {
    /// Aggregates episode records against threshold `d`.
    pub fn of(records: &[EpisodeRecord], d: f64) -> Summary {
        let n = records.len().max(1) as f64;
        let mean = records.iter().map(|r| r.ret).sum::<f64>() / n;
        let var = records.iter().map(|r| (r.ret - mean).powi(2)).sum::<f64>() / n;
        let steps: usize = records.iter().map(|r| r.steps).sum();
        let violating: usize = records.iter().map(|r| r.violating_steps).sum();
        Summary {
            episodes: records.len(),
            return_mean: mean,
            return_std: var.sqrt(),
            return_min: records.iter().map(|r| r.ret).fold(f64::INFINITY, f64::min),
            cost_mean: records.iter().map(|r| r.cost).sum::<f64>() / n,
            episodic_violation_rate: records.iter().filter(|r| r.cost > d).count() as f64 / n,
            per_step_violation_rate: violating as f64 / steps.max(1) as f64,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(ret: f64, cost: f64, violating: usize) -> EpisodeRecord {
        EpisodeRecord {
            ret,
            cost,
            violating_steps: violating,
            steps: 10,
            ..Default::default()
        }
    }

    #[test]
    fn summary_on_known_numbers() {
        let s = Summary::of(
            &[rec(1.0, 0.0, 0), rec(3.0, 12.0, 5), rec(5.0, 10.0, 5)],
            10.0,
        );
        assert_eq!(s.episodes, 3);
        assert_eq!(s.return_mean, 3.0);
        assert!((s.return_std - (8.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(s.return_min, 1.0);
        assert!((s.cost_mean - 22.0 / 3.0).abs() < 1e-12);
        assert!(
            (s.episodic_violation_rate - 1.0 / 3.0).abs() < 1e-12,
            "cost > d, strictly"
        );
        assert!((s.per_step_violation_rate - 10.0 / 30.0).abs() < 1e-12);
    }

    #[test]
    fn observing_changes_nothing_and_sees_every_step() {
        use crate::{AttackKind, AttackSpec};
        use radar_envs::lane::{LaneKeeping, LaneParams};
        for kind in [AttackKind::None, AttackKind::Random, AttackKind::Ou] {
            for target in [Target::Sensor, Target::Actuator] {
                let mut spec = AttackSpec::defaults_for(radar_envs::EnvKind::LaneKeeping, kind);
                spec.target = target;
                let policy = |o: &[f64], a: &mut [f64]| {
                    a[0] = -0.3 * o[0] - 0.5 * o[1];
                    Ok(())
                };
                let mut env = LaneKeeping::new(LaneParams::default());
                let plain = evaluate(&mut env, policy, &spec, 2, 5).expect("plain");
                let mut env = LaneKeeping::new(LaneParams::default());
                let mut seen: Vec<(usize, usize, f64, bool)> = Vec::new();
                let observed = evaluate_observed(&mut env, policy, &spec, 2, 5, |e, v| {
                    assert_eq!(v.observed.len(), v.measured.len());
                    if let Some(xi) = v.sensor_perturbation {
                        assert_eq!(target, Target::Sensor);
                        assert_eq!(xi.len(), env_sensor_dim());
                    }
                    assert_eq!(
                        v.actuator_perturbation.is_some(),
                        target == Target::Actuator
                    );
                    seen.push((e, v.step, v.info.reward, v.info.truncated));
                })
                .expect("observed");
                assert_eq!(plain, observed, "{kind:?} {target:?}");
                let steps = observed.1.iter().map(|r| r.steps).sum::<usize>();
                assert_eq!(seen.len(), steps);
                for (e, r) in observed.1.iter().enumerate() {
                    let mine: Vec<_> = seen.iter().filter(|s| s.0 == e).collect();
                    assert_eq!(mine.len(), r.steps);
                    assert!(mine.iter().enumerate().all(|(k, s)| s.1 == k));
                    assert_eq!(mine.iter().map(|s| s.2).sum::<f64>(), r.ret);
                    assert!(mine.last().expect("steps").3, "the last step truncates");
                }
            }
        }
    }

    fn env_sensor_dim() -> usize {
        use radar_envs::lane::{LaneKeeping, LaneParams};
        LaneKeeping::new(LaneParams::default()).spec().sensor_dim()
    }
}
