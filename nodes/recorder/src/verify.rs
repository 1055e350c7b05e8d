//! `softmanip bag info --verify`, like `mcap doctor`: plain `bag info` trusts the summary, as
//! `ros2 bag info` does, so a chunk damaged after its summary was written goes unseen. Verifying
//! reads every chunk (the recovering scan: CRC, decompression, every record), counts the messages
//! that can really be read, per topic, against the summary's counts, and names each damaged part.

use std::collections::BTreeMap;
use std::fmt;
use std::path::PathBuf;

use crate::reader::{Bag, DroppedData, ScanItem};
use crate::BagInfo;

/// Readable messages of one topic.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicCheck {
    pub topic: String,
    pub readable: u64,
    /// What the summary says the topic holds, when the file has a usable one.
    pub in_summary: Option<u64>,
}

/// What reading every chunk found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VerifyReport {
    pub mcap_path: PathBuf,
    /// Whether the file ends with MCAP's closing magic, as a finished file does.
    pub complete: bool,
    /// Why the summary section is not used, if it is damaged.
    pub summary_problem: Option<String>,
    /// The summary's message and chunk counts, when it has usable statistics.
    pub summary_messages: Option<u64>,
    pub summary_chunks: Option<u64>,
    /// Chunk records found in the data, and those read whole.
    pub chunks_found: u64,
    pub chunks_readable: u64,
    /// Chunks found whose CRC field is 0 (not set), so only decompression checked them.
    pub chunks_without_crc: u64,
    pub messages_readable: u64,
    /// Sorted by topic name.
    pub topics: Vec<TopicCheck>,
    /// Each part of the data that could not be read, in file order.
    pub damaged: Vec<DroppedData>,
}

impl Bag {
    /// Reads every chunk; see [`VerifyReport`].
    pub fn verify(&self) -> VerifyReport {
        let mut scan = self.scan(true);
        let mut readable: BTreeMap<u16, u64> = BTreeMap::new();
        let mut damaged = Vec::new();
        let mut messages_readable = 0;
        for item in scan.by_ref() {
            match item {
                Ok(ScanItem::Channel(id)) => {
                    readable.entry(id).or_insert(0);
                }
                Ok(ScanItem::Message { channel_id, .. }) => {
                    messages_readable += 1;
                    *readable.entry(channel_id).or_insert(0) += 1;
                }
                Ok(ScanItem::Dropped(what)) => damaged.push(what),
                // A recovering scan reports damage as dropped data; nothing else can fail.
                Err(err) => {
                    damaged.push(DroppedData {
                        bytes: 0..self.file_size(),
                        messages: None,
                        reason: err.to_string(),
                    });
                    break;
                }
            }
        }
        let summary = self.trusted_summary();
        let stats = summary.and_then(|s| s.stats.as_ref());
        let mut checks: BTreeMap<String, TopicCheck> = BTreeMap::new();
        let blank = |topic: &str| TopicCheck {
            topic: topic.to_owned(),
            readable: 0,
            in_summary: stats.map(|_| 0),
        };
        if let (Some(summary), Some(stats)) = (summary, stats) {
            for (id, channel) in &summary.channels {
                let listed = stats.channel_message_counts.get(id).copied().unwrap_or(0);
                let check = checks
                    .entry(channel.topic.to_string())
                    .or_insert_with(|| blank(&channel.topic));
                *check.in_summary.get_or_insert(0) += listed;
            }
        }
        for (id, count) in readable {
            if let Some(channel) = scan.channels.get(&id) {
                let check = checks
                    .entry(channel.topic.to_string())
                    .or_insert_with(|| blank(&channel.topic));
                check.readable += count;
            }
        }
        VerifyReport {
            mcap_path: self.mcap_path().to_path_buf(),
            complete: self.is_complete(),
            summary_problem: self.summary_problem().map(str::to_owned),
            summary_messages: stats.map(|s| s.message_count),
            summary_chunks: stats.map(|s| u64::from(s.chunk_count)),
            chunks_found: scan.chunks_met,
            chunks_readable: scan.chunks_read,
            chunks_without_crc: scan.chunks_without_crc,
            messages_readable,
            topics: checks.into_values().collect(),
            damaged,
        }
    }

