//! Intrinsic-reward modules for exploration behind one interface ([`IntrinsicReward`]: watch per
//! step, compute per rollout, update), built as the RLeXplore toolkit the paper used builds them:
//! the paper's decomposed RND (`λr·RND(robot) + λo·RND(object)`), whole-state RND, E3B,
//! pseudo-counts, disagreement and NGU. Each module scales its raw bonus the same way
//! ([`scale`]): divided by the running std of raw bonuses, times β·(1 − κ)^k.
//!
//! Also home of the small toolkit the PPO crate shares (orthogonal initialisation, checkpoint
//! tensor I/O, running statistics), so both learners initialise and checkpoint the
//! same way; the tch MLPs and the flat-buffer Adam here serve the intrinsic-reward networks.

pub mod decomposed;
pub mod disagreement;
pub mod e3b;
pub mod factory;
pub mod feed;
pub mod inverse_dynamics;
pub mod module;
pub mod net;
pub mod ngu;
pub mod pseudo_counts;
pub mod rnd;
pub mod scale;
pub mod stats;

pub use decomposed::WeightedRnd;
pub use disagreement::{Disagreement, DisagreementConfig};
pub use e3b::{E3b, E3bConfig};
pub use factory::{build_module, IntrinsicMethod, IntrinsicParams, ModuleShape};
pub use module::{Bonus, IntrinsicReward, Rollout, Transition};
pub use ngu::{Ngu, NguConfig};
pub use pseudo_counts::{PseudoCounts, PseudoCountsConfig};
pub use rnd::{Rnd, RndConfig, RndStats};
pub use scale::{BonusScale, Coefficient};
pub use stats::RunningMeanStd;
