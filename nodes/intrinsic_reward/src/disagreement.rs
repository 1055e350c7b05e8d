//! Disagreement (Pathak et al. 2019) as RLeXplore builds it: an ensemble of forward models predicts
//! the embedding φ(s′) of the next observation from (φ(s), a), with φ a frozen random encoder of
//! normalised observations; the bonus is the ensemble's variance averaged over the latent entries.

use anyhow::{anyhow, ensure, Result};
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

use crate::module::{Bonus, IntrinsicReward, Rollout};
use crate::net::{self, Net, TensorMap};
use crate::rnd::ObsNormaliser;
use crate::rng::Rng;
use crate::scale::{BonusScale, Coefficient};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DisagreementConfig {
    /// Size of the frozen random embedding φ.
    pub latent_dim: usize,
    /// Forward models in the ensemble.
    pub ensemble_size: usize,
    /// Adam learning rate of the forward models.
    pub learning_rate: f64,
    /// Minibatch size; each minibatch trains one member, in turn.
    pub batch_size: usize,
    /// Normalised observations are clipped to ±obs_clip.
    pub obs_clip: f64,
}

impl Default for DisagreementConfig {
    fn default() -> Self {
        DisagreementConfig {
            latent_dim: 128,
            ensemble_size: 4,
            learning_rate: 1e-3,
            batch_size: 256,
            obs_clip: 5.0,
        }
    }
}

impl DisagreementConfig {
    pub fn validate(&self) -> Result<()> {
        ensure!(
            (1..=1024).contains(&self.latent_dim),
            "disagreement.latent_dim must lie in 1..=1024"
        );
        ensure!(
            (2..=64).contains(&self.ensemble_size),
            "disagreement.ensemble_size must lie in 2..=64"
        );
        ensure!(
            self.learning_rate.is_finite() && self.learning_rate > 0.0 && self.learning_rate < 1.0,
            "disagreement.learning_rate must lie in (0, 1)"
        );
        ensure!(
            self.batch_size > 0,
            "disagreement.batch_size must be positive"
        );
        ensure!(
            self.obs_clip.is_finite() && self.obs_clip > 0.0,
            "disagreement.obs_clip must be positive"
        );
        Ok(())
    }
}

/// Population variance over the ensemble (dim 0 of `[M, B, L]`), averaged over latent entries: `[B]`.
pub fn ensemble_variance(predictions: &Tensor) -> Tensor {
    predictions
        .var_correction(Some([0i64].as_slice()), 0, false)
        .mean_dim([1i64].as_slice(), false, Kind::Float)
}

pub struct Disagreement {
    config: DisagreementConfig,
    normaliser: ObsNormaliser,
    encoder: Net,
    members: Vec<Net>,
    scale: BonusScale,
    rng: Rng,
}

#[derive(Serialize, Deserialize)]
struct DisagreementState {
    normaliser: ObsNormaliser,
    scale: BonusScale,
    rng: Rng,
}

impl Disagreement {
    pub fn new(
        obs_dim: usize,
        action_dim: usize,
        coefficient: Coefficient,
        config: &DisagreementConfig,
        seed: u64,
    ) -> Result<Self> {
        config.validate()?;
        let mut rng = Rng::new(seed);
        let latent = config.latent_dim;
        let encoder = Net::relu(&[obs_dim, 256, latent], None, &mut rng)?;
        let members = (0..config.ensemble_size)
            .map(|_| {
                Net::relu(
                    &[latent + action_dim, 256, latent],
                    Some(config.learning_rate),
                    &mut rng,
                )
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Disagreement {
            normaliser: ObsNormaliser::new((0..obs_dim).collect(), config.obs_clip)?,
            config: config.clone(),
            encoder,
            members,
            scale: BonusScale::new(coefficient),
            rng,
        })
    }

    fn embed(&self, obs: &[f32], obs_dim: usize) -> Result<Tensor> {
        let x = self.normaliser.normalise(obs, obs_dim)?;
        Ok(tch::no_grad(|| self.encoder.forward(&x)))
    }
}

impl IntrinsicReward for Disagreement {
    fn uses_actions(&self) -> bool {
        true
    }

    fn name(&self) -> &str {
        "disagreement"
    }

    fn wants_warmup(&self) -> bool {
        true
    }

    fn warmup(&mut self, rollout: &Rollout<'_>) -> Result<()> {
        rollout.check()?;
        let selected = self.normaliser.select(rollout.next_obs, rollout.obs_dim)?;
        self.normaliser.update(&selected)
    }

