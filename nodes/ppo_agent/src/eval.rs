//! Evaluation on the extrinsic reward only. Deterministic (mean) actions are the paper's and SB3's
//! `evaluate_policy` default and the headline; sampled actions show what the stochastic policy
//! does, and differ between episodes even where every episode starts from the same state.

use std::path::Path;

use anyhow::{anyhow, ensure, Result};
use serde::Serialize;
use softmanip_seeds::{derive_seed, eval_reset_seed, Rng};
use softmanip_sim::{to_env_action, Environment};

use crate::policy::ActorCritic;

/// How evaluation actions are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionChoice {
    /// The policy's mean action.
    Deterministic,
    /// An action sampled as in training: mean + σ·ε, or gSDE's zᵀE with one matrix E per episode.
    Stochastic,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalResult {
    pub mean_return: f64,
    /// Population standard deviation over episodes (NumPy's default, as SB3's `evaluate_policy`).
    pub std_return: f64,
    pub episodes: usize,
    pub returns: Vec<f64>,
}

/// Evaluation runs on one thread, as `softmanip eval` does: the policy is tiny.
pub fn single_threaded() {
    tch::set_num_threads(1);
}

/// Runs `episodes` episodes; episode k resets with a seed derived from `seed` and k (and, with
/// sampled actions, draws its noise from another stream of both), so an evaluation is repeatable.
pub fn evaluate<E: Environment>(
    model: &ActorCritic,
    env: &mut E,
    episodes: usize,
    seed: u64,
    choice: ActionChoice,
) -> Result<EvalResult> {
    ensure!(episodes > 0, "evaluation needs at least one episode");
    let mut returns = Vec::with_capacity(episodes);
    for k in 0..episodes {
        returns.push(play_episode(model, env, seed, k, choice, |_, _| ())?);
    }
    let n = returns.len() as f64;
    let mean = returns.iter().sum::<f64>() / n;
    let std = (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
    Ok(EvalResult {
        mean_return: mean,
        std_return: std,
        episodes,
        returns,
    })
}

/// Runs deterministic evaluation episode `k` of [`evaluate`] (same reset seed, same actions) and
/// calls `observe` with the environment after the reset (reward `None`) and after every step (its
/// reward), so a caller can record the states it shows. Returns the episode's return.
pub fn run_episode<E: Environment>(
    model: &ActorCritic,
    env: &mut E,
    seed: u64,
    k: usize,
    observe: impl FnMut(&E, Option<f64>),
) -> Result<f64> {
    play_episode(model, env, seed, k, ActionChoice::Deterministic, observe)
}

fn play_episode<E: Environment>(
    model: &ActorCritic,
    env: &mut E,
    seed: u64,
    k: usize,
    choice: ActionChoice,
    mut observe: impl FnMut(&E, Option<f64>),
) -> Result<f64> {
    let (dim, bounds) = (env.obs_layout().dim, env.action_bounds());
    ensure!(
        dim == model.obs_dim && env.action_dim() == model.action_dim,
        "the policy does not fit this environment's observation and action sizes"
    );
    let mut obs = env.reset(Some(eval_reset_seed(seed, k)));
    observe(env, None);
    let mut sampler = (choice == ActionChoice::Stochastic)
        .then(|| ActionSampler::new(model, derive_seed(seed, 3_000_000 + k as u64)));
    let mut total = 0.0;
    for step in 0..=env.max_episode_steps() {
        ensure!(
            obs.iter().all(|x| x.is_finite()),
            "non-finite observation in evaluation episode {k}"
        );
        let x: Vec<f32> = obs.iter().map(|&v| v as f32).collect();
        let raw = match sampler.as_mut() {
            Some(sampler) => sampler.sample(model, &x),
            None => model.action_mean(&x, 1),
        };
        let action: Vec<f64> = raw.iter().map(|&a| to_env_action(a, bounds)).collect();
        let outcome = env
            .step(&action)
            .map_err(|e| anyhow!("evaluation episode {k}, step {step}: {e}"))?;
        ensure!(
            outcome.reward.is_finite(),
            "non-finite reward in evaluation episode {k}"
        );
        total += outcome.reward;
        observe(env, Some(outcome.reward));
        if outcome.terminated || outcome.truncated {
            break;
        }
        obs = outcome.obs;
    }
    Ok(total)
}

/// Draws actions the way a training rollout does, from its own random stream.
struct ActionSampler {
    rng: Rng,
    /// gSDE's exploration matrix, drawn once per episode (SB3's sde_sample_freq = -1).
    exploration: Option<Vec<f32>>,
}

impl ActionSampler {
    fn new(model: &ActorCritic, seed: u64) -> ActionSampler {
        let mut rng = Rng::new(seed);
        let exploration = model
            .sde()
            .then(|| model.sample_exploration(1, &mut rng).remove(0));
        ActionSampler { rng, exploration }
    }

    fn sample(&mut self, model: &ActorCritic, obs: &[f32]) -> Vec<f32> {
        let pass = model.policy_pass(obs, 1);
        let mut action = pass.output().to_vec();
        match &self.exploration {
            Some(matrix) => {
                let z = pass.last_hidden();
                let a = action.len();
                for (j, out) in action.iter_mut().enumerate() {
                    *out += z
                        .iter()
                        .enumerate()
                        .map(|(i, zi)| zi * matrix[i * a + j])
                        .sum::<f32>();
                }
            }
            None => {
                for (out, log_std) in action.iter_mut().zip(model.log_std()) {
                    *out += log_std.exp() * self.rng.normal() as f32;
                }
            }
        }
        action
    }
}

/// Evaluation episode `seed` of a run's policy (its checkpoint, or the given checkpoint folder),
/// recorded state by state for drawing.
pub fn run_episode_frames(
    run: &Path,
    checkpoint: Option<&Path>,
    seed: u64,
) -> Result<(softmanip_render::Scene, Vec<softmanip_render::Frame>), String> {
    let config = softmanip_run::RunConfig::load(run).map_err(|e| format!("{e:#}"))?;
    let mut env = softmanip_sim::make(&config.task, &config.body).map_err(|e| e.to_string())?;
    let (dim, actions) = (env.obs_layout().dim, env.action_dim());
    let model = match checkpoint {
        Some(dir) => crate::checkpoint::load_policy_from(dir, &config, dim, actions),
        None => crate::checkpoint::load_policy(run, &config, dim, actions),
    }
    .map_err(|e| format!("loading the policy of {}: {e:#}", run.display()))?;
    single_threaded();
    let mut frames = Vec::new();
    let mut total = 0.0;
    run_episode(
        &model,
        &mut env,
        seed,
        0,
        |env: &softmanip_sim::Env, reward| {
            total += reward.unwrap_or(0.0);
            frames.push(softmanip_render::Frame::from_env(env, reward, total));
        },
    )
    .map_err(|e| format!("{e:#}"))?;
    Ok((softmanip_render::Scene::from_env(&env), frames))
}

#[cfg(test)]
mod tests {
    use super::*;
    use softmanip_run::Params;

    fn sample_stats(model: &ActorCritic, obs: &[f32], draws: usize) -> (Vec<f64>, Vec<f64>) {
        let a = model.action_dim;
        let (mut sum, mut squares) = (vec![0f64; a], vec![0f64; a]);
        let mut sampler = ActionSampler::new(model, 11);
        for _ in 0..draws {
            for (j, x) in sampler.sample(model, obs).into_iter().enumerate() {
                sum[j] += x as f64;
                squares[j] += (x as f64).powi(2);
            }
        }
        let mean: Vec<f64> = sum.iter().map(|s| s / draws as f64).collect();
        let std = squares
            .iter()
            .zip(&mean)
            .map(|(q, m)| (q / draws as f64 - m * m).sqrt())
            .collect();
        (mean, std)
    }

    #[test]
    fn sampled_actions_spread_around_the_mean_by_the_policy_std() {
        let params = Params {
            log_std_init: 0.3f64.ln(),
            ..Params::default()
        };
        let model = ActorCritic::new(3, 2, &params, false, &mut Rng::new(0)).unwrap();
        let obs = [0.2f32, -0.4, 1.0];
        let mu = model.action_mean(&obs, 1);
        let (mean, std) = sample_stats(&model, &obs, 20_000);
        for j in 0..2 {
            assert!(
                (mean[j] - mu[j] as f64).abs() < 0.01,
                "mean {mean:?} vs {mu:?}"
            );
            assert!((std[j] - 0.3).abs() < 0.01, "std {std:?}, want 0.3");
        }
    }

    #[test]
    fn gsde_keeps_one_exploration_matrix_for_an_episode() {
        let model = ActorCritic::new(3, 2, &Params::default(), true, &mut Rng::new(0)).unwrap();
        let obs = [0.2f32, -0.4, 1.0];
        let mut sampler = ActionSampler::new(&model, 5);
        let first = sampler.sample(&model, &obs);
        // Noise linear in the state's features with a fixed matrix: the same state, the same action.
        assert_eq!(sampler.sample(&model, &obs), first);
        assert_ne!(first, model.action_mean(&obs, 1));
        assert_ne!(ActionSampler::new(&model, 6).sample(&model, &obs), first);
    }
}
