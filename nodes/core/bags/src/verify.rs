//! [`verify`] checks every file of a bag; [`recover`] salvages a bag whose recorder died.
//!
//! Both walk each file record by record (see [`crate::scan`]): magic, header and profile,
//! every chunk decompressed with its CRC checked, the data section CRC, the footer, the
//! summary (its CRC, statistics and chunk index against what the data section holds), and
//! the counts against `metadata.yaml`. `recover` copies every schema, channel and message of
//! the intact records — all complete chunks, up to where a killed writer stopped — into a new
//! file, which replaces the damaged one only once it is complete and synced; the damaged file
//! is kept beside it as `<name>.damaged`.

use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::fs::{self, File};
use std::io::BufReader;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::BagError;
use crate::metadata::{BagMetadata, FileMetadata, METADATA_FILE, TopicMetadata};
use crate::reader::{list_mcap_files, read_summary, split_index};
use crate::records::{self, MAGIC, op};
use crate::scan::{self, ChunkItem, FramingError, RecordReader};
use crate::writer::{McapFile, QOS_KEY, TYPE_HASH_KEY, WriterOptions};

/// What kind of problem [`verify`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum ProblemKind {
    /// `metadata.yaml` is missing or invalid.
    Metadata,
    /// A file `metadata.yaml` lists does not exist.
    MissingFile,
    /// An `*.mcap` file in the directory that `metadata.yaml` does not list.
    UnlistedFile,
    /// Not an MCAP file.
    NotMcap,
    /// Header profile not `ros2`.
    WrongProfile,
    /// A schema or message encoding ROS 2 tools cannot read.
    Encoding,
    /// The file ends inside a record.
    Truncated,
    /// The file ends without its data end record, footer or end magic (writer never finished).
    Unfinished,
    /// No summary section.
    NoSummary,
    /// A record does not parse or refers to something undefined.
    BadRecord,
    /// A chunk does not decompress or fails its CRC.
    BadChunk,
    /// The data section or summary section CRC does not match.
    BadCrc,
    /// Message or chunk counts disagree (summary vs data, or `metadata.yaml` vs files).
    CountMismatch,
    /// An I/O error.
    Io,
}

/// One problem [`verify`] found.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Problem {
    /// The file (relative to the bag), or `None` for the bag as a whole.
    pub file: Option<String>,
    /// Byte offset in the file, where it applies.
    pub offset: Option<u64>,
    /// The kind.
    pub kind: ProblemKind,
    /// What is wrong, with the numbers.
    pub message: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (&self.file, self.offset) {
            (Some(file), Some(offset)) => write!(f, "{file}: byte {offset}: {}", self.message),
            (Some(file), None) => write!(f, "{file}: {}", self.message),
            (None, _) => f.write_str(&self.message),
        }
    }
}

/// [`verify`]'s findings for one file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct FileReport {
    /// Path relative to the bag directory.
    pub path: String,
    /// Size, bytes.
    pub size_bytes: u64,
    /// Messages found in intact records.
    pub messages: u64,
    /// Chunks found (intact or not).
    pub chunks: u64,
    /// Whether the file ends properly (data end, footer, end magic).
    pub finished: bool,
    /// Problems, in file order.
    pub problems: Vec<Problem>,
}

/// What [`verify`] found.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct VerifyReport {
    /// The bag directory or file.
    pub path: PathBuf,
    /// One report per file, in bag order.
    pub files: Vec<FileReport>,
    /// Problems of the bag as a whole (metadata, missing or unlisted files, counts).
    pub problems: Vec<Problem>,
}

impl VerifyReport {
    /// True when nothing is wrong.
    pub fn is_ok(&self) -> bool {
        self.problems.is_empty() && self.files.iter().all(|f| f.problems.is_empty())
    }

    /// Every problem: the bag's, then each file's.
    pub fn all_problems(&self) -> impl Iterator<Item = &Problem> {
        self.problems
            .iter()
            .chain(self.files.iter().flat_map(|f| f.problems.iter()))
    }

    /// Whether [`recover`] would help: a file is unfinished, truncated or has bad chunks, or
    /// `metadata.yaml` is missing or wrong.
    pub fn recoverable(&self) -> bool {
        !self.is_ok()
    }
}

impl fmt::Display for VerifyReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for file in &self.files {
            let status = if file.problems.is_empty() {
                "ok"
            } else {
                "DAMAGED"
            };
            writeln!(
                f,
                "{}: {status} ({} messages, {} chunks, {} bytes)",
                file.path, file.messages, file.chunks, file.size_bytes
            )?;
        }
        for problem in self.all_problems() {
            writeln!(f, "  problem: {problem}")?;
        }
        if self.is_ok() {
            writeln!(f, "bag ok")?;
        } else {
            writeln!(f, "bag has {} problem(s)", self.all_problems().count())?;
        }
        Ok(())
    }
}

