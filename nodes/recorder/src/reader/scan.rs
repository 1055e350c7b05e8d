//! The linear scan of a bag's records, chunks included.
//!
//! One linear scan serves every reader of a bag: it walks the records in file order, opening each
//! chunk only once its whole record is present and its CRC checks out. A file whose writer was
//! killed therefore yields every message of its complete chunks and then one `Incomplete`
//! error, instead of failing up front the way a summary-based reader does. Recovery runs the same
//! scan in a mode that steps over a damaged chunk (or, when the framing itself is broken, searches
//! for the next chunk that checks out) and reports what it left out (see `damage`).

mod damage;

use std::collections::hash_map::Entry;
use std::collections::{BTreeMap, BTreeSet, HashMap, VecDeque};

use super::{resolve_channel, stored_schema, Bag, BagMessage, StoredChannel, StoredSchema};
use crate::records::{self, RawRecord};
use crate::BagError;

use damage::Damage;
pub use damage::DroppedData;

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

/// Iterator over a bag's messages; see [`Bag::messages`].
pub struct Messages<'a> {
    pub(super) scan: Scan<'a>,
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
    pub(super) fn new(bag: &'a Bag, recovering: bool) -> Self {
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
    // One match over MCAP's record kinds in the order the specification lists them (~150 lines).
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
