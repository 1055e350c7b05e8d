//! E3B (Henaff et al. 2022) as RLeXplore builds it: the elliptical episodic bonus b = hᵀ C⁻¹ h of an
//! observation's embedding h, where C = ridge·I + Σ h hᵀ over the episode so far. C⁻¹ starts at
//! I/ridge, gets a Sherman–Morrison rank-1 update after each step and is reset at episode ends, per
//! environment. The embedding is an inverse-dynamics encoder; no observation normalisation.

use anyhow::{anyhow, ensure, Result};
use serde::{Deserialize, Serialize};
use tch::Tensor;

use crate::inverse_dynamics::{rows, InverseDynamics};
use crate::module::{Bonus, IntrinsicReward, Rollout};
use crate::net::{self, TensorMap};
use crate::rng::Rng;
use crate::scale::{BonusScale, Coefficient};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct E3bConfig {
    /// Size of the embedding.
    pub latent_dim: usize,
    /// Adam learning rate of encoder and inverse-dynamics head.
    pub learning_rate: f64,
    /// Transitions in the one training minibatch per rollout (RLeXplore trains E3B's encoder with a
    /// single step on the rollout's first `batch_size` transitions, so it does not overfit).
    pub batch_size: usize,
    /// Ridge λ of the covariance: C⁻¹ starts at I/λ.
    pub ridge: f64,
}

impl Default for E3bConfig {
    fn default() -> Self {
        E3bConfig {
            latent_dim: 128,
            learning_rate: 1e-3,
            batch_size: 256,
            ridge: 0.1,
        }
    }
}

impl E3bConfig {
    pub fn validate(&self) -> Result<()> {
        ensure!(
            (1..=1024).contains(&self.latent_dim),
            "e3b.latent_dim must lie in 1..=1024"
        );
        ensure!(
            self.learning_rate.is_finite() && self.learning_rate > 0.0 && self.learning_rate < 1.0,
            "e3b.learning_rate must lie in (0, 1)"
        );
        ensure!(self.batch_size > 0, "e3b.batch_size must be positive");
        ensure!(
            self.ridge.is_finite() && self.ridge > 0.0,
            "e3b.ridge must be positive"
        );
        Ok(())
    }
}

/// The inverse covariance of one episode's embeddings, kept by rank-1 updates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EllipticalMemory {
    dim: usize,
    ridge: f64,
    /// Row-major `dim × dim` C⁻¹.
    inverse: Vec<f64>,
}

impl EllipticalMemory {
    pub fn new(dim: usize, ridge: f64) -> Self {
        let mut m = EllipticalMemory {
            dim,
            ridge,
            inverse: Vec::new(),
        };
        m.reset();
        m
    }

    pub fn reset(&mut self) {
        let d = self.dim;
        self.inverse = vec![0.0; d * d];
        for i in 0..d {
            self.inverse[i * d + i] = 1.0 / self.ridge;
        }
    }

    pub fn inverse(&self) -> &[f64] {
        &self.inverse
    }

    /// b = hᵀ C⁻¹ h for the current C, then C ← C + h hᵀ (Sherman–Morrison on C⁻¹).
    pub fn observe(&mut self, h: &[f64]) -> f64 {
        let d = self.dim;
        let u: Vec<f64> = (0..d)
            .map(|i| (0..d).map(|j| self.inverse[i * d + j] * h[j]).sum())
            .collect();
        let b: f64 = h.iter().zip(&u).map(|(x, y)| x * y).sum();
        let scale = 1.0 / (1.0 + b);
        for i in 0..d {
            for j in 0..d {
                self.inverse[i * d + j] -= scale * u[i] * u[j];
            }
        }
        b
    }
}

pub struct E3b {
    config: E3bConfig,
    model: InverseDynamics,
    /// One per environment; carried over rollout boundaries until the episode ends.
    memories: Vec<EllipticalMemory>,
    scale: BonusScale,
}

#[derive(Serialize, Deserialize)]
struct E3bState {
    memories: Vec<EllipticalMemory>,
    scale: BonusScale,
}

impl E3b {
    pub fn new(
        obs_dim: usize,
        action_dim: usize,
        n_envs: usize,
        coefficient: Coefficient,
        config: &E3bConfig,
        seed: u64,
    ) -> Result<Self> {
        config.validate()?;
        let mut rng = Rng::new(seed);
        Ok(E3b {
            model: InverseDynamics::new(
                obs_dim,
                action_dim,
                config.latent_dim,
                config.learning_rate,
                &mut rng,
            )?,
            memories: vec![EllipticalMemory::new(config.latent_dim, config.ridge); n_envs],
            scale: BonusScale::new(coefficient),
            config: config.clone(),
        })
    }
}

impl IntrinsicReward for E3b {
    fn uses_actions(&self) -> bool {
        true
    }

    fn name(&self) -> &str {
        "e3b"
    }

