//! Bounded parsing of the MCAP records this crate reads.
//!
//! Every length read from a file is checked against the bytes that contain it (the file, a record,
//! a decompressed chunk) before anything is sliced or allocated, so a damaged or hostile file gives
//! an error naming what was wrong, never an allocation abort. The `mcap` crate still writes bags;
//! reading goes through here because its readers trust some lengths (a record inside a chunk, a
//! string prefix) enough to allocate them.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::io::Read;

pub(crate) const OP_HEADER: u8 = 0x01;
pub(crate) const OP_FOOTER: u8 = 0x02;
pub(crate) const OP_SCHEMA: u8 = 0x03;
pub(crate) const OP_CHANNEL: u8 = 0x04;
pub(crate) const OP_MESSAGE: u8 = 0x05;
pub(crate) const OP_CHUNK: u8 = 0x06;
pub(crate) const OP_MESSAGE_INDEX: u8 = 0x07;
pub(crate) const OP_CHUNK_INDEX: u8 = 0x08;
pub(crate) const OP_STATISTICS: u8 = 0x0B;
pub(crate) const OP_DATA_END: u8 = 0x0F;
/// Opcodes up to here are the specification's; 0x80 and above are private records, which a reader
/// skips. Anything in between is damage.
const LAST_SPEC_OPCODE: u8 = 0x10;
const FIRST_PRIVATE_OPCODE: u8 = 0x80;

/// Opcode (1 byte) and record length (8 bytes).
pub(crate) const RECORD_PREFIX: usize = 9;
/// The footer record: prefix and three fields (8 + 8 + 4 bytes).
pub(crate) const FOOTER_RECORD_LEN: usize = RECORD_PREFIX + 20;

/// The most a chunk may decompress to. The buffer grows with the bytes actually decompressed,
/// never with the size a chunk declares, so this only stops decompression bombs.
pub(crate) const MAX_CHUNK_UNCOMPRESSED: u64 = 4 << 30;

/// Whether an opcode is one a reader may meet in a well-formed file.
pub(crate) fn is_known_opcode(opcode: u8) -> bool {
    (1..=LAST_SPEC_OPCODE).contains(&opcode) || opcode >= FIRST_PRIVATE_OPCODE
}

/// One record found by its framing: `body` is exactly the bytes its length field claims.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RawRecord<'a> {
    pub opcode: u8,
    /// Where the record starts (its opcode byte) in the buffer it was read from.
    pub offset: usize,
    pub body: &'a [u8],
}

impl RawRecord<'_> {
    /// The offset just past the record.
    pub fn end(&self) -> usize {
        self.offset + RECORD_PREFIX + self.body.len()
    }
}

/// Why no record could be framed at an offset.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum FramingError {
    /// Fewer than 9 bytes left: not even an opcode and a length.
    ShortPrefix { offset: usize, available: usize },
    /// The length field claims more bytes than the buffer holds after it.
    Overrun {
        offset: usize,
        opcode: u8,
        claimed: u64,
        available: usize,
    },
}

impl std::fmt::Display for FramingError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            FramingError::ShortPrefix { offset, available } => write!(
                f,
                "at byte {offset} only {available} bytes remain, too few for a record"
            ),
            FramingError::Overrun {
                offset,
                opcode,
                claimed,
                available,
            } => write!(
                f,
                "the record at byte {offset} (opcode {opcode:#04x}) claims {claimed} bytes but only \
                 {available} follow"
            ),
        }
    }
}

/// The record starting at `offset`, `Ok(None)` at the very end of `data`.
pub(crate) fn record_at(data: &[u8], offset: usize) -> Result<Option<RawRecord<'_>>, FramingError> {
    let available = data.len().saturating_sub(offset);
    if available == 0 {
        return Ok(None);
    }
    if available < RECORD_PREFIX {
        return Err(FramingError::ShortPrefix { offset, available });
    }
    let opcode = data[offset];
    let claimed = u64::from_le_bytes(data[offset + 1..offset + 9].try_into().expect("8 bytes"));
    let after = available - RECORD_PREFIX;
    if claimed > after as u64 {
        return Err(FramingError::Overrun {
            offset,
            opcode,
            claimed,
            available: after,
        });
    }
    let start = offset + RECORD_PREFIX;
    Ok(Some(RawRecord {
        opcode,
        offset,
        body: &data[start..start + claimed as usize],
    }))
}

