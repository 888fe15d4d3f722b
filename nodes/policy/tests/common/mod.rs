//! Set-up shared by the policy node's loopback tests.

#![allow(dead_code, reason = "each test binary uses a different subset")]

use std::path::PathBuf;

use radar_envs::Env;
use radar_node_runtime::{Node, NodeOptions};

/// A node in `/radar` on loopback domain `domain`, with `args` after the program name.
pub fn node(name: &str, args: &[String], domain: &str) -> Node {
    let mut argv = vec!["test".to_owned()];
    argv.extend_from_slice(args);
    NodeOptions::loopback(name, domain)
        .namespace("/radar")
        .args(argv)
        .build()
        .expect("node")
}

/// A small linear policy for benchmark `env` in a temporary directory named by `tag`: (the
/// directory, its `policy.json`).
fn linear_policy(env: &str, tag: &str) -> (PathBuf, PathBuf) {
    let dir = std::env::temp_dir().join(format!("radar-policy-{tag}-{}", std::process::id()));
    let env = radar_envs::build_env(env, "").expect("env");
    let policy = radar_policy_runtime::save_linear_test_policy(
        &dir,
        env.spec().kind.as_str(),
        env.spec().obs_dim,
        (&env.spec().action_low, &env.spec().action_high),
        3,
    )
    .expect("policy");
    (dir, policy)
}

/// A small linear lane-keeping policy (see [`linear_policy`]).
pub fn lane_policy(tag: &str) -> (PathBuf, PathBuf) {
    linear_policy("lane_keeping", tag)
}

/// `-p key:=value`.
pub fn param(key: &str, value: &str) -> [String; 2] {
    ["-p".to_owned(), format!("{key}:={value}")]
}

/// A small linear voltage-control policy (several set-points, no steering), as
/// [`lane_policy`].
pub fn voltage_policy(tag: &str) -> (PathBuf, PathBuf) {
    linear_policy("voltage_control", tag)
}

/// The `radar-policy` binary on loopback domain `domain`, with `--ros-args`, `params`
/// (`-p key:=value` each) and `remaps` (`-r from:=to` each); stderr goes to a file read by
/// [`Child::log`]. Killed when dropped.
pub fn spawn_policy(domain: &str, tag: &str, params: &[&str], remaps: &[&str]) -> Child {
    let log = std::env::temp_dir().join(format!("radar-policy-{tag}-{}.log", std::process::id()));
    let mut args = vec!["--ros-args".to_owned()];
    for p in params {
        args.extend(["-p".to_owned(), (*p).to_owned()]);
    }
    for r in remaps {
        args.extend(["-r".to_owned(), (*r).to_owned()]);
    }
    let stderr = std::fs::File::create(&log).expect("log file");
    let process =
        radar_node_runtime::env::loopback_command(env!("CARGO_BIN_EXE_radar-policy"), domain)
            .args(&args)
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .stderr(stderr)
            .spawn()
            .expect("radar-policy starts");
    Child { process, log }
}

/// A node binary under test.
#[derive(Debug)]
pub struct Child {
    process: std::process::Child,
    log: PathBuf,
}

impl Child {
    /// What it logged so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Waits up to `timeout` for it to exit by itself: its exit code and log.
    pub fn exit(mut self, timeout: std::time::Duration) -> (Option<i32>, String) {
        let until = std::time::Instant::now() + timeout;
        while std::time::Instant::now() < until {
            if let Ok(Some(status)) = self.process.try_wait() {
                return (status.code(), self.log());
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        (None, self.log())
    }
}

impl Drop for Child {
    fn drop(&mut self) {
        let _ = self.process.kill();
        let _ = self.process.wait();
        let _ = std::fs::remove_file(&self.log);
    }
}

/// Calls `publish` every 300 ms and takes from `sub` until `pick` accepts a message, for at
/// most `timeout`.
pub fn exchange<M: radar_msgs::RosMessage + 'static, T>(
    sub: &radar_node_runtime::Subscription<M>,
    timeout: std::time::Duration,
    mut publish: impl FnMut(),
    mut pick: impl FnMut(&M) -> Option<T>,
) -> Option<T> {
    let until = std::time::Instant::now() + timeout;
    while std::time::Instant::now() < until {
        publish();
        let round = std::time::Instant::now() + std::time::Duration::from_millis(300);
        while std::time::Instant::now() < round {
            if let Some(m) = sub.recv_timeout(std::time::Duration::from_millis(50))
                && let Some(t) = pick(&m)
            {
                return Some(t);
            }
        }
    }
    None
}
