//! [`BagWriter`]: records messages into a rosbag2 directory of MCAP files.
//!
//! Layout and split rules follow `ros2 bag record -s mcap`: files `<name>_0.mcap`,
//! `<name>_1.mcap`, … in a new directory, split when a file reaches `--max-bag-size` bytes or
//! spans more than `--max-bag-duration`, each file listing every topic. Crash safety: the
//! writer closes MCAP chunks itself (every [`WriterOptions::chunk_size`] bytes) and hands each
//! closed chunk to the operating system at once, so `kill -9` loses at most the chunk being
//! filled — and with [`WriterOptions::chunk_max_age`] a chunk is also closed once it has been
//! open that long (wall clock, checked on each write and on [`BagWriter::tick`]), so a slow
//! topic cannot keep minutes of data in memory; `metadata.yaml` is rewritten atomically when the bag is created, at every split,
//! every [`WriterOptions::metadata_interval`] and on [`BagWriter::finish`].

use std::collections::{BTreeMap, HashMap};
use std::fs::{self, File};
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use radar_msgs::topics::{Qos, Topic, TopicInfo, TopicName};
use radar_msgs::{RosMessage, registry, topics};

use crate::metadata::{BagMetadata, FileMetadata, TopicMetadata};
use crate::{BagError, DEFAULT_ROS_DISTRO};

/// Channel metadata key for the offered QoS profiles (MCAP `ros2` profile).
pub(crate) const QOS_KEY: &str = "offered_qos_profiles";
/// Channel metadata key for the RIHS01 type hash (rosbag2 Iron and later).
pub(crate) const TYPE_HASH_KEY: &str = "topic_type_hash";

/// MCAP chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Compression {
    /// Chunks stored as they are.
    None,
    /// Zstandard (rosbag2's and Foxglove's usual choice).
    #[default]
    Zstd,
    /// LZ4 frames.
    Lz4,
}

impl Compression {
    fn to_mcap(self) -> Option<mcap::Compression> {
        match self {
            Compression::None => None,
            Compression::Zstd => Some(mcap::Compression::Zstd),
            Compression::Lz4 => Some(mcap::Compression::Lz4),
        }
    }
}

/// When the writer asks the operating system to put written data on the disk (`fsync`).
///
/// Every closed chunk is handed to the operating system at once whatever the policy, which is
/// all a killed process needs; syncing protects against power loss, at a cost per sync.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SyncPolicy {
    /// Only `metadata.yaml` (before its rename) is synced.
    Never,
    /// Each file is synced when it is closed (at a split and at the end).
    #[default]
    OnClose,
    /// After every chunk as well.
    EveryChunk,
}

/// How a [`BagWriter`] writes.
#[derive(Debug, Clone, PartialEq)]
pub struct WriterOptions {
    /// Chunk compression (default zstd).
    pub compression: Compression,
    /// Compression level; 0 is the library default (zstd 3).
    pub compression_level: u32,
    /// zstd worker threads; 0 (default) compresses on the writing thread, which keeps the
    /// output bytes the same run to run.
    pub compression_threads: u32,
    /// Uncompressed bytes of messages after which a chunk is closed and written out
    /// (default 1 MiB). Also the most a crash can lose.
    pub chunk_size: u64,
    /// Also close a chunk when its first message is older than this (log time, ns) at the
    /// arrival of a new one; `None` (default): by size only.
    pub chunk_interval_ns: Option<u64>,
    /// Also close a chunk once it has been open this long (wall clock), on the next write or
    /// [`BagWriter::tick`]: the most a crash of a live recorder loses. `None` (default): no
    /// age limit, so the bytes depend only on the data (recordings that must be the same
    /// bytes run to run, e.g. training bags).
    pub chunk_max_age: Option<Duration>,
    /// Split to a new file once the current one has this many bytes on disk
    /// (`--max-bag-size`); files overshoot by at most one compressed chunk. `None`: no limit.
    pub max_bag_size: Option<u64>,
    /// Split to a new file before a message whose log time is more than this after the file's
    /// first (`--max-bag-duration`, ns). `None`: no limit.
    pub max_bag_duration_ns: Option<u64>,
    /// Rewrite `metadata.yaml` after a chunk closes when it was last written this long ago
    /// (wall clock); `None`: only at creation, splits and the end. Default 2 s.
    pub metadata_interval: Option<Duration>,
    /// When to fsync.
    pub sync: SyncPolicy,
    /// `ros_distro` in `metadata.yaml` and the files' `ROS_DISTRO` metadata.
    pub ros_distro: String,
    /// `custom_data` in `metadata.yaml`.
    pub custom_data: BTreeMap<String, String>,
    /// File name stem (`<stem>_0.mcap`); `None`: the directory's name, as rosbag2 does.
    pub file_stem: Option<String>,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            compression: Compression::Zstd,
            compression_level: 0,
            compression_threads: 0,
            chunk_size: 1 << 20,
            chunk_interval_ns: None,
            chunk_max_age: None,
            max_bag_size: None,
            max_bag_duration_ns: None,
            metadata_interval: Some(Duration::from_secs(2)),
            sync: SyncPolicy::OnClose,
            ros_distro: DEFAULT_ROS_DISTRO.to_owned(),
            custom_data: BTreeMap::new(),
            file_stem: None,
        }
    }
}

