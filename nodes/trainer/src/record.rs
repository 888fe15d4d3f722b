//! The training bag: the episodes a run records, played through the graph's own stages (sim,
//! sensor attack, policy, actuator attack, safety monitor), so the bag holds exactly what the
//! live graph publishes for the same policy and seed, `/radar/safety/status` included, plus
//! `radar_msgs/TrainingStats` after every update.
//!
//! One timeline, sim time like the graph's sim node: the recorded episodes follow each other
//! (step `k` of the `n`-th recorded step is at `n · dt`), and each TrainingStats is logged at the
//! sim time reached when it was computed (its header stamp is the wall-clock time).

use std::path::Path;

use anyhow::{Context as _, anyhow};
use radar_attack_stage::AttackStage;
use radar_attacks::episode::{EpisodeRecord, Summary};
use radar_attacks::{AttackKind, AttackSpec, Target};
use radar_bags::{BagWriter, TopicSpec, WriterOptions};
use radar_envs::{Env as _, EnvParams};
use radar_learn::Trainer;
use radar_msgs::rosgraph_msgs::Clock;
use radar_msgs::{RosMessage, TrainingStats, topics as t};
use radar_policy_runtime::FrozenPolicy;
use radar_stages::{Monitor, PolicyStage, Sim};

use crate::COMMIT;

/// Records a run's episodes and statistics into one bag.
#[derive(Debug)]
pub struct EpisodeRecorder {
    bag: BagWriter,
    env_params: EnvParams,
    seed: u64,
    /// Steps recorded so far (the sim clock, in steps of dt).
    steps: u64,
    /// Episodes recorded so far (each gets the next episode number).
    episodes: u32,
    /// The benchmark's time step, s.
    dt: f64,
}

impl EpisodeRecorder {
    /// A new bag in `dir` (size-limited chunks only, so the same run gives the same bytes).
    pub fn create(dir: &Path, env_params: &EnvParams, seed: u64) -> anyhow::Result<Self> {
        let mut bag = BagWriter::create(dir, WriterOptions::default())?;
        // In the order a step writes them.
        for spec in [
            TopicSpec::from_topic(&t::TRAINING_STATS),
            TopicSpec::from_topic(&t::SENSOR_RAW),
            TopicSpec::from_topic(&t::ATTACK_SENSOR),
            TopicSpec::from_topic(&t::SENSOR_ATTACKED),
            TopicSpec::from_topic(&t::CMD_RAW),
            TopicSpec::from_topic(&t::ATTACK_ACTUATOR),
            TopicSpec::from_topic(&t::CMD_ATTACKED),
            TopicSpec::from_topic(&t::STATE),
            TopicSpec::from_topic(&t::SAFETY_STATUS),
            TopicSpec::from_topic(&t::CLOCK),
            TopicSpec::from_topic(&t::EPISODE),
        ] {
            bag.add_topic(spec)?;
        }
        Ok(Self {
            bag,
            env_params: env_params.clone(),
            seed,
            steps: 0,
            episodes: 0,
            dt: env_params.make(false).spec().dt,
        })
    }

    /// The current sim time in ns.
    fn sim_ns(&self) -> u64 {
        (self.steps as f64 * self.dt * 1e9).round() as u64
    }

    /// Training statistics of one update, at the current sim time.
    pub fn stats(&mut self, msg: &TrainingStats) -> anyhow::Result<()> {
        let at = self.sim_ns();
        self.bag
            .write(t::TRAINING_STATS.name(), msg, at, at)
            .context("recording training statistics")?;
        Ok(())
    }

    /// One nominal episode of the trainer's current policy (its frozen snapshot), seeded by
    /// the training seed and `iteration`; training itself is untouched.
    pub fn training_episode(&mut self, trainer: &Trainer, iteration: u64) -> anyhow::Result<()> {
        let seed = self
            .seed
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(iteration);
        self.episodes_of(trainer, 1, false, seed)
            .with_context(|| format!("recording a training episode after update {iteration}"))?;
        Ok(())
    }

    /// The final evaluation: exactly `Trainer::evaluate`'s episodes (evaluation seeds and
    /// environment), recorded; returns their summary.
    pub fn evaluation(&mut self, trainer: &Trainer, episodes: usize) -> anyhow::Result<Summary> {
        let seed = self.seed + radar_learn::train::EVAL_SEED_OFFSET;
        self.episodes_of(trainer, episodes, true, seed)
            .context("recording the final evaluation")
    }

