//! MCAP bags: writing, reading, `info`, recovery after SIGKILL, and third-party readers.

mod peers;
mod recording;
mod support;