/// A topic to record: name, type, schema and offered QoS.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicSpec {
    /// Topic name, e.g. `/radar/state`.
    pub name: String,
    /// Message type, `package/msg/Type`.
    pub type_name: String,
    /// MCAP schema encoding: `ros2msg` (or `ros2idl`).
    pub schema_encoding: String,
    /// The complete message definition (see [`radar_msgs::schema`]).
    pub schema_text: String,
    /// Offered QoS profiles as metadata version 8 YAML
    /// ([`radar_msgs::topics::offered_qos_profiles_yaml`]).
    pub offered_qos_profiles: String,
    /// RIHS01 type hash, or empty (allowed: rosbag2 then skips the type check).
    pub type_description_hash: String,
}

impl TopicSpec {
    /// A topic of a type in `radar_msgs`' registry (`package/msg/Type` or `package/Type`),
    /// with the QoS [`radar_msgs::topics`] gives it if it is a RADAR topic of that type, else
    /// [`Qos::DEFAULT`].
    pub fn new(name: &str, type_name: &str) -> Result<Self, BagError> {
        let info = registry::type_info(type_name).ok_or_else(|| BagError::UnknownType {
            type_name: type_name.to_owned(),
        })?;
        let qos = topics::find(name)
            .filter(|t| t.type_name == info.type_name)
            .map_or(Qos::DEFAULT, |t| t.qos);
        Ok(Self {
            name: name.to_owned(),
            type_name: info.type_name.to_owned(),
            schema_encoding: radar_msgs::schema::ENCODING.to_owned(),
            schema_text: info.schema_text(),
            offered_qos_profiles: qos.offered_qos_profiles_yaml(),
            type_description_hash: String::new(),
        })
    }

    /// A topic of type `M` (QoS as for [`TopicSpec::new`]).
    pub fn of<M: RosMessage>(name: &str) -> Self {
        let qos = topics::find(name)
            .filter(|t| t.type_name == M::TYPE_NAME)
            .map_or(Qos::DEFAULT, |t| t.qos);
        Self {
            name: name.to_owned(),
            type_name: M::TYPE_NAME.to_owned(),
            schema_encoding: radar_msgs::schema::ENCODING.to_owned(),
            schema_text: M::schema_text(),
            offered_qos_profiles: qos.offered_qos_profiles_yaml(),
            type_description_hash: String::new(),
        }
    }

    /// A RADAR topic from [`radar_msgs::topics`], with its QoS.
    pub fn from_topic<M: RosMessage>(topic: &Topic<M>) -> Self {
        Self::of::<M>(topic.name()).with_qos(&[topic.qos()])
    }

    /// A RADAR topic from [`radar_msgs::topics::ALL`].
    pub fn from_info(info: &TopicInfo) -> Self {
        let type_info = info.type_info();
        Self {
            name: info.name.to_owned(),
            type_name: info.type_name.to_owned(),
            schema_encoding: radar_msgs::schema::ENCODING.to_owned(),
            schema_text: type_info.schema_text(),
            offered_qos_profiles: info.qos.offered_qos_profiles_yaml(),
            type_description_hash: String::new(),
        }
    }

    /// The same topic with these offered QoS profiles (e.g. what a recorder discovered).
    pub fn with_qos(mut self, profiles: &[Qos]) -> Self {
        self.offered_qos_profiles = topics::offered_qos_profiles_yaml(profiles);
        self
    }

    /// The same topic with a RIHS01 type hash.
    pub fn with_type_hash(mut self, hash: impl Into<String>) -> Self {
        self.type_description_hash = hash.into();
        self
    }

