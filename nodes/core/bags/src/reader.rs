//! [`BagReader`]: opens a bag directory (or one `.mcap` file), lists it, and yields its
//! messages in log-time order across split files.
//!
//! Files are streamed chunk by chunk. Order within a file comes from the summary's chunk
//! index: after a chunk is decoded, its messages that no later chunk can precede (log time at
//! most the earliest start of the chunks after it) are released, so memory holds about one
//! chunk for files written in arrival order, and the order is exact however chunks overlap.
//! A file without a chunk index (or with messages outside chunks) is read whole, then sorted.
//! Files are merged by log time, each opened when its first message is due; equal log times
//! keep file order.

use std::cmp::{Ordering, Reverse};
use std::collections::{BTreeMap, BinaryHeap, HashMap, HashSet};
use std::fmt;
use std::fs::{self, File};
use std::io::{BufReader, Cursor, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use radar_msgs::{RosMessage, registry};
use serde::Serialize;

use crate::BagError;
use crate::metadata::{BagMetadata, METADATA_FILE};
use crate::records::{self, MAGIC, op};
use crate::scan::{self, ChunkItem, FramingError, RecordReader};
use crate::writer::{QOS_KEY, TYPE_HASH_KEY};

/// One message read from a bag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagMessage {
    /// Topic name.
    pub topic: Arc<str>,
    /// Message type, `package/msg/Type` (the channel's schema name).
    pub type_name: Arc<str>,
    /// When it was received or recorded, ns since the epoch.
    pub log_time: u64,
    /// When it was sent, ns since the epoch.
    pub publish_time: u64,
    /// The channel's sequence number.
    pub sequence: u32,
    /// The CDR payload, encapsulation header included.
    pub data: Vec<u8>,
}

impl BagMessage {
    /// Decodes the payload as `M`, checking the type name first.
    pub fn decode<M: RosMessage>(&self) -> Result<M, BagError> {
        if *self.type_name != *M::TYPE_NAME {
            return Err(BagError::TopicTypeMismatch {
                topic: self.topic.to_string(),
                registered: self.type_name.to_string(),
                written: M::TYPE_NAME.to_owned(),
            });
        }
        M::from_cdr(&self.data).map_err(|source| self.decode_error(source))
    }

    /// Decodes the payload as JSON with `radar_msgs`' registry (NaN becomes `null`).
    pub fn to_json(&self) -> Result<serde_json::Value, BagError> {
        registry::decode_to_json(&self.type_name, &self.data)
            .map_err(|source| self.decode_error(source))
    }

    fn decode_error(&self, source: radar_msgs::MsgError) -> BagError {
        BagError::Decode {
            topic: self.topic.to_string(),
            type_name: self.type_name.to_string(),
            log_time: self.log_time,
            source,
        }
    }
}

/// One message decoded for `radar bag echo`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EchoMessage {
    /// Topic name.
    pub topic: String,
    /// Receive time, ns since the epoch.
    pub log_time: u64,
    /// Send time, ns since the epoch.
    pub publish_time: u64,
    /// The message as JSON.
    pub message: serde_json::Value,
}

/// A channel as the reader uses it.
#[derive(Debug, Clone)]
pub(crate) struct ChannelInfo {
    pub topic: Arc<str>,
    pub type_name: Arc<str>,
    pub qos: String,
    pub type_hash: String,
}

/// A topic of a bag, for [`BagInfo`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct TopicInfo {
    /// Topic name.
    pub name: String,
    /// Message type.
    pub type_name: String,
    /// Messages on it.
    pub message_count: u64,
    /// `cdr`.
    pub serialization_format: String,
    /// Offered QoS profiles, YAML.
    pub offered_qos_profiles: String,
    /// RIHS01 type hash, or empty.
    pub type_description_hash: String,
}

/// One file of a bag, for [`BagInfo`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct FileInfo {
    /// Path relative to the bag directory (or the file name).
    pub path: String,
    /// Size, bytes.
    pub size_bytes: u64,
    /// Messages in it.
    pub message_count: u64,
    /// First log time, ns (`None`: no messages).
    pub start_time_ns: Option<u64>,
    /// Last log time, ns.
    pub end_time_ns: Option<u64>,
    /// Chunks in it.
    pub chunk_count: u64,
    /// Chunk compressions used (`""` for none), e.g. `["zstd"]`.
    pub compression: Vec<String>,
    /// The MCAP header's library string.
    pub library: String,
}

