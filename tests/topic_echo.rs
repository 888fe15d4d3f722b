//! `radar topic echo` receives what a node publishes over real DDS on loopback, and
//! `radar topic list` sees the publisher. Own domain id; every wait is bounded.

#![allow(
    clippy::unwrap_used,
    reason = "test helpers: a failed unwrap is a failed test"
)]

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use radar_msgs::{Perturbation, topics};
use radar_node_runtime::NodeOptions;

const DOMAIN: &str = radar_test_support::domains::TOPIC_ECHO;

fn dds_env() -> [(&'static str, &'static str); 2] {
    [
        ("ROS_DOMAIN_ID", DOMAIN),
        ("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"),
    ]
}

#[test]
fn topic_echo_and_list_see_a_live_publisher() {
    let mut node = NodeOptions::new("topic_echo_test_publisher")
        .args(["test"])
        .env(dds_env())
        .handle_signals(false)
        .build()
        .unwrap();
    let publisher = node.publisher(topics::ATTACK_ACTUATOR).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_radar"))
        .args([
            "topic",
            "echo",
            "/radar/attack/actuator",
            "-n",
            "2",
            "--timeout",
            "30",
        ])
        .envs(dds_env())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let mut step = 0;
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        assert!(
            started.elapsed() < Duration::from_secs(45),
            "radar topic echo never received two Perturbations on /radar/attack/actuator"
        );
        let msg = Perturbation {
            step,
            target: "actuator".into(),
            kind: "ou".into(),
            epsilon: 0.1,
            values: vec![0.05],
            ..Perturbation::default()
        };
        publisher.publish(&msg).unwrap();
        step += 1;
        std::thread::sleep(Duration::from_millis(50));
    };
    let out = child.wait_with_output().unwrap();
    assert!(status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2);
    for l in &lines {
        assert_eq!(l["type"], "radar_msgs/msg/Perturbation");
        assert_eq!(l["message"]["kind"], "ou");
        assert_eq!(l["message"]["values"][0], 0.05);
    }
    let list = Command::new(env!("CARGO_BIN_EXE_radar"))
        .args(["topic", "list", "--wait", "3"])
        .envs(dds_env())
        .output()
        .unwrap();
    assert!(
        list.status.success(),
        "{}",
        String::from_utf8_lossy(&list.stderr)
    );
    let text = String::from_utf8_lossy(&list.stdout);
    let line = text
        .lines()
        .find(|l| l.starts_with("/radar/attack/actuator"))
        .unwrap();
    assert!(line.contains("[1 publisher(s)]"), "{text}");
}

#[test]
fn topic_echo_of_an_unknown_topic_needs_a_type() {
    let out = Command::new(env!("CARGO_BIN_EXE_radar"))
        .args(["topic", "echo", "/elsewhere/x"])
        .envs(dds_env())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("give its type with --type"));
}

#[test]
fn topic_echo_of_a_type_outside_the_registry_is_an_error_naming_it() {
    let out = Command::new(env!("CARGO_BIN_EXE_radar"))
        .args([
            "topic",
            "echo",
            "/elsewhere/x",
            "--type",
            "geometry_msgs/msg/Twist",
        ])
        .envs(dds_env())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("cannot decode type `geometry_msgs/msg/Twist`")
            && err.contains("std_msgs/msg/Float64MultiArray"),
        "{err}"
    );
}
