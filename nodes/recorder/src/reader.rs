//! Reading a bag, complete or not.
//!
//! One linear scan serves every reader here: it walks the records in file order, opening each
//! chunk only once its whole record is present and its CRC checks out. A file whose writer was
//! killed therefore yields every message of its complete chunks and then one `Incomplete`
//! error, instead of failing up front the way a summary-based reader does.

use std::collections::{BTreeMap, BTreeSet, HashMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::read::ChunkReader;
use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use softmanip_msgs::RosMessage;

use crate::info::chunk_compressions;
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

/// What the scan reports, in file order.
pub(crate) enum ScanItem {
    /// A channel appeared (before its first message).
    Channel(u16),
    Message {
        channel_id: u16,
        message: BagMessage,
    },
}

/// An open bag file.
pub struct Bag {
    bag_dir: Option<PathBuf>,
    mcap_path: PathBuf,
    data: Vec<u8>,
    /// Present when the file ends with a footer and magic and its summary parses.
    summary: Option<mcap::Summary>,
    complete: bool,
}

/// Resolves `bags/NAME` (a bag directory) or a `.mcap` file to the MCAP file to read.
pub fn resolve_mcap(path: &Path) -> Result<(Option<PathBuf>, PathBuf), BagError> {
    if path.is_file() {
        return Ok((path.parent().map(Path::to_path_buf), path.to_path_buf()));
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

impl Bag {
    /// Opens a bag directory or an `.mcap` file. An incomplete file opens too: see
    /// [`Bag::is_complete`].
    pub fn open(path: impl AsRef<Path>) -> Result<Self, BagError> {
        Self::open_with(path.as_ref(), true)
    }

    /// Like [`Bag::open`], but with `strict_summary` false a damaged summary section is ignored
    /// (the scan still reads the data section), which is what recovery needs.
    pub(crate) fn open_with(path: &Path, strict_summary: bool) -> Result<Self, BagError> {
        let (bag_dir, mcap_path) = resolve_mcap(path)?;
        let data = std::fs::read(&mcap_path).map_err(BagError::io(&mcap_path))?;
        if data.len() < mcap::MAGIC.len() || &data[..mcap::MAGIC.len()] != mcap::MAGIC {
            return Err(BagError::NotMcap {
                path: mcap_path,
                detail: format!(
                    "it does not start with the MCAP magic bytes ({} bytes long)",
                    data.len()
                ),
            });
        }
        let ends_with_magic = data.len() >= 2 * mcap::MAGIC.len()
            && &data[data.len() - mcap::MAGIC.len()..] == mcap::MAGIC;
        let summary = if ends_with_magic {
            match mcap::Summary::read(&data) {
                Ok(summary) => summary,
                Err(_) if !strict_summary => None,
                Err(err) => {
                    return Err(BagError::Corrupt {
                        path: mcap_path,
                        messages: 0,
                        detail: format!("its summary section cannot be read: {err}"),
                    })
                }
            }
        } else {
            None
        };
        Ok(Self {
            bag_dir,
            mcap_path,
            data,
            summary,
            complete: ends_with_magic,
        })
    }

    pub fn mcap_path(&self) -> &Path {
        &self.mcap_path
    }

    /// The bag directory, when opened through one (or the file's folder).
    pub fn bag_dir(&self) -> Option<&Path> {
        self.bag_dir.as_deref()
    }

    /// Whether the writer finished the file (footer and end magic present).
    pub fn is_complete(&self) -> bool {
        self.complete
    }

    /// Every message in file order. For an incomplete bag the last item is an `Incomplete` error,
    /// after all messages of the complete chunks; for a damaged one, a `Corrupt` error.
    pub fn messages(&self) -> Messages<'_> {
        Messages {
            scan: Scan::new(self),
        }
    }

    /// The bag's summary. For a complete bag this reads the summary section; for an incomplete
    /// one it scans the readable part and says in `problem` what is missing.
    pub fn info(&self) -> Result<BagInfo, BagError> {
        match &self.summary {
            Some(summary) if summary.stats.is_some() => Ok(self.info_from_summary(summary)),
            _ => self.info_from_scan(),
        }
    }

    fn info_from_summary(&self, summary: &mcap::Summary) -> BagInfo {
        let stats = summary.stats.as_ref().expect("checked by the caller");
        let mut topics: Vec<TopicInfo> = summary
            .channels
            .values()
            .map(|channel| TopicInfo {
                topic: channel.topic.clone(),
                type_name: channel
                    .schema
                    .as_ref()
                    .map(|schema| schema.name.clone())
                    .unwrap_or_default(),
                serialization_format: channel.message_encoding.clone(),
                offered_qos_yaml: channel
                    .metadata
                    .get(QOS_METADATA_KEY)
                    .cloned()
                    .unwrap_or_default(),
                message_count: stats
                    .channel_message_counts
                    .get(&channel.id)
                    .copied()
                    .unwrap_or(0),
            })
            .collect();
        topics.sort_by(|a, b| a.topic.cmp(&b.topic));
        let compression = chunk_compressions(summary);
        let empty = stats.message_count == 0;
        BagInfo {
            mcap_path: self.mcap_path.clone(),
            file_size: self.data.len() as u64,
            complete: true,
            problem: None,
            message_count: stats.message_count,
            chunk_count: u64::from(stats.chunk_count),
            compression,
            start_time_ns: if empty { 0 } else { stats.message_start_time },
            end_time_ns: if empty { 0 } else { stats.message_end_time },
            topics,
        }
    }

    fn info_from_scan(&self) -> Result<BagInfo, BagError> {
        let mut scan = Scan::new(self);
        let mut counts: HashMap<u16, u64> = HashMap::new();
        let mut bounds: Option<(u64, u64)> = None;
        let mut problem = None;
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
                Err(err @ BagError::Incomplete { .. }) => problem = Some(err.to_string()),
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
        let mut compression: Vec<String> = scan.chunk_compressions.iter().cloned().collect();
        compression.sort();
        let (start_time_ns, end_time_ns) = bounds.unwrap_or((0, 0));
        Ok(BagInfo {
            mcap_path: self.mcap_path.clone(),
            file_size: self.data.len() as u64,
            complete: self.complete,
            problem,
            message_count: total,
            chunk_count: scan.chunks_seen,
            compression,
            start_time_ns,
            end_time_ns,
            topics,
        })
    }

    pub(crate) fn scan(&self) -> Scan<'_> {
        Scan::new(self)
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
                Ok(ScanItem::Channel(_)) => continue,
                Ok(ScanItem::Message { message, .. }) => return Some(Ok(message)),
                Err(err) => return Some(Err(err)),
            }
        }
    }
}

