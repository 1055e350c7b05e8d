//! What the node shells import: the node shell itself ([`RosNode`]: `--ros-args`, parameters and
//! their services, `/rosout`) from [`crate::node`], the publication pacing they use and the
//! duration and rate flags of the commands that publish.

use std::time::Duration;

pub use crate::node::{
    any_value, clock_type, linger, now_ns, run_node, runtime, shutdown_signal, Check, Clock,
    Counters, ParamDecl, RosNode, Started,
};
pub use crate::run_params::{run_parameters, RunParameters};

/// Publishes a burst in slices of `per_ms` samples per millisecond: RustDDS loses unpaced
/// bursts even when Reliable (see docs/ros2-interop.md).
pub struct BurstPacer {
    per_ms: usize,
    sent: usize,
}

impl BurstPacer {
    pub fn new(per_ms: usize) -> Self {
        BurstPacer {
            per_ms: per_ms.max(1),
            sent: 0,
        }
    }

    pub async fn tick(&mut self) {
        self.sent += 1;
        if self.sent.is_multiple_of(self.per_ms) {
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
    }

    pub fn tick_blocking(&mut self) {
        self.sent += 1;
        if self.sent.is_multiple_of(self.per_ms) {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}

/// The longest wait a duration flag accepts: one day. Longer is a typo, and `Duration` panics on
/// seconds beyond about 1.8e19.
pub const MAX_FLAG_SECONDS: f64 = 86_400.0;

/// clap parser for flags in seconds (`--wait-s`, `--grace-s`): a finite number in
/// [0, [`MAX_FLAG_SECONDS`]].
pub fn parse_seconds(text: &str) -> Result<f64, String> {
    let value: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("{text:?} is not a number of seconds"))?;
    if !value.is_finite() || !(0.0..=MAX_FLAG_SECONDS).contains(&value) {
        return Err(format!(
            "{text} s is out of range: give a number of seconds from 0 to {MAX_FLAG_SECONDS}"
        ));
    }
    Ok(value)
}

/// clap parser for a speed factor (`--rate`): finite and positive.
pub fn parse_rate(text: &str) -> Result<f64, String> {
    let value: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("{text:?} is not a number"))?;
    if !value.is_finite() || value <= 0.0 {
        return Err(format!("{text} is not a positive finite speed factor"));
    }
    Ok(value)
}
