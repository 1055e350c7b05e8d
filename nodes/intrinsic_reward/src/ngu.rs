//! NGU's bonus (Badia et al. 2020) as RLeXplore combines it: a lifelong RND factor times the
//! episodic pseudo-count bonus, `clamp(1 + lifelong, 1, L) · episodic`, each part scaled by its own
//! running std and β·(1 − κ)^k.

use anyhow::{anyhow, ensure, Result};
use serde::{Deserialize, Serialize};
use tch::Tensor;

use crate::module::{mean, Bonus, IntrinsicReward, Rollout};
use crate::net::TensorMap;
use crate::pseudo_counts::{PseudoCounts, PseudoCountsConfig};
use crate::rnd::{Rnd, RndConfig, RndStats};
use crate::scale::{BonusScale, Coefficient};
use softmanip_seeds::derive_seed;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NguConfig {
    /// The lifelong RND (RLeXplore's NGU: latent 32).
    pub rnd: RndConfig,
    /// The episodic part (inside NGU: observation normalisation on, PyTorch-default init).
    pub pseudo_counts: PseudoCountsConfig,
    /// Upper clamp L of the lifelong factor (NGU's maximum reward scaling, 5).
    pub max_lifelong_scale: f64,
}

impl Default for NguConfig {
    fn default() -> Self {
        NguConfig {
            rnd: RndConfig {
                latent_dim: 32,
                weight_init: crate::net::WeightInit::TorchDefault,
                ..RndConfig::default()
            },
            // rllte 1.0.1's NGU: both parts with PyTorch's default init, batch 256, proportion 1.
            pseudo_counts: PseudoCountsConfig {
                obs_norm: true,
                weight_init: crate::net::WeightInit::TorchDefault,
                ..PseudoCountsConfig::default()
            },
            max_lifelong_scale: 5.0,
        }
    }
}

impl NguConfig {
    pub fn validate(&self) -> Result<()> {
        self.rnd.validate()?;
        self.pseudo_counts.validate()?;
        ensure!(
            self.max_lifelong_scale.is_finite() && self.max_lifelong_scale >= 1.0,
            "ngu.max_lifelong_scale must be ≥ 1"
        );
        Ok(())
    }
}

/// clamp(1 + lifelong, 1, max) · episodic, element-wise.
pub fn combine(lifelong: &[f32], episodic: &[f32], max: f64) -> Vec<f32> {
    lifelong
        .iter()
        .zip(episodic)
        .map(|(&l, &e)| ((1.0 + l as f64).clamp(1.0, max) * e as f64) as f32)
        .collect()
}

pub struct Ngu {
    config: NguConfig,
    rnd: Rnd,
    rnd_scale: BonusScale,
    episodic: PseudoCounts,
}

#[derive(Serialize, Deserialize)]
struct NguState {
    rnd: RndStats,
    rnd_scale: BonusScale,
    episodic: serde_json::Value,
}

impl Ngu {
    pub fn new(
        obs_dim: usize,
        action_dim: usize,
        n_envs: usize,
        coefficient: Coefficient,
        config: &NguConfig,
        seed: u64,
    ) -> Result<Self> {
        config.validate()?;
        Ok(Ngu {
            rnd: Rnd::new(
                (0..obs_dim).collect(),
                config.rnd.clone(),
                derive_seed(seed, 0),
            )?,
            rnd_scale: BonusScale::new(coefficient),
            episodic: PseudoCounts::new(
                obs_dim,
                action_dim,
                n_envs,
                coefficient,
                &config.pseudo_counts,
                derive_seed(seed, 1),
            )?,
            config: config.clone(),
        })
    }
}

impl IntrinsicReward for Ngu {
    fn uses_actions(&self) -> bool {
        true
    }

    fn name(&self) -> &str {
        "ngu"
    }

    fn wants_warmup(&self) -> bool {
        true
    }

    fn warmup(&mut self, rollout: &Rollout<'_>) -> Result<()> {
        rollout.check()?;
        self.rnd
            .warmup(rollout.next_obs, rollout.obs_dim, rollout.n_envs)?;
        self.episodic.warmup(rollout)
    }

    fn compute(&mut self, rollout: &Rollout<'_>) -> Result<Bonus> {
        rollout.check()?;
        let raw_lifelong = self
            .rnd
            .compute(rollout.obs, rollout.next_obs, rollout.obs_dim)?;
        let lifelong = self.rnd_scale.scale(&raw_lifelong)?;
        let raw_episodic = self.episodic.raw(rollout)?;
        let episodic = self.episodic.scale(&raw_episodic)?;
        let total = combine(&lifelong, &episodic, self.config.max_lifelong_scale);
        ensure!(
            total.iter().all(|x| x.is_finite()),
            "intrinsic reward is not finite"
        );
        let components = vec![
            ("lifelong".to_string(), mean(&lifelong)),
            ("episodic".to_string(), mean(&episodic)),
            ("total".to_string(), mean(&total)),
        ];
        Ok(Bonus {
            total,
            components,
            parts: vec![("lifelong".into(), lifelong), ("episodic".into(), episodic)],
        })
    }

    fn update(&mut self, rollout: &Rollout<'_>) -> Result<Vec<(String, f64)>> {
        let loss = self.rnd.update(rollout.obs, rollout.obs_dim)?;
        let mut metrics = vec![("lifelong_predictor_loss".to_string(), loss)];
        metrics.extend(self.episodic.update(rollout)?);
        Ok(metrics)
    }

    fn export(&self, out: &mut Vec<(String, Tensor)>) -> Result<serde_json::Value> {
        self.rnd.export("intrinsic.ngu.rnd", out);
        let episodic = self.episodic.export(out)?;
        Ok(serde_json::to_value(NguState {
            rnd: self.rnd.stats(),
            rnd_scale: self.rnd_scale.clone(),
            episodic,
        })?)
    }

    fn import(&mut self, tensors: &TensorMap, state: serde_json::Value) -> Result<()> {
        let state: NguState = serde_json::from_value(state)
            .map_err(|e| anyhow!("checkpoint NGU state is malformed: {e}"))?;
        self.rnd.import("intrinsic.ngu.rnd", tensors, state.rnd)?;
        self.rnd_scale = state.rnd_scale;
        self.episodic.import(tensors, state.episodic)
    }

    fn is_finite(&self) -> bool {
        self.rnd.is_finite() && self.episodic.is_finite()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lifelong_factor_is_clamped_to_one_and_five_then_multiplies() {
        let lifelong = [-0.5f32, 0.0, 1.5, 10.0];
        let episodic = [2.0f32, 2.0, 2.0, 2.0];
        let got = combine(&lifelong, &episodic, 5.0);
        assert_eq!(got, vec![2.0, 2.0, 5.0, 10.0]);
        assert_eq!(combine(&[3.0], &[0.0], 5.0), vec![0.0]);
    }
}