/// What `radar bag info` prints: the topics, counts, times and files of a bag.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct BagInfo {
    /// The bag directory or file.
    pub path: PathBuf,
    /// `mcap`.
    pub storage_identifier: String,
    /// `ros_distro` from `metadata.yaml`, if there is one.
    pub ros_distro: Option<String>,
    /// Messages in the bag.
    pub message_count: u64,
    /// First log time, ns (`None`: no messages).
    pub start_time_ns: Option<u64>,
    /// Last log time, ns.
    pub end_time_ns: Option<u64>,
    /// `end - start`, ns.
    pub duration_ns: u64,
    /// Chunk compressions used across the files.
    pub compression: Vec<String>,
    /// Bytes in all files.
    pub size_bytes: u64,
    /// Topics, in the order the bag lists them.
    pub topics: Vec<TopicInfo>,
    /// Files, in bag order.
    pub files: Vec<FileInfo>,
}

fn seconds(ns: u64) -> String {
    format!("{}.{:09}", ns / 1_000_000_000, ns % 1_000_000_000)
}

fn bytes(n: u64) -> String {
    const UNITS: [&str; 4] = ["B", "KiB", "MiB", "GiB"];
    let mut value = n as f64;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < UNITS.len() {
        value /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{n} B")
    } else {
        format!("{value:.1} {}", UNITS[unit])
    }
}

impl fmt::Display for BagInfo {
    /// Like `ros2 bag info`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "Files:             {}",
            self.files.first().map_or("", |x| x.path.as_str())
        )?;
        for file in self.files.iter().skip(1) {
            writeln!(f, "                   {}", file.path)?;
        }
        writeln!(f, "Bag size:          {}", bytes(self.size_bytes))?;
        writeln!(f, "Storage id:        {}", self.storage_identifier)?;
        if let Some(distro) = &self.ros_distro {
            writeln!(f, "ROS Distro:        {distro}")?;
        }
        writeln!(f, "Duration:          {}s", seconds(self.duration_ns))?;
        match (self.start_time_ns, self.end_time_ns) {
            (Some(start), Some(end)) => {
                writeln!(f, "Start:             {}s", seconds(start))?;
                writeln!(f, "End:               {}s", seconds(end))?;
            }
            _ => writeln!(f, "Start/End:         (no messages)")?,
        }
        writeln!(f, "Messages:          {}", self.message_count)?;
        let compression = if self.compression.iter().all(String::is_empty) {
            "none".to_owned()
        } else {
            self.compression
                .iter()
                .filter(|c| !c.is_empty())
                .cloned()
                .collect::<Vec<_>>()
                .join(", ")
        };
        writeln!(f, "Chunk compression: {compression}")?;
        let width = self.topics.iter().map(|t| t.name.len()).max().unwrap_or(0);
        for (i, topic) in self.topics.iter().enumerate() {
            let label = if i == 0 {
                "Topic information: "
            } else {
                "                   "
            };
            writeln!(
                f,
                "{label}Topic: {:width$} | Type: {} | Count: {} | Serialization Format: {}",
                topic.name, topic.type_name, topic.message_count, topic.serialization_format
            )?;
        }
        if self.topics.is_empty() {
            writeln!(f, "Topic information: (none)")?;
        }
        Ok(())
    }
}

/// A file's header, channels and summary, read when the bag is opened.
#[derive(Debug)]
pub(crate) struct OpenedFile {
    pub path: PathBuf,
    pub rel: String,
    pub size: u64,
    pub library: String,
    /// Offset just after the header record.
    pub data_start: u64,
    pub channels: HashMap<u16, Arc<ChannelInfo>>,
    /// Chunk start offsets and message start times, by offset.
    pub chunks: Vec<(u64, u64)>,
    pub compressions: Vec<String>,
    pub stats: Option<records::Statistics>,
}

/// Checks that `path` starts like an MCAP file of profile `ros2`; returns the header and the
/// offset after it.
pub(crate) fn read_header(
    path: &Path,
    file: &mut File,
    size: u64,
) -> Result<(records::Header, u64), BagError> {
    if size == 0 {
        return Err(BagError::NotMcap {
            path: path.to_owned(),
            reason: "the file is empty".to_owned(),
        });
    }
    let mut head = vec![0u8; size.min(8) as usize];
    file.read_exact(&mut head)
        .map_err(|e| BagError::io(path, e))?;
    if head != MAGIC[..head.len()] || head.len() < MAGIC.len() {
        if head.len() < MAGIC.len() && head == MAGIC[..head.len()] {
            return Err(BagError::Incomplete {
                path: path.to_owned(),
                reason: format!("only {size} bytes, not even the 8-byte magic"),
            });
        }
        return Err(BagError::NotMcap {
            path: path.to_owned(),
            reason: format!(
                "it starts with {}, not the MCAP magic 89 4d 43 41 50 30 0d 0a",
                hex(&head)
            ),
        });
    }
    let mut records = RecordReader::new(BufReader::new(&mut *file), 8, size, false);
    let framing = |e: FramingError| match e {
        FramingError::Truncated { reason, .. } => BagError::Incomplete {
            path: path.to_owned(),
            reason: format!("cut short in its header record: {reason}"),
        },
        FramingError::Io(e) => BagError::io(path, e),
    };
    let Some((offset, opcode)) = records.next_record().map_err(framing)? else {
        return Err(BagError::Incomplete {
            path: path.to_owned(),
            reason: "nothing after the magic".to_owned(),
        });
    };
    if opcode != op::HEADER {
        return Err(BagError::Corrupt {
            path: path.to_owned(),
            offset,
            reason: format!(
                "the first record is a {} record, not the header",
                records::opcode_name(opcode)
            ),
        });
    }
    let header = records::header(records.body()).map_err(|reason| BagError::Corrupt {
        path: path.to_owned(),
        offset,
        reason,
    })?;
    if header.profile != "ros2" {
        return Err(BagError::WrongProfile {
            path: path.to_owned(),
            profile: header.profile,
        });
    }
    Ok((header, records.position()))
}

