//! Writing a bag: `bags/NAME/NAME_0.mcap` (profile `ros2`, `ros2msg` schemas, `cdr` messages,
//! compressed chunks) and `bags/NAME/metadata.yaml`.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use softmanip_msgs::RosMessage;

use crate::info::chunk_compressions;
use crate::metadata::write_metadata;
use crate::{BagError, BagInfo, OfferedQos, TopicInfo};

/// Chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChunkCompression {
    Zstd,
    Lz4,
    None,
}

impl ChunkCompression {
    fn to_mcap(self) -> Option<mcap::Compression> {
        match self {
            ChunkCompression::Zstd => Some(mcap::Compression::Zstd),
            ChunkCompression::Lz4 => Some(mcap::Compression::Lz4),
            ChunkCompression::None => None,
        }
    }
}

/// How a bag is written.
#[derive(Debug, Clone)]
pub struct WriterOptions {
    pub compression: ChunkCompression,
    /// Uncompressed bytes per chunk. A killed recorder loses at most the chunk in progress, so
    /// this trades compression ratio against what a crash can lose.
    pub chunk_size: u64,
    /// zstd level; 0 is zstd's default (3).
    pub compression_level: u32,
    /// zstd worker threads; 0 compresses on the writing thread.
    pub compression_threads: u32,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            compression: ChunkCompression::Zstd,
            chunk_size: 1024 * 1024,
            compression_level: 0,
            compression_threads: 0,
        }
    }
}

pub(crate) const PROFILE: &str = "ros2";
pub(crate) const SCHEMA_ENCODING: &str = "ros2msg";
pub(crate) const MESSAGE_ENCODING: &str = "cdr";
pub(crate) const QOS_METADATA_KEY: &str = "offered_qos_profiles";
const LIBRARY: &str = concat!("softmanip-recorder ", env!("CARGO_PKG_VERSION"));

/// A topic's handle in a [`BagWriter`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct TopicId(usize);

#[derive(Debug)]
struct TopicEntry {
    info: TopicInfo,
    channel_id: u16,
    next_sequence: u32,
}

/// Opens the MCAP writer the way every bag in this project is written.
pub(crate) fn open_mcap(
    path: &Path,
    options: &WriterOptions,
) -> Result<mcap::Writer<BufWriter<File>>, BagError> {
    let file = File::create(path).map_err(BagError::io(path))?;
    mcap::WriteOptions::new()
        .profile(PROFILE)
        .library(LIBRARY)
        .compression(options.compression.to_mcap())
        .chunk_size(Some(options.chunk_size))
        .compression_level(options.compression_level)
        .compression_threads(options.compression_threads)
        // Without seeking, a chunk is built in memory and written whole once complete, so a
        // killed writer never leaves a chunk with placeholder lengths: the file stays readable up
        // to its last complete chunk.
        .disable_seeking(true)
        .create(BufWriter::with_capacity(1 << 16, file))
        .map_err(BagError::write(path))
}

/// Writes one bag. Call [`BagWriter::finish`]; dropping an unfinished writer finishes it too,
/// best effort, so that an error path still leaves a complete bag.
pub struct BagWriter {
    bag_dir: PathBuf,
    mcap_path: PathBuf,
    options: WriterOptions,
    mcap: Option<mcap::Writer<BufWriter<File>>>,
    topics: Vec<TopicEntry>,
    message_count: u64,
    payload_bytes: u64,
    time_bounds: Option<(u64, u64)>,
    scratch: Vec<u8>,
}

/// `bags/NAME` → `bags/NAME/NAME_0.mcap`, rosbag2's file naming.
pub fn mcap_path_for(bag_dir: &Path) -> Result<PathBuf, BagError> {
    let name = bag_dir
        .file_name()
        .and_then(|name| name.to_str())
        .filter(|name| !name.is_empty())
        .ok_or_else(|| BagError::NotFound(bag_dir.to_path_buf()))?;
    Ok(bag_dir.join(format!("{name}_0.mcap")))
}

