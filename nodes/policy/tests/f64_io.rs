//! The policy node in process on loopback (domain 229): `io:=float64_multi_array` drop-in use.

mod common;

use std::time::Duration;

use radar_msgs::std_msgs::Float64MultiArray;
use radar_msgs::topics;

use common::{lane_policy, node, param};

#[test]
fn float64_multi_array_io() {
    let (dir, policy) = lane_policy("test");
    let frozen = radar_policy_runtime::FrozenPolicy::load(&policy).expect("load");
    let p = param;
    let mut args = vec!["--ros-args".to_owned()];
    args.extend(p("policy", &policy.display().to_string()));
    args.extend(p("io", "float64_multi_array"));
    let a = args.clone();
    let h = std::thread::spawn(move || {
        let mut n = node("policy", &a, "229");
        radar_policy_node::run_node(&mut n)
    });
    let mut probe = node("probe", &[], "229");
    let obs = probe
        .publisher_on::<Float64MultiArray>(
            topics::SENSOR_ATTACKED.name(),
            topics::SENSOR_ATTACKED.qos(),
        )
        .expect("pub");
    let cmd = probe
        .subscription_on::<Float64MultiArray>(topics::CMD_RAW.name(), topics::CMD_RAW.qos())
        .expect("sub");
    assert!(obs.wait_for_subscriptions(1, Duration::from_secs(20)));
    assert!(cmd.wait_for_publishers(1, Duration::from_secs(20)));
    let o = [0.3, -0.1, 20.0];
    obs.publish(&Float64MultiArray::vector("obs", o.to_vec()))
        .expect("publish");
    let got = cmd
        .recv_timeout(Duration::from_secs(10))
        .expect("an action");
    let mut want = [0.0];
    frozen.act(&o, &mut want).expect("act");
    assert_eq!(got.data, want.to_vec());
    radar_node_runtime::shutdown::request();
    h.join().expect("thread").expect("clean exit");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The watchdog works in `io:=float64_multi_array` mode too: a stopped input gets the
/// fallback, in real time (it was never armed in this mode).
#[test]
fn float64_multi_array_watchdog_sends_the_fallback() {
    let (dir, policy) = lane_policy("f64wd");
    let p = param;
    let mut args = vec!["--ros-args".to_owned()];
    args.extend(p("policy", &policy.display().to_string()));
    args.extend(p("io", "float64_multi_array"));
    args.extend(p("realtime", "true"));
    args.extend(p("watchdog_timeout_s", "0.1"));
    args.extend(p("fallback", "[0.25]"));
    let h = std::thread::spawn(move || {
        let mut n = node("policy", &args, "228");
        radar_policy_node::run_node(&mut n)
    });
    let mut probe = node("probe", &[], "228");
    let cmd = probe
        .subscription_on::<Float64MultiArray>(topics::CMD_RAW.name(), topics::CMD_RAW.qos())
        .expect("sub");
    let got = cmd.recv_timeout(Duration::from_secs(20));
    radar_node_runtime::shutdown::request();
    h.join().expect("thread").expect("clean exit");
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(got.expect("a fallback action").data, vec![0.25]);
}