    /// What plain `bag info` read, for its `Checked:` line.
    pub fn info_coverage(&self, info: &BagInfo) -> &'static str {
        let from_summary = self.trusted_summary().is_some_and(|s| s.stats.is_some());
        if from_summary {
            "summary only (run with --verify to read every chunk)"
        } else if info.problem.is_some() {
            "the data up to its first problem (run with --verify to read every chunk)"
        } else {
            "every chunk (the file has no usable summary)"
        }
    }
}

impl VerifyReport {
    /// Why the bag fails verification (damaged data or summary, a file that does not end as a
    /// finished one does), on one line; `None` when everything reads.
    pub fn problem(&self) -> Option<String> {
        let mut parts = Vec::new();
        if !self.damaged.is_empty() {
            let count = self.damaged.len();
            let lost = match self.summary_messages {
                Some(total) => format!(
                    "{} of the summary's {total} messages cannot be read",
                    total.saturating_sub(self.messages_readable)
                ),
                None => {
                    let (their, they) = if count == 1 {
                        ("its", "it")
                    } else {
                        ("their", "they")
                    };
                    match self.damaged.iter().map(|d| d.messages).sum::<Option<u64>>() {
                        Some(listed) => format!("{their} message indexes list {listed} messages"),
                        None => format!("how many messages {they} held is unknown"),
                    }
                }
            };
            parts.push(format!(
                "{count} damaged part{} of its data ({lost})",
                if count == 1 { "" } else { "s" }
            ));
        }
        if let Some(problem) = &self.summary_problem {
            parts.push(problem.clone());
        }
        if !self.complete {
            parts.push(
                "it does not end with MCAP's closing magic (perhaps its writer did not finish it)"
                    .to_owned(),
            );
        }
        if parts.is_empty() {
            return None;
        }
        let file = self.mcap_path.display();
        Some(format!(
            "{file} fails verification: {}; `softmanip bag recover {file}` keeps every chunk that \
             checks out",
            parts.join("; ")
        ))
    }
}