/// An intact record handed to a [`scan_file`] visitor, in file order.
pub(crate) enum Item<'a> {
    Schema(&'a records::Schema),
    Channel(&'a records::Channel),
    Message(records::MessageHeader, &'a [u8]),
}

/// What [`scan_file`] learned about one file.
pub(crate) struct FileScan {
    pub size: u64,
    /// Magic present (the file is MCAP, however damaged).
    pub mcap: bool,
    pub finished: bool,
    pub problems: Vec<Problem>,
    pub schemas: HashMap<u16, records::Schema>,
    pub channels: BTreeMap<u16, records::Channel>,
    pub counts: BTreeMap<u16, u64>,
    pub messages: u64,
    pub bounds: Option<(u64, u64)>,
    pub chunks: u64,
    /// Offset after the last intact record of the data section.
    pub good_until: u64,
    /// Bytes of damaged records inside the data section that were skipped (bad chunks, bad
    /// records), not counting a cut-off end.
    pub skipped_bytes: u64,
    /// Messages the file's intact summary section says it holds, when it has one.
    pub expected_messages: Option<u64>,
}

impl FileScan {
    /// Bytes of the data section that are lost: the damaged records skipped, and for a file
    /// that never got its summary, everything after its last intact record.
    pub fn bytes_lost(&self) -> u64 {
        let tail = if self.finished {
            0
        } else {
            self.size.saturating_sub(self.good_until)
        };
        self.skipped_bytes + tail
    }
}

/// Schema and channel definitions from a file's intact summary section: they stand in for the
/// definitions a damaged chunk took with it, so the messages of later intact chunks survive.
struct SummaryDefinitions {
    schemas: HashMap<u16, records::Schema>,
    channels: HashMap<u16, records::Channel>,
}

struct Scanner<'v> {
    rel: String,
    scan: FileScan,
    summary: Option<SummaryDefinitions>,
    visit: &'v mut dyn FnMut(Item<'_>),
}

impl Scanner<'_> {
    fn problem(&mut self, kind: ProblemKind, offset: Option<u64>, message: String) {
        self.scan.problems.push(Problem {
            file: Some(self.rel.clone()),
            offset,
            kind,
            message,
        });
    }

    fn schema(&mut self, offset: u64, schema: records::Schema) {
        if let Some(known) = self.scan.schemas.get(&schema.id) {
            if *known != schema {
                self.problem(
                    ProblemKind::BadRecord,
                    Some(offset),
                    format!(
                        "schema {} is defined twice with different contents",
                        schema.id
                    ),
                );
            }
            return;
        }
        if schema.encoding != "ros2msg" && schema.encoding != "ros2idl" {
            self.problem(
                ProblemKind::Encoding,
                Some(offset),
                format!(
                    "schema {} ({}) has encoding {:?}, not ros2msg or ros2idl",
                    schema.id, schema.name, schema.encoding
                ),
            );
        }
        (self.visit)(Item::Schema(&schema));
        self.scan.schemas.insert(schema.id, schema);
    }

    fn channel(&mut self, offset: u64, channel: records::Channel) {
        if let Some(known) = self.scan.channels.get(&channel.id) {
            if *known != channel {
                self.problem(
                    ProblemKind::BadRecord,
                    Some(offset),
                    format!(
                        "channel {} is defined twice with different contents",
                        channel.id
                    ),
                );
            }
            return;
        }
        if channel.schema_id == 0 || !self.scan.schemas.contains_key(&channel.schema_id) {
            self.problem(
                ProblemKind::BadRecord,
                Some(offset),
                format!(
                    "channel {} ({}) refers to schema {}, which is not defined before it",
                    channel.id, channel.topic, channel.schema_id
                ),
            );
        }
        if channel.message_encoding != "cdr" {
            self.problem(
                ProblemKind::Encoding,
                Some(offset),
                format!(
                    "channel {} ({}) has message encoding {:?}, not cdr",
                    channel.id, channel.topic, channel.message_encoding
                ),
            );
        }
        (self.visit)(Item::Channel(&channel));
        self.scan.channels.insert(channel.id, channel);
    }

    fn message(&mut self, offset: u64, header: records::MessageHeader, data: &[u8]) {
        if !self.scan.channels.contains_key(&header.channel_id) {
            self.define_from_summary(header.channel_id);
        }
        if !self.scan.channels.contains_key(&header.channel_id) {
            self.problem(
                ProblemKind::BadRecord,
                Some(offset),
                format!(
                    "a message on channel {}, which is not defined before it",
                    header.channel_id
                ),
            );
            return;
        }
        self.scan.messages += 1;
        *self.scan.counts.entry(header.channel_id).or_insert(0) += 1;
        let t = header.log_time;
        self.scan.bounds = Some(match self.scan.bounds {
            None => (t, t),
            Some((a, b)) => (a.min(t), b.max(t)),
        });
        (self.visit)(Item::Message(header, data));
    }
}

impl Scanner<'_> {
    /// Defines channel `id` (and its schema) from the summary section, when the data section
    /// lost its definition.
    fn define_from_summary(&mut self, id: u16) {
        let Some(defs) = &self.summary else { return };
        let Some(channel) = defs.channels.get(&id).cloned() else {
            return;
        };
        let schema = defs.schemas.get(&channel.schema_id).cloned();
        if let Some(schema) = schema
            && !self.scan.schemas.contains_key(&schema.id)
        {
            (self.visit)(Item::Schema(&schema));
            self.scan.schemas.insert(schema.id, schema);
        }
        if self.scan.schemas.contains_key(&channel.schema_id) {
            (self.visit)(Item::Channel(&channel));
            self.scan.channels.insert(channel.id, channel);
        }
    }
}

