//! `radar launch` supervises its five node processes: SIGTERM or SIGINT to the launcher stops
//! every node and finishes the bag of `--record`; SIGKILL of the launcher (no chance to clean
//! up) still leaves no node running, because each node watches the pipe the launcher holds on
//! its stdin. Real processes, real DDS on loopback; own domain per test; every wait bounded.

#![allow(
    clippy::unwrap_used,
    reason = "test helpers: a failed unwrap is a failed test"
)]

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::*;
use radar_envs::Env as _;

/// The pids whose parent is `pid` (from /proc).
fn children_of(pid: u32) -> Vec<u32> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Some(child) = entry
            .file_name()
            .to_str()
            .and_then(|n| n.parse::<u32>().ok())
        else {
            continue;
        };
        if let Some((ppid, _)) = stat(child)
            && ppid == pid
        {
            out.push(child);
        }
    }
    out
}

/// (parent pid, state letter) of a live process, `None` once it is gone.
fn stat(pid: u32) -> Option<(u32, char)> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // "pid (comm) S ppid ...": comm may hold spaces, so split after the last ')'.
    let rest = &s[s.rfind(')')? + 2..];
    let mut fields = rest.split_whitespace();
    let state = fields.next()?.chars().next()?;
    let ppid = fields.next()?.parse().ok()?;
    Some((ppid, state))
}

/// True while `pid` runs (a zombie waiting for a reaper has stopped running).
fn running(pid: u32) -> bool {
    stat(pid).is_some_and(|(_, state)| state != 'Z' && state != 'X')
}

fn policy(dir: &Path) -> PathBuf {
    let env = radar_envs::build_env("lane_keeping", "").unwrap();
    let spec = env.spec();
    radar_policy_runtime::save_linear_test_policy(
        dir,
        spec.kind.as_str(),
        spec.obs_dim,
        (&spec.action_low, &spec.action_high),
        3,
    )
    .unwrap()
}

/// Starts a long real-time `radar launch` (recording into `bag`) and waits until its five
/// nodes run; returns the launcher and the nodes' pids.
fn start(domain: &str, name: &str, bag: &Path) -> (Child, Vec<u32>) {
    let bins = build_node_binaries();
    let dir = fresh(name);
    let policy = policy(&dir.join("policy"));
    let child = radar_on(
        domain,
        &[
            "launch",
            "--env",
            "lane_keeping",
            "--policy",
            policy.to_str().unwrap(),
            "--attack",
            "none",
            "--realtime",
            "--episodes",
            "50",
            "--bin-dir",
            &bins,
            "--timeout",
            "300",
            "--record",
            bag.to_str().unwrap(),
        ],
    )
    .stdout(Stdio::null())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    let mut child = child;
    let started = Instant::now();
    loop {
        if let Some(st) = child.try_wait().unwrap() {
            let mut err = String::new();
            std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
            panic!("radar launch exited early ({st}): {err}");
        }
        let nodes = children_of(child.id());
        if nodes.len() == 5 {
            // The sim starts last; give the graph a moment to run (and record) a few steps.
            std::thread::sleep(Duration::from_secs(2));
            return (child, nodes);
        }
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "radar launch did not start its five nodes (has {nodes:?})"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn signal(pid: u32, sig: &str) {
    let ok = Command::new("kill")
        .args([&format!("-{sig}"), &pid.to_string()])
        .status()
        .unwrap();
    assert!(ok.success());
}

/// SIGKILL to each of `pids` that still runs (clean-up of a failed test).
fn kill_all(pids: &[u32]) {
    for &p in pids {
        let _ = Command::new("kill")
            .args(["-KILL", &p.to_string()])
            .status();
    }
}

/// Waits until none of `pids` runs; panics naming the survivors after 20 s.
fn assert_all_stop(pids: &[u32], what: &str) {
    let started = Instant::now();
    loop {
        let left: Vec<u32> = pids.iter().copied().filter(|&p| running(p)).collect();
        if left.is_empty() {
            return;
        }
        if started.elapsed() > Duration::from_secs(20) {
            kill_all(&left);
            panic!("{what}: nodes {left:?} still running 20 s later");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn stops_everything_on(sig: &str, domain: &str) {
    let bag = fresh(&format!("supervise-{sig}-bag"));
    let (mut launcher, nodes) = start(domain, &format!("supervise-{sig}"), &bag);
    signal(launcher.id(), sig);
    let started = Instant::now();
    let status = loop {
        if let Some(st) = launcher.try_wait().unwrap() {
            break st;
        }
        if started.elapsed() > Duration::from_secs(20) {
            let _ = launcher.kill();
            kill_all(&nodes);
            panic!("radar launch did not exit 20 s after SIG{sig}");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut err = String::new();
    std::io::Read::read_to_string(&mut launcher.stderr.take().unwrap(), &mut err).unwrap();
    assert_all_stop(&nodes, &format!("after SIG{sig} to radar launch"));
    assert!(!status.success(), "an interrupted run is not a success");
    assert!(err.contains("interrupted"), "{err}");
    // The bag was finished: it opens, and it holds what the graph sent before the signal.
    let reader = radar_bags::BagReader::open(&bag).unwrap();
    let n = reader.messages().filter(|m| m.is_ok()).count();
    assert!(n > 0, "the recording of an interrupted launch is empty");
}

#[test]
fn sigterm_to_launch_stops_every_node_and_finishes_the_bag() {
    stops_everything_on("TERM", radar_test_support::domains::SUPERVISE_TERM);
}

#[test]
fn sigint_to_launch_stops_every_node_and_finishes_the_bag() {
    stops_everything_on("INT", radar_test_support::domains::SUPERVISE_INT);
}

#[test]
fn sigkill_of_launch_leaves_no_node_running() {
    let bag = fresh("supervise-KILL-bag");
    let (mut launcher, nodes) = start(
        radar_test_support::domains::SUPERVISE_KILL,
        "supervise-KILL",
        &bag,
    );
    signal(launcher.id(), "KILL");
    let _ = launcher.wait();
    assert_all_stop(&nodes, "after SIGKILL of radar launch");
}
