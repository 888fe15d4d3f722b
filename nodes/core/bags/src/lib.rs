//! rosbag2-compatible MCAP bags for RADAR: record, split, read, verify and recover (SPEC §5.2).
//!
//! A bag is a directory with `metadata.yaml` and `<name>_0.mcap`, `<name>_1.mcap`, … that
//! `ros2 bag info/play` (Humble and Jazzy), Foxglove and the Python `rosbags` and `mcap`
//! readers open: MCAP profile `ros2`, schemas `pkg/msg/Type` in `ros2msg` encoding (the full
//! definition with its dependencies), channels with `cdr` messages and the
//! `offered_qos_profiles` / `topic_type_hash` metadata, messages holding the whole CDR payload
//! (encapsulation header included) with `log_time` = receive time and `publish_time` = send
//! time in ns, zstd-compressed chunks, and a version 8 `metadata.yaml`.
//!
//! * [`BagWriter`]: creates the directory (refusing a non-empty one, and checking with a
//!   synced probe file that it can be written before recording starts), writes typed
//!   ([`BagWriter::write`]) or raw CDR ([`BagWriter::write_raw`]) messages, splits files by
//!   size or duration like `ros2 bag record --max-bag-size/--max-bag-duration`, and is crash
//!   safe: each completed chunk goes to disk at once and `metadata.yaml` is replaced
//!   atomically at creation, every split, periodically and at [`BagWriter::finish`], so a
//!   killed recorder loses at most the chunk it was filling.
//! * [`BagReader`]: opens a bag (or one `.mcap`), [`BagReader::info`] for `radar bag info`,
//!   [`BagReader::messages`] in log-time order across files, [`BagReader::echo`] for
//!   `radar bag echo` (JSON through `radar_msgs`' registry). A missing, foreign or unfinished
//!   file is an error naming it; no input makes it panic.
//! * [`verify`] checks every file (magic, framing, chunk, data and summary CRCs, statistics
//!   and chunk index, counts against `metadata.yaml`); [`recover`] rewrites the files a
//!   killed recorder left unfinished from all their intact chunks, keeping the originals, and
//!   regenerates `metadata.yaml`.
//!
//! ```no_run
//! use radar_bags::{BagReader, BagWriter, WriterOptions, recover, verify};
//! use radar_msgs::{Observation, RosMessage, topics};
//!
//! let mut bag = BagWriter::create("runs/lane_1", WriterOptions {
//!     max_bag_size: Some(64 << 20), // split every 64 MiB
//!     ..WriterOptions::default()
//! })?;
//! let obs = Observation { env: "lane_keeping".into(), values: vec![0.12], ..Default::default() };
//! let t = 1_700_000_000_000_000_000; // ns since the epoch
//! bag.write(topics::SENSOR_RAW.name(), &obs, t, t)?; // log (receive) time, publish time
//! bag.write_raw("/radar/sensor/attacked", "radar_msgs/msg/Observation", &obs.to_cdr(), t + 1, t)?;
//! bag.finish()?;
//!
//! let reader = BagReader::open("runs/lane_1")?;
//! println!("{}", reader.info()?); // like `ros2 bag info`
//! for message in reader.messages() {
//!     let message = message?;
//!     let obs: Observation = message.decode()?;
//!     println!("{} {} {:?}", message.log_time, message.topic, obs.values);
//! }
//! for echo in reader.echo("/radar/sensor/raw")? {
//!     println!("{}", serde_json::to_string(&echo?)?);
//! }
//!
//! let report = verify("runs/lane_1")?;
//! if !report.is_ok() {
//!     eprint!("{report}");
//!     println!("{}", recover("runs/lane_1")?);
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Keys of [`WriterOptions`]: `compression` (zstd), `compression_level` (0: default),
//! `compression_threads` (0: on the writing thread), `chunk_size` (1 MiB, uncompressed),
//! `chunk_interval_ns`, `max_bag_size` (bytes), `max_bag_duration_ns`, `metadata_interval`
//! (2 s), `sync` (fsync at each file's close), `ros_distro` (`jazzy`), `custom_data`,
//! `file_stem` (the directory's name).
#![warn(missing_docs)]

mod crc;
mod error;
pub mod metadata;
mod reader;
mod records;
pub mod sample;
mod scan;
mod verify;
mod writer;

pub use error::BagError;
pub use metadata::{BagMetadata, FileMetadata, TopicMetadata};
pub use reader::{BagInfo, BagMessage, BagReader, EchoMessage, FileInfo, Messages, TopicInfo};
pub use verify::{
    FileAction, FileReport, Problem, ProblemKind, RecoverReport, RecoveredFile, VerifyReport,
    recover, verify,
};
pub use writer::{BagWriter, Compression, SyncPolicy, TopicSpec, WriterOptions};

/// The `ros_distro` written by default (the default features of the ROS client target Jazzy).
pub const DEFAULT_ROS_DISTRO: &str = "jazzy";

/// The MCAP header's library string: this crate and the mcap crate, with versions.
pub fn library_string() -> String {
    format!(
        "radar-bags/{} ({})",
        env!("CARGO_PKG_VERSION"),
        mcap::LIBRARY_IDENTIFIER
    )
}

#[cfg(test)]
mod tests;
