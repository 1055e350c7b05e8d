//! What the node shells share. The node shell itself ([`RosNode`]: `--ros-args`, parameters and
//! their services, `/rosout`) lives in `softmanip_ros`; this re-exports it for the nodes and adds
//! the publication pacing they use.

use std::time::Duration;

pub use softmanip_ros::node::{
    any_value, clock_type, linger, now_ns, runtime, shutdown_signal, Check, Clock, Counters,
    ParamDecl, RosNode, Started,
};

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
