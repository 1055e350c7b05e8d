//! The QoS profiles every softmanip node uses, declared once so publishers and subscribers agree.

use std::time::Duration;

use ros2_client::ros2::QosProfile;
use ros2_client::{qos::Durability, qos::History, qos::WhenFull};

/// How long a Reliable writer blocks when its history is full before the write fails.
const MAX_BLOCKING: Duration = Duration::from_millis(100);

/// rclcpp's default (`rmw_qos_profile_default`): Reliable, Volatile, KeepLast(10). Used for every
/// data topic so that rclpy/rclcpp peers with default settings match ours.
pub fn rclcpp_default() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Wait(MAX_BLOCKING))
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

/// What our writers offer: rclcpp's default (so every rclcpp-default reader matches; history is
/// not part of QoS matching) with a deep history, so a Reliable reader that falls a few
/// milliseconds behind is repaired from the writer's history instead of losing the samples that a
/// depth of 10 would already have overwritten.
pub fn writer() -> QosProfile {
    rclcpp_default().history(History::KeepLast {
        depth: WRITER_DEPTH,
    })
}

/// Samples each writer keeps for repair: a whole rollout of bonuses (2,048) at the default
/// `n_steps` fits; a state message is about 2 kB, so this is a few MB per writer at most.
pub const WRITER_DEPTH: usize = 4096;

/// What a reader that must see every sample uses (the recorder): Reliable, Volatile, KeepAll.
/// It matches rclcpp-default writers; the writer's own history still bounds what can be
/// repaired, so the readers count gaps in the writers' sequence numbers as well.
pub fn keep_all() -> QosProfile {
    rclcpp_default().history(History::KeepAll)
}

/// Latched state (`/parameter_events`-style): Reliable, TransientLocal, KeepLast(1), so a late
/// joiner still gets the newest sample.
pub fn latched() -> QosProfile {
    rclcpp_default()
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 })
}

/// `/clock`, as rclcpp publishes it: BestEffort, Volatile, KeepLast(1).
pub fn clock() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_best_effort()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 1 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ros2_client::qos::Reliability;

    #[test]
    fn default_matches_rclcpp() {
        let qos = rclcpp_default();
        assert!(matches!(qos.reliability, Reliability::Reliable { .. }));
        assert_eq!(qos.durability, Durability::Volatile);
        assert_eq!(qos.history, History::KeepLast { depth: 10 });
        assert_eq!(latched().durability, Durability::TransientLocal);
        assert_eq!(keep_all().history, History::KeepAll);
    }
}
