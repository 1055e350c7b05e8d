//! What the scan does with damage: stop with an error when reading, or step over the damaged
//! range and report it as dropped data when recovering.

use std::fmt;
use std::ops::Range;

use super::{Scan, ScanItem};
use crate::records;
use crate::BagError;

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

/// Damage met by the scan.
pub(super) struct Damage {
    pub(super) bytes: Range<usize>,
    pub(super) reason: String,
    /// Whether the damaged range's own length field held, so the next record starts right after.
    pub(super) framing_intact: bool,
}

impl Scan<'_> {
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

    pub(super) fn corrupt(&mut self, detail: String) -> BagError {
        self.done = true;
        BagError::Corrupt {
            path: self.bag.mcap_path.clone(),
            messages: self.messages_seen,
            detail,
        }
    }

    /// The file ends early (only in a file that does not end as a finished one does).
    pub(super) fn incomplete(&mut self, detail: String) -> BagError {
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
    pub(super) fn framing_problem(
        &mut self,
        offset: usize,
        framing: records::FramingError,
    ) -> (String, bool) {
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
    pub(super) fn indexed_messages_after(&self, mut offset: usize) -> Option<u64> {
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
    pub(super) fn damaged(&mut self, damage: Damage) -> Result<(), BagError> {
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
}
