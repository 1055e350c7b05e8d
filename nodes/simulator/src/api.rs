//! The environment interface the learners program against.
//!
//! It is Gymnasium-shaped (`reset(seed) -> obs`, `step(action) -> outcome`) and says which part of the
//! observation is the robot's and which the object's, because the decomposed intrinsic reward needs that
//! split and must not know which task it runs on. Another state source (a real robot's perception,
//! another simulator) can implement the same trait.

use std::ops::Range;

use crate::SimError;

/// One named block of the observation vector.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct ObsField {
    pub name: &'static str,
    pub range: Range<usize>,
}

/// Which entries of the observation describe the robot and which the manipulated object.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct ObsLayout {
    pub dim: usize,
    pub robot: Vec<ObsField>,
    pub object: Vec<ObsField>,
}

impl ObsLayout {
    /// Observation indices of the robot part, in field order.
    pub fn robot_indices(&self) -> Vec<usize> {
        self.robot.iter().flat_map(|f| f.range.clone()).collect()
    }

    /// Observation indices of the object part, in field order.
    pub fn object_indices(&self) -> Vec<usize> {
        self.object.iter().flat_map(|f| f.range.clone()).collect()
    }
}

/// Extra facts about a step that are not part of the Gymnasium tuple's first four entries.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct StepInfo {
    /// Steps taken in this episode, this one included.
    pub episode_step: usize,
    /// The robot self-collision test fired; the reward already carries the −3 penalty.
    pub unstable: bool,
    /// The task's success condition fired; the reward already carries the +1 bonus.
    pub success: bool,
}

/// What `step` returns: Gymnasium's `(obs, reward, terminated, truncated, info)`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StepOutcome {
    pub obs: Vec<f64>,
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
    pub info: StepInfo,
}

/// A Gymnasium-like episodic environment with a continuous box action space.
pub trait Environment {
    /// Observation layout, including the robot/object split.
    fn obs_layout(&self) -> &ObsLayout;
    /// Number of action entries (one per actuator).
    fn action_dim(&self) -> usize;
    /// Bounds every action entry is clipped to before use.
    fn action_bounds(&self) -> (f64, f64);
    /// Episode length after which `truncated` is set.
    fn max_episode_steps(&self) -> usize;
    /// Starts a new episode. `Some(seed)` reseeds the environment's random source; `None` continues it.
    fn reset(&mut self, seed: Option<u64>) -> Vec<f64>;
    /// Advances one step. Rejects an action of the wrong length or with a non-finite entry.
    fn step(&mut self, action: &[f64]) -> Result<StepOutcome, SimError>;
    /// The learner's own sample behind the next `step`'s action, before it was mapped and clipped
    /// to the bounds (what SB3's rollout buffer keeps and intrinsic rewards learn from). A local
    /// environment ignores it; a remote one publishes it beside the command.
    fn policy_action(&mut self, _sample: &[f32]) {}
}

/// Maps a policy action in [−1, 1] (clipped first) linearly onto the environment's bounds.
#[inline]
pub fn to_env_action(a: f32, (low, high): (f64, f64)) -> f64 {
    let a = (a as f64).clamp(-1.0, 1.0);
    low + (a + 1.0) * 0.5 * (high - low)
}

/// The policy-space action in [−1, 1] that [`to_env_action`] maps onto `target`: the
/// clipped policy action, which is what a commanded target tells about it.
#[inline]
pub fn from_env_action(target: f64, (low, high): (f64, f64)) -> f32 {
    if high > low {
        (2.0 * (target - low) / (high - low) - 1.0).clamp(-1.0, 1.0) as f32
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commanded_targets_map_back_to_policy_actions() {
        let bounds = (0.6, 1.6);
        for a in [-1.0f32, -0.25, 0.0, 0.5, 1.0] {
            assert!((from_env_action(to_env_action(a, bounds), bounds) - a).abs() < 1e-6);
        }
        assert_eq!(from_env_action(to_env_action(3.0, bounds), bounds), 1.0);
    }
}
