//! The real-time sim fails safe when its controller dies: after `command_timeout_s` without an
//! attacked command it holds the fallback (the centre of the action range) instead of the last
//! command; and with `publish_clock:=false` it leaves `/clock` to another clock. The
//! `radar-sim` binary over loopback DDS (its own domain); every wait bounded.

use std::process::Stdio;
use std::time::{Duration, Instant};

use radar_msgs::{Command, PlantState, topics};
use radar_node_runtime::NodeOptions;
use radar_node_runtime::env::loopback_command;

const DOMAIN: &str = radar_test_support::domains::SIM_COMMAND_TIMEOUT;

#[test]
fn a_silent_controller_gets_the_fallback_not_its_last_command() {
    let mut sim = loopback_command(env!("CARGO_BIN_EXE_radar-sim"), DOMAIN)
        .args([
            "--ros-args",
            "-p",
            "realtime:=true",
            "-p",
            "speedup:=2.0",
            "-p",
            "command_timeout_s:=0.3",
            "-p",
            "publish_clock:=false",
        ])
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("radar-sim starts");
    let mut node = NodeOptions::loopback("dying_controller", DOMAIN)
        .build()
        .expect("node");
    let _obs = node.subscription(topics::SENSOR_RAW).expect("obs");
    let states = node.subscription(topics::STATE).expect("states");
    let clock = node
        .subscription_on::<radar_msgs::rosgraph_msgs::Clock>("/clock", topics::CLOCK_READER_QOS)
        .expect("clock");
    let cmd = node.publisher(topics::CMD_ATTACKED).expect("cmd");
    let started = Instant::now();
    // Steer hard for 1.5 s of wall clock, then fall silent (the controller died).
    let mut deltas: Vec<(Duration, f64)> = Vec::new();
    let mut done = false;
    while !done && started.elapsed() < Duration::from_secs(30) {
        if started.elapsed() < Duration::from_millis(1500) {
            let c = Command {
                values: vec![0.4],
                ..Command::default()
            };
            cmd.publish(&c).expect("publish");
        }
        while let Some(s) = states.take() {
            let s: PlantState = s;
            // State order: e_y, e_psi, v_x, v_y, r, delta.
            deltas.push((started.elapsed(), s.values[5]));
            done |= s.truncated;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    // publish_clock:=false: another clock drives the graph, the sim sends none.
    assert_eq!(clock.publisher_count(), 0, "the sim published /clock");
    assert!(clock.take().is_none(), "a /clock message arrived");
    let _ = sim.kill();
    let _ = sim.wait();
    assert!(
        done,
        "the real-time episode did not finish ({} states)",
        deltas.len()
    );
    let steered = deltas
        .iter()
        .filter(|(t, _)| *t < Duration::from_millis(1500))
        .map(|(_, d)| *d)
        .fold(0.0f64, f64::max);
    assert!(
        steered > 0.3,
        "the command was applied while it came: max delta {steered}"
    );
    let last = deltas.last().expect("states").1;
    assert!(
        last.abs() < 0.02,
        "seconds after the controller fell silent the wheel should be back at the fallback \
         (0 rad), not held at the last command: delta = {last}"
    );
}
