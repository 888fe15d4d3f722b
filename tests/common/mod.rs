//! Helpers shared by the end-to-end tests that run the built `radar` binary.

#![allow(
    dead_code,
    reason = "each test binary uses a different subset of these helpers"
)]
#![allow(
    clippy::unwrap_used,
    reason = "test helpers: a failed unwrap is a failed test"
)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs the built `radar` binary.
pub fn radar(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_radar"))
        .args(args)
        .output()
        .expect("the radar binary runs")
}

/// The built `radar` binary with `args`, on the loopback interface of DDS domain `domain`.
pub fn radar_on(domain: &str, args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_radar"));
    c.args(args)
        .env("ROS_DOMAIN_ID", domain)
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env_remove("ROS_LOCALHOST_ONLY");
    c
}

/// A path inside this test process's own temporary directory.
pub fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("radar-cli-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// Like [`tmp`], with whatever was there removed.
pub fn fresh(name: &str) -> PathBuf {
    let p = tmp(name);
    let _ = std::fs::remove_dir_all(&p);
    let _ = std::fs::remove_file(&p);
    p
}

/// A file or directory of the repository.
pub fn repo(rel: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(rel)
        .display()
        .to_string()
}

/// A JSON file (a `--json` report, a run's `summary.json`) as a value.
pub fn read_json(path: impl AsRef<Path>) -> serde_json::Value {
    let path = path.as_ref();
    let text =
        std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// `radar policy builtin --env ENV --out DIR` (the tuned controller as a frozen policy), which
/// must succeed; returns DIR's `policy.json`.
pub fn builtin_policy(env: &str, dir: &Path) -> PathBuf {
    let o = radar(&[
        "policy",
        "builtin",
        "--env",
        env,
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    dir.join("policy.json")
}

/// The process's standard error as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A failure must be an error message and exit code, never a panic.
pub fn assert_clean_failure(o: &Output, code: i32, needle: &str) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(code), "stderr: {err}");
    assert!(
        !err.contains("panicked"),
        "panic instead of an error: {err}"
    );
    assert!(err.contains(needle), "expected `{needle}` in: {err}");
}

/// A tiny lane-keeping PPO policy (one update, 16 hidden units) trained into `fresh(name)`;
/// returns the run directory.
pub fn train_tiny_policy(name: &str, seed: &str) -> PathBuf {
    let run = fresh(name);
    let o = radar(&[
        "train",
        "--env",
        "lane_keeping",
        "--method",
        "ppo",
        "--steps",
        "2048",
        "--seed",
        seed,
        "-p",
        "hidden=[16]",
        "-p",
        "epochs=1",
        "-p",
        "eval_episodes=1",
        "--quiet",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    run
}

/// Builds the five node binaries next to the `radar` binary (for `radar launch`); returns
/// their directory.
pub fn build_node_binaries() -> String {
    // Through the shared helper: without the variables cargo sets for this test process,
    // which would otherwise rebuild the workspace under running tests (see its docs).
    let built = radar_test_support::workspace_build(env!("CARGO"), &[])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(
        built.status.success(),
        "{}",
        String::from_utf8_lossy(&built.stderr)
    );
    Path::new(env!("CARGO_BIN_EXE_radar"))
        .parent()
        .unwrap()
        .display()
        .to_string()
}
