//! What `softmanip bag info` shows, modelled on `ros2 bag info`.

use std::fmt;
use std::path::PathBuf;

/// One recorded topic.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicInfo {
    pub topic: String,
    /// ROS type name, `pkg/msg/Name`.
    pub type_name: String,
    /// The channel's message encoding; `cdr` for ROS 2.
    pub serialization_format: String,
    /// rosbag2's YAML list of offered QoS profiles, as stored in the channel metadata.
    pub offered_qos_yaml: String,
    pub message_count: u64,
}

/// A summary of one bag file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagInfo {
    pub mcap_path: PathBuf,
    pub file_size: u64,
    /// False when the file does not end as a finished one does (closing magic, footer), or when
    /// reading it stopped at damage (see `problem`).
    pub complete: bool,
    /// Why the bag is not fully readable, if it is not.
    pub problem: Option<String>,
    pub message_count: u64,
    pub chunk_count: u64,
    /// Chunk compression formats in use, e.g. `zstd`.
    pub compression: Vec<String>,
    /// Log times of the first and last message, in nanoseconds (0 for an empty bag).
    pub start_time_ns: u64,
    pub end_time_ns: u64,
    /// Sorted by topic name.
    pub topics: Vec<TopicInfo>,
}

impl BagInfo {
    pub fn duration_ns(&self) -> u64 {
        self.end_time_ns.saturating_sub(self.start_time_ns)
    }

    pub fn topic(&self, name: &str) -> Option<&TopicInfo> {
        self.topics.iter().find(|topic| topic.topic == name)
    }
}

fn human_size(bytes: u64) -> String {
    const UNITS: [&str; 4] = ["B", "KiB", "MiB", "GiB"];
    let mut value = bytes as f64;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < UNITS.len() {
        value /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{bytes} B")
    } else {
        format!("{value:.1} {}", UNITS[unit])
    }
}

fn seconds(ns: u64) -> String {
    format!("{}.{:09}", ns / 1_000_000_000, ns % 1_000_000_000)
}

impl fmt::Display for BagInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let file = self.mcap_path.file_name().map_or_else(
            || self.mcap_path.display().to_string(),
            |name| name.to_string_lossy().into_owned(),
        );
        writeln!(f, "Files:             {file}")?;
        writeln!(f, "Bag size:          {}", human_size(self.file_size))?;
        writeln!(f, "Storage id:        mcap")?;
        match &self.problem {
            None => writeln!(f, "Complete:          yes")?,
            Some(problem) => writeln!(f, "Complete:          no: {problem}")?,
        }
        writeln!(f, "Duration:          {}s", seconds(self.duration_ns()))?;
        writeln!(f, "Start:             {} (s)", seconds(self.start_time_ns))?;
        writeln!(f, "End:               {} (s)", seconds(self.end_time_ns))?;
        writeln!(f, "Messages:          {}", self.message_count)?;
        let compression = if self.compression.is_empty() {
            "none".to_owned()
        } else {
            self.compression.join(", ")
        };
        writeln!(f, "Chunks:            {} ({compression})", self.chunk_count)?;
        let width = self.topics.iter().map(|t| t.topic.len()).max().unwrap_or(0);
        let type_width = self
            .topics
            .iter()
            .map(|t| t.type_name.len())
            .max()
            .unwrap_or(0);
        for (index, topic) in self.topics.iter().enumerate() {
            let label = if index == 0 {
                "Topic information: "
            } else {
                "                   "
            };
            writeln!(
                f,
                "{label}Topic: {:width$} | Type: {:type_width$} | Count: {} | Serialization Format: {}",
                topic.topic, topic.type_name, topic.message_count, topic.serialization_format
            )?;
        }
        if self.topics.is_empty() {
            writeln!(f, "Topic information:")?;
        }
        Ok(())
    }
}

/// The distinct compressions of a file's chunks, sorted (empty names mean uncompressed chunks).
pub(crate) fn chunk_compressions(summary: &mcap::Summary) -> Vec<String> {
    let mut names: Vec<String> = summary
        .chunk_indexes
        .iter()
        .map(|chunk| chunk.compression.clone())
        .filter(|name| !name.is_empty())
        .collect();
    names.sort();
    names.dedup();
    names
}