/// Little-endian fields of one record body, each checked against what is left of it.
pub(crate) struct Fields<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Fields<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        Self { data, pos: 0 }
    }

    fn take(&mut self, n: u64, what: &str) -> Result<&'a [u8], String> {
        let left = self.data.len() - self.pos;
        if n > left as u64 {
            return Err(format!(
                "{what} claims {n} bytes but only {left} remain in its record"
            ));
        }
        let slice = &self.data[self.pos..self.pos + n as usize];
        self.pos += n as usize;
        Ok(slice)
    }

    pub fn u16(&mut self, what: &str) -> Result<u16, String> {
        Ok(u16::from_le_bytes(
            self.take(2, what)?.try_into().expect("2"),
        ))
    }

    pub fn u32(&mut self, what: &str) -> Result<u32, String> {
        Ok(u32::from_le_bytes(
            self.take(4, what)?.try_into().expect("4"),
        ))
    }

    pub fn u64(&mut self, what: &str) -> Result<u64, String> {
        Ok(u64::from_le_bytes(
            self.take(8, what)?.try_into().expect("8"),
        ))
    }

    /// A `uint32` length and that many bytes.
    pub fn prefixed(&mut self, what: &str) -> Result<&'a [u8], String> {
        let len = self.u32(what)?;
        self.take(u64::from(len), what)
    }

    pub fn string(&mut self, what: &str) -> Result<&'a str, String> {
        let bytes = self.prefixed(what)?;
        std::str::from_utf8(bytes).map_err(|_| format!("{what} is not UTF-8"))
    }

    /// A map of strings to strings (`uint32` byte length, then key/value pairs).
    pub fn string_map(&mut self, what: &str) -> Result<BTreeMap<String, String>, String> {
        let mut inner = Fields::new(self.prefixed(what)?);
        let mut map = BTreeMap::new();
        while !inner.is_empty() {
            let key = inner.string(what)?;
            let value = inner.string(what)?;
            map.insert(key.to_owned(), value.to_owned());
        }
        Ok(map)
    }

    pub fn rest(&mut self) -> &'a [u8] {
        let rest = &self.data[self.pos..];
        self.pos = self.data.len();
        rest
    }

    pub fn is_empty(&self) -> bool {
        self.pos == self.data.len()
    }
}

pub(crate) struct SchemaRecord {
    pub id: u16,
    pub name: String,
    pub encoding: String,
    pub data: Vec<u8>,
}

pub(crate) fn parse_schema(body: &[u8]) -> Result<SchemaRecord, String> {
    let mut f = Fields::new(body);
    Ok(SchemaRecord {
        id: f.u16("schema id")?,
        name: f.string("schema name")?.to_owned(),
        encoding: f.string("schema encoding")?.to_owned(),
        data: f.prefixed("schema data")?.to_vec(),
    })
}

pub(crate) struct ChannelRecord {
    pub id: u16,
    pub schema_id: u16,
    pub topic: String,
    pub message_encoding: String,
    pub metadata: BTreeMap<String, String>,
}

pub(crate) fn parse_channel(body: &[u8]) -> Result<ChannelRecord, String> {
    let mut f = Fields::new(body);
    Ok(ChannelRecord {
        id: f.u16("channel id")?,
        schema_id: f.u16("channel schema id")?,
        topic: f.string("channel topic")?.to_owned(),
        message_encoding: f.string("channel message encoding")?.to_owned(),
        metadata: f.string_map("channel metadata")?,
    })
}

pub(crate) struct MessageRecord<'a> {
    pub channel_id: u16,
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: &'a [u8],
}

pub(crate) fn parse_message(body: &[u8]) -> Result<MessageRecord<'_>, String> {
    let mut f = Fields::new(body);
    Ok(MessageRecord {
        channel_id: f.u16("message channel id")?,
        sequence: f.u32("message sequence")?,
        log_time: f.u64("message log time")?,
        publish_time: f.u64("message publish time")?,
        data: f.rest(),
    })
}

pub(crate) struct ChunkRecord<'a> {
    pub uncompressed_size: u64,
    pub uncompressed_crc: u32,
    pub compression: &'a str,
    pub data: &'a [u8],
}

