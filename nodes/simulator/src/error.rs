use std::fmt;

/// Everything the simulator can reject. Each variant names what was wrong, so a CLI can print it on
/// one line and a node can log it and keep running.
#[derive(Debug, Clone, PartialEq)]
pub enum SimError {
    /// A body matrix or body file that cannot become a robot.
    InvalidBody(String),
    /// A world description that cannot be built.
    InvalidWorld(String),
    /// An action vector of the wrong length or with a non-finite entry.
    InvalidAction(String),
    /// A task name that is not one of the five.
    UnknownTask(String),
    /// A body name that is neither a shipped body nor a readable file.
    UnknownBody(String),
    /// A file could not be read.
    Io(String),
}

impl fmt::Display for SimError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SimError::InvalidBody(m) => write!(f, "invalid body: {m}"),
            SimError::InvalidWorld(m) => write!(f, "invalid world: {m}"),
            SimError::InvalidAction(m) => write!(f, "invalid action: {m}"),
            SimError::UnknownTask(m) => write!(
                f,
                "unknown task {m:?} (expected one of Pusher-v0, Carrier-v0, Lifter-v0, Catcher-v0, Thrower-v0)"
            ),
            SimError::UnknownBody(m) => write!(f, "unknown body {m}"),
            SimError::Io(m) => write!(f, "{m}"),
        }
    }
}

impl std::error::Error for SimError {}
