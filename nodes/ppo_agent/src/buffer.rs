//! The rollout buffer and generalised advantage estimation.
//!
//! Everything is stored time-major: entry `t * n_envs + e` is environment `e` at step `t`.

use anyhow::{ensure, Result};

/// One rollout of `n_steps × n_envs` transitions.
#[derive(Debug, Clone, Default)]
pub struct RolloutBuffer {
    pub n_steps: usize,
    pub n_envs: usize,
    pub obs_dim: usize,
    pub action_dim: usize,
    /// Observation each action was taken in.
    pub obs: Vec<f32>,
    /// Sampled actions before clipping (the policy's own space, where log-probabilities live).
    pub actions: Vec<f32>,
    /// The state each step reached: the final state when the episode ended there.
    pub next_obs: Vec<f32>,
    /// Extrinsic reward of each step.
    pub extrinsic: Vec<f32>,
    /// γ·V(final state) of steps cut by the time limit, added to the reward (SB3's bootstrap).
    pub truncation_bootstrap: Vec<f32>,
    /// Whether `obs` is the first observation of an episode.
    pub episode_starts: Vec<bool>,
    /// Whether the episode ended at this step (terminated or truncated).
    pub dones: Vec<bool>,
    pub values: Vec<f32>,
    pub log_probs: Vec<f32>,
}

impl RolloutBuffer {
    pub fn new(n_steps: usize, n_envs: usize, obs_dim: usize, action_dim: usize) -> Self {
        let len = n_steps * n_envs;
        RolloutBuffer {
            n_steps,
            n_envs,
            obs_dim,
            action_dim,
            obs: Vec::with_capacity(len * obs_dim),
            actions: Vec::with_capacity(len * action_dim),
            next_obs: Vec::with_capacity(len * obs_dim),
            extrinsic: Vec::with_capacity(len),
            truncation_bootstrap: Vec::with_capacity(len),
            episode_starts: Vec::with_capacity(len),
            dones: Vec::with_capacity(len),
            values: Vec::with_capacity(len),
            log_probs: Vec::with_capacity(len),
        }
    }

    pub fn len(&self) -> usize {
        self.values.len()
    }

    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    pub fn is_full(&self) -> bool {
        self.len() == self.n_steps * self.n_envs
    }

    pub fn clear(&mut self) {
        self.obs.clear();
        self.actions.clear();
        self.next_obs.clear();
        self.extrinsic.clear();
        self.truncation_bootstrap.clear();
        self.episode_starts.clear();
        self.dones.clear();
        self.values.clear();
        self.log_probs.clear();
    }
}

/// GAE(γ, λ) advantages and the value targets `advantage + value`, as SB3 computes them.
///
/// `rewards`, `values` and `episode_starts` are time-major `[n_steps × n_envs]`; `last_values` is
/// V of the observation after the rollout and `last_episode_starts` says whether that observation
/// begins a new episode (then nothing is bootstrapped across the boundary).
pub fn compute_gae(
    rewards: &[f32],
    values: &[f32],
    episode_starts: &[bool],
    last_values: &[f32],
    last_episode_starts: &[bool],
    gamma: f64,
    lambda: f64,
) -> Result<(Vec<f32>, Vec<f32>)> {
    let n_envs = last_values.len();
    ensure!(
        n_envs > 0 && last_episode_starts.len() == n_envs,
        "GAE needs one last value per environment"
    );
    let len = rewards.len();
    ensure!(
        values.len() == len && episode_starts.len() == len && len.is_multiple_of(n_envs),
        "GAE inputs have inconsistent lengths"
    );
    let n_steps = len / n_envs;
    let mut advantages = vec![0f32; len];
    for e in 0..n_envs {
        let mut running = 0.0f64;
        for t in (0..n_steps).rev() {
            let i = t * n_envs + e;
            let (next_value, next_non_terminal) = if t + 1 == n_steps {
                (
                    last_values[e] as f64,
                    if last_episode_starts[e] { 0.0 } else { 1.0 },
                )
            } else {
                let j = i + n_envs;
                (values[j] as f64, if episode_starts[j] { 0.0 } else { 1.0 })
            };
            let delta =
                rewards[i] as f64 + gamma * next_value * next_non_terminal - values[i] as f64;
            running = delta + gamma * lambda * next_non_terminal * running;
            advantages[i] = running as f32;
        }
    }
    let returns = advantages.iter().zip(values).map(|(a, v)| a + v).collect();
    Ok((advantages, returns))
}

