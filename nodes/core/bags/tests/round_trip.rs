//! Write → read round trips: every type byte-exact, splitting, ordering, info and echo.

mod common;

use std::collections::BTreeSet;

use common::{TempDir, key, read_all};
use proptest::prelude::*;
use radar_bags::{
    BagError, BagMetadata, BagReader, BagWriter, Compression, TopicSpec, WriterOptions, sample,
    verify,
};
use radar_msgs::ackermann_msgs::{AckermannDrive, AckermannDriveStamped};
use radar_msgs::builtin_interfaces::Time;
use radar_msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
use radar_msgs::rosgraph_msgs::Clock;
use radar_msgs::std_msgs::{Float64MultiArray, Header, MultiArrayDimension, MultiArrayLayout};
use radar_msgs::topics::{self, Qos};
use radar_msgs::{
    Command, EpisodeSummary, Observation, Perturbation, PlantState, RosMessage, SafetyStatus,
    TrainingStats, registry,
};

fn small_chunks() -> WriterOptions {
    WriterOptions {
        chunk_size: 4 << 10,
        ..WriterOptions::default()
    }
}

#[test]
fn round_trip_every_registry_type_byte_exact() {
    let tmp = TempDir::new("every");
    let dir = tmp.join("bag");
    let (meta, written) =
        sample::write_sample_bag(&dir, WriterOptions::default(), 4).expect("write");
    // Every registry type is on some topic.
    let types: BTreeSet<&str> = written.iter().map(|m| m.type_name).collect();
    let all: BTreeSet<&str> = registry::types().iter().map(|t| t.type_name).collect();
    assert_eq!(types, all);
    assert_eq!(meta.message_count, written.len() as u64);

    let read = read_all(&dir);
    assert_eq!(read.len(), written.len());
    for (r, w) in read.iter().zip(&written) {
        assert_eq!(&*r.topic, w.topic);
        assert_eq!(&*r.type_name, w.type_name);
        assert_eq!((r.log_time, r.publish_time), (w.log_time, w.publish_time));
        assert_eq!(
            r.data, w.cdr,
            "{} at {}: payload bytes differ",
            w.topic, w.log_time
        );
        assert_eq!(r.to_json().expect("decodes"), w.json);
    }
    // Sequence numbers count per topic from 1.
    let firsts: Vec<u32> = read
        .iter()
        .filter(|m| m.log_time < sample::SAMPLE_START_NS + sample::SAMPLE_STEP_NS)
        .map(|m| m.sequence)
        .collect();
    assert!(firsts.iter().all(|&s| s == 1), "{firsts:?}");
    assert!(verify(&dir).expect("verify").is_ok());
}

macro_rules! typed_round_trip {
    ($($name:ident: $ty:ty),* $(,)?) => {
        proptest! {
            #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]
            $(
                #[test]
                fn $name(messages in proptest::collection::vec(any::<$ty>(), 1..20)) {
                    let tmp = TempDir::new(stringify!($name));
                    let dir = tmp.join("bag");
                    let mut bag = BagWriter::create(&dir, small_chunks()).expect("create");
                    let topic = format!("/t/{}", stringify!($name));
                    for (i, m) in messages.iter().enumerate() {
                        bag.write(&topic, m, 10 + i as u64, 5 + i as u64).expect("write");
                    }
                    bag.finish().expect("finish");
                    let read = read_all(&dir);
                    prop_assert_eq!(read.len(), messages.len());
                    for (r, m) in read.iter().zip(&messages) {
                        prop_assert_eq!(&*r.type_name, <$ty>::TYPE_NAME);
                        prop_assert_eq!(&r.data, &m.to_cdr());
                        // NaN != NaN, so compare the decoded message by its bytes.
                        prop_assert_eq!(r.decode::<$ty>().expect("decodes").to_cdr(), m.to_cdr());
                    }
                }
            )*
        }

        #[test]
        fn typed_round_trip_covers_the_registry() {
            let tested: BTreeSet<&str> = [$(<$ty>::TYPE_NAME),*].into_iter().collect();
            let all: BTreeSet<&str> = registry::types().iter().map(|t| t.type_name).collect();
            assert_eq!(tested, all, "add new registry types to typed_round_trip!");
        }
    };
}

