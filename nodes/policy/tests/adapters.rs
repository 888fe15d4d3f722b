//! The output adapters, driving the `radar-policy` binary over loopback DDS (a domain each):
//! each output mode carries the policy's action for a known linear policy, and the fallback on
//! a NaN input; `/diagnostics` reports the refused input (WARN, with counts).

mod common;

use std::time::Duration;

use radar_msgs::ackermann_msgs::AckermannDriveStamped;
use radar_msgs::builtin_interfaces::Time;
use radar_msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus};
use radar_msgs::std_msgs::{Float64MultiArray, Header};
use radar_msgs::topics::{self, Qos};
use radar_msgs::{Command, Observation};
use radar_node_runtime::{Node, Subscription};
use radar_policy_node::output::{ACKERMANN_TOPIC, FORWARD_COMMAND_TOPIC};

use common::{Child, exchange, lane_policy, node, spawn_policy};

const WAIT: Duration = Duration::from_secs(20);
const INPUT: [f64; 3] = [0.3, -0.1, 20.0];
const NAN_INPUT: [f64; 3] = [f64::NAN, -0.1, 20.0];
const FALLBACK: f64 = 0.25;

/// The policy's action for [`INPUT`] (and a check that it is not the fallback).
fn expected(policy: &std::path::Path) -> f64 {
    let frozen = radar_policy_runtime::FrozenPolicy::load(policy).expect("load");
    let mut want = [0.0];
    frozen.act(&INPUT, &mut want).expect("act");
    assert_ne!(
        want[0], FALLBACK,
        "the test needs an answer unlike the fallback"
    );
    want[0]
}

fn observation(step: u32, values: &[f64]) -> Observation {
    Observation {
        header: Header::at(Time {
            sec: 100 + step as i32,
            nanosec: 0,
        }),
        step,
        env: "lane_keeping".into(),
        values: values.to_vec(),
        ..Observation::default()
    }
}

/// The named status of the first report that has it at `level`.
fn diagnostic(
    diagnostics: &Subscription<DiagnosticArray>,
    name: &str,
    level: radar_msgs::Byte,
) -> Option<DiagnosticStatus> {
    exchange(
        diagnostics,
        WAIT,
        || {},
        |a: &DiagnosticArray| {
            a.status
                .iter()
                .find(|s| s.name == name && s.level == level)
                .cloned()
        },
    )
}

/// A probe with the policy's input (radar or array) and its `/diagnostics`, matched.
fn probe(domain: &str, child: &Child) -> (Node, Subscription<DiagnosticArray>) {
    let mut n = node("probe", &[], domain);
    let d = n.subscription(topics::DIAGNOSTICS).expect("sub");
    assert!(d.wait_for_publishers(1, WAIT), "{}", child.log());
    (n, d)
}

fn params<'a>(policy: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut p = vec![policy, "fallback:=[0.25]", "diagnostic_updater.period:=0.2"];
    p.extend_from_slice(extra);
    p
}

