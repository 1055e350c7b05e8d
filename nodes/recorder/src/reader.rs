//! Reading a bag, complete or not.
//!
//! One linear scan serves every reader here: it walks the records in file order, opening each
//! chunk only once its whole record is present and its CRC checks out. A file whose writer was
//! killed therefore yields every message of its complete chunks and then one `Incomplete`
//! error, instead of failing up front the way a summary-based reader does. Recovery runs the same
//! scan in a mode that steps over a damaged chunk (or, when the framing itself is broken, searches
//! for the next chunk that checks out) and reports what it left out.
//!
//! The summary section is used only when its CRC checks out; otherwise counts come from the data.

use std::collections::hash_map::Entry;
use std::collections::{BTreeMap, BTreeSet, HashMap, VecDeque};
use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use softmanip_msgs::RosMessage;

use crate::records::{self, RawRecord};
use crate::writer::QOS_METADATA_KEY;
use crate::{BagError, BagInfo, TopicInfo};

/// One message as stored.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagMessage {
    pub topic: Arc<str>,
    /// ROS type name, `pkg/msg/Name`.
    pub type_name: Arc<str>,
    /// Per-channel sequence number the writer assigned.
    pub sequence: u32,
    pub log_time_ns: u64,
    pub publish_time_ns: u64,
    /// The CDR payload, encapsulation header included.
    pub data: Vec<u8>,
}

impl BagMessage {
    /// Decodes the payload as `M`, after checking that the bag says it is an `M`.
    pub fn decode<M: RosMessage>(&self) -> Result<M, BagError> {
        let expected = M::type_name();
        if *self.type_name != *expected {
            return Err(BagError::WrongType {
                topic: self.topic.to_string(),
                actual: self.type_name.to_string(),
                expected,
            });
        }
        Ok(M::from_cdr(&self.data)?)
    }
}

/// A schema record as stored.
#[derive(Debug, Clone)]
pub(crate) struct StoredSchema {
    pub name: String,
    pub encoding: String,
    pub data: Vec<u8>,
}

/// A channel record as stored, with its schema resolved.
#[derive(Debug, Clone)]
pub(crate) struct StoredChannel {
    pub topic: Arc<str>,
    pub type_name: Arc<str>,
    pub schema: Option<StoredSchema>,
    pub message_encoding: String,
    pub metadata: BTreeMap<String, String>,
}

/// A part of a file that a recovering scan left out.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DroppedData {
    /// Byte offsets in the original file.
    pub bytes: Range<u64>,
    /// Messages it held, when the file says (from the message indexes after a chunk).
    pub messages: Option<u64>,
    /// What was wrong, e.g. `chunk 3 fails its CRC check (...)`.
    pub reason: String,
}

impl fmt::Display for DroppedData {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "bytes {}..{}", self.bytes.start, self.bytes.end)?;
        match self.messages {
            Some(count) => write!(f, " ({count} messages)")?,
            None => write!(f, " (message count unknown)")?,
        }
        write!(f, ": {}", self.reason)
    }
}

/// What the scan reports, in file order.
pub(crate) enum ScanItem {
    /// A channel appeared (before its first message).
    Channel(u16),
    Message {
        channel_id: u16,
        message: BagMessage,
    },
    /// Only in a recovering scan: data that was skipped.
    Dropped(DroppedData),
}

/// A summary section whose CRC checked out (or that carries none).
#[derive(Debug, Default)]
pub(crate) struct Summary {
    schemas: HashMap<u16, StoredSchema>,
    pub channels: HashMap<u16, StoredChannel>,
    pub stats: Option<records::Statistics>,
    compressions: BTreeSet<String>,
}

/// An open bag file.
pub struct Bag {
    bag_dir: Option<PathBuf>,
    mcap_path: PathBuf,
    data: Vec<u8>,
    /// `Ok(None)`: no summary (an unfinished file, or a writer that wrote none). `Err`: why the
    /// summary is not trusted.
    summary: Result<Option<Summary>, String>,
    /// Where the data section's records end at the latest: the footer of a finished file.
    data_limit: usize,
    complete: bool,
    start_magic_damaged: bool,
}