/// The intact summary section of a finished file (footer and end magic in place), if any.
fn summary_of(path: &Path) -> Option<crate::reader::SummarySection> {
    use std::io::{Read as _, Seek as _, SeekFrom};
    // Footer record (opcode, length 20, body 20 bytes) and the end magic.
    const TAIL: u64 = 1 + 8 + 20 + 8;
    let mut file = File::open(path).ok()?;
    let size = file.metadata().ok()?.len();
    if size < 8 + TAIL {
        return None;
    }
    file.seek(SeekFrom::Start(size - TAIL)).ok()?;
    let mut tail = [0u8; TAIL as usize];
    file.read_exact(&mut tail).ok()?;
    if tail[29..] != MAGIC[..] || tail[0] != op::FOOTER || tail[1..9] != 20u64.to_le_bytes() {
        return None;
    }
    let footer = records::footer(&tail[9..29]).ok()?;
    read_summary(path, &mut file, 8, size - TAIL, &footer)
        .ok()
        .flatten()
}

/// Walks a file, reporting problems and handing every intact schema, channel and message to
/// `visit` in file order.
pub(crate) fn scan_file(path: &Path, rel: &str, visit: &mut dyn FnMut(Item<'_>)) -> FileScan {
    let mut s = Scanner {
        rel: rel.to_owned(),
        scan: FileScan {
            size: 0,
            mcap: false,
            finished: false,
            problems: Vec::new(),
            schemas: HashMap::new(),
            channels: BTreeMap::new(),
            counts: BTreeMap::new(),
            messages: 0,
            bounds: None,
            chunks: 0,
            good_until: 0,
            skipped_bytes: 0,
            expected_messages: None,
        },
        summary: None,
        visit,
    };
    if let Some(summary) = summary_of(path) {
        s.scan.expected_messages = summary.stats.as_ref().map(|st| st.message_count);
        s.summary = Some(SummaryDefinitions {
            schemas: summary.schemas,
            channels: summary.channels.into_iter().map(|c| (c.id, c)).collect(),
        });
    }
    if let Err(e) = walk(path, &mut s) {
        s.problem(ProblemKind::Io, None, e.to_string());
    }
    s.scan
}

fn walk(path: &Path, s: &mut Scanner<'_>) -> std::io::Result<()> {
    let mut file = File::open(path)?;
    let size = file.metadata()?.len();
    s.scan.size = size;
    let mut records = RecordReader::new(
        BufReader::with_capacity(1 << 16, file.try_clone()?),
        0,
        size,
        true,
    );
    let io = |e: FramingError| match e {
        FramingError::Io(e) => e,
        FramingError::Truncated { reason, .. } => std::io::Error::other(reason),
    };
    let magic = records.raw(8).map_err(io)?;
    match magic {
        Some(m) if m == MAGIC[..] => s.scan.mcap = true,
        Some(m) => {
            s.problem(
                ProblemKind::NotMcap,
                Some(0),
                format!("starts with {m:02x?}, not the MCAP magic"),
            );
            return Ok(());
        }
        None => {
            // Shorter than the magic: an MCAP file cut off at its start (a writer killed right
            // after creating it) if what is there is the magic's beginning.
            let head = records.raw(size as usize).map_err(io)?.unwrap_or_default();
            if head[..] == MAGIC[..head.len()] {
                s.scan.mcap = true;
                s.problem(
                    ProblemKind::Truncated,
                    Some(0),
                    format!("only {size} bytes: the file ends inside the magic"),
                );
            } else {
                s.problem(
                    ProblemKind::NotMcap,
                    Some(0),
                    format!("starts with {head:02x?}, not the MCAP magic"),
                );
            }
            return Ok(());
        }
    }
    s.scan.good_until = 8;
    let mut data_start = 8;
    let mut first = true;
    let mut data_end = false;
    loop {
        let next = match records.next_record() {
            Ok(next) => next,
            Err(FramingError::Truncated { offset, reason }) => {
                s.problem(
                    ProblemKind::Truncated,
                    Some(offset),
                    format!(
                        "the file is cut short: {reason}; the {} bytes from here on are lost",
                        size - offset
                    ),
                );
                return Ok(());
            }
            Err(FramingError::Io(e)) => return Err(e),
        };
        let Some((offset, opcode)) = next else {
            s.problem(
                ProblemKind::Unfinished,
                Some(size),
                format!(
                    "the file ends after {} intact records without {}: the writer never finished it (killed?)",
                    if first { "no" } else { "its" },
                    if data_end { "a footer" } else { "a data end record, summary and footer" }
                ),
            );
            return Ok(());
        };
        let body = records.body();
        if first {
            first = false;
            if opcode != op::HEADER {
                s.problem(
                    ProblemKind::BadRecord,
                    Some(offset),
                    format!(
                        "the first record is a {} record, not the header",
                        records::opcode_name(opcode)
                    ),
                );
            } else {
                match records::header(body) {
                    Ok(h) if h.profile != "ros2" => s.problem(
                        ProblemKind::WrongProfile,
                        Some(offset),
                        format!("MCAP profile is {:?}, not \"ros2\"", h.profile),
                    ),
                    Ok(_) => {}
                    Err(reason) => s.problem(ProblemKind::BadRecord, Some(offset), reason),
                }
                data_start = records.position();
                s.scan.good_until = data_start;
                continue;
            }
        }
        if data_end {
            // Summary section: only the footer matters here; read_summary checks the rest.
            if opcode == op::FOOTER {
                let footer = match records::footer(body) {
                    Ok(f) => f,
                    Err(reason) => {
                        s.problem(ProblemKind::BadRecord, Some(offset), reason);
                        return Ok(());
                    }
                };
                match records.raw(8).map_err(io)? {
                    None => {
                        s.problem(
                            ProblemKind::Truncated,
                            Some(records.position()),
                            "the file ends inside the end magic".to_owned(),
                        );
                        return Ok(());
                    }
                    Some(m) if m != MAGIC[..] => {
                        s.problem(
                            ProblemKind::BadRecord,
                            Some(offset),
                            "no end magic after the footer".to_owned(),
                        );
                        return Ok(());
                    }
                    Some(_) => {}
                }
                if records.position() != size {
                    s.problem(
                        ProblemKind::BadRecord,
                        Some(records.position()),
                        format!("{} bytes after the end magic", size - records.position()),
                    );
                }
                s.scan.finished = true;
                check_summary(path, &mut file, s, data_start, offset, &footer);
                return Ok(());
            }
            continue;
        }
        let record_len = records.position() - offset;
        let corrupt = |reason: String| (ProblemKind::BadRecord, Some(offset), reason);
        match opcode {
            op::SCHEMA => match records::schema(body) {
                Ok(schema) => s.schema(offset, schema),
                Err(r) => {
                    let (k, o, m) = corrupt(r);
                    s.problem(k, o, m);
                    s.scan.skipped_bytes += record_len;
                }
            },
            op::CHANNEL => match records::channel(body) {
                Ok(channel) => s.channel(offset, channel),
                Err(r) => {
                    let (k, o, m) = corrupt(r);
                    s.problem(k, o, m);
                    s.scan.skipped_bytes += record_len;
                }
            },
            op::MESSAGE => match records::message(body) {
                Ok((header, data)) => {
                    let data = data.to_vec();
                    s.message(offset, header, &data);
                }
                Err(r) => {
                    let (k, o, m) = corrupt(r);
                    s.problem(k, o, m);
                    s.scan.skipped_bytes += record_len;
                }
            },
            op::CHUNK => {
                s.scan.chunks += 1;
                match scan::decode_chunk(body) {
                    Ok((_, items)) => {
                        for item in items {
                            match item {
                                ChunkItem::Schema(schema) => s.schema(offset, schema),
                                ChunkItem::Channel(channel) => s.channel(offset, channel),
                                ChunkItem::Message { header, data } => {
                                    s.message(offset, header, &data)
                                }
                            }
                        }
                    }
                    Err(reason) => {
                        s.problem(
                            ProblemKind::BadChunk,
                            Some(offset),
                            format!("chunk skipped: {reason}"),
                        );
                        s.scan.skipped_bytes += record_len;
                    }
                }
            }
            op::DATA_END => {
                data_end = true;
                match records::data_end(body) {
                    Ok(stored) => {
                        let computed = records.crc_before_record().unwrap_or(0);
                        if stored != 0 && stored != computed {
                            s.problem(
                                ProblemKind::BadCrc,
                                Some(offset),
                                format!("data section CRC mismatch (stored {stored:08x}, computed {computed:08x})"),
                            );
                        }
                    }
                    Err(r) => s.problem(ProblemKind::BadRecord, Some(offset), r),
                }
            }
            op::FOOTER => {
                s.problem(
                    ProblemKind::BadRecord,
                    Some(offset),
                    "a footer before any data end record".to_owned(),
                );
                return Ok(());
            }
            _ => {}
        }
        if !data_end {
            s.scan.good_until = records.position();
        }
    }
}

fn check_summary(
    path: &Path,
    file: &mut File,
    s: &mut Scanner<'_>,
    data_start: u64,
    footer_offset: u64,
    footer: &records::Footer,
) {
    let summary = match read_summary(path, file, data_start, footer_offset, footer) {
        Ok(Some(summary)) => summary,
        Ok(None) => {
            s.problem(
                ProblemKind::NoSummary,
                None,
                "no summary section (rosbags and ros2 bag need its statistics and chunk index)"
                    .to_owned(),
            );
            return;
        }
        Err(e) => {
            s.problem(
                ProblemKind::BadRecord,
                Some(footer.summary_start),
                e.to_string(),
            );
            return;
        }
    };
    if footer.summary_crc != 0 && footer.summary_crc != summary.crc {
        s.problem(
            ProblemKind::BadCrc,
            Some(footer.summary_start),
            format!(
                "summary section CRC mismatch (stored {:08x}, computed {:08x})",
                footer.summary_crc, summary.crc
            ),
        );
    }
    if summary.chunk_indexes.len() as u64 != s.scan.chunks {
        s.problem(
            ProblemKind::CountMismatch,
            None,
            format!(
                "the chunk index lists {} chunks, the data section has {}",
                summary.chunk_indexes.len(),
                s.scan.chunks
            ),
        );
    }
    match &summary.stats {
        None => s.problem(
            ProblemKind::NoSummary,
            None,
            "no statistics record in the summary".to_owned(),
        ),
        Some(stats) => {
            if stats.message_count != s.scan.messages {
                s.problem(
                    ProblemKind::CountMismatch,
                    None,
                    format!(
                        "statistics count {} messages, the data section holds {}",
                        stats.message_count, s.scan.messages
                    ),
                );
            }
            let counted: BTreeMap<u16, u64> = s.scan.counts.clone();
            for (id, &n) in &stats.channel_message_counts {
                let have = counted.get(id).copied().unwrap_or(0);
                if have != n {
                    let topic = s
                        .scan
                        .channels
                        .get(id)
                        .map_or("?", |c| c.topic.as_str())
                        .to_owned();
                    s.problem(
                        ProblemKind::CountMismatch,
                        None,
                        format!("statistics count {n} messages on channel {id} ({topic}), the data section holds {have}"),
                    );
                }
            }
            if u64::from(stats.chunk_count) != s.scan.chunks {
                s.problem(
                    ProblemKind::CountMismatch,
                    None,
                    format!(
                        "statistics count {} chunks, the data section has {}",
                        stats.chunk_count, s.scan.chunks
                    ),
                );
            }
        }
    }
}

/// The files a bag consists of: listed in `metadata.yaml` (if readable) and found on disk.
struct BagFiles {
    metadata: Option<BagMetadata>,
    metadata_problem: Option<Problem>,
    listed: Vec<String>,
    on_disk: Vec<String>,
}

fn bag_files(dir: &Path) -> Result<BagFiles, BagError> {
    let meta_path = dir.join(METADATA_FILE);
    let (metadata, metadata_problem) = if meta_path.is_file() {
        match BagMetadata::read(dir) {
            Ok(m) => (Some(m), None),
            Err(e) => (
                None,
                Some(Problem {
                    file: Some(METADATA_FILE.to_owned()),
                    offset: None,
                    kind: ProblemKind::Metadata,
                    message: e.to_string(),
                }),
            ),
        }
    } else {
        (
            None,
            Some(Problem {
                file: Some(METADATA_FILE.to_owned()),
                offset: None,
                kind: ProblemKind::Metadata,
                message: "missing (rosbags and ros2 bag need it)".to_owned(),
            }),
        )
    };
    let listed = metadata
        .as_ref()
        .map(|m| m.relative_file_paths.clone())
        .unwrap_or_default();
    let on_disk = list_mcap_files(dir)?;
    Ok(BagFiles {
        metadata,
        metadata_problem,
        listed,
        on_disk,
    })
}

/// Checks a bag directory (or one `.mcap` file): every file's framing, chunk CRCs, data and
/// summary CRCs, summary statistics and chunk index, and the counts in `metadata.yaml`.
/// Problems are reported, not returned as errors; `Err` only when the path cannot be read.
pub fn verify(path: impl AsRef<Path>) -> Result<VerifyReport, BagError> {
    let path = path.as_ref().to_owned();
    if let Some(rel) = crate::reader::single_file_name(&path)? {
        let scan = scan_file(&path, &rel, &mut |_| {});
        return Ok(VerifyReport {
            path,
            files: vec![file_report(rel, &scan)],
            problems: Vec::new(),
        });
    }
    let files = bag_files(&path)?;
    let mut problems: Vec<Problem> = files.metadata_problem.into_iter().collect();
    let names: Vec<String> = if files.metadata.is_some() {
        files.listed.clone()
    } else {
        files.on_disk.clone()
    };
    if files.metadata.is_some() {
        for name in &files.on_disk {
            if !files.listed.contains(name) {
                problems.push(Problem {
                    file: Some(name.clone()),
                    offset: None,
                    kind: ProblemKind::UnlistedFile,
                    message:
                        "not listed in metadata.yaml (a split the recorder did not get to record?)"
                            .to_owned(),
                });
            }
        }
    }
    if names.is_empty() {
        problems.push(Problem {
            file: None,
            offset: None,
            kind: ProblemKind::MissingFile,
            message: "the bag has no MCAP files".to_owned(),
        });
    }
    let mut reports = Vec::new();
    let mut topic_totals: BTreeMap<String, (String, u64)> = BTreeMap::new();
    for name in &names {
        let file_path = match crate::metadata::inside_bag(&path, name) {
            Ok(p) => p,
            Err(e) => {
                problems.push(Problem {
                    file: Some(name.clone()),
                    offset: None,
                    kind: ProblemKind::Metadata,
                    message: e.to_string(),
                });
                continue;
            }
        };
        if !file_path.is_file() {
            problems.push(Problem {
                file: Some(name.clone()),
                offset: None,
                kind: ProblemKind::MissingFile,
                message: "listed in metadata.yaml but missing".to_owned(),
            });
            continue;
        }
        let scan = scan_file(&file_path, name, &mut |_| {});
        for (id, n) in &scan.counts {
            if let Some(channel) = scan.channels.get(id) {
                let type_name = scan
                    .schemas
                    .get(&channel.schema_id)
                    .map(|s| s.name.clone())
                    .unwrap_or_default();
                topic_totals
                    .entry(channel.topic.clone())
                    .or_insert((type_name, 0))
                    .1 += n;
            }
        }
        for channel in scan.channels.values() {
            let type_name = scan
                .schemas
                .get(&channel.schema_id)
                .map(|s| s.name.clone())
                .unwrap_or_default();
            topic_totals
                .entry(channel.topic.clone())
                .or_insert((type_name, 0));
        }
        if let Some(entry) = files
            .metadata
            .as_ref()
            .and_then(|m| m.files.iter().find(|f| &f.path == name))
            && entry.message_count != scan.messages
        {
            problems.push(Problem {
                file: Some(name.clone()),
                offset: None,
                kind: ProblemKind::CountMismatch,
                message: format!(
                    "metadata.yaml says {} messages, the file holds {}",
                    entry.message_count, scan.messages
                ),
            });
        }
        reports.push(file_report(name.clone(), &scan));
    }
    if let Some(meta) = &files.metadata {
        let total: u64 = reports.iter().map(|r| r.messages).sum();
        if meta.message_count != total {
            problems.push(Problem {
                file: Some(METADATA_FILE.to_owned()),
                offset: None,
                kind: ProblemKind::CountMismatch,
                message: format!(
                    "message_count is {}, the files hold {total}",
                    meta.message_count
                ),
            });
        }
        for t in &meta.topics {
            let have = topic_totals.get(&t.name).map_or(0, |x| x.1);
            if have != t.message_count {
                problems.push(Problem {
                    file: Some(METADATA_FILE.to_owned()),
                    offset: None,
                    kind: ProblemKind::CountMismatch,
                    message: format!(
                        "topic {} has message_count {}, the files hold {have}",
                        t.name, t.message_count
                    ),
                });
            }
            if let Some((type_name, _)) = topic_totals.get(&t.name)
                && !type_name.is_empty()
                && *type_name != t.type_name
            {
                problems.push(Problem {
                    file: Some(METADATA_FILE.to_owned()),
                    offset: None,
                    kind: ProblemKind::Metadata,
                    message: format!(
                        "topic {} has type {}, the files say {type_name}",
                        t.name, t.type_name
                    ),
                });
            }
        }
        for (topic, (_, n)) in &topic_totals {
            if !meta.topics.iter().any(|t| &t.name == topic) {
                problems.push(Problem {
                    file: Some(METADATA_FILE.to_owned()),
                    offset: None,
                    kind: ProblemKind::Metadata,
                    message: format!("topic {topic} ({n} messages in the files) is not listed"),
                });
            }
        }
    }
    Ok(VerifyReport {
        path,
        files: reports,
        problems,
    })
}

fn file_report(path: String, scan: &FileScan) -> FileReport {
    FileReport {
        path,
        size_bytes: scan.size,
        messages: scan.messages,
        chunks: scan.chunks,
        finished: scan.finished,
        problems: scan.problems.clone(),
    }
}

/// What [`recover`] did with one file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case", tag = "action")]
pub enum FileAction {
    /// Intact: left as it is.
    Kept,
    /// Rewritten from its intact records; the damaged original was renamed to
    /// `damaged_copy`.
    Rewritten {
        /// The original's new name, in the bag directory.
        damaged_copy: String,
        /// Bytes of the original's data section that were lost: damaged records skipped,
        /// and an unfinished file's end after its last intact record.
        bytes_dropped: u64,
        /// Messages lost, when the original's intact summary says how many it held.
        messages_lost: Option<u64>,
        /// Why it needed rewriting (its first problem).
        reason: String,
    },
    /// Not an MCAP file (left alone, not listed in the new `metadata.yaml`).
    Skipped {
        /// Why.
        reason: String,
    },
    /// Listed in `metadata.yaml` but missing (dropped from it).
    Missing,
}

/// One file of a [`RecoverReport`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RecoveredFile {
    /// Path relative to the bag.
    pub path: String,
    /// What was done.
    #[serde(flatten)]
    pub action: FileAction,
    /// Messages the file holds now.
    pub messages: u64,
}