typed_round_trip! {
    typed_observation: Observation,
    typed_command: Command,
    typed_perturbation: Perturbation,
    typed_plant_state: PlantState,
    typed_safety_status: SafetyStatus,
    typed_episode_summary: EpisodeSummary,
    typed_training_stats: TrainingStats,
    typed_time: Time,
    typed_header: Header,
    typed_clock: Clock,
    typed_multi_array_dimension: MultiArrayDimension,
    typed_multi_array_layout: MultiArrayLayout,
    typed_float64_multi_array: Float64MultiArray,
    typed_key_value: KeyValue,
    typed_diagnostic_status: DiagnosticStatus,
    typed_diagnostic_array: DiagnosticArray,
    typed_ackermann_drive: AckermannDrive,
    typed_ackermann_drive_stamped: AckermannDriveStamped,
}

fn observation(i: u64) -> Observation {
    Observation {
        episode: (i / 100) as u32,
        step: (i % 100) as u32,
        env: "lane_keeping".into(),
        names: vec!["lateral_offset[m]".into(), "heading_error[rad]".into()],
        values: vec![i as f64 * 0.01, -(i as f64)],
        ..Observation::default()
    }
}

#[test]
fn split_by_size_union_equals_written() {
    let tmp = TempDir::new("split-size");
    let dir = tmp.join("run");
    let options = WriterOptions {
        chunk_size: 2 << 10,
        max_bag_size: Some(8 << 10),
        compression: Compression::None,
        ..WriterOptions::default()
    };
    let mut bag = BagWriter::create(&dir, options).expect("create");
    let mut written = Vec::new();
    for i in 0..1500u64 {
        let obs = observation(i);
        let t = 1_000_000_000 + i * 1_000_000;
        bag.write(topics::SENSOR_RAW.name(), &obs, t, t - 10)
            .expect("write");
        written.push(("/radar/sensor/raw".to_owned(), t, t - 10, obs.to_cdr()));
    }
    let meta = bag.finish().expect("finish");
    assert!(
        meta.files.len() >= 5,
        "expected several files, got {:?}",
        meta.relative_file_paths
    );
    assert_eq!(meta.relative_file_paths[0], "run_0.mcap");
    assert_eq!(meta.relative_file_paths[1], "run_1.mcap");
    // Each file stays near the limit: over it by at most one chunk (with its message index)
    // and the summary section (schema, metadata record, indexes: about 4 KiB here).
    for f in &meta.files {
        let size = std::fs::metadata(dir.join(&f.path)).expect("file").len();
        assert!(
            size < (8 << 10) + (3 << 10) + (4 << 10),
            "{}: {size} bytes",
            f.path
        );
        assert!(f.message_count > 0);
    }
    // The union of the files, read one by one, is what was written.
    let mut union = Vec::new();
    for f in &meta.relative_file_paths {
        union.extend(read_all(&dir.join(f)).iter().map(key));
    }
    assert_eq!(union, written);
    assert_eq!(read_all(&dir).iter().map(key).collect::<Vec<_>>(), written);
    let counts: u64 = meta.files.iter().map(|f| f.message_count).sum();
    assert_eq!(counts, 1500);
    assert_eq!(BagMetadata::read(&dir).expect("metadata"), meta);
    let report = verify(&dir).expect("verify");
    assert!(report.is_ok(), "{report}");
    assert_eq!(report.files.len(), meta.files.len());
}

