//! The safety monitor watches every stage, not only the sim: a policy that stops answering
//! the sim's observations is named in a FAULT on `/radar/safety/status` within the stale
//! timeout. The `radar-safety-monitor` binary over loopback DDS (its own domain); every wait
//! bounded.

use std::process::Stdio;
use std::time::{Duration, Instant};

use radar_msgs::{Command, Observation, Perturbation, SafetyStatus, topics};
use radar_node_runtime::NodeOptions;
use radar_node_runtime::env::loopback_command;

const DOMAIN: &str = radar_test_support::domains::MONITOR_LIVENESS;

#[test]
fn a_policy_that_stops_answering_is_named_stale() {
    let mut monitor = loopback_command(env!("CARGO_BIN_EXE_radar-safety-monitor"), DOMAIN)
        .args(["--ros-args", "-p", "stale_timeout_s:=0.3"])
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("radar-safety-monitor starts");
    let mut node = NodeOptions::loopback("graph_stand_in", DOMAIN)
        .build()
        .expect("node");
    let status = node.subscription(topics::SAFETY_STATUS).expect("status");
    let obs = node.publisher(topics::SENSOR_RAW).expect("obs");
    let sensor = node.publisher(topics::ATTACK_SENSOR).expect("sensor");
    let policy = node.publisher(topics::CMD_RAW).expect("policy");
    let actuator = node.publisher(topics::ATTACK_ACTUATOR).expect("actuator");
    let started = Instant::now();
    while obs.subscription_count() == 0 || policy.subscription_count() == 0 {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "the monitor never matched"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let at = |step| Observation {
        step,
        ..Observation::default()
    };
    // Steps 0..5 answered by every stage; step 5 only by the sensor attack: the policy died.
    for step in 0..6 {
        obs.publish(&at(step)).expect("publish");
        sensor
            .publish(&Perturbation {
                step,
                ..Perturbation::default()
            })
            .expect("publish");
        if step < 5 {
            policy
                .publish(&Command {
                    step,
                    ..Command::default()
                })
                .expect("publish");
            actuator
                .publish(&Perturbation {
                    step,
                    ..Perturbation::default()
                })
                .expect("publish");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut fault: Option<SafetyStatus> = None;
    let until = Instant::now() + Duration::from_secs(10);
    while fault.is_none() && Instant::now() < until {
        if let Some(s) = status.recv_timeout(Duration::from_millis(100))
            && s.level == SafetyStatus::FAULT
        {
            fault = Some(s);
        }
    }
    let _ = monitor.kill();
    let _ = monitor.wait();
    let fault = fault.expect("no FAULT status within 10 s of the policy falling silent");
    assert_eq!(fault.stale_nodes, ["policy"], "{fault:?}");
}
