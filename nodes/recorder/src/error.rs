use std::path::PathBuf;

use softmanip_msgs::MsgError;

/// What went wrong with a bag. Every variant names the file and what was wrong with it.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    // The cause is part of the message and deliberately not exposed as `source()`: callers that
    // print the whole chain (anyhow's `{:#}`) would otherwise repeat it.
    #[error("{}: {cause}", path.display())]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("no bag at {}", .0.display())]
    NotFound(PathBuf),
    #[error("bag directory {} holds no .mcap file", .0.display())]
    NoMcapFile(PathBuf),
    #[error("bag directory {} holds several .mcap files ({files}); split bags are not supported", dir.display())]
    SeveralMcapFiles { dir: PathBuf, files: String },
    #[error("{} already exists and is not empty; choose another bag name", .0.display())]
    AlreadyExists(PathBuf),
    #[error("{} is not an MCAP file: {detail}", path.display())]
    NotMcap { path: PathBuf, detail: String },
    /// The file ends early: cut inside a record, or after whole records without a footer.
    /// Damage in such a file is [`BagError::Corrupt`].
    #[error(
        "{} is incomplete: {detail}; its writer did not finish it (perhaps it was killed); the \
         {messages} messages before that point are readable, and `softmanip bag recover {}` \
         rewrites it as a complete bag",
        path.display(), path.display()
    )]
    Incomplete {
        path: PathBuf,
        messages: u64,
        detail: String,
    },
    /// Damage: a record whose framing, checksum or contents do not check out.
    #[error(
        "{} is corrupt after {messages} readable messages: {detail}; `softmanip bag recover {}` \
         keeps every chunk that checks out",
        path.display(), path.display()
    )]
    Corrupt {
        path: PathBuf,
        messages: u64,
        detail: String,
    },
    #[error("topic {topic} is already recorded with type {existing}, not {requested}")]
    TopicTypeConflict {
        topic: String,
        existing: String,
        requested: String,
    },
    #[error("invalid topic name {0:?}: ROS 2 topic names are non-empty and start with '/'")]
    InvalidTopicName(String),
    #[error("no topic with id {0} in this bag writer")]
    UnknownTopic(usize),
    #[error("message on topic {topic} has type {actual}, not {expected}")]
    WrongType {
        topic: String,
        actual: String,
        expected: String,
    },
    #[error("writing {}: {detail}", path.display())]
    Write { path: PathBuf, detail: String },
    #[error("{}: {detail}", path.display())]
    Metadata { path: PathBuf, detail: String },
    #[error(transparent)]
    Message(#[from] MsgError),
}

impl BagError {
    pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> BagError {
        let path = path.into();
        move |cause| BagError::Io { path, cause }
    }

    pub(crate) fn write(path: impl Into<PathBuf>) -> impl FnOnce(mcap::McapError) -> BagError {
        let path = path.into();
        move |err| BagError::Write {
            path,
            detail: err.to_string(),
        }
    }
}
