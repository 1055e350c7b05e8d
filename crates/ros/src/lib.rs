//! What every softmanip ROS 2 node shares, so that each looks like an rclcpp node on the wire and
//! on the command line:
//! - [`DdsEnvironment`]: the DDS context from `ROS_DOMAIN_ID`, `ROS_AUTOMATIC_DISCOVERY_RANGE`
//!   and `ROS_LOCALHOST_ONLY`.
//! - [`qos`]: the QoS profiles, declared once.
//! - [`RosArgs`]: `--ros-args` (remaps, `__node`, `__ns`, `--params-file`, `-p`).
//! - [`ParameterFile`]: ROS 2 parameter files.
//! - [`NodeIdentity`], [`Remappings`]: node naming and topic name resolution.
//! - [`RosNode`]: the shell every node runs in (parameters and their services, `/rosout`), and
//!   [`run_node`], how every node starts.
//! - [`ros_info!`], [`ros_warn!`], [`ros_error!`] (and [`log`]): `/rosout` lines that name the
//!   enclosing function, file and line, as rclcpp's `RCLCPP_INFO` fills them.
//! - [`stamp`]: timestamped default output names, as rosbag2 names its bags.
//! - [`shell`]: what the node shells import in one line, and the burst pacing they publish with.
//! - [`run_parameters`], [`RunParameters`]: the parameters the agent and the intrinsic-reward
//!   node take alike (task, body, seed, hyper-parameters, environments).

mod args;
mod environment;
pub mod log;
mod naming;
pub mod node;
mod params;
pub mod qos;
mod run_params;
pub mod shell;
pub mod stamp;

pub use args::{ArgsError, RosArgs};
pub use environment::{DdsEnvironment, DiscoveryRange, EnvironmentError, MAX_DOMAIN_ID};
pub use naming::{
    normalize_namespace, validate_node_name, NameError, NodeIdentity, Remap, Remappings,
};
pub use node::{
    clock_type, linger, logger_name, now_ns, run_node, runtime, shutdown_signal, Clock, Counters,
    ParamDecl, ParamRange, RosNode, Started,
};
pub use params::{pattern_matches, yaml_to_parameter, ParamError, ParameterBlock, ParameterFile};
pub use ros2_client;
pub use run_params::{run_parameters, RunParameters};
