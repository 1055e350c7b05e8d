//! What defines a run, for every crate that starts, resumes, serves or reads one: the method
//! ([`Method`]), every hyper-parameter in one struct ([`Params`], SB3's PPO defaults and the
//! paper's intrinsic weights), [`RunConfig`] as `config.json` holds it, the names of a run
//! folder's files, its [`checkpoint`] format, and [`build_intrinsic`], the run's intrinsic-reward
//! module as both the trainer and the intrinsic-reward node build it. No training here: that is
//! `softmanip_ppo`.

pub mod checkpoint;
mod config;
mod method;
mod params;

pub use checkpoint::RunIdentity;
pub use config::{
    build_intrinsic, is_timing_metric, metrics_without_timing, RunConfig, CHECKPOINT_DIR,
    CONFIG_FILE, CURVE_FILE, METRICS_FILE,
};
pub use method::Method;
pub use params::{IntrinsicIntegration, Params};
