//! RLeXplore's bonus scaling, shared by every module: raw bonuses are divided by the running
//! standard deviation of all raw bonuses seen so far (no mean subtraction, so bonuses stay positive
//! and fade as novelty does) and multiplied by the weight β·(1 − κ)^k, k = rollouts computed before.

use anyhow::{ensure, Context, Result};
use serde::{Deserialize, Serialize};

use crate::stats::RunningMeanStd;

/// β and κ of a module (RLeXplore's `beta`, `kappa`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Coefficient {
    /// Initial weight of the bonus relative to the extrinsic reward.
    pub beta: f64,
    /// Decay of the weight per rollout.
    pub kappa: f64,
}

impl Coefficient {
    pub fn new(beta: f64, kappa: f64) -> Result<Self> {
        ensure!(
            beta.is_finite() && beta >= 0.0,
            "intrinsic coefficient beta must be ≥ 0, got {beta}"
        );
        ensure!(
            (0.0..1.0).contains(&kappa),
            "intrinsic decay kappa must lie in [0, 1), got {kappa}"
        );
        Ok(Coefficient { beta, kappa })
    }

    /// The weight after `rollouts` previous rollouts.
    pub fn weight(&self, rollouts: u64) -> f64 {
        self.beta * (1.0 - self.kappa).powf(rollouts as f64)
    }
}

/// Running std normalisation of raw bonuses and the decaying weight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BonusScale {
    pub coefficient: Coefficient,
    /// Rollouts scaled so far (RLeXplore's `global_step`).
    pub rollouts: u64,
    pub raw_stats: RunningMeanStd,
}

impl BonusScale {
    pub fn new(coefficient: Coefficient) -> Self {
        BonusScale {
            coefficient,
            rollouts: 0,
            raw_stats: RunningMeanStd::new(1),
        }
    }

    /// The weight the next [`BonusScale::scale`] call applies.
    pub fn weight(&self) -> f64 {
        self.coefficient.weight(self.rollouts)
    }

    /// Divides a rollout's raw bonuses by the running std (updated with them first), times the weight.
    pub fn scale(&mut self, raw: &[f32]) -> Result<Vec<f32>> {
        let std = self.normalise(raw)?;
        let weight = self.weight();
        self.rollouts += 1;
        Ok(raw
            .iter()
            .map(|&r| (r as f64 / std * weight) as f32)
            .collect())
    }

    /// Updates the raw statistics and returns the std to divide by, without weighting.
    pub fn normalise(&mut self, raw: &[f32]) -> Result<f64> {
        let raw64: Vec<f64> = raw.iter().map(|&r| r as f64).collect();
        self.raw_stats
            .update(&raw64)
            .context("intrinsic bonus diverged")?;
        Ok(self.raw_stats.std(0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weight_decays_per_rollout_and_bonus_is_divided_by_the_running_std() {
        let mut scale = BonusScale::new(Coefficient::new(2.0, 0.5).unwrap());
        let raw = [1.0f32, 3.0];
        let first = scale.scale(&raw).unwrap();
        // Running stats from (count 1e-4, mean 0, var 1) merged with {1, 3}.
        let (n0, n) = (1e-4f64, 2.0);
        // {1, 3}: mean 2, unbiased variance 2 (torch.var's, as rllte merges it).
        let (m_b, v_b) = (2.0f64, 2.0);
        let total = n0 + n;
        let var = (1.0 * n0 + v_b * n + m_b * m_b * n0 * n / total) / total;
        let std = var.sqrt();
        assert!((first[1] as f64 - 3.0 / std * 2.0).abs() < 1e-5);
        assert_eq!(
            scale.weight(),
            1.0,
            "κ = 0.5 halves the weight after one rollout"
        );
        let second = scale.scale(&raw).unwrap();
        let std2 = scale.raw_stats.std(0);
        assert!((second[0] as f64 - 1.0 / std2 * 1.0).abs() < 1e-6);
        assert!(Coefficient::new(1.0, 1.0).is_err());
        assert!(Coefficient::new(f64::NAN, 0.0).is_err());
    }
}
