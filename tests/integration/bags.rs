//! MCAP bags: writing, reading, `info`, recovery after SIGKILL, and third-party readers.

mod example;
mod peers;
mod recording;
pub mod support;