    fn compute(&mut self, rollout: &Rollout<'_>) -> Result<Bonus> {
        rollout.check()?;
        ensure!(
            rollout.n_envs == self.memories.len(),
            "E3B was built for {} environments, the rollout has {}",
            self.memories.len(),
            rollout.n_envs
        );
        let obs = net::batch_tensor(rollout.obs, rollout.len, rollout.obs_dim)?;
        let h = net::tensor_to_vec(&self.model.embed(&obs))?;
        let dim = self.config.latent_dim;
        let mut raw = vec![0f32; rollout.len];
        for (i, (h, done)) in h.chunks_exact(dim).zip(rollout.dones).enumerate() {
            let memory = &mut self.memories[i % rollout.n_envs];
            let h: Vec<f64> = h.iter().map(|&x| x as f64).collect();
            raw[i] = memory.observe(&h) as f32;
            if *done {
                memory.reset();
            }
        }
        Bonus::single(self.scale.scale(&raw)?)
    }

    fn update(&mut self, rollout: &Rollout<'_>) -> Result<Vec<(String, f64)>> {
        rollout.check()?;
        let idx: Vec<usize> = (0..rollout.len.min(self.config.batch_size)).collect();
        let loss = self.model.train_step(
            &rows(rollout.obs, rollout.obs_dim, &idx)?,
            &rows(rollout.next_obs, rollout.obs_dim, &idx)?,
            &rows(rollout.actions, rollout.action_dim, &idx)?,
            None,
        )?;
        Ok(vec![("inverse_dynamics_loss".into(), loss)])
    }

    fn export(&self, out: &mut Vec<(String, Tensor)>) -> Result<serde_json::Value> {
        self.model.export("intrinsic.e3b", out);
        Ok(serde_json::to_value(E3bState {
            memories: self.memories.clone(),
            scale: self.scale.clone(),
        })?)
    }

    fn import(&mut self, tensors: &TensorMap, state: serde_json::Value) -> Result<()> {
        let state: E3bState = serde_json::from_value(state)
            .map_err(|e| anyhow!("checkpoint E3B state is malformed: {e}"))?;
        ensure!(
            state.memories.len() == self.memories.len()
                && state
                    .memories
                    .iter()
                    .all(|m| m.dim == self.config.latent_dim && m.inverse.len() == m.dim * m.dim),
            "checkpoint E3B memories do not match the run's environments and latent size"
        );
        self.model.import("intrinsic.e3b", tensors)?;
        self.memories = state.memories;
        self.scale = state.scale;
        Ok(())
    }

    fn is_finite(&self) -> bool {
        self.model.is_finite()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Kind;

    #[test]
    fn sherman_morrison_matches_the_explicit_inverse_and_resets() {
        let (dim, ridge) = (4, 0.1);
        let mut memory = EllipticalMemory::new(dim, ridge);
        let mut rng = Rng::new(2);
        let mut cov = Tensor::eye(dim as i64, (Kind::Double, tch::Device::Cpu)) * ridge;
        for _ in 0..6 {
            let h: Vec<f64> = (0..dim).map(|_| rng.normal()).collect();
            let ht = Tensor::from_slice(&h);
            let explicit_b = ht.dot(&cov.inverse().mv(&ht)).double_value(&[]);
            let b = memory.observe(&h);
            assert!(
                (b - explicit_b).abs() < 1e-9 * explicit_b.max(1.0),
                "{b} vs {explicit_b}"
            );
            cov += ht.outer(&ht);
            let want = Vec::<f64>::try_from(cov.inverse().reshape([-1])).unwrap();
            for (a, w) in memory.inverse().iter().zip(&want) {
                assert!((a - w).abs() < 1e-9 * w.abs().max(1.0), "{a} vs {w}");
            }
        }
        memory.reset();
        let fresh = EllipticalMemory::new(dim, ridge);
        assert_eq!(memory, fresh);
        // A fresh memory's bonus is |h|²/ridge.
        assert!((memory.observe(&[1.0, 0.0, 2.0, 0.0]) - 50.0).abs() < 1e-12);
    }

    #[test]
    fn memory_resets_at_an_episode_end_in_compute() {
        let (obs_dim, n_envs) = (3, 2);
        let coefficient = Coefficient::new(1.0, 0.0).unwrap();
        let mut e3b = E3b::new(obs_dim, 1, n_envs, coefficient, &E3bConfig::default(), 1).unwrap();
        // The same observation four times in env 0, with an episode end after the second.
        let obs: Vec<f32> = [0.5f32, -1.0, 2.0].repeat(8);
        let actions = vec![0.0f32; 8];
        let dones = [false, false, true, false, false, false, false, false];
        let rollout = Rollout {
            obs: &obs,
            actions: &actions,
            next_obs: &obs,
            dones: &dones,
            obs_dim,
            action_dim: 1,
            n_envs,
            len: 8,
        };
        let bonus = e3b.compute(&rollout).unwrap().total;
        // Env 0 is at indices 0, 2, 4, 6; its episode ended at index 2, so index 4 starts afresh.
        assert!((bonus[4] - bonus[0]).abs() < 1e-6);
        assert!(bonus[2] < bonus[0] && bonus[6] < bonus[4]);
        // Env 1 (indices 1, 3, 5, 7) never reset: its bonus keeps falling.
        assert!(bonus[7] < bonus[5] && bonus[5] < bonus[3]);
    }
}
