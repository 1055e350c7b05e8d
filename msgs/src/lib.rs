//! The `softmanip_msgs` ROS 2 interfaces in Rust.
//!
//! Each struct mirrors one `msg/*.msg` file beside this crate, field for field and in the same
//! order, because serde's field order is the CDR wire order. `tests/definitions.rs` holds the
//! structs against the `.msg` files, so the two cannot drift apart.
//!
//! Payloads are ROS 2 CDR: a 4-byte encapsulation header (`00 01 00 00`, CDR little-endian)
//! followed by the CDR body. These are the bytes RustDDS puts on the wire and rosbag2 stores in
//! MCAP, so one encoding serves DDS, bags and the Python peers.

pub mod pairing;
pub mod topics;
pub mod visualization;
pub use visualization::MarkerArray;

mod kind;
mod messages;
pub use kind::MessageKind;
pub use messages::{
    ActuatorCommand, Header, IntrinsicReward, ObjectState, RobotState, StepOutcome, Time,
};

use byteorder::{BigEndian, LittleEndian};
use serde::{de::DeserializeOwned, Serialize};

/// The ROS 2 package that owns these interfaces.
pub const PACKAGE: &str = "softmanip_msgs";

/// Encapsulation header of a little-endian CDR payload (XCDR1 `CDR_LE`), the ROS 2 default.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
const CDR_BE_HEADER_ID: [u8; 2] = [0x00, 0x00];

/// rosbag2 separates a schema's dependent definitions with a line of 80 `=`.
const SCHEMA_SEPARATOR: &str =
    "================================================================================";

/// What went wrong encoding, decoding or checking a message.
#[derive(Debug, thiserror::Error)]
pub enum MsgError {
    #[error(
        "{type_name}: payload of {len} bytes is shorter than the 4-byte CDR encapsulation header"
    )]
    TooShort { type_name: &'static str, len: usize },
    #[error("{type_name}: unsupported CDR encapsulation {header:02x?} (expected 00 01 = CDR_LE or 00 00 = CDR_BE)")]
    Encapsulation {
        type_name: &'static str,
        header: [u8; 2],
    },
    #[error("{type_name}: malformed CDR body: {detail}")]
    Decode {
        type_name: &'static str,
        detail: String,
    },
    #[error("{type_name}: {extra} unexpected bytes after the end of the message")]
    TrailingBytes {
        type_name: &'static str,
        extra: usize,
    },
    #[error("{type_name}: cannot encode: {detail}")]
    Encode {
        type_name: &'static str,
        detail: String,
    },
    #[error("{type_name}.{field}: {problem}")]
    Invalid {
        type_name: &'static str,
        field: &'static str,
        problem: String,
    },
}

/// A ROS 2 interface type defined by a `.msg` file.
pub trait RosMessage: Serialize + DeserializeOwned {
    /// The package that defines the type, e.g. `softmanip_msgs`.
    const PACKAGE: &'static str;
    /// The type's base name, e.g. `RobotState`.
    const NAME: &'static str;
    /// The type's own `.msg` text.
    const DEFINITION: &'static str;
    /// Every interface type this one uses, directly or not, in the order rosbag2 lists them.
    const DEPENDENCIES: &'static [&'static Interface];

    /// The ROS type name, `pkg/msg/Name`, as rosbag2 and MCAP schemas spell it.
    fn type_name() -> String {
        format!("{}/msg/{}", Self::PACKAGE, Self::NAME)
    }

    /// The DDS type name, `pkg::msg::dds_::Name_`, which DDS peers match on.
    fn dds_type_name() -> String {
        format!("{}::msg::dds_::{}_", Self::PACKAGE, Self::NAME)
    }

    /// The full `ros2msg` schema text for MCAP: the definition, then each dependency after a
    /// separator line and a `MSG: pkg/Name` line, as rosbag2 writes it.
    fn schema_text() -> String {
        let mut text = Self::DEFINITION.trim_end().to_owned();
        text.push('\n');
        for dependency in Self::DEPENDENCIES {
            text.push_str(SCHEMA_SEPARATOR);
            text.push_str("\nMSG: ");
            text.push_str(dependency.short_name);
            text.push('\n');
            text.push_str(dependency.definition.trim_end());
            text.push('\n');
        }
        text
    }

    /// Checks what the type system cannot: array lengths that must agree, non-finite numbers.
    fn validate(&self) -> Result<(), MsgError> {
        Ok(())
    }

    /// Serialises to a ROS 2 CDR payload, encapsulation header included.
    fn to_cdr(&self) -> Result<Vec<u8>, MsgError> {
        let mut bytes = Vec::with_capacity(256);
        self.write_cdr(&mut bytes)?;
        Ok(bytes)
    }

    /// Appends the ROS 2 CDR payload to `out`, so a hot loop can reuse one buffer.
    fn write_cdr(&self, out: &mut Vec<u8>) -> Result<(), MsgError> {
        out.extend_from_slice(&CDR_LE_HEADER);
        cdr_encoding::to_writer::<_, LittleEndian, _>(&mut *out, self).map_err(|err| {
            MsgError::Encode {
                type_name: Self::NAME,
                detail: err.to_string(),
            }
        })
    }

    /// Parses a ROS 2 CDR payload (either byte order). Trailing alignment padding of up to three
    /// bytes, which some DDS implementations add, is accepted; anything longer is an error.
    fn from_cdr(payload: &[u8]) -> Result<Self, MsgError> {
        if payload.len() < 4 {
            return Err(MsgError::TooShort {
                type_name: Self::NAME,
                len: payload.len(),
            });
        }
        let header = [payload[0], payload[1]];
        let body = &payload[4..];
        let decoded = if header == [CDR_LE_HEADER[0], CDR_LE_HEADER[1]] {
            cdr_encoding::from_bytes::<Self, LittleEndian>(body)
        } else if header == CDR_BE_HEADER_ID {
            cdr_encoding::from_bytes::<Self, BigEndian>(body)
        } else {
            return Err(MsgError::Encapsulation {
                type_name: Self::NAME,
                header,
            });
        };
        let (message, consumed) = decoded.map_err(|err| MsgError::Decode {
            type_name: Self::NAME,
            detail: err.to_string(),
        })?;
        let extra = body.len() - consumed;
        if extra > 3 {
            return Err(MsgError::TrailingBytes {
                type_name: Self::NAME,
                extra,
            });
        }
        Ok(message)
    }
}

