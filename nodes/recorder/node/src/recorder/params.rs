//! The recorder node's parameters, with their checks and descriptions as `ros2 param describe`
//! shows them.

use softmanip_ros::ros2_client::ParameterValue;
use softmanip_ros::shell::ParamDecl;

pub fn params() -> Vec<ParamDecl> {
    use ParameterValue::*;
    vec![
        ParamDecl::fixed(
            "bag",
            String(std::string::String::new()),
            "bag directory to create (default: bags/rosbag2_YYYY_MM_DD-HH_MM_SS, UTC)",
        ),
        ParamDecl::fixed(
            "topics",
            StringArray(vec![]),
            "topics to record (relative names resolve in the node's namespace); empty: discover",
        ),
        ParamDecl::fixed(
            "flush_period_s",
            Double(1.0),
            "close the open chunk this often",
        )
        .at_least(0.0),
        ParamDecl::fixed(
            "idle_timeout_s",
            Double(0.0),
            "finish after this long without a message, once one arrived (0: never)",
        )
        .at_least(0.0),
        ParamDecl::fixed(
            "stop",
            Boolean(false),
            "set true to finish the bag and exit",
        )
        .dynamic(),
    ]
}