    fn validate(&self) -> Result<(), BagError> {
        TopicName::new(self.name.as_str()).map_err(|e| BagError::InvalidTopic {
            topic: self.name.clone(),
            reason: e.to_string(),
        })?;
        let parts: Vec<&str> = self.type_name.split('/').collect();
        if parts.len() != 3 || parts.iter().any(|p| p.is_empty()) {
            return Err(BagError::InvalidTopic {
                topic: self.name.clone(),
                reason: format!(
                    "type {:?} is not of the form package/msg/Type",
                    self.type_name
                ),
            });
        }
        Ok(())
    }

    pub(crate) fn channel_metadata(&self) -> BTreeMap<String, String> {
        BTreeMap::from([
            (QOS_KEY.to_owned(), self.offered_qos_profiles.clone()),
            (TYPE_HASH_KEY.to_owned(), self.type_description_hash.clone()),
        ])
    }
}

/// The file an MCAP writer writes into: buffered, counting its bytes, answering position
/// queries without flushing (the writer asks at every chunk).
struct FileSink {
    file: BufWriter<File>,
    pos: u64,
    written: Arc<AtomicU64>,
}

impl Write for FileSink {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.file.write(buf)?;
        self.pos += n as u64;
        self.written.fetch_max(self.pos, Ordering::Relaxed);
        Ok(n)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.file.flush()
    }
}

impl Seek for FileSink {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        if pos == SeekFrom::Current(0) {
            return Ok(self.pos);
        }
        self.pos = self.file.seek(pos)?;
        Ok(self.pos)
    }

    fn stream_position(&mut self) -> io::Result<u64> {
        Ok(self.pos)
    }
}

/// Bytes a message record takes in a chunk (opcode, length, 22-byte header, payload).
pub(crate) const fn message_record_len(payload: usize) -> u64 {
    9 + 22 + payload as u64
}

/// One MCAP file being written, with the chunking and bookkeeping both the bag writer and
/// `recover` need.
pub(crate) struct McapFile {
    path: PathBuf,
    rel: String,
    mcap: Option<mcap::Writer<FileSink>>,
    sync_handle: File,
    written: Arc<AtomicU64>,
    chunk_size: u64,
    chunk_interval_ns: Option<u64>,
    chunk_max_age: Option<Duration>,
    sync: SyncPolicy,
    chunk_bytes: u64,
    chunk_first_log: Option<u64>,
    /// When the open chunk got its first message.
    chunk_opened: Option<Instant>,
    stats: FileMetadata,
    first_last: Option<(u64, u64)>,
}

impl McapFile {
    pub(crate) fn create(
        path: PathBuf,
        rel: String,
        options: &WriterOptions,
    ) -> Result<Self, BagError> {
        let file = File::create(&path).map_err(|e| BagError::io(&path, e))?;
        let sync_handle = file.try_clone().map_err(|e| BagError::io(&path, e))?;
        let written = Arc::new(AtomicU64::new(0));
        let sink = FileSink {
            file: BufWriter::with_capacity(1 << 16, file),
            pos: 0,
            written: Arc::clone(&written),
        };
        let write_options = mcap::WriteOptions::new()
            .profile("ros2")
            .library(crate::library_string())
            .compression(options.compression.to_mcap())
            .compression_level(options.compression_level)
            .compression_threads(options.compression_threads)
            // Chunks are closed by this writer (see `write`), whole: a chunk reaches the file
            // only complete, never as a half-written record.
            .chunk_size(None)
            .disable_seeking(true);
        let mcap = write_options
            .create(sink)
            .map_err(|e| BagError::mcap(&path, e))?;
        let mut file = Self {
            stats: FileMetadata {
                path: rel.clone(),
                starting_time_ns: 0,
                duration_ns: 0,
                message_count: 0,
            },
            path,
            rel,
            mcap: Some(mcap),
            sync_handle,
            written,
            chunk_size: options.chunk_size.max(1),
            chunk_interval_ns: options.chunk_interval_ns,
            chunk_max_age: options.chunk_max_age,
            sync: options.sync,
            chunk_bytes: 0,
            chunk_first_log: None,
            chunk_opened: None,
            first_last: None,
        };
        // rosbag2 records the distro in every file it opens.
        file.write_metadata_record(BTreeMap::from([(
            "ROS_DISTRO".to_owned(),
            options.ros_distro.clone(),
        )]))?;
        // The header and distro are on disk before the first chunk.
        file.flush_chunk()?;
        Ok(file)
    }

