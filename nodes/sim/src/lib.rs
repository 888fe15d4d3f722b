//! The `sim` node: owns the plant, publishes the clean observation, the true state and `/clock`,
//! and advances in lockstep (one step per attacked command of the current step) or in real time
//! (zero-order hold on the latest command).
//!
//! Lockstep start and loss: the sim starts once `obs_subscribers` readers of its observation
//! and `state_subscribers` readers of its state are matched and the attacked command has a
//! publisher (the launcher passes the counts of its graph, so a reader outside the graph —
//! an external `radar record` — does not start the loop early on its own), and it re-publishes
//! the current observation when the step's command has not come back within `resend_s` (every
//! stage answers a repeated step with the same output, without advancing its state, so a lost
//! sample costs time, not exactness).
//!
//! Seeding convention (shared with `radar_launch::eval_in_process`): one environment stream
//! `EnvRng::seed_from_u64(seed)` for all episodes, in order; the voltage-control benchmark uses
//! its evaluation days (`DaySet::Eval`), as in-process evaluation does.

use radar_envs::{Env, build_env};
use radar_params::{Validate, Violation};
pub use radar_stages::sim::{Sim, StepOutput};

/// Exit code: bad benchmark or benchmark parameters file.
pub const EXIT_CONFIG: u8 = 13;
/// Exit code: the plant refused a command (non-finite action) (fault).
pub const EXIT_PLANT: u8 = 10;
/// Exit code: no attacked command arrived within `lockstep_timeout_s`.
pub const EXIT_LOCKSTEP_TIMEOUT: u8 = 11;
/// Exit code: the downstream nodes did not appear within `startup_timeout_s`.
pub const EXIT_STARTUP: u8 = 12;

/// Parameters of the `sim` node.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Benchmark: `lane_keeping` or `voltage_control`.
    pub env: String,
    /// Benchmark parameters file (ROS 2 YAML); `""` = SPEC defaults.
    pub env_params: String,
    /// Seed of the environment stream. Default 0.
    pub seed: u64,
    /// Episodes to run. Default 1.
    pub episodes: u32,
    /// Real time instead of lockstep. Default false.
    pub realtime: bool,
    /// Real-time speed-up factor (steps at speedup / dt per second). Default 1.
    pub speedup: f64,
    /// Lockstep: seconds to wait for a command before failing (exit 11). Default 30.
    pub lockstep_timeout_s: f64,
    /// Seconds to wait for the downstream nodes to appear (exit 12). Default 30.
    pub startup_timeout_s: f64,
    /// Lockstep: readers of `/radar/sensor/raw` to wait for before the first step. Default 1.
    pub obs_subscribers: u32,
    /// Readers of `/radar/state` to wait for before the first step. Default 1.
    pub state_subscribers: u32,
    /// Lockstep: seconds without the step's command after which the current observation is
    /// published again. Default 0.5.
    pub resend_s: f64,
    /// Real time: seconds (wall clock) without an attacked command after which the plant
    /// holds the fallback command (the centre of the action range) instead of the last one,
    /// until commands come back: a dead controller never leaves its last steering applied.
    /// Default 0.5.
    pub command_timeout_s: f64,
    /// Publish the simulation time on `/clock`. Default true; false when another clock (a
    /// bag played with `--clock`, Gazebo) drives the graph's `use_sim_time` nodes.
    pub publish_clock: bool,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            env: "lane_keeping".into(),
            env_params: String::new(),
            seed: 0,
            episodes: 1,
            realtime: false,
            speedup: 1.0,
            lockstep_timeout_s: 30.0,
            startup_timeout_s: 30.0,
            obs_subscribers: 1,
            state_subscribers: 1,
            resend_s: 0.5,
            command_timeout_s: 0.5,
            publish_clock: true,
        }
    }
}

impl Validate for Params {
    fn validate(&self) -> Result<(), Violation> {
        radar_params::check_range("speedup", self.speedup, 1e-3, 1e6, "")?;
        radar_params::check_range(
            "lockstep_timeout_s",
            self.lockstep_timeout_s,
            1e-3,
            1e6,
            "(s)",
        )?;
        radar_params::check_range(
            "startup_timeout_s",
            self.startup_timeout_s,
            1e-3,
            1e6,
            "(s)",
        )?;
        radar_params::check_range("resend_s", self.resend_s, 1e-3, 1e6, "(s)")?;
        radar_params::check_range(
            "command_timeout_s",
            self.command_timeout_s,
            1e-3,
            1e6,
            "(s)",
        )?;
        for (path, n) in [
            ("obs_subscribers", self.obs_subscribers),
            ("state_subscribers", self.state_subscribers),
        ] {
            if n == 0 || n > 64 {
                return Err(Violation {
                    path: path.into(),
                    value: n.to_string(),
                    rule: "must be in [1, 64]".into(),
                });
            }
        }
        if self.episodes == 0 {
            return Err(Violation {
                path: "episodes".into(),
                value: "0".into(),
                rule: "must be >= 1".into(),
            });
        }
        Ok(())
    }
}