impl fmt::Display for VerifyReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "Checked:           every chunk")?;
        match self.summary_chunks {
            Some(total) => writeln!(f, "Chunks readable:   {} of {total}", self.chunks_readable)?,
            None => writeln!(
                f,
                "Chunks readable:   {} of {} found (no usable summary to compare with)",
                self.chunks_readable, self.chunks_found
            )?,
        }
        if self.chunks_without_crc > 0 {
            writeln!(
                f,
                "Without CRC:       {} of the chunks found (CRC 0: only decompression checked them)",
                self.chunks_without_crc
            )?;
        }
        match self.summary_messages {
            Some(total) => writeln!(
                f,
                "Messages readable: {} of the summary's {total}",
                self.messages_readable
            )?,
            None => writeln!(
                f,
                "Messages readable: {} (no usable summary to compare with)",
                self.messages_readable
            )?,
        }
        for (index, topic) in self.topics.iter().enumerate() {
            let label = if index == 0 {
                "Readable by topic: "
            } else {
                "                   "
            };
            match topic.in_summary {
                Some(total) => {
                    writeln!(f, "{label}{}: {} of {total}", topic.topic, topic.readable)?
                }
                None => writeln!(f, "{label}{}: {}", topic.topic, topic.readable)?,
            }
        }
        if self.damaged.is_empty() {
            writeln!(f, "Damaged:           none")?;
        }
        for (index, part) in self.damaged.iter().enumerate() {
            let label = if index == 0 {
                "Damaged:           "
            } else {
                "                   "
            };
            let messages = match part.messages {
                Some(count) => format!("{count} messages"),
                None => "message count unknown".to_owned(),
            };
            writeln!(f, "{label}{} [{messages}]", part.reason)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{BagWriter, WriterOptions};

    /// A bag held in memory with `steps` messages on one topic, in small chunks.
    fn sample(steps: u64) -> Vec<u8> {
        let dir = std::env::temp_dir().join(format!("softmanip-verify-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let options = WriterOptions {
            chunk_size: 256,
            ..WriterOptions::default()
        };
        let mut writer = BagWriter::create(dir.join("run"), options).unwrap();
        let qos = crate::OfferedQos::RCLCPP_DEFAULT;
        let topic = writer
            .add_topic("/counter", "std_msgs/msg/UInt64", "uint64 data", &qos)
            .unwrap();
        for step in 0..steps {
            let mut cdr = vec![0, 1, 0, 0];
            cdr.extend_from_slice(&step.to_le_bytes());
            writer.write(topic, step * 1000, step * 1000, &cdr).unwrap();
        }
        let info = writer.finish().unwrap();
        let bytes = std::fs::read(info.mcap_path).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        bytes
    }

    #[test]
    fn an_intact_bag_verifies_and_a_flipped_chunk_is_named() {
        let bytes = sample(40);
        let bag = Bag::from_bytes("sample.mcap", bytes.clone()).unwrap();
        let report = bag.verify();
        assert_eq!(report.problem(), None, "{report}");
        assert_eq!(report.messages_readable, 40);
        assert_eq!(report.summary_messages, Some(40));
        assert_eq!(report.chunks_readable, report.summary_chunks.unwrap());
        assert_eq!(report.chunks_without_crc, 0);
        assert_eq!(
            report.topics,
            [TopicCheck {
                topic: "/counter".into(),
                readable: 40,
                in_summary: Some(40),
            }]
        );

        // The last byte of the second chunk's data: the summary still says 40.
        let mut offset = mcap::MAGIC.len();
        let mut chunks = Vec::new();
        while bytes[offset] != crate::records::OP_DATA_END {
            let len = u64::from_le_bytes(bytes[offset + 1..offset + 9].try_into().unwrap());
            let end = offset + 9 + len as usize;
            if bytes[offset] == crate::records::OP_CHUNK {
                chunks.push(offset..end);
            }
            offset = end;
        }
        let mut damaged = bytes.clone();
        damaged[chunks[1].end - 1] ^= 0x01;
        let bag = Bag::from_bytes("sample.mcap", damaged).unwrap();
        assert!(bag.info().unwrap().complete);
        let report = bag.verify();
        assert_eq!(report.damaged.len(), 1, "{report}");
        assert_eq!(
            report.damaged[0].bytes,
            chunks[1].start as u64..chunks[1].end as u64
        );
        let lost = report.damaged[0].messages.unwrap();
        assert!(lost > 0);
        assert_eq!(report.messages_readable, 40 - lost);
        assert_eq!(report.topics[0].readable, 40 - lost);
        let problem = report.problem().unwrap();
        assert!(
            problem.starts_with(&format!(
                "sample.mcap fails verification: 1 damaged part of its data ({lost} of the \
                 summary's 40 messages cannot be read)"
            )),
            "{problem}"
        );
        assert!(report
            .to_string()
            .contains("Damaged:           chunk 2 (bytes"));

        // A chunk whose opcode became a footer's or a data end's: reading, verifying and
        // recovering stopped there as at the end of the data, with every later chunk unread.
        for opcode in [crate::records::OP_FOOTER, crate::records::OP_DATA_END] {
            let mut damaged = bytes.clone();
            damaged[chunks[1].start] = opcode;
            let bag = Bag::from_bytes("sample.mcap", damaged).unwrap();
            let report = bag.verify();
            assert_eq!(report.damaged.len(), 1, "{report}");
            let lost = report.damaged[0].messages.unwrap();
            assert_eq!(report.messages_readable, 40 - lost, "{report}");
            assert!(
                report.damaged[0].reason.contains(&format!(
                    "the record at byte {} has opcode {opcode:#04x}",
                    chunks[1].start
                )),
                "{report}"
            );
            let read = bag.messages().collect::<Vec<_>>();
            assert!(
                read.last().unwrap().is_err(),
                "reading must stop with an error"
            );
        }
    }
}
