//! Pseudo-counts from an episodic memory of embeddings (NGU's episodic novelty, as RLeXplore's
//! `PseudoCounts`): the k nearest neighbours of an observation's embedding among the embeddings seen
//! earlier in the same episode give a kernel sum s, and the bonus is 1/s (0 when s exceeds a cap).
//! The memory is cleared at episode ends; the embedding is an inverse-dynamics encoder.
//!
//! Squared neighbour distances are divided by their running mean as rllte-core 1.0.1 keeps it
//! (the paper's stack): a mean that starts at 0 and moves once per rollout, after the rollout's
//! bonuses are made, with every k-NN distance of that rollout. So in the first rollout every
//! distance is divided by about 1e-8, each kernel is about 0, s ≈ c and the raw bonus is ≈ 1/c
//! (1000 by default) wherever the memory is not empty; those values enter the running std that
//! scales every later bonus ([`BonusScale`]), which keeps later scaled bonuses small for a long
//! time. That is rllte's behaviour, kept on purpose (`docs/intrinsic.md`).

use anyhow::{anyhow, ensure, Result};
use serde::{Deserialize, Serialize};
use tch::Tensor;

use crate::inverse_dynamics::{ActionLoss, InverseDynamics};
use crate::module::{Bonus, IntrinsicReward, Rollout};
use crate::net::{self, TensorMap, WeightInit};
use crate::rnd::ObsNormaliser;
use crate::scale::{BonusScale, Coefficient};
use softmanip_seeds::Rng;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PseudoCountsConfig {
    /// Size of the embedding.
    pub latent_dim: usize,
    /// Adam learning rate of the inverse-dynamics encoder.
    pub learning_rate: f64,
    /// Minibatch size of the encoder's training (one shuffled pass per rollout).
    pub batch_size: usize,
    /// Share of each minibatch's samples that train the encoder (a random mask).
    pub update_proportion: f64,
    /// Nearest neighbours in the kernel sum.
    pub k: usize,
    /// Normalised squared distances below this count as the same cluster (distance 0).
    pub kernel_cluster_distance: f64,
    /// ε of the inverse kernel ε / (d + ε).
    pub kernel_epsilon: f64,
    /// Pseudo-count constant c added to √(Σ kernel).
    pub c: f64,
    /// Similarity cap: a state whose s exceeds it gets no bonus.
    pub max_similarity: f64,
    /// Embeddings one environment's episodic memory holds at most (oldest dropped first).
    pub memory_capacity: usize,
    /// Normalise observations by running statistics (off in RLeXplore's PseudoCounts, on inside NGU).
    pub obs_norm: bool,
    /// How the encoder and its head start (rllte: orthogonal; NGU passes PyTorch's default).
    pub weight_init: WeightInit,
}

impl Default for PseudoCountsConfig {
    fn default() -> Self {
        PseudoCountsConfig {
            latent_dim: 32,
            learning_rate: 1e-3,
            batch_size: 256,
            update_proportion: 1.0,
            k: 10,
            kernel_cluster_distance: 0.008,
            kernel_epsilon: 1e-4,
            c: 1e-3,
            max_similarity: 8.0,
            memory_capacity: 1000,
            obs_norm: false,
            weight_init: WeightInit::Orthogonal,
        }
    }
}

impl PseudoCountsConfig {
    pub fn validate(&self) -> Result<()> {
        ensure!(
            (1..=1024).contains(&self.latent_dim),
            "pseudo_counts.latent_dim must lie in 1..=1024"
        );
        ensure!(
            self.learning_rate.is_finite() && self.learning_rate > 0.0 && self.learning_rate < 1.0,
            "pseudo_counts.learning_rate must lie in (0, 1)"
        );
        ensure!(
            self.batch_size > 0 && self.k > 0 && (1..=1_000_000).contains(&self.memory_capacity),
            "pseudo_counts.batch_size and k must be positive and memory_capacity in 1..=1000000"
        );
        ensure!(
            self.update_proportion > 0.0 && self.update_proportion <= 1.0,
            "pseudo_counts.update_proportion must lie in (0, 1]"
        );
        for (name, v) in [
            ("kernel_cluster_distance", self.kernel_cluster_distance),
            ("kernel_epsilon", self.kernel_epsilon),
            ("c", self.c),
            ("max_similarity", self.max_similarity),
        ] {
            ensure!(
                v.is_finite() && v > 0.0,
                "pseudo_counts.{name} must be positive"
            );
        }
        Ok(())
    }
}

