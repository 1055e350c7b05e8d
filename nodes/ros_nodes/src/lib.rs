//! The softmanip ROS 2 nodes, each a thin shell over a library: the simulator
//! (`softmanip_sim`), the intrinsic reward (`softmanip_intrinsic`), the PPO agent
//! (`softmanip_ppo`'s trainer over DDS environments), the recorder and the bag player
//! (`softmanip_recorder`), and the runner of ROS 2 YAML launch files.
//!
//! The root binary exposes them as `softmanip node EXEC`, `softmanip launch FILE`,
//! `softmanip bag play|rewards` and `softmanip bench lockstep`.

pub mod agent;
pub mod bench;
pub mod common;
pub mod intrinsic;
pub mod launch;
pub mod markers;
pub mod player;
pub mod recorder;
pub mod remote_intrinsic;
pub mod rewards;
pub mod simulator;

use anyhow::{bail, Result};
use clap::Args;

pub use bench::{run_bench_lockstep, LockstepBenchArgs, LockstepReport};
pub use launch::{run_launch, LaunchArgs};
pub use player::{run_bag_play, PlayArgs};
pub use rewards::{run_bag_rewards, RewardsArgs};
/// The message types, for tests and tools that link this crate.
pub use softmanip_msgs as msgs;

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

pub fn run_node(args: NodeArgs) -> Result<()> {
    match args.exec.as_str() {
        "simulator" => simulator::run(&args.args),
        "intrinsic_reward" => intrinsic::run(&args.args),
        "ppo_agent" => agent::run(&args.args),
        "recorder" => recorder::run(&args.args),
        other => bail!("unknown node executable {other:?} (expected one of {EXECUTABLES:?})"),
    }
}