fn hex(bytes: &[u8]) -> String {
    bytes
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Checks a channel's encodings and links it to its schema.
pub(crate) fn channel_info(
    path: &Path,
    channel: &records::Channel,
    schemas: &HashMap<u16, records::Schema>,
) -> Result<ChannelInfo, BagError> {
    if channel.message_encoding != "cdr" {
        return Err(BagError::UnsupportedMessageEncoding {
            path: path.to_owned(),
            topic: channel.topic.clone(),
            encoding: channel.message_encoding.clone(),
        });
    }
    let schema =
        schemas
            .get(&channel.schema_id)
            .ok_or_else(|| BagError::UnknownSchemaEncoding {
                path: path.to_owned(),
                topic: channel.topic.clone(),
                encoding: if channel.schema_id == 0 {
                    "(no schema)".to_owned()
                } else {
                    format!("(schema {} is not defined)", channel.schema_id)
                },
            })?;
    if schema.encoding != "ros2msg" && schema.encoding != "ros2idl" {
        return Err(BagError::UnknownSchemaEncoding {
            path: path.to_owned(),
            topic: channel.topic.clone(),
            encoding: schema.encoding.clone(),
        });
    }
    Ok(ChannelInfo {
        topic: Arc::from(channel.topic.as_str()),
        type_name: Arc::from(schema.name.as_str()),
        qos: channel.metadata.get(QOS_KEY).cloned().unwrap_or_default(),
        type_hash: channel
            .metadata
            .get(TYPE_HASH_KEY)
            .cloned()
            .unwrap_or_default(),
    })
}

/// Footer plus end magic.
const FOOTER_AND_MAGIC: u64 = 9 + 20 + 8;

/// Reads the footer at the end of a file: `Err(reason)` when the file does not end with one.
pub(crate) fn read_footer(
    file: &mut File,
    size: u64,
    data_start: u64,
) -> Result<Result<(u64, records::Footer), String>, std::io::Error> {
    if size < data_start + FOOTER_AND_MAGIC {
        return Ok(Err("it ends before a footer could".to_owned()));
    }
    let footer_offset = size - FOOTER_AND_MAGIC;
    file.seek(SeekFrom::Start(footer_offset))?;
    let mut tail = [0u8; FOOTER_AND_MAGIC as usize];
    file.read_exact(&mut tail)?;
    if tail[29..] != MAGIC[..] {
        return Ok(Err(
            "it does not end with the MCAP magic (no footer: the writer never finished it)"
                .to_owned(),
        ));
    }
    if tail[0] != op::FOOTER || tail[1..9] != 20u64.to_le_bytes() {
        return Ok(Err("no footer record before the end magic".to_owned()));
    }
    Ok(records::footer(&tail[9..29]).map(|footer| (footer_offset, footer)))
}

/// The records of a summary section, read from memory.
pub(crate) struct SummarySection {
    pub schemas: HashMap<u16, records::Schema>,
    pub channels: Vec<records::Channel>,
    pub chunk_indexes: Vec<records::ChunkIndex>,
    pub stats: Option<records::Statistics>,
    /// CRC of the section and the footer up to its CRC field.
    pub crc: u32,
}

pub(crate) fn read_summary(
    path: &Path,
    file: &mut File,
    data_start: u64,
    footer_offset: u64,
    footer: &records::Footer,
) -> Result<Option<SummarySection>, BagError> {
    if footer.summary_start == 0 {
        return Ok(None);
    }
    if footer.summary_start < data_start || footer.summary_start > footer_offset {
        return Err(BagError::Corrupt {
            path: path.to_owned(),
            offset: footer_offset,
            reason: format!(
                "the footer's summary start {} is outside the file's records ({data_start}..{footer_offset})",
                footer.summary_start
            ),
        });
    }
    let len = footer_offset - footer.summary_start;
    let mut buf = vec![0u8; usize::try_from(len).unwrap_or(usize::MAX)];
    file.seek(SeekFrom::Start(footer.summary_start))
        .map_err(|e| BagError::io(path, e))?;
    file.read_exact(&mut buf)
        .map_err(|e| BagError::io(path, e))?;
    let mut crc = crate::crc::Crc32::new();
    crc.update(&buf);
    let mut footer_head = Vec::with_capacity(25);
    footer_head.push(op::FOOTER);
    footer_head.extend_from_slice(&20u64.to_le_bytes());
    footer_head.extend_from_slice(&footer.summary_start.to_le_bytes());
    footer_head.extend_from_slice(&footer.summary_offset_start.to_le_bytes());
    crc.update(&footer_head);
    let mut section = SummarySection {
        schemas: HashMap::new(),
        channels: Vec::new(),
        chunk_indexes: Vec::new(),
        stats: None,
        crc: crc.finish(),
    };
    let mut records = RecordReader::new(Cursor::new(&buf), 0, len, false);
    loop {
        let next = records.next_record().map_err(|e| match e {
            FramingError::Truncated { offset, reason } => BagError::Corrupt {
                path: path.to_owned(),
                offset: footer.summary_start + offset,
                reason: format!("summary section: {reason}"),
            },
            FramingError::Io(e) => BagError::io(path, e),
        })?;
        let Some((offset, opcode)) = next else { break };
        let corrupt = |reason: String| BagError::Corrupt {
            path: path.to_owned(),
            offset: footer.summary_start + offset,
            reason,
        };
        let body = records.body();
        match opcode {
            op::SCHEMA => {
                let schema = records::schema(body).map_err(corrupt)?;
                section.schemas.insert(schema.id, schema);
            }
            op::CHANNEL => section
                .channels
                .push(records::channel(body).map_err(corrupt)?),
            op::CHUNK_INDEX => section
                .chunk_indexes
                .push(records::chunk_index(body).map_err(corrupt)?),
            op::STATISTICS => section.stats = Some(records::statistics(body).map_err(corrupt)?),
            _ => {}
        }
    }
    Ok(Some(section))
}

/// Opens one MCAP file of a bag: header, footer, summary; checks profile and encodings.
pub(crate) fn open_file(path: &Path, rel: String) -> Result<OpenedFile, BagError> {
    let mut file = File::open(path).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            BagError::MissingFile {
                path: path.to_owned(),
            }
        } else {
            BagError::io(path, e)
        }
    })?;
    let size = file.metadata().map_err(|e| BagError::io(path, e))?.len();
    let (header, data_start) = read_header(path, &mut file, size)?;
    let (footer_offset, footer) =
        match read_footer(&mut file, size, data_start).map_err(|e| BagError::io(path, e))? {
            Ok(found) => found,
            Err(reason) => {
                return Err(BagError::Incomplete {
                    path: path.to_owned(),
                    reason,
                });
            }
        };
    let mut opened = OpenedFile {
        path: path.to_owned(),
        rel,
        size,
        library: header.library,
        data_start,
        channels: HashMap::new(),
        chunks: Vec::new(),
        compressions: Vec::new(),
        stats: None,
    };
    if let Some(summary) = read_summary(path, &mut file, data_start, footer_offset, &footer)? {
        for channel in &summary.channels {
            let info = channel_info(path, channel, &summary.schemas)?;
            opened.channels.insert(channel.id, Arc::new(info));
        }
        let mut chunks: Vec<(u64, u64)> = summary
            .chunk_indexes
            .iter()
            .map(|c| (c.chunk_start_offset, c.message_start_time))
            .collect();
        chunks.sort_unstable();
        opened.chunks = chunks;
        let mut compressions: Vec<String> = summary
            .chunk_indexes
            .iter()
            .map(|c| c.compression.clone())
            .collect();
        compressions.sort();
        compressions.dedup();
        opened.compressions = compressions;
        opened.stats = summary.stats;
    }
    Ok(opened)
}