/// Resolves `bags/NAME` (a bag directory) or a `.mcap` file to the MCAP file to read, and the bag
/// directory it belongs to. A file belongs to its folder's bag when the folder holds a
/// `metadata.yaml` or the file has rosbag2's name for it (`NAME/NAME_0.mcap`); any other file is a
/// loose MCAP file, with no bag directory.
pub fn resolve_mcap(path: &Path) -> Result<(Option<PathBuf>, PathBuf), BagError> {
    if path.is_file() {
        return Ok((bag_dir_of_file(path), path.to_path_buf()));
    }
    if !path.is_dir() {
        return Err(BagError::NotFound(path.to_path_buf()));
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(path)
        .map_err(BagError::io(path))?
        .filter_map(|entry| entry.ok().map(|entry| entry.path()))
        .filter(|file| file.extension().is_some_and(|ext| ext == "mcap"))
        .collect();
    files.sort();
    match files.len() {
        0 => Err(BagError::NoMcapFile(path.to_path_buf())),
        1 => Ok((Some(path.to_path_buf()), files.remove(0))),
        _ => Err(BagError::SeveralMcapFiles {
            dir: path.to_path_buf(),
            files: files
                .iter()
                .filter_map(|f| f.file_name().map(|n| n.to_string_lossy().into_owned()))
                .collect::<Vec<_>>()
                .join(", "),
        }),
    }
}

fn bag_dir_of_file(file: &Path) -> Option<PathBuf> {
    let dir = file.parent().filter(|d| !d.as_os_str().is_empty())?;
    if dir.join(crate::METADATA_FILE).is_file() {
        return Some(dir.to_path_buf());
    }
    let dir_name = dir
        .canonicalize()
        .ok()?
        .file_name()?
        .to_string_lossy()
        .into_owned();
    let stem = file.file_stem()?.to_string_lossy().into_owned();
    let index = stem.strip_prefix(&dir_name)?.strip_prefix('_')?;
    (!index.is_empty() && index.bytes().all(|b| b.is_ascii_digit())).then(|| dir.to_path_buf())
}

/// Reads and checks a finished file's summary section.
fn read_summary(data: &[u8]) -> Result<(usize, Option<Summary>), String> {
    let (footer_start, footer) = records::parse_footer(data)?;
    if footer.summary_start == 0 {
        return Ok((footer_start, None));
    }
    let start = footer.summary_start;
    if start < mcap::MAGIC.len() as u64 || start > footer_start as u64 {
        return Err(format!(
            "the footer places the summary section at byte {start}, outside the file's {} data bytes",
            footer_start
        ));
    }
    let start = start as usize;
    if footer.summary_crc != 0 {
        // The CRC covers the summary section and the footer up to its CRC field.
        let covered = &data[start..footer_start + records::RECORD_PREFIX + 16];
        let calculated = crc32fast::hash(covered);
        if calculated != footer.summary_crc {
            return Err(format!(
                "its summary section fails its CRC check (stored {:#010x}, computed {calculated:#010x})",
                footer.summary_crc
            ));
        }
    }
    let section = &data[..footer_start];
    let mut summary = Summary::default();
    let mut pos = start;
    while let Some(record) = records::record_at(section, pos).map_err(|e| e.to_string())? {
        pos = record.end();
        let problem = |e: String| format!("its summary section is damaged: {e}");
        match record.opcode {
            records::OP_SCHEMA => {
                let schema = records::parse_schema(record.body).map_err(problem)?;
                summary.schemas.insert(schema.id, stored_schema(schema));
            }
            records::OP_CHANNEL => {
                let channel = records::parse_channel(record.body).map_err(problem)?;
                let id = channel.id;
                let stored = resolve_channel(channel, &summary.schemas, None).map_err(problem)?;
                summary.channels.insert(id, stored);
            }
            records::OP_STATISTICS => {
                summary.stats = Some(records::parse_statistics(record.body).map_err(problem)?);
            }
            records::OP_CHUNK_INDEX => {
                let compression = records::chunk_index_compression(record.body).map_err(problem)?;
                if !compression.is_empty() {
                    summary.compressions.insert(compression);
                }
            }
            _ => {}
        }
    }
    Ok((footer_start, Some(summary)))
}

fn stored_schema(schema: records::SchemaRecord) -> StoredSchema {
    StoredSchema {
        name: schema.name,
        encoding: schema.encoding,
        data: schema.data,
    }
}

/// A channel with its schema looked up among those read so far, then in the summary.
fn resolve_channel(
    channel: records::ChannelRecord,
    schemas: &HashMap<u16, StoredSchema>,
    summary: Option<&Summary>,
) -> Result<StoredChannel, String> {
    let schema = match channel.schema_id {
        0 => None,
        id => Some(
            schemas
                .get(&id)
                .or_else(|| summary.and_then(|s| s.schemas.get(&id)))
                .cloned()
                .ok_or_else(|| {
                    format!(
                        "channel {} ({}) refers to schema {id}, which does not precede it",
                        channel.id, channel.topic
                    )
                })?,
        ),
    };
    let type_name = schema.as_ref().map(|s| s.name.clone()).unwrap_or_default();
    Ok(StoredChannel {
        topic: channel.topic.into(),
        type_name: type_name.into(),
        schema,
        message_encoding: channel.message_encoding,
        metadata: channel.metadata,
    })
}

impl Bag {
    /// Opens a bag directory or an `.mcap` file. An incomplete file opens too: see
    /// [`Bag::is_complete`]; so does one whose summary is damaged (then [`Bag::info`] counts from
    /// the data and says why).
    pub fn open(path: impl AsRef<Path>) -> Result<Self, BagError> {
        Self::open_with(path.as_ref(), false)
    }

    /// Like [`Bag::open`], but a file whose first 8 bytes (the magic) are damaged opens too when
    /// an MCAP header record follows them: recovery reads what comes after.
    pub(crate) fn open_for_recovery(path: &Path) -> Result<Self, BagError> {
        Self::open_with(path, true)
    }

    /// A bag held in memory; `name` stands for its file in messages.
    pub fn from_bytes(name: impl Into<PathBuf>, data: Vec<u8>) -> Result<Self, BagError> {
        Self::from_parts(None, name.into(), data, false)
    }

    fn open_with(path: &Path, allow_damaged_magic: bool) -> Result<Self, BagError> {
        let (bag_dir, mcap_path) = resolve_mcap(path)?;
        let data = std::fs::read(&mcap_path).map_err(BagError::io(&mcap_path))?;
        Self::from_parts(bag_dir, mcap_path, data, allow_damaged_magic)
    }

    fn from_parts(
        bag_dir: Option<PathBuf>,
        mcap_path: PathBuf,
        data: Vec<u8>,
        allow_damaged_magic: bool,
    ) -> Result<Self, BagError> {
        let magic = mcap::MAGIC.len();
        let header_follows = || {
            data.get(magic) == Some(&records::OP_HEADER)
                && matches!(records::record_at(&data, magic), Ok(Some(_)))
        };
        let start_magic_damaged = data.len() < magic || &data[..magic] != mcap::MAGIC;
        if start_magic_damaged && !(allow_damaged_magic && header_follows()) {
            return Err(BagError::NotMcap {
                path: mcap_path,
                detail: format!(
                    "it does not start with the MCAP magic bytes ({} bytes long)",
                    data.len()
                ),
            });
        }
        let complete = data.len() >= 2 * magic && &data[data.len() - magic..] == mcap::MAGIC;
        let (data_limit, summary) = if complete {
            match read_summary(&data) {
                Ok((footer_start, summary)) => (footer_start, Ok(summary)),
                Err(problem) => (data.len() - magic, Err(problem)),
            }
        } else {
            (data.len(), Ok(None))
        };
        Ok(Self {
            bag_dir,
            mcap_path,
            data,
            summary,
            data_limit,
            complete,
            start_magic_damaged,
        })
    }

    /// Whether the file's first 8 bytes are not the MCAP magic (only with `open_for_recovery`).
    pub(crate) fn start_magic_damaged(&self) -> bool {
        self.start_magic_damaged
    }

    pub fn mcap_path(&self) -> &Path {
        &self.mcap_path
    }

    /// The bag directory: the one opened, or the folder of a file that has a bag's name or a
    /// `metadata.yaml` beside it. `None` for a loose `.mcap` file.
    pub fn bag_dir(&self) -> Option<&Path> {
        self.bag_dir.as_deref()
    }

    /// Whether the writer finished the file (footer and end magic present).
    pub fn is_complete(&self) -> bool {
        self.complete
    }

    /// Why the summary section is not used, if it is damaged.
    pub fn summary_problem(&self) -> Option<&str> {
        self.summary.as_ref().err().map(String::as_str)
    }

    pub(crate) fn file_size(&self) -> u64 {
        self.data.len() as u64
    }

    pub(crate) fn trusted_summary(&self) -> Option<&Summary> {
        self.summary.as_ref().ok().and_then(Option::as_ref)
    }

    /// Every message in file order. For an incomplete bag the last item is an `Incomplete` error,
    /// after all messages of the complete chunks; for a damaged one, a `Corrupt` error.
    pub fn messages(&self) -> Messages<'_> {
        Messages {
            scan: Scan::new(self, false),
        }
    }

    /// The bag's summary. For a complete bag this reads the summary section; for an incomplete
    /// one, or one whose summary fails its CRC, it scans the data and says in `problem` why.
    pub fn info(&self) -> Result<BagInfo, BagError> {
        match self.trusted_summary() {
            Some(summary) if summary.stats.is_some() => Ok(self.info_from_summary(summary)),
            _ => self.info_from_scan(),
        }
    }

    fn info_from_summary(&self, summary: &Summary) -> BagInfo {
        let stats = summary.stats.as_ref().expect("checked by the caller");
        let mut topics: Vec<TopicInfo> = summary
            .channels
            .iter()
            .map(|(id, channel)| TopicInfo {
                topic: channel.topic.to_string(),
                type_name: channel.type_name.to_string(),
                serialization_format: channel.message_encoding.clone(),
                offered_qos_yaml: channel
                    .metadata
                    .get(QOS_METADATA_KEY)
                    .cloned()
                    .unwrap_or_default(),
                message_count: stats.channel_message_counts.get(id).copied().unwrap_or(0),
            })
            .collect();
        topics.sort_by(|a, b| a.topic.cmp(&b.topic));
        let empty = stats.message_count == 0;
        BagInfo {
            mcap_path: self.mcap_path.clone(),
            file_size: self.file_size(),
            complete: true,
            problem: None,
            message_count: stats.message_count,
            chunk_count: u64::from(stats.chunk_count),
            compression: summary.compressions.iter().cloned().collect(),
            start_time_ns: if empty { 0 } else { stats.message_start_time },
            end_time_ns: if empty { 0 } else { stats.message_end_time },
            topics,
        }
    }

    fn info_from_scan(&self) -> Result<BagInfo, BagError> {
        let mut scan = Scan::new(self, false);
        let mut counts: HashMap<u16, u64> = HashMap::new();
        let mut bounds: Option<(u64, u64)> = None;
        let mut problem = self
            .summary_problem()
            .map(|p| format!("{p}; the counts below come from the data"));
        let mut total = 0;
        for item in scan.by_ref() {
            match item {
                Ok(ScanItem::Channel(id)) => {
                    counts.entry(id).or_insert(0);
                }
                Ok(ScanItem::Message {
                    channel_id,
                    message,
                }) => {
                    total += 1;
                    let t = message.log_time_ns;
                    bounds = Some(bounds.map_or((t, t), |(a, b)| (a.min(t), b.max(t))));
                    *counts.entry(channel_id).or_insert(0) += 1;
                }
                Ok(ScanItem::Dropped(_)) => unreachable!("only a recovering scan drops data"),
                Err(err @ BagError::Incomplete { .. }) => problem = Some(err.to_string()),
                // Damage in a file that does not end as a finished one does: shown, as before.
                Err(err @ BagError::Corrupt { .. }) if !self.complete => {
                    problem = Some(err.to_string())
                }
                Err(err) => return Err(err),
            }
        }
        let mut topics: Vec<TopicInfo> = counts
            .iter()
            .filter_map(|(id, count)| {
                scan.channels.get(id).map(|channel| TopicInfo {
                    topic: channel.topic.to_string(),
                    type_name: channel.type_name.to_string(),
                    serialization_format: channel.message_encoding.clone(),
                    offered_qos_yaml: channel
                        .metadata
                        .get(QOS_METADATA_KEY)
                        .cloned()
                        .unwrap_or_default(),
                    message_count: *count,
                })
            })
            .collect();
        topics.sort_by(|a, b| a.topic.cmp(&b.topic));
        let (start_time_ns, end_time_ns) = bounds.unwrap_or((0, 0));
        Ok(BagInfo {
            mcap_path: self.mcap_path.clone(),
            file_size: self.file_size(),
            complete: self.complete && problem.is_none(),
            problem,
            message_count: total,
            chunk_count: scan.chunks_read,
            compression: scan.chunk_compressions.iter().cloned().collect(),
            start_time_ns,
            end_time_ns,
            topics,
        })
    }

    /// What `bag recover` would keep and leave out, without writing anything: the number of
    /// messages it would keep, and the ranges it would drop.
    pub fn recovery_preview(&self) -> (u64, Vec<DroppedData>) {
        let mut kept = 0;
        let mut dropped = Vec::new();
        for item in self.scan(true) {
            match item {
                Ok(ScanItem::Message { .. }) => kept += 1,
                Ok(ScanItem::Dropped(what)) => dropped.push(what),
                Ok(ScanItem::Channel(_)) => {}
                // A recovering scan reports damage as dropped data; nothing else can fail.
                Err(_) => break,
            }
        }
        (kept, dropped)
    }

    /// A scan that stops at the first damage (`recovering` false) or steps over it, reporting
    /// each skipped range as [`ScanItem::Dropped`].
    pub(crate) fn scan(&self, recovering: bool) -> Scan<'_> {
        Scan::new(self, recovering)
    }
}