/// What [`recover`] did.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RecoverReport {
    /// The bag directory.
    pub path: PathBuf,
    /// Each file, in bag order.
    pub files: Vec<RecoveredFile>,
    /// Whether `metadata.yaml` was (re)written.
    pub metadata_rewritten: bool,
    /// Messages in the recovered bag.
    pub message_count: u64,
}

impl fmt::Display for RecoverReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for file in &self.files {
            match &file.action {
                FileAction::Kept => writeln!(
                    f,
                    "{}: intact, kept ({} messages)",
                    file.path, file.messages
                )?,
                FileAction::Rewritten {
                    damaged_copy,
                    bytes_dropped,
                    messages_lost,
                    reason,
                } => writeln!(
                    f,
                    "{}: rewritten with {} messages ({}{bytes_dropped} bytes lost: {reason}); original kept as {damaged_copy}",
                    file.path,
                    file.messages,
                    messages_lost.map_or_else(String::new, |n| format!("{n} messages and ")),
                )?,
                FileAction::Skipped { reason } => writeln!(f, "{}: skipped: {reason}", file.path)?,
                FileAction::Missing => {
                    writeln!(f, "{}: missing, dropped from metadata.yaml", file.path)?
                }
            }
        }
        writeln!(
            f,
            "{} messages; metadata.yaml {}",
            self.message_count,
            if self.metadata_rewritten {
                "rewritten"
            } else {
                "unchanged"
            }
        )
    }
}

