//! `radar replay DIR` (no --policy) publishes a bag over DDS: `radar record` on the same
//! domain captures the same messages per topic (byte for byte, in order), spaced like the
//! original, and a /clock from bag time that never goes back. Own domain id; every wait is
//! bounded.

#![allow(
    clippy::unwrap_used,
    reason = "test helpers: a failed unwrap is a failed test"
)]

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use common::*;

use radar_bags::BagReader;
use radar_msgs::RosMessage as _;
use radar_msgs::rosgraph_msgs::Clock;

/// Each test has its own domain: the tests of this file run in parallel.
const DOMAIN: &str = radar_test_support::domains::REPLAY_DDS;
const LOCKSTEP_DOMAIN: &str = radar_test_support::domains::REPLAY_DDS_LOCKSTEP;
const LOOP_DOMAIN: &str = radar_test_support::domains::REPLAY_DDS_LOOP;

/// The RADAR topics of the sample bag (its /clock is replaced by the player's, and the
/// /radar/sample/* topics have no subscriber in `radar record`).
const TOPICS: [&str; 10] = [
    "/radar/sensor/raw",
    "/radar/sensor/attacked",
    "/radar/attack/sensor",
    "/radar/cmd/raw",
    "/radar/cmd/attacked",
    "/radar/attack/actuator",
    "/radar/state",
    "/radar/safety/status",
    "/radar/episode",
    "/radar/training/stats",
];

/// Per topic, the CDR payloads in log-time order, and the log times.
fn payloads(bag: &Path) -> BTreeMap<String, (Vec<Vec<u8>>, Vec<u64>)> {
    let reader = BagReader::open(bag).unwrap();
    let mut out: BTreeMap<String, (Vec<Vec<u8>>, Vec<u64>)> = BTreeMap::new();
    for m in reader.messages() {
        let m = m.unwrap();
        let e = out.entry(m.topic.to_string()).or_default();
        e.0.push(m.data.clone());
        e.1.push(m.log_time);
    }
    out
}

