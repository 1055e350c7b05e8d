//! Evaluation as the paper does it: deterministic (mean) actions, extrinsic reward only.

use anyhow::{anyhow, ensure, Result};
use serde::Serialize;
use softmanip_intrinsic::rng::derive_seed;
use softmanip_sim::Environment;

use crate::policy::ActorCritic;
use crate::trainer::to_env_action;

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

/// Runs `episodes` episodes with the policy's mean action; episode k resets with a seed derived from
/// `seed` and k, so an evaluation is repeatable.
pub fn evaluate<E: Environment>(
    model: &ActorCritic,
    env: &mut E,
    episodes: usize,
    seed: u64,
) -> Result<EvalResult> {
    ensure!(episodes > 0, "evaluation needs at least one episode");
    let mut returns = Vec::with_capacity(episodes);
    for k in 0..episodes {
        returns.push(run_episode(model, env, seed, k, |_, _| ())?);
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

/// Runs evaluation episode `k` of [`evaluate`] (same reset seed, same actions) and calls `observe`
/// with the environment after the reset (reward `None`) and after every step (its reward), so a
/// caller can record the states it shows. Returns the episode's return.
pub fn run_episode<E: Environment>(
    model: &ActorCritic,
    env: &mut E,
    seed: u64,
    k: usize,
    mut observe: impl FnMut(&E, Option<f64>),
) -> Result<f64> {
    let (dim, bounds) = (env.obs_layout().dim, env.action_bounds());
    ensure!(
        dim == model.obs_dim && env.action_dim() == model.action_dim,
        "the policy does not fit this environment's observation and action sizes"
    );
    let mut obs = env.reset(Some(derive_seed(seed, 2_000_000 + k as u64)));
    observe(env, None);
    let mut total = 0.0;
    for step in 0..=env.max_episode_steps() {
        ensure!(
            obs.iter().all(|x| x.is_finite()),
            "non-finite observation in evaluation episode {k}"
        );
        let x: Vec<f32> = obs.iter().map(|&v| v as f32).collect();
        let mean = model.action_mean(&x, 1);
        let action: Vec<f64> = mean.iter().map(|&a| to_env_action(a, bounds)).collect();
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