/// One environment's embeddings of the current episode and the running mean of the k-NN squared
/// distances (shared by all environments) that normalises them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodicMemory {
    pub embeddings: Vec<Vec<f32>>,
}

/// Running mean of squared neighbour distances, as rllte's `TorchRunningMeanStd` keeps it: mean 0
/// and count 1e-4 at the start, moved by whole batches (one per rollout).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DistanceMean {
    pub mean: f64,
    pub count: f64,
}

impl Default for DistanceMean {
    fn default() -> Self {
        DistanceMean {
            mean: 0.0,
            count: 1e-4,
        }
    }
}

impl DistanceMean {
    /// Merges a batch of distances (the parallel mean update); an empty batch changes nothing.
    pub fn update_batch(&mut self, d: &[f64]) {
        if d.is_empty() {
            return;
        }
        let n = d.len() as f64;
        let batch_mean = d.iter().sum::<f64>() / n;
        let total = self.count + n;
        self.mean += (batch_mean - self.mean) * n / total;
        self.count = total;
    }

    /// What distances are divided by (rllte adds 1e-8).
    pub fn divisor(&self) -> f64 {
        self.mean + 1e-8
    }
}

/// The pseudo-count bonus of embedding `h` against `memory` (paper formula, see the module docs),
/// its squared distances divided by `divisor`; the k nearest squared distances are appended to
/// `distances` (for the mean's next update). Empty memory: 0.
pub fn episodic_bonus(
    h: &[f32],
    memory: &[Vec<f32>],
    divisor: f64,
    distances: &mut Vec<f64>,
    config: &PseudoCountsConfig,
) -> f64 {
    if memory.is_empty() {
        return 0.0;
    }
    let mut d: Vec<f64> = memory
        .iter()
        .map(|m| {
            m.iter()
                .zip(h)
                .map(|(a, b)| ((a - b) as f64).powi(2))
                .sum::<f64>()
        })
        .collect();
    d.sort_by(|a, b| a.total_cmp(b));
    d.truncate(config.k);
    distances.extend_from_slice(&d);
    let kernel_sum: f64 = d
        .iter()
        .map(|&x| {
            let x = (x / divisor - config.kernel_cluster_distance).max(0.0);
            config.kernel_epsilon / (x + config.kernel_epsilon)
        })
        .sum();
    let s = kernel_sum.sqrt() + config.c;
    if !s.is_finite() || s > config.max_similarity {
        0.0
    } else {
        1.0 / s
    }
}

pub struct PseudoCounts {
    config: PseudoCountsConfig,
    model: InverseDynamics,
    normaliser: Option<ObsNormaliser>,
    memories: Vec<EpisodicMemory>,
    distance_mean: DistanceMean,
    scale: BonusScale,
    rng: Rng,
}

#[derive(Serialize, Deserialize)]
struct PseudoCountsState {
    memories: Vec<EpisodicMemory>,
    distance_mean: DistanceMean,
    scale: BonusScale,
    rng: Rng,
    normaliser: Option<ObsNormaliser>,
}

impl PseudoCounts {
    pub fn new(
        obs_dim: usize,
        action_dim: usize,
        n_envs: usize,
        coefficient: Coefficient,
        config: &PseudoCountsConfig,
        seed: u64,
    ) -> Result<Self> {
        config.validate()?;
        let mut rng = Rng::new(seed);
        let model = InverseDynamics::new(
            obs_dim,
            action_dim,
            config.latent_dim,
            config.learning_rate,
            config.weight_init,
            &mut rng,
        )?;
        let normaliser = if config.obs_norm {
            Some(ObsNormaliser::new((0..obs_dim).collect(), 5.0)?)
        } else {
            None
        };
        Ok(PseudoCounts {
            config: config.clone(),
            model,
            normaliser,
            memories: vec![
                EpisodicMemory {
                    embeddings: Vec::new()
                };
                n_envs
            ],
            distance_mean: DistanceMean::default(),
            scale: BonusScale::new(coefficient),
            rng,
        })
    }

