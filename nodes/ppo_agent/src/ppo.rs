//! The PPO loss (clipped surrogate, paper eq. (5), plus value and entropy terms) and the update over a
//! rollout, following SB3's `PPO.train`.

use anyhow::{bail, Result};
use softmanip_intrinsic::net::{self, Adam};
use softmanip_intrinsic::Rng;
use tch::{Kind, Tensor};

use crate::buffer::RolloutBuffer;
use crate::params::Params;
use crate::policy::ActorCritic;

/// The loss of one minibatch and the diagnostics logged with it.
pub struct LossTerms {
    /// What is minimised: policy_loss + ent_coef · entropy_loss + vf_coef · value_loss.
    pub total: Tensor,
    pub policy_loss: Tensor,
    pub value_loss: Tensor,
    pub entropy_loss: Tensor,
    /// E[(r − 1) − log r], the low-variance estimator of KL(old ‖ new).
    pub approx_kl: f64,
    /// Share of samples whose ratio left [1 − ε, 1 + ε].
    pub clip_fraction: f64,
}

/// Loss terms for given log-probabilities. `entropy` may be per sample or one value for all.
#[allow(clippy::too_many_arguments)]
pub fn ppo_loss(
    new_log_prob: &Tensor,
    old_log_prob: &Tensor,
    advantages: &Tensor,
    values: &Tensor,
    returns: &Tensor,
    entropy: &Tensor,
    params: &Params,
) -> LossTerms {
    let advantages = if params.normalize_advantage && advantages.size()[0] > 1 {
        (advantages - advantages.mean(Kind::Float)) / (advantages.std(true) + 1e-8)
    } else {
        advantages.shallow_clone()
    };
    let log_ratio = new_log_prob - old_log_prob;
    let ratio = log_ratio.exp();
    let clip = params.clip_range;
    let unclipped = &advantages * &ratio;
    let clipped = &advantages * ratio.clamp(1.0 - clip, 1.0 + clip);
    let policy_loss = -unclipped.min_other(&clipped).mean(Kind::Float);
    let value_loss = (returns - values).pow_tensor_scalar(2).mean(Kind::Float);
    let entropy_loss = -entropy.mean(Kind::Float);
    let total = &policy_loss + &entropy_loss * params.ent_coef + &value_loss * params.vf_coef;
    let (approx_kl, clip_fraction) = tch::no_grad(|| {
        let kl = ((&ratio - 1.0) - &log_ratio)
            .mean(Kind::Float)
            .double_value(&[]);
        let frac = (&ratio - 1.0)
            .abs()
            .gt(clip)
            .to_kind(Kind::Float)
            .mean(Kind::Float)
            .double_value(&[]);
        (kl, frac)
    });
    LossTerms {
        total,
        policy_loss,
        value_loss,
        entropy_loss,
        approx_kl,
        clip_fraction,
    }
}

/// Means over all minibatches of one update.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct UpdateStats {
    pub policy_loss: f64,
    pub value_loss: f64,
    pub entropy_loss: f64,
    pub approx_kl: f64,
    pub clip_fraction: f64,
    /// Gradient norm before clipping.
    pub grad_norm: f64,
    pub minibatches: usize,
}

