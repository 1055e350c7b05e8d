//! The simulator node's parameters, with their checks and descriptions as `ros2 param describe`
//! shows them.

use softmanip_ros::ros2_client::ParameterValue;
use softmanip_ros::shell::ParamDecl;

pub fn params() -> Vec<ParamDecl> {
    use ParameterValue::*;
    vec![
        ParamDecl::fixed("task", String("Pusher-v0".into()), "EvoGym task name"),
        ParamDecl::fixed(
            "body",
            String("pusher_bot".into()),
            "shipped body name or body file",
        ),
        ParamDecl::fixed("seed", Integer(0), "run seed (reset seeds derive from it)")
            .at_least_int(0),
        ParamDecl::fixed(
            "env_index",
            Integer(0),
            "index of this environment in the run (the agent's `envs` order)",
        )
        .at_least_int(0),
        ParamDecl::fixed(
            "max_steps",
            Integer(0),
            "exit after this many steps (0: never)",
        )
        .at_least_int(0),
        ParamDecl::fixed(
            "clock_step_s",
            Double(0.01),
            "sim time per env step on /clock",
        )
        .at_least(0.0),
        ParamDecl::fixed(
            "resend_period_s",
            Double(0.2),
            "republish the current state after this long without a command",
        )
        .at_least(0.0),
        ParamDecl::fixed(
            "frame_id",
            String("world".into()),
            "header frame of the states",
        ),
        ParamDecl::fixed(
            "markers",
            Boolean(true),
            "publish robot/markers (MarkerArray of voxels and world geometry) for RViz and Foxglove",
        ),
    ]
}