    fn input(&self, obs: &[f32], obs_dim: usize) -> Result<Tensor> {
        match &self.normaliser {
            Some(n) => n.normalise(obs, obs_dim),
            None => net::batch_tensor(obs, obs.len() / obs_dim, obs_dim),
        }
    }

    /// Unscaled episodic bonuses of a rollout (NGU multiplies these by its lifelong factor).
    pub fn raw(&mut self, rollout: &Rollout<'_>) -> Result<Vec<f32>> {
        rollout.check()?;
        ensure!(
            rollout.n_envs == self.memories.len(),
            "pseudo-counts was built for {} environments, the rollout has {}",
            self.memories.len(),
            rollout.n_envs
        );
        // rllte embeds each observation as it is watched, with the statistics of before the
        // rollout, and then (in `compute`) moves the statistics with the rollout's observations.
        let x = self.input(rollout.obs, rollout.obs_dim)?;
        let h = net::tensor_to_vec(&self.model.embed(&x))?;
        if let Some(n) = &mut self.normaliser {
            let selected = n.select(rollout.obs, rollout.obs_dim)?;
            n.update(&selected)?;
        }
        let dim = self.config.latent_dim;
        let mut raw = vec![0f32; rollout.len];
        // The whole rollout sees the mean as it stood at its start (rllte moves it in `compute`).
        let divisor = self.distance_mean.divisor();
        let mut distances = Vec::new();
        for (i, (h, done)) in h.chunks_exact(dim).zip(rollout.dones).enumerate() {
            let memory = &mut self.memories[i % rollout.n_envs];
            raw[i] =
                episodic_bonus(h, &memory.embeddings, divisor, &mut distances, &self.config) as f32;
            if memory.embeddings.len() == self.config.memory_capacity {
                memory.embeddings.remove(0);
            }
            memory.embeddings.push(h.to_vec());
            if *done {
                memory.embeddings.clear();
            }
        }
        self.distance_mean.update_batch(&distances);
        Ok(raw)
    }

    pub fn scale(&mut self, raw: &[f32]) -> Result<Vec<f32>> {
        self.scale.scale(raw)
    }

    /// The observation warm-up (when this module normalises), in rllte's 128-step blocks.
    pub fn warmup_stats(&mut self, next_obs: &[f32], obs_dim: usize, n_envs: usize) -> Result<()> {
        if let Some(n) = &mut self.normaliser {
            let selected = n.select(next_obs, obs_dim)?;
            n.warm_up(&selected, n_envs)?;
        }
        Ok(())
    }
}

impl IntrinsicReward for PseudoCounts {
    fn uses_actions(&self) -> bool {
        true
    }

    fn name(&self) -> &str {
        "pseudo-counts"
    }

    fn wants_warmup(&self) -> bool {
        self.normaliser.is_some()
    }

    fn warmup(&mut self, rollout: &Rollout<'_>) -> Result<()> {
        self.warmup_stats(rollout.next_obs, rollout.obs_dim, rollout.n_envs)
    }

    fn compute(&mut self, rollout: &Rollout<'_>) -> Result<Bonus> {
        let raw = self.raw(rollout)?;
        Bonus::single(self.scale.scale(&raw)?)
    }

