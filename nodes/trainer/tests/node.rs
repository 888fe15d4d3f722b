//! The `radar-trainer` node over loopback DDS (its own domain): it publishes one
//! `radar_msgs/TrainingStats` per update on `/radar/training/stats` with the numbers of its own
//! `training.csv`, and its run directory is byte for byte what the library (`radar train`'s
//! front) writes for the same options. Every wait is bounded.

use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

use radar_msgs::{TrainingStats, topics};
use radar_node_runtime::NodeOptions;
use radar_node_runtime::env::loopback_command;
use radar_trainer_node::{Outcome, Params};

const DOMAIN: &str = radar_test_support::domains::TRAINER_NODE;

fn set() -> Vec<String> {
    ["hidden=[32, 32]", "epochs=1", "eval_episodes=1"]
        .map(String::from)
        .to_vec()
}

fn csv_rows(dir: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(dir.join("training.csv"))
        .expect("training.csv")
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect()
}

#[test]
fn the_trainer_node_publishes_every_update_and_writes_what_the_library_writes() {
    let base = std::env::temp_dir().join(format!("radar-trainer-node-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let (node_out, lib_out) = (base.join("node"), base.join("lib"));

    let mut listener = NodeOptions::loopback("stats_listener", DOMAIN)
        .build()
        .expect("node");
    let stats = listener
        .subscription(topics::TRAINING_STATS)
        .expect("subscription");
    let mut trainer = loopback_command(env!("CARGO_BIN_EXE_radar-trainer"), DOMAIN)
        .args([
            "--ros-args",
            "-p",
            "env:=lane_keeping",
            "-p",
            "method:=ppo_lag",
        ])
        .args([
            "-p",
            "steps:=6144",
            "-p",
            "seed:=3",
            "-p",
            "stats_subscribers:=1",
        ])
        .args([
            "-p",
            "set:=['hidden=[32, 32]', 'epochs=1', 'eval_episodes=1']",
        ])
        .arg("-p")
        .arg(format!("out:={}", node_out.display()))
        .stdin(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("radar-trainer starts");
    let mut got: Vec<TrainingStats> = Vec::new();
    let until = Instant::now() + Duration::from_secs(120);
    let status = loop {
        while let Some(s) = stats.take() {
            got.push(s);
        }
        if let Some(status) = trainer.try_wait().expect("wait") {
            break status;
        }
        assert!(
            Instant::now() < until,
            "radar-trainer did not finish in 120 s"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let output = trainer.wait_with_output().expect("output");
    assert!(
        status.success(),
        "radar-trainer failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    // The last samples may still be in flight when the process exits.
    let until = Instant::now() + Duration::from_secs(5);
    while got.len() < 3 && Instant::now() < until {
        if let Some(s) = stats.recv_timeout(Duration::from_millis(100)) {
            got.push(s);
        }
    }
    let rows = csv_rows(&node_out);
    assert_eq!(rows.len(), 3, "three updates of 2048 steps");
    assert_eq!(
        got.iter().map(|s| s.iteration).collect::<Vec<_>>(),
        [1, 2, 3]
    );
    for (s, row) in got.iter().zip(&rows) {
        assert_eq!(s.method, "ppo_lag");
        assert_eq!(s.steps.to_string(), row[1]);
        assert_eq!(s.beta.to_string(), row[5]);
        assert_eq!(s.policy_loss.to_string(), row[7]);
    }

    // The same run through the library, as `radar train` runs it.
    let params = Params {
        env: "lane_keeping".into(),
        method: "ppo_lag".into(),
        steps: 6144,
        seed: 3,
        set: set(),
        out: lib_out.display().to_string(),
        ..Params::default()
    };
    let opts = params.options().expect("options");
    let outcome =
        radar_trainer_node::train(&opts, &|| false, &mut |_| {}, &mut |_| Ok(())).expect("train");
    assert!(matches!(outcome, Outcome::Finished { .. }), "{outcome:?}");
    for file in [
        "policy.json",
        "policy.safetensors",
        "checkpoint/checkpoint.ot",
    ] {
        let a = std::fs::read(node_out.join(file)).expect("node output");
        let b = std::fs::read(lib_out.join(file)).expect("library output");
        assert!(a == b, "{file} differs between the node and the library");
    }
    // The checkpoint's state equal but for the measured wall time; training.csv but for the
    // measured speed.
    let state = |dir: &Path| {
        let text = std::fs::read_to_string(dir.join("checkpoint/checkpoint.json")).expect("state");
        let mut v: serde_json::Value = serde_json::from_str(&text).expect("JSON");
        v["wall_seconds"] = serde_json::Value::Null;
        v
    };
    assert_eq!(state(&node_out), state(&lib_out));
    let strip = |rows: Vec<Vec<String>>| -> Vec<Vec<String>> {
        rows.into_iter()
            .map(|mut r| {
                r[13].clear();
                r
            })
            .collect()
    };
    assert_eq!(strip(rows), strip(csv_rows(&lib_out)));
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn a_trainer_without_a_run_directory_is_a_usage_error_naming_the_parameter() {
    let out = loopback_command(env!("CARGO_BIN_EXE_radar-trainer"), DOMAIN)
        .args(["--ros-args", "-p", "method:=ppo"])
        .stdin(Stdio::null())
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("out"), "{err}");
}

/// The recorded final evaluation (played through the graph's stages into the bag) is exactly
/// the in-process one `Trainer::evaluate` gives without a bag: same summary numbers.
#[test]
fn the_recorded_evaluation_equals_the_in_process_one() {
    let base = std::env::temp_dir().join(format!("radar-trainer-eval-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let run = |name: &str, record: bool| {
        let params = Params {
            env: "lane_keeping".into(),
            method: "ppo".into(),
            steps: 2048,
            seed: 5,
            set: ["hidden=[32, 32]", "epochs=1", "eval_episodes=3"]
                .map(String::from)
                .to_vec(),
            out: base.join(name).display().to_string(),
            record: if record {
                base.join(format!("{name}-bag")).display().to_string()
            } else {
                String::new()
            },
            record_every: 0,
            ..Params::default()
        };
        let opts = params.options().expect("options");
        match radar_trainer_node::train(&opts, &|| false, &mut |_| {}, &mut |_| Ok(()))
            .expect("train")
        {
            Outcome::Finished { summary, .. } => summary,
            other => panic!("{other:?}"),
        }
    };
    let (plain, recorded) = (run("plain", false), run("recorded", true));
    assert_eq!((plain.steps, recorded.steps), (2048, 2048));
    assert_eq!(recorded.nominal_episodes, 3);
    assert_eq!(
        (
            plain.nominal_return_mean,
            plain.nominal_return_std,
            plain.nominal_return_min,
            plain.nominal_cost_mean,
            plain.nominal_per_step_violation_rate,
        ),
        (
            recorded.nominal_return_mean,
            recorded.nominal_return_std,
            recorded.nominal_return_min,
            recorded.nominal_cost_mean,
            recorded.nominal_per_step_violation_rate,
        )
    );
    let _ = std::fs::remove_dir_all(&base);
}