/// Iterator over a bag's messages; see [`Bag::messages`].
pub struct Messages<'a> {
    scan: Scan<'a>,
}

impl Iterator for Messages<'_> {
    type Item = Result<BagMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            match self.scan.next()? {
                Ok(ScanItem::Message { message, .. }) => return Some(Ok(message)),
                Ok(ScanItem::Channel(_) | ScanItem::Dropped(_)) => continue,
                Err(err) => return Some(Err(err)),
            }
        }
    }
}

/// Damage met by the scan.
struct Damage {
    bytes: Range<usize>,
    reason: String,
    /// Whether the damaged range's own length field held, so the next record starts right after.
    framing_intact: bool,
}

/// The linear scan behind every reader.
pub(crate) struct Scan<'a> {
    bag: &'a Bag,
    recovering: bool,
    pos: usize,
    schemas: HashMap<u16, StoredSchema>,
    pub channels: HashMap<u16, StoredChannel>,
    /// Items of the last chunk read, all checked, waiting to be yielded.
    pending: VecDeque<ScanItem>,
    /// Chunk records met so far, readable or not (chunks are numbered from 1 in messages).
    pub chunks_met: u64,
    /// Chunks met whose header leaves the CRC unset (0), so only decompression checks them.
    pub chunks_without_crc: u64,
    /// Chunks read whole.
    pub chunks_read: u64,
    pub chunk_compressions: BTreeSet<String>,
    /// Messages yielded so far.
    pub messages_seen: u64,
    /// The last record was a chunk or one of the message indexes that follow it.
    after_chunk: bool,
    done: bool,
}