    fn update(&mut self, rollout: &Rollout<'_>) -> Result<Vec<(String, f64)>> {
        rollout.check()?;
        let obs = self.input(rollout.obs, rollout.obs_dim)?;
        let next = self.input(rollout.next_obs, rollout.obs_dim)?;
        let actions = net::batch_tensor(rollout.actions, rollout.len, rollout.action_dim)?;
        let order = self.rng.permutation(rollout.len);
        let (mut total, mut batches) = (0.0, 0usize);
        for chunk in order.chunks(self.config.batch_size) {
            let idx = net::index_tensor(chunk);
            let mask = (self.config.update_proportion < 1.0).then(|| {
                let keep: Vec<f32> = chunk
                    .iter()
                    .map(|_| (self.rng.uniform() < self.config.update_proportion) as u8 as f32)
                    .collect();
                Tensor::from_slice(&keep)
            });
            // rllte's masked loss with the mask expanded over the action dimensions (its 1.0.1
            // does not broadcast there): per sample the sum over action dimensions (as E3B's).
            total += self.model.train_step(
                &obs.index_select(0, &idx),
                &next.index_select(0, &idx),
                &actions.index_select(0, &idx),
                mask.as_ref(),
                ActionLoss::SumOverActions,
            )?;
            batches += 1;
        }
        Ok(vec![(
            "inverse_dynamics_loss".into(),
            total / batches.max(1) as f64,
        )])
    }

    fn export(&self, out: &mut Vec<(String, Tensor)>) -> Result<serde_json::Value> {
        self.model.export("intrinsic.pseudo_counts", out);
        Ok(serde_json::to_value(PseudoCountsState {
            memories: self.memories.clone(),
            distance_mean: self.distance_mean.clone(),
            scale: self.scale.clone(),
            rng: self.rng.clone(),
            normaliser: self.normaliser.clone(),
        })?)
    }

    fn import(&mut self, tensors: &TensorMap, state: serde_json::Value) -> Result<()> {
        let state: PseudoCountsState = serde_json::from_value(state)
            .map_err(|e| anyhow!("checkpoint pseudo-counts state is malformed: {e}"))?;
        ensure!(
            state.memories.len() == self.memories.len()
                && state.normaliser.is_some() == self.normaliser.is_some()
                && state.memories.iter().all(|m| m
                    .embeddings
                    .iter()
                    .all(|h| h.len() == self.config.latent_dim)),
            "checkpoint pseudo-counts state does not match the run's environments and latent size"
        );
        self.model.import("intrinsic.pseudo_counts", tensors)?;
        self.memories = state.memories;
        self.distance_mean = state.distance_mean;
        self.scale = state.scale;
        self.rng = state.rng;
        self.normaliser = state.normaliser;
        Ok(())
    }

