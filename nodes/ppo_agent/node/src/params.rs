//! The agent node's parameters: the run's (`softmanip_ros::shell::run_parameters`) and the
//! agent's, with their checks and descriptions as `ros2 param describe` shows them.

use softmanip_ros::ros2_client::ParameterValue;
use softmanip_ros::shell::{self, ParamDecl};
use softmanip_run::Method;

/// Every method of `softmanip train --method` (the paper's Table I).
const METHODS: &str = "ppo, gsde, rnd, decomposed-rnd, e3b, pseudo-counts, disagreement, ngu";

pub fn params() -> Vec<ParamDecl> {
    use ParameterValue::*;
    let mut params = shell::run_parameters();
    params.extend([
        ParamDecl::fixed(
            "method",
            String("ppo".into()),
            "exploration method, as `softmanip train --method`",
        )
        .checked(|v| match v {
            String(s) if s.parse::<Method>().is_ok() => Ok(()),
            other => Err(format!("must be one of {METHODS}, got {other:?}")),
        })
        .constraints(METHODS),
        ParamDecl::fixed(
            "total_steps",
            Integer(1_000_000),
            "environment steps over all envs",
        )
        .at_least_int(1),
        ParamDecl::fixed(
            "out",
            String(std::string::String::new()),
            "run folder (default: runs/ppo_agent_YYYY_MM_DD-HH_MM_SS, UTC; name one to resume it)",
        ),
        ParamDecl::fixed("resume", Boolean(false), "continue the run in `out`"),
        ParamDecl::fixed(
            "intrinsic_source",
            String("topic".into()),
            "topic: train on the intrinsic_reward node's reward/intrinsic; local: compute it in process",
        )
        .checked(|v| match v {
            String(s) if s == "topic" || s == "local" => Ok(()),
            other => Err(format!("must be topic or local, got {other:?}")),
        })
        .constraints("one of: topic, local"),
        ParamDecl::fixed(
            "reply_timeout_s",
            Double(30.0),
            "give up on a silent simulator",
        )
        .at_least(0.0),
    ]);
    params
}