impl<'a> Scan<'a> {
    fn new(bag: &'a Bag, recovering: bool) -> Self {
        Self {
            bag,
            recovering,
            pos: mcap::MAGIC.len(),
            schemas: HashMap::new(),
            channels: HashMap::new(),
            pending: VecDeque::new(),
            chunks_met: 0,
            chunks_without_crc: 0,
            chunks_read: 0,
            chunk_compressions: BTreeSet::new(),
            messages_seen: 0,
            after_chunk: false,
            done: false,
        }
    }

    fn data(&self) -> &'a [u8] {
        let bag: &'a Bag = self.bag;
        &bag.data[..bag.data_limit]
    }

    /// Damage that stops a reading scan. In a file that does not end as a finished one does,
    /// the message says so too, but does not blame the damage on it.
    fn fail(&mut self, detail: String) -> BagError {
        let detail = if self.bag.complete {
            detail
        } else if records::parse_footer(&self.bag.data).is_ok() {
            format!("{detail}; besides, the 8 bytes after its footer are not MCAP's closing magic")
        } else {
            format!("{detail}; the file also ends without a footer (perhaps its writer did not finish it)")
        };
        self.corrupt(detail)
    }

    fn corrupt(&mut self, detail: String) -> BagError {
        self.done = true;
        BagError::Corrupt {
            path: self.bag.mcap_path.clone(),
            messages: self.messages_seen,
            detail,
        }
    }

    /// The file ends early (only in a file that does not end as a finished one does).
    fn incomplete(&mut self, detail: String) -> BagError {
        self.done = true;
        BagError::Incomplete {
            path: self.bag.mcap_path.clone(),
            messages: self.messages_seen,
            detail,
        }
    }

    /// Why no record can be framed at `offset`, and whether that is the file ending early (a
    /// record cut short) rather than damage (a length that runs past the data, while the record's
    /// own fields end inside it).
    fn framing_problem(&mut self, offset: usize, framing: records::FramingError) -> (String, bool) {
        let data = self.data();
        let records::FramingError::Overrun {
            opcode,
            claimed,
            available,
            ..
        } = framing
        else {
            return if self.bag.complete {
                (format!("its framing is broken: {framing}"), false)
            } else {
                let available = data.len() - offset;
                (
                    format!(
                        "the file ends at byte {}, {available} bytes into the 9-byte opcode and \
                         length of a record",
                        data.len()
                    ),
                    true,
                )
            };
        };
        let what = if opcode == records::OP_CHUNK {
            self.chunks_met += 1;
            format!("chunk {} at byte {offset}", self.chunks_met)
        } else {
            format!("the record at byte {offset} (opcode {opcode:#04x})")
        };
        let fields_end = records::fields_len(opcode, &data[offset + records::RECORD_PREFIX..])
            .map(|len| offset + records::RECORD_PREFIX + len);
        let limit = if self.bag.complete {
            let footer = self.bag.data.len() - mcap::MAGIC.len() - records::FOOTER_RECORD_LEN;
            format!("the footer at byte {footer}")
        } else {
            format!("the end of the file at byte {}", data.len())
        };
        match fields_end {
            Some(end) => (
                format!(
                    "{what} is damaged: its record length {claimed} runs past {limit}, though \
                     its own fields end at byte {end}"
                ),
                false,
            ),
            None if self.bag.complete => (
                format!("{what} is damaged: its record length {claimed} runs past {limit}"),
                false,
            ),
            None => (
                format!(
                    "the file ends inside {what}, {} of its {} bytes present",
                    records::RECORD_PREFIX + available,
                    records::RECORD_PREFIX as u64 + claimed
                ),
                true,
            ),
        }
    }

    /// Messages listed by the message indexes that follow `offset`.
    fn indexed_messages_after(&self, mut offset: usize) -> Option<u64> {
        let mut total = None;
        while let Ok(Some(record)) = records::record_at(self.data(), offset) {
            if record.opcode != records::OP_MESSAGE_INDEX {
                break;
            }
            let count = records::message_index_count(record.body).ok()?;
            total = Some(total.unwrap_or(0) + count);
            offset = record.end();
        }
        total
    }

    /// The next offset after `from` where a chunk record starts that checks out whole.
    fn next_good_chunk(&self, from: usize) -> Option<usize> {
        let data = self.data();
        (from..data.len()).find(|&offset| {
            data[offset] == records::OP_CHUNK
                && matches!(records::record_at(data, offset), Ok(Some(record))
                    if records::parse_chunk(record.body)
                        .and_then(|chunk| records::chunk_records(&chunk))
                        .is_ok())
        })
    }

    /// Handles damage: an error when reading, a dropped range (and a jump past it) when
    /// recovering.
    fn damaged(&mut self, damage: Damage) -> Result<(), BagError> {
        if !self.recovering {
            return Err(self.fail(damage.reason));
        }
        let (end, messages) = if damage.framing_intact {
            let end = damage.bytes.end;
            (end, self.indexed_messages_after(end))
        } else {
            let end = self
                .next_good_chunk(damage.bytes.start + 1)
                .unwrap_or(self.data().len());
            (end, None)
        };
        if !damage.framing_intact {
            self.after_chunk = false;
        }
        self.pos = end;
        self.pending.push_back(ScanItem::Dropped(DroppedData {
            bytes: damage.bytes.start as u64..end as u64,
            messages,
            reason: damage.reason,
        }));
        if end >= self.data().len() {
            self.done = true;
        }
        Ok(())
    }

    /// Reads a whole chunk before yielding any of it, so a chunk that fails its CRC or is
    /// damaged inside contributes nothing.
    fn read_chunk(&mut self, record: RawRecord<'a>) -> Result<(), Damage> {
        self.chunks_met += 1;
        let number = self.chunks_met;
        let bytes = record.offset..record.end();
        let damage = |reason: String| Damage {
            bytes: bytes.clone(),
            reason: format!(
                "chunk {number} (bytes {}..{}) {reason}",
                bytes.start, bytes.end
            ),
            framing_intact: true,
        };
        let chunk = records::parse_chunk(record.body)
            .map_err(|e| damage(format!("has a damaged header: {e}")))?;
        if chunk.uncompressed_crc == 0 {
            self.chunks_without_crc += 1;
        }
        let compression = chunk.compression.to_owned();
        let inner = records::chunk_records(&chunk).map_err(&damage)?;
        // A chunk damaged half-way must not leave its schemas and channels behind: later chunks
        // would then skip announcing them.
        let known = (self.schemas.clone(), self.channels.clone());
        let read = self.read_chunk_records(&inner, &damage);
        if read.is_err() {
            (self.schemas, self.channels) = known;
        }
        let (items, orphans) = read?;
        self.chunks_read += 1;
        if !compression.is_empty() {
            self.chunk_compressions.insert(compression);
        }
        self.pending.extend(items);
        for (channel, count) in orphans {
            self.pending.push_back(ScanItem::Dropped(DroppedData {
                bytes: bytes.start as u64..bytes.end as u64,
                messages: Some(count),
                reason: format!(
                    "chunk {number} holds messages on channel {channel}, whose definition was lost \
                     with damaged data"
                ),
            }));
        }
        Ok(())
    }

    /// The records of a decompressed chunk, and the messages on unknown channels per channel.
    #[allow(clippy::type_complexity)]
    fn read_chunk_records(
        &mut self,
        inner: &[u8],
        damage: &dyn Fn(String) -> Damage,
    ) -> Result<(VecDeque<ScanItem>, BTreeMap<u16, u64>), Damage> {
        let mut items = VecDeque::new();
        let mut orphans: BTreeMap<u16, u64> = BTreeMap::new();
        let mut offset = 0;
        loop {
            let record = match records::record_at(inner, offset) {
                Ok(Some(record)) => record,
                Ok(None) => break,
                Err(e) => {
                    return Err(damage(format!(
                        "is damaged inside its decompressed records: {e}"
                    )))
                }
            };
            offset = record.end();
            let handled = self
                .handle(record)
                .map_err(|e| damage(format!("is damaged inside its decompressed records: {e}")))?;
            match handled {
                Handled::Items(new) => items.extend(new),
                Handled::UnknownChannel(channel) if self.recovering => {
                    *orphans.entry(channel).or_insert(0) += 1;
                }
                Handled::UnknownChannel(channel) => {
                    return Err(damage(format!(
                        "holds a message on channel {channel}, which no readable record defines"
                    )))
                }
            }
        }
        Ok((items, orphans))
    }

    /// A schema, channel or message record, inside a chunk or not.
    fn handle(&mut self, record: RawRecord<'_>) -> Result<Handled, String> {
        let bag: &'a Bag = self.bag;
        let summary = bag.trusted_summary();
        match record.opcode {
            records::OP_SCHEMA => {
                let schema = records::parse_schema(record.body)?;
                self.schemas.insert(schema.id, stored_schema(schema));
                Ok(Handled::Items(vec![]))
            }
            records::OP_CHANNEL => {
                let channel = records::parse_channel(record.body)?;
                if self.channels.contains_key(&channel.id) {
                    return Ok(Handled::Items(vec![]));
                }
                let id = channel.id;
                let stored = resolve_channel(channel, &self.schemas, summary)?;
                self.channels.insert(id, stored);
                Ok(Handled::Items(vec![ScanItem::Channel(id)]))
            }
            records::OP_MESSAGE => {
                let message = records::parse_message(record.body)?;
                let mut items = Vec::with_capacity(2);
                let channel = match self.channels.entry(message.channel_id) {
                    Entry::Occupied(known) => known.into_mut(),
                    // Its definition may have been in a damaged chunk; the summary repeats it.
                    Entry::Vacant(unknown) => {
                        match summary.and_then(|s| s.channels.get(&message.channel_id)) {
                            Some(channel) => {
                                items.push(ScanItem::Channel(message.channel_id));
                                unknown.insert(channel.clone())
                            }
                            None => return Ok(Handled::UnknownChannel(message.channel_id)),
                        }
                    }
                };
                items.push(ScanItem::Message {
                    channel_id: message.channel_id,
                    message: BagMessage {
                        topic: channel.topic.clone(),
                        type_name: channel.type_name.clone(),
                        sequence: message.sequence,
                        log_time_ns: message.log_time,
                        publish_time_ns: message.publish_time,
                        data: message.data.to_vec(),
                    },
                });
                Ok(Handled::Items(items))
            }
            _ => Ok(Handled::Items(vec![])),
        }
    }

    fn yield_item(&mut self, item: ScanItem) -> ScanItem {
        if let ScanItem::Message { .. } = &item {
            self.messages_seen += 1;
        }
        item
    }

    /// Reads the next record into `pending`; `Ok(false)` at the end of the data section.
    fn advance(&mut self) -> Result<bool, BagError> {
        let data = self.data();
        let offset = self.pos;
        let record = match records::record_at(data, offset) {
            Ok(Some(record)) => record,
            Ok(None) if self.bag.complete || self.recovering => return Ok(false),
            Ok(None) => {
                return Err(self.incomplete(format!(
                    "the file ends at byte {offset}, after a whole record, without a summary or \
                     footer"
                )))
            }
            Err(framing) => {
                let (reason, ends_early) = self.framing_problem(offset, framing);
                if ends_early && !self.recovering {
                    return Err(self.incomplete(reason));
                }
                self.damaged(Damage {
                    bytes: offset..data.len(),
                    reason,
                    framing_intact: false,
                })?;
                return Ok(true);
            }
        };
        self.pos = record.end();
        if let Some(len) = records::fields_len(record.opcode, record.body) {
            if record.body[len..].iter().any(|&b| b != 0) {
                // The length field overstates the record (bytes that are not padding follow its
                // fields): the next record starts where its fields end.
                self.pos = offset + records::RECORD_PREFIX + len;
            }
        }
        let bytes = offset..self.pos;
        let was_after_chunk = std::mem::replace(&mut self.after_chunk, false);
        match record.opcode {
            records::OP_CHUNK => {
                self.after_chunk = true;
                if let Err(damage) = self.read_chunk(record) {
                    self.damaged(damage)?;
                }
            }
            records::OP_MESSAGE_INDEX if was_after_chunk => self.after_chunk = true,
            records::OP_MESSAGE_INDEX => {
                // Writers put message indexes right after their chunk: one anywhere else means
                // the record before it was a chunk whose opcode was damaged.
                self.after_chunk = true;
                let messages = records::message_index_count(record.body).unwrap_or(0);
                self.damaged(Damage {
                    bytes: bytes.clone(),
                    reason: format!(
                        "a message index for {messages} messages at byte {offset} follows no chunk, \
                         so the record before it was damaged"
                    ),
                    framing_intact: true,
                })?;
            }
            records::OP_DATA_END | records::OP_FOOTER if !self.ends_data(record) => {
                // The data goes on: a damaged record, such as a chunk whose opcode changed.
                self.after_chunk = true;
                let messages = self.indexed_messages_after(bytes.end);
                self.damaged(Damage {
                    bytes,
                    reason: format!(
                        "the record at byte {offset} has opcode {:#04x} ({}), which only ends the \
                         data section, yet the data goes on after it{}",
                        record.opcode,
                        if record.opcode == records::OP_FOOTER {
                            "footer"
                        } else {
                            "data end"
                        },
                        match messages {
                            Some(_) => {
                                " with message indexes (perhaps a chunk whose opcode byte is \
                                 damaged)"
                            }
                            None => "",
                        }
                    ),
                    framing_intact: true,
                })?;
            }
            records::OP_DATA_END | records::OP_FOOTER => {
                return if self.bag.complete || self.recovering {
                    Ok(false)
                } else if records::parse_footer(&self.bag.data).is_ok() {
                    Err(self.corrupt(
                        "its data section, summary and footer are there, but the 8 bytes after \
                         the footer are not MCAP's closing magic"
                            .to_owned(),
                    ))
                } else {
                    Err(self.incomplete(
                        "the file ends after its data section, without a complete summary and \
                         footer"
                            .to_owned(),
                    ))
                };
            }
            records::OP_MESSAGE if self.chunks_met > 0 => {
                // Writers that chunk put every message in a chunk: this is a damaged record
                // (a message index whose opcode changed, say).
                self.damaged(Damage {
                    bytes,
                    reason: format!(
                        "a message record at byte {offset} lies outside any chunk, in a file whose \
                         messages are in chunks: a damaged record"
                    ),
                    framing_intact: true,
                })?;
            }
            records::OP_SCHEMA | records::OP_CHANNEL | records::OP_MESSAGE => {
                match self.handle(record) {
                    Ok(Handled::Items(items)) => self.pending.extend(items),
                    Ok(Handled::UnknownChannel(channel)) => self.damaged(Damage {
                        bytes,
                        reason: format!(
                            "the message at byte {offset} is on channel {channel}, which no \
                             readable record defines"
                        ),
                        framing_intact: true,
                    })?,
                    Err(e) => self.damaged(Damage {
                        bytes,
                        reason: format!(
                            "the record at byte {offset} (opcode {:#04x}) is malformed: {e}",
                            record.opcode
                        ),
                        framing_intact: true,
                    })?,
                }
            }
            opcode if records::is_known_opcode(opcode) => {}
            opcode => {
                // Possibly a chunk whose opcode byte was damaged: its message indexes follow.
                self.after_chunk = true;
                let messages = self.indexed_messages_after(bytes.end);
                self.damaged(Damage {
                    bytes,
                    reason: format!(
                        "the record at byte {offset} has the unknown opcode {opcode:#04x}{}",
                        match messages {
                            Some(_) => {
                                " and is followed by message indexes (perhaps a chunk whose opcode \
                                 byte is damaged)"
                            }
                            None => "",
                        }
                    ),
                    framing_intact: true,
                })?;
            }
        }
        Ok(true)
    }
}

