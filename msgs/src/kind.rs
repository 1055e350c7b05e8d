//! [`MessageKind`]: one of the message types chosen by name at run time, for bag tools and the
//! recorder.

use std::fmt;

use crate::{
    ActuatorCommand, IntrinsicReward, MarkerArray, MsgError, ObjectState, RobotState, RosMessage,
    StepOutcome,
};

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

    /// `pkg::msg::dds_::Name_` (the DDS type name) → the kind, for discovered topics.
    pub fn from_dds_type(dds_type: &str) -> Option<Self> {
        Self::ALL
            .into_iter()
            .find(|kind| match kind.type_name().rsplit_once("/msg/") {
                Some((pkg, name)) => dds_type == format!("{pkg}::msg::dds_::{name}_"),
                None => false,
            })
    }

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
