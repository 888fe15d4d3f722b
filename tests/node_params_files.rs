//! Parameters files as rclcpp nodes take them: every node's README shows a `--params-file`
//! block that its binary accepts, and the committed `params/` files (benchmark, attacks) are
//! accepted by the nodes they are for. A file a node accepts gets past parameter parsing
//! (a parameter error is exit 2 within a fraction of a second); the trainer's block trains a
//! tiny run to the end. Loopback DDS, on its own domain.

#![allow(
    clippy::unwrap_used,
    reason = "test helpers: a failed unwrap is a failed test"
)]

use radar_node_runtime::env::loopback_command;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

const DOMAIN: &str = radar_test_support::domains::NODE_PARAMS_FILES;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The node binaries sit beside the `radar` binary.
fn binary(name: &str) -> PathBuf {
    Path::new(env!("CARGO_BIN_EXE_radar"))
        .with_file_name(name)
        .to_path_buf()
}

/// The README's block under `## Parameters file`.
fn readme_block(node: &str) -> String {
    let readme = root().join("nodes").join(node).join("README.md");
    let text = std::fs::read_to_string(&readme).unwrap();
    let section = text
        .split("## Parameters file")
        .nth(1)
        .unwrap_or_else(|| panic!("{}: no `## Parameters file` section", readme.display()));
    let block = section
        .split("```yaml\n")
        .nth(1)
        .and_then(|b| b.split("```").next())
        .unwrap_or_else(|| panic!("{}: no yaml block in the section", readme.display()));
    block.to_owned()
}

/// Runs `bin --ros-args --params-file file` (in `cwd`) and waits up to `wait`: `Ok` when it is
/// still running (it got past its parameters; then killed) or exited 0, `Err` with its
/// stderr otherwise.
fn accepts(bin: &str, file: &Path, cwd: &Path, wait: Duration) -> Result<(), String> {
    let mut child = loopback_command(binary(bin), DOMAIN)
        .arg("--ros-args")
        .arg("--params-file")
        .arg(file)
        .current_dir(cwd)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let until = Instant::now() + wait;
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break Some(status);
        }
        if Instant::now() >= until {
            break None;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    if status.is_none() {
        let _ = child.kill();
    }
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    match status {
        Some(s) if !s.success() => Err(format!("{bin} exited with {s}:\n{err}")),
        _ if err.contains("[ERROR]") => Err(format!("{bin} logged an error:\n{err}")),
        _ => Ok(()),
    }
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("radar-params-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn every_node_readme_shows_a_params_file_its_binary_accepts() {
    for (node, bin) in [
        ("sim", "radar-sim"),
        ("sensor_attack", "radar-sensor-attack"),
        ("actuator_attack", "radar-actuator-attack"),
        ("safety_monitor", "radar-safety-monitor"),
    ] {
        let dir = scratch(node);
        let file = dir.join(format!("{node}.yaml"));
        std::fs::write(&file, readme_block(node)).unwrap();
        // The examples name repository files (params/...): run from the checkout.
        accepts(bin, &file, root(), Duration::from_millis(2500))
            .unwrap_or_else(|e| panic!("nodes/{node}/README.md: {e}"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn the_policy_readme_params_file_starts_the_controller() {
    let dir = scratch("policy");
    radar_policy_runtime::save_linear_test_policy(
        dir.join("runs/lane"),
        "lane_keeping",
        3,
        (&[-0.5], &[0.5]),
        1,
    )
    .unwrap();
    let file = dir.join("policy.yaml");
    std::fs::write(&file, readme_block("policy")).unwrap();
    accepts("radar-policy", &file, &dir, Duration::from_millis(2500))
        .unwrap_or_else(|e| panic!("nodes/policy/README.md: {e}"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_trainer_readme_params_file_trains_a_run() {
    let dir = scratch("trainer");
    let file = dir.join("trainer.yaml");
    std::fs::write(&file, readme_block("trainer")).unwrap();
    accepts("radar-trainer", &file, &dir, Duration::from_secs(120))
        .unwrap_or_else(|e| panic!("nodes/trainer/README.md: {e}"));
    let summary = std::fs::read_to_string(dir.join("runs/ppo_lag/summary.json")).unwrap();
    assert!(summary.contains("\"method\": \"ppo_lag\""), "{summary}");
    assert!(summary.contains("\"steps\": 4096"), "{summary}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_committed_params_files_fit_the_nodes() {
    let params = root().join("params");
    for kind in ["none", "random", "bias", "ou"] {
        let file = params.join("attacks").join(format!("{kind}.yaml"));
        // bias probes the victim: it needs the policy (a parameter of its own).
        if kind == "bias" {
            continue;
        }
        for bin in ["radar-sensor-attack", "radar-actuator-attack"] {
            accepts(bin, &file, root(), Duration::from_millis(2000))
                .unwrap_or_else(|e| panic!("params/attacks/{kind}.yaml: {e}"));
        }
    }
    // A benchmark file given to a node as a shared parameters file: its keys are other nodes'
    // (ignored with a warning), not errors.
    accepts(
        "radar-sim",
        &params.join("lane_keeping.yaml"),
        root(),
        Duration::from_millis(2000),
    )
    .unwrap();
    // A misspelled key in the node's own section is still an error naming file and key.
    let dir = scratch("misspelled");
    let file = dir.join("bad.yaml");
    std::fs::write(&file, "/radar/sim:\n  ros__parameters:\n    episdes: 3\n").unwrap();
    let e = accepts("radar-sim", &file, root(), Duration::from_millis(2000)).unwrap_err();
    assert!(e.contains("episdes") && e.contains("bad.yaml"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