/// The `*.mcap` files of a directory, ordered as rosbag2 numbers them (`name_2` before
/// `name_10`), then by name.
pub(crate) fn list_mcap_files(dir: &Path) -> Result<Vec<String>, BagError> {
    let mut names: Vec<String> = fs::read_dir(dir)
        .map_err(|e| BagError::io(dir, e))?
        .filter_map(Result::ok)
        .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
        .filter_map(|e| e.file_name().into_string().ok())
        .filter(|n| n.ends_with(".mcap") && !n.starts_with('.'))
        .collect();
    names.sort_by_key(|n| split_index(n));
    Ok(names)
}

/// `("run", 3)` for `run_3.mcap`; files without an index sort after.
pub(crate) fn split_index(name: &str) -> (String, u64, String) {
    let stem = name.strip_suffix(".mcap").unwrap_or(name);
    match stem.rsplit_once('_') {
        Some((base, index)) if !index.is_empty() && index.bytes().all(|b| b.is_ascii_digit()) => (
            base.to_owned(),
            index.parse().unwrap_or(u64::MAX),
            String::new(),
        ),
        _ => (stem.to_owned(), u64::MAX, name.to_owned()),
    }
}

/// A bag opened for reading.
#[derive(Debug)]
pub struct BagReader {
    path: PathBuf,
    metadata: Option<BagMetadata>,
    files: Vec<OpenedFile>,
}

