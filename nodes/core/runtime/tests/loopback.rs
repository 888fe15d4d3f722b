//! Pub/sub between two of our participants in one process, on loopback only
//! (`ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`), each test on a domain of its own (`radar_test_support::domains`).

use std::time::{Duration, Instant};

use radar_msgs::builtin_interfaces::Time;
use radar_msgs::rosgraph_msgs::Clock;
use radar_msgs::std_msgs::Header;
use radar_msgs::{Observation, SafetyStatus, topics};
use radar_node_runtime::{Node, NodeOptions, RuntimeError, WaitOutcome};
use radar_test_support::domains;

const LIMIT: Duration = Duration::from_secs(20);

fn node(name: &str, ros_args: &[&str], domain: &str) -> Node {
    let mut argv = vec!["test".to_owned()];
    if !ros_args.is_empty() {
        argv.push("--ros-args".to_owned());
        argv.extend(ros_args.iter().map(|s| (*s).to_owned()));
    }
    NodeOptions::new(name)
        .namespace("/radar")
        .args(argv)
        .env([
            ("ROS_DOMAIN_ID", domain.to_owned()),
            ("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST".to_owned()),
        ])
        .handle_signals(false)
        .build()
        .unwrap_or_else(|e| panic!("node {name} on domain {domain}: {e}"))
}

fn observation(step: u32) -> Observation {
    Observation {
        header: Header {
            stamp: Time {
                sec: 12,
                nanosec: 345_678_901,
            },
            frame_id: "f".into(),
        },
        episode: 7,
        step,
        env: "lane_keeping".into(),
        names: vec!["lateral_offset[m]".into(), "heading_error[rad]".into()],
        values: vec![0.125, -3.5e-7],
        attacked: true,
    }
}

