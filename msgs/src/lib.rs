//! The `softmanip_msgs` ROS 2 interfaces in Rust.
//!
//! Each struct mirrors one `msg/*.msg` file beside this crate, field for field and in the same
//! order, because serde's field order is the CDR wire order. `tests/definitions.rs` holds the
//! structs against the `.msg` files, so the two cannot drift apart.
//!
//! Payloads are ROS 2 CDR: a 4-byte encapsulation header (`00 01 00 00`, CDR little-endian)
//! followed by the CDR body. These are the bytes RustDDS puts on the wire and rosbag2 stores in
//! MCAP, so one encoding serves DDS, bags and the Python peers.

use std::fmt;

pub mod pairing;
pub mod topics;
pub mod visualization;
pub use visualization::MarkerArray;

use byteorder::{BigEndian, LittleEndian};
use serde::{de::DeserializeOwned, Deserialize, Serialize};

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

/// `builtin_interfaces/Time`: seconds and nanoseconds since the clock's epoch (here, the start of
/// the simulation).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    const NANOS_PER_SEC: i64 = 1_000_000_000;

    /// From nanoseconds; saturates at the limits of the `int32` seconds field.
    pub fn from_nanos(nanos: i64) -> Self {
        let sec = nanos.div_euclid(Self::NANOS_PER_SEC);
        let nanosec = nanos.rem_euclid(Self::NANOS_PER_SEC) as u32;
        match i32::try_from(sec) {
            Ok(sec) => Self { sec, nanosec },
            Err(_) if sec < 0 => Self {
                sec: i32::MIN,
                nanosec: 0,
            },
            Err(_) => Self {
                sec: i32::MAX,
                nanosec: 999_999_999,
            },
        }
    }

    /// From seconds, as the simulator counts time (`step * dt`).
    pub fn from_secs_f64(secs: f64) -> Self {
        Self::from_nanos((secs * 1e9).round() as i64)
    }

    pub fn to_nanos(self) -> i64 {
        i64::from(self.sec) * Self::NANOS_PER_SEC + i64::from(self.nanosec)
    }
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

impl Header {
    pub fn new(stamp: Time, frame_id: impl Into<String>) -> Self {
        Self {
            stamp,
            frame_id: frame_id.into(),
        }
    }
}

/// State of the soft robot after one step (`msg/RobotState.msg`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RobotState {
    pub header: Header,
    pub step: u64,
    pub episode: u32,
    /// Interleaved `[x0, y0, x1, y1, ...]`.
    pub point_positions: Vec<f64>,
    /// Interleaved like `point_positions`.
    pub point_velocities: Vec<f64>,
    pub center_of_mass: [f64; 2],
    pub center_of_mass_velocity: [f64; 2],
    /// The robot's part of the observation, in observation-layout order.
    pub features: Vec<f64>,
    /// The final state of an episode (its reset state follows with the same step).
    pub episode_end: bool,
}

/// State of the manipulated object after one step (`msg/ObjectState.msg`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ObjectState {
    pub header: Header,
    pub step: u64,
    pub episode: u32,
    /// Interleaved `[x0, y0, x1, y1, ...]`.
    pub point_positions: Vec<f64>,
    /// Interleaved like `point_positions`.
    pub point_velocities: Vec<f64>,
    pub center_of_mass: [f64; 2],
    pub center_of_mass_velocity: [f64; 2],
    /// Radians, counter-clockwise.
    pub orientation: f64,
    /// rad/s.
    pub angular_velocity: f64,
    /// The object's part of the observation, in observation-layout order.
    pub features: Vec<f64>,
    /// The final state of an episode (its reset state follows with the same step).
    pub episode_end: bool,
}

/// Actuator targets for one step (`msg/ActuatorCommand.msg`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ActuatorCommand {
    pub header: Header,
    pub step: u64,
    pub targets: Vec<f64>,
}

/// The intrinsic bonus of one step with its components (`msg/IntrinsicReward.msg`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct IntrinsicReward {
    pub header: Header,
    pub step: u64,
    pub ir: f64,
    pub io: f64,
    pub lambda_robot: f64,
    pub lambda_object: f64,
    pub total: f64,
}

/// The extrinsic outcome of one step (`msg/StepOutcome.msg`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StepOutcome {
    pub header: Header,
    pub step: u64,
    pub episode: u32,
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
    pub success: bool,
    pub unstable: bool,
}

fn check_finite(
    type_name: &'static str,
    field: &'static str,
    values: &[f64],
) -> Result<(), MsgError> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(index) => Err(MsgError::Invalid {
            type_name,
            field,
            problem: format!("entry {index} is {}", values[index]),
        }),
    }
}

/// Positions and velocities must describe the same points, two coordinates each.
fn check_points(
    type_name: &'static str,
    positions: &[f64],
    velocities: &[f64],
) -> Result<(), MsgError> {
    if !positions.len().is_multiple_of(2) {
        return Err(MsgError::Invalid {
            type_name,
            field: "point_positions",
            problem: format!(
                "length {} is odd; expected interleaved x, y pairs",
                positions.len()
            ),
        });
    }
    if velocities.len() != positions.len() {
        return Err(MsgError::Invalid {
            type_name,
            field: "point_velocities",
            problem: format!(
                "length {} differs from point_positions length {}",
                velocities.len(),
                positions.len()
            ),
        });
    }
    check_finite(type_name, "point_positions", positions)?;
    check_finite(type_name, "point_velocities", velocities)
}

