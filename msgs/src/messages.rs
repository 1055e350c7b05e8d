//! The package's message types, one struct per `msg/*.msg` file, with `builtin_interfaces/Time`
//! and `std_msgs/Header`, and what each message's `validate` checks.

use serde::{Deserialize, Serialize};

use crate::{Interface, MsgError, RosMessage, HEADER_DEPENDENCIES, PACKAGE};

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