    fn writer(&mut self) -> Result<&mut mcap::Writer<FileSink>, BagError> {
        self.mcap.as_mut().ok_or_else(|| BagError::WriterFailed {
            reason: format!("{} is already closed", self.path.display()),
        })
    }

    pub(crate) fn path(&self) -> &Path {
        &self.path
    }

    /// Adds a schema and channel (deduplicated by content), returning the channel id.
    pub(crate) fn add_channel(
        &mut self,
        schema_name: &str,
        schema_encoding: &str,
        schema_data: &[u8],
        topic: &str,
        message_encoding: &str,
        metadata: &BTreeMap<String, String>,
    ) -> Result<u16, BagError> {
        let path = self.path.clone();
        let mcap = self.writer()?;
        let schema_id = mcap
            .add_schema(schema_name, schema_encoding, schema_data)
            .map_err(|e| BagError::mcap(&path, e))?;
        let channel = mcap
            .add_channel(schema_id, topic, message_encoding, metadata)
            .map_err(|e| BagError::mcap(&path, e))?;
        self.chunk_bytes += (schema_data.len() + topic.len() + 64) as u64;
        Ok(channel)
    }

    pub(crate) fn add_topic(&mut self, spec: &TopicSpec) -> Result<u16, BagError> {
        self.add_channel(
            &spec.type_name,
            &spec.schema_encoding,
            spec.schema_text.as_bytes(),
            &spec.name,
            "cdr",
            &spec.channel_metadata(),
        )
    }

    /// Writes one message; closes the chunk when it is full. Returns whether a chunk was
    /// closed (and written out).
    pub(crate) fn write(
        &mut self,
        channel_id: u16,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<bool, BagError> {
        let mut closed = self.close_aged_chunk()?;
        if let (Some(interval), Some(first)) = (self.chunk_interval_ns, self.chunk_first_log)
            && log_time.saturating_sub(first) >= interval
        {
            self.flush_chunk()?;
            closed = true;
        }
        let path = self.path.clone();
        self.writer()?
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id,
                    sequence,
                    log_time,
                    publish_time,
                },
                data,
            )
            .map_err(|e| BagError::mcap(&path, e))?;
        self.chunk_first_log.get_or_insert(log_time);
        self.chunk_opened.get_or_insert_with(Instant::now);
        self.chunk_bytes += message_record_len(data.len());
        self.first_last = Some(match self.first_last {
            None => (log_time, log_time),
            Some((a, b)) => (a.min(log_time), b.max(log_time)),
        });
        self.stats.message_count += 1;
        if self.chunk_bytes >= self.chunk_size {
            self.flush_chunk()?;
            closed = true;
        }
        Ok(closed)
    }

    /// Closes the open chunk (if any) and hands everything written to the operating system.
    pub(crate) fn flush_chunk(&mut self) -> Result<(), BagError> {
        let path = self.path.clone();
        self.writer()?
            .flush()
            .map_err(|e| BagError::mcap(&path, e))?;
        if self.sync == SyncPolicy::EveryChunk {
            self.sync_handle
                .sync_data()
                .map_err(|e| BagError::io(&path, e))?;
        }
        self.chunk_bytes = 0;
        self.chunk_first_log = None;
        self.chunk_opened = None;
        Ok(())
    }

    /// Closes the open chunk when it is older than `chunk_max_age`; returns whether it did.
    pub(crate) fn close_aged_chunk(&mut self) -> Result<bool, BagError> {
        let aged = match (self.chunk_max_age, self.chunk_opened) {
            (Some(age), Some(opened)) => opened.elapsed() >= age,
            _ => false,
        };
        if aged {
            self.flush_chunk()?;
        }
        Ok(aged)
    }

    pub(crate) fn write_metadata_record(
        &mut self,
        entries: BTreeMap<String, String>,
    ) -> Result<(), BagError> {
        let path = self.path.clone();
        self.writer()?
            .write_metadata(&mcap::records::Metadata {
                name: "rosbag2".to_owned(),
                metadata: entries,
            })
            .map_err(|e| BagError::mcap(&path, e))
    }

    /// Bytes on disk (or handed to the OS) so far.
    pub(crate) fn bytes_written(&self) -> u64 {
        self.written.load(Ordering::Relaxed)
    }

    pub(crate) fn message_count(&self) -> u64 {
        self.stats.message_count
    }

    pub(crate) fn first_log_time(&self) -> Option<u64> {
        self.first_last.map(|(first, _)| first)
    }

    /// This file's entry in `metadata.yaml`, as of now.
    pub(crate) fn stats(&self) -> FileMetadata {
        let mut stats = self.stats.clone();
        if let Some((first, last)) = self.first_last {
            stats.starting_time_ns = first;
            stats.duration_ns = last - first;
        }
        stats
    }

    pub(crate) fn rel(&self) -> &str {
        &self.rel
    }

    /// Writes the summary and footer, flushes and (per policy) syncs.
    pub(crate) fn finish(mut self, sync: bool) -> Result<FileMetadata, BagError> {
        let stats = self.stats();
        let path = self.path.clone();
        let mut mcap = self.mcap.take().ok_or_else(|| BagError::WriterFailed {
            reason: format!("{} is already closed", path.display()),
        })?;
        mcap.finish().map_err(|e| BagError::mcap(&path, e))?;
        let mut sink = mcap.into_inner();
        sink.flush().map_err(|e| BagError::io(&path, e))?;
        if sync && self.sync != SyncPolicy::Never {
            self.sync_handle
                .sync_all()
                .map_err(|e| BagError::io(&path, e))?;
        }
        Ok(stats)
    }
}