impl BagReader {
    /// Opens a bag directory (reading `metadata.yaml` if it has one, else its `*.mcap` files)
    /// or a single `.mcap` file. Every file's header, footer and summary are checked now: a
    /// missing, foreign (not MCAP, profile not `ros2`, schema encoding not `ros2msg`/`ros2idl`,
    /// message encoding not `cdr`) or unfinished file is an error naming it.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, BagError> {
        let path = path.as_ref().to_owned();
        if let Some(name) = single_file_name(&path)? {
            let file = open_file(&path, name)?;
            return Ok(Self {
                path,
                metadata: None,
                files: vec![file],
            });
        }
        let metadata = if path.join(METADATA_FILE).is_file() {
            Some(BagMetadata::read(&path)?)
        } else {
            None
        };
        let names = match &metadata {
            Some(m) => {
                if !m.storage_identifier.is_empty() && m.storage_identifier != "mcap" {
                    return Err(BagError::Unsupported {
                        path: path.join(METADATA_FILE),
                        what: "storage",
                        detail: format!(
                            "storage_identifier is {:?}; only MCAP bags are read",
                            m.storage_identifier
                        ),
                    });
                }
                if !m.compression_mode.is_empty()
                    && !m.compression_mode.eq_ignore_ascii_case("none")
                {
                    return Err(BagError::Unsupported {
                        path: path.join(METADATA_FILE),
                        what: "rosbag2 compression",
                        detail: format!(
                            "compression_mode {:?} ({:?}); decompress the bag first (`ros2 bag convert`)",
                            m.compression_mode, m.compression_format
                        ),
                    });
                }
                if m.relative_file_paths.is_empty() {
                    list_mcap_files(&path)?
                } else {
                    m.relative_file_paths.clone()
                }
            }
            None => list_mcap_files(&path)?,
        };
        if names.is_empty() {
            return Err(BagError::EmptyBag { path });
        }
        let files = names
            .into_iter()
            .map(|name| open_file(&crate::metadata::inside_bag(&path, &name)?, name))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            path,
            metadata,
            files,
        })
    }

    /// The path opened.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// `metadata.yaml`, if the bag has one.
    pub fn metadata(&self) -> Option<&BagMetadata> {
        self.metadata.as_ref()
    }

    /// The files, in bag order.
    pub fn files(&self) -> Vec<&Path> {
        self.files.iter().map(|f| f.path.as_path()).collect()
    }

    /// Topics, counts, times and files. Counts come from each file's summary statistics (a
    /// file without them is scanned).
    pub fn info(&self) -> Result<BagInfo, BagError> {
        let mut topics: Vec<TopicInfo> = Vec::new();
        let mut topic_index: HashMap<String, usize> = HashMap::new();
        if let Some(meta) = &self.metadata {
            for t in &meta.topics {
                topic_index.insert(t.name.clone(), topics.len());
                topics.push(TopicInfo {
                    name: t.name.clone(),
                    type_name: t.type_name.clone(),
                    message_count: 0,
                    serialization_format: if t.serialization_format.is_empty() {
                        "cdr".into()
                    } else {
                        t.serialization_format.clone()
                    },
                    offered_qos_profiles: t.offered_qos_profiles.clone(),
                    type_description_hash: t.type_description_hash.clone(),
                });
            }
        }
        let mut files = Vec::new();
        let mut bounds: Option<(u64, u64)> = None;
        let mut compression = Vec::new();
        for file in &self.files {
            let counted;
            let (stats, channels) = match &file.stats {
                Some(stats) => (stats, &file.channels),
                None => {
                    counted = count_file(file)?;
                    (&counted.0, &counted.1)
                }
            };
            let mut ids: Vec<&u16> = channels.keys().collect();
            ids.sort();
            for id in ids {
                let channel = &channels[id];
                let idx = *topic_index
                    .entry(channel.topic.to_string())
                    .or_insert_with(|| {
                        topics.push(TopicInfo {
                            name: channel.topic.to_string(),
                            type_name: channel.type_name.to_string(),
                            message_count: 0,
                            serialization_format: "cdr".into(),
                            offered_qos_profiles: channel.qos.clone(),
                            type_description_hash: channel.type_hash.clone(),
                        });
                        topics.len() - 1
                    });
                topics[idx].message_count +=
                    stats.channel_message_counts.get(id).copied().unwrap_or(0);
            }
            let has = stats.message_count > 0;
            if has {
                bounds = Some(match bounds {
                    None => (stats.message_start_time, stats.message_end_time),
                    Some((a, b)) => (
                        a.min(stats.message_start_time),
                        b.max(stats.message_end_time),
                    ),
                });
            }
            for c in &file.compressions {
                if !compression.contains(c) {
                    compression.push(c.clone());
                }
            }
            files.push(FileInfo {
                path: file.rel.clone(),
                size_bytes: file.size,
                message_count: stats.message_count,
                start_time_ns: has.then_some(stats.message_start_time),
                end_time_ns: has.then_some(stats.message_end_time),
                chunk_count: file.chunks.len().max(stats.chunk_count as usize) as u64,
                compression: file.compressions.clone(),
                library: file.library.clone(),
            });
        }
        Ok(BagInfo {
            path: self.path.clone(),
            storage_identifier: "mcap".to_owned(),
            ros_distro: self
                .metadata
                .as_ref()
                .map(|m| m.ros_distro.clone())
                .filter(|d| !d.is_empty()),
            message_count: files.iter().map(|f| f.message_count).sum(),
            start_time_ns: bounds.map(|b| b.0),
            end_time_ns: bounds.map(|b| b.1),
            duration_ns: bounds.map_or(0, |(a, b)| b.saturating_sub(a)),
            compression,
            size_bytes: files.iter().map(|f| f.size_bytes).sum(),
            topics,
            files,
        })
    }

    /// Every message, in log-time order across files.
    pub fn messages(&self) -> Messages<'_> {
        Messages::new(self, None)
    }

    /// The messages of these topics, in log-time order.
    pub fn messages_on(&self, topics: &[&str]) -> Messages<'_> {
        Messages::new(self, Some(topics.iter().map(|t| (*t).to_owned()).collect()))
    }

    fn topic_types(&self) -> BTreeMap<String, String> {
        let mut out = BTreeMap::new();
        for file in &self.files {
            for channel in file.channels.values() {
                out.entry(channel.topic.to_string())
                    .or_insert_with(|| channel.type_name.to_string());
            }
        }
        if let Some(meta) = &self.metadata {
            for t in &meta.topics {
                out.entry(t.name.clone())
                    .or_insert_with(|| t.type_name.clone());
            }
        }
        out
    }

    /// `radar bag echo`: the messages of `topic`, decoded to JSON with `radar_msgs`' registry.
    /// An unknown topic or a type the registry lacks is an error now; a message that does
    /// not decode is an error item.
    pub fn echo(
        &self,
        topic: &str,
    ) -> Result<impl Iterator<Item = Result<EchoMessage, BagError>> + '_, BagError> {
        let types = self.topic_types();
        let type_name = types.get(topic).ok_or_else(|| BagError::UnknownTopic {
            topic: topic.to_owned(),
            available: types.keys().cloned().collect::<Vec<_>>().join(", "),
        })?;
        if registry::type_info(type_name).is_none() {
            return Err(BagError::UnknownType {
                type_name: type_name.clone(),
            });
        }
        Ok(self.messages_on(&[topic]).map(|m| {
            let m = m?;
            Ok(EchoMessage {
                topic: m.topic.to_string(),
                log_time: m.log_time,
                publish_time: m.publish_time,
                message: m.to_json()?,
            })
        }))
    }
}

