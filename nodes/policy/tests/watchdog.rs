//! The policy node in process on loopback (domain 230): the real-time watchdog's fallback.

use std::time::{Duration, Instant};

use radar_envs::Env;
use radar_msgs::{Command, Observation, topics};
use radar_node_runtime::{Node, NodeOptions};

fn node(name: &str, args: &[String], domain: &str) -> Node {
    let mut argv = vec!["test".to_owned()];
    argv.extend_from_slice(args);
    NodeOptions::loopback(name, domain)
        .namespace("/radar")
        .args(argv)
        .build()
        .expect("node")
}

#[test]
fn watchdog_sends_the_fallback() {
    let dir = std::env::temp_dir().join(format!("radar-policy-wd-test-{}", std::process::id()));
    let env = radar_envs::build_env("lane_keeping", "").expect("env");
    let policy = radar_policy_runtime::save_linear_test_policy(
        &dir,
        env.spec().kind.as_str(),
        env.spec().obs_dim,
        (&env.spec().action_low, &env.spec().action_high),
        3,
    )
    .expect("policy");
    let p = |k: &str, v: &str| ["-p".to_owned(), format!("{k}:={v}")];
    // The watchdog (real time): no observation → fallback commands flagged as such.
    let mut args = vec!["--ros-args".to_owned()];
    args.extend(p("policy", &policy.display().to_string()));
    args.extend(p("realtime", "true"));
    args.extend(p("watchdog_timeout_s", "0.1"));
    args.extend(p("fallback", "[0.25]"));
    let n = node("policy", &args, "230");
    let mut n = n;
    let mut probe = node("probe2", &[], "230");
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