impl std::fmt::Debug for McapFile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapFile")
            .field("path", &self.path)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

#[derive(Debug)]
struct TopicEntry {
    spec: TopicSpec,
    count: u64,
    sequence: u32,
}

/// Writes a rosbag2-compatible MCAP bag directory.
///
/// Create it with [`BagWriter::create`], write with [`BagWriter::write`] (typed) or
/// [`BagWriter::write_raw`] (CDR bytes, e.g. from DDS), end with [`BagWriter::finish`].
/// Topics are registered on first use or up front with [`BagWriter::add_topic`]. Dropping an
/// unfinished writer finishes it, ignoring errors; a writer that is never dropped (a killed
/// process) leaves every closed chunk on disk for [`crate::recover`].
#[derive(Debug)]
pub struct BagWriter {
    dir: PathBuf,
    stem: String,
    options: WriterOptions,
    topics: Vec<TopicEntry>,
    by_name: HashMap<String, usize>,
    file: Option<McapFile>,
    /// Channel id of each topic in the current file.
    channels: Vec<Option<u16>>,
    closed_files: Vec<FileMetadata>,
    next_index: usize,
    bounds: Option<(u64, u64)>,
    message_count: u64,
    last_metadata: Instant,
    failed: Option<String>,
    finished: bool,
}

const PROBE_FILE: &str = ".radar-bag-probe";

impl BagWriter {
    /// Creates the bag directory `dir` (which must not exist, or be empty), checks that it can
    /// be written — a probe file of about one chunk is written, synced and removed, so a full
    /// disk or a read-only place fails here, before recording starts — and opens the first
    /// file.
    pub fn create(dir: impl AsRef<Path>, options: WriterOptions) -> Result<Self, BagError> {
        let dir = dir.as_ref().to_owned();
        let created = prepare_directory(&dir)?;
        if let Err(err) = probe(&dir, options.chunk_size) {
            if created {
                let _ = fs::remove_dir(&dir);
            }
            return Err(err);
        }
        let stem = options.file_stem.clone().unwrap_or_else(|| {
            fs::canonicalize(&dir)
                .ok()
                .as_deref()
                .unwrap_or(&dir)
                .file_name()
                .and_then(|n| n.to_str())
                .filter(|n| !n.is_empty())
                .unwrap_or("bag")
                .to_owned()
        });
        let mut writer = Self {
            dir,
            stem,
            options,
            topics: Vec::new(),
            by_name: HashMap::new(),
            file: None,
            channels: Vec::new(),
            closed_files: Vec::new(),
            next_index: 0,
            bounds: None,
            message_count: 0,
            last_metadata: Instant::now(),
            failed: None,
            finished: false,
        };
        writer.open_next_file()?;
        writer.write_metadata_yaml()?;
        Ok(writer)
    }

    /// The bag directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Messages written so far.
    pub fn message_count(&self) -> u64 {
        self.message_count
    }

    /// The file being written.
    pub fn current_file(&self) -> Option<&Path> {
        self.file.as_ref().map(McapFile::path)
    }

