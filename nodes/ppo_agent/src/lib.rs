//! PPO with the Stable-Baselines3 defaults (the actor-critic's forward and backward passes in
//! plain Rust, [`mlp`]; tch only for checkpoints), the in-process trainer that couples it to
//! environments and an intrinsic-reward module (paper Algorithm 1), and evaluation.
//!
//! The root binary wires [`cli::TrainArgs`]/[`cli::run_train`] and [`cli::EvalArgs`]/[`cli::run_eval`]
//! as its `train` and `eval` subcommands.

pub mod buffer;
pub mod checkpoint;
pub mod cli;
pub mod eval;
pub mod mlp;
pub mod plot;
pub mod policy;
pub mod ppo;
pub mod tensorboard;
pub mod toy;
pub mod trainer;

#[cfg(test)]
mod tests;

pub use checkpoint::{load_policy, ResumeEpisodes};
pub use cli::{evaluate_run, run_eval, run_train, EvalArgs, TrainArgs};
pub use eval::{evaluate, ActionChoice, EvalResult};
pub use softmanip_run::RunIdentity;
pub use trainer::{RunSummary, Trainer};
