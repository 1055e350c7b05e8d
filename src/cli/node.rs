//! `softmanip node EXEC`: runs one node of the suite, as `ros2 run` would, from its crate under
//! `nodes/`.

use anyhow::{bail, Result};
use clap::Args;

/// The executables `softmanip node` runs, as a launch file's `exec:` names them.
pub const EXECUTABLES: [&str; 4] = ["simulator", "intrinsic_reward", "ppo_agent", "recorder"];

/// `softmanip node EXEC [--ros-args ...]`
#[derive(Debug, Clone, Args)]
pub struct NodeArgs {
    /// simulator, intrinsic_reward, ppo_agent or recorder.
    pub exec: String,
    /// The node's arguments, including `--ros-args -r __ns:=/env0 -p seed:=1 --params-file F`.
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    pub args: Vec<String>,
}

pub fn run(args: NodeArgs) -> Result<()> {
    match args.exec.as_str() {
        "simulator" => softmanip_simulator_node::run(&args.args),
        #[cfg(feature = "learning")]
        "intrinsic_reward" => softmanip_intrinsic_node::run(&args.args),
        #[cfg(feature = "learning")]
        "ppo_agent" => softmanip_agent_node::run(&args.args),
        #[cfg(not(feature = "learning"))]
        "intrinsic_reward" | "ppo_agent" => bail!(
            "node {} needs the learning nodes: this softmanip was built without feature `learning` (libtorch)",
            args.exec
        ),
        "recorder" => softmanip_recorder_node::recorder::run(&args.args),
        other => bail!("unknown node executable {other:?} (expected one of {EXECUTABLES:?})"),
    }
}