    /// Registers a topic before its first message (so it is listed even if none comes).
    /// Registering the same topic again with the same spec is a no-op; with another spec, an
    /// error.
    pub fn add_topic(&mut self, spec: TopicSpec) -> Result<(), BagError> {
        self.topic_index(spec).map(|_| ())
    }

    fn topic_index(&mut self, spec: TopicSpec) -> Result<usize, BagError> {
        if let Some(&idx) = self.by_name.get(&spec.name) {
            let known = &self.topics[idx].spec;
            if known.type_name != spec.type_name {
                return Err(BagError::TopicTypeMismatch {
                    topic: spec.name,
                    registered: known.type_name.clone(),
                    written: spec.type_name,
                });
            }
            if *known != spec {
                return Err(BagError::TopicExists { topic: spec.name });
            }
            return Ok(idx);
        }
        spec.validate()?;
        if self.topics.len() >= usize::from(u16::MAX) {
            return Err(BagError::TooManyTopics {
                count: self.topics.len() + 1,
            });
        }
        let idx = self.topics.len();
        self.by_name.insert(spec.name.clone(), idx);
        self.topics.push(TopicEntry {
            spec,
            count: 0,
            sequence: 0,
        });
        self.channels.push(None);
        // Listed in the current file at once, as rosbag2 creates a topic when it is added.
        if self.check_usable().is_ok() {
            self.guarded(|w| w.channel_for(idx).map(|_| ()))?;
        }
        Ok(idx)
    }

    /// Writes a typed message; the topic is registered on first use with
    /// [`TopicSpec::of`]. Times are ns since the epoch: `log_time` when it was received (or
    /// recorded), `publish_time` when it was sent.
    pub fn write<M: RosMessage>(
        &mut self,
        topic: &str,
        message: &M,
        log_time: u64,
        publish_time: u64,
    ) -> Result<(), BagError> {
        let idx = match self.by_name.get(topic) {
            Some(&idx) => {
                let registered = &self.topics[idx].spec.type_name;
                if registered != M::TYPE_NAME {
                    return Err(BagError::TopicTypeMismatch {
                        topic: topic.to_owned(),
                        registered: registered.clone(),
                        written: M::TYPE_NAME.to_owned(),
                    });
                }
                idx
            }
            None => self.topic_index(TopicSpec::of::<M>(topic))?,
        };
        self.write_index(idx, &message.to_cdr(), log_time, publish_time)
    }

    /// Writes a CDR payload (encapsulation header included) of type `type_name`; an unknown
    /// topic is registered with [`TopicSpec::new`], which needs the type in `radar_msgs`'
    /// registry (register other types with [`BagWriter::add_topic`] first).
    pub fn write_raw(
        &mut self,
        topic: &str,
        type_name: &str,
        cdr: &[u8],
        log_time: u64,
        publish_time: u64,
    ) -> Result<(), BagError> {
        if cdr.len() < 4 {
            return Err(BagError::ShortPayload {
                topic: topic.to_owned(),
                len: cdr.len(),
            });
        }
        let idx = match self.by_name.get(topic) {
            Some(&idx) => {
                let registered = &self.topics[idx].spec.type_name;
                let same = registered == type_name
                    || registry::type_info(type_name).is_some_and(|t| t.type_name == registered);
                if !same {
                    return Err(BagError::TopicTypeMismatch {
                        topic: topic.to_owned(),
                        registered: registered.clone(),
                        written: type_name.to_owned(),
                    });
                }
                idx
            }
            None => self.topic_index(TopicSpec::new(topic, type_name)?)?,
        };
        self.write_index(idx, cdr, log_time, publish_time)
    }

    fn check_usable(&self) -> Result<(), BagError> {
        if let Some(reason) = &self.failed {
            return Err(BagError::WriterFailed {
                reason: reason.clone(),
            });
        }
        if self.finished {
            return Err(BagError::WriterFailed {
                reason: "the bag is finished".to_owned(),
            });
        }
        Ok(())
    }

    /// Runs a step that writes to disk; a failure makes the writer refuse further writes.
    fn guarded<T>(
        &mut self,
        step: impl FnOnce(&mut Self) -> Result<T, BagError>,
    ) -> Result<T, BagError> {
        self.check_usable()?;
        let result = step(self);
        if let Err(err) = &result {
            self.failed = Some(err.to_string());
        }
        result
    }

