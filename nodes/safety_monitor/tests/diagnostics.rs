//! `/diagnostics` from the `radar-safety-monitor` binary over loopback DDS (its own domain): a
//! state over the budget is an ERROR `safety` status, states that never arrived a WARN
//! `states` status with the count, and a sim silent mid-episode a STALE `liveness` status
//! naming it. Every wait bounded.

use std::process::Stdio;
use std::time::{Duration, Instant};

use radar_msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus};
use radar_msgs::{Byte, PlantState, topics};
use radar_node_runtime::env::loopback_command;
use radar_node_runtime::{NodeOptions, Subscription};

const DOMAIN: &str = radar_test_support::domains::MONITOR_DIAGNOSTICS;

/// The first status named `name` at `level`, within 10 s.
fn wait_for(d: &Subscription<DiagnosticArray>, name: &str, level: Byte) -> DiagnosticStatus {
    let until = Instant::now() + Duration::from_secs(10);
    while Instant::now() < until {
        if let Some(a) = d.recv_timeout(Duration::from_millis(100))
            && let Some(s) = a.status.iter().find(|s| s.name == name && s.level == level)
        {
            return s.clone();
        }
    }
    panic!("no {name} status at level {level} within 10 s");
}

/// The first status of each (name, level), in whatever reports they come, within 10 s.
fn wait_for_all<const N: usize>(
    d: &Subscription<DiagnosticArray>,
    wanted: [(&str, Byte); N],
) -> [DiagnosticStatus; N] {
    let mut found: [Option<DiagnosticStatus>; N] = std::array::from_fn(|_| None);
    let until = Instant::now() + Duration::from_secs(10);
    while Instant::now() < until && found.iter().any(Option::is_none) {
        if let Some(a) = d.recv_timeout(Duration::from_millis(100)) {
            for (slot, (name, level)) in found.iter_mut().zip(wanted) {
                if slot.is_none() {
                    *slot = a
                        .status
                        .iter()
                        .find(|s| s.name == name && s.level == level)
                        .cloned();
                }
            }
        }
    }
    std::array::from_fn(|i| {
        found[i].clone().unwrap_or_else(|| {
            panic!(
                "no {} status at level {} within 10 s",
                wanted[i].0, wanted[i].1
            )
        })
    })
}

/// The monitor process, killed when dropped: also when an assertion fails first, so that no
/// monitor outlives the test and reports into a later run's domain.
struct Monitor(std::process::Child);

impl Drop for Monitor {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn violations_lost_states_and_a_stale_sim_are_reported() {
    let monitor = loopback_command(env!("CARGO_BIN_EXE_radar-safety-monitor"), DOMAIN)
        .args([
            "--ros-args",
            "-p",
            "threshold:=0.5",
            "-p",
            "stale_timeout_s:=0.5",
        ])
        .args(["-p", "diagnostic_updater.period:=0.2"])
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("radar-safety-monitor starts");
    let monitor = Monitor(monitor);
    let mut node = NodeOptions::loopback("sim_stand_in", DOMAIN)
        .build()
        .expect("node");
    let diagnostics = node.subscription(topics::DIAGNOSTICS).expect("sub");
    let states = node.publisher(topics::STATE).expect("pub");
    let started = Instant::now();
    while states.subscription_count() == 0 || diagnostics.publisher_count() == 0 {
        assert!(started.elapsed() < Duration::from_secs(30), "never matched");
        std::thread::sleep(Duration::from_millis(20));
    }
    let ok = wait_for(
        &diagnostics,
        "radar/safety_monitor: safety",
        DiagnosticStatus::OK,
    );
    assert_eq!(ok.hardware_id, "none");
    // Step 0 costs 1 > d = 0.5; steps 1 and 2 never arrive; then the sim falls silent.
    for step in [0, 3] {
        let s = PlantState {
            step,
            reward: 1.0,
            cost: 1.0,
            ..PlantState::default()
        };
        states.publish(&s).expect("publish");
    }
    // Both may come in one report (the two states in one reporting period) or in two.
    let [safety, lost, stale] = wait_for_all(
        &diagnostics,
        [
            ("radar/safety_monitor: safety", DiagnosticStatus::ERROR),
            ("radar/safety_monitor: states", DiagnosticStatus::WARN),
            ("radar/safety_monitor: liveness", DiagnosticStatus::STALE),
        ],
    );
    drop(monitor);
    assert_eq!(safety.value("violated"), Some("true"), "{safety:?}");
    assert_eq!(safety.value("threshold"), Some("0.5"), "{safety:?}");
    assert_eq!(safety.value("worst_since_report"), Some("VIOLATION"));
    assert_eq!(lost.value("states_missed"), Some("2"), "{lost:?}");
    assert_eq!(stale.value("stale_nodes"), Some("/radar/sim"), "{stale:?}");
}
