//! softmanip-sim: an EvoGym 2.0.0-compatible 2-D voxel soft-body simulator and its five manipulation
//! tasks (Pusher, Carrier, Lifter, Catcher, Thrower). Plain Rust: no ROS, no libtorch.
//!
//! Layers, bottom up: [`body`] (voxel matrices), [`world`] (task scenes), [`physics`] (mass-spring
//! model, contacts), [`task`] (observations, rewards, termination) and [`env`](mod@env) (the Gymnasium-like API).

pub mod api;
pub mod body;
pub mod digest;
pub mod env;
mod error;
pub mod gait;
pub mod measure;
pub mod physics;
pub mod task;
pub mod world;

#[cfg(test)]
mod tests;

pub use api::{
    from_env_action, to_env_action, Environment, ObsField, ObsLayout, StepInfo, StepOutcome,
};
pub use body::{paper_body, Body, Voxel, SHIPPED_BODIES};
pub use env::{make, BodyState, Env, ACTION_HIGH, ACTION_LOW};
pub use error::SimError;
pub use task::{Task, TASK_NAMES};
