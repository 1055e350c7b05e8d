//! The PPO loss (clipped surrogate, paper eq. (5), plus value and entropy terms), its gradient, and
//! the update over a rollout, following SB3's `PPO.train`.

use anyhow::{bail, Result};
use softmanip_seeds::Rng;

use crate::buffer::RolloutBuffer;
use crate::mlp::{self, FlatAdam};
use crate::policy::ActorCritic;
use softmanip_run::Params;

/// The loss of one minibatch and the diagnostics logged with it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LossTerms {
    /// What is minimised: policy_loss + ent_coef · entropy_loss + vf_coef · value_loss.
    pub total: f64,
    pub policy_loss: f64,
    pub value_loss: f64,
    pub entropy_loss: f64,
    /// E[(r − 1) − log r], the low-variance estimator of KL(old ‖ new).
    pub approx_kl: f64,
    /// Share of samples whose ratio left [1 − ε, 1 + ε].
    pub clip_fraction: f64,
}

/// dLoss/d(input) for each input of [`ppo_loss`] that depends on the parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct LossGradients {
    pub d_log_prob: Vec<f32>,
    /// Same length as the `entropy` given (one value or one per sample).
    pub d_entropy: Vec<f32>,
    pub d_value: Vec<f32>,
}

/// Loss terms and their gradients for given log-probabilities. `entropy` may be per sample or one
/// value for all. The gradient follows libtorch's conventions where the loss is not smooth: at a
/// tie of min(r·Â, clip(r)·Â) each side gets half, and clip passes the gradient on [1 − ε, 1 + ε]
/// inclusive, so a ratio inside the range (always, at the first minibatch) gets the full gradient.
#[allow(clippy::too_many_arguments)]
pub fn ppo_loss(
    new_log_prob: &[f32],
    old_log_prob: &[f32],
    advantages: &[f32],
    values: &[f32],
    returns: &[f32],
    entropy: &[f32],
    params: &Params,
) -> (LossTerms, LossGradients) {
    let n = new_log_prob.len();
    let nf = n as f64;
    let normalise = params.normalize_advantage && n > 1;
    let (adv_mean, adv_scale) = if normalise {
        let mean = advantages.iter().map(|&a| a as f64).sum::<f64>() / nf;
        let var = advantages
            .iter()
            .map(|&a| (a as f64 - mean).powi(2))
            .sum::<f64>()
            / (nf - 1.0);
        (mean, var.sqrt() + 1e-8)
    } else {
        (0.0, 1.0)
    };
    // Ratios and the clip range in f32, as libtorch computes them, so that which samples sit on
    // the range's boundary (and so get a gradient) is decided the same way.
    let (low, high) = (
        (1.0 - params.clip_range) as f32,
        (1.0 + params.clip_range) as f32,
    );
    let (mut policy_loss, mut kl, mut clipped_count, mut value_loss) = (0.0, 0.0, 0.0, 0.0);
    let mut d_log_prob = vec![0f32; n];
    let mut d_value = vec![0f32; n];
    for b in 0..n {
        let advantage = (advantages[b] as f64 - adv_mean) / adv_scale;
        let log_ratio = new_log_prob[b] - old_log_prob[b];
        let ratio = log_ratio.exp();
        let clamped = ratio.clamp(low, high);
        let unclipped = advantage * ratio as f64;
        let clipped = advantage * clamped as f64;
        policy_loss -= unclipped.min(clipped) / nf;
        if ratio == clamped || unclipped < clipped {
            // d(−r·Â/n)/d log π = −Â·r/n.
            d_log_prob[b] = (-advantage * ratio as f64 / nf) as f32;
        }
        kl += ((ratio as f64 - 1.0) - log_ratio as f64) / nf;
        if (ratio - 1.0).abs() > params.clip_range as f32 {
            clipped_count += 1.0;
        }
        let error = returns[b] as f64 - values[b] as f64;
        value_loss += error * error / nf;
        d_value[b] = (-2.0 * error / nf * params.vf_coef) as f32;
    }
    let entropy_loss = -entropy.iter().map(|&e| e as f64).sum::<f64>() / entropy.len() as f64;
    let d_entropy = vec![(-params.ent_coef / entropy.len() as f64) as f32; entropy.len()];
    let terms = LossTerms {
        total: policy_loss + params.ent_coef * entropy_loss + params.vf_coef * value_loss,
        policy_loss,
        value_loss,
        entropy_loss,
        approx_kl: kl,
        clip_fraction: clipped_count / nf,
    };
    let grads = LossGradients {
        d_log_prob,
        d_entropy,
        d_value,
    };
    (terms, grads)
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

/// `n_epochs` passes of shuffled minibatches over the rollout; `advantages`/`returns` come from
/// [`crate::buffer::advantages_and_returns`].
pub fn ppo_update(
    model: &mut ActorCritic,
    adam: &mut FlatAdam,
    buffer: &RolloutBuffer,
    advantages: &[f32],
    returns: &[f32],
    params: &Params,
    rng: &mut Rng,
) -> Result<UpdateStats> {
    let len = buffer.len();
    let (obs_dim, action_dim) = (buffer.obs_dim, buffer.action_dim);
    let mut stats = UpdateStats::default();
    let mut grad = vec![0f32; model.parameter_count()];
    let gather = |rows: &[usize], from: &[f32], width: usize| -> Vec<f32> {
        let mut out = Vec::with_capacity(rows.len() * width);
        for &r in rows {
            out.extend_from_slice(&from[r * width..(r + 1) * width]);
        }
        out
    };
    for epoch in 0..params.n_epochs {
        let order = rng.permutation(len);
        for (batch, rows) in order.chunks(params.batch_size).enumerate() {
            let obs = gather(rows, &buffer.obs, obs_dim);
            let actions = gather(rows, &buffer.actions, action_dim);
            let ev = model.evaluate(&obs, &actions, rows.len());
            let (terms, grads) = ppo_loss(
                &ev.log_prob,
                &gather(rows, &buffer.log_probs, 1),
                &gather(rows, advantages, 1),
                &ev.values,
                &gather(rows, returns, 1),
                &ev.entropy,
                params,
            );
            if !terms.total.is_finite() {
                bail!(
                    "PPO loss is {} in epoch {epoch}, minibatch {batch} (policy loss {}, value loss {})",
                    terms.total,
                    terms.policy_loss,
                    terms.value_loss
                );
            }
            grad.fill(0.0);
            model.backward(
                &ev,
                &grads.d_log_prob,
                &grads.d_entropy,
                &grads.d_value,
                &mut grad,
            );
            let grad_norm = mlp::clip_grad_norm(&mut grad, params.max_grad_norm);
            if !grad_norm.is_finite() {
                bail!("PPO gradient norm is {grad_norm} in epoch {epoch}, minibatch {batch}");
            }
            model.apply(adam, &grad);
            stats.policy_loss += terms.policy_loss;
            stats.value_loss += terms.value_loss;
            stats.entropy_loss += terms.entropy_loss;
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
    use tch::{Kind, Tensor};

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
        let (terms, grads) = ppo_loss(
            &new,
            &old,
            &[1.0, -2.0],
            &[1.0, 2.0],
            &[2.0, 0.0],
            &[1.0],
            &params,
        );
        // min(1.5·1, 1.2·1) = 1.2; min(0.5·−2, 0.8·−2) = −1.6; loss = −mean = 0.2.
        let close = |a: f64, b: f64| (a - b).abs() < 1e-5;
        assert!(close(terms.policy_loss, 0.2));
        assert!(close(terms.value_loss, 2.5)); // ((2−1)² + (0−2)²) / 2
        assert!(close(terms.entropy_loss, -1.0));
        assert!(close(terms.total, 0.2 - 0.01 + 0.5 * 2.5));
        let kl = ((0.5 - 1.5f64.ln()) + (-0.5 - 0.5f64.ln())) / 2.0;
        assert!(close(terms.approx_kl, kl), "{} vs {kl}", terms.approx_kl);
        assert!(close(terms.clip_fraction, 1.0));
        // Both minima are the clipped terms (1.2 < 1.5, −1.6 < −1.0): no policy gradient.
        assert_eq!(grads.d_log_prob, vec![0.0, 0.0]);
        // d(vf · mean (R − V)²)/dV = −vf · (R − V); d(−ent · H)/dH = −ent.
        assert!(close(grads.d_value[0] as f64, -0.5) && close(grads.d_value[1] as f64, 1.0));
        assert!(close(grads.d_entropy[0] as f64, -0.01));

        // Normalised advantages of [1, −2] are ±1/√2 (unbiased std 1.5·√2).
        let params = Params::default();
        let (terms, _) = ppo_loss(
            &new,
            &old,
            &[1.0, -2.0],
            &[1.0, 2.0],
            &[2.0, 0.0],
            &[1.0],
            &params,
        );
        let a = 1.0 / 2f64.sqrt();
        let want = -((1.2 * a).min(1.5 * a) + (-0.5 * a).min(-0.8 * a)) / 2.0;
        assert!(close(terms.policy_loss, want));
        // Ratio 1 (first epoch): nothing is clipped and the KL estimate is 0.
        let (terms, _) = ppo_loss(
            &old,
            &old,
            &[1.0, -2.0],
            &[1.0, 2.0],
            &[2.0, 0.0],
            &[1.0],
            &params,
        );
        assert_eq!((terms.approx_kl, terms.clip_fraction), (0.0, 0.0));
    }

    /// The same loss in libtorch: autograd is the reference for [`ppo_loss`]'s gradients.
    fn torch_loss(
        new: &Tensor,
        old: &[f32],
        adv: &[f32],
        values: &Tensor,
        returns: &[f32],
        entropy: &Tensor,
        p: &Params,
    ) -> Tensor {
        let adv = Tensor::from_slice(adv);
        let adv = (&adv - adv.mean(Kind::Float)) / (adv.std(true) + 1e-8);
        let ratio = (new - Tensor::from_slice(old)).exp();
        let clip = p.clip_range;
        let policy = -(&adv * &ratio)
            .min_other(&(&adv * ratio.clamp(1.0 - clip, 1.0 + clip)))
            .mean(Kind::Float);
        let value = (Tensor::from_slice(returns) - values)
            .pow_tensor_scalar(2)
            .mean(Kind::Float);
        policy - entropy.mean(Kind::Float) * p.ent_coef + value * p.vf_coef
    }

    #[test]
    fn gradients_match_libtorch_autograd_inside_outside_and_at_the_clip_range() {
        let p = Params::default();
        let old = [0.0f32, 0.0, 0.0, 0.0, 0.0];
        // Ratios 1 (a tie of the two surrogate terms), 1.5 and 0.6 (clipped or not, by sign of Â),
        // exactly 1 + ε (the boundary) and 0.9.
        let new: Vec<f32> = [1.0f32, 1.5, 0.6, 1.2, 0.9]
            .iter()
            .map(|r| r.ln())
            .collect();
        let adv = [0.5f32, 1.0, -1.5, 2.0, -0.25];
        let values = [0.1f32, -0.2, 0.3, 0.0, 0.5];
        let returns = [1.0f32, 0.0, -1.0, 0.5, 0.25];
        let entropy = [1.3f32, 0.7, 0.2, -0.4, 1.0];
        let (terms, grads) = ppo_loss(&new, &old, &adv, &values, &returns, &entropy, &p);
        let leaf = |v: &[f32]| Tensor::from_slice(v).set_requires_grad(true);
        let (new_t, values_t, entropy_t) = (leaf(&new), leaf(&values), leaf(&entropy));
        let loss = torch_loss(&new_t, &old, &adv, &values_t, &returns, &entropy_t, &p);
        assert!((loss.double_value(&[]) - terms.total).abs() < 1e-5);
        loss.backward();
        for (ours, t) in [
            (&grads.d_log_prob, &new_t),
            (&grads.d_value, &values_t),
            (&grads.d_entropy, &entropy_t),
        ] {
            let want = Vec::<f32>::try_from(t.grad()).unwrap();
            for (a, b) in ours.iter().zip(&want) {
                assert!((a - b).abs() < 1e-5, "{ours:?} vs {want:?}");
            }
        }
    }

    #[test]
    fn update_makes_high_advantage_actions_more_likely() {
        let params = Params {
            batch_size: 16,
            n_epochs: 4,
            ..Params::default()
        };
        let mut rng = Rng::new(2);
        let mut model = ActorCritic::new(2, 1, &params, false, &mut rng).unwrap();
        let mut adam = FlatAdam::new(
            model.parameter_count(),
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
        let obs = [0.5f32, -0.5];
        let mean_before = model.action_mean(&obs, 1)[0];
        let stats = ppo_update(
            &mut model,
            &mut adam,
            &buffer,
            &advantages,
            &returns,
            &params,
            &mut rng,
        )
        .unwrap();
        let mean_after = model.action_mean(&obs, 1)[0];
        assert!(
            mean_after > mean_before + 0.01,
            "{mean_before} -> {mean_after}"
        );
        assert_eq!(stats.minibatches, 16);
        assert!(stats.approx_kl.is_finite() && stats.value_loss > 0.0);

        let bad_returns = vec![f32::NAN; 64];
        let err = ppo_update(
            &mut model,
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
