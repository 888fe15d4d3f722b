//! The crate's error type.

use std::io;
use std::path::PathBuf;

use radar_msgs::MsgError;

/// Everything that can go wrong writing, reading, verifying or recovering a bag. Each variant
/// names the file (or topic) and the numbers involved.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BagError {
    /// An I/O operation on `path` failed.
    #[error("{}: {source}", .path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: io::Error,
    },
    /// The bag directory to create already has entries.
    #[error(
        "{}: the bag directory exists and is not empty ({entries} entries); choose a new directory",
        .path.display()
    )]
    DirectoryNotEmpty {
        /// The directory.
        path: PathBuf,
        /// How many entries it has.
        entries: usize,
    },
    /// The bag path exists and is not a directory.
    #[error("{}: exists and is not a directory", .path.display())]
    NotADirectory {
        /// The path.
        path: PathBuf,
    },
    /// The bag directory cannot be created or written (checked before recording starts).
    #[error("{}: cannot write a bag here: {source}", .path.display())]
    Unwritable {
        /// The directory.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: io::Error,
    },
    /// The disk is full (found by the probe before recording, or while writing).
    #[error("{}: the disk is full: {source}", .path.display())]
    DiskFull {
        /// The file being written.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: io::Error,
    },
    /// The file is not an MCAP file at all.
    #[error("{}: not an MCAP file: {reason}", .path.display())]
    NotMcap {
        /// The file.
        path: PathBuf,
        /// What was found instead.
        reason: String,
    },
    /// The MCAP header's profile is not `ros2`.
    #[error("{}: MCAP profile is {profile:?}, expected \"ros2\": not a ROS 2 bag", .path.display())]
    WrongProfile {
        /// The file.
        path: PathBuf,
        /// The profile found.
        profile: String,
    },
    /// A channel's schema encoding is neither `ros2msg` nor `ros2idl`.
    #[error(
        "{}: topic {topic}: schema encoding {encoding:?} is not a ROS 2 one (expected \"ros2msg\" or \"ros2idl\")",
        .path.display()
    )]
    UnknownSchemaEncoding {
        /// The file.
        path: PathBuf,
        /// The channel's topic.
        topic: String,
        /// The encoding found.
        encoding: String,
    },
    /// A channel's message encoding is not `cdr`.
    #[error(
        "{}: topic {topic}: message encoding {encoding:?} is not supported (expected \"cdr\")",
        .path.display()
    )]
    UnsupportedMessageEncoding {
        /// The file.
        path: PathBuf,
        /// The channel's topic.
        topic: String,
        /// The encoding found.
        encoding: String,
    },
    /// The file is an unfinished MCAP (no footer or summary, or cut short).
    #[error(
        "{}: incomplete MCAP file: {reason}; the recorder was probably killed: run `radar bag verify --recover` on the bag",
        .path.display()
    )]
    Incomplete {
        /// The file.
        path: PathBuf,
        /// What is missing.
        reason: String,
    },
    /// A record of the file is damaged.
    #[error("{}: corrupt MCAP at byte {offset}: {reason}", .path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// Offset of the damaged record.
        offset: u64,
        /// What is wrong.
        reason: String,
    },
    /// `metadata.yaml` is missing a key or has a bad value.
    #[error("{}: {reason}", .path.display())]
    Metadata {
        /// The metadata file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A file the bag's `metadata.yaml` lists resolves outside the bag directory (a symbolic
    /// link out of it): it is neither read nor rewritten.
    #[error("{}: `{name}` is not inside the bag directory ({reason}); it is neither read nor rewritten", .dir.display())]
    OutsideBag {
        /// The bag directory.
        dir: PathBuf,
        /// The name as listed.
        name: String,
        /// Where it leads.
        reason: String,
    },
    /// A file the bag's `metadata.yaml` lists does not exist.
    #[error("{}: listed in metadata.yaml but missing", .path.display())]
    MissingFile {
        /// The file.
        path: PathBuf,
    },
    /// The path does not exist.
    #[error("{}: no such bag directory or MCAP file", .path.display())]
    NotFound {
        /// The path.
        path: PathBuf,
    },
    /// The bag directory holds no MCAP file.
    #[error("{}: no metadata.yaml and no *.mcap file: not a bag", .path.display())]
    EmptyBag {
        /// The directory.
        path: PathBuf,
    },
    /// The bag uses a feature this crate does not read.
    #[error("{}: {what} is not supported: {detail}", .path.display())]
    Unsupported {
        /// The bag or file.
        path: PathBuf,
        /// The feature.
        what: &'static str,
        /// What was found.
        detail: String,
    },
    /// A topic name is not a valid ROS 2 name.
    #[error("topic {topic:?}: {reason}")]
    InvalidTopic {
        /// The name.
        topic: String,
        /// The rule it breaks.
        reason: String,
    },
    /// A message type is not in `radar_msgs`' registry and no schema was given.
    #[error(
        "unknown message type {type_name:?} (not in radar_msgs' registry): register the topic with BagWriter::add_topic and its schema text"
    )]
    UnknownType {
        /// The type name.
        type_name: String,
    },
    /// A topic is written with another type than it was registered with.
    #[error("topic {topic}: registered as {registered}, written as {written}")]
    TopicTypeMismatch {
        /// The topic.
        topic: String,
        /// Its registered type.
        registered: String,
        /// The type written.
        written: String,
    },
    /// A topic is registered twice.
    #[error("topic {topic} is already registered")]
    TopicExists {
        /// The topic.
        topic: String,
    },
    /// More topics than one MCAP file can hold.
    #[error("too many topics for one MCAP file ({count}; at most 65535)")]
    TooManyTopics {
        /// Topics registered.
        count: usize,
    },
    /// A raw payload is too short to be CDR.
    #[error(
        "topic {topic}: CDR payload of {len} bytes is shorter than its 4-byte encapsulation header"
    )]
    ShortPayload {
        /// The topic.
        topic: String,
        /// The payload's length.
        len: usize,
    },
    /// The topic is not in the bag.
    #[error("topic {topic:?} is not in the bag (topics: {available})")]
    UnknownTopic {
        /// The topic asked for.
        topic: String,
        /// The bag's topics, comma separated.
        available: String,
    },
    /// A message does not decode as its type.
    #[error(
        "topic {topic}, message at log time {log_time} ns: cannot decode as {type_name}: {source}"
    )]
    Decode {
        /// The topic.
        topic: String,
        /// The message type.
        type_name: String,
        /// The message's log time, ns.
        log_time: u64,
        /// Why.
        #[source]
        source: MsgError,
    },
    /// The mcap writer failed.
    #[error("{}: MCAP writer: {source}", .path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: mcap::McapError,
    },
    /// An earlier write failed; the writer accepts no more messages.
    #[error("the bag writer failed earlier ({reason}); it accepts no more messages")]
    WriterFailed {
        /// The first error.
        reason: String,
    },
}

impl BagError {
    /// `Io`, or `DiskFull` when the error says the disk is full.
    pub(crate) fn io(path: impl Into<PathBuf>, source: io::Error) -> Self {
        let path = path.into();
        if source.kind() == io::ErrorKind::StorageFull {
            BagError::DiskFull { path, source }
        } else {
            BagError::Io { path, source }
        }
    }

    /// An mcap writer error: I/O ones as [`BagError::io`].
    pub(crate) fn mcap(path: impl Into<PathBuf>, source: mcap::McapError) -> Self {
        match source {
            mcap::McapError::Io(io) => Self::io(path, io),
            source => BagError::Mcap {
                path: path.into(),
                source,
            },
        }
    }
}
