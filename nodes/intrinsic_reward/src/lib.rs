//! Intrinsic-reward modules for exploration: random network distillation (RND) and the paper's
//! decomposed RND, which computes separate bonuses on the robot's and on the object's part of the
//! state and combines them as `β · (λr · ir + λo · io)`.
//!
//! Also home of the small tch toolkit the PPO crate shares (orthogonal MLPs, checkpointable Adam,
//! seeded RNG, running statistics), so both learners initialise and checkpoint the same way.

pub mod module;
pub mod net;
pub mod rnd;
pub mod rng;
pub mod stats;

pub use module::{Bonus, IntrinsicReward, Rollout, Transition, WeightedRnd};
pub use rnd::{Rnd, RndConfig, RndStats};
pub use rng::Rng;
pub use stats::RunningMeanStd;
