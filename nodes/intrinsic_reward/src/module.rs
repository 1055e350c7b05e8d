//! The interface every intrinsic-reward module implements, in RLeXplore's shape: watch every step,
//! compute the bonuses of a whole rollout, update on it.

use anyhow::{bail, ensure, Result};
use tch::Tensor;

use crate::net::TensorMap;

/// One vectorised environment step, as a module's `watch` sees it. Arrays are row-major, one row per
/// environment; `next_obs` is the state the step reached (the final state of an episode that ended,
/// not the reset state that follows it).
#[derive(Debug, Clone, Copy)]
pub struct Transition<'a> {
    pub obs: &'a [f32],
    pub actions: &'a [f32],
    pub rewards: &'a [f32],
    pub dones: &'a [bool],
    pub next_obs: &'a [f32],
}

/// A whole rollout, `len` transitions stored in the order they happened: time-major with the
/// `n_envs` environments interleaved (entry `t * n_envs + e`), same conventions as [`Transition`].
/// `actions` are the policy's raw actions (before clipping to the action bounds).
#[derive(Debug, Clone, Copy)]
pub struct Rollout<'a> {
    pub obs: &'a [f32],
    pub actions: &'a [f32],
    pub next_obs: &'a [f32],
    pub dones: &'a [bool],
    pub obs_dim: usize,
    pub action_dim: usize,
    pub n_envs: usize,
    pub len: usize,
}

impl Rollout<'_> {
    pub fn check(&self) -> Result<()> {
        ensure!(
            self.obs.len() == self.len * self.obs_dim
                && self.next_obs.len() == self.len * self.obs_dim
                && self.actions.len() == self.len * self.action_dim
                && self.dones.len() == self.len,
            "rollout arrays do not match {} transitions",
            self.len
        );
        ensure!(
            self.n_envs > 0 && self.len.is_multiple_of(self.n_envs),
            "a rollout of {} transitions is not a whole number of steps of {} environments",
            self.len,
            self.n_envs
        );
        ensure!(
            self.obs
                .iter()
                .chain(self.next_obs)
                .chain(self.actions)
                .all(|x| x.is_finite()),
            "rollout holds a non-finite observation or action"
        );
        Ok(())
    }

    /// Indices of environment `env`'s transitions, in time order.
    pub fn env_indices(&self, env: usize) -> impl Iterator<Item = usize> + '_ {
        (env..self.len).step_by(self.n_envs)
    }
}

/// The bonus of each transition of a rollout and per-component means for logging.
#[derive(Debug, Clone, PartialEq)]
pub struct Bonus {
    /// What the trainer adds to each transition (already weighted by β·(1 − κ)^k and any λ).
    pub total: Vec<f32>,
    /// (name, mean over the rollout), e.g. `robot`, `object`, `total`.
    pub components: Vec<(String, f64)>,
    /// (name, value of each transition) of the named parts, e.g. decomposed RND's `robot` and
    /// `object` bonuses before λ (for publishing them per step); empty for single-part modules.
    pub parts: Vec<(String, Vec<f32>)>,
}

impl Bonus {
    /// A single-part bonus: `total` is the weighted bonus, logged as `total`.
    pub fn single(total: Vec<f32>) -> Result<Self> {
        ensure!(
            total.iter().all(|x| x.is_finite()),
            "intrinsic reward is not finite"
        );
        let components = vec![("total".to_string(), mean(&total))];
        Ok(Bonus {
            total,
            components,
            parts: Vec::new(),
        })
    }
}

pub(crate) fn mean(v: &[f32]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64
    }
}

/// An intrinsic-reward module. The trainer calls, per run: `warmup` once (when the module
/// `wants_warmup`), then per rollout: `watch` after every vectorised step, `compute` once at the
/// rollout's end, then `update` (both before the PPO update, as RLeXplore's `compute` does). PPO
/// only ever sees the bonus, so a new module plugs in without touching it.
pub trait IntrinsicReward {
    /// Short name used in logs.
    fn name(&self) -> &str;
    /// Whether the module normalises observations with running statistics that RLeXplore warms up
    /// with random-action steps before training.
    fn wants_warmup(&self) -> bool {
        false
    }
    /// Whether `watch`/`compute`/`update` read the actions (then a remote module needs the policy's
    /// raw samples, not the clipped commands, to match the in-process run).
    fn uses_actions(&self) -> bool {
        false
    }
    /// Seeds the observation statistics with the warm-up's transitions.
    fn warmup(&mut self, _rollout: &Rollout<'_>) -> Result<()> {
        Ok(())
    }
    /// Called after each vectorised step.
    fn watch(&mut self, _step: &Transition<'_>) -> Result<()> {
        Ok(())
    }
    /// Bonuses for every transition of the rollout (also updates normalisation statistics).
    fn compute(&mut self, rollout: &Rollout<'_>) -> Result<Bonus>;
    /// Trains the module on the rollout; returns (name, value) training metrics.
    fn update(&mut self, rollout: &Rollout<'_>) -> Result<Vec<(String, f64)>>;
    /// Changes the weight of a named part at run time (decomposed RND's `robot` / `object` λ).
    fn set_weight(&mut self, part: &str, _weight: f64) -> Result<()> {
        bail!("{} has no weight named {part:?}", self.name())
    }
    /// The current weight of each named part.
    fn weights(&self) -> Vec<(String, f64)> {
        Vec::new()
    }
    /// Checkpoint: tensors go to `out`, everything else into the returned JSON.
    fn export(&self, out: &mut Vec<(String, Tensor)>) -> Result<serde_json::Value>;
    /// Restores what `export` wrote.
    fn import(&mut self, tensors: &TensorMap, state: serde_json::Value) -> Result<()>;
    /// All parameters finite (checked by the trainer's NaN guard).
    fn is_finite(&self) -> bool;
}