    fn write<M: RosMessage>(&mut self, topic: &str, msg: &M, at_ns: u64) -> anyhow::Result<()> {
        self.bag.write(topic, msg, at_ns, at_ns)?;
        Ok(())
    }

    /// `episodes` episodes of the current policy through the stages, seeded with `seed` as
    /// the graph's nodes are (`radar launch` with no attack); returns their summary.
    fn episodes_of(
        &mut self,
        trainer: &Trainer,
        episodes: usize,
        eval: bool,
        seed: u64,
    ) -> anyhow::Result<Summary> {
        let (meta, tensors) = trainer.frozen(COMMIT, serde_json::Value::Null)?;
        let policy = FrozenPolicy::from_parts(meta, &tensors)?;
        let env = self.env_params.make(eval);
        let spec = env.spec().clone();
        let none = AttackSpec::defaults_for(self.env_params.kind(), AttackKind::None);
        let stage = |own| AttackStage::new(&none, &spec, own, seed).map_err(|e| anyhow!(e));
        let mut sensor = stage(Target::Sensor)?;
        let mut actuator = stage(Target::Actuator)?;
        let mut policy = PolicyStage::new(policy, Vec::new(), spec.action_names.clone())
            .map_err(|e| anyhow!(e))?
            .with_seed(seed);
        let mut monitor = Monitor::new(spec.cost_threshold, none.kind.as_str(), seed, "/radar/sim");
        let mut sim = Sim::new(env, seed, episodes as u32).continuing(self.episodes, self.steps);
        let mut records = Vec::with_capacity(episodes);
        let mut obs = sim.start();
        loop {
            let (e, k) = (obs.episode, obs.step);
            let at = |stamp: &radar_msgs::builtin_interfaces::Time| stamp.as_nanos() as u64;
            let before = at(&obs.header.stamp);
            let (attacked, sensor_xi) = sensor.on_observation(&obs).with_context(|| {
                format!("episode {e} step {k}: the sensor stage did not answer")
            })?;
            let cmd = policy.on_observation(&attacked);
            let (applied, actuator_xi) = actuator.on_command(&cmd).with_context(|| {
                format!("episode {e} step {k}: the actuator stage did not answer")
            })?;
            let out = sim
                .on_command(&applied)
                .map_err(|err| anyhow!(err))?
                .with_context(|| format!("episode {e} step {k}: the sim did not step"))?;
            let (status, summary) = monitor.on_state(&out.state);
            let after = at(&out.clock);
            self.write(t::SENSOR_RAW.name(), &obs, before)?;
            self.write(t::ATTACK_SENSOR.name(), &sensor_xi, before)?;
            self.write(t::SENSOR_ATTACKED.name(), &attacked, before)?;
            self.write(t::CMD_RAW.name(), &cmd, before)?;
            self.write(t::ATTACK_ACTUATOR.name(), &actuator_xi, before)?;
            self.write(t::CMD_ATTACKED.name(), &applied, before)?;
            self.write(t::STATE.name(), &out.state, after)?;
            self.write(t::SAFETY_STATUS.name(), &status, after)?;
            self.write(t::CLOCK.name(), &Clock { clock: out.clock }, after)?;
            if let Some(s) = summary {
                self.write(t::EPISODE.name(), &s, after)?;
                records.push(EpisodeRecord {
                    ret: s.return_value,
                    cost: s.cost,
                    violating_steps: s.violating_steps as usize,
                    steps: s.steps as usize,
                    collapsed_steps: s.collapsed_steps as usize,
                    max_abs_perturbation: 0.0,
                });
            }
            self.steps = sim.total_steps();
            match out.next {
                Some(next) => obs = next,
                None => break,
            }
        }
        self.episodes += episodes as u32;
        Ok(Summary::of(&records, spec.cost_threshold))
    }

    /// Finishes the bag; returns the number of messages recorded.
    pub fn finish(self) -> anyhow::Result<u64> {
        let meta = self.bag.finish().context("finishing the training bag")?;
        Ok(meta.message_count)
    }
}
