//! The intrinsic-reward node's parameters: the run's (`softmanip_ros::shell::run_parameters`)
//! and the module's, with their checks and descriptions as `ros2 param describe` shows them.

use softmanip_ros::ros2_client::ParameterValue;
use softmanip_ros::shell::{self, ParamDecl};
use softmanip_run::{Method, Params};

const METHODS: &str = "rnd, decomposed-rnd, e3b, pseudo-counts, disagreement, ngu";

pub fn params() -> Vec<ParamDecl> {
    use ParameterValue::*;
    let defaults = Params::default();
    let mut params = shell::run_parameters();
    params.extend([
        ParamDecl::fixed(
            "method",
            String("decomposed-rnd".into()),
            "intrinsic-reward method, as `softmanip train --method`",
        )
        .checked(|v| match v {
            String(s) if s.parse::<Method>().is_ok_and(Method::has_intrinsic) => Ok(()),
            other => Err(format!("must be one of {METHODS}, got {other:?}")),
        })
        .constraints("one of: rnd, decomposed-rnd, e3b, pseudo-counts, disagreement, ngu"),
        ParamDecl::fixed(
            "lambda_robot",
            Double(defaults.intrinsic.lambda_robot),
            "decomposed-rnd: weight λr of the robot bonus; a change applies from the next rollout",
        )
        .double_range(0.0, 1.0)
        .dynamic(),
        ParamDecl::fixed(
            "lambda_object",
            Double(defaults.intrinsic.lambda_object),
            "decomposed-rnd: weight λo of the object bonus; a change applies from the next rollout",
        )
        .double_range(0.0, 1.0)
        .dynamic(),
        ParamDecl::fixed(
            "resume",
            Boolean(false),
            "serving an agent that resumes its run: no observation warm-up (the run had it); the module is restored from `checkpoint` when that holds one, else it starts afresh",
        ),
        ParamDecl::fixed(
            "checkpoint",
            String(std::string::String::new()),
            "folder where the module's state is saved after every rollout ('' = not saved); with resume = true it is restored from there",
        ),
        ParamDecl::fixed(
            "action_source",
            String("policy".into()),
            "methods that learn from actions: 'policy' waits for the agent's raw samples on agent/policy_action (as in-process training), 'command' uses the clipped robot/command",
        )
        .checked(|v| match v {
            String(s) if s == "policy" || s == "command" => Ok(()),
            other => Err(format!("must be policy or command, got {other:?}")),
        })
        .constraints("one of: policy, command"),
        ParamDecl::fixed(
            "publish_per_ms",
            Integer(1),
            "bonuses published per millisecond at a rollout's end; at 1 a default-QoS (KeepLast 10) rclpy subscriber sees every one",
        )
        .at_least_int(1),
    ]);
    params
}