#[test]
fn ackermann_output_steers_as_the_policy_and_falls_back_on_nan() {
    let (dir, policy) = lane_policy("ackermann");
    let want = expected(&policy);
    let arg = format!("policy:={}", policy.display());
    let extra = ["output:=ackermann", "ackermann_speed:=2.5"];
    let child = spawn_policy(
        radar_test_support::domains::POLICY_ACKERMANN,
        "ackermann",
        &params(&arg, &extra),
        &[],
    );
    let (mut probe, diagnostics) = probe(radar_test_support::domains::POLICY_ACKERMANN, &child);
    let obs = probe.publisher(topics::SENSOR_ATTACKED).expect("pub");
    let cmd = probe
        .subscription_on::<AckermannDriveStamped>(ACKERMANN_TOPIC, Qos::DEFAULT)
        .expect("sub");
    assert!(obs.wait_for_subscriptions(1, WAIT), "{}", child.log());
    assert!(cmd.wait_for_publishers(1, WAIT), "{}", child.log());
    for (step, input, steering) in [(0, INPUT, want), (1, NAN_INPUT, FALLBACK)] {
        let o = observation(step, &input);
        let got = exchange(
            &cmd,
            WAIT,
            || obs.publish(&o).expect("publish"),
            |a: &AckermannDriveStamped| (a.header.stamp == o.header.stamp).then(|| a.clone()),
        );
        let got = got.unwrap_or_else(|| panic!("no answer to step {step}: {}", child.log()));
        assert_eq!(got.drive.steering_angle, steering as f32, "step {step}");
        assert_eq!(got.drive.speed, 2.5);
    }
    let input = diagnostic(&diagnostics, "radar/policy: input", DiagnosticStatus::WARN)
        .unwrap_or_else(|| panic!("no WARN input status: {}", child.log()));
    assert_eq!(input.value("failures"), Some("1"), "{input:?}");
    assert!(
        input
            .value("last_failure")
            .is_some_and(|w| w.contains("NaN"))
    );
    assert_eq!(input.value("output"), Some("ackermann on /ackermann_cmd"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn float64_multi_array_output_carries_the_action_and_falls_back_on_nan() {
    let (dir, policy) = lane_policy("forward");
    let want = expected(&policy);
    let arg = format!("policy:={}", policy.display());
    let extra = ["io:=float64_multi_array", "output:=float64_multi_array"];
    let child = spawn_policy(
        radar_test_support::domains::POLICY_FORWARD,
        "forward",
        &params(&arg, &extra),
        &[],
    );
    let (mut probe, diagnostics) = probe(radar_test_support::domains::POLICY_FORWARD, &child);
    let obs = probe
        .publisher_on::<Float64MultiArray>(topics::SENSOR_ATTACKED.name(), Qos::DEFAULT)
        .expect("pub");
    let cmd = probe
        .subscription_on::<Float64MultiArray>(FORWARD_COMMAND_TOPIC, Qos::DEFAULT)
        .expect("sub");
    assert!(obs.wait_for_subscriptions(1, WAIT), "{}", child.log());
    assert!(cmd.wait_for_publishers(1, WAIT), "{}", child.log());
    for (input, action) in [(INPUT, want), (NAN_INPUT, FALLBACK)] {
        let sample = Float64MultiArray::vector("obs", input.to_vec());
        let got = exchange(
            &cmd,
            WAIT,
            || obs.publish(&sample).expect("publish"),
            |a: &Float64MultiArray| (a.data == [action]).then_some(()),
        );
        assert!(got.is_some(), "no {action} for {input:?}: {}", child.log());
    }
    let input = diagnostic(&diagnostics, "radar/policy: input", DiagnosticStatus::WARN)
        .unwrap_or_else(|| panic!("no WARN input status: {}", child.log()));
    assert!(
        input.value("failures").is_some_and(|n| n != "0"),
        "{input:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn radar_output_flags_the_fallback_on_nan() {
    let (dir, policy) = lane_policy("radar-out");
    let want = expected(&policy);
    let arg = format!("policy:={}", policy.display());
    let child = spawn_policy(
        radar_test_support::domains::POLICY_RADAR_OUT,
        "radar-out",
        &params(&arg, &[]),
        &[],
    );
    let mut probe = node("probe", &[], radar_test_support::domains::POLICY_RADAR_OUT);
    let obs = probe.publisher(topics::SENSOR_ATTACKED).expect("pub");
    let cmd = probe.subscription(topics::CMD_RAW).expect("sub");
    assert!(obs.wait_for_subscriptions(1, WAIT), "{}", child.log());
    for (step, input, values, fallback) in [(0, INPUT, want, false), (1, NAN_INPUT, FALLBACK, true)]
    {
        let o = observation(step, &input);
        let got = exchange(
            &cmd,
            WAIT,
            || obs.publish(&o).expect("publish"),
            |c: &Command| (c.step == step).then(|| c.clone()),
        );
        let got = got.unwrap_or_else(|| panic!("no answer to step {step}: {}", child.log()));
        assert_eq!((got.values, got.fallback), (vec![values], fallback));
    }
    let _ = std::fs::remove_dir_all(&dir);
}