/// Salvages a bag directory whose recorder was killed (or whose files were damaged): every
/// file without problems is kept; every other MCAP file is rewritten from its intact records
/// (all complete chunks and messages up to the damage, chunks failing their CRC skipped) into
/// a temporary file that, once complete and synced, takes the original's name, the original
/// being kept as `<name>.damaged`; then `metadata.yaml` is regenerated from the files
/// (keeping `ros_distro` and `custom_data` from the old one when it is readable). Files on
/// disk that the old metadata did not list (a split it did not record) are included.
/// Running it again on the result changes nothing.
pub fn recover(dir: impl AsRef<Path>) -> Result<RecoverReport, BagError> {
    let dir = dir.as_ref().to_owned();
    if !dir.is_dir() {
        return Err(BagError::NotFound { path: dir });
    }
    let files = bag_files(&dir)?;
    let mut names: Vec<String> = files.listed.clone();
    for name in &files.on_disk {
        if !names.contains(name) {
            names.push(name.clone());
        }
    }
    if files.metadata.is_none() {
        names.sort_by_key(|n| split_index(n));
    }
    if names.is_empty() {
        return Err(BagError::EmptyBag { path: dir });
    }
    let mut report_files = Vec::new();
    let mut summaries: Vec<FileSummary> = Vec::new();
    for name in &names {
        // Never rewrite or rename a file outside the bag directory.
        let path = crate::metadata::inside_bag(&dir, name)?;
        if !path.is_file() {
            report_files.push(RecoveredFile {
                path: name.clone(),
                action: FileAction::Missing,
                messages: 0,
            });
            continue;
        }
        let first = scan_file(&path, name, &mut |_| {});
        if !first.mcap {
            let reason = first
                .problems
                .first()
                .map_or_else(|| "not MCAP".to_owned(), |p| p.message.clone());
            report_files.push(RecoveredFile {
                path: name.clone(),
                action: FileAction::Skipped { reason },
                messages: 0,
            });
            continue;
        }
        if first.problems.is_empty() {
            summaries.push(FileSummary::of(name, &first));
            report_files.push(RecoveredFile {
                path: name.clone(),
                action: FileAction::Kept,
                messages: first.messages,
            });
            continue;
        }
        let reason = first.problems[0].to_string();
        let salvaged = rewrite(&dir, name, &path)?;
        let damaged_copy = free_name(&dir, &format!("{name}.damaged"));
        fs::rename(&path, dir.join(&damaged_copy)).map_err(|e| BagError::io(&path, e))?;
        let tmp = tmp_path(&dir, name);
        fs::rename(&tmp, &path).map_err(|e| BagError::io(&path, e))?;
        sync_dir(&dir);
        report_files.push(RecoveredFile {
            path: name.clone(),
            action: FileAction::Rewritten {
                damaged_copy,
                bytes_dropped: first.bytes_lost(),
                messages_lost: first
                    .expected_messages
                    .map(|n| n.saturating_sub(salvaged.message_count)),
                reason,
            },
            messages: salvaged.message_count,
        });
        summaries.push(salvaged);
    }
    let meta = regenerate_metadata(files.metadata.as_ref(), &summaries);
    let old_text = fs::read_to_string(dir.join(METADATA_FILE)).ok();
    let new_text = meta.to_yaml();
    let rewritten = old_text.as_deref() != Some(new_text.as_str());
    if rewritten {
        meta.write_atomic(&dir)?;
        sync_dir(&dir);
    }
    Ok(RecoverReport {
        path: dir,
        files: report_files,
        metadata_rewritten: rewritten,
        message_count: meta.message_count,
    })
}

