//! The QoS a topic was offered with, in the YAML form rosbag2 stores in a channel's
//! `offered_qos_profiles` metadata and in `metadata.yaml`.

/// DDS reliability kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reliability {
    Reliable,
    BestEffort,
}

/// DDS durability kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Durability {
    Volatile,
    TransientLocal,
}

/// The parts of a QoS profile that ROS 2 tools compare when replaying a topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OfferedQos {
    pub reliability: Reliability,
    pub durability: Durability,
    /// History depth; KeepLast is assumed, as every softmanip publisher uses it.
    pub depth: u32,
}

/// rosbag2 writes an infinite duration as the largest `i64` nanoseconds, split into sec and nsec.
const INFINITE_SEC: i64 = 9_223_372_036;
const INFINITE_NSEC: i64 = 854_775_807;

impl OfferedQos {
    /// rclcpp's default for publishers: Reliable, Volatile, KeepLast(10).
    pub const RCLCPP_DEFAULT: OfferedQos = OfferedQos {
        reliability: Reliability::Reliable,
        durability: Durability::Volatile,
        depth: 10,
    };

    /// The profile rclcpp uses for `/parameter_events` and ros2-client for `/rosout`-style
    /// latched topics: Reliable, TransientLocal, KeepLast(1).
    pub const LATCHED: OfferedQos = OfferedQos {
        reliability: Reliability::Reliable,
        durability: Durability::TransientLocal,
        depth: 1,
    };

    /// The YAML list (one profile) in rosbag2's Jazzy spelling.
    pub fn to_yaml(&self) -> String {
        let reliability = match self.reliability {
            Reliability::Reliable => "reliable",
            Reliability::BestEffort => "best_effort",
        };
        let durability = match self.durability {
            Durability::Volatile => "volatile",
            Durability::TransientLocal => "transient_local",
        };
        let infinite = format!("\n    sec: {INFINITE_SEC}\n    nsec: {INFINITE_NSEC}");
        format!(
            "- history: keep_last\n  depth: {}\n  reliability: {reliability}\n  durability: {durability}\n  \
             deadline:{infinite}\n  lifespan:{infinite}\n  liveliness: automatic\n  \
             liveliness_lease_duration:{infinite}\n  avoid_ros_namespace_conventions: false",
            self.depth
        )
    }
}