/// 1 − Var(returns − values) / Var(returns): 1 is a perfect value function, ≤ 0 no better than a
/// constant. NaN when the returns have no variance, as in SB3.
pub fn explained_variance(values: &[f32], returns: &[f32]) -> f64 {
    let var = |xs: &mut dyn Iterator<Item = f64>| {
        let v: Vec<f64> = xs.collect();
        let n = v.len().max(1) as f64;
        let mean = v.iter().sum::<f64>() / n;
        v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n
    };
    let var_returns = var(&mut returns.iter().map(|&r| r as f64));
    if var_returns == 0.0 {
        return f64::NAN;
    }
    let var_residual = var(&mut returns.iter().zip(values).map(|(&r, &v)| (r - v) as f64));
    1.0 - var_residual / var_returns
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reference: per environment, cut the stream into episode segments and sum (γλ)^k δ_{t+k} over
    /// the rest of the segment, with δ bootstrapping V(next) only inside an episode.
    fn reference_gae(
        rewards: &[f32],
        values: &[f32],
        starts: &[bool],
        last_values: &[f32],
        last_starts: &[bool],
        gamma: f64,
        lambda: f64,
    ) -> Vec<f64> {
        let n_envs = last_values.len();
        let n_steps = rewards.len() / n_envs;
        let mut out = vec![0.0; rewards.len()];
        for e in 0..n_envs {
            let at = |t: usize| t * n_envs + e;
            let delta = |t: usize| {
                let ends = if t + 1 == n_steps {
                    last_starts[e]
                } else {
                    starts[at(t + 1)]
                };
                let next = if ends {
                    0.0
                } else if t + 1 == n_steps {
                    last_values[e] as f64
                } else {
                    values[at(t + 1)] as f64
                };
                (
                    rewards[at(t)] as f64 + gamma * next - values[at(t)] as f64,
                    ends,
                )
            };
            for t in 0..n_steps {
                let mut sum = 0.0;
                let mut weight = 1.0;
                for k in t..n_steps {
                    let (d, ends) = delta(k);
                    sum += weight * d;
                    if ends {
                        break;
                    }
                    weight *= gamma * lambda;
                }
                out[at(t)] = sum;
            }
        }
        out
    }

    #[test]
    fn gae_matches_reference_across_episode_boundaries() {
        let n_envs = 2;
        let n_steps = 7;
        let rewards: Vec<f32> = (0..n_steps * n_envs)
            .map(|i| ((i * 7 % 5) as f32) - 1.5)
            .collect();
        let values: Vec<f32> = (0..n_steps * n_envs)
            .map(|i| (i as f32 * 0.3).sin())
            .collect();
        let mut starts = vec![false; n_steps * n_envs];
        starts[0] = true;
        starts[1] = true;
        starts[3 * n_envs] = true; // env 0 resets at t = 3
        starts[5 * n_envs + 1] = true; // env 1 resets at t = 5
        let last_values = [0.7f32, -0.2];
        let last_starts = [false, true];
        let (adv, ret) = compute_gae(
            &rewards,
            &values,
            &starts,
            &last_values,
            &last_starts,
            0.99,
            0.95,
        )
        .unwrap();
        let want = reference_gae(
            &rewards,
            &values,
            &starts,
            &last_values,
            &last_starts,
            0.99,
            0.95,
        );
        for i in 0..adv.len() {
            assert!(
                (adv[i] as f64 - want[i]).abs() < 1e-5,
                "{i}: {} vs {}",
                adv[i],
                want[i]
            );
            assert!((ret[i] - adv[i] - values[i]).abs() < 1e-6);
        }
        // λ = 1, γ = 1, zero values: the advantage is the undiscounted reward-to-go of the episode.
        let zeros = vec![0f32; rewards.len()];
        let (adv, _) = compute_gae(
            &rewards,
            &zeros,
            &starts,
            &[0.0, 0.0],
            &last_starts,
            1.0,
            1.0,
        )
        .unwrap();
        let env0_first_episode: f32 = (0..3).map(|t| rewards[t * n_envs]).sum();
        assert!((adv[0] - env0_first_episode).abs() < 1e-5);
        assert!(compute_gae(
            &rewards,
            &values[1..],
            &starts,
            &last_values,
            &last_starts,
            0.9,
            0.9
        )
        .is_err());
    }

    #[test]
    fn explained_variance_of_perfect_and_constant_predictions() {
        let returns = [1.0f32, 2.0, 3.0, 4.0];
        assert!((explained_variance(&returns, &returns) - 1.0).abs() < 1e-12);
        assert!(explained_variance(&[2.5; 4], &returns).abs() < 1e-12);
        assert!(explained_variance(&[0.0; 4], &[1.0; 4]).is_nan());
    }
}
