//! `io:=float64_multi_array` drop-in use, driving the `radar-policy` binary over loopback (two
//! domains of `radar_test_support::domains`). Binaries, not nodes in this process: a node run
//! in process stops on the process-wide shutdown request, which would end the other test's
//! node too.

mod common;

use std::time::Duration;

use radar_msgs::std_msgs::Float64MultiArray;
use radar_msgs::topics;

use common::{exchange, lane_policy, node, spawn_policy};

const WAIT: Duration = Duration::from_secs(20);

#[test]
fn float64_multi_array_io() {
    let (dir, policy) = lane_policy("test");
    let frozen = radar_policy_runtime::FrozenPolicy::load(&policy).expect("load");
    let arg = format!("policy:={}", policy.display());
    let child = spawn_policy(
        radar_test_support::domains::POLICY_F64_IO,
        "f64-io",
        &[&arg, "io:=float64_multi_array"],
        &[],
    );
    let mut probe = node("probe", &[], radar_test_support::domains::POLICY_F64_IO);
    let obs = probe
        .publisher_on::<Float64MultiArray>(
            topics::SENSOR_ATTACKED.name(),
            topics::SENSOR_ATTACKED.qos(),
        )
        .expect("pub");
    let cmd = probe
        .subscription_on::<Float64MultiArray>(topics::CMD_RAW.name(), topics::CMD_RAW.qos())
        .expect("sub");
    assert!(obs.wait_for_subscriptions(1, WAIT), "{}", child.log());
    assert!(cmd.wait_for_publishers(1, WAIT), "{}", child.log());
    let o = [0.3, -0.1, 20.0];
    let input = Float64MultiArray::vector("obs", o.to_vec());
    let got = exchange(
        &cmd,
        WAIT,
        || obs.publish(&input).expect("publish"),
        |a: &Float64MultiArray| Some(a.data.clone()),
    );
    let mut want = [0.0];
    frozen.act(&o, &mut want).expect("act");
    assert_eq!(got, Some(want.to_vec()), "{}", child.log());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The watchdog works in `io:=float64_multi_array` mode too: a stopped input gets the
/// fallback, in real time (it was never armed in this mode).
#[test]
fn float64_multi_array_watchdog_sends_the_fallback() {
    let (dir, policy) = lane_policy("f64wd");
    let arg = format!("policy:={}", policy.display());
    let params = [
        arg.as_str(),
        "io:=float64_multi_array",
        "realtime:=true",
        "watchdog_timeout_s:=0.1",
        "fallback:=[0.25]",
    ];
    let child = spawn_policy(
        radar_test_support::domains::POLICY_F64_WATCHDOG,
        "f64-wd",
        &params,
        &[],
    );
    let mut probe = node(
        "probe",
        &[],
        radar_test_support::domains::POLICY_F64_WATCHDOG,
    );
    let cmd = probe
        .subscription_on::<Float64MultiArray>(topics::CMD_RAW.name(), topics::CMD_RAW.qos())
        .expect("sub");
    let got = cmd.recv_timeout(WAIT);
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(
        got.unwrap_or_else(|| panic!("no fallback action: {}", child.log()))
            .data,
        vec![0.25]
    );
}
