//! PPO on tch with the Stable-Baselines3 defaults, the in-process trainer that couples it to
//! environments and an intrinsic-reward module, and evaluation.

pub mod buffer;
pub mod params;
pub mod policy;
pub mod ppo;

pub use params::Params;