/// Counts a file's messages by reading it (for files without summary statistics).
fn count_file(
    file: &OpenedFile,
) -> Result<(records::Statistics, HashMap<u16, Arc<ChannelInfo>>), BagError> {
    let mut cursor = FileCursor::open(file, None)?;
    let mut stats = records::Statistics::default();
    let mut bounds: Option<(u64, u64)> = None;
    while let Some(m) = cursor.pop_any()? {
        stats.message_count += 1;
        bounds = Some(match bounds {
            None => (m.1.log_time, m.1.log_time),
            Some((a, b)) => (a.min(m.1.log_time), b.max(m.1.log_time)),
        });
        *stats.channel_message_counts.entry(m.0).or_insert(0) += 1;
    }
    if let Some((a, b)) = bounds {
        stats.message_start_time = a;
        stats.message_end_time = b;
    }
    Ok((stats, cursor.channels))
}

struct Pending {
    log_time: u64,
    order: u64,
    channel: u16,
    message: BagMessage,
}

impl PartialEq for Pending {
    fn eq(&self, other: &Self) -> bool {
        (self.log_time, self.order) == (other.log_time, other.order)
    }
}

impl Eq for Pending {}

impl PartialOrd for Pending {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Pending {
    fn cmp(&self, other: &Self) -> Ordering {
        (self.log_time, self.order).cmp(&(other.log_time, other.order))
    }
}

/// Streams one file's messages in log-time order.
struct FileCursor {
    path: PathBuf,
    records: RecordReader<BufReader<File>>,
    channels: HashMap<u16, Arc<ChannelInfo>>,
    schemas: HashMap<u16, records::Schema>,
    chunk_offsets: Vec<u64>,
    /// `later_start[i]`: the earliest message start time of chunks `i..` (by offset).
    later_start: Vec<u64>,
    trusted: bool,
    threshold: Option<u64>,
    pending: BinaryHeap<Reverse<Pending>>,
    order: u64,
    done: bool,
    filter: Option<Arc<HashSet<String>>>,
}

impl FileCursor {
    fn open(file: &OpenedFile, filter: Option<Arc<HashSet<String>>>) -> Result<Self, BagError> {
        let mut handle = File::open(&file.path).map_err(|e| BagError::io(&file.path, e))?;
        handle
            .seek(SeekFrom::Start(file.data_start))
            .map_err(|e| BagError::io(&file.path, e))?;
        let chunk_offsets: Vec<u64> = file.chunks.iter().map(|c| c.0).collect();
        let mut later_start = vec![u64::MAX; file.chunks.len() + 1];
        for i in (0..file.chunks.len()).rev() {
            later_start[i] = later_start[i + 1].min(file.chunks[i].1);
        }
        Ok(Self {
            path: file.path.clone(),
            records: RecordReader::new(
                BufReader::with_capacity(1 << 16, handle),
                file.data_start,
                file.size,
                false,
            ),
            channels: file.channels.clone(),
            schemas: HashMap::new(),
            trusted: !chunk_offsets.is_empty(),
            chunk_offsets,
            later_start,
            threshold: None,
            pending: BinaryHeap::new(),
            order: 0,
            done: false,
            filter,
        })
    }

