//! The watchdog's fallback in every output mode, and its ERROR on `/diagnostics`: three
//! `radar-policy` binaries in real time with no input, one per adapter (loopback, a domain of
//! `radar_test_support::domains`); bad adapter parameters are refused with exit 2 and a
//! message naming the parameter and value (a domain of its own).

mod common;

use std::time::Duration;

use radar_msgs::ackermann_msgs::AckermannDriveStamped;
use radar_msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus};
use radar_msgs::std_msgs::Float64MultiArray;
use radar_msgs::topics::{self, Qos};
use radar_node_runtime::exit_code;
use radar_policy_node::output::FORWARD_COMMAND_TOPIC;

use common::{exchange, lane_policy, node, spawn_policy, voltage_policy};

const WAIT: Duration = Duration::from_secs(20);

#[test]
fn the_watchdog_sends_the_fallback_in_every_output_mode_and_reports_it() {
    let (dir, policy) = lane_policy("adapter-wd");
    let arg = format!("policy:={}", policy.display());
    let common = [
        arg.as_str(),
        "realtime:=true",
        "watchdog_timeout_s:=0.1",
        "fallback:=[0.25]",
        "diagnostic_updater.period:=0.2",
    ];
    let with = |extra: &[&'static str]| {
        let mut p = common.to_vec();
        p.extend_from_slice(extra);
        p
    };
    // The Ackermann node's topic is set by parameter, the array node's by remapping.
    let children = [
        spawn_policy(
            radar_test_support::domains::POLICY_ADAPTER_WATCHDOG,
            "wd-ackermann",
            &with(&["output:=ackermann", "output_topic:=/vehicle/drive"]),
            &["__node:=policy_ackermann"],
        ),
        spawn_policy(
            radar_test_support::domains::POLICY_ADAPTER_WATCHDOG,
            "wd-array",
            &with(&["output:=float64_multi_array"]),
            &[
                "__node:=policy_array",
                &format!("{FORWARD_COMMAND_TOPIC}:=/arm/commands"),
            ],
        ),
        spawn_policy(
            radar_test_support::domains::POLICY_ADAPTER_WATCHDOG,
            "wd-radar",
            &with(&[]),
            &["__node:=policy_radar"],
        ),
    ];
    let logs = || {
        children
            .iter()
            .map(|c| c.log())
            .collect::<Vec<_>>()
            .join("\n")
    };
    let mut probe = node(
        "probe",
        &[],
        radar_test_support::domains::POLICY_ADAPTER_WATCHDOG,
    );
    let diagnostics = probe.subscription(topics::DIAGNOSTICS).expect("sub");
    let ackermann = probe
        .subscription_on::<AckermannDriveStamped>("/vehicle/drive", Qos::DEFAULT)
        .expect("sub");
    let array = probe
        .subscription_on::<Float64MultiArray>("/arm/commands", Qos::DEFAULT)
        .expect("sub");
    let radar = probe.subscription(topics::CMD_RAW).expect("sub");
    let a = ackermann
        .recv_timeout(WAIT)
        .unwrap_or_else(|| panic!("{}", logs()));
    assert_eq!(a.drive.steering_angle, 0.25);
    let f = array
        .recv_timeout(WAIT)
        .unwrap_or_else(|| panic!("{}", logs()));
    assert_eq!(f.data, vec![0.25]);
    let c = radar
        .recv_timeout(WAIT)
        .unwrap_or_else(|| panic!("{}", logs()));
    assert!(c.fallback && c.values == vec![0.25], "{c:?}");
    // Each node's watchdog status is an ERROR with its counts.
    let mut tripped = std::collections::BTreeSet::new();
    let all = exchange(
        &diagnostics,
        WAIT,
        || {},
        |d: &DiagnosticArray| {
            for s in &d.status {
                if s.name.ends_with(": watchdog")
                    && s.level == DiagnosticStatus::ERROR
                    && s.value("trips").is_some_and(|n| n != "0")
                    && s.value("fallbacks_sent").is_some_and(|n| n != "0")
                {
                    tripped.insert(s.name.clone());
                }
            }
            (tripped.len() == 3).then_some(())
        },
    );
    assert!(all.is_some(), "tripped: {tripped:?}\n{}", logs());
    assert!(tripped.contains("radar/policy_ackermann: watchdog"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_adapter_parameters_are_refused_naming_parameter_and_value() {
    let (lane_dir, lane) = lane_policy("adapter-bad");
    let (volt_dir, volt) = voltage_policy("adapter-bad-volt");
    let lane = format!("policy:={}", lane.display());
    let volt = format!("policy:={}", volt.display());
    let cases: [(&[&str], &[&str]); 5] = [
        (
            &[&lane, "output:=twist"],
            &[
                "output = twist",
                "must be radar, ackermann or float64_multi_array",
            ],
        ),
        (
            &[&lane, "output:=ackermann", "env:=voltage_control"],
            &["output = ackermann", "env is voltage_control"],
        ),
        (
            &[&volt, "output:=ackermann"],
            &["output = ackermann", "the policy is for voltage_control"],
        ),
        (
            &[&lane, "diagnostic_updater.period:=0.0"],
            &["diagnostic_updater.period = 0"],
        ),
        (&[&lane, "output_topic:=/bad/"], &["output_topic = /bad/"]),
    ];
    for (i, (params, needles)) in cases.into_iter().enumerate() {
        let (code, log) = spawn_policy(
            radar_test_support::domains::POLICY_BAD_PARAMS,
            &format!("bad-{i}"),
            params,
            &[],
        )
        .exit(WAIT);
        assert_eq!(code, Some(i32::from(exit_code::USAGE)), "{params:?}: {log}");
        for needle in needles {
            assert!(log.contains(needle), "{params:?}: no {needle:?} in {log}");
        }
        assert!(!log.contains("panicked"), "{log}");
    }
    let _ = std::fs::remove_dir_all(&lane_dir);
    let _ = std::fs::remove_dir_all(&volt_dir);
}