#[test]
fn split_by_duration() {
    let tmp = TempDir::new("split-time");
    let dir = tmp.join("run");
    let options = WriterOptions {
        max_bag_duration_ns: Some(1_000_000_000),
        ..WriterOptions::default()
    };
    let mut bag = BagWriter::create(&dir, options).expect("create");
    bag.add_topic(TopicSpec::from_topic(&topics::STATE))
        .expect("topic");
    bag.add_topic(TopicSpec::from_topic(&topics::EPISODE))
        .expect("topic");
    for i in 0..56u64 {
        let t = 5_000_000_000 + i * 100_000_000; // 10 Hz for 5.5 s
        let state = PlantState {
            step: i as u32,
            ..PlantState::default()
        };
        bag.write(topics::STATE.name(), &state, t, t)
            .expect("write");
    }
    let meta = bag.finish().expect("finish");
    assert_eq!(meta.files.len(), 6, "{:?}", meta.files);
    for f in &meta.files {
        assert!(f.duration_ns <= 1_000_000_000, "{f:?}");
    }
    // Every file lists every topic, even one without messages.
    for f in &meta.relative_file_paths {
        let info = BagReader::open(dir.join(f))
            .expect("open")
            .info()
            .expect("info");
        let names: Vec<&str> = info.topics.iter().map(|t| t.name.as_str()).collect();
        assert_eq!(names, ["/radar/state", "/radar/episode"]);
    }
    assert_eq!(meta.topics[1].message_count, 0);
    assert_eq!(read_all(&dir).len(), 56);
}

#[test]
fn messages_come_in_log_time_order_across_chunks_and_files() {
    let tmp = TempDir::new("order");
    let dir = tmp.join("bag");
    let mut bag = BagWriter::create(
        &dir,
        WriterOptions {
            chunk_size: 512,
            ..WriterOptions::default()
        },
    )
    .expect("create");
    // Times jitter backwards within a window, and file 1 overlaps file 0.
    let mut expected = Vec::new();
    let mut n = 0u64;
    for file in 0..3u64 {
        for i in 0..200u64 {
            let t = 1_000 + file * 15_000 + i * 100 + (i * 7919 % 13) * 37;
            let clock = Clock {
                clock: Time {
                    sec: 0,
                    nanosec: n as u32,
                },
            };
            bag.write("/clock", &clock, t, t).expect("write");
            expected.push((t, n));
            n += 1;
        }
        if file < 2 {
            bag.split().expect("split");
        }
    }
    bag.finish().expect("finish");
    expected.sort();
    let read = read_all(&dir);
    let got: Vec<(u64, u64)> = read
        .iter()
        .map(|m| {
            (
                m.log_time,
                u64::from(m.decode::<Clock>().expect("clock").clock.nanosec),
            )
        })
        .collect();
    assert_eq!(got, expected);
}

#[test]
fn info_and_echo() {
    let tmp = TempDir::new("info");
    let dir = tmp.join("bag");
    let (_, written) = sample::write_sample_bag(&dir, WriterOptions::default(), 3).expect("write");
    let bag = BagReader::open(&dir).expect("open");
    let info = bag.info().expect("info");
    assert_eq!(info.message_count, written.len() as u64);
    assert_eq!(info.start_time_ns, Some(written[0].log_time));
    assert_eq!(info.end_time_ns, written.last().map(|m| m.log_time));
    assert_eq!(
        info.duration_ns,
        written.last().map_or(0, |m| m.log_time) - written[0].log_time
    );
    assert_eq!(info.compression, ["zstd"]);
    assert_eq!(info.files.len(), 1);
    assert_eq!(info.ros_distro.as_deref(), Some("jazzy"));
    assert_eq!(info.topics.len(), sample::sample_topics().len());
    assert!(
        info.topics
            .iter()
            .all(|t| t.message_count == 3 && t.serialization_format == "cdr")
    );
    let state = info
        .topics
        .iter()
        .find(|t| t.name == "/radar/safety/status")
        .expect("topic");
    assert_eq!(
        state.offered_qos_profiles,
        Qos::latched(1).offered_qos_profiles_yaml()
    );
    let text = info.to_string();
    assert!(text.contains("Topic: /radar/state"), "{text}");
    let messages = format!("Messages:          {}", 3 * sample::sample_topics().len());
    assert!(text.contains(&messages), "{text}");

    let echoed: Vec<_> = bag
        .echo("/radar/state")
        .expect("echo")
        .collect::<Result<_, _>>()
        .expect("decode");
    let expected: Vec<_> = written
        .iter()
        .filter(|m| m.topic == "/radar/state")
        .collect();
    assert_eq!(echoed.len(), 3);
    for (e, w) in echoed.iter().zip(expected) {
        assert_eq!(e.message, w.json);
        assert_eq!(e.log_time, w.log_time);
    }
    match bag.echo("/nope") {
        Err(BagError::UnknownTopic { topic, available }) => {
            assert_eq!(topic, "/nope");
            assert!(available.contains("/radar/state"));
        }
        Err(other) => panic!("expected UnknownTopic, got {other:?}"),
        Ok(_) => panic!("expected UnknownTopic"),
    }
    let filtered: Vec<_> = bag
        .messages_on(&["/clock", "/radar/episode"])
        .collect::<Result<_, _>>()
        .expect("read");
    assert_eq!(filtered.len(), 6);
}

