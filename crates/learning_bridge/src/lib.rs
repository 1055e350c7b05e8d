//! The learning libraries (intrinsic rewards, the trainer) over a state source's topics, with no
//! ROS in it: the node shells in `nodes/intrinsic_reward/node` and `nodes/ppo_agent/node` hold
//! the parameters, topics and QoS, and call this for everything else.
//!
//! - [`engine`]: the intrinsic-reward node's engine: each environment's states, commands and
//!   outcomes paired by step and fed to the run's module exactly as the in-process trainer feeds it.
//! - [`remote_intrinsic`]: the agent's view of that node, a module whose bonuses are the node's
//!   `reward/intrinsic` messages.
//! - [`start`]: the trainer over DDS environments, fresh or resumed, with either kind of bonus.
//! - [`bag_rewards`]: `softmanip bag rewards`, the engine over a recorded bag.

pub mod bag_rewards;
pub mod engine;
pub mod remote_intrinsic;
pub mod start;

pub use bag_rewards::{run_bag_rewards, RewardsArgs};
pub use engine::{ActionStall, IntrinsicEngine, RolloutResult, StepBonus};
pub use remote_intrinsic::RemoteIntrinsic;
pub use start::{start_trainer, RemoteBonuses};
