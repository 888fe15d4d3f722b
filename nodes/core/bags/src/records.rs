//! Bounds-checked parsing of the MCAP records this crate reads.
//!
//! The mcap crate's parsers reserve memory for a string before checking that the record holds
//! it, so a corrupt length prefix could make them allocate gigabytes; these parsers check
//! every length against the record first, so a damaged or foreign file is an error, never a
//! panic or an allocation failure (see the fuzz property tests). Layouts: MCAP specification,
//! "Records".

use std::collections::BTreeMap;

/// The MCAP magic, at both ends of a file.
pub(crate) const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Opcodes (MCAP specification).
pub(crate) mod op {
    pub(crate) const HEADER: u8 = 0x01;
    pub(crate) const FOOTER: u8 = 0x02;
    pub(crate) const SCHEMA: u8 = 0x03;
    pub(crate) const CHANNEL: u8 = 0x04;
    pub(crate) const MESSAGE: u8 = 0x05;
    pub(crate) const CHUNK: u8 = 0x06;
    pub(crate) const CHUNK_INDEX: u8 = 0x08;
    pub(crate) const STATISTICS: u8 = 0x0B;
    pub(crate) const DATA_END: u8 = 0x0F;
}

/// A human name for an opcode, for error messages.
pub(crate) fn opcode_name(opcode: u8) -> &'static str {
    match opcode {
        0x01 => "header",
        0x02 => "footer",
        0x03 => "schema",
        0x04 => "channel",
        0x05 => "message",
        0x06 => "chunk",
        0x07 => "message index",
        0x08 => "chunk index",
        0x09 => "attachment",
        0x0A => "attachment index",
        0x0B => "statistics",
        0x0C => "metadata",
        0x0D => "metadata index",
        0x0E => "summary offset",
        0x0F => "data end",
        0x80..=0xFF => "private",
        _ => "reserved",
    }
}

/// Why a record body does not parse.
pub(crate) type ParseError = String;

struct Body<'a> {
    data: &'a [u8],
    pos: usize,
    what: &'static str,
}

impl<'a> Body<'a> {
    fn new(data: &'a [u8], what: &'static str) -> Self {
        Self { data, pos: 0, what }
    }

    fn take(&mut self, n: usize, field: &str) -> Result<&'a [u8], ParseError> {
        let left = self.data.len() - self.pos;
        if n > left {
            return Err(format!(
                "{} record of {} bytes ends inside {field} (needs {n} bytes at {}, {left} left)",
                self.what,
                self.data.len(),
                self.pos
            ));
        }
        let out = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(out)
    }

    fn array<const N: usize>(&mut self, field: &str) -> Result<[u8; N], ParseError> {
        let bytes = self.take(N, field)?;
        let mut out = [0u8; N];
        out.copy_from_slice(bytes);
        Ok(out)
    }

    fn u16(&mut self, field: &str) -> Result<u16, ParseError> {
        Ok(u16::from_le_bytes(self.array(field)?))
    }

    fn u32(&mut self, field: &str) -> Result<u32, ParseError> {
        Ok(u32::from_le_bytes(self.array(field)?))
    }

    fn u64(&mut self, field: &str) -> Result<u64, ParseError> {
        Ok(u64::from_le_bytes(self.array(field)?))
    }

    fn bytes32(&mut self, field: &str) -> Result<&'a [u8], ParseError> {
        let len = self.u32(field)?;
        self.take(len as usize, field)
    }

    fn string(&mut self, field: &str) -> Result<String, ParseError> {
        let bytes = self.bytes32(field)?;
        String::from_utf8(bytes.to_vec())
            .map_err(|_| format!("{} record: {field} is not UTF-8", self.what))
    }

    fn rest(&mut self) -> &'a [u8] {
        let out = &self.data[self.pos..];
        self.pos = self.data.len();
        out
    }

    /// A `Map<K, V>` or `Array<T>`: a u32 byte length, then entries read by `entry` until
    /// exactly that many bytes are used.
    fn sized<T>(
        &mut self,
        field: &str,
        mut entry: impl FnMut(&mut Body<'a>) -> Result<T, ParseError>,
    ) -> Result<Vec<T>, ParseError> {
        let bytes = self.bytes32(field)?;
        let mut inner = Body::new(bytes, self.what);
        let mut out = Vec::new();
        while inner.pos < inner.data.len() {
            out.push(entry(&mut inner)?);
        }
        Ok(out)
    }
}

/// Header record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Header {
    pub profile: String,
    pub library: String,
}

pub(crate) fn header(data: &[u8]) -> Result<Header, ParseError> {
    let mut b = Body::new(data, "header");
    Ok(Header {
        profile: b.string("profile")?,
        library: b.string("library")?,
    })
}

/// Footer record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Footer {
    pub summary_start: u64,
    pub summary_offset_start: u64,
    pub summary_crc: u32,
}

pub(crate) fn footer(data: &[u8]) -> Result<Footer, ParseError> {
    let mut b = Body::new(data, "footer");
    Ok(Footer {
        summary_start: b.u64("summary_start")?,
        summary_offset_start: b.u64("summary_offset_start")?,
        summary_crc: b.u32("summary_crc")?,
    })
}

/// Schema record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Schema {
    pub id: u16,
    pub name: String,
    pub encoding: String,
    pub data: Vec<u8>,
}

pub(crate) fn schema(data: &[u8]) -> Result<Schema, ParseError> {
    let mut b = Body::new(data, "schema");
    Ok(Schema {
        id: b.u16("id")?,
        name: b.string("name")?,
        encoding: b.string("encoding")?,
        data: b.bytes32("data")?.to_vec(),
    })
}