impl Scan<'_> {
    /// Whether a data end or footer record really ends the data section: a footer is followed
    /// only by the closing magic; a data end by the summary section (where the footer places
    /// it) or the footer, never by the records of the data section.
    fn ends_data(&self, record: RawRecord<'_>) -> bool {
        let file = &self.bag.data;
        if record.opcode == records::OP_FOOTER {
            return file.len() - record.end() <= mcap::MAGIC.len();
        }
        if let Ok(Some(next)) = records::record_at(self.data(), record.end()) {
            let data_record = [
                records::OP_CHUNK,
                records::OP_MESSAGE_INDEX,
                records::OP_MESSAGE,
            ];
            if data_record.contains(&next.opcode) {
                return false;
            }
        }
        // Where the footer places the summary, when the summary checked out (so the footer did).
        match records::parse_footer(file) {
            Ok((footer_start, footer)) if self.bag.complete && self.bag.summary.is_ok() => {
                let summary = match footer.summary_start {
                    0 => footer_start as u64,
                    start => start,
                };
                record.end() as u64 == summary
            }
            _ => true,
        }
    }
}

enum Handled {
    Items(Vec<ScanItem>),
    /// A message on a channel no readable record defines.
    UnknownChannel(u16),
}

impl Iterator for Scan<'_> {
    type Item = Result<ScanItem, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(item) = self.pending.pop_front() {
                return Some(Ok(self.yield_item(item)));
            }
            if self.done {
                return None;
            }
            match self.advance() {
                Ok(true) => continue,
                Ok(false) => self.done = true,
                Err(err) => return Some(Err(err)),
            }
        }
    }
}
