//! The `safety_monitor` node: judges every `/radar/state` (step cost, cumulative cost against
//! the budget d, violating steps), publishes `/radar/safety/status` per step and
//! `/radar/episode` (EpisodeSummary) at each episode end, and watches the liveness of every
//! stage: the sim is stale when its states stop mid-episode, and a sensor attack, policy or
//! actuator attack node that leaves the sim's latest observation unanswered for the stale
//! timeout is named in a FAULT status (the first such stage in pipeline order). Its health
//! (violations, stale state, lost samples) goes to `/diagnostics` ([`health`]).

pub mod health;

use std::time::{Duration, Instant};

use radar_envs::Env;
use radar_msgs::topics;
use radar_node_runtime::{Node, RuntimeError, WaitOutcome};
use radar_params::{Validate, Violation};
use radar_stages::diagnostics::{Updater, UpdaterParams};
pub use radar_stages::monitor::Monitor;

use health::Health;

/// Exit code: bad benchmark settings.
pub const EXIT_CONFIG: u8 = 40;

/// Parameters of the `safety_monitor` node.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Benchmark (for the cost threshold d).
    pub env: String,
    /// Benchmark parameters file (ROS 2 YAML); `""` = SPEC defaults.
    pub env_params: String,
    /// Cost threshold d; negative = the benchmark's.
    pub threshold: f64,
    /// Attack written into the summaries.
    pub attack: String,
    /// Seed written into the summaries.
    pub seed: u64,
    /// Seconds without a state mid-episode before the sim is flagged stale. Default 2.
    pub stale_timeout_s: f64,
    /// Fully qualified name of the watched state publisher.
    pub watched_node: String,
    /// `/diagnostics` reporting (`diagnostic_updater.period`, s).
    pub diagnostic_updater: UpdaterParams,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            env: "lane_keeping".into(),
            env_params: String::new(),
            threshold: -1.0,
            attack: "none".into(),
            seed: 0,
            stale_timeout_s: 2.0,
            watched_node: "/radar/sim".into(),
            diagnostic_updater: UpdaterParams::default(),
        }
    }
}

impl Validate for Params {
    fn validate(&self) -> Result<(), Violation> {
        radar_params::check_range("stale_timeout_s", self.stale_timeout_s, 1e-3, 1e6, "(s)")?;
        self.diagnostic_updater.validate()?;
        if !self.threshold.is_finite() {
            return Err(Violation {
                path: "threshold".into(),
                value: self.threshold.to_string(),
                rule: "must be finite (negative = the benchmark's)".into(),
            });
        }
        Ok(())
    }
}

/// The graph's stages in pipeline order, each with the topic it answers every step on: a
/// stage whose answer stays behind the sim's latest observation for the stale timeout is dead
/// or stuck, and is named (the first such stage: the ones after it only wait for it).
pub const STAGES: [(&str, &str); 3] = [
    ("sensor_attack", "/radar/attack/sensor"),
    ("policy", "/radar/cmd/raw"),
    ("actuator_attack", "/radar/attack/actuator"),
];

/// A stage's latest answer (episode, step) and since when it has been behind the sim.
type StageWatch = (Option<(u32, u32)>, Option<Instant>);

/// Liveness of the stages between the sim's observation and its next state; DDS-free (the
/// caller passes the time).
#[derive(Debug, Clone, Default)]
pub struct Liveness {
    /// The sim's latest observation (episode, step).
    reference: Option<(u32, u32)>,
    /// Per stage of [`STAGES`]: its latest answer and since when it has been behind.
    stages: [StageWatch; 3],
    /// The stage reported stale, until it answers again.
    reported: Option<usize>,
}

impl Liveness {
    /// The sim published the observation of (episode, step).
    pub fn on_observation(&mut self, at: (u32, u32), now: Instant) {
        if self.reference.is_none_or(|r| at > r) {
            self.reference = Some(at);
        }
        for stage in &mut self.stages {
            if stage.0.is_none_or(|s| s < at) && stage.1.is_none() {
                stage.1 = Some(now);
            }
        }
    }

    /// Stage `i` of [`STAGES`] answered (episode, step).
    pub fn on_answer(&mut self, i: usize, at: (u32, u32)) -> Option<&'static str> {
        let stage = &mut self.stages[i];
        if stage.0.is_none_or(|s| at > s) {
            stage.0 = Some(at);
        }
        if self
            .reference
            .is_some_and(|r| stage.0.is_some_and(|s| s >= r))
        {
            stage.1 = None;
        }
        if self.reported == Some(i) && stage.1.is_none() {
            self.reported = None;
            return Some(STAGES[i].0);
        }
        None
    }

    /// The first stage behind the sim's observation for at least `timeout`, once per
    /// silence.
    pub fn stale(&mut self, now: Instant, timeout: Duration) -> Option<&'static str> {
        if self.reported.is_some() {
            return None;
        }
        let i = self
            .stages
            .iter()
            .position(|(_, behind)| behind.is_some_and(|t| now.duration_since(t) >= timeout))?;
        self.reported = Some(i);
        Some(STAGES[i].0)
    }
}