/// `n_epochs` passes of shuffled minibatches over the rollout; `rewards` already contains every
/// bonus, and `advantages`/`returns` come from [`crate::buffer::compute_gae`].
pub fn ppo_update(
    model: &ActorCritic,
    adam: &mut Adam,
    buffer: &RolloutBuffer,
    advantages: &[f32],
    returns: &[f32],
    params: &Params,
    rng: &mut Rng,
) -> Result<UpdateStats> {
    let len = buffer.len();
    let obs = net::batch_tensor(&buffer.obs, len, buffer.obs_dim)?;
    let actions = net::batch_tensor(&buffer.actions, len, buffer.action_dim)?;
    let old_log_prob = Tensor::from_slice(&buffer.log_probs);
    let advantages = Tensor::from_slice(advantages);
    let returns = Tensor::from_slice(returns);
    let mut stats = UpdateStats::default();
    for epoch in 0..params.n_epochs {
        let order = rng.permutation(len);
        for (batch, chunk) in order.chunks(params.batch_size).enumerate() {
            let idx = net::index_tensor(chunk);
            let obs_b = obs.index_select(0, &idx);
            let (new_log_prob, entropy) = model.evaluate(&obs_b, &actions.index_select(0, &idx));
            let values = model.value(&obs_b);
            let terms = ppo_loss(
                &new_log_prob,
                &old_log_prob.index_select(0, &idx),
                &advantages.index_select(0, &idx),
                &values,
                &returns.index_select(0, &idx),
                &entropy,
                params,
            );
            let loss = terms.total.double_value(&[]);
            if !loss.is_finite() {
                bail!(
                    "PPO loss is {loss} in epoch {epoch}, minibatch {batch} (policy loss {}, value loss {})",
                    terms.policy_loss.double_value(&[]),
                    terms.value_loss.double_value(&[])
                );
            }
            adam.zero_grad();
            terms.total.backward();
            let grad_norm = adam.clip_grad_norm(params.max_grad_norm);
            if !grad_norm.is_finite() {
                bail!("PPO gradient norm is {grad_norm} in epoch {epoch}, minibatch {batch}");
            }
            adam.step();
            stats.policy_loss += terms.policy_loss.double_value(&[]);
            stats.value_loss += terms.value_loss.double_value(&[]);
            stats.entropy_loss += terms.entropy_loss.double_value(&[]);
            stats.approx_kl += terms.approx_kl;
            stats.clip_fraction += terms.clip_fraction;
            stats.grad_norm += grad_norm;
            stats.minibatches += 1;
        }
    }
    if !model.is_finite() {
        bail!("policy or value parameters became non-finite during the PPO update");
    }
    let n = stats.minibatches.max(1) as f64;
    stats.policy_loss /= n;
    stats.value_loss /= n;
    stats.entropy_loss /= n;
    stats.approx_kl /= n;
    stats.clip_fraction /= n;
    stats.grad_norm /= n;
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(v: &[f32]) -> Tensor {
        Tensor::from_slice(v)
    }

    #[test]
    fn loss_terms_match_hand_computed_values() {
        let old = [0.3f32, -1.2];
        // Ratios 1.5 and 0.5: both outside [0.8, 1.2].
        let new = [old[0] + 1.5f32.ln(), old[1] + 0.5f32.ln()];
        let params = Params {
            normalize_advantage: false,
            ent_coef: 0.01,
            ..Params::default()
        };
        let terms = ppo_loss(
            &t(&new),
            &t(&old),
            &t(&[1.0, -2.0]),
            &t(&[1.0, 2.0]),
            &t(&[2.0, 0.0]),
            &t(&[1.0]),
            &params,
        );
        // min(1.5·1, 1.2·1) = 1.2; min(0.5·−2, 0.8·−2) = −1.6; loss = −mean = 0.2.
        let close = |a: f64, b: f64| (a - b).abs() < 1e-5;
        assert!(close(terms.policy_loss.double_value(&[]), 0.2));
        assert!(close(terms.value_loss.double_value(&[]), 2.5)); // ((2−1)² + (0−2)²) / 2
        assert!(close(terms.entropy_loss.double_value(&[]), -1.0));
        assert!(close(terms.total.double_value(&[]), 0.2 - 0.01 + 0.5 * 2.5));
        let kl = ((0.5 - 1.5f64.ln()) + (-0.5 - 0.5f64.ln())) / 2.0;
        assert!(close(terms.approx_kl, kl), "{} vs {kl}", terms.approx_kl);
        assert!(close(terms.clip_fraction, 1.0));

        // Normalised advantages of [1, −2] are ±1/√2 (unbiased std 1.5·√2).
        let params = Params::default();
        let terms = ppo_loss(
            &t(&new),
            &t(&old),
            &t(&[1.0, -2.0]),
            &t(&[1.0, 2.0]),
            &t(&[2.0, 0.0]),
            &t(&[1.0]),
            &params,
        );
        let a = 1.0 / 2f64.sqrt();
        let want = -((1.2 * a).min(1.5 * a) + (-0.5 * a).min(-0.8 * a)) / 2.0;
        assert!(close(terms.policy_loss.double_value(&[]), want));
        // Ratio 1 (first epoch): nothing is clipped and the KL estimate is 0.
        let terms = ppo_loss(
            &t(&old),
            &t(&old),
            &t(&[1.0, -2.0]),
            &t(&[1.0, 2.0]),
            &t(&[2.0, 0.0]),
            &t(&[1.0]),
            &params,
        );
        assert_eq!((terms.approx_kl, terms.clip_fraction), (0.0, 0.0));
    }

    #[test]
    fn update_makes_high_advantage_actions_more_likely() {
        let params = Params {
            batch_size: 16,
            n_epochs: 4,
            ..Params::default()
        };
        let mut rng = Rng::new(2);
        let model = ActorCritic::new(2, 1, &params, false, &mut rng).unwrap();
        let mut adam = Adam::new(
            &model.variables(),
            params.learning_rate * 10.0,
            params.adam_eps,
        );
        let mut buffer = RolloutBuffer::new(64, 1, 2, 1);
        let mut advantages = Vec::new();
        for i in 0..64 {
            let action = if i % 2 == 0 { 0.8f32 } else { -0.8 };
            buffer.obs.extend([0.5, -0.5]);
            buffer.actions.push(action);
            buffer.values.push(0.0);
            buffer
                .log_probs
                .push(-0.5 * 0.64 - 0.5 * crate::policy::LOG_2PI as f32);
            advantages.push(if action > 0.0 { 1.0 } else { -1.0 });
        }
        let returns = advantages.clone();
        let obs = t(&[0.5, -0.5]).view([1, 2]);
        let mean_before = model.action_mean(&obs).double_value(&[0, 0]);
        let stats = ppo_update(
            &model,
            &mut adam,
            &buffer,
            &advantages,
            &returns,
            &params,
            &mut rng,
        )
        .unwrap();
        let mean_after = model.action_mean(&obs).double_value(&[0, 0]);
        assert!(
            mean_after > mean_before + 0.01,
            "{mean_before} -> {mean_after}"
        );
        assert_eq!(stats.minibatches, 16);
        assert!(stats.approx_kl.is_finite() && stats.value_loss > 0.0);

        let bad_returns = vec![f32::NAN; 64];
        let err = ppo_update(
            &model,
            &mut adam,
            &buffer,
            &advantages,
            &bad_returns,
            &params,
            &mut rng,
        )
        .unwrap_err();
        assert!(err.to_string().contains("PPO loss is NaN"), "{err}");
    }
}
