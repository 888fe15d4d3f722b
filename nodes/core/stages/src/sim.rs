//! The sim stage: the plant and its episode bookkeeping (what the `sim` node publishes).
//!
//! Seeding convention (shared with in-process evaluation, `radar_attacks::episode`): one
//! environment stream `EnvRng::seed_from_u64(seed)` for all episodes, in order.

use radar_envs::{AnyEnv, Env, EnvRng, EnvSpec};
use radar_msgs::builtin_interfaces::Time;
use radar_msgs::std_msgs::Header;
use radar_msgs::{Command, Observation, PlantState};
use rand::SeedableRng;

/// What one step produced.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOutput {
    /// The state after the step (published on `/radar/state`).
    pub state: PlantState,
    /// The next observation, `None` when the last episode ended.
    pub next: Option<Observation>,
    /// Simulation time after the step.
    pub clock: Time,
}

/// The plant and its episode bookkeeping; DDS-free.
#[derive(Debug)]
pub struct Sim {
    env: AnyEnv,
    rng: EnvRng,
    /// The first episode's number and how many follow it.
    first_episode: u32,
    episodes: u32,
    episode: u32,
    total_steps: u64,
    obs: Vec<f64>,
    finished: bool,
}

impl Sim {
    /// A simulator of `episodes` episodes seeded with `seed`.
    pub fn new(env: AnyEnv, seed: u64, episodes: u32) -> Self {
        let obs = vec![0.0; env.spec().obs_dim];
        Sim {
            env,
            rng: EnvRng::seed_from_u64(seed),
            first_episode: 0,
            episodes,
            episode: 0,
            total_steps: 0,
            obs,
            finished: false,
        }
    }

    /// A simulator that continues a timeline: its episodes are numbered from `episode` and
    /// its clock starts after `steps` earlier steps (the trainer records episode after episode
    /// into one bag this way).
    pub fn continuing(mut self, episode: u32, steps: u64) -> Self {
        self.first_episode = episode;
        self.episode = episode;
        self.total_steps = steps;
        self
    }

    /// Steps simulated on this timeline (including the earlier ones of
    /// [`Sim::continuing`]).
    pub fn total_steps(&self) -> u64 {
        self.total_steps
    }

    /// The benchmark's spec.
    pub fn spec(&self) -> &EnvSpec {
        self.env.spec()
    }

    /// True after the last step of the last episode.
    pub fn finished(&self) -> bool {
        self.finished
    }

    /// Current (episode, step).
    pub fn position(&self) -> (u32, u32) {
        (self.episode, self.env.t() as u32)
    }

    fn time(&self) -> Time {
        Time::from_secs_f64(self.total_steps as f64 * self.env.spec().dt)
    }

    /// Resets episode 0 and returns its first observation.
    pub fn start(&mut self) -> Observation {
        self.episode = self.first_episode;
        self.env.reset(&mut self.rng);
        self.observation()
    }

    /// The current (clean) observation.
    pub fn observation(&mut self) -> Observation {
        self.env.observe(None, &mut self.obs);
        let spec = self.env.spec();
        Observation {
            header: Header::at(self.time()),
            episode: self.episode,
            step: self.env.t() as u32,
            env: spec.kind.as_str().to_owned(),
            names: spec.obs_names.clone(),
            values: self.obs.clone(),
            attacked: false,
        }
    }

    /// Lockstep: steps with `cmd` if it answers the current step (`None` otherwise: stale or
    /// duplicate commands are ignored).
    pub fn on_command(&mut self, cmd: &Command) -> Result<Option<StepOutput>, String> {
        if self.finished || (cmd.episode, cmd.step) != self.position() {
            return Ok(None);
        }
        self.step(&cmd.values).map(Some)
    }

    /// Steps with `action` (already attacked: applied as is, saturated by the plant).
    pub fn step(&mut self, action: &[f64]) -> Result<StepOutput, String> {
        let step = self.env.t() as u32;
        let info = self
            .env
            .step(action, None)
            .map_err(|e| format!("episode {} step {step}: {e}", self.episode))?;
        self.total_steps += 1;
        let spec = self.env.spec();
        let state = PlantState {
            header: Header::at(self.time()),
            episode: self.episode,
            step,
            env: spec.kind.as_str().to_owned(),
            names: spec.state_names.clone(),
            values: self.env.state().to_vec(),
            reward: info.reward,
            cost: info.cost,
            collapsed: info.collapsed,
            truncated: info.truncated,
        };
        let next = if info.truncated {
            self.episode += 1;
            if self.episode - self.first_episode >= self.episodes {
                self.finished = true;
                None
            } else {
                self.env.reset(&mut self.rng);
                Some(self.observation())
            }
        } else {
            Some(self.observation())
        };
        Ok(StepOutput {
            state,
            next,
            clock: self.time(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lockstep_ignores_mismatched_commands_and_ends() {
        let env = radar_envs::build_env("lane_keeping", "").expect("defaults");
        let horizon = env.spec().horizon;
        let mut sim = Sim::new(env, 3, 2);
        let o = sim.start();
        assert_eq!((o.episode, o.step), (0, 0));
        let mut cmd = Command {
            episode: 0,
            step: 5,
            values: vec![0.0],
            ..Command::default()
        };
        assert_eq!(sim.on_command(&cmd), Ok(None), "wrong step ignored");
        let mut states = 0;
        let mut last = None;
        while !sim.finished() {
            let (e, k) = sim.position();
            cmd.episode = e;
            cmd.step = k;
            let out = sim.on_command(&cmd).expect("finite").expect("matches");
            states += 1;
            last = Some(out.state);
        }
        assert_eq!(states, 2 * horizon);
        let last = last.expect("stepped");
        assert!(last.truncated);
        assert_eq!(last.episode, 1);
        assert_eq!(sim.on_command(&cmd), Ok(None), "finished");
    }
}