    fn write_index(
        &mut self,
        idx: usize,
        cdr: &[u8],
        log_time: u64,
        publish_time: u64,
    ) -> Result<(), BagError> {
        self.guarded(|w| {
            if w.should_split(log_time) {
                w.split_now()?;
            }
            let channel = w.channel_for(idx)?;
            let entry = &mut w.topics[idx];
            entry.sequence = entry.sequence.wrapping_add(1);
            let sequence = entry.sequence;
            let file = w
                .file
                .as_mut()
                .expect("internal bug: a writer that is not finished has a file");
            let closed = file.write(channel, sequence, log_time, publish_time, cdr)?;
            w.topics[idx].count += 1;
            w.message_count += 1;
            w.bounds = Some(match w.bounds {
                None => (log_time, log_time),
                Some((a, b)) => (a.min(log_time), b.max(log_time)),
            });
            if closed
                && w.options
                    .metadata_interval
                    .is_some_and(|interval| w.last_metadata.elapsed() >= interval)
            {
                w.write_metadata_yaml()?;
            }
            Ok(())
        })
    }

    fn channel_for(&mut self, idx: usize) -> Result<u16, BagError> {
        if let Some(id) = self.channels[idx] {
            return Ok(id);
        }
        let file = self
            .file
            .as_mut()
            .expect("internal bug: a writer that is not finished has a file");
        let id = file.add_topic(&self.topics[idx].spec)?;
        self.channels[idx] = Some(id);
        Ok(id)
    }

    fn should_split(&self, log_time: u64) -> bool {
        let Some(file) = &self.file else {
            return false;
        };
        if file.message_count() == 0 {
            return false;
        }
        let by_size = self
            .options
            .max_bag_size
            .is_some_and(|max| file.bytes_written() >= max);
        let by_time = match (self.options.max_bag_duration_ns, file.first_log_time()) {
            (Some(max), Some(first)) => log_time.saturating_sub(first) > max,
            _ => false,
        };
        by_size || by_time
    }

    /// Closes the current file and continues in a new one (as a size or duration limit
    /// would).
    pub fn split(&mut self) -> Result<(), BagError> {
        self.guarded(Self::split_now)
    }

    fn split_now(&mut self) -> Result<(), BagError> {
        if let Some(file) = self.file.take() {
            self.closed_files.push(file.finish(true)?);
        }
        self.open_next_file()?;
        // Every file lists every topic, as rosbag2's do.
        for idx in 0..self.topics.len() {
            self.channel_for(idx)?;
        }
        self.write_metadata_yaml()
    }

    fn open_next_file(&mut self) -> Result<(), BagError> {
        let rel = format!("{}_{}.mcap", self.stem, self.next_index);
        self.next_index += 1;
        let file = McapFile::create(self.dir.join(&rel), rel, &self.options)?;
        self.file = Some(file);
        self.channels.iter_mut().for_each(|c| *c = None);
        Ok(())
    }

    /// Closes the open chunk if it is older than [`WriterOptions::chunk_max_age`] (and then
    /// rewrites `metadata.yaml` when [`WriterOptions::metadata_interval`] is due). A live
    /// recorder calls it between waits, so a chunk never stays open much longer than the age
    /// limit, messages or not. Returns whether a chunk was closed.
    pub fn tick(&mut self) -> Result<bool, BagError> {
        self.guarded(|w| {
            let Some(file) = w.file.as_mut() else {
                return Ok(false);
            };
            let closed = file.close_aged_chunk()?;
            if closed
                && w.options
                    .metadata_interval
                    .is_some_and(|interval| w.last_metadata.elapsed() >= interval)
            {
                w.write_metadata_yaml()?;
            }
            Ok(closed)
        })
    }

    /// Closes the open chunk, hands it to the operating system and rewrites `metadata.yaml`:
    /// after this everything written so far survives a crash.
    pub fn flush(&mut self) -> Result<(), BagError> {
        self.guarded(|w| {
            if let Some(file) = w.file.as_mut() {
                file.flush_chunk()?;
            }
            w.write_metadata_yaml()
        })
    }

