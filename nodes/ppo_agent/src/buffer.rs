//! The rollout buffer and generalised advantage estimation.
//!
//! Everything is stored time-major: entry `t * n_envs + e` is environment `e` at step `t`.

use anyhow::{ensure, Result};

use softmanip_run::{IntrinsicIntegration, Params};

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

/// Advantages and value targets of a rollout with the intrinsic `bonus` of each step applied as
/// `params.intrinsic_integration` says: `Reward` adds it to the reward before GAE; `Advantage` (the
/// paper's stack) runs GAE on the extrinsic reward (with the truncation bootstrap) and then adds each
/// step's bonus once, undiscounted, to its advantage and its value target.
pub fn advantages_and_returns(
    buffer: &RolloutBuffer,
    bonus: &[f32],
    last_values: &[f32],
    last_episode_starts: &[bool],
    params: &Params,
) -> Result<(Vec<f32>, Vec<f32>)> {
    ensure!(
        bonus.len() == buffer.len(),
        "{} bonuses for a rollout of {} steps",
        bonus.len(),
        buffer.len()
    );
    let extrinsic = buffer
        .extrinsic
        .iter()
        .zip(&buffer.truncation_bootstrap)
        .map(|(r, b)| r + b);
    let rewards: Vec<f32> = match params.intrinsic_integration {
        IntrinsicIntegration::Reward => extrinsic.zip(bonus).map(|(r, b)| r + b).collect(),
        IntrinsicIntegration::Advantage => extrinsic.collect(),
    };
    let (mut advantages, mut returns) = compute_gae(
        &rewards,
        &buffer.values,
        &buffer.episode_starts,
        last_values,
        last_episode_starts,
        params.gamma,
        params.gae_lambda,
    )?;
    if params.intrinsic_integration == IntrinsicIntegration::Advantage {
        for ((a, r), b) in advantages.iter_mut().zip(returns.iter_mut()).zip(bonus) {
            *a += b;
            *r += b;
        }
    }
    Ok((advantages, returns))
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

    /// Four steps of one environment: an episode cut by the time limit after step 1 (its reward
    /// carries the bootstrap γ·V(final) = 0.5 · 0.8), a new episode from step 2. γ = λ = 0.5.
    fn boundary_rollout() -> RolloutBuffer {
        let mut b = RolloutBuffer::new(4, 1, 1, 1);
        b.extrinsic = vec![1.0, 2.0, 3.0, 4.0];
        b.truncation_bootstrap = vec![0.0, 0.4, 0.0, 0.0];
        b.values = vec![0.5, 1.0, 1.5, 2.0];
        b.episode_starts = vec![true, false, true, false];
        b
    }

    fn close(got: &[f32], want: &[f32]) {
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-6, "{got:?} vs {want:?}");
        }
    }

    #[test]
    fn both_integrations_match_hand_computed_gae() {
        let buffer = boundary_rollout();
        let bonus = [0.1f32, 0.2, 0.3, 0.4];
        let mut params = Params {
            gamma: 0.5,
            gae_lambda: 0.5,
            ..Params::default()
        };
        // Advantage (default): GAE on r + bootstrap = [1, 2.4, 3, 4] gives A = [1.35, 1.4, 3.375,
        // 3.5]; then each step's bonus is added once to A and to the return A + V.
        let (a, r) = advantages_and_returns(&buffer, &bonus, &[3.0], &[false], &params).unwrap();
        close(&a, &[1.45, 1.6, 3.675, 3.9]);
        close(&r, &[1.95, 2.6, 5.175, 5.9]);
        // Reward: GAE on [1.1, 2.6, 3.3, 4.4].
        params.intrinsic_integration = IntrinsicIntegration::Reward;
        let (a, r) = advantages_and_returns(&buffer, &bonus, &[3.0], &[false], &params).unwrap();
        close(&a, &[1.5, 1.6, 3.775, 3.9]);
        close(&r, &[2.0, 2.6, 5.275, 5.9]);
        assert!(advantages_and_returns(&buffer, &bonus[..3], &[3.0], &[false], &params).is_err());
    }

    #[test]
    fn a_zero_bonus_leaves_plain_ppo_bit_identical_in_both_modes() {
        let buffer = boundary_rollout();
        let zeros = [0f32; 4];
        let plain_rewards: Vec<f32> = buffer
            .extrinsic
            .iter()
            .zip(&buffer.truncation_bootstrap)
            .map(|(r, b)| r + b)
            .collect();
        let plain = compute_gae(
            &plain_rewards,
            &buffer.values,
            &buffer.episode_starts,
            &[3.0],
            &[false],
            0.99,
            0.95,
        )
        .unwrap();
        for mode in [
            IntrinsicIntegration::Advantage,
            IntrinsicIntegration::Reward,
        ] {
            let params = Params {
                intrinsic_integration: mode,
                ..Params::default()
            };
            let got = advantages_and_returns(&buffer, &zeros, &[3.0], &[false], &params).unwrap();
            assert_eq!(got, plain, "{mode:?}");
        }
    }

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
