//! Reading a bag, complete or not.
//!
//! [`Bag`] opens a file and reads its summary section; every read of the data goes through the
//! linear scan in `scan`.
//!
//! The summary section is used only when its CRC checks out; otherwise counts come from the data.

mod scan;

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use softmanip_msgs::RosMessage;

use crate::records;
use crate::writer::QOS_METADATA_KEY;
use crate::{BagError, BagInfo, TopicInfo};

pub use scan::{DroppedData, Messages};
pub(crate) use scan::{Scan, ScanItem};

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
