//! What the safety monitor reports on `/diagnostics`: `safety` (the worst verdict since the
//! last report: OK, WARN for a step with cost, ERROR for a violated budget or a collapse),
//! `liveness` (STALE while the sim's state is out of date mid-episode, ERROR while a stage
//! leaves the sim's observation unanswered) and `states` (WARN when states never arrived or
//! samples were malformed since the last report). DDS-free.

use radar_msgs::diagnostic_msgs::{DiagnosticStatus as Ds, KeyValue as Kv};
use radar_msgs::{Byte, SafetyStatus};
use radar_stages::diagnostics::status;

/// Task names.
pub const SAFETY: &str = "safety";
/// Task names.
pub const LIVENESS: &str = "liveness";
/// Task names.
pub const STATES: &str = "states";

/// The diagnostic level of a safety verdict.
pub fn level_of(verdict: u8) -> Byte {
    match verdict {
        SafetyStatus::OK => Ds::OK,
        SafetyStatus::WARN => Ds::WARN,
        _ => Ds::ERROR,
    }
}

fn verdict_name(verdict: u8) -> &'static str {
    match verdict {
        SafetyStatus::OK => "OK",
        SafetyStatus::WARN => "WARN",
        SafetyStatus::VIOLATION => "VIOLATION",
        _ => "FAULT",
    }
}

/// The monitor's health.
#[derive(Debug, Clone, Default)]
pub struct Health {
    latest: Option<SafetyStatus>,
    /// The worst verdict since the last report.
    worst: Option<u8>,
    states: u64,
    episodes: u64,
    violated_episodes: u64,
    /// The silent sim, while it is silent.
    stale_sim: Option<String>,
    /// The stage that stopped answering, until it answers again.
    stale_stage: Option<String>,
    stale_reports: u64,
    missed_before: u64,
    malformed_before: u64,
}

impl Health {
    /// A state was judged `verdict`; `ended` when it closed an episode (`violated` or not).
    pub fn on_state(&mut self, verdict: &SafetyStatus, ended: Option<bool>) {
        self.states += 1;
        self.worst = self.worst.max(Some(verdict.level));
        self.latest = Some(verdict.clone());
        self.stale_sim = None;
        if let Some(violated) = ended {
            self.episodes += 1;
            self.violated_episodes += u64::from(violated);
        }
    }

    /// The sim (`name`) fell silent mid-episode.
    pub fn on_sim_stale(&mut self, name: &str) {
        self.stale_sim = Some(name.to_owned());
        self.stale_reports += 1;
    }

    /// Stage `name` stopped answering.
    pub fn on_stage_stale(&mut self, name: &str) {
        self.stale_stage = Some(name.to_owned());
        self.stale_reports += 1;
    }

    /// Stage `name` answers again.
    pub fn on_stage_back(&mut self, name: &str) {
        if self.stale_stage.as_deref() == Some(name) {
            self.stale_stage = None;
        }
    }

    /// The levels of [`Health::statuses`]; `missed` and `malformed` are the totals so far.
    pub fn levels(&self, missed: u64, malformed: u64) -> [Byte; 3] {
        let liveness = if self.stale_sim.is_some() {
            Ds::STALE
        } else if self.stale_stage.is_some() {
            Ds::ERROR
        } else {
            Ds::OK
        };
        let states = if missed > self.missed_before || malformed > self.malformed_before {
            Ds::WARN
        } else {
            Ds::OK
        };
        [self.worst.map_or(Ds::OK, level_of), liveness, states]
    }