#[test]
fn raw_writes_and_custom_topics() {
    let tmp = TempDir::new("raw");
    let dir = tmp.join("bag");
    let mut bag = BagWriter::create(&dir, WriterOptions::default()).expect("create");
    let obs = observation(3);
    // Short and DDS type names are accepted for registry types.
    bag.write_raw("/a", "radar_msgs/Observation", &obs.to_cdr(), 1, 1)
        .expect("raw");
    bag.write_raw("/a", "radar_msgs/msg/Observation", &obs.to_cdr(), 2, 2)
        .expect("raw");
    bag.write("/a", &obs, 3, 3).expect("typed");
    assert!(matches!(
        bag.write_raw("/b", "geometry_msgs/msg/Twist", &[0, 1, 0, 0], 4, 4),
        Err(BagError::UnknownType { .. })
    ));
    // A type outside the registry, with its own schema.
    let twist = TopicSpec {
        name: "/cmd_vel".into(),
        type_name: "geometry_msgs/msg/Twist".into(),
        schema_encoding: "ros2msg".into(),
        schema_text: "float64 x".into(),
        offered_qos_profiles: Qos::DEFAULT.offered_qos_profiles_yaml(),
        type_description_hash: "RIHS01_00".into(),
    };
    bag.add_topic(twist.clone()).expect("custom topic");
    bag.add_topic(twist).expect("same spec again is fine");
    bag.write_raw(
        "/cmd_vel",
        "geometry_msgs/msg/Twist",
        &[0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0],
        5,
        5,
    )
    .expect("raw");
    assert!(matches!(
        bag.write("/cmd_vel", &obs, 6, 6),
        Err(BagError::TopicTypeMismatch { .. })
    ));
    assert!(matches!(
        bag.write_raw("/a", "radar_msgs/msg/Command", &[0, 1, 0, 0], 6, 6),
        Err(BagError::TopicTypeMismatch { .. })
    ));
    assert!(matches!(
        bag.write_raw("/a", "radar_msgs/msg/Observation", &[0, 1], 6, 6),
        Err(BagError::ShortPayload { len: 2, .. })
    ));
    assert!(matches!(
        bag.write("bad//name", &obs, 6, 6),
        Err(BagError::InvalidTopic { .. })
    ));
    // Errors that are about the call leave the writer usable.
    bag.write("/a", &obs, 7, 7).expect("still writes");
    let meta = bag.finish().expect("finish");
    assert_eq!(meta.message_count, 5);
    let read = read_all(&dir);
    assert_eq!(read.len(), 5);
    assert_eq!(&*read[3].type_name, "geometry_msgs/msg/Twist");
    let info = BagReader::open(&dir).expect("open").info().expect("info");
    let cmd = info
        .topics
        .iter()
        .find(|t| t.name == "/cmd_vel")
        .expect("topic");
    assert_eq!(cmd.type_description_hash, "RIHS01_00");
    // echo needs the registry.
    assert!(matches!(
        BagReader::open(&dir).expect("open").echo("/cmd_vel").err(),
        Some(BagError::UnknownType { .. })
    ));
}

