//! What every softmanip ROS 2 node shares, so that each looks like an rclcpp node on the wire and
//! on the command line:
//! - [`DdsEnvironment`]: the DDS context from `ROS_DOMAIN_ID`, `ROS_AUTOMATIC_DISCOVERY_RANGE`
//!   and `ROS_LOCALHOST_ONLY`.
//! - [`qos`]: the QoS profiles, declared once.
//! - [`RosArgs`]: `--ros-args` (remaps, `__node`, `__ns`, `--params-file`, `-p`).
//! - [`ParameterFile`]: ROS 2 parameter files.
//! - [`NodeIdentity`], [`Remappings`]: node naming and topic name resolution.

mod args;
mod environment;
mod naming;
mod params;
pub mod qos;

pub use args::{ArgsError, RosArgs};
pub use environment::{DdsEnvironment, DiscoveryRange, EnvironmentError, MAX_DOMAIN_ID};
pub use naming::{
    normalize_namespace, validate_node_name, NameError, NodeIdentity, Remap, Remappings,
};
pub use params::{pattern_matches, yaml_to_parameter, ParamError, ParameterBlock, ParameterFile};
pub use ros2_client;