impl BagWriter {
    /// Creates the bag directory (which must not exist or be empty) and its MCAP file.
    pub fn create(bag_dir: impl AsRef<Path>, options: WriterOptions) -> Result<Self, BagError> {
        let bag_dir = bag_dir.as_ref().to_path_buf();
        if bag_dir.exists() {
            let mut entries = std::fs::read_dir(&bag_dir).map_err(BagError::io(&bag_dir))?;
            if entries.next().is_some() {
                return Err(BagError::AlreadyExists(bag_dir));
            }
        }
        std::fs::create_dir_all(&bag_dir).map_err(BagError::io(&bag_dir))?;
        let mcap_path = mcap_path_for(&bag_dir)?;
        let mcap = open_mcap(&mcap_path, &options)?;
        Ok(Self {
            bag_dir,
            mcap_path,
            options,
            mcap: Some(mcap),
            topics: Vec::new(),
            message_count: 0,
            payload_bytes: 0,
            time_bounds: None,
            scratch: Vec::with_capacity(4096),
        })
    }

    pub fn bag_dir(&self) -> &Path {
        &self.bag_dir
    }

    pub fn mcap_path(&self) -> &Path {
        &self.mcap_path
    }

    pub fn options(&self) -> &WriterOptions {
        &self.options
    }

    fn mcap(&mut self) -> &mut mcap::Writer<BufWriter<File>> {
        self.mcap
            .as_mut()
            .expect("the MCAP writer is only taken by finish, which consumes self")
    }

    /// Declares a topic. Declaring the same topic and type again returns the same id.
    pub fn add_topic(
        &mut self,
        topic: &str,
        type_name: &str,
        schema_text: &str,
        qos: &OfferedQos,
    ) -> Result<TopicId, BagError> {
        self.add_topic_with_qos_yaml(topic, type_name, schema_text, &qos.to_yaml())
    }

    /// Declares a topic whose message type is one of ours.
    pub fn add_topic_for<M: RosMessage>(
        &mut self,
        topic: &str,
        qos: &OfferedQos,
    ) -> Result<TopicId, BagError> {
        self.add_topic(topic, &M::type_name(), &M::schema_text(), qos)
    }

    /// Declares a topic with a QoS list already in rosbag2's YAML form (copying another bag).
    pub fn add_topic_with_qos_yaml(
        &mut self,
        topic: &str,
        type_name: &str,
        schema_text: &str,
        offered_qos_yaml: &str,
    ) -> Result<TopicId, BagError> {
        if !topic.starts_with('/') || topic.len() < 2 {
            return Err(BagError::InvalidTopicName(topic.to_owned()));
        }
        if let Some(index) = self.topics.iter().position(|t| t.info.topic == topic) {
            let existing = &self.topics[index].info.type_name;
            if existing != type_name {
                return Err(BagError::TopicTypeConflict {
                    topic: topic.to_owned(),
                    existing: existing.clone(),
                    requested: type_name.to_owned(),
                });
            }
            return Ok(TopicId(index));
        }
        let path = self.mcap_path.clone();
        let mcap = self.mcap();
        let schema_id = mcap
            .add_schema(type_name, SCHEMA_ENCODING, schema_text.as_bytes())
            .map_err(BagError::write(&path))?;
        let mut metadata = BTreeMap::new();
        metadata.insert(QOS_METADATA_KEY.to_owned(), offered_qos_yaml.to_owned());
        let channel_id = mcap
            .add_channel(schema_id, topic, MESSAGE_ENCODING, &metadata)
            .map_err(BagError::write(&path))?;
        self.topics.push(TopicEntry {
            info: TopicInfo {
                topic: topic.to_owned(),
                type_name: type_name.to_owned(),
                serialization_format: MESSAGE_ENCODING.to_owned(),
                offered_qos_yaml: offered_qos_yaml.to_owned(),
                message_count: 0,
            },
            channel_id,
            next_sequence: 0,
        });
        Ok(TopicId(self.topics.len() - 1))
    }