/// A dependency's definition, for the schema text.
#[derive(Debug)]
pub struct Interface {
    /// `pkg/Name`, the form rosbag2 uses after `MSG:`.
    pub short_name: &'static str,
    pub definition: &'static str,
}

/// `builtin_interfaces/Time`.
pub const TIME_INTERFACE: Interface = Interface {
    short_name: "builtin_interfaces/Time",
    definition: "int32 sec\nuint32 nanosec\n",
};

/// `std_msgs/Header`.
pub const HEADER_INTERFACE: Interface = Interface {
    short_name: "std_msgs/Header",
    definition: "builtin_interfaces/Time stamp\nstring frame_id\n",
};

const HEADER_DEPENDENCIES: &[&Interface] = &[&HEADER_INTERFACE, &TIME_INTERFACE];

/// With feature `ros2`, every type can be published and subscribed through ros2-client.
#[cfg(feature = "ros2")]
mod ros2_impls {
    use super::*;

    impl ros2_client::Message for Time {}
    impl ros2_client::Message for Header {}
    impl ros2_client::Message for RobotState {}
    impl ros2_client::Message for ObjectState {}
    impl ros2_client::Message for ActuatorCommand {}
    impl ros2_client::Message for IntrinsicReward {}
    impl ros2_client::Message for StepOutcome {}
    impl ros2_client::Message for MarkerArray {}

    impl From<ros2_client::builtin_interfaces::Time> for Time {
        fn from(time: ros2_client::builtin_interfaces::Time) -> Self {
            Time::from_nanos(time.to_nanos())
        }
    }

    impl From<Time> for ros2_client::builtin_interfaces::Time {
        fn from(time: Time) -> Self {
            ros2_client::builtin_interfaces::Time::from_nanos(time.to_nanos())
        }
    }

    /// The ros2-client name of a message type, for `Node::create_topic`.
    pub fn message_type_name<M: RosMessage>() -> ros2_client::MessageTypeName {
        ros2_client::MessageTypeName::new(M::PACKAGE, M::NAME)
    }
}