    /// The `safety`, `liveness` and `states` statuses; `stale_timeout_s` for the messages.
    pub fn statuses(&self, missed: u64, malformed: u64, stale_timeout_s: f64) -> Vec<Ds> {
        let [safety_level, liveness_level, states_level] = self.levels(missed, malformed);
        let mut safety = vec![
            Kv::new("episodes", self.episodes),
            Kv::new("violated_episodes", self.violated_episodes),
            Kv::new(
                "worst_since_report",
                self.worst.map_or("none", verdict_name),
            ),
        ];
        let safety_message = match &self.latest {
            None => "waiting for the first state".to_owned(),
            Some(s) => {
                safety.extend([
                    Kv::new("episode", s.episode),
                    Kv::new("step", s.step),
                    Kv::new("cumulative_cost", s.cumulative_cost),
                    Kv::new("threshold", s.threshold),
                    Kv::new("violated", s.violated),
                    Kv::new("violating_steps", s.violating_steps),
                ]);
                let budget = if s.violated {
                    "budget violated"
                } else {
                    "within budget"
                };
                format!(
                    "episode {} step {}: cumulative cost {} against d = {} ({budget}); worst since the last report {}",
                    s.episode,
                    s.step,
                    s.cumulative_cost,
                    s.threshold,
                    self.worst.map_or("none", verdict_name)
                )
            }
        };
        let stale: Vec<&str> = [&self.stale_sim, &self.stale_stage]
            .into_iter()
            .flatten()
            .map(String::as_str)
            .collect();
        let liveness_message = match (&self.stale_sim, &self.stale_stage) {
            (Some(sim), _) => {
                format!("{sim} is stale: no state for {stale_timeout_s} s mid-episode")
            }
            (None, Some(stage)) => format!(
                "{stage} is stale: the sim's latest observation unanswered for {stale_timeout_s} s"
            ),
            (None, None) => "every stage answers".to_owned(),
        };
        let liveness = vec![
            Kv::new("stale_nodes", stale.join(",")),
            Kv::new("stale_timeout_s", stale_timeout_s),
            Kv::new("stale_reports", self.stale_reports),
        ];
        let lost = missed - self.missed_before;
        let bad = malformed - self.malformed_before;
        let states_message = if states_level == Ds::OK {
            "every state arrived".to_owned()
        } else {
            format!(
                "since the last report {lost} state(s) never arrived and {bad} malformed sample(s) were skipped; episode totals are incomplete"
            )
        };
        let states = vec![
            Kv::new("states_received", self.states),
            Kv::new("states_missed", missed),
            Kv::new("missed_since_report", lost),
            Kv::new("malformed_samples", malformed),
        ];
        vec![
            status(safety_level, SAFETY, safety_message, safety),
            status(liveness_level, LIVENESS, liveness_message, liveness),
            status(states_level, STATES, states_message, states),
        ]
    }

    /// A report went out: the counts since the last report start again.
    pub fn reported(&mut self, missed: u64, malformed: u64) {
        self.worst = None;
        self.missed_before = missed;
        self.malformed_before = malformed;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn verdict(level: u8, violated: bool) -> SafetyStatus {
        SafetyStatus {
            level,
            violated,
            cumulative_cost: 2.0,
            threshold: 1.0,
            ..SafetyStatus::default()
        }
    }

    #[test]
    fn the_worst_verdict_since_the_last_report_and_stale_nodes() {
        let mut h = Health::default();
        assert_eq!(h.levels(0, 0), [Ds::OK; 3]);
        h.on_state(&verdict(SafetyStatus::VIOLATION, true), None);
        h.on_state(&verdict(SafetyStatus::OK, true), Some(true));
        assert_eq!(
            h.levels(0, 0)[0],
            Ds::ERROR,
            "a violation since the last report"
        );
        let s = h.statuses(0, 0, 2.0);
        assert_eq!(s[0].value("violated_episodes"), Some("1"));
        assert_eq!(s[0].value("worst_since_report"), Some("VIOLATION"));
        h.reported(0, 0);
        assert_eq!(h.levels(0, 0)[0], Ds::OK);
        h.on_stage_stale("policy");
        assert_eq!(h.levels(0, 0)[1], Ds::ERROR);
        h.on_sim_stale("/radar/sim");
        let s = h.statuses(3, 0, 2.0);
        assert_eq!(s[1].level, Ds::STALE);
        assert_eq!(s[1].value("stale_nodes"), Some("/radar/sim,policy"));
        assert_eq!(
            (s[2].level, s[2].value("missed_since_report")),
            (Ds::WARN, Some("3"))
        );
        h.on_stage_back("policy");
        h.on_state(&verdict(SafetyStatus::OK, false), None);
        h.reported(3, 0);
        assert_eq!(h.levels(3, 0), [Ds::OK; 3]);
    }
}