    /// The bag's `metadata.yaml` contents as of now.
    pub fn metadata(&self) -> BagMetadata {
        let mut files = self.closed_files.clone();
        if let Some(file) = &self.file {
            files.push(file.stats());
        }
        let (start, end) = self.bounds.unwrap_or((0, 0));
        BagMetadata {
            starting_time_ns: start,
            duration_ns: end - start,
            message_count: self.message_count,
            topics: self
                .topics
                .iter()
                .map(|t| TopicMetadata {
                    name: t.spec.name.clone(),
                    type_name: t.spec.type_name.clone(),
                    serialization_format: "cdr".to_owned(),
                    offered_qos_profiles: t.spec.offered_qos_profiles.clone(),
                    type_description_hash: t.spec.type_description_hash.clone(),
                    message_count: t.count,
                })
                .collect(),
            relative_file_paths: files.iter().map(|f| f.path.clone()).collect(),
            files,
            custom_data: self.options.custom_data.clone(),
            ros_distro: self.options.ros_distro.clone(),
            ..BagMetadata::default()
        }
    }

    fn write_metadata_yaml(&mut self) -> Result<(), BagError> {
        self.metadata().write_atomic(&self.dir)?;
        self.last_metadata = Instant::now();
        Ok(())
    }

    /// Finishes the bag: closes the last file (summary section, footer), syncs it and writes
    /// the final `metadata.yaml`, which it returns.
    pub fn finish(mut self) -> Result<BagMetadata, BagError> {
        self.finish_inner()
    }

    fn finish_inner(&mut self) -> Result<BagMetadata, BagError> {
        if self.finished {
            return Ok(self.metadata());
        }
        self.finished = true;
        if let Some(mut file) = self.file.take() {
            // rosbag2 stores the bag's metadata in each file it closes, without the top key.
            let mut meta = self.metadata();
            meta.relative_file_paths = vec![file.rel().to_owned()];
            meta.files = vec![file.stats()];
            let serialized = meta
                .to_yaml()
                .lines()
                .skip(1)
                .map(|l| l.strip_prefix("  ").unwrap_or(l))
                .collect::<Vec<_>>()
                .join("\n");
            let closed = file
                .write_metadata_record(BTreeMap::from([(
                    "serialized_metadata".to_owned(),
                    serialized,
                )]))
                .and_then(|()| file.finish(true));
            match closed {
                Ok(stats) => self.closed_files.push(stats),
                Err(err) => {
                    self.failed = Some(err.to_string());
                    return Err(err);
                }
            }
        }
        let meta = self.metadata();
        meta.write_atomic(&self.dir)?;
        Ok(meta)
    }
}

impl Drop for BagWriter {
    fn drop(&mut self) {
        if !self.finished {
            let _ = self.finish_inner();
        }
    }
}

/// Creates `dir` or checks that the existing one is an empty directory. Returns whether it
/// was created.
fn prepare_directory(dir: &Path) -> Result<bool, BagError> {
    match fs::metadata(dir) {
        Ok(meta) if !meta.is_dir() => Err(BagError::NotADirectory {
            path: dir.to_owned(),
        }),
        Ok(_) => {
            let entries = fs::read_dir(dir).map_err(|e| BagError::io(dir, e))?.count();
            if entries > 0 {
                Err(BagError::DirectoryNotEmpty {
                    path: dir.to_owned(),
                    entries,
                })
            } else {
                Ok(false)
            }
        }
        Err(e) if e.kind() == io::ErrorKind::NotFound => {
            fs::create_dir_all(dir).map_err(|source| unwritable(dir, source))?;
            Ok(true)
        }
        // E.g. a path below a regular file.
        Err(e) => Err(unwritable(dir, e)),
    }
}

fn unwritable(path: &Path, source: io::Error) -> BagError {
    if source.kind() == io::ErrorKind::StorageFull {
        BagError::DiskFull {
            path: path.to_owned(),
            source,
        }
    } else {
        BagError::Unwritable {
            path: path.to_owned(),
            source,
        }
    }
}

/// Writes, syncs and removes a file of about one chunk of incompressible bytes.
fn probe(dir: &Path, chunk_size: u64) -> Result<(), BagError> {
    let path = dir.join(PROBE_FILE);
    let size = chunk_size.clamp(64 << 10, 4 << 20) as usize;
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut bytes = Vec::with_capacity(size);
    while bytes.len() < size {
        // xorshift64: not zeros, which a compressing file system would not store.
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        bytes.extend_from_slice(&state.to_le_bytes());
    }
    let result = (|| -> io::Result<()> {
        let mut file = File::create(&path)?;
        file.write_all(&bytes)?;
        file.sync_all()
    })();
    let _ = fs::remove_file(&path);
    result.map_err(|source| unwritable(dir, source))
}

#[cfg(test)]
pub(crate) fn probe_for_test(dir: &Path) -> Result<(), BagError> {
    probe(dir, 1 << 16)
}