fn tmp_path(dir: &Path, name: &str) -> PathBuf {
    dir.join(format!(".{name}.recovering"))
}

fn free_name(dir: &Path, base: &str) -> String {
    if !dir.join(base).exists() {
        return base.to_owned();
    }
    (1..)
        .map(|i| format!("{base}.{i}"))
        .find(|n| !dir.join(n).exists())
        .expect("internal bug: some numbered name is free")
}

fn sync_dir(dir: &Path) {
    // Makes the renames durable; best effort (not every platform can open a directory).
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
}

/// A topic as a file's channels and schemas describe it.
#[derive(Debug, Clone)]
struct TopicSummary {
    name: String,
    type_name: String,
    qos: String,
    type_hash: String,
    count: u64,
}

#[derive(Debug, Clone)]
struct FileSummary {
    stats: FileMetadata,
    message_count: u64,
    topics: Vec<TopicSummary>,
}

impl FileSummary {
    fn of(name: &str, scan: &FileScan) -> Self {
        let topics = scan
            .channels
            .iter()
            .map(|(id, c)| TopicSummary {
                name: c.topic.clone(),
                type_name: scan
                    .schemas
                    .get(&c.schema_id)
                    .map(|s| s.name.clone())
                    .unwrap_or_default(),
                qos: c.metadata.get(QOS_KEY).cloned().unwrap_or_default(),
                type_hash: c.metadata.get(TYPE_HASH_KEY).cloned().unwrap_or_default(),
                count: scan.counts.get(id).copied().unwrap_or(0),
            })
            .collect();
        let (start, end) = scan.bounds.unwrap_or((0, 0));
        Self {
            stats: FileMetadata {
                path: name.to_owned(),
                starting_time_ns: start,
                duration_ns: end.saturating_sub(start),
                message_count: scan.messages,
            },
            message_count: scan.messages,
            topics,
        }
    }
}

