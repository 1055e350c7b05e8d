//! softmanip_msgs in Rust.
