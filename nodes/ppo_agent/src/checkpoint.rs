//! What the trainer checkpoints beyond the weights (its RNG, episode bookkeeping, the module's
//! state), how a resumed run continues its episodes, and loading a run's policy for evaluation.
//! The folder format (manifest, digests, the swap) is `softmanip_run::checkpoint`'s.

use std::path::{Path, PathBuf};

use anyhow::{bail, ensure, Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use softmanip_run::checkpoint::{self as format, read_verified};
use softmanip_run::{RunConfig, RunIdentity, CHECKPOINT_DIR};
use softmanip_seeds::Rng;

use crate::policy::ActorCritic;

#[derive(Serialize, Deserialize)]
pub(crate) struct EnvSnapshot {
    pub(crate) episode_index: u64,
    pub(crate) episode_return: f64,
    pub(crate) episode_length: usize,
    pub(crate) episode_start: bool,
    pub(crate) episode_actions: Vec<f64>,
    pub(crate) obs: Vec<f64>,
}

#[derive(Serialize, Deserialize)]
pub(crate) struct CheckpointState {
    pub(crate) version: u32,
    pub(crate) global_step: u64,
    pub(crate) updates: u64,
    pub(crate) episodes: u64,
    pub(crate) rng: Rng,
    pub(crate) recent_returns: Vec<f64>,
    pub(crate) envs: Vec<EnvSnapshot>,
    pub(crate) intrinsic: Option<Value>,
}

/// How a resumed run continues the episode that was in progress at the checkpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResumeEpisodes {
    /// Reset with the episode's seed and replay its actions, so the run continues exactly as if
    /// it had not stopped. Needs an environment that reproduces itself (the simulator).
    Replay,
    /// Start the next episode instead; the interrupted one is dropped. For state sources that
    /// cannot be replayed (a real robot, a remote simulator).
    Restart,
}

/// The run's checkpoint folder, or the previous one if a crash interrupted the swap.
pub(crate) fn checkpoint_dir(run: &Path) -> Result<PathBuf> {
    if let Some(dir) = format::find(&run.join(CHECKPOINT_DIR)) {
        return Ok(dir);
    }
    bail!(
        "{} has no checkpoint yet (the run stopped before its first update finished); run the same \
         train command without --resume to start it afresh",
        run.display()
    )
}

/// Loads only the policy of a run's checkpoint (for evaluation).
pub fn load_policy(
    run: &Path,
    config: &RunConfig,
    obs_dim: usize,
    action_dim: usize,
) -> Result<ActorCritic> {
    load_policy_from(&checkpoint_dir(run)?, config, obs_dim, action_dim)
}

/// Loads the policy of a given checkpoint folder (a run's `checkpoint/` or a copy of one),
/// verified against its manifest and the run's identity.
pub fn load_policy_from(
    checkpoint: &Path,
    config: &RunConfig,
    obs_dim: usize,
    action_dim: usize,
) -> Result<ActorCritic> {
    let identity = RunIdentity::of(config, obs_dim, action_dim);
    let (tensors, _) = read_verified(checkpoint, &identity)?;
    let mut model = ActorCritic::new(
        obs_dim,
        action_dim,
        &config.params,
        config.method.uses_sde(),
        &mut Rng::new(0),
    )?;
    model
        .load_variables("model", &tensors)
        .context("the checkpoint does not fit this task's observation and action sizes")?;
    ensure!(
        model.is_finite(),
        "the checkpointed policy has non-finite parameters"
    );
    Ok(model)
}
