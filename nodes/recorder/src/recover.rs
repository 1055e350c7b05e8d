//! `softmanip bag recover`: rewrite a bag whose writer died, or whose file was damaged, into a
//! complete one, without ever losing what the original holds.
//!
//! - Every chunk that checks out is kept; a chunk that fails its CRC (or is damaged inside) is
//!   left out and reported with its byte range and, from the message indexes after it, its message
//!   count; when the framing itself is broken the scan searches for the next chunk that checks out.
//! - The original file is never modified or deleted: it stays beside the repaired file as
//!   `NAME_0.mcap.orig` (`.orig.1`, ... if that exists), so a recovery can always be redone.
//! - `metadata.yaml` is written only into a bag directory, never beside a loose `.mcap` file
//!   (rosbag2 plays a lone `.mcap` without one).
//! - A failed recovery leaves the bag as it was: the partial output is removed.

use std::collections::HashMap;
use std::fmt;
use std::path::{Path, PathBuf};

use crate::metadata::write_metadata;
use crate::reader::{Bag, DroppedData, ScanItem};
use crate::writer::{open_mcap, WriterOptions};
use crate::BagError;

/// What `recover` did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecoveryReport {
    pub mcap_path: PathBuf,
    /// `None` for a loose `.mcap` file (no bag directory).
    pub metadata_path: Option<PathBuf>,
    /// The file was already complete and undamaged; it was left alone and only `metadata.yaml`
    /// was (re)written.
    pub was_complete: bool,
    /// Where the original file now is, untouched (absent when it was complete).
    pub backup_path: Option<PathBuf>,
    pub messages_recovered: u64,
    pub chunks_recovered: u64,
    pub bytes_before: u64,
    pub bytes_after: u64,
    /// What could not be read and was left out, in file order.
    pub dropped: Vec<DroppedData>,
    /// Why the summary section was not trusted, if it was not.
    pub summary_problem: Option<String>,
}

impl fmt::Display for RecoveryReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let metadata = match &self.metadata_path {
            Some(path) => format!("wrote {}", path.display()),
            None => "no metadata.yaml (a loose .mcap file, not a bag directory)".to_owned(),
        };
        if self.was_complete {
            return write!(
                f,
                "{} was already complete ({} messages); {metadata}",
                self.mcap_path.display(),
                self.messages_recovered,
            );
        }
        write!(
            f,
            "recovered {} messages in {} chunks into {} ({} → {} bytes); {metadata}",
            self.messages_recovered,
            self.chunks_recovered,
            self.mcap_path.display(),
            self.bytes_before,
            self.bytes_after,
        )?;
        if let Some(backup) = &self.backup_path {
            write!(
                f,
                "\n  the original is kept unchanged as {}",
                backup.display()
            )?;
        }
        if let Some(problem) = &self.summary_problem {
            write!(f, "\n  ignored the summary: {problem}")?;
        }
        for dropped in &self.dropped {
            write!(f, "\n  left out {dropped}")?;
        }
        Ok(())
    }
}

/// The partial output: removed unless the recovery completes.
struct PartialFile {
    path: PathBuf,
    keep: bool,
}

