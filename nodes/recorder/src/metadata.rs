//! rosbag2's `metadata.yaml` (version 9, as Jazzy writes it), so that rosbag2 and rosbags open
//! the bag directory and not only the `.mcap` file.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::{BagError, BagInfo};

pub const METADATA_FILE: &str = "metadata.yaml";

/// Double-quoted YAML scalar.
fn quoted(text: &str) -> String {
    let mut out = String::with_capacity(text.len() + 2);
    out.push('"');
    for c in text.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            c if c.is_control() => {
                let _ = write!(out, "\\u{:04x}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// Renders the metadata of a one-file bag.
///
/// The QoS list goes in as nested YAML (version 9 form) and must parse to the same profiles as
/// the channel's `offered_qos_profiles` string: rosbags pairs metadata topics with MCAP channels
/// by comparing them, and yields no messages for a topic where they differ.
pub fn render_metadata(info: &BagInfo) -> String {
    let file_name = info
        .mcap_path
        .file_name()
        .map(|name| name.to_string_lossy().into_owned())
        .unwrap_or_default();
    let duration = info.duration_ns();
    let mut yaml = String::new();
    let y = &mut yaml;
    let _ = writeln!(y, "rosbag2_bagfile_information:");
    let _ = writeln!(y, "  version: 9");
    let _ = writeln!(y, "  storage_identifier: mcap");
    let _ = writeln!(y, "  duration:\n    nanoseconds: {duration}");
    let _ = writeln!(
        y,
        "  starting_time:\n    nanoseconds_since_epoch: {}",
        info.start_time_ns
    );
    let _ = writeln!(y, "  message_count: {}", info.message_count);
    if info.topics.is_empty() {
        let _ = writeln!(y, "  topics_with_message_count: []");
    } else {
        let _ = writeln!(y, "  topics_with_message_count:");
    }
    for topic in &info.topics {
        let _ = writeln!(y, "    - topic_metadata:");
        let _ = writeln!(y, "        name: {}", quoted(&topic.topic));
        let _ = writeln!(y, "        type: {}", quoted(&topic.type_name));
        let _ = writeln!(
            y,
            "        serialization_format: {}",
            quoted(&topic.serialization_format)
        );
        if topic.offered_qos_yaml.trim().is_empty() {
            let _ = writeln!(y, "        offered_qos_profiles: []");
        } else {
            let _ = writeln!(y, "        offered_qos_profiles:");
            for line in topic.offered_qos_yaml.lines() {
                let _ = writeln!(y, "          {line}");
            }
        }
        let _ = writeln!(y, "        type_description_hash: \"\"");
        let _ = writeln!(y, "      message_count: {}", topic.message_count);
    }
    // Chunk compression lives inside the MCAP file; these two fields are rosbag2's own
    // file/message compression, which is not used.
    let _ = writeln!(y, "  compression_format: \"\"");
    let _ = writeln!(y, "  compression_mode: \"\"");
    let _ = writeln!(y, "  relative_file_paths:\n    - {}", quoted(&file_name));
    let _ = writeln!(y, "  files:");
    let _ = writeln!(y, "    - path: {}", quoted(&file_name));
    let _ = writeln!(
        y,
        "      starting_time:\n        nanoseconds_since_epoch: {}",
        info.start_time_ns
    );
    let _ = writeln!(y, "      duration:\n        nanoseconds: {duration}");
    let _ = writeln!(y, "      message_count: {}", info.message_count);
    let _ = writeln!(y, "  custom_data: ~");
    let _ = writeln!(y, "  ros_distro: jazzy");
    yaml
}

/// Writes `metadata.yaml` into `bag_dir`, atomically so a reader never sees half a file.
pub fn write_metadata(bag_dir: &Path, info: &BagInfo) -> Result<PathBuf, BagError> {
    let path = bag_dir.join(METADATA_FILE);
    let partial = bag_dir.join(format!("{METADATA_FILE}.partial"));
    std::fs::write(&partial, render_metadata(info)).map_err(BagError::io(&partial))?;
    std::fs::rename(&partial, &path).map_err(BagError::io(&path))?;
    Ok(path)
}
