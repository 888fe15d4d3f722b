//! Recording and reading rates: `bags/write/<type>/<compression>` (messages/s and MB/s of CDR
//! payload written, zstd as recorded, `none` for comparison) and `bags/read/<case>` (messages
//! read in log-time order, raw or decoded).
//!
//!     cargo bench -p radar-bags --bench record
//!
//! Writes go to a fresh bag in the system temp directory with `SyncPolicy::Never` (no fsync),
//! so the figures are the writer's CPU cost; each iteration records `MESSAGES` messages and
//! finishes the bag.

use std::hint::black_box;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU32, Ordering};

use criterion::{BatchSize, BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use radar_bags::{BagReader, BagWriter, Compression, SyncPolicy, TopicSpec, WriterOptions};
use radar_msgs::builtin_interfaces::Time;
use radar_msgs::std_msgs::Header;
use radar_msgs::topics::{SENSOR_RAW, STATE};
use radar_msgs::{Observation, PlantState, RosMessage};

const MESSAGES: u64 = 20_000;

struct TempDir(PathBuf);

impl TempDir {
    fn new() -> Self {
        static NEXT: AtomicU32 = AtomicU32::new(0);
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let path =
            std::env::temp_dir().join(format!("radar-bags-bench-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&path);
        std::fs::create_dir_all(&path).expect("temp dir");
        Self(path)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A lane-keeping observation at step `i` (5 values, as the benchmark env has).
fn observation(i: u64) -> Observation {
    let t = i as f64 * 0.05;
    Observation {
        header: Header::at(Time::from_nanos((i * 50_000_000) as i64)),
        episode: (i / 1000) as u32,
        step: (i % 1000) as u32,
        env: "lane_keeping".into(),
        names: [
            "lateral_offset[m]",
            "heading_error[rad]",
            "speed[m/s]",
            "yaw_rate[rad/s]",
            "curvature[1/m]",
        ]
        .map(String::from)
        .to_vec(),
        values: vec![
            t.sin() * 0.3,
            t.cos() * 0.05,
            15.0 + t.sin(),
            0.01 * t.cos(),
            0.002,
        ],
        attacked: false,
    }
}

/// A voltage-control plant state at step `i` (the 33-bus case: 33 voltages).
fn plant_state(i: u64) -> PlantState {
    PlantState {
        header: Header::at(Time::from_nanos((i * 50_000_000) as i64)),
        episode: (i / 1000) as u32,
        step: (i % 1000) as u32,
        env: "voltage_control".into(),
        names: (0..33).map(|b| format!("v_bus_{b}[pu]")).collect(),
        values: (0..33)
            .map(|b| 1.0 + 0.01 * ((i + b) as f64 * 0.1).sin())
            .collect(),
        reward: -0.5,
        cost: 0.0,
        collapsed: false,
        truncated: false,
    }
}

fn options(compression: Compression) -> WriterOptions {
    WriterOptions {
        compression,
        sync: SyncPolicy::Never,
        metadata_interval: None,
        ..WriterOptions::default()
    }
}

fn bench_write<M: RosMessage>(c: &mut Criterion, name: &str, topic: TopicSpec, make: fn(u64) -> M) {
    let messages: Vec<M> = (0..MESSAGES).map(make).collect();
    let payload: u64 = messages.iter().map(|m| m.to_cdr().len() as u64).sum();
    for (unit, throughput) in [
        ("msgs", Throughput::Elements(MESSAGES)),
        ("bytes", Throughput::Bytes(payload)),
    ] {
        let mut group = c.benchmark_group(format!("bags/write/{name}"));
        group.sample_size(10);
        group.throughput(throughput);
        for (label, compression) in [("zstd", Compression::Zstd), ("none", Compression::None)] {
            group.bench_function(BenchmarkId::new(label, unit), |b| {
                b.iter_batched(
                    || {
                        let tmp = TempDir::new();
                        let mut bag = BagWriter::create(tmp.0.join("bag"), options(compression))
                            .expect("create");
                        bag.add_topic(topic.clone()).expect("topic");
                        (tmp, bag)
                    },
                    |(tmp, mut bag)| {
                        for (i, m) in messages.iter().enumerate() {
                            let t = 1_700_000_000_000_000_000 + i as u64 * 50_000_000;
                            bag.write(&topic.name, m, t, t).expect("write");
                        }
                        black_box(bag.finish().expect("finish"));
                        tmp
                    },
                    BatchSize::PerIteration,
                );
            });
        }
        group.finish();
    }
}

fn write_benches(c: &mut Criterion) {
    bench_write(
        c,
        "observation",
        TopicSpec::from_topic(&SENSOR_RAW),
        observation,
    );
    bench_write(c, "plant_state", TopicSpec::from_topic(&STATE), plant_state);
}

fn read_benches(c: &mut Criterion) {
    let tmp = TempDir::new();
    let dir = tmp.0.join("bag");
    let mut bag = BagWriter::create(&dir, options(Compression::Zstd)).expect("create");
    for i in 0..MESSAGES {
        let t = 1_700_000_000_000_000_000 + i * 50_000_000;
        bag.write(SENSOR_RAW.name(), &observation(i), t, t)
            .expect("write");
        bag.write(STATE.name(), &plant_state(i), t + 1, t)
            .expect("write");
    }
    bag.finish().expect("finish");
    let reader = BagReader::open(&dir).expect("open");
    let mut group = c.benchmark_group("bags/read");
    group.sample_size(10);
    group.throughput(Throughput::Elements(2 * MESSAGES));
    group.bench_function("raw", |b| {
        b.iter(|| {
            let mut n = 0u64;
            for m in reader.messages() {
                n += black_box(m.expect("message")).data.len() as u64;
            }
            n
        });
    });
    group.bench_function("decoded", |b| {
        b.iter(|| {
            for m in reader.messages() {
                let m = m.expect("message");
                if &*m.topic == SENSOR_RAW.name() {
                    black_box(m.decode::<Observation>().expect("decode"));
                } else {
                    black_box(m.decode::<PlantState>().expect("decode"));
                }
            }
        });
    });
    group.finish();
}

criterion_group!(benches, write_benches, read_benches);
criterion_main!(benches);
