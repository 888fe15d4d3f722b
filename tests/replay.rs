//! `radar launch --record` then `radar replay --policy`: the recorded commands are the frozen
//! policy's actions on the recorded observations, bit for bit.

#![allow(
    clippy::unwrap_used,
    reason = "test helpers: a failed unwrap is a failed test"
)]

mod common;

use std::path::Path;
use std::process::Command;

use common::*;

use radar_bags::{BagWriter, WriterOptions};
use radar_msgs::{PlantState, topics};

const HORIZON: u64 = 200;

/// Replay errors exit 1 with a message, never a panic.
fn fails(o: &std::process::Output, needle: &str) {
    assert_clean_failure(o, 1, needle);
}

fn replay(bag: &Path, policy: &Path, json: &Path) -> serde_json::Value {
    let o = radar(&[
        "replay",
        bag.to_str().unwrap(),
        "--policy",
        policy.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("max_abs_action_diff"), "{out}");
    read_json(json)
}

#[test]
fn launch_record_then_replay_reproduces_the_commands() {
    let bin_dir = build_node_binaries();
    let policy = train_tiny_policy("policy", "1").join("policy.json");
    let other = train_tiny_policy("other", "2").join("policy.json");
    let bag = fresh("bag");
    let o = radar_on(
        radar_test_support::domains::REPLAY_LAUNCH,
        &[
            "launch",
            "--env",
            "lane_keeping",
            "--policy",
            policy.to_str().unwrap(),
            "--attack",
            "random",
            "--corr-len",
            "5",
            "--episodes",
            "2",
            "--seed",
            "9",
            "--bin-dir",
            &bin_dir,
            "--timeout",
            "120",
            "--record",
            bag.to_str().unwrap(),
        ],
    )
    .output()
    .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));

    let o = radar(&["bag", "info", "--json", bag.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let info: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let counts: std::collections::BTreeMap<String, u64> = info["topics"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            (
                t["name"].as_str().unwrap().to_owned(),
                t["message_count"].as_u64().unwrap(),
            )
        })
        .collect();
    for topic in [
        "/radar/sensor/raw",
        "/radar/sensor/attacked",
        "/radar/attack/sensor",
        "/radar/cmd/raw",
        "/radar/cmd/attacked",
        "/radar/attack/actuator",
        "/radar/state",
        "/radar/safety/status",
    ] {
        assert_eq!(
            counts.get(topic),
            Some(&(2 * HORIZON)),
            "{topic}: {counts:?}"
        );
    }
    assert_eq!(counts.get("/radar/episode"), Some(&2), "{counts:?}");

    let same = replay(&bag, &policy, &fresh("same.json"));
    assert_eq!(same["steps"], 2 * HORIZON, "{same}");
    assert_eq!(same["unmatched_observations"], 0, "{same}");
    assert_eq!(same["unmatched_commands"], 0, "{same}");
    assert!(
        same["max_abs_action_diff"].as_f64().unwrap() <= 1e-9,
        "{same}"
    );

    let diff = replay(&bag, &other, &fresh("other.json"));
    assert_eq!(diff["steps"], 2 * HORIZON, "{diff}");
    assert!(
        diff["max_abs_action_diff"].as_f64().unwrap() > 0.0,
        "{diff}"
    );

    // A run that fails still leaves a finished bag; a used bag directory is refused.
    let failed = fresh("failed-bag");
    let launch = |record: &Path, episodes: &str, timeout: &str| {
        radar_on(
            radar_test_support::domains::REPLAY_LAUNCH,
            &[
                "launch",
                "--env",
                "lane_keeping",
                "--policy",
                policy.to_str().unwrap(),
                "--attack",
                "random",
                "--episodes",
                episodes,
                "--bin-dir",
                &bin_dir,
                "--timeout",
                timeout,
                "--record",
                record.to_str().unwrap(),
            ],
        )
        .output()
        .unwrap()
    };
    fails(&launch(&failed, "1000", "2"), "launch:");
    let o = radar(&["bag", "verify", failed.to_str().unwrap()]);
    assert!(
        o.status.success(),
        "{}{}",
        stderr(&o),
        String::from_utf8_lossy(&o.stdout)
    );
    fails(&launch(&bag, "1", "60"), "not empty");

    // Foreign or empty bags are clean errors.
    let empty = fresh("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let p = policy.to_str().unwrap();
    fails(
        &radar(&["replay", empty.to_str().unwrap(), "--policy", p]),
        "not a bag",
    );
    let garbage = fresh("garbage");
    std::fs::create_dir_all(&garbage).unwrap();
    std::fs::write(garbage.join("garbage_0.mcap"), b"not an mcap file at all").unwrap();
    fails(
        &radar(&["replay", garbage.to_str().unwrap(), "--policy", p]),
        "garbage",
    );
    let states = fresh("states");
    let mut w = BagWriter::create(&states, WriterOptions::default()).unwrap();
    w.write(topics::STATE.name(), &PlantState::default(), 1, 1)
        .unwrap();
    w.finish().unwrap();
    fails(
        &radar(&["replay", states.to_str().unwrap(), "--policy", p]),
        "no messages on /radar/sensor/attacked and /radar/cmd/raw",
    );
    // Observations and commands that never pair up: nothing compared is a failure, not a pass.
    let apart = fresh("apart");
    let mut w = BagWriter::create(&apart, WriterOptions::default()).unwrap();
    let obs = radar_msgs::Observation {
        step: 0,
        values: vec![0.0; 3],
        ..radar_msgs::Observation::default()
    };
    w.write(topics::SENSOR_ATTACKED.name(), &obs, 1, 1).unwrap();
    let cmd = radar_msgs::Command {
        step: 5,
        values: vec![0.0],
        ..radar_msgs::Command::default()
    };
    w.write(topics::CMD_RAW.name(), &cmd, 2, 2).unwrap();
    w.finish().unwrap();
    fails(
        &radar(&["replay", apart.to_str().unwrap(), "--policy", p]),
        "compared nothing",
    );
    // Without --policy the bag is published (tests/replay_dds.rs); a bad rate is refused first.
    fails(
        &radar(&["replay", states.to_str().unwrap(), "--rate", "0"]),
        "--rate must be a positive number",
    );
}

#[test]
fn record_stops_on_sigterm_and_on_duration_with_a_finished_bag() {
    let topic_count = |bag: &Path| -> Vec<(String, u64)> {
        let o = radar(&["bag", "info", "--json", bag.to_str().unwrap()]);
        assert!(o.status.success(), "{}", stderr(&o));
        let info: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        info["topics"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| {
                (
                    t["name"].as_str().unwrap().to_owned(),
                    t["message_count"].as_u64().unwrap(),
                )
            })
            .collect()
    };
    let all = fresh("record-all");
    let o = radar_on(
        radar_test_support::domains::REPLAY_RECORD,
        &[
            "record",
            "-o",
            all.to_str().unwrap(),
            "-a",
            "--duration",
            "0.5",
        ],
    )
    .output()
    .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(topic_count(&all).len(), topics::ALL.len());

    let some = fresh("record-some");
    let mut child = radar_on(
        radar_test_support::domains::REPLAY_RECORD,
        &[
            "record",
            "-o",
            some.to_str().unwrap(),
            "/radar/state",
            "/clock",
        ],
    )
    .stderr(std::process::Stdio::null())
    .spawn()
    .unwrap();
    // TERM once the recorder has started (its signal handling is up before it creates the bag;
    // on a loaded machine start-up alone can take longer than a fixed sleep), then a moment.
    let started = std::time::Instant::now();
    while !some.exists() && started.elapsed() < std::time::Duration::from_secs(60) {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    assert!(some.exists(), "the recorder created no bag in 60 s");
    std::thread::sleep(std::time::Duration::from_millis(500));
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    assert!(child.wait().unwrap().success());
    assert_eq!(
        topic_count(&some),
        vec![("/radar/state".to_owned(), 0), ("/clock".to_owned(), 0)]
    );

    fails(
        &radar(&["record", "-o", fresh("x").to_str().unwrap(), "/radar/nope"]),
        "unknown topic /radar/nope",
    );
    fails(
        &radar(&["record", "-o", fresh("y").to_str().unwrap()]),
        "give -a",
    );
}