/// The node's body: wires [`Sim`] to DDS (lockstep or real time).
pub fn run_node(
    node: &mut radar_node_runtime::Node,
) -> Result<(), radar_node_runtime::RuntimeError> {
    use radar_msgs::rosgraph_msgs::Clock;
    use radar_msgs::topics;
    use radar_node_runtime::{RuntimeError, WaitOutcome};
    use std::time::{Duration, Instant};

    let p: Params = node.params()?;
    let env = build_env(&p.env, &p.env_params)
        .map_err(|e| RuntimeError::fault(EXIT_CONFIG, e.to_string()))?;
    let dt = env.spec().dt;
    let centre = env.spec().action_centre();
    let mut sim = Sim::new(env, p.seed, p.episodes);
    let raw = node.publisher(topics::SENSOR_RAW)?;
    let state = node.publisher(topics::STATE)?;
    let clock = if p.publish_clock {
        Some(node.publisher(topics::CLOCK)?)
    } else {
        None
    };
    let cmd = node.subscription(topics::CMD_ATTACKED)?;
    let startup = Duration::from_secs_f64(p.startup_timeout_s);
    // The monitor must see every state; lockstep also needs the whole loop connected.
    let ready = state.wait_for_subscriptions(p.state_subscribers as usize, startup)
        && (p.realtime
            || (raw.wait_for_subscriptions(p.obs_subscribers as usize, startup)
                && cmd.wait_for_publishers(1, startup)));
    if !ready {
        return Err(RuntimeError::fault(
            EXIT_STARTUP,
            format!(
                "lockstep: not {} subscribers on {} / {} on {}, or no publisher on {}, \
                 after {} s",
                p.obs_subscribers,
                raw.topic(),
                p.state_subscribers,
                state.topic(),
                cmd.topic(),
                p.startup_timeout_s
            ),
        ));
    }
    let fault = |e: String| RuntimeError::fault(EXIT_PLANT, e);
    let mut obs = sim.start();
    log::info!(
        "{} episodes of {} (seed {}, {})",
        p.episodes,
        p.env,
        p.seed,
        if p.realtime { "real time" } else { "lockstep" }
    );
    raw.publish(&obs)?;
    if p.realtime {
        let period = Duration::from_secs_f64(dt / p.speedup);
        let command_timeout = Duration::from_secs_f64(p.command_timeout_s);
        let mut held = centre.clone();
        let mut last_command = Instant::now();
        let mut on_fallback = false;
        let mut deadline = Instant::now() + period;
        while !sim.finished() {
            loop {
                let now = Instant::now();
                if now >= deadline {
                    break;
                }
                if node.wait(deadline - now)? == WaitOutcome::Shutdown {
                    return Ok(());
                }
                while let Some(c) = cmd.take() {
                    if c.values.len() == held.len() {
                        held = c.values;
                        last_command = Instant::now();
                        if on_fallback {
                            on_fallback = false;
                            log::info!("commands are back on {}", cmd.topic());
                        }
                    }
                }
            }
            if !on_fallback && last_command.elapsed() > command_timeout {
                on_fallback = true;
                held.clone_from(&centre);
                log::warn!(
                    "no command on {} for {} s: holding the fallback (the centre of the action range) until commands come back",
                    cmd.topic(),
                    p.command_timeout_s
                );
            }
            deadline += period;
            let out = sim.step(&held).map_err(fault)?;
            state.publish(&out.state)?;
            if let Some(clock) = &clock {
                clock.publish(&Clock { clock: out.clock })?;
            }
            if let Some(o) = out.next {
                obs = o;
                raw.publish(&obs)?;
            }
        }
        // As in lockstep: the last state must reach the monitor before the participant goes
        // away (without this pause a real-time run could lose its final state, and with it
        // the episode's summary).
        state.wait_for_subscriptions(1, Duration::from_millis(100));
        std::thread::sleep(Duration::from_millis(200));
        log::info!("finished {} episodes in real time", p.episodes);
        return Ok(());
    }
    let timeout = Duration::from_secs_f64(p.lockstep_timeout_s);
    let resend = Duration::from_secs_f64(p.resend_s);
    let mut last = Instant::now();
    let mut sent = Instant::now();
    let mut resent: u64 = 0;
    while !sim.finished() {
        if node.wait(resend.min(Duration::from_millis(200)))? == WaitOutcome::Shutdown {
            return Ok(());
        }
        let mut progressed = false;
        while let Some(c) = cmd.take() {
            if let Some(out) = sim.on_command(&c).map_err(fault)? {
                progressed = true;
                state.publish(&out.state)?;
                if let Some(clock) = &clock {
                    clock.publish(&Clock { clock: out.clock })?;
                }
                if let Some(o) = out.next {
                    obs = o;
                    raw.publish(&obs)?;
                    sent = Instant::now();
                }
            }
        }
        if progressed {
            last = Instant::now();
        } else if sent.elapsed() >= resend && last.elapsed() <= timeout {
            // The step's observation or an answer to it was lost (or is late): ask again.
            resent += 1;
            log::debug!(
                "lockstep: re-sending episode {} step {} ({resent} re-sends)",
                obs.episode,
                obs.step
            );
            raw.publish(&obs)?;
            sent = Instant::now();
        }
        if !progressed && last.elapsed() > timeout {
            let (e, k) = sim.position();
            return Err(RuntimeError::fault(
                EXIT_LOCKSTEP_TIMEOUT,
                format!(
                    "lockstep: no command for episode {e} step {k} on {} within {} s",
                    cmd.topic(),
                    p.lockstep_timeout_s
                ),
            ));
        }
    }
    // Let the last state reach the monitor before the participant goes away.
    state.wait_for_subscriptions(1, Duration::from_millis(100));
    std::thread::sleep(Duration::from_millis(200));
    log::info!(
        "finished {} episodes ({resent} observations re-sent)",
        p.episodes
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resend_and_reader_counts_are_checked() {
        assert_eq!(Params::default().validate(), Ok(()));
        let bad = [
            (
                Params {
                    resend_s: 0.0,
                    ..Params::default()
                },
                "resend_s",
            ),
            (
                Params {
                    obs_subscribers: 0,
                    ..Params::default()
                },
                "obs_subscribers",
            ),
            (
                Params {
                    state_subscribers: 65,
                    ..Params::default()
                },
                "state_subscribers",
            ),
        ];
        for (p, field) in bad {
            assert_eq!(p.validate().expect_err(field).path, field);
        }
    }
}