pub(crate) fn parse_chunk(body: &[u8]) -> Result<ChunkRecord<'_>, String> {
    let mut f = Fields::new(body);
    let _start_time = f.u64("chunk start time")?;
    let _end_time = f.u64("chunk end time")?;
    let uncompressed_size = f.u64("chunk uncompressed size")?;
    let uncompressed_crc = f.u32("chunk CRC")?;
    let compression = f.string("chunk compression")?;
    let compressed_size = f.u64("chunk compressed size")?;
    let data = f.take(compressed_size, "chunk data")?;
    Ok(ChunkRecord {
        uncompressed_size,
        uncompressed_crc,
        compression,
        data,
    })
}

/// Decompresses a chunk's records and checks their CRC.
pub(crate) fn chunk_records<'a>(chunk: &ChunkRecord<'a>) -> Result<Cow<'a, [u8]>, String> {
    let declared = chunk.uncompressed_size;
    if declared > MAX_CHUNK_UNCOMPRESSED {
        return Err(format!(
            "claims {declared} uncompressed bytes, more than the {MAX_CHUNK_UNCOMPRESSED} a chunk may hold"
        ));
    }
    let records: Cow<'a, [u8]> = match chunk.compression {
        "" => Cow::Borrowed(chunk.data),
        "zstd" => {
            let decoder = zstd::stream::read::Decoder::with_buffer(chunk.data)
                .map_err(|e| format!("has zstd data that cannot be opened: {e}"))?;
            Cow::Owned(read_at_most(decoder, declared, "zstd")?)
        }
        "lz4" => {
            let decoder = lz4::Decoder::new(chunk.data)
                .map_err(|e| format!("has lz4 data that cannot be opened: {e}"))?;
            Cow::Owned(read_at_most(decoder, declared, "lz4")?)
        }
        other => return Err(format!("uses the unknown compression {other:?}")),
    };
    if records.len() as u64 != declared {
        return Err(format!(
            "claims {declared} uncompressed bytes but holds {}",
            records.len()
        ));
    }
    let calculated = crc32fast::hash(&records);
    if chunk.uncompressed_crc != 0 && calculated != chunk.uncompressed_crc {
        return Err(format!(
            "fails its CRC check (stored {:#010x}, computed {calculated:#010x})",
            chunk.uncompressed_crc
        ));
    }
    Ok(records)
}

/// Reads up to `limit + 1` bytes, growing the buffer only as data arrives.
fn read_at_most(reader: impl Read, limit: u64, what: &str) -> Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity(limit.min(1 << 20) as usize);
    reader
        .take(limit + 1)
        .read_to_end(&mut out)
        .map_err(|e| format!("has damaged {what} data: {e}"))?;
    Ok(out)
}

/// How long a chunk or message index body is by its own fields, for a record whose length field
/// may overstate it; `None` for other records or unparseable fields.
pub(crate) fn fields_len(opcode: u8, body: &[u8]) -> Option<usize> {
    match opcode {
        OP_CHUNK => {
            let chunk = parse_chunk(body).ok()?;
            Some(40 + chunk.compression.len() + chunk.data.len())
        }
        OP_MESSAGE_INDEX => {
            let mut f = Fields::new(body);
            f.u16("").ok()?;
            Some(6 + f.prefixed("").ok()?.len())
        }
        _ => None,
    }
}

/// How many messages a message index record lists, and for which channel.
pub(crate) fn message_index_count(body: &[u8]) -> Result<u64, String> {
    let mut f = Fields::new(body);
    let _channel = f.u16("message index channel")?;
    let entries = f.prefixed("message index entries")?;
    Ok(entries.len() as u64 / 16)
}

pub(crate) struct Footer {
    pub summary_start: u64,
    pub summary_crc: u32,
}

/// The footer of a file that ends with the magic, and where it starts.
pub(crate) fn parse_footer(data: &[u8]) -> Result<(usize, Footer), String> {
    let magic = mcap::MAGIC.len();
    let Some(start) = data.len().checked_sub(magic + FOOTER_RECORD_LEN) else {
        return Err("the file is too short to hold a footer".into());
    };
    if start < magic {
        return Err("the file is too short to hold a footer".into());
    }
    let record = &data[start..data.len() - magic];
    let length = u64::from_le_bytes(record[1..9].try_into().expect("8"));
    if record[0] != OP_FOOTER || length != 20 {
        return Err(format!(
            "the record before the closing magic is not a footer (opcode {:#04x}, length {length})",
            record[0]
        ));
    }
    let mut f = Fields::new(&record[RECORD_PREFIX..]);
    let summary_start = f.u64("footer summary start")?;
    let _summary_offset_start = f.u64("footer summary offset start")?;
    let summary_crc = f.u32("footer summary CRC")?;
    Ok((
        start,
        Footer {
            summary_start,
            summary_crc,
        },
    ))
}