/// Copies the intact records of `path` into `.<name>.recovering`, complete and synced.
fn rewrite(dir: &Path, name: &str, path: &Path) -> Result<FileSummary, BagError> {
    let tmp = tmp_path(dir, name);
    let _ = fs::remove_file(&tmp);
    let options = WriterOptions::default();
    let mut out = McapFile::create(tmp.clone(), name.to_owned(), &options)?;
    let mut schemas: HashMap<u16, records::Schema> = HashMap::new();
    let mut channel_map: HashMap<u16, u16> = HashMap::new();
    let mut error: Option<BagError> = None;
    let scan = scan_file(path, name, &mut |item| {
        if error.is_some() {
            return;
        }
        let result = match item {
            Item::Schema(schema) => {
                schemas.insert(schema.id, schema.clone());
                Ok(())
            }
            Item::Channel(channel) => match schemas.get(&channel.schema_id) {
                // A channel without its schema cannot be written; its messages are dropped.
                None => Ok(()),
                Some(schema) => out
                    .add_channel(
                        &schema.name,
                        &schema.encoding,
                        &schema.data,
                        &channel.topic,
                        &channel.message_encoding,
                        &channel.metadata,
                    )
                    .map(|id| {
                        channel_map.insert(channel.id, id);
                    }),
            },
            Item::Message(header, data) => match channel_map.get(&header.channel_id) {
                None => Ok(()),
                Some(&id) => out
                    .write(
                        id,
                        header.sequence,
                        header.log_time,
                        header.publish_time,
                        data,
                    )
                    .map(|_| ()),
            },
        };
        if let Err(e) = result {
            error = Some(e);
        }
    });
    if let Some(e) = error {
        return Err(e);
    }
    let stats = out.stats();
    out.finish(true)?;
    let mut summary = FileSummary::of(name, &scan);
    // Only what was copied counts (messages of channels without a schema are dropped).
    summary.message_count = stats.message_count;
    summary.stats = stats;
    if summary.topics.iter().map(|t| t.count).sum::<u64>() != summary.message_count {
        let rescanned = scan_file(&tmp, name, &mut |_| {});
        summary = FileSummary::of(name, &rescanned);
    }
    Ok(summary)
}