macro_rules! ros_message {
    ($ty:ident) => {
        const PACKAGE: &'static str = PACKAGE;
        const NAME: &'static str = stringify!($ty);
        const DEFINITION: &'static str = include_str!(concat!("../msg/", stringify!($ty), ".msg"));
        const DEPENDENCIES: &'static [&'static Interface] = HEADER_DEPENDENCIES;
    };
}

impl RosMessage for RobotState {
    ros_message!(RobotState);

    fn validate(&self) -> Result<(), MsgError> {
        check_points(Self::NAME, &self.point_positions, &self.point_velocities)?;
        check_finite(Self::NAME, "center_of_mass", &self.center_of_mass)?;
        check_finite(
            Self::NAME,
            "center_of_mass_velocity",
            &self.center_of_mass_velocity,
        )?;
        check_finite(Self::NAME, "features", &self.features)
    }
}

impl RosMessage for ObjectState {
    ros_message!(ObjectState);

    fn validate(&self) -> Result<(), MsgError> {
        check_points(Self::NAME, &self.point_positions, &self.point_velocities)?;
        check_finite(Self::NAME, "center_of_mass", &self.center_of_mass)?;
        check_finite(
            Self::NAME,
            "center_of_mass_velocity",
            &self.center_of_mass_velocity,
        )?;
        check_finite(Self::NAME, "orientation", &[self.orientation])?;
        check_finite(Self::NAME, "angular_velocity", &[self.angular_velocity])?;
        check_finite(Self::NAME, "features", &self.features)
    }
}

impl RosMessage for ActuatorCommand {
    ros_message!(ActuatorCommand);

    fn validate(&self) -> Result<(), MsgError> {
        check_finite(Self::NAME, "targets", &self.targets)
    }
}

impl ActuatorCommand {
    /// Validates and also checks the number of targets against the robot's actuator count.
    pub fn validate_for(&self, actuator_count: usize) -> Result<(), MsgError> {
        if self.targets.len() != actuator_count {
            return Err(MsgError::Invalid {
                type_name: Self::NAME,
                field: "targets",
                problem: format!(
                    "has {} entries, the robot has {actuator_count} actuators",
                    self.targets.len()
                ),
            });
        }
        self.validate()
    }
}

impl RosMessage for IntrinsicReward {
    ros_message!(IntrinsicReward);

    fn validate(&self) -> Result<(), MsgError> {
        for (field, value) in [
            ("ir", self.ir),
            ("io", self.io),
            ("lambda_robot", self.lambda_robot),
            ("lambda_object", self.lambda_object),
            ("total", self.total),
        ] {
            check_finite(Self::NAME, field, &[value])?;
        }
        Ok(())
    }
}

impl RosMessage for StepOutcome {
    ros_message!(StepOutcome);

    fn validate(&self) -> Result<(), MsgError> {
        check_finite(Self::NAME, "reward", &[self.reward])
    }
}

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

/// The message types of this package, and the ROS 2 marker type our simulator publishes, for code
/// that handles any of them by name (bag tools, the recorder).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MessageKind {
    RobotState,
    ObjectState,
    ActuatorCommand,
    IntrinsicReward,
    StepOutcome,
    /// `visualization_msgs/msg/MarkerArray`: the simulator's `robot/markers`, for RViz and Foxglove.
    MarkerArray,
}

impl MessageKind {
    pub const ALL: [MessageKind; 6] = [
        MessageKind::RobotState,
        MessageKind::ObjectState,
        MessageKind::ActuatorCommand,
        MessageKind::IntrinsicReward,
        MessageKind::StepOutcome,
        MessageKind::MarkerArray,
    ];

    /// Looks a type up by its ROS name (`softmanip_msgs/msg/RobotState`).
    pub fn from_type_name(type_name: &str) -> Option<Self> {
        Self::ALL
            .into_iter()
            .find(|kind| kind.type_name() == type_name)
    }

    pub fn type_name(self) -> String {
        self.dispatch(TypeNameOf)
    }

    pub fn schema_text(self) -> String {
        self.dispatch(SchemaTextOf)
    }

    /// Decodes a payload of this type and renders it for people (`bag echo`-style tools).
    pub fn decode_debug(self, payload: &[u8]) -> Result<String, MsgError> {
        self.dispatch(DecodeDebug(payload))
    }

    fn dispatch<A: KindAction>(self, action: A) -> A::Output {
        match self {
            MessageKind::RobotState => action.run::<RobotState>(),
            MessageKind::ObjectState => action.run::<ObjectState>(),
            MessageKind::ActuatorCommand => action.run::<ActuatorCommand>(),
            MessageKind::IntrinsicReward => action.run::<IntrinsicReward>(),
            MessageKind::StepOutcome => action.run::<StepOutcome>(),
            MessageKind::MarkerArray => action.run::<MarkerArray>(),
        }
    }
}

impl fmt::Display for MessageKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.type_name())
    }
}

/// Something done with a message type chosen at run time.
trait KindAction {
    type Output;
    fn run<M: RosMessage + fmt::Debug>(self) -> Self::Output;
}

struct TypeNameOf;
impl KindAction for TypeNameOf {
    type Output = String;
    fn run<M: RosMessage + fmt::Debug>(self) -> String {
        M::type_name()
    }
}

struct SchemaTextOf;
impl KindAction for SchemaTextOf {
    type Output = String;
    fn run<M: RosMessage + fmt::Debug>(self) -> String {
        M::schema_text()
    }
}

struct DecodeDebug<'a>(&'a [u8]);
impl KindAction for DecodeDebug<'_> {
    type Output = Result<String, MsgError>;
    fn run<M: RosMessage + fmt::Debug>(self) -> Self::Output {
        M::from_cdr(self.0).map(|message| format!("{message:?}"))
    }
}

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