/// Channel record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Channel {
    pub id: u16,
    pub schema_id: u16,
    pub topic: String,
    pub message_encoding: String,
    pub metadata: BTreeMap<String, String>,
}

pub(crate) fn channel(data: &[u8]) -> Result<Channel, ParseError> {
    let mut b = Body::new(data, "channel");
    let id = b.u16("id")?;
    let schema_id = b.u16("schema_id")?;
    let topic = b.string("topic")?;
    let message_encoding = b.string("message_encoding")?;
    let entries = b.sized("metadata", |e| Ok((e.string("key")?, e.string("value")?)))?;
    Ok(Channel {
        id,
        schema_id,
        topic,
        message_encoding,
        metadata: entries.into_iter().collect(),
    })
}

/// Message record header; the payload is the rest of the record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct MessageHeader {
    pub channel_id: u16,
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
}

pub(crate) fn message(data: &[u8]) -> Result<(MessageHeader, &[u8]), ParseError> {
    let mut b = Body::new(data, "message");
    let header = MessageHeader {
        channel_id: b.u16("channel_id")?,
        sequence: b.u32("sequence")?,
        log_time: b.u64("log_time")?,
        publish_time: b.u64("publish_time")?,
    };
    Ok((header, b.rest()))
}

/// Chunk record header (the compressed records follow).
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct ChunkHeader {
    pub message_start_time: u64,
    pub message_end_time: u64,
    pub uncompressed_size: u64,
    pub uncompressed_crc: u32,
    pub compression: String,
    pub compressed_size: u64,
}

pub(crate) fn chunk_header(data: &[u8]) -> Result<ChunkHeader, ParseError> {
    let mut b = Body::new(data, "chunk");
    let header = ChunkHeader {
        message_start_time: b.u64("message_start_time")?,
        message_end_time: b.u64("message_end_time")?,
        uncompressed_size: b.u64("uncompressed_size")?,
        uncompressed_crc: b.u32("uncompressed_crc")?,
        compression: b.string("compression")?,
        compressed_size: b.u64("records length")?,
    };
    let left = (data.len() - b.pos) as u64;
    if header.compressed_size > left {
        return Err(format!(
            "chunk records length {} exceeds the {left} bytes left in the record",
            header.compressed_size
        ));
    }
    Ok(header)
}

/// Chunk index record (summary section).
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct ChunkIndex {
    pub message_start_time: u64,
    pub message_end_time: u64,
    pub chunk_start_offset: u64,
    pub chunk_length: u64,
    pub compression: String,
    pub compressed_size: u64,
    pub uncompressed_size: u64,
}

pub(crate) fn chunk_index(data: &[u8]) -> Result<ChunkIndex, ParseError> {
    let mut b = Body::new(data, "chunk index");
    let message_start_time = b.u64("message_start_time")?;
    let message_end_time = b.u64("message_end_time")?;
    let chunk_start_offset = b.u64("chunk_start_offset")?;
    let chunk_length = b.u64("chunk_length")?;
    let _offsets = b.sized("message_index_offsets", |e| {
        Ok((e.u16("channel_id")?, e.u64("offset")?))
    })?;
    let _message_index_length = b.u64("message_index_length")?;
    Ok(ChunkIndex {
        message_start_time,
        message_end_time,
        chunk_start_offset,
        chunk_length,
        compression: b.string("compression")?,
        compressed_size: b.u64("compressed_size")?,
        uncompressed_size: b.u64("uncompressed_size")?,
    })
}

/// Statistics record (summary section).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub(crate) struct Statistics {
    pub message_count: u64,
    pub chunk_count: u32,
    pub message_start_time: u64,
    pub message_end_time: u64,
    pub channel_message_counts: BTreeMap<u16, u64>,
}

pub(crate) fn statistics(data: &[u8]) -> Result<Statistics, ParseError> {
    let mut b = Body::new(data, "statistics");
    let message_count = b.u64("message_count")?;
    let _schema_count = b.u16("schema_count")?;
    let _channel_count = b.u32("channel_count")?;
    let _attachment_count = b.u32("attachment_count")?;
    let _metadata_count = b.u32("metadata_count")?;
    let chunk_count = b.u32("chunk_count")?;
    let message_start_time = b.u64("message_start_time")?;
    let message_end_time = b.u64("message_end_time")?;
    let counts = b.sized("channel_message_counts", |e| {
        Ok((e.u16("channel_id")?, e.u64("count")?))
    })?;
    Ok(Statistics {
        message_count,
        chunk_count,
        message_start_time,
        message_end_time,
        channel_message_counts: counts.into_iter().collect(),
    })
}

/// Data end record: the data section CRC.
pub(crate) fn data_end(data: &[u8]) -> Result<u32, ParseError> {
    Body::new(data, "data end").u32("data_section_crc")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn truncated_fields_are_errors() {
        assert!(header(&[]).is_err());
        // A string length prefix of 4 GiB in a 6-byte record: an error, no allocation.
        assert!(header(&[0xFF, 0xFF, 0xFF, 0xFF, b'a', b'b']).is_err());
        let mut ok = Vec::new();
        for s in ["ros2", "lib"] {
            ok.extend_from_slice(&(s.len() as u32).to_le_bytes());
            ok.extend_from_slice(s.as_bytes());
        }
        assert_eq!(
            header(&ok).expect("valid"),
            Header {
                profile: "ros2".into(),
                library: "lib".into()
            }
        );
        assert!(message(&[0; 21]).is_err());
        let (h, data) = message(&[0; 25]).expect("22-byte header and 3 bytes");
        assert_eq!((h.channel_id, data.len()), (0, 3));
        assert!(data_end(&[1, 2]).is_err());
        assert_eq!(opcode_name(op::CHUNK), "chunk");
    }
}