    fn compute(&mut self, rollout: &Rollout<'_>) -> Result<Bonus> {
        rollout.check()?;
        let selected = self.normaliser.select(rollout.next_obs, rollout.obs_dim)?;
        self.normaliser.update(&selected)?;
        let h = self.embed(rollout.obs, rollout.obs_dim)?;
        let a = net::batch_tensor(rollout.actions, rollout.len, rollout.action_dim)?;
        let input = Tensor::cat(&[h, a], 1);
        let predictions = tch::no_grad(|| {
            Tensor::stack(
                &self
                    .members
                    .iter()
                    .map(|m| m.forward(&input))
                    .collect::<Vec<_>>(),
                0,
            )
        });
        let raw = net::tensor_to_vec(&ensemble_variance(&predictions))?;
        Bonus::single(self.scale.scale(&raw)?)
    }

    fn update(&mut self, rollout: &Rollout<'_>) -> Result<Vec<(String, f64)>> {
        rollout.check()?;
        let h = self.embed(rollout.obs, rollout.obs_dim)?;
        let next_h = self.embed(rollout.next_obs, rollout.obs_dim)?;
        let a = net::batch_tensor(rollout.actions, rollout.len, rollout.action_dim)?;
        let input = Tensor::cat(&[h, a], 1);
        let order = self.rng.permutation(rollout.len);
        let (mut total, mut batches) = (0.0, 0usize);
        for (b, chunk) in order.chunks(self.config.batch_size).enumerate() {
            let idx = net::index_tensor(chunk);
            let member = &mut self.members[b % self.config.ensemble_size];
            let loss = (member.forward(&input.index_select(0, &idx))
                - next_h.index_select(0, &idx))
            .pow_tensor_scalar(2)
            .mean(Kind::Float);
            let value = loss.double_value(&[]);
            ensure!(value.is_finite(), "forward-model loss is {value}");
            member.minimise(&loss);
            total += value;
            batches += 1;
        }
        Ok(vec![(
            "forward_model_loss".into(),
            total / batches.max(1) as f64,
        )])
    }

    fn export(&self, out: &mut Vec<(String, Tensor)>) -> Result<serde_json::Value> {
        self.encoder.export("intrinsic.disagreement.encoder", out);
        for (i, m) in self.members.iter().enumerate() {
            m.export(&format!("intrinsic.disagreement.member{i}"), out);
        }
        Ok(serde_json::to_value(DisagreementState {
            normaliser: self.normaliser.clone(),
            scale: self.scale.clone(),
            rng: self.rng.clone(),
        })?)
    }

    fn import(&mut self, tensors: &TensorMap, state: serde_json::Value) -> Result<()> {
        let state: DisagreementState = serde_json::from_value(state)
            .map_err(|e| anyhow!("checkpoint disagreement state is malformed: {e}"))?;
        ensure!(
            state.normaliser.indices == self.normaliser.indices,
            "checkpoint disagreement statistics do not match the observation size"
        );
        self.encoder
            .import("intrinsic.disagreement.encoder", tensors)?;
        for (i, m) in self.members.iter_mut().enumerate() {
            m.import(&format!("intrinsic.disagreement.member{i}"), tensors)?;
        }
        self.normaliser = state.normaliser;
        self.scale = state.scale;
        self.rng = state.rng;
        Ok(())
    }

    fn is_finite(&self) -> bool {
        self.encoder.is_finite() && self.members.iter().all(Net::is_finite)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variance_over_four_members_averaged_over_latent_entries() {
        // 4 members, 2 samples, 3 latent entries.
        let values: Vec<f32> = (0..24).map(|i| ((i * 7) % 11) as f32 * 0.5).collect();
        let predictions = Tensor::from_slice(&values).view([4, 2, 3]);
        let got = net::tensor_to_vec(&ensemble_variance(&predictions)).unwrap();
        for (b, g) in got.iter().enumerate() {
            let mut per_entry = 0.0f64;
            for l in 0..3 {
                let xs: Vec<f64> = (0..4).map(|m| values[m * 6 + b * 3 + l] as f64).collect();
                let mean = xs.iter().sum::<f64>() / 4.0;
                per_entry += xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 4.0;
            }
            let want = per_entry / 3.0;
            assert!((*g as f64 - want).abs() < 1e-5, "{g} vs {want}");
        }
    }
}
