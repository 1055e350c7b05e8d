//! The parameters that every node training or scoring a run takes alike (the PPO agent and the
//! intrinsic-reward node), declared and read in one place: the task and body the state sources
//! run, the run seed, the hyper-parameters (a TOML file and `KEY=VALUE` overrides, as
//! `softmanip train --params` and `--set` take them) and the environments' namespaces.

use std::path::PathBuf;

use anyhow::{bail, Result};
use ros2_client::ParameterValue;

use crate::node::{ParamDecl, RosNode};

/// The declarations, to add to a node's own.
pub fn run_parameters() -> Vec<ParamDecl> {
    use ParameterValue::*;
    vec![
        ParamDecl::fixed(
            "task",
            String("Pusher-v0".into()),
            "task the state sources run (it gives the observation layout)",
        ),
        ParamDecl::fixed(
            "body",
            String("pusher_bot".into()),
            "robot body the state sources run",
        ),
        ParamDecl::fixed("seed", Integer(0), "run seed").at_least_int(0),
        ParamDecl::fixed(
            "params_file",
            String(std::string::String::new()),
            "TOML hyper-parameters, as `softmanip train --params` (n_steps, beta, obs_warmup_steps, method settings)",
        ),
        ParamDecl::fixed(
            "set",
            StringArray(vec![]),
            "KEY=VALUE hyper-parameter overrides, as `softmanip train --set`",
        ),
        ParamDecl::fixed(
            "envs",
            StringArray(vec![std::string::String::new()]),
            "state source namespaces, in environment order ('' = this node's namespace)",
        ),
    ]
}

/// The values of [`run_parameters`] in a started node.
pub struct RunParameters {
    pub task: String,
    pub body: String,
    pub seed: u64,
    /// None when `params_file` is empty.
    pub params_file: Option<PathBuf>,
    pub overrides: Vec<String>,
    /// At least one.
    pub envs: Vec<String>,
}

impl RunParameters {
    pub fn read(node: &RosNode) -> Result<Self> {
        let params_file = node.string("params_file")?;
        let envs = node.strings("envs")?;
        if envs.is_empty() {
            bail!("parameter envs is empty: name at least one state source's namespace ('' is this node's)");
        }
        Ok(RunParameters {
            task: node.string("task")?,
            body: node.string("body")?,
            seed: node.uint("seed")?,
            params_file: (!params_file.is_empty()).then(|| PathBuf::from(params_file)),
            overrides: node.strings("set")?,
            envs,
        })
    }
}
