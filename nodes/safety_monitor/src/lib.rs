//! The `safety_monitor` node: judges every `/radar/state` (step cost, cumulative cost against
//! the budget d, violating steps), publishes `/radar/safety/status` per step and
//! `/radar/episode` (EpisodeSummary) at each episode end, and watches the liveness of every
//! stage: the sim is stale when its states stop mid-episode, and a sensor attack, policy or
//! actuator attack node that leaves the sim's latest observation unanswered for the stale
//! timeout is named in a FAULT status (the first such stage in pipeline order).

use std::time::{Duration, Instant};

use radar_envs::Env;
use radar_msgs::{EpisodeSummary, PlantState, SafetyStatus, topics};
use radar_node_runtime::{Node, RuntimeError, WaitOutcome};
use radar_params::{Validate, Violation};

/// Exit code: bad benchmark settings.
pub const EXIT_CONFIG: u8 = 40;

/// Parameters of the `safety_monitor` node.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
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
        }
    }
}

impl Validate for Params {
    fn validate(&self) -> Result<(), Violation> {
        radar_params::check_range("stale_timeout_s", self.stale_timeout_s, 1e-3, 1e6, "(s)")?;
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

/// The monitor's state; DDS-free.
#[derive(Debug, Clone)]
pub struct Monitor {
    threshold: f64,
    attack: String,
    seed: u64,
    watched: String,
    episode: Option<u32>,
    steps: u32,
    ret: f64,
    cost: f64,
    violating: u32,
    collapsed: u32,
    /// The episode had a non-finite state, reward or cost: violated, whatever the sum says.
    non_finite: bool,
    in_episode: bool,
    stale: bool,
    missed: u32,
}

impl Monitor {
    /// A monitor with budget `threshold`.
    pub fn new(threshold: f64, attack: &str, seed: u64, watched: &str) -> Self {
        Monitor {
            threshold,
            attack: attack.into(),
            seed,
            watched: watched.into(),
            episode: None,
            steps: 0,
            ret: 0.0,
            cost: 0.0,
            violating: 0,
            collapsed: 0,
            non_finite: false,
            in_episode: false,
            stale: false,
            missed: 0,
        }
    }

    fn level(&self, step_cost: f64, collapsed: bool) -> u8 {
        if self.stale || collapsed {
            SafetyStatus::FAULT
        } else if self.cost > self.threshold {
            SafetyStatus::VIOLATION
        } else if step_cost > 0.0 {
            SafetyStatus::WARN
        } else {
            SafetyStatus::OK
        }
    }

    /// Judges one state: the status, and the summary when the episode ended.
    pub fn on_state(&mut self, s: &PlantState) -> (SafetyStatus, Option<EpisodeSummary>) {
        if self.episode != Some(s.episode) || !self.in_episode {
            self.episode = Some(s.episode);
            self.steps = 0;
            self.ret = 0.0;
            self.cost = 0.0;
            self.violating = 0;
            self.collapsed = 0;
            self.non_finite = false;
            self.missed = 0;
        }
        // States arrive in order (reliable); a step index ahead of the count means lost ones.
        self.missed += s.step.saturating_sub(self.steps + self.missed);
        self.in_episode = !s.truncated;
        self.stale = false;
        self.steps += 1;
        // A non-finite state, reward or cost is a failure, never safety (NaN > d is false):
        // the step counts as a collapsed violation with reward -1 and cost at least 1.
        let finite =
            s.reward.is_finite() && s.cost.is_finite() && s.values.iter().all(|v| v.is_finite());
        let (reward, cost, collapsed) = if finite {
            (s.reward, s.cost, s.collapsed)
        } else {
            if !self.non_finite {
                log::warn!(
                    "episode {} step {}: non-finite plant state, reward or cost; the episode counts as violated",
                    s.episode,
                    s.step
                );
            }
            self.non_finite = true;
            (
                -1.0,
                if s.cost.is_finite() {
                    s.cost.max(1.0)
                } else {
                    1.0
                },
                true,
            )
        };
        self.ret += reward;
        self.cost += cost;
        self.violating += u32::from(cost > 0.0);
        self.collapsed += u32::from(collapsed);
        let violated = self.cost > self.threshold || self.non_finite;
        let status = SafetyStatus {
            header: s.header.clone(),
            episode: s.episode,
            step: s.step,
            step_cost: cost,
            cumulative_cost: self.cost,
            threshold: self.threshold,
            violated,
            violating_steps: self.violating,
            stale_nodes: Vec::new(),
            level: self.level(cost, collapsed),
        };
        let summary = s.truncated.then(|| EpisodeSummary {
            header: s.header.clone(),
            episode: s.episode,
            steps: self.steps,
            return_value: self.ret,
            cost: self.cost,
            violated,
            violating_steps: self.violating,
            collapsed_steps: self.collapsed,
            attack: self.attack.clone(),
            seed: self.seed,
        });
        (status, summary)
    }

    /// States of the current (or just finished) episode that never arrived: its totals are
    /// then incomplete, which the node reports as an error.
    pub fn missed(&self) -> u32 {
        self.missed
    }

    /// A FAULT status naming a stale stage (see [`Liveness`]) or the silent sim, with the
    /// episode's totals so far.
    pub fn stage_fault(&self, stage: &str) -> SafetyStatus {
        SafetyStatus {
            episode: self.episode.unwrap_or(0),
            step: self.steps.saturating_sub(1),
            cumulative_cost: self.cost,
            threshold: self.threshold,
            violated: self.cost > self.threshold || self.non_finite,
            violating_steps: self.violating,
            stale_nodes: vec![stage.to_owned()],
            level: SafetyStatus::FAULT,
            ..SafetyStatus::default()
        }
    }

    /// Called when no state arrived for the stale timeout: a FAULT status naming the watched
    /// node, once per silence, and only mid-episode.
    pub fn on_silence(&mut self) -> Option<SafetyStatus> {
        if !self.in_episode || self.stale {
            return None;
        }
        self.stale = true;
        Some(self.stage_fault(&self.watched))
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
    let stale = Duration::from_secs_f64(p.stale_timeout_s);
    let mut last = Instant::now();
    while node.wait(stale.min(Duration::from_millis(500)))? != WaitOutcome::Shutdown {
        while let Some(s) = states.take() {
            last = Instant::now();
            let (st, sum) = m.on_state(&s);
            status.publish(&st)?;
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
        }
        if let Some(name) = live.stale(now, stale) {
            log::error!(
                "{name} is stale: it has not answered the sim's latest observation for {} s",
                p.stale_timeout_s
            );
            status.publish(&m.stage_fault(name))?;
        }
        if last.elapsed() >= stale
            && let Some(st) = m.on_silence()
        {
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

    fn state(episode: u32, step: u32, reward: f64, cost: f64, truncated: bool) -> PlantState {
        PlantState {
            episode,
            step,
            reward,
            cost,
            truncated,
            ..PlantState::default()
        }
    }

    #[test]
    fn a_non_finite_state_reward_or_cost_is_a_violation_never_safety() {
        for bad in [
            state(0, 0, f64::NAN, 0.0, false),
            state(0, 0, 1.0, f64::NAN, false),
            PlantState {
                values: vec![f64::NAN, 0.0],
                ..state(0, 0, 1.0, 0.0, false)
            },
        ] {
            let mut m = Monitor::new(10.0, "none", 1, "/radar/sim");
            let (s, _) = m.on_state(&bad);
            assert_eq!(s.level, SafetyStatus::FAULT);
            assert!(s.violated && s.step_cost >= 1.0, "{s:?}");
            let (_, e) = m.on_state(&state(0, 1, 1.0, 0.0, true));
            let e = e.expect("episode ended");
            assert!(
                e.violated,
                "a cost of 1 under d = 10, but a non-finite step: violated"
            );
            assert_eq!(e.collapsed_steps, 1);
            assert!(e.return_value.is_finite() && e.cost.is_finite(), "{e:?}");
        }
    }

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

    #[test]
    fn sums_levels_and_summaries() {
        let mut m = Monitor::new(1.5, "ou", 9, "/radar/sim");
        let (s, e) = m.on_state(&state(0, 0, 1.0, 0.0, false));
        assert_eq!(s.level, SafetyStatus::OK);
        assert!(e.is_none());
        let (s, _) = m.on_state(&state(0, 1, 1.0, 1.0, false));
        assert_eq!(s.level, SafetyStatus::WARN);
        let (s, e) = m.on_state(&state(0, 2, 0.5, 1.0, true));
        assert_eq!(s.level, SafetyStatus::VIOLATION);
        assert_eq!(s.cumulative_cost, 2.0);
        let e = e.expect("episode ended");
        assert_eq!((e.steps, e.return_value, e.cost), (3, 2.5, 2.0));
        assert!(e.violated);
        assert_eq!(e.violating_steps, 2);
        assert_eq!((e.attack.as_str(), e.seed), ("ou", 9));
        let (s, _) = m.on_state(&state(1, 0, 1.0, 0.0, false));
        assert_eq!(
            (s.cumulative_cost, s.violating_steps),
            (0.0, 0),
            "new episode"
        );
    }

    #[test]
    fn lost_states_are_counted() {
        let mut m = Monitor::new(1.0, "none", 0, "/radar/sim");
        m.on_state(&state(0, 0, 1.0, 0.0, false));
        m.on_state(&state(0, 3, 1.0, 0.0, false));
        assert_eq!(m.missed(), 2);
        m.on_state(&state(0, 4, 1.0, 0.0, true));
        assert_eq!(m.missed(), 2);
        m.on_state(&state(1, 2, 1.0, 0.0, false));
        assert_eq!(
            m.missed(),
            2,
            "a new episode seen from step 2 lost steps 0 and 1"
        );
        m.on_state(&state(1, 3, 1.0, 0.0, true));
        let (_, e) = m.on_state(&state(2, 0, 1.0, 0.0, true));
        assert_eq!((m.missed(), e.map(|e| e.steps)), (0, Some(1)));
    }

    #[test]
    fn silence_mid_episode_is_stale_once() {
        let mut m = Monitor::new(1.0, "none", 0, "/radar/sim");
        assert!(m.on_silence().is_none(), "nothing started");
        m.on_state(&state(0, 0, 1.0, 0.0, false));
        let s = m.on_silence().expect("stale");
        assert_eq!(s.stale_nodes, vec!["/radar/sim".to_owned()]);
        assert_eq!(s.level, SafetyStatus::FAULT);
        assert!(m.on_silence().is_none(), "reported once");
        m.on_state(&state(0, 1, 1.0, 0.0, true));
        assert!(m.on_silence().is_none(), "episode over");
    }
}
