//! Reading an MCAP file record by record, and decoding chunks.
//!
//! One record framing reader serves the bag reader, `verify` and `recover`: it knows the
//! offset of every record, checks each declared length against what the file still holds
//! (a truncated file is a clear error, never a huge allocation), and keeps the CRC of the
//! bytes read so far for the data section check. Chunks are decompressed by the mcap crate's
//! sans-I/O reader with a record length limit and their CRC checked before any record is
//! used, so a damaged chunk yields nothing.

use std::io::{self, Read};

use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use crate::crc::Crc32;
use crate::records::{self, op};

/// Largest uncompressed chunk this crate decodes (a corrupt size beyond it is an error
/// rather than a huge allocation). rosbag2 and the mcap writers use chunks of about 1 MiB.
pub(crate) const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// Why the framing of a file stops.
#[derive(Debug)]
pub(crate) enum FramingError {
    /// The file ends inside a record (or a record claims more bytes than are left).
    Truncated { offset: u64, reason: String },
    /// Reading failed.
    Io(io::Error),
}

/// Reads records (`opcode`, `u64` length, body) from a stream of known length.
pub(crate) struct RecordReader<R> {
    inner: R,
    pos: u64,
    len: u64,
    crc: Option<Crc32>,
    crc_before: Option<Crc32>,
    body: Vec<u8>,
}

impl<R: Read> RecordReader<R> {
    /// A reader at offset `pos` of a stream of `len` bytes; `hash` keeps the CRC of everything
    /// read (start it at offset 0 for the data section CRC).
    pub(crate) fn new(inner: R, pos: u64, len: u64, hash: bool) -> Self {
        Self {
            inner,
            pos,
            len,
            crc: hash.then(Crc32::new),
            crc_before: None,
            body: Vec::new(),
        }
    }

    /// The offset of the next byte.
    pub(crate) fn position(&self) -> u64 {
        self.pos
    }

    /// Reads exactly `n` raw bytes (the magic), or `None` if fewer are left.
    pub(crate) fn raw(&mut self, n: usize) -> Result<Option<Vec<u8>>, FramingError> {
        if self.len - self.pos < n as u64 {
            return Ok(None);
        }
        let mut buf = vec![0u8; n];
        self.inner.read_exact(&mut buf).map_err(FramingError::Io)?;
        self.hash(&buf);
        self.pos += n as u64;
        Ok(Some(buf))
    }

    fn hash(&mut self, data: &[u8]) {
        if let Some(crc) = self.crc.as_mut() {
            crc.update(data);
        }
    }

    /// The next record: its offset and opcode (the body is [`RecordReader::body`]), or `None`
    /// at the end of the stream, exactly between records.
    pub(crate) fn next_record(&mut self) -> Result<Option<(u64, u8)>, FramingError> {
        let offset = self.pos;
        self.crc_before = self.crc;
        let left = self.len - self.pos;
        if left == 0 {
            return Ok(None);
        }
        if left < 9 {
            return Err(FramingError::Truncated {
                offset,
                reason: format!(
                    "the file ends {left} bytes into a record's 9-byte opcode and length"
                ),
            });
        }
        let mut head = [0u8; 9];
        self.inner.read_exact(&mut head).map_err(FramingError::Io)?;
        let opcode = head[0];
        let mut len_bytes = [0u8; 8];
        len_bytes.copy_from_slice(&head[1..]);
        let body_len = u64::from_le_bytes(len_bytes);
        let available = left - 9;
        if body_len > available {
            return Err(FramingError::Truncated {
                offset,
                reason: format!(
                    "{} record declares {body_len} bytes, only {available} are left",
                    records::opcode_name(opcode)
                ),
            });
        }
        // Fits in memory: the file holds it.
        let body_len = usize::try_from(body_len).map_err(|_| FramingError::Truncated {
            offset,
            reason: "record too large for this platform".to_owned(),
        })?;
        self.body.clear();
        self.body.resize(body_len, 0);
        self.inner
            .read_exact(&mut self.body)
            .map_err(FramingError::Io)?;
        if let Some(crc) = self.crc.as_mut() {
            crc.update(&head);
            crc.update(&self.body);
        }
        self.pos += 9 + body_len as u64;
        Ok(Some((offset, opcode)))
    }

    /// The body of the record [`RecordReader::next_record`] returned last.
    pub(crate) fn body(&self) -> &[u8] {
        &self.body
    }

    /// The CRC of every byte before the last record returned (for the data end record).
    pub(crate) fn crc_before_record(&self) -> Option<u32> {
        self.crc_before.map(|crc| crc.finish())
    }
}

/// A record from inside a chunk.
#[derive(Debug)]
pub(crate) enum ChunkItem {
    Schema(records::Schema),
    Channel(records::Channel),
    Message {
        header: records::MessageHeader,
        data: Vec<u8>,
    },
}

/// Decompresses a chunk record's body, checks its CRC, and parses the schema, channel and
/// message records inside (others are skipped). `Err` says why the chunk is unusable; then
/// none of its records should be used.
pub(crate) fn decode_chunk(body: &[u8]) -> Result<(records::ChunkHeader, Vec<ChunkItem>), String> {
    let header = records::chunk_header(body)?;
    if header.uncompressed_size > MAX_CHUNK_BYTES {
        return Err(format!(
            "chunk declares {} uncompressed bytes, more than the {MAX_CHUNK_BYTES} this reader accepts",
            header.uncompressed_size
        ));
    }
    if header.compression.is_empty() && header.uncompressed_size != header.compressed_size {
        return Err(format!(
            "uncompressed chunk declares {} uncompressed bytes but holds {}",
            header.uncompressed_size, header.compressed_size
        ));
    }
    let limit = usize::try_from(header.uncompressed_size.max(body.len() as u64))
        .map_err(|_| "chunk too large for this platform".to_owned())?;
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(limit),
    );
    let mut prefix = [0u8; 9];
    prefix[0] = op::CHUNK;
    prefix[1..].copy_from_slice(&(body.len() as u64).to_le_bytes());
    let mut sources: [&[u8]; 2] = [&prefix, body];
    let mut source = 0;
    let mut items = Vec::new();
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| describe_mcap_error(&e))? {
            LinearReadEvent::ReadRequest(need) => {
                while source < sources.len() && sources[source].is_empty() {
                    source += 1;
                }
                if source == sources.len() {
                    reader.notify_read(0);
                    continue;
                }
                let from = &mut sources[source];
                let n = need.min(from.len());
                reader.insert(n).copy_from_slice(&from[..n]);
                reader.notify_read(n);
                *from = &from[n..];
            }
            LinearReadEvent::Record { opcode, data } => match opcode {
                op::SCHEMA => items.push(ChunkItem::Schema(records::schema(data)?)),
                op::CHANNEL => items.push(ChunkItem::Channel(records::channel(data)?)),
                op::MESSAGE => {
                    let (header, payload) = records::message(data)?;
                    items.push(ChunkItem::Message {
                        header,
                        data: payload.to_vec(),
                    });
                }
                _ => {}
            },
        }
    }
    Ok((header, items))
}

fn describe_mcap_error(error: &mcap::McapError) -> String {
    match error {
        mcap::McapError::BadChunkCrc { saved, calculated } => {
            format!("chunk CRC mismatch (stored {saved:08x}, computed {calculated:08x})")
        }
        other => other.to_string(),
    }
}
