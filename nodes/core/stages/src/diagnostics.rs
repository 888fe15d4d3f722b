//! Diagnostics as ROS 2's `diagnostic_updater` publishes them: a node's statuses in one
//! `diagnostic_msgs/DiagnosticArray` on `/diagnostics`, every period (1 s by default, the
//! `diagnostic_updater.period` parameter) and at once when a status gets worse; each status
//! named `<node>: <task>` with the node's fully qualified name less its leading `/`
//! (`radar/policy: watchdog`). DDS-free: the node publishes what [`Updater::report`] returns.

use std::time::{Duration, Instant};

use radar_msgs::Byte;
use radar_msgs::builtin_interfaces::Time;
use radar_msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
use radar_msgs::std_msgs::Header;

/// `hardware_id` of every status: the nodes report on software, which `diagnostic_updater`
/// asks to mark `none`.
pub const HARDWARE_ID: &str = "none";

/// The `diagnostic_updater.period` parameter, as rclcpp's updater reads it.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct UpdaterParams {
    /// Seconds between reports (a worse status is reported at once). Default 1.
    pub period: f64,
}

impl Default for UpdaterParams {
    fn default() -> Self {
        Self { period: 1.0 }
    }
}

impl UpdaterParams {
    /// Checks the period (the key as a node's parameters name it).
    pub fn validate(&self) -> Result<(), radar_params::Violation> {
        radar_params::check_range(
            "diagnostic_updater.period",
            self.period,
            0.01,
            3600.0,
            "(s)",
        )
    }

    /// The period.
    pub fn period(&self) -> Duration {
        Duration::from_secs_f64(self.period)
    }
}

/// A status of `level` on `task` (the updater adds the node's name and the hardware id).
pub fn status(level: Byte, task: &str, message: String, values: Vec<KeyValue>) -> DiagnosticStatus {
    DiagnosticStatus {
        level,
        name: task.to_owned(),
        message,
        hardware_id: HARDWARE_ID.to_owned(),
        values,
    }
}

/// When to report, and the name prefix.
#[derive(Debug, Clone)]
pub struct Updater {
    prefix: String,
    period: Duration,
    next: Instant,
    /// The levels last reported, by status index.
    reported: Vec<Byte>,
}

impl Updater {
    /// An updater for the node `fqn` (`/radar/policy`); its first report is due at once.
    pub fn new(fqn: &str, period: Duration, now: Instant) -> Self {
        Self {
            prefix: fqn.trim_start_matches('/').to_owned(),
            period,
            next: now,
            reported: Vec::new(),
        }
    }

    /// True when a report is due: the period has passed since the last one, or a status's
    /// level (by index) is worse than it was then.
    pub fn due(&self, levels: &[Byte], now: Instant) -> bool {
        now >= self.next
            || levels
                .iter()
                .enumerate()
                .any(|(i, level)| self.reported.get(i).is_none_or(|r| level > r))
    }

    /// Time until the next periodic report (zero when due).
    pub fn until_next(&self, now: Instant) -> Duration {
        self.next.saturating_duration_since(now)
    }

    /// The report of `statuses`, named `<node>: <task>`, stamped `stamp`; the next periodic
    /// one is due a period from `now`.
    pub fn report(
        &mut self,
        mut statuses: Vec<DiagnosticStatus>,
        stamp: Time,
        now: Instant,
    ) -> DiagnosticArray {
        self.reported = statuses.iter().map(|s| s.level).collect();
        self.next = now + self.period;
        for s in &mut statuses {
            s.name = format!("{}: {}", self.prefix, s.name);
        }
        DiagnosticArray {
            header: Header::at(stamp),
            status: statuses,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const OK: Byte = DiagnosticStatus::OK;
    const WARN: Byte = DiagnosticStatus::WARN;

    #[test]
    fn reports_at_start_every_period_and_when_worse() {
        let t0 = Instant::now();
        let second = Duration::from_secs(1);
        let mut u = Updater::new("/radar/policy", second, t0);
        assert!(u.due(&[OK], t0), "a first report at start");
        let a = u.report(
            vec![status(OK, "input", "fine".into(), vec![])],
            Time::default(),
            t0,
        );
        assert_eq!(a.status[0].name, "radar/policy: input");
        assert_eq!(a.status[0].hardware_id, "none");
        let soon = t0 + Duration::from_millis(10);
        assert!(!u.due(&[OK], soon));
        assert!(u.due(&[WARN], soon), "worse: at once");
        u.report(
            vec![status(WARN, "input", "w".into(), vec![])],
            Time::default(),
            soon,
        );
        assert!(!u.due(&[WARN], soon), "reported already");
        assert!(!u.due(&[OK], soon), "better: at the next period only");
        assert_eq!(u.until_next(soon), second);
        assert!(u.due(&[OK], soon + second));
    }

    #[test]
    fn the_period_is_checked() {
        assert!(UpdaterParams::default().validate().is_ok());
        let v = UpdaterParams { period: 0.0 }
            .validate()
            .expect_err("too short");
        assert_eq!(v.path, "diagnostic_updater.period");
        assert!(UpdaterParams { period: f64::NAN }.validate().is_err());
    }
}