#[test]
fn replay_publishes_the_bag_and_record_captures_it() {
    let sample = repo("bags/sample");
    let out = fresh("replayed");
    let mut recorder = radar_on(DOMAIN, &["record", "-o", out.to_str().unwrap(), "-a"])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let json = fresh("play.json");
    let mut args = vec![
        "replay",
        sample.as_str(),
        "--wait-for-subscribers",
        "20",
        "--json",
        json.to_str().unwrap(),
        "--topics",
    ];
    args.extend(TOPICS);
    let played = radar_on(DOMAIN, &args).output().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let killed = Command::new("kill")
        .args(["-TERM", &recorder.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    assert!(recorder.wait().unwrap().success());
    assert!(played.status.success(), "{}", stderr(&played));
    let err = stderr(&played);
    assert!(
        !err.contains("no subscriber after"),
        "the recorder never matched: {err}"
    );
    let stdout = String::from_utf8_lossy(&played.stdout);
    assert!(stdout.contains("messages/s"), "{stdout}");
    let report: serde_json::Value = read_json(&json);
    assert_eq!(report["messages"], 200, "{report}");
    assert_eq!(report["passes"], 1, "{report}");

    let original = payloads(Path::new(&sample));
    let got = payloads(&out);
    for topic in TOPICS {
        let (want, want_times) = &original[topic];
        let (have, _) = got
            .get(topic)
            .unwrap_or_else(|| panic!("{topic} not recorded: {:?}", got.keys()));
        assert_eq!(have.len(), want.len(), "{topic}: count");
        assert!(have == want, "{topic}: payloads differ from the bag's");
        assert_eq!(report["topics"][topic], want_times.len(), "{report}");
    }
    assert!(
        !got.keys().any(|t| t.starts_with("/radar/sample")),
        "{:?}",
        got.keys()
    );

    // Original timing (rate 1): the replayed messages span at least the recorded span less
    // the scheduling slack of the first and last message.
    let span = |times: &[u64]| times.last().unwrap() - times.first().unwrap();
    let all_original: Vec<u64> = {
        let mut v: Vec<u64> = TOPICS.iter().flat_map(|t| original[*t].1.clone()).collect();
        v.sort();
        v
    };
    let all_got: Vec<u64> = {
        let mut v: Vec<u64> = TOPICS.iter().flat_map(|t| got[*t].1.clone()).collect();
        v.sort();
        v
    };
    assert!(
        span(&all_got) as f64 >= 0.8 * span(&all_original) as f64,
        "replayed span {} ns, recorded {} ns",
        span(&all_got),
        span(&all_original)
    );

    // /clock: bag time, never backwards, from the first to the last replayed message's time.
    let reader = BagReader::open(&out).unwrap();
    let clocks: Vec<u64> = reader
        .messages_on(&["/clock"])
        .map(|m| m.unwrap().decode::<Clock>().unwrap().clock.as_nanos() as u64)
        .collect();
    assert!(clocks.len() >= 2, "{clocks:?}");
    assert!(clocks.windows(2).all(|w| w[0] <= w[1]), "{clocks:?}");
    assert!(clocks[0] >= all_original[0], "{clocks:?}");
    assert_eq!(*clocks.last().unwrap(), *all_original.last().unwrap());
    assert!(clocks.last() > clocks.first(), "{clocks:?}");
}

#[test]
fn replay_refuses_bad_options_cleanly() {
    let sample = repo("bags/sample");
    assert_clean_failure(
        &radar(&["replay", &sample, "--rate", "0"]),
        1,
        "--rate must be a positive number, got 0",
    );
    assert_clean_failure(
        &radar(&["replay", &sample, "--rate=-2"]),
        1,
        "--rate must be a positive number",
    );
    assert_clean_failure(
        &radar(&["replay", &sample, "--topics", "/radar/nope"]),
        1,
        "--topics /radar/nope: the bag",
    );
    assert_clean_failure(
        &radar(&[
            "replay",
            &sample,
            "--topics",
            "/radar/sample/time",
            "--rate",
            "nan",
        ]),
        1,
        "got NaN",
    );
    // Policy replay and playback options do not mix.
    assert_clean_failure(
        &radar(&["replay", &sample, "--policy", "p.json", "--loop"]),
        2,
        "--loop",
    );
    // A type outside radar_msgs' registry is skipped, with its name; nothing left is an error.
    let foreign = fresh("foreign-type");
    let mut w =
        radar_bags::BagWriter::create(&foreign, radar_bags::WriterOptions::default()).unwrap();
    w.add_topic(radar_bags::TopicSpec {
        name: "/foo".into(),
        type_name: "foo_msgs/msg/Bar".into(),
        schema_encoding: "ros2msg".into(),
        schema_text: "int32 x\n".into(),
        offered_qos_profiles: String::new(),
        type_description_hash: String::new(),
    })
    .unwrap();
    w.write_raw("/foo", "foo_msgs/msg/Bar", &[0, 1, 0, 0, 7, 0, 0, 0], 1, 1)
        .unwrap();
    w.finish().unwrap();
    let o = radar(&["replay", foreign.to_str().unwrap()]);
    assert_clean_failure(&o, 1, "nothing to replay");
    assert!(
        stderr(&o).contains(
            "not replaying /foo: type foo_msgs/msg/Bar is not one of radar_msgs' registry"
        ),
        "{}",
        stderr(&o)
    );
    let missing = fresh("no-such-bag");
    assert_clean_failure(
        &radar(&["replay", missing.to_str().unwrap()]),
        1,
        "no-such-bag",
    );
}

/// Per topic, the (episode, step) keys of the per-step messages, in log-time order.
fn step_keys(bag: &Path, topic: &str) -> Vec<(u32, u32)> {
    use radar_msgs::{Command, Observation, Perturbation, PlantState, SafetyStatus};
    let reader = BagReader::open(bag).unwrap();
    reader
        .messages_on(&[topic])
        .map(|m| {
            let m = m.unwrap();
            match &*m.type_name {
                "radar_msgs/msg/Observation" => {
                    let o: Observation = m.decode().unwrap();
                    (o.episode, o.step)
                }
                "radar_msgs/msg/Command" => {
                    let c: Command = m.decode().unwrap();
                    (c.episode, c.step)
                }
                "radar_msgs/msg/Perturbation" => {
                    let p: Perturbation = m.decode().unwrap();
                    (p.episode, p.step)
                }
                "radar_msgs/msg/PlantState" => {
                    let s: PlantState = m.decode().unwrap();
                    (s.episode, s.step)
                }
                "radar_msgs/msg/SafetyStatus" => {
                    let s: SafetyStatus = m.decode().unwrap();
                    (s.episode, s.step)
                }
                t => panic!("{topic}: unexpected type {t}"),
            }
        })
        .collect()
}

/// The recorder keeps up with a lockstep graph (≈1 000+ steps/s): every step of every
/// episode is in the bag exactly once on each per-step topic. Then the bag, replayed at its
/// original rate, reaches `radar record` complete again.
#[test]
fn lockstep_launch_record_drops_nothing_and_replays_complete() {
    const EPISODES: u32 = 5;
    const HORIZON: u32 = 200;
    const STEP_TOPICS: [&str; 8] = [
        "/radar/sensor/raw",
        "/radar/sensor/attacked",
        "/radar/attack/sensor",
        "/radar/cmd/raw",
        "/radar/cmd/attacked",
        "/radar/attack/actuator",
        "/radar/state",
        "/radar/safety/status",
    ];
    let bin_dir = build_node_binaries();
    let policy = train_tiny_policy("nodrop-policy", "4").join("policy.json");
    let bag = fresh("nodrop-bag");
    let episodes = EPISODES.to_string();
    let mut launch = radar_on(
        LOCKSTEP_DOMAIN,
        &[
            "launch",
            "--env",
            "lane_keeping",
            "--policy",
            policy.to_str().unwrap(),
            "--attack",
            "ou",
            "--episodes",
            &episodes,
            "--seed",
            "2",
            "--bin-dir",
            &bin_dir,
            "--timeout",
            "120",
            "--record",
            bag.to_str().unwrap(),
        ],
    );
    let o = launch.output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let every: Vec<(u32, u32)> = (0..EPISODES)
        .flat_map(|e| (0..HORIZON).map(move |k| (e, k)))
        .collect();
    for topic in STEP_TOPICS {
        let mut keys = step_keys(&bag, topic);
        keys.sort_unstable();
        assert_eq!(keys, every, "{topic}: not every step exactly once");
    }

    let again = fresh("nodrop-replayed");
    let mut recorder = radar_on(
        LOCKSTEP_DOMAIN,
        &["record", "-o", again.to_str().unwrap(), "-a"],
    )
    .stderr(Stdio::null())
    .spawn()
    .unwrap();
    let mut args = vec![
        "replay",
        bag.to_str().unwrap(),
        "--wait-for-subscribers",
        "20",
        "-q",
        "--topics",
    ];
    args.extend(STEP_TOPICS);
    let played = radar_on(LOCKSTEP_DOMAIN, &args).output().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let killed = Command::new("kill")
        .args(["-TERM", &recorder.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    assert!(recorder.wait().unwrap().success());
    assert!(played.status.success(), "{}", stderr(&played));
    for topic in STEP_TOPICS {
        assert_eq!(
            step_keys(&again, topic),
            step_keys(&bag, topic),
            "{topic}: the replayed run differs"
        );
    }
}

/// `--loop` plays the bag again and again until SIGINT, which stops it cleanly with its report;
/// /clock keeps going forward across passes.
#[test]
fn replay_loops_until_interrupted() {
    let sample = repo("bags/sample");
    let json = fresh("loop.json");
    let out = fresh("looped");
    let mut recorder = radar_on(
        LOOP_DOMAIN,
        &[
            "record",
            "-o",
            out.to_str().unwrap(),
            "/radar/state",
            "/clock",
        ],
    )
    .stderr(Stdio::null())
    .spawn()
    .unwrap();
    let mut player = radar_on(
        LOOP_DOMAIN,
        &[
            "replay",
            sample.as_str(),
            "--loop",
            "--rate",
            "2",
            "--topics",
            "/radar/state",
            "--wait-for-subscribers",
            "20",
            "--json",
            json.to_str().unwrap(),
        ],
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    // Three seconds of play: the 0.19 s bag at rate 2 makes many passes meanwhile.
    for _ in 0..15 {
        std::thread::sleep(Duration::from_millis(200));
        assert!(
            player.try_wait().unwrap().is_none(),
            "--loop ended by itself"
        );
    }
    let sent = Command::new("kill")
        .args(["-INT", &player.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let o = player.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stderr(&o).contains("panicked"), "{}", stderr(&o));
    std::thread::sleep(Duration::from_millis(300));
    let killed = Command::new("kill")
        .args(["-TERM", &recorder.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    assert!(recorder.wait().unwrap().success());
    let report: serde_json::Value = read_json(&json);
    let passes = report["passes"].as_u64().unwrap();
    assert!(passes >= 2, "{report}");
    let states = report["topics"]["/radar/state"].as_u64().unwrap();
    assert!(
        states >= 20 * passes && states <= 20 * (passes + 1),
        "{report}"
    );
    let reader = BagReader::open(&out).unwrap();
    let clocks: Vec<i64> = reader
        .messages_on(&["/clock"])
        .map(|m| m.unwrap().decode::<Clock>().unwrap().clock.as_nanos())
        .collect();
    assert!(clocks.windows(2).all(|w| w[0] <= w[1]), "{clocks:?}");
    let duration = 190_015_000; // the sample bag's
    assert!(
        clocks.last().unwrap() - clocks.first().unwrap() > duration,
        "the clock went on past one pass: {clocks:?}"
    );
}

/// `radar record -o BAG /radar/state` on `domain`, and a loopback node whose `/radar/state`
/// publisher the recorder has matched: (recorder, node, publisher).
fn record_states(
    domain: &str,
    bag: &Path,
) -> (
    std::process::Child,
    radar_node_runtime::Node,
    radar_node_runtime::Publisher<radar_msgs::PlantState>,
) {
    let child = radar_on(
        domain,
        &["record", "-o", bag.to_str().unwrap(), "/radar/state"],
    )
    .stderr(Stdio::null())
    .spawn()
    .unwrap();
    let mut node = radar_node_runtime::NodeOptions::loopback("state_publisher", domain)
        .build()
        .unwrap();
    let publisher = node.publisher(radar_msgs::topics::STATE).unwrap();
    let started = std::time::Instant::now();
    while publisher.subscription_count() == 0 {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "radar record never matched"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    (child, node, publisher)
}

/// The (episode, step) of every `/radar/state` message of `bag`, in order.
fn recorded_steps(bag: &Path) -> Vec<(u32, u32)> {
    BagReader::open(bag)
        .unwrap()
        .messages()
        .map(|m| {
            let s = radar_msgs::PlantState::from_cdr(&m.unwrap().data).unwrap();
            (s.episode, s.step)
        })
        .collect()
}

/// `radar record` writes each step of a per-step topic once: a lockstep sim re-sends a late
/// step and the stages answer it again, and the re-sends are not new data.
#[test]
fn record_writes_a_re_sent_step_once() {
    use radar_msgs::PlantState;
    let bag = fresh("record-dedup");
    let (mut child, _node, publisher) =
        record_states(radar_test_support::domains::REPLAY_DDS_STATES, &bag);
    for (episode, step) in [
        (0, 0),
        (0, 0),
        (0, 1),
        (0, 1),
        (0, 1),
        (0, 2),
        (1, 0),
        (1, 0),
    ] {
        let state = PlantState {
            episode,
            step,
            ..PlantState::default()
        };
        publisher.publish(&state).unwrap();
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(500));
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    assert!(child.wait().unwrap().success());
    assert_eq!(recorded_steps(&bag), [(0, 0), (0, 1), (0, 2), (1, 0)]);
}

/// `radar record` killed with SIGKILL at a random moment loses at most its last chunk, which
/// it closes once a second (`--max-chunk-age`): the recovered bag holds every step published
/// up to about a second before the kill, in order, with no gap.
#[test]
fn a_killed_recorder_keeps_all_but_its_last_second() {
    use radar_msgs::PlantState;
    let bag = fresh("record-kill9");
    let (mut child, _node, publisher) =
        record_states(radar_test_support::domains::REPLAY_DDS_STATES_2, &bag);
    // A random kill time in [2, 4) s, from the clock (printed, to rerun a failure by hand).
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .subsec_nanos();
    let kill_after = Duration::from_millis(2000 + u64::from(nanos % 2000));
    eprintln!("killing radar record after {kill_after:?}");
    let t0 = std::time::Instant::now();
    let mut sent_at = Vec::new();
    let mut step = 0u32;
    while t0.elapsed() < kill_after {
        let state = PlantState {
            step,
            ..PlantState::default()
        };
        publisher.publish(&state).unwrap();
        sent_at.push(t0.elapsed());
        step += 1;
        std::thread::sleep(Duration::from_millis(10));
    }
    child.kill().unwrap();
    let _ = child.wait();
    let report = radar_bags::recover(&bag).unwrap();
    let steps: Vec<u32> = recorded_steps(&bag).into_iter().map(|(_, k)| k).collect();
    assert_eq!(
        steps,
        (0..steps.len() as u32).collect::<Vec<_>>(),
        "{report}"
    );
    // Everything sent up to 1.5 s before the kill (1 s chunk age + a drain cycle + slack).
    let must = sent_at
        .iter()
        .filter(|&&t| t + Duration::from_millis(1500) < kill_after)
        .count();
    assert!(
        steps.len() >= must,
        "recovered {} of {} steps; all sent up to 1.5 s before the kill ({must}) must survive",
        steps.len(),
        sent_at.len()
    );
}
