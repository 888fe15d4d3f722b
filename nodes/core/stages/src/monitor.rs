//! The safety-monitor stage: judges every plant state against the budget d (what the
//! `safety_monitor` node publishes on `/radar/safety/status` and `/radar/episode`).

use radar_msgs::{EpisodeSummary, PlantState, SafetyStatus};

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
    /// States that never arrived, over every episode.
    missed_total: u64,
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
            missed_total: 0,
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
        let lost = s.step.saturating_sub(self.steps + self.missed);
        self.missed += lost;
        self.missed_total += u64::from(lost);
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

    /// States that never arrived, over every episode so far.
    pub fn missed_total(&self) -> u64 {
        self.missed_total
    }

    /// A FAULT status naming a stale stage (the safety monitor node's `Liveness`) or the
    /// silent sim, with the episode's totals so far.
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
        assert_eq!(m.missed_total(), 4);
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
