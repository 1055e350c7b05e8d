//! The softmanip ROS 2 nodes, each a thin shell over a library: the simulator
//! (`softmanip_sim`), the intrinsic reward (`softmanip_intrinsic`), the PPO agent
//! (`softmanip_ppo`'s trainer over DDS environments), the recorder and the bag player
//! (`softmanip_recorder`), and the runner of ROS 2 YAML launch files.
//!
//! The root binary exposes them as `softmanip node EXEC`, `softmanip launch FILE`,
//! `softmanip bag play|rewards` and `softmanip bench lockstep`.
//!
//! Feature `learning` (default) adds the nodes that link libtorch: the agent, the intrinsic-reward
//! node and `bag rewards`. Without it the simulator, recorder, player, launch runner and lockstep
//! benchmark need no libtorch.

#[cfg(feature = "learning")]
pub mod agent;
pub mod bench;
pub mod common;
pub mod dds_env;
#[cfg(feature = "learning")]
pub mod intrinsic;
pub mod launch;
pub mod markers;
pub mod player;
pub mod recorder;
#[cfg(feature = "learning")]
pub mod remote_intrinsic;
#[cfg(feature = "learning")]
pub mod rewards;
pub mod simulator;

use anyhow::{bail, Result};
use clap::Args;

pub use bench::{run_bench_lockstep, LockstepBenchArgs, LockstepReport};
pub use launch::{run_launch, LaunchArgs};
pub use player::{run_bag_play, PlayArgs};
#[cfg(feature = "learning")]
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
        #[cfg(feature = "learning")]
        "intrinsic_reward" => intrinsic::run(&args.args),
        #[cfg(feature = "learning")]
        "ppo_agent" => agent::run(&args.args),
        #[cfg(not(feature = "learning"))]
        "intrinsic_reward" | "ppo_agent" => bail!(
            "node {} needs the learning nodes: this softmanip was built without feature `learning` (libtorch)",
            args.exec
        ),
        "recorder" => recorder::run(&args.args),
        other => bail!("unknown node executable {other:?} (expected one of {EXECUTABLES:?})"),
    }
}

#[cfg(all(test, feature = "learning"))]
mod tests {
    /// The simulator node resets with ros_support's copy of the trainer's seed rule.
    #[test]
    fn reset_seeds_agree_with_the_trainer() {
        for (seed, env, episode) in [(0, 0, 0), (3, 1, 7), (u64::MAX, 5, 1 << 40)] {
            assert_eq!(
                softmanip_ros::seeds::reset_seed(seed, env, episode),
                softmanip_ppo::trainer::reset_seed(seed, env, episode)
            );
            assert_eq!(
                softmanip_ros::seeds::derive_seed(seed, episode),
                softmanip_intrinsic::rng::derive_seed(seed, episode)
            );
        }
    }
}