#[derive(Debug)]
pub(crate) struct Statistics {
    pub message_count: u64,
    pub chunk_count: u32,
    pub message_start_time: u64,
    pub message_end_time: u64,
    pub channel_message_counts: BTreeMap<u16, u64>,
}

pub(crate) fn parse_statistics(body: &[u8]) -> Result<Statistics, String> {
    let mut f = Fields::new(body);
    let message_count = f.u64("statistics message count")?;
    let _schemas = f.u16("statistics schema count")?;
    let _channels = f.u32("statistics channel count")?;
    let _attachments = f.u32("statistics attachment count")?;
    let _metadata = f.u32("statistics metadata count")?;
    let chunk_count = f.u32("statistics chunk count")?;
    let message_start_time = f.u64("statistics start time")?;
    let message_end_time = f.u64("statistics end time")?;
    let mut counts = Fields::new(f.prefixed("statistics channel counts")?);
    let mut channel_message_counts = BTreeMap::new();
    while !counts.is_empty() {
        let channel = counts.u16("statistics channel id")?;
        let count = counts.u64("statistics channel count")?;
        channel_message_counts.insert(channel, count);
    }
    Ok(Statistics {
        message_count,
        chunk_count,
        message_start_time,
        message_end_time,
        channel_message_counts,
    })
}

/// The compression a chunk index names.
pub(crate) fn chunk_index_compression(body: &[u8]) -> Result<String, String> {
    let mut f = Fields::new(body);
    let _start_time = f.u64("chunk index start time")?;
    let _end_time = f.u64("chunk index end time")?;
    let _offset = f.u64("chunk index offset")?;
    let _length = f.u64("chunk index length")?;
    let _message_indexes = f.prefixed("chunk index message index offsets")?;
    let _message_index_length = f.u64("chunk index message index length")?;
    Ok(f.string("chunk index compression")?.to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lengths_beyond_their_container_are_errors() {
        let mut record = vec![OP_CHUNK];
        record.extend_from_slice(&u64::MAX.to_le_bytes());
        record.extend_from_slice(&[0; 4]);
        let err = record_at(&record, 0).unwrap_err();
        assert!(matches!(
            err,
            FramingError::Overrun {
                claimed: u64::MAX,
                available: 4,
                ..
            }
        ));
        assert!(matches!(
            record_at(&record[..5], 0),
            Err(FramingError::ShortPrefix { available: 5, .. })
        ));
        assert!(record_at(&record, record.len()).unwrap().is_none());

        // A string whose prefix claims 4 GiB inside a 10-byte body.
        let mut body = 7u16.to_le_bytes().to_vec();
        body.extend_from_slice(&u32::MAX.to_le_bytes());
        body.extend_from_slice(b"abcd");
        let err = parse_schema(&body).err().unwrap();
        assert!(err.contains("schema name claims 4294967295 bytes"), "{err}");
    }

    #[test]
    fn a_chunk_claiming_more_than_it_holds_is_refused_before_allocating() {
        let chunk = ChunkRecord {
            uncompressed_size: 1_800_000_000_000_000_000,
            uncompressed_crc: 0,
            compression: "zstd",
            data: &[1, 2, 3],
        };
        let err = chunk_records(&chunk).err().unwrap();
        assert!(err.contains("more than"), "{err}");
        let plain = ChunkRecord {
            uncompressed_size: 4,
            uncompressed_crc: crc32fast::hash(b"abcd"),
            compression: "",
            data: b"abcd",
        };
        assert_eq!(&*chunk_records(&plain).unwrap(), b"abcd");
        let bad_crc = ChunkRecord {
            uncompressed_crc: 1,
            ..plain
        };
        assert!(chunk_records(&bad_crc).err().unwrap().contains("CRC"));
    }
}