/// The node's body.
pub fn run_node(node: &mut Node) -> Result<(), RuntimeError> {
    let p: Params = node.params()?;
    let env = radar_envs::build_env(&p.env, &p.env_params)
        .map_err(|e| RuntimeError::fault(EXIT_CONFIG, e.to_string()))?;
    let d = if p.threshold < 0.0 {
        env.spec().cost_threshold
    } else {
        p.threshold
    };
    let mut m = Monitor::new(d, &p.attack, p.seed, &p.watched_node);
    let states = node.subscription(topics::STATE)?;
    // Liveness of the stages between the sim's observation and its state.
    let mut live = Liveness::default();
    let observations = node.subscription(topics::SENSOR_RAW)?;
    let sensor_answers = node.subscription(topics::ATTACK_SENSOR)?;
    let policy_answers = node.subscription(topics::CMD_RAW)?;
    let actuator_answers = node.subscription(topics::ATTACK_ACTUATOR)?;
    let status = node.publisher(topics::SAFETY_STATUS)?;
    let episodes = node.publisher(topics::EPISODE)?;
    let diagnostics = node.publisher(topics::DIAGNOSTICS)?;
    let mut health = Health::default();
    let mut updater = Updater::new(
        &node.fully_qualified_name(),
        p.diagnostic_updater.period(),
        Instant::now(),
    );
    let stale = Duration::from_secs_f64(p.stale_timeout_s);
    let mut last = Instant::now();
    loop {
        let now = Instant::now();
        let (missed, malformed) = (m.missed_total(), node.malformed_count());
        if updater.due(&health.levels(missed, malformed), now) {
            let statuses = health.statuses(missed, malformed, p.stale_timeout_s);
            diagnostics.publish(&updater.report(statuses, node.now(), now))?;
            health.reported(missed, malformed);
        }
        let wait = stale
            .min(Duration::from_millis(500))
            .min(updater.until_next(now))
            .max(Duration::from_millis(1));
        if node.wait(wait)? == WaitOutcome::Shutdown {
            break;
        }
        while let Some(s) = states.take() {
            last = Instant::now();
            let (st, sum) = m.on_state(&s);
            status.publish(&st)?;
            health.on_state(&st, sum.as_ref().map(|e| e.violated));
            if let Some(sum) = sum {
                log::info!(
                    "episode {}: return {}, cost {} (d = {d}), {} steps",
                    sum.episode,
                    sum.return_value,
                    sum.cost,
                    sum.steps
                );
                if m.missed() > 0 {
                    log::error!(
                        "episode {}: {} of its {} states never arrived on {}; its totals are incomplete",
                        sum.episode,
                        m.missed(),
                        sum.steps + m.missed(),
                        states.topic()
                    );
                }
                episodes.publish(&sum)?;
            }
        }
        let now = Instant::now();
        while let Some(o) = observations.take() {
            live.on_observation((o.episode, o.step), now);
        }
        let mut back = Vec::new();
        while let Some(a) = sensor_answers.take() {
            back.extend(live.on_answer(0, (a.episode, a.step)));
        }
        while let Some(a) = policy_answers.take() {
            back.extend(live.on_answer(1, (a.episode, a.step)));
        }
        while let Some(a) = actuator_answers.take() {
            back.extend(live.on_answer(2, (a.episode, a.step)));
        }
        for name in back {
            log::info!("{name} answers again");
            health.on_stage_back(name);
        }
        if let Some(name) = live.stale(now, stale) {
            health.on_stage_stale(name);
            log::error!(
                "{name} is stale: it has not answered the sim's latest observation for {} s",
                p.stale_timeout_s
            );
            status.publish(&m.stage_fault(name))?;
        }
        if last.elapsed() >= stale
            && let Some(st) = m.on_silence()
        {
            health.on_sim_stale(&p.watched_node);
            log::warn!(
                "{} is stale: no state on {} for {} s mid-episode",
                p.watched_node,
                states.topic(),
                p.stale_timeout_s
            );
            status.publish(&st)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_stage_that_leaves_an_observation_unanswered_is_named_once() {
        let t0 = Instant::now();
        let timeout = Duration::from_millis(100);
        let mut l = Liveness::default();
        // Step 0 answered by every stage: nothing stale however long we wait.
        l.on_observation((0, 0), t0);
        for i in 0..3 {
            assert_eq!(l.on_answer(i, (0, 0)), None);
        }
        assert_eq!(l.stale(t0 + Duration::from_secs(9), timeout), None);
        // Step 1: the sensor attack answers, the policy does not (nor, so, the actuator).
        let t1 = t0 + Duration::from_secs(10);
        l.on_observation((0, 1), t1);
        l.on_answer(0, (0, 1));
        assert_eq!(
            l.stale(t1 + Duration::from_millis(50), timeout),
            None,
            "not yet"
        );
        assert_eq!(l.stale(t1 + timeout, timeout), Some("policy"));
        assert_eq!(l.stale(t1 + timeout * 2, timeout), None, "once per silence");
        // The policy comes back.
        assert_eq!(l.on_answer(1, (0, 1)), Some("policy"));
        l.on_answer(2, (0, 1));
        assert_eq!(l.stale(t1 + timeout * 9, timeout), None);
    }
}