    fn corrupt(&self, offset: u64, reason: String) -> BagError {
        BagError::Corrupt {
            path: self.path.clone(),
            offset,
            reason,
        }
    }

    fn push(
        &mut self,
        offset: u64,
        header: records::MessageHeader,
        data: Vec<u8>,
    ) -> Result<(), BagError> {
        let channel = self.channels.get(&header.channel_id).ok_or_else(|| {
            self.corrupt(
                offset,
                format!(
                    "a message on channel {}, which no channel record defines",
                    header.channel_id
                ),
            )
        })?;
        if let Some(filter) = &self.filter
            && !filter.contains(&*channel.topic)
        {
            return Ok(());
        }
        let message = BagMessage {
            topic: Arc::clone(&channel.topic),
            type_name: Arc::clone(&channel.type_name),
            log_time: header.log_time,
            publish_time: header.publish_time,
            sequence: header.sequence,
            data,
        };
        self.order += 1;
        self.pending.push(Reverse(Pending {
            log_time: header.log_time,
            order: self.order,
            channel: header.channel_id,
            message,
        }));
        Ok(())
    }

    fn add_channel(&mut self, offset: u64, channel: &records::Channel) -> Result<(), BagError> {
        if self.channels.contains_key(&channel.id) {
            return Ok(());
        }
        let info = channel_info(&self.path, channel, &self.schemas).map_err(|e| match e {
            BagError::UnknownSchemaEncoding {
                encoding, topic, ..
            } if encoding.starts_with('(') => {
                self.corrupt(offset, format!("channel {topic}: schema {encoding}"))
            }
            other => other,
        })?;
        self.channels.insert(channel.id, Arc::new(info));
        Ok(())
    }

    /// Reads records until more messages are releasable or the data section ends.
    fn read_more(&mut self) -> Result<(), BagError> {
        let next = self.records.next_record().map_err(|e| match e {
            FramingError::Truncated { offset, reason } => self.corrupt(offset, reason),
            FramingError::Io(e) => BagError::io(&self.path, e),
        })?;
        let Some((offset, opcode)) = next else {
            self.done = true;
            return Ok(());
        };
        match opcode {
            op::SCHEMA => {
                let schema =
                    records::schema(self.records.body()).map_err(|r| self.corrupt(offset, r))?;
                self.schemas.insert(schema.id, schema);
            }
            op::CHANNEL => {
                let channel =
                    records::channel(self.records.body()).map_err(|r| self.corrupt(offset, r))?;
                self.add_channel(offset, &channel)?;
            }
            op::MESSAGE => {
                let (header, data) =
                    records::message(self.records.body()).map_err(|r| self.corrupt(offset, r))?;
                let data = data.to_vec();
                self.push(offset, header, data)?;
                // A message outside chunks: no index bounds what follows.
                self.trusted = false;
                self.threshold = None;
            }
            op::CHUNK => {
                let (_, items) =
                    scan::decode_chunk(self.records.body()).map_err(|r| self.corrupt(offset, r))?;
                for item in items {
                    match item {
                        ChunkItem::Schema(schema) => {
                            self.schemas.insert(schema.id, schema);
                        }
                        ChunkItem::Channel(channel) => self.add_channel(offset, &channel)?,
                        ChunkItem::Message { header, data } => self.push(offset, header, data)?,
                    }
                }
                if self.trusted {
                    match self.chunk_offsets.binary_search(&offset) {
                        Ok(i) => self.threshold = Some(self.later_start[i + 1]),
                        Err(_) => {
                            self.trusted = false;
                            self.threshold = None;
                        }
                    }
                }
            }
            op::DATA_END | op::FOOTER => self.done = true,
            _ => {}
        }
        Ok(())
    }

