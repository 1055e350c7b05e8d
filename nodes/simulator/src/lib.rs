//! softmanip-sim: an EvoGym 2.0.0-compatible 2-D voxel soft-body simulator and its five manipulation
//! tasks (Pusher, Carrier, Lifter, Catcher, Thrower). Plain Rust: no ROS, no libtorch.
//!
//! Layers, bottom up: [`body`] (voxel matrices), [`world`] (task scenes), [`physics`] (mass-spring
//! model, contacts), [`task`] (observations, rewards, termination) and [`env`] (the Gymnasium-like API).

pub mod api;
mod error;

pub use api::{Environment, ObsField, ObsLayout, StepInfo, StepOutcome};
pub use error::SimError;