/// The linear scan behind every reader.
pub(crate) struct Scan<'a> {
    bag: &'a Bag,
    reader: LinearReader,
    remaining: &'a [u8],
    schemas: HashMap<u16, StoredSchema>,
    pub channels: HashMap<u16, StoredChannel>,
    /// Items of the last chunk read, all checked, waiting to be yielded.
    pending: VecDeque<ScanItem>,
    pub chunks_seen: u64,
    pub chunk_compressions: BTreeSet<String>,
    /// Messages yielded so far.
    pub messages_seen: u64,
    saw_footer: bool,
    done: bool,
}

impl<'a> Scan<'a> {
    fn new(bag: &'a Bag) -> Self {
        let options = LinearReaderOptions::default()
            .with_skip_end_magic(!bag.complete)
            .with_emit_chunks(true)
            .with_record_length_limit(bag.data.len());
        Self {
            bag,
            reader: LinearReader::new_with_options(options),
            remaining: &bag.data,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            pending: VecDeque::new(),
            chunks_seen: 0,
            chunk_compressions: BTreeSet::new(),
            messages_seen: 0,
            saw_footer: false,
            done: false,
        }
    }

    fn fail(&mut self, detail: String) -> BagError {
        self.done = true;
        let path = self.bag.mcap_path.clone();
        let messages = self.messages_seen;
        if self.bag.complete {
            BagError::Corrupt {
                path,
                messages,
                detail,
            }
        } else {
            BagError::Incomplete {
                path,
                messages,
                detail,
            }
        }
    }