/// Calls `send` every 50 ms until `done` returns a value (at most [`LIMIT`]).
fn until<T>(what: &str, mut send: impl FnMut(), mut done: impl FnMut() -> Option<T>) -> T {
    let start = Instant::now();
    while start.elapsed() < LIMIT {
        send();
        let round = Instant::now();
        while round.elapsed() < Duration::from_millis(50) {
            if let Some(v) = done() {
                return v;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    panic!("{what} never came within {LIMIT:?}");
}

#[test]
fn observation_round_trip() {
    let mut a = node("talker", &[], domains::LOOPBACK_TALK);
    let mut b = node("listener", &[], domains::LOOPBACK_TALK);
    let publisher = a.publisher(topics::SENSOR_ATTACKED).unwrap();
    let subscription = b.subscription(topics::SENSOR_ATTACKED).unwrap();
    assert_eq!(publisher.topic(), "/radar/sensor/attacked");
    assert!(
        publisher.wait_for_subscriptions(1, LIMIT),
        "the listener never matched"
    );
    assert!(subscription.wait_for_publishers(1, LIMIT));
    assert_eq!(publisher.subscription_count(), 1);
    assert_eq!(subscription.publisher_count(), 1);
    let got = until(
        "an Observation from talker",
        || publisher.publish(&observation(3)).unwrap(),
        || subscription.recv_timeout(Duration::from_millis(10)),
    );
    assert_eq!(got, observation(3));
    assert!(subscription.received_count() >= 1);
    assert_eq!(subscription.malformed_count(), 0);
    // The node's wait wakes on data.
    publisher.publish(&observation(4)).unwrap();
    let start = Instant::now();
    let mut seen = false;
    while !seen && start.elapsed() < LIMIT {
        if b.wait(Duration::from_millis(200)).unwrap() == WaitOutcome::Ready {
            while let Some(o) = subscription.take() {
                seen |= o.step == 4;
            }
        }
    }
    assert!(seen, "step 4 never came");
}

#[test]
fn latched_topic_reaches_a_late_joiner() {
    let mut a = node("monitor", &[], domains::LOOPBACK_LATE);
    let publisher = a.publisher(topics::SAFETY_STATUS).unwrap();
    let status = SafetyStatus {
        episode: 2,
        step: 9,
        step_cost: 0.5,
        cumulative_cost: 4.0,
        threshold: 3.0,
        violated: true,
        violating_steps: 3,
        stale_nodes: vec!["/radar/policy".into()],
        level: SafetyStatus::VIOLATION,
        ..SafetyStatus::default()
    };
    publisher.publish(&status).unwrap();
    // Joins after the only sample was written.
    let mut b = node("late", &[], domains::LOOPBACK_LATE);
    let subscription = b.subscription(topics::SAFETY_STATUS).unwrap();
    let got = until(
        "the latched SafetyStatus",
        || {},
        || subscription.recv_timeout(Duration::from_millis(10)),
    );
    assert_eq!(got, status);
}

#[test]
fn malformed_samples_are_counted_skipped_and_survived() {
    let mut a = node("garbage", &[], domains::LOOPBACK_MALFORMED);
    let mut b = node("victim", &[], domains::LOOPBACK_MALFORMED);
    let publisher = a.publisher(topics::SENSOR_ATTACKED).unwrap();
    let subscription = b.subscription(topics::SENSOR_ATTACKED).unwrap();
    // A valid header, then 3 bytes: too short for any Observation.
    let garbage = [0x00, 0x01, 0x00, 0x00, 0xde, 0xad, 0xbe];
    let mut good = None;
    until(
        "a malformed sample and then a valid one",
        || {
            publisher.publish_raw(&garbage).unwrap();
            publisher.publish(&observation(5)).unwrap();
        },
        || {
            if let Some(o) = subscription.take() {
                good = Some(o);
            }
            (subscription.malformed_count() > 0 && good.is_some()).then_some(())
        },
    );
    assert_eq!(good, Some(observation(5)));
    assert_eq!(b.malformed_count(), subscription.malformed_count());
    assert!(publisher.publish_raw(&[0x00, 0x00, 0x00, 0x00]).is_err());
}

#[test]
fn remapping_and_sim_time() {
    let mut a = node(
        "sim",
        &["-r", "/radar/sensor/raw:=/radar/sensor/attacked"],
        domains::LOOPBACK_REMAP,
    );
    let mut b = node(
        "policy",
        &["-p", "use_sim_time:=true"],
        domains::LOOPBACK_REMAP,
    );
    assert!(b.use_sim_time());
    let raw = a.publisher(topics::SENSOR_RAW).unwrap();
    assert_eq!(raw.topic(), "/radar/sensor/attacked");
    let clock = a.publisher(topics::CLOCK).unwrap();
    let attacked = b.subscription(topics::SENSOR_ATTACKED).unwrap();
    assert_eq!(b.now(), Time::default(), "no /clock yet");
    let t = Time {
        sec: 100,
        nanosec: 5,
    };
    until(
        "the remapped Observation",
        || raw.publish(&observation(1)).unwrap(),
        || attacked.take(),
    );
    until(
        "the simulated time",
        || clock.publish(&Clock { clock: t.clone() }).unwrap(),
        || (b.now() == t).then_some(()),
    );
}

/// `use_sim_time` follows a best-effort `/clock` writer (`ros2 bag play --clock`, rclcpp's
/// clock publishers): a reliable reader would never match it.
#[test]
fn sim_time_follows_a_best_effort_clock() {
    let mut a = node("bag_player", &[], domains::LOOPBACK_CLOCK);
    let b = node(
        "follower",
        &["-p", "use_sim_time:=true"],
        domains::LOOPBACK_CLOCK,
    );
    let clock = a
        .publisher_on::<Clock>("/clock", radar_msgs::topics::Qos::best_effort(1))
        .unwrap();
    let t = Time {
        sec: 42,
        nanosec: 7,
    };
    until(
        "the simulated time from a best-effort writer",
        || clock.publish(&Clock { clock: t.clone() }).unwrap(),
        || (b.now() == t).then_some(()),
    );
}

#[test]
fn names_parameters_and_stop() {
    let n = node(
        "echo",
        &[
            "-r",
            "__ns:=/other",
            "-r",
            "__node:=renamed",
            "-p",
            "gain:=2",
        ],
        domains::LOOPBACK_NAMES,
    );
    assert_eq!(n.fully_qualified_name(), "/other/renamed");
    assert_eq!(n.domain_id(), domains::id(domains::LOOPBACK_NAMES));
    assert_eq!(
        n.parameters().get("gain"),
        Some(&radar_node_runtime::ParamValue::Integer(2))
    );
    assert_eq!(n.resolve_topic_name("~/x").unwrap(), "/other/renamed/x");
    assert_eq!(n.resolve_topic_name("rel").unwrap(), "/other/rel");
    // The graph's topics (declared under the built-in /radar) move with the namespace; the
    // global ones stay.
    assert_eq!(
        n.resolve_topic_name("/radar/sensor/raw").unwrap(),
        "/other/sensor/raw"
    );
    assert_eq!(n.resolve_topic_name("/clock").unwrap(), "/clock");
    assert!(n.ok());
    n.stop();
    assert!(!n.ok());
    let start = Instant::now();
    assert_eq!(
        n.wait(Duration::from_secs(10)).unwrap(),
        WaitOutcome::Shutdown
    );
    assert!(start.elapsed() < Duration::from_secs(1));
}

#[test]
fn startup_errors_are_usage_errors() {
    let build = |argv: &[&str], env: &[(&str, &str)]| {
        NodeOptions::new("n")
            .args(argv.iter().copied())
            .env(env.iter().copied())
            .handle_signals(false)
            .build()
    };
    let local = [("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")];
    let cases: Vec<(Result<Node, RuntimeError>, &str)> = vec![
        (build(&["p", "--ros-args", "-r"], &local), "`-r`"),
        (
            build(
                &["p", "--ros-args", "--params-file", "/nonexistent.yaml"],
                &local,
            ),
            "/nonexistent.yaml",
        ),
        (build(&["p"], &[("ROS_DOMAIN_ID", "233")]), "ROS_DOMAIN_ID"),
        (
            build(&["p", "--ros-args", "-p", "use_sim_time:=1"], &local),
            "use_sim_time",
        ),
        (
            build(&["p", "--ros-args", "-r", "__node:=bad-name"], &local),
            "bad-name",
        ),
    ];
    for (result, needle) in cases {
        let e = result.expect_err(needle);
        assert_eq!(e.exit_code(), 2, "{e}");
        assert!(e.to_string().contains(needle), "{e} should name {needle}");
    }
}
