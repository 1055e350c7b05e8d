//! `softmanip bag recover`: rewrite a bag whose writer died into a complete one.

use std::collections::HashMap;
use std::fmt;
use std::path::{Path, PathBuf};

use crate::metadata::write_metadata;
use crate::reader::{Bag, ScanItem};
use crate::writer::{open_mcap, WriterOptions};
use crate::BagError;

/// What `recover` did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecoveryReport {
    pub mcap_path: PathBuf,
    pub metadata_path: PathBuf,
    /// The file was already complete and undamaged; only `metadata.yaml` was (re)written.
    pub was_complete: bool,
    pub messages_recovered: u64,
    pub chunks_recovered: u64,
    pub bytes_before: u64,
    pub bytes_after: u64,
    /// What could not be read and was left out, if anything.
    pub dropped: Option<String>,
}

impl fmt::Display for RecoveryReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.was_complete {
            return write!(
                f,
                "{} was already complete ({} messages); wrote {}",
                self.mcap_path.display(),
                self.messages_recovered,
                self.metadata_path.display()
            );
        }
        write!(
            f,
            "recovered {} messages in {} chunks into {} ({} → {} bytes) and wrote {}",
            self.messages_recovered,
            self.chunks_recovered,
            self.mcap_path.display(),
            self.bytes_before,
            self.bytes_after,
            self.metadata_path.display()
        )?;
        if let Some(dropped) = &self.dropped {
            write!(f, "; left out the unreadable rest: {dropped}")?;
        }
        Ok(())
    }
}

/// Rewrites an incomplete or damaged bag (directory or `.mcap` file) into a complete file with a
/// summary, keeping every message of its readable chunks, and writes its `metadata.yaml`.
/// The original is replaced atomically once the new file is complete.
pub fn recover(
    path: impl AsRef<Path>,
    options: &WriterOptions,
) -> Result<RecoveryReport, BagError> {
    let bag = Bag::open_with(path.as_ref(), false)?;
    let mcap_path = bag.mcap_path().to_path_buf();
    let bag_dir = bag
        .bag_dir()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."));
    let bytes_before = std::fs::metadata(&mcap_path)
        .map_err(BagError::io(&mcap_path))?
        .len();

    if bag.is_complete() {
        // Complete on paper: check every chunk before declaring it fine.
        let mut problem = None;
        let mut messages = 0;
        for message in bag.messages() {
            match message {
                Ok(_) => messages += 1,
                Err(err) => {
                    problem = Some(err);
                    break;
                }
            }
        }
        if problem.is_none() {
            if let Ok(info) = bag.info() {
                let metadata_path = write_metadata(&bag_dir, &info)?;
                return Ok(RecoveryReport {
                    mcap_path,
                    metadata_path,
                    was_complete: true,
                    messages_recovered: messages,
                    chunks_recovered: info.chunk_count,
                    bytes_before,
                    bytes_after: bytes_before,
                    dropped: None,
                });
            }
        }
    }

    let partial_path = mcap_path.with_extension("mcap.recovering");
    let mut writer = open_mcap(&partial_path, options)?;
    let mut channel_ids: HashMap<u16, u16> = HashMap::new();
    let mut messages_recovered = 0;
    let mut dropped = None;
    let mut scan = bag.scan();
    while let Some(item) = scan.next() {
        match item {
            Ok(ScanItem::Channel(old_id)) => {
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
            Ok(ScanItem::Message {
                channel_id,
                message,
            }) => {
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
            Err(BagError::Incomplete { detail, .. } | BagError::Corrupt { detail, .. }) => {
                dropped = Some(detail);
                break;
            }
            Err(other) => return Err(other),
        }
    }
    let chunks_recovered = scan.chunks_seen;
    drop(scan);
    drop(bag);
    writer.finish().map_err(BagError::write(&partial_path))?;
    let file = writer
        .into_inner()
        .into_inner()
        .map_err(|err| BagError::Io {
            path: partial_path.clone(),
            source: err.into_error(),
        })?;
    file.sync_all().map_err(BagError::io(&partial_path))?;
    drop(file);
    std::fs::rename(&partial_path, &mcap_path).map_err(BagError::io(&mcap_path))?;

    let info = Bag::open(&mcap_path)?.info()?;
    let metadata_path = write_metadata(&bag_dir, &info)?;
    Ok(RecoveryReport {
        mcap_path,
        metadata_path,
        was_complete: false,
        messages_recovered,
        chunks_recovered,
        bytes_before,
        bytes_after: info.file_size,
        dropped,
    })
}
