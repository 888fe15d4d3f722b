//! The policy node in process on loopback (its own domain): the real-time watchdog's fallback.

mod common;

use std::time::{Duration, Instant};

use radar_msgs::{Command, Observation, topics};

use common::{lane_policy, node, param};

#[test]
fn watchdog_sends_the_fallback() {
    let (dir, policy) = lane_policy("wd-test");
    let p = param;
    // The watchdog (real time): no observation → fallback commands flagged as such.
    let mut args = vec!["--ros-args".to_owned()];
    args.extend(p("policy", &policy.display().to_string()));
    args.extend(p("realtime", "true"));
    args.extend(p("watchdog_timeout_s", "0.1"));
    args.extend(p("fallback", "[0.25]"));
    let n = node(
        "policy",
        &args,
        radar_test_support::domains::POLICY_WATCHDOG,
    );
    let mut n = n;
    let mut probe = node("probe2", &[], radar_test_support::domains::POLICY_WATCHDOG);
    let cmd = probe.subscription(topics::CMD_RAW).expect("sub");
    let _obs = probe
        .publisher::<Observation>(topics::SENSOR_ATTACKED)
        .expect("pub");
    // run_node blocks; drive it in this thread until a fallback is seen by a helper thread.
    let seen = std::thread::spawn(move || {
        let until = Instant::now() + Duration::from_secs(20);
        while Instant::now() < until {
            if let Some(c) = cmd.recv_timeout(Duration::from_millis(200)) {
                radar_node_runtime::shutdown::request();
                return Some::<Command>(c);
            }
        }
        radar_node_runtime::shutdown::request();
        None
    });
    let _ = radar_policy_node::run_node(&mut n);
    let c = seen.join().expect("thread").expect("a fallback command");
    assert!(c.fallback);
    assert_eq!(c.values, vec![0.25]);
    let _ = std::fs::remove_dir_all(&dir);
}
