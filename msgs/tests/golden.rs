//! Byte-exactness against rosbags: `tests/data/cdr/*.cdr` were made by rosbags from
//! `tests/data/samples.json` (see `tests/data/generate.py`). We encode the same samples and
//! compare bytes exactly, and decode the files (little and big endian) back.

use std::path::{Path, PathBuf};

use radar_msgs::ackermann_msgs::{AckermannDrive, AckermannDriveStamped};
use radar_msgs::builtin_interfaces::Time;
use radar_msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
use radar_msgs::rosgraph_msgs::Clock;
use radar_msgs::std_msgs::{Float64MultiArray, Header, MultiArrayDimension, MultiArrayLayout};
use radar_msgs::topics::{self, Durability, History, Qos, Reliability};
use radar_msgs::*;
use serde_json::Value;

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data")
}

fn samples() -> serde_json::Map<String, Value> {
    let text = std::fs::read_to_string(data_dir().join("samples.json")).expect("samples.json");
    match serde_json::from_str(&text).expect("samples.json is JSON") {
        Value::Object(map) => map,
        _ => panic!("samples.json is an object"),
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Checks every sample of `M`; returns how many there were.
fn check<M: RosMessage + PartialEq>(samples: &serde_json::Map<String, Value>) -> usize {
    let short = M::TYPE_NAME
        .rsplit('/')
        .next()
        .expect("type name has a slash");
    let list = samples[M::TYPE_NAME].as_array().expect("a list of samples");
    assert!(!list.is_empty(), "{} has no samples", M::TYPE_NAME);
    for (index, value) in list.iter().enumerate() {
        let sample: M = serde_json::from_value(value.clone())
            .unwrap_or_else(|e| panic!("{}[{index}] is not a {}: {e}", M::TYPE_NAME, short));
        let path = data_dir().join(format!("cdr/{short}_{index}.cdr"));
        let golden = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let ours = sample.to_cdr();
        assert_eq!(
            hex(&ours),
            hex(&golden),
            "{}[{index}]: our CDR (left) differs from rosbags' (right)",
            M::TYPE_NAME
        );
        assert_eq!(
            M::from_cdr(&golden).as_ref(),
            Ok(&sample),
            "{}[{index}] decodes",
            M::TYPE_NAME
        );
        let big = std::fs::read(data_dir().join(format!("cdr/{short}_{index}.be.cdr")))
            .expect("big-endian golden file");
        assert_eq!(&big[..4], &[0, 0, 0, 0]);
        assert_eq!(
            M::from_cdr(&big).as_ref(),
            Ok(&sample),
            "{}[{index}] BE decodes",
            M::TYPE_NAME
        );
        // The type-erased path the inspection tools use gives the same.
        let json = decode_to_json(M::TYPE_NAME, &golden).expect("decodes to JSON");
        assert_eq!(
            serde_json::from_value::<M>(json).as_ref().ok(),
            Some(&sample)
        );
        assert_eq!(json_to_cdr(M::TYPE_NAME, value).as_deref(), Ok(&golden[..]));
    }
    list.len()
}

#[test]
fn cdr_matches_rosbags_byte_for_byte() {
    let samples = samples();
    let checked = [
        check::<Observation>(&samples),
        check::<Command>(&samples),
        check::<Perturbation>(&samples),
        check::<PlantState>(&samples),
        check::<SafetyStatus>(&samples),
        check::<EpisodeSummary>(&samples),
        check::<TrainingStats>(&samples),
        check::<Time>(&samples),
        check::<Header>(&samples),
        check::<Clock>(&samples),
        check::<MultiArrayDimension>(&samples),
        check::<MultiArrayLayout>(&samples),
        check::<Float64MultiArray>(&samples),
        check::<KeyValue>(&samples),
        check::<DiagnosticStatus>(&samples),
        check::<DiagnosticArray>(&samples),
        check::<AckermannDrive>(&samples),
        check::<AckermannDriveStamped>(&samples),
    ];
    assert_eq!(
        checked.len(),
        registry::types().len(),
        "every known type is checked"
    );
    for info in registry::types() {
        assert!(
            samples.contains_key(info.type_name),
            "no samples for {}",
            info.type_name
        );
    }
    assert_eq!(
        samples.len(),
        registry::types().len(),
        "samples only of known types"
    );
    // Every golden file is a sample's.
    let files = std::fs::read_dir(data_dir().join("cdr"))
        .expect("cdr/")
        .count();
    assert_eq!(files, 2 * checked.iter().sum::<usize>());
}

#[test]
fn rosbag2_qos_yaml_matches_the_files_rosbags_parsed() {
    let cases = [
        ("default.yaml", Qos::DEFAULT),
        ("latched_1.yaml", Qos::latched(1)),
        (
            "best_effort_keep_all.yaml",
            Qos {
                reliability: Reliability::BestEffort,
                durability: Durability::Volatile,
                history: History::KeepAll,
            },
        ),
    ];
    for (file, qos) in cases {
        let text = std::fs::read_to_string(data_dir().join("qos").join(file)).expect("qos file");
        assert_eq!(qos.offered_qos_profiles_yaml(), text.trim_end(), "{file}");
    }
    assert_eq!(topics::SAFETY_STATUS.qos(), Qos::latched(1));
}

#[test]
fn trailing_padding_and_garbage() {
    let golden = std::fs::read(data_dir().join("cdr/SafetyStatus_0.cdr")).expect("golden");
    let mut padded = golden.clone();
    padded.extend_from_slice(&[0, 0, 0]);
    assert!(SafetyStatus::from_cdr(&padded).is_ok());
    padded.push(0);
    assert_eq!(
        SafetyStatus::from_cdr(&padded),
        Err(MsgError::TrailingBytes { count: 4 })
    );
}

#[test]
fn decode_to_json_by_any_name() {
    let golden = std::fs::read(data_dir().join("cdr/Observation_0.cdr")).expect("golden");
    let json = decode_to_json("radar_msgs/msg/Observation", &golden).expect("decodes");
    assert_eq!(json["env"], "lane_keeping");
    assert_eq!(json["header"]["stamp"]["nanosec"], 500_000_000);
    for name in [
        "radar_msgs/Observation",
        "radar_msgs::msg::dds_::Observation_",
    ] {
        assert_eq!(decode_to_json(name, &golden).as_ref(), Ok(&json));
    }
    assert_eq!(
        decode_to_json("radar_msgs/msg/Nope", &golden),
        Err(MsgError::UnknownType("radar_msgs/msg/Nope".into()))
    );
    assert!(matches!(
        decode_to_json("radar_msgs/msg/Observation", &golden[..golden.len() - 1]),
        Err(MsgError::Truncated { .. })
    ));
    // Partial JSON fills defaults; unknown fields are rejected.
    let partial = json_to_cdr(
        "std_msgs/msg/Header",
        &serde_json::json!({"frame_id": "map"}),
    )
    .expect("partial JSON");
    assert_eq!(
        Header::from_cdr(&partial).map(|h| h.frame_id),
        Ok("map".to_owned())
    );
    assert!(matches!(
        json_to_cdr("std_msgs/msg/Header", &serde_json::json!({"frame": "map"})),
        Err(MsgError::Json(_))
    ));
}