#[test]
fn dropping_an_unfinished_writer_finishes_the_bag() {
    let tmp = TempDir::new("drop");
    let dir = tmp.join("bag");
    {
        let mut bag = BagWriter::create(&dir, WriterOptions::default()).expect("create");
        for i in 0..10 {
            bag.write("/radar/state", &PlantState::default(), i, i)
                .expect("write");
        }
    }
    assert_eq!(read_all(&dir).len(), 10);
    assert!(verify(&dir).expect("verify").is_ok());
}

#[test]
fn an_empty_bag_is_valid() {
    let tmp = TempDir::new("empty");
    let dir = tmp.join("bag");
    let mut bag = BagWriter::create(&dir, WriterOptions::default()).expect("create");
    bag.add_topic(TopicSpec::from_topic(&topics::CLOCK))
        .expect("topic");
    let meta = bag.finish().expect("finish");
    assert_eq!(meta.message_count, 0);
    assert_eq!(meta.topics.len(), 1);
    let bag = BagReader::open(&dir).expect("open");
    let info = bag.info().expect("info");
    assert_eq!((info.message_count, info.start_time_ns), (0, None));
    assert_eq!(bag.messages().count(), 0);
    assert!(verify(&dir).expect("verify").is_ok());
}

#[test]
fn lz4_and_uncompressed_chunks_read_back() {
    for compression in [Compression::Lz4, Compression::None] {
        let tmp = TempDir::new("codec");
        let dir = tmp.join("bag");
        let options = WriterOptions {
            compression,
            chunk_size: 1 << 10,
            ..WriterOptions::default()
        };
        let (_, written) = sample::write_sample_bag(&dir, options, 5).expect("write");
        let read = read_all(&dir);
        assert_eq!(
            read.iter().map(|m| m.data.clone()).collect::<Vec<_>>(),
            written.iter().map(|m| m.cdr.clone()).collect::<Vec<_>>()
        );
        let info = BagReader::open(&dir).expect("open").info().expect("info");
        let expected = if compression == Compression::Lz4 {
            "lz4"
        } else {
            ""
        };
        assert_eq!(info.compression, [expected]);
        assert!(verify(&dir).expect("verify").is_ok());
    }
}

#[test]
fn same_input_gives_identical_bytes() {
    // STYLE §4.5: same config, identical bag (compression runs on the writing thread).
    let tmp = TempDir::new("determinism");
    let mut files = Vec::new();
    for name in ["a", "b"] {
        let dir = tmp.join(name);
        let options = WriterOptions {
            file_stem: Some("run".into()),
            chunk_size: 2 << 10,
            ..WriterOptions::default()
        };
        sample::write_sample_bag(&dir, options, 20).expect("write");
        files.push((
            std::fs::read(dir.join("run_0.mcap")).expect("read"),
            std::fs::read(dir.join("metadata.yaml")).expect("read"),
        ));
    }
    assert!(files[0] == files[1], "two runs wrote different bytes");
}

#[test]
fn chunks_close_by_time_too() {
    let tmp = TempDir::new("interval");
    let dir = tmp.join("bag");
    let options = WriterOptions {
        chunk_interval_ns: Some(1_000_000_000),
        ..WriterOptions::default()
    };
    let mut bag = BagWriter::create(&dir, options).expect("create");
    for i in 0..50u64 {
        // 10 Hz for 5 s: a chunk per second although 1 MiB is never reached.
        bag.write("/clock", &Clock::default(), i * 100_000_000, 0)
            .expect("write");
    }
    bag.finish().expect("finish");
    let info = BagReader::open(&dir).expect("open").info().expect("info");
    assert_eq!(info.files[0].chunk_count, 5);
}

#[test]
fn writers_and_readers_can_move_between_threads() {
    fn send<T: Send>() {}
    fn sync<T: Sync>() {}
    send::<BagWriter>();
    send::<BagReader>();
    sync::<BagReader>();
    send::<radar_bags::Messages<'static>>();
}