    /// The log time of the next message in order, reading as needed; `None` at the end.
    fn peek_time(&mut self) -> Result<Option<u64>, BagError> {
        loop {
            if let Some(Reverse(top)) = self.pending.peek()
                && (self.done || self.threshold.is_some_and(|t| top.log_time <= t))
            {
                return Ok(Some(top.log_time));
            }
            if self.done {
                return Ok(None);
            }
            self.read_more()?;
        }
    }

    fn pop(&mut self) -> Option<(u16, BagMessage)> {
        self.pending.pop().map(|Reverse(p)| (p.channel, p.message))
    }

    fn pop_any(&mut self) -> Result<Option<(u16, BagMessage)>, BagError> {
        Ok(match self.peek_time()? {
            Some(_) => self.pop(),
            None => None,
        })
    }
}

/// The messages of a bag in log-time order; see [`BagReader::messages`]. After an error it
/// ends.
pub struct Messages<'a> {
    bag: &'a BagReader,
    /// File indexes by first log time.
    order: Vec<usize>,
    opened: usize,
    active: Vec<(usize, FileCursor)>,
    filter: Option<Arc<HashSet<String>>>,
    failed: bool,
}

impl fmt::Debug for Messages<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Messages")
            .field("bag", &self.bag.path)
            .field("opened", &self.opened)
            .finish_non_exhaustive()
    }
}

impl<'a> Messages<'a> {
    fn new(bag: &'a BagReader, filter: Option<HashSet<String>>) -> Self {
        let mut order: Vec<usize> = (0..bag.files.len())
            .filter(|&i| {
                let file = &bag.files[i];
                // Skip files whose statistics say they hold nothing (or nothing wanted).
                match (&file.stats, &filter) {
                    (Some(stats), _) if stats.message_count == 0 => false,
                    (Some(stats), Some(filter)) => file.channels.iter().any(|(id, c)| {
                        filter.contains(&*c.topic)
                            && stats.channel_message_counts.get(id).copied().unwrap_or(1) > 0
                    }),
                    _ => true,
                }
            })
            .collect();
        order.sort_by_key(|&i| (Self::start_of(&bag.files[i]), i));
        Self {
            bag,
            order,
            opened: 0,
            active: Vec::new(),
            filter: filter.map(Arc::new),
            failed: false,
        }
    }

    fn start_of(file: &OpenedFile) -> u64 {
        file.stats.as_ref().map_or(0, |s| s.message_start_time)
    }

    fn step(&mut self) -> Result<Option<BagMessage>, BagError> {
        loop {
            let mut best: Option<(u64, usize, usize)> = None;
            let mut k = 0;
            while k < self.active.len() {
                let (file_index, cursor) = &mut self.active[k];
                match cursor.peek_time()? {
                    None => {
                        self.active.swap_remove(k);
                        continue;
                    }
                    Some(t) => {
                        if best.is_none_or(|(bt, bf, _)| (t, *file_index) < (bt, bf)) {
                            best = Some((t, *file_index, k));
                        }
                    }
                }
                k += 1;
            }
            if self.opened < self.order.len() {
                let next = self.order[self.opened];
                if best.is_none_or(|(t, _, _)| Self::start_of(&self.bag.files[next]) <= t) {
                    let cursor = FileCursor::open(&self.bag.files[next], self.filter.clone())?;
                    self.active.push((next, cursor));
                    self.opened += 1;
                    continue;
                }
            }
            return Ok(match best {
                None => None,
                Some((_, _, k)) => self.active[k].1.pop().map(|(_, m)| m),
            });
        }
    }
}

impl Iterator for Messages<'_> {
    type Item = Result<BagMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        match self.step() {
            Ok(Some(m)) => Some(Ok(m)),
            Ok(None) => None,
            Err(e) => {
                self.failed = true;
                Some(Err(e))
            }
        }
    }
}

/// `Some(file name)` when `path` is a single file (a bare `.mcap`), `None` for a bag
/// directory; a missing path is [`BagError::NotFound`].
pub(crate) fn single_file_name(path: &Path) -> Result<Option<String>, BagError> {
    let meta = fs::metadata(path).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            BagError::NotFound {
                path: path.to_owned(),
            }
        } else {
            BagError::io(path, e)
        }
    })?;
    Ok((!meta.is_dir()).then(|| {
        path.file_name()
            .and_then(|n| n.to_str())
            .unwrap_or("")
            .to_owned()
    }))
}
