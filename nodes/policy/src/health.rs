//! What the policy node reports on `/diagnostics`: `input` (inputs the policy refused and
//! answered with the fallback: WARN) and `watchdog` (ERROR while no input arrives in real time
//! and the fallback is sent; WARN after it tripped and inputs came back). Counts "since the
//! last report" cover the time since the previous `/diagnostics` message. DDS-free.

use std::time::{Duration, Instant};

use radar_msgs::Byte;
use radar_msgs::diagnostic_msgs::{DiagnosticStatus as Ds, KeyValue as Kv};
use radar_stages::diagnostics::status;

/// Task names.
pub const INPUT: &str = "input";
/// Task names.
pub const WATCHDOG: &str = "watchdog";

/// The policy node's health.
#[derive(Debug, Clone)]
pub struct Health {
    input_topic: String,
    output: String,
    /// Watchdog timeout, when armed (real time).
    watchdog: Option<Duration>,
    inputs: u64,
    inputs_window: u64,
    /// The policy's failure count when the window began.
    failures_before: u64,
    last_input: Option<Instant>,
    tripped: bool,
    trips: u64,
    trips_window: u64,
    fallbacks: u64,
}

impl Health {
    /// Health of a node reading `input_topic` and writing `output` (mode and topic); the
    /// watchdog is armed with `watchdog` in real time.
    pub fn new(input_topic: &str, output: String, watchdog: Option<Duration>) -> Self {
        Self {
            input_topic: input_topic.to_owned(),
            output,
            watchdog,
            inputs: 0,
            inputs_window: 0,
            failures_before: 0,
            last_input: None,
            tripped: false,
            trips: 0,
            trips_window: 0,
            fallbacks: 0,
        }
    }

    /// An input arrived (and was answered).
    pub fn on_input(&mut self, now: Instant) {
        self.inputs += 1;
        self.inputs_window += 1;
        self.last_input = Some(now);
        self.tripped = false;
    }

    /// A new watchdog timeout (a parameter update).
    pub fn set_watchdog(&mut self, timeout: Duration) {
        if self.watchdog.is_some() {
            self.watchdog = Some(timeout);
        }
    }

    /// The watchdog sent the fallback; `first` for the first one of a silence.
    pub fn on_watchdog(&mut self, first: bool) {
        self.fallbacks += 1;
        if first {
            self.tripped = true;
            self.trips += 1;
            self.trips_window += 1;
        }
    }

    /// The levels of [`Health::statuses`], cheaply; `failures` = the policy's count so far.
    pub fn levels(&self, failures: u64) -> [Byte; 2] {
        let input = if failures > self.failures_before {
            Ds::WARN
        } else {
            Ds::OK
        };
        let watchdog = if self.tripped {
            Ds::ERROR
        } else if self.trips_window > 0 {
            Ds::WARN
        } else {
            Ds::OK
        };
        [input, watchdog]
    }

    /// The `input` and `watchdog` statuses; `failures` and `last_failure` are the policy's.
    pub fn statuses(&self, failures: u64, last_failure: Option<&str>, now: Instant) -> Vec<Ds> {
        let [input_level, watchdog_level] = self.levels(failures);
        let refused = failures - self.failures_before;
        let input_message = if refused > 0 {
            format!(
                "{refused} of {} input(s) since the last report refused; the fallback was sent for each",
                self.inputs_window
            )
        } else if self.inputs == 0 {
            format!("waiting for the first input on {}", self.input_topic)
        } else {
            "acting on every input".to_owned()
        };
        let input = vec![
            Kv::new("topic", &self.input_topic),
            Kv::new("output", &self.output),
            Kv::new("inputs", self.inputs),
            Kv::new("failures", failures),
            Kv::new("inputs_since_report", self.inputs_window),
            Kv::new("failures_since_report", refused),
            Kv::new("last_failure", last_failure.unwrap_or("")),
        ];
        let since_input = self.last_input.map_or_else(
            || "never".to_owned(),
            |t| format!("{:.3}", (now - t).as_secs_f64()),
        );
        let (watchdog_message, timeout) = match self.watchdog {
            None => ("not armed (realtime is false)".to_owned(), String::new()),
            Some(t) if self.tripped => (
                format!(
                    "no input on {} for {} s: sending the fallback every {} s",
                    self.input_topic,
                    t.as_secs_f64(),
                    t.as_secs_f64()
                ),
                t.as_secs_f64().to_string(),
            ),
            Some(t) if self.trips_window > 0 => (
                format!(
                    "tripped {} time(s) since the last report; inputs are back",
                    self.trips_window
                ),
                t.as_secs_f64().to_string(),
            ),
            Some(t) => ("armed".to_owned(), t.as_secs_f64().to_string()),
        };
        let watchdog = vec![
            Kv::new("armed", self.watchdog.is_some()),
            Kv::new("timeout_s", timeout),
            Kv::new("trips", self.trips),
            Kv::new("trips_since_report", self.trips_window),
            Kv::new("fallbacks_sent", self.fallbacks),
            Kv::new("seconds_since_input", since_input),
        ];
        vec![
            status(input_level, INPUT, input_message, input),
            status(watchdog_level, WATCHDOG, watchdog_message, watchdog),
        ]
    }

    /// A report went out: the counts since the last report start again.
    pub fn reported(&mut self, failures: u64) {
        self.inputs_window = 0;
        self.failures_before = failures;
        self.trips_window = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failures_warn_and_a_tripped_watchdog_is_an_error_until_reported_back() {
        let t = Instant::now();
        let mut h = Health::new(
            "/in",
            "radar on /out".into(),
            Some(Duration::from_millis(100)),
        );
        assert_eq!(h.levels(0), [Ds::OK, Ds::OK]);
        h.on_input(t);
        h.on_input(t);
        assert_eq!(h.levels(1), [Ds::WARN, Ds::OK], "one of two refused");
        let s = h.statuses(1, Some("observation[0] is NaN"), t);
        assert_eq!(s[0].value("failures_since_report"), Some("1"));
        assert_eq!(s[0].value("inputs_since_report"), Some("2"));
        assert_eq!(s[0].value("last_failure"), Some("observation[0] is NaN"));
        h.reported(1);
        assert_eq!(h.levels(1), [Ds::OK, Ds::OK], "nothing refused since");
        h.on_watchdog(true);
        h.on_watchdog(false);
        assert_eq!(h.levels(1)[1], Ds::ERROR);
        let s = h.statuses(1, None, t);
        assert_eq!(s[1].value("trips"), Some("1"));
        assert_eq!(s[1].value("fallbacks_sent"), Some("2"));
        h.on_input(t);
        assert_eq!(
            h.levels(1)[1],
            Ds::WARN,
            "back, but tripped since the last report"
        );
        h.reported(1);
        assert_eq!(h.levels(1)[1], Ds::OK);
        let off = Health::new("/in", "x".into(), None);
        assert_eq!(off.statuses(0, None, t)[1].value("armed"), Some("false"));
    }
}