    fn is_finite(&self) -> bool {
        self.model.is_finite()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernel_and_inverse_count_on_a_three_embedding_memory() {
        let config = PseudoCountsConfig::default();
        let memory = vec![vec![0.0f32, 0.0], vec![1.0, 0.0], vec![0.0, 2.0]];
        let h = [0.0f32, 1.0];
        // Squared distances 1, 2, 1 (k = 10 keeps all three), divided by the mean given.
        let mut distances = Vec::new();
        let bonus = episodic_bonus(&h, &memory, 4.0 / 3.0, &mut distances, &config);
        assert_eq!(distances, [1.0, 1.0, 2.0]);
        let kernel = |d: f64| {
            let x: f64 = (d / (4.0 / 3.0) - 0.008f64).max(0.0);
            1e-4 / (x + 1e-4)
        };
        let s = (kernel(1.0) + kernel(2.0) + kernel(1.0)).sqrt() + 1e-3;
        assert!((bonus - 1.0 / s).abs() < 1e-12, "{bonus} vs {}", 1.0 / s);
        // Empty memory: no neighbours, no bonus, no distance.
        assert_eq!(episodic_bonus(&h, &[], 1.0, &mut distances, &config), 0.0);
        assert_eq!(distances.len(), 3);
    }

    #[test]
    fn the_distance_mean_starts_at_zero_and_moves_per_batch_as_rllte_s() {
        let mut dm = DistanceMean::default();
        assert_eq!((dm.mean, dm.count), (0.0, 1e-4));
        assert_eq!(dm.divisor(), 1e-8);
        // TorchRunningMeanStd: mean + (batch_mean - mean) * n / (count + n).
        dm.update_batch(&[1.0, 2.0, 3.0]);
        let first = 2.0 * 3.0 / (1e-4 + 3.0);
        assert!((dm.mean - first).abs() < 1e-15, "{}", dm.mean);
        dm.update_batch(&[]);
        assert!(
            (dm.mean - first).abs() < 1e-15,
            "an empty batch moves nothing"
        );
        dm.update_batch(&[10.0]);
        let second = first + (10.0 - first) * 1.0 / (1e-4 + 3.0 + 1.0);
        assert!((dm.mean - second).abs() < 1e-12, "{}", dm.mean);
        assert!((dm.count - 4.0001).abs() < 1e-12);
    }

    /// rllte's first rollout: distances divided by ~1e-8 give kernels of ~0, s ≈ c, and a raw
    /// bonus just under 1/c = 1000 at every step whose episode memory is not empty; the mean moves
    /// only after the rollout, so the second rollout's bonuses are ordinary.
    #[test]
    fn the_first_rollout_gives_about_one_over_c_then_the_mean_takes_over() {
        let coefficient = Coefficient::new(1.0, 0.0).unwrap();
        let config = PseudoCountsConfig::default();
        let mut pc = PseudoCounts::new(3, 2, 2, coefficient, &config, 5).unwrap();
        let mut rng = Rng::new(9);
        let len = 64;
        let obs: Vec<f32> = (0..len * 3).map(|_| rng.uniform() as f32).collect();
        let dones: Vec<bool> = (0..len).map(|i| i == 40 || i == 41).collect();
        let rollout = Rollout {
            obs: &obs,
            actions: &vec![0.0; len * 2],
            next_obs: &obs,
            dones: &dones,
            obs_dim: 3,
            action_dim: 2,
            n_envs: 2,
            len,
        };
        let first = pc.raw(&rollout).unwrap();
        for (i, &b) in first.iter().enumerate() {
            // Each environment's memory is empty at its first step and after its episode end
            // (entries 0, 1, then 42, 43).
            if [0, 1, 42, 43].contains(&i) {
                assert_eq!(b, 0.0, "entry {i}");
            } else {
                // s = c + √(Σ ε/(d/1e-8 + ε)) is c plus a few percent at most.
                assert!(b > 900.0 && b <= 1000.0, "entry {i}: {b}");
            }
        }
        assert!(pc.distance_mean.mean > 0.0 && pc.distance_mean.count > 1.0);
        let second = pc.raw(&rollout).unwrap();
        assert!(
            second.iter().all(|&b| b < 100.0),
            "with the mean in place the kernels count neighbours: {second:?}"
        );
    }

    #[test]
    fn a_state_seen_many_times_gets_no_bonus_past_the_similarity_cap() {
        let config = PseudoCountsConfig {
            k: 100,
            ..PseudoCountsConfig::default()
        };
        let mut distances = Vec::new();
        // 70 identical embeddings: each kernel is 1, s = √70 + c > 8.
        let memory = vec![vec![0.5f32, 0.5]; 70];
        assert_eq!(
            episodic_bonus(&[0.5, 0.5], &memory, 1.0, &mut distances, &config),
            0.0
        );
        // 60 of them: s = √60 + c ≈ 7.747 < 8, so the bonus is 1/s.
        let memory = vec![vec![0.5f32, 0.5]; 60];
        let b = episodic_bonus(&[0.5, 0.5], &memory, 1.0, &mut distances, &config);
        assert!((b - 1.0 / (60f64.sqrt() + 1e-3)).abs() < 1e-12);
    }

    #[test]
    fn memory_is_cleared_at_an_episode_end() {
        let coefficient = Coefficient::new(1.0, 0.0).unwrap();
        let config = PseudoCountsConfig::default();
        let mut pc = PseudoCounts::new(2, 1, 1, coefficient, &config, 3).unwrap();
        let obs: Vec<f32> = vec![0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8];
        let dones = [false, true, false, false];
        let rollout = Rollout {
            obs: &obs,
            actions: &[0.0; 4],
            next_obs: &obs,
            dones: &dones,
            obs_dim: 2,
            action_dim: 1,
            n_envs: 1,
            len: 4,
        };
        let raw = pc.raw(&rollout).unwrap();
        // First step of each episode has an empty memory.
        assert_eq!(raw[0], 0.0);
        assert_eq!(raw[2], 0.0);
        assert!(raw[1] > 0.0 && raw[3] > 0.0);
        assert_eq!(pc.memories[0].embeddings.len(), 2);
    }
}