impl Drop for PartialFile {
    fn drop(&mut self) {
        if !self.keep {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

/// `NAME_0.mcap.orig`, or the first of `.orig.1`, `.orig.2`, ... that does not exist yet.
fn free_backup_path(mcap_path: &Path) -> PathBuf {
    let base = format!("{}.orig", mcap_path.display());
    std::iter::once(PathBuf::from(&base))
        .chain((1..).map(|n| PathBuf::from(format!("{base}.{n}"))))
        .find(|candidate| std::fs::symlink_metadata(candidate).is_err())
        .expect("an unbounded sequence of names has a free one")
}

/// Rewrites an incomplete or damaged bag (directory or `.mcap` file) into a complete file with a
/// summary, keeping every message of every chunk that checks out, and writes its `metadata.yaml`
/// (in a bag directory only). The original stays beside it as a backup; see the module docs.
// The recovery in the order it happens (check, copy what checks out chunk by chunk, summary,
// metadata, swap), in one piece so a reader can follow what is kept and why (~140 lines).
pub fn recover(
    path: impl AsRef<Path>,
    options: &WriterOptions,
) -> Result<RecoveryReport, BagError> {
    let bag = Bag::open_for_recovery(path.as_ref())?;
    let mcap_path = bag.mcap_path().to_path_buf();
    let bag_dir = bag.bag_dir().map(Path::to_path_buf);
    let bytes_before = bag.file_size();
    let summary_problem = bag.summary_problem().map(str::to_owned);

    if bag.is_complete() && summary_problem.is_none() && !bag.start_magic_damaged() {
        // Complete on paper: check every chunk before declaring it fine.
        let mut messages = 0;
        let mut intact = true;
        for message in bag.messages() {
            match message {
                Ok(_) => messages += 1,
                Err(_) => {
                    intact = false;
                    break;
                }
            }
        }
        if intact {
            let info = bag.info()?;
            let metadata_path = match &bag_dir {
                Some(dir) => Some(write_metadata(dir, &info)?),
                None => None,
            };
            return Ok(RecoveryReport {
                mcap_path,
                metadata_path,
                was_complete: true,
                backup_path: None,
                messages_recovered: messages,
                chunks_recovered: info.chunk_count,
                bytes_before,
                bytes_after: bytes_before,
                dropped: Vec::new(),
                summary_problem: None,
            });
        }
    }

    let mut partial = PartialFile {
        path: mcap_path.with_extension("mcap.recovering"),
        keep: false,
    };
    let partial_path = partial.path.clone();
    let mut writer = open_mcap(&partial_path, options)?;
    let mut channel_ids: HashMap<u16, u16> = HashMap::new();
    let mut messages_recovered = 0;
    let mut dropped = Vec::new();
    if bag.start_magic_damaged() {
        dropped.push(DroppedData {
            bytes: 0..mcap::MAGIC.len() as u64,
            messages: Some(0),
            reason: "the MCAP magic at the start is damaged; the records after it were read"
                .to_owned(),
        });
    }
    let mut scan = bag.scan(true);
    while let Some(item) = scan.next() {
        match item? {
            ScanItem::Channel(old_id) => {
                let channel = &scan.channels[&old_id];
                let schema_id = match &channel.schema {
                    Some(schema) => writer
                        .add_schema(&schema.name, &schema.encoding, &schema.data)
                        .map_err(BagError::write(&partial_path))?,
                    None => 0,
                };
                let new_id = writer
                    .add_channel(
                        schema_id,
                        &channel.topic,
                        &channel.message_encoding,
                        &channel.metadata,
                    )
                    .map_err(BagError::write(&partial_path))?;
                channel_ids.insert(old_id, new_id);
            }
            ScanItem::Message {
                channel_id,
                message,
            } => {
                let header = mcap::records::MessageHeader {
                    channel_id: channel_ids[&channel_id],
                    sequence: message.sequence,
                    log_time: message.log_time_ns,
                    publish_time: message.publish_time_ns,
                };
                writer
                    .write_to_known_channel(&header, &message.data)
                    .map_err(BagError::write(&partial_path))?;
                messages_recovered += 1;
            }
            ScanItem::Dropped(what) => dropped.push(what),
        }
    }
    let chunks_recovered = scan.chunks_read;
    drop(scan);
    drop(bag);
    writer.finish().map_err(BagError::write(&partial_path))?;
    let file = writer
        .into_inner()
        .into_inner()
        .map_err(|err| BagError::Io {
            path: partial_path.clone(),
            cause: err.into_error(),
        })?;
    file.sync_all().map_err(BagError::io(&partial_path))?;
    drop(file);

    // Keep the original under a new name first (a hard link, so the data is never without a
    // name), then move the repaired file into its place.
    let backup_path = free_backup_path(&mcap_path);
    if std::fs::hard_link(&mcap_path, &backup_path).is_err() {
        std::fs::rename(&mcap_path, &backup_path).map_err(BagError::io(&backup_path))?;
    }
    std::fs::rename(&partial_path, &mcap_path).map_err(BagError::io(&mcap_path))?;
    partial.keep = true;

    let info = Bag::open(&mcap_path)?.info()?;
    let metadata_path = match &bag_dir {
        Some(dir) => Some(write_metadata(dir, &info)?),
        None => None,
    };
    Ok(RecoveryReport {
        mcap_path,
        metadata_path,
        was_complete: false,
        backup_path: Some(backup_path),
        messages_recovered,
        chunks_recovered,
        bytes_before,
        bytes_after: info.file_size,
        dropped,
        summary_problem,
    })
}
