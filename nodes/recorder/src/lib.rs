//! Bags as rosbag2 writes them with its MCAP storage plugin, so that `ros2 bag`, rosbags,
//! Foxglove and the `mcap` tools read ours.
//!
//! A bag is a directory `bags/NAME/` holding `NAME_0.mcap` (profile `ros2`, one `ros2msg` schema
//! per type, `cdr` channels, zstd-compressed chunks, a summary) and `metadata.yaml`.
//! - [`BagWriter`] records; [`Bag`] reads (complete or not); [`Bag::info`] is `bag info`, which
//!   trusts the summary; [`Bag::verify`] is `bag info --verify`, which reads every chunk.
//! - [`recover`] finishes a bag whose recorder was killed, or repairs a damaged one, keeping the
//!   original beside it (see RELIABILITY.md for what reading and recovery promise).
//! - [`bench_recorder`] measures the write rate (`softmanip bench recorder`).
//! - [`Pacer`] replays at the recorded pace; [`TopicTally`] counts what a recorder missed.

mod bench;
mod error;
mod info;
mod metadata;
mod pacer;
mod qos;
mod reader;
mod records;
mod recover;
mod tally;
mod verify;
mod writer;

pub use bench::{bench_recorder, BenchOptions, BenchReport};
pub use error::BagError;
pub use info::{BagInfo, TopicInfo};
pub use metadata::{render_metadata, write_metadata, METADATA_FILE};
pub use pacer::Pacer;
pub use qos::{Durability, OfferedQos, Reliability};
pub use reader::{resolve_mcap, Bag, BagMessage, DroppedData, Messages};
pub use recover::{recover, RecoveryReport};
pub use tally::TopicTally;
pub use verify::{TopicCheck, VerifyReport};
pub use writer::{mcap_path_for, BagWriter, ChunkCompression, TopicId, WriterOptions};

/// `bag info` in one call.
pub fn bag_info(path: impl AsRef<std::path::Path>) -> Result<BagInfo, BagError> {
    Bag::open(path)?.info()
}