    /// Writes one serialised message (CDR payload with its encapsulation header).
    /// `log_time_ns` is when the recorder received it, `publish_time_ns` when it was sent;
    /// rosbag2 orders and plays by log time.
    pub fn write(
        &mut self,
        topic: TopicId,
        log_time_ns: u64,
        publish_time_ns: u64,
        payload: &[u8],
    ) -> Result<(), BagError> {
        let entry = self
            .topics
            .get_mut(topic.0)
            .ok_or(BagError::UnknownTopic(topic.0))?;
        let header = mcap::records::MessageHeader {
            channel_id: entry.channel_id,
            sequence: entry.next_sequence,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        entry.next_sequence = entry.next_sequence.wrapping_add(1);
        entry.info.message_count += 1;
        self.message_count += 1;
        self.payload_bytes += payload.len() as u64;
        self.time_bounds = Some(match self.time_bounds {
            None => (log_time_ns, log_time_ns),
            Some((start, end)) => (start.min(log_time_ns), end.max(log_time_ns)),
        });
        let path = self.mcap_path.clone();
        self.mcap()
            .write_to_known_channel(&header, payload)
            .map_err(BagError::write(path))
    }

    /// Serialises and writes one of our messages, after checking the topic's type.
    pub fn write_message<M: RosMessage>(
        &mut self,
        topic: TopicId,
        log_time_ns: u64,
        publish_time_ns: u64,
        message: &M,
    ) -> Result<(), BagError> {
        let entry = self
            .topics
            .get(topic.0)
            .ok_or(BagError::UnknownTopic(topic.0))?;
        let expected = M::type_name();
        if entry.info.type_name != expected {
            return Err(BagError::WrongType {
                topic: entry.info.topic.clone(),
                actual: expected,
                expected: entry.info.type_name.clone(),
            });
        }
        let mut payload = std::mem::take(&mut self.scratch);
        payload.clear();
        let encoded = message.write_cdr(&mut payload);
        let written = encoded
            .map_err(BagError::from)
            .and_then(|()| self.write(topic, log_time_ns, publish_time_ns, &payload));
        self.scratch = payload;
        written
    }

    /// Finishes the chunk in progress and hands it to the OS, so that it survives a crash of
    /// this process. A recorder calls this now and then when messages arrive slowly.
    pub fn flush(&mut self) -> Result<(), BagError> {
        let path = self.mcap_path.clone();
        self.mcap().flush().map_err(BagError::write(path))
    }

    /// Messages written so far.
    pub fn message_count(&self) -> u64 {
        self.message_count
    }

    /// Payload bytes written so far (before compression).
    pub fn payload_bytes(&self) -> u64 {
        self.payload_bytes
    }

    /// Writes the summary and footer, syncs the file, and writes `metadata.yaml`.
    pub fn finish(mut self) -> Result<BagInfo, BagError> {
        self.finish_in_place()
    }

    fn finish_in_place(&mut self) -> Result<BagInfo, BagError> {
        let Some(mut mcap) = self.mcap.take() else {
            return Err(BagError::Write {
                path: self.mcap_path.clone(),
                detail: "bag already finished".to_owned(),
            });
        };
        let summary = mcap.finish().map_err(BagError::write(&self.mcap_path))?;
        let file = mcap.into_inner().into_inner().map_err(|err| BagError::Io {
            path: self.mcap_path.clone(),
            cause: err.into_error(),
        })?;
        file.sync_all().map_err(BagError::io(&self.mcap_path))?;
        let file_size = file
            .metadata()
            .map_err(BagError::io(&self.mcap_path))?
            .len();
        let compression = chunk_compressions(&summary);
        let (start_time_ns, end_time_ns) = self.time_bounds.unwrap_or((0, 0));
        let mut topics: Vec<TopicInfo> = self.topics.iter().map(|t| t.info.clone()).collect();
        topics.sort_by(|a, b| a.topic.cmp(&b.topic));
        let info = BagInfo {
            mcap_path: self.mcap_path.clone(),
            file_size,
            complete: true,
            problem: None,
            message_count: self.message_count,
            chunk_count: summary.chunk_indexes.len() as u64,
            compression,
            start_time_ns,
            end_time_ns,
            topics,
        };
        write_metadata(&self.bag_dir, &info)?;
        Ok(info)
    }
}

impl Drop for BagWriter {
    fn drop(&mut self) {
        if self.mcap.is_some() {
            if let Err(err) = self.finish_in_place() {
                eprintln!("softmanip-recorder: could not finish the bag on drop: {err}");
            }
        }
    }
}