    /// Reads a whole chunk before yielding any of it, so a chunk that fails its CRC or ends
    /// early contributes nothing.
    fn read_chunk(
        &mut self,
        header: mcap::records::ChunkHeader,
        data: &[u8],
    ) -> Result<(), String> {
        let chunk_number = self.chunks_seen + 1;
        let compression = header.compression.clone();
        let records = ChunkReader::new(header, data)
            .map_err(|err| format!("chunk {chunk_number} cannot be opened: {err}"))?;
        let mut items = VecDeque::new();
        for record in records {
            let record = record.map_err(|err| format!("chunk {chunk_number} is damaged: {err}"))?;
            if let Some(item) = self.handle(record)? {
                items.push_back(item);
            }
        }
        self.chunks_seen = chunk_number;
        if !compression.is_empty() {
            self.chunk_compressions.insert(compression);
        }
        self.pending = items;
        Ok(())
    }

    fn handle(&mut self, record: Record<'_>) -> Result<Option<ScanItem>, String> {
        match record {
            Record::Schema { header, data } => {
                self.schemas.insert(
                    header.id,
                    StoredSchema {
                        name: header.name,
                        encoding: header.encoding,
                        data: data.into_owned(),
                    },
                );
                Ok(None)
            }
            Record::Channel(channel) => {
                if self.channels.contains_key(&channel.id) {
                    return Ok(None); // repeated in the summary section
                }
                let schema = match channel.schema_id {
                    0 => None,
                    id => Some(self.schemas.get(&id).cloned().ok_or_else(|| {
                        format!(
                            "channel {} ({}) refers to schema {id}, which does not precede it",
                            channel.id, channel.topic
                        )
                    })?),
                };
                let type_name = schema.as_ref().map(|s| s.name.clone()).unwrap_or_default();
                self.channels.insert(
                    channel.id,
                    StoredChannel {
                        topic: channel.topic.into(),
                        type_name: type_name.into(),
                        schema,
                        message_encoding: channel.message_encoding,
                        metadata: channel.metadata,
                    },
                );
                Ok(Some(ScanItem::Channel(channel.id)))
            }
            Record::Message { header, data } => {
                let channel = self.channels.get(&header.channel_id).ok_or_else(|| {
                    format!(
                        "message {} refers to channel {}, which does not precede it",
                        header.sequence, header.channel_id
                    )
                })?;
                Ok(Some(ScanItem::Message {
                    channel_id: header.channel_id,
                    message: BagMessage {
                        topic: channel.topic.clone(),
                        type_name: channel.type_name.clone(),
                        sequence: header.sequence,
                        log_time_ns: header.log_time,
                        publish_time_ns: header.publish_time,
                        data: data.into_owned(),
                    },
                }))
            }
            Record::Footer(_) => {
                self.saw_footer = true;
                Ok(None)
            }
            _ => Ok(None),
        }
    }

    fn yield_item(&mut self, item: ScanItem) -> ScanItem {
        if let ScanItem::Message { .. } = &item {
            self.messages_seen += 1;
        }
        item
    }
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
            let event = match self.reader.next_event() {
                None if self.saw_footer => {
                    self.done = true;
                    return None;
                }
                None => {
                    let detail = "the file ends without a footer".to_owned();
                    return Some(Err(self.fail(detail)));
                }
                Some(Err(mcap::McapError::UnexpectedEof)) => {
                    let detail = "the file ends inside a record, such as a chunk the writer had not finished"
                        .to_owned();
                    return Some(Err(self.fail(detail)));
                }
                Some(Err(err)) => return Some(Err(self.fail(err.to_string()))),
                Some(Ok(event)) => event,
            };
            match event {
                LinearReadEvent::ReadRequest(wanted) => {
                    let len = wanted.min(self.remaining.len());
                    self.reader
                        .insert(len)
                        .copy_from_slice(&self.remaining[..len]);
                    self.reader.notify_read(len);
                    self.remaining = &self.remaining[len..];
                }
                LinearReadEvent::Record { data, opcode } => {
                    let parsed = match mcap::parse_record(opcode, data) {
                        Ok(record) => record.into_owned(),
                        Err(err) => {
                            let detail =
                                format!("a record with opcode {opcode:#04x} is malformed: {err}");
                            return Some(Err(self.fail(detail)));
                        }
                    };
                    let outcome = match parsed {
                        Record::Chunk { header, data } => {
                            self.read_chunk(header, &data).map(|()| None)
                        }
                        other => self.handle(other),
                    };
                    match outcome {
                        Ok(Some(item)) => return Some(Ok(self.yield_item(item))),
                        Ok(None) => continue,
                        Err(detail) => return Some(Err(self.fail(detail))),
                    }
                }
            }
        }
    }
}