#[cfg(feature = "ros2")]
pub use ros2_impls::message_type_name;

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_robot_state() -> RobotState {
        RobotState {
            header: Header::new(Time::from_nanos(1_500_000_001), "world"),
            step: 42,
            episode: 3,
            point_positions: vec![0.0, 1.0, 2.0, 3.0],
            point_velocities: vec![-0.5, 0.5, 1.5, -1.5],
            center_of_mass: [1.0, 2.0],
            center_of_mass_velocity: [0.5, -0.5],
            features: vec![0.25; 7],
            episode_end: true,
        }
    }

    #[test]
    fn round_trips_through_cdr() {
        let state = sample_robot_state();
        let bytes = state.to_cdr().unwrap();
        assert_eq!(&bytes[..4], &CDR_LE_HEADER);
        assert_eq!(RobotState::from_cdr(&bytes).unwrap(), state);
    }

    /// The bytes Cyclone DDS (Python, XCDR1 final struct) produces for `sample_robot_state`,
    /// with its types built from msg/RobotState.msg (tests/peers/softmanip_idl.py).
    const CYCLONE_ROBOT_STATE: &str = "00010000010000000165cd1d06000000776f726c64000000000000002a0000000000000003000000040000000000000000000000000000000000f03f000000000000004000000000000008400400000000000000000000000000e0bf000000000000e03f000000000000f83f000000000000f8bf000000000000f03f0000000000000040000000000000e03f000000000000e0bf0700000000000000000000000000d03f000000000000d03f000000000000d03f000000000000d03f000000000000d03f000000000000d03f000000000000d03f01";

    #[test]
    fn bytes_match_cyclone_dds() {
        let hex: String = sample_robot_state()
            .to_cdr()
            .unwrap()
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        assert_eq!(hex, CYCLONE_ROBOT_STATE);
    }

    #[test]
    fn header_layout_matches_ros2_cdr() {
        let header = Header::new(Time { sec: 1, nanosec: 2 }, "ab");
        let bytes = cdr_encoding::to_vec::<_, LittleEndian>(&header).unwrap();
        // int32 sec, uint32 nanosec, uint32 length (with NUL), "ab\0".
        assert_eq!(bytes, [1, 0, 0, 0, 2, 0, 0, 0, 3, 0, 0, 0, b'a', b'b', 0]);
    }

    #[test]
    fn decodes_big_endian_payloads() {
        let command = ActuatorCommand {
            header: Header::new(Time { sec: 5, nanosec: 6 }, ""),
            step: 9,
            targets: vec![0.1, -0.2],
        };
        let mut bytes = vec![0x00, 0x00, 0x00, 0x00];
        bytes.extend(cdr_encoding::to_vec::<_, BigEndian>(&command).unwrap());
        assert_eq!(ActuatorCommand::from_cdr(&bytes).unwrap(), command);
    }

    #[test]
    fn every_truncation_is_an_error_not_a_panic() {
        let bytes = sample_robot_state().to_cdr().unwrap();
        for len in 0..bytes.len() {
            let err = RobotState::from_cdr(&bytes[..len]).unwrap_err();
            assert!(err.to_string().starts_with("RobotState"), "{err}");
        }
    }

    #[test]
    fn garbage_is_an_error_not_a_panic() {
        // A sequence length of 0xFFFF_FFFF must not allocate or panic.
        let mut bytes = sample_robot_state().to_cdr().unwrap();
        // Encapsulation 4, stamp 8, "world" 4 + 6, padding to 8-byte alignment 6, step 8, episode 4.
        let point_positions_length = 40;
        bytes[point_positions_length..point_positions_length + 4].fill(0xff);
        assert!(matches!(
            RobotState::from_cdr(&bytes),
            Err(MsgError::Decode { .. })
        ));
        let mut seed = 0x9e37_79b9_u32;
        for _ in 0..2000 {
            let noise: Vec<u8> = (0..64)
                .map(|_| {
                    seed ^= seed << 13;
                    seed ^= seed >> 17;
                    seed ^= seed << 5;
                    seed as u8
                })
                .collect();
            let mut payload = CDR_LE_HEADER.to_vec();
            payload.extend(noise);
            let _ = StepOutcome::from_cdr(&payload);
            let _ = ObjectState::from_cdr(&payload);
        }
    }

    #[test]
    fn rejects_other_encapsulations_and_trailing_bytes() {
        let mut bytes = sample_robot_state().to_cdr().unwrap();
        bytes[1] = 0x07;
        assert!(matches!(
            RobotState::from_cdr(&bytes),
            Err(MsgError::Encapsulation { .. })
        ));
        bytes[1] = 0x01;
        bytes.extend([0, 0, 0]);
        assert!(RobotState::from_cdr(&bytes).is_ok());
        bytes.extend([0; 5]);
        let err = RobotState::from_cdr(&bytes).unwrap_err();
        assert_eq!(
            err.to_string(),
            "RobotState: 8 unexpected bytes after the end of the message"
        );
    }

    #[test]
    fn validation_names_the_bad_field() {
        let mut state = sample_robot_state();
        assert!(state.validate().is_ok());
        state.point_velocities.pop();
        assert_eq!(
            state.validate().unwrap_err().to_string(),
            "RobotState.point_velocities: length 3 differs from point_positions length 4"
        );
        let command = ActuatorCommand {
            targets: vec![0.0, f64::NAN],
            ..Default::default()
        };
        assert_eq!(
            command.validate().unwrap_err().to_string(),
            "ActuatorCommand.targets: entry 1 is NaN"
        );
        assert!(command.validate_for(3).is_err());
    }

    #[test]
    fn names_follow_ros2_conventions() {
        assert_eq!(RobotState::type_name(), "softmanip_msgs/msg/RobotState");
        assert_eq!(
            RobotState::dds_type_name(),
            "softmanip_msgs::msg::dds_::RobotState_"
        );
        assert_eq!(
            MessageKind::from_type_name("softmanip_msgs/msg/StepOutcome"),
            Some(MessageKind::StepOutcome)
        );
        let schema = IntrinsicReward::schema_text();
        let sep = "=".repeat(80);
        assert!(schema.ends_with(&format!(
            "float64 total\n{sep}\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n\
             {sep}\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
        )));
    }

    #[test]
    fn time_conversions() {
        assert_eq!(
            Time::from_nanos(-1),
            Time {
                sec: -1,
                nanosec: 999_999_999
            }
        );
        assert_eq!(Time::from_nanos(2_000_000_005).to_nanos(), 2_000_000_005);
        assert_eq!(
            Time::from_secs_f64(0.01),
            Time {
                sec: 0,
                nanosec: 10_000_000
            }
        );
        assert_eq!(Time::from_nanos(i64::MAX).sec, i32::MAX);
    }
}