fn regenerate_metadata(old: Option<&BagMetadata>, files: &[FileSummary]) -> BagMetadata {
    let mut meta = BagMetadata::default();
    if let Some(old) = old {
        meta.ros_distro = old.ros_distro.clone();
        meta.custom_data = old.custom_data.clone();
        for t in &old.topics {
            meta.topics.push(TopicMetadata {
                message_count: 0,
                ..t.clone()
            });
        }
    }
    let mut bounds: Option<(u64, u64)> = None;
    for file in files {
        for t in &file.topics {
            match meta.topics.iter_mut().find(|m| m.name == t.name) {
                Some(m) => {
                    m.message_count += t.count;
                    if m.type_name.is_empty() {
                        m.type_name = t.type_name.clone();
                    }
                }
                None => meta.topics.push(TopicMetadata {
                    name: t.name.clone(),
                    type_name: t.type_name.clone(),
                    serialization_format: "cdr".to_owned(),
                    offered_qos_profiles: t.qos.clone(),
                    type_description_hash: t.type_hash.clone(),
                    message_count: t.count,
                }),
            }
        }
        if file.message_count > 0 {
            let (a, b) = (
                file.stats.starting_time_ns,
                file.stats.starting_time_ns + file.stats.duration_ns,
            );
            bounds = Some(match bounds {
                None => (a, b),
                Some((x, y)) => (x.min(a), y.max(b)),
            });
        }
        meta.relative_file_paths.push(file.stats.path.clone());
        meta.files.push(file.stats.clone());
    }
    let (start, end) = bounds.unwrap_or((0, 0));
    meta.starting_time_ns = start;
    meta.duration_ns = end.saturating_sub(start);
    meta.message_count = files.iter().map(|f| f.message_count).sum();
    meta
}
