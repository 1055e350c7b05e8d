//! Random network distillation (Burda et al.) on a chosen subset of the observation.
//!
//! A fixed, orthogonally initialised target network maps a normalised state to a feature vector; a
//! predictor network is trained with Adam to reproduce it. The bonus of a state is the squared error of
//! the prediction, so it is large on states unlike those trained on and falls as they are revisited.
//! States are normalised component-wise by a running mean and std and clipped to [−clip, clip];
//! bonuses are divided by a running estimate of their own standard deviation (paper eq. (2) and the
//! text around it).

use anyhow::{ensure, Context, Result};
use serde::{Deserialize, Serialize};
use tch::{nn, Device, Kind, Tensor};

use crate::net::{self, Activation, Adam, Mlp, TensorMap};
use crate::rng::Rng;
use crate::stats::RunningMeanStd;

/// RND network and training settings. Defaults follow RLeXplore's RND for vector observations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RndConfig {
    /// Width of the hidden layers of target and predictor (ReLU MLPs).
    pub hidden_size: usize,
    /// Hidden layers of the target network; the predictor gets one more, so it is not the target's twin.
    pub target_hidden_layers: usize,
    /// Size of the feature vector both networks output.
    pub latent_dim: usize,
    /// Adam learning rate of the predictor.
    pub learning_rate: f64,
    /// Minibatch size of the predictor's training on a rollout.
    pub batch_size: usize,
    /// Passes over the rollout's states per update.
    pub epochs: usize,
    /// Normalised states are clipped to [−obs_clip, obs_clip].
    pub obs_clip: f64,
}

impl Default for RndConfig {
    fn default() -> Self {
        RndConfig {
            hidden_size: 256,
            target_hidden_layers: 1,
            latent_dim: 128,
            learning_rate: 1e-3,
            batch_size: 256,
            epochs: 1,
            obs_clip: 5.0,
        }
    }
}

impl RndConfig {
    pub fn validate(&self) -> Result<()> {
        ensure!(
            self.hidden_size > 0 && self.latent_dim > 0,
            "RND layer sizes must be positive"
        );
        ensure!(
            self.batch_size > 0 && self.epochs > 0,
            "RND batch_size and epochs must be positive"
        );
        ensure!(
            self.learning_rate.is_finite() && self.learning_rate > 0.0,
            "RND learning_rate must be positive"
        );
        ensure!(
            self.obs_clip.is_finite() && self.obs_clip > 0.0,
            "RND obs_clip must be positive"
        );
        Ok(())
    }
}

/// One RND bonus over the observation entries `indices`.
#[derive(Debug)]
pub struct Rnd {
    indices: Vec<usize>,
    config: RndConfig,
    target_store: nn::VarStore,
    target: Mlp,
    predictor_store: nn::VarStore,
    predictor: Mlp,
    adam: Adam,
    obs_stats: RunningMeanStd,
    bonus_stats: RunningMeanStd,
    rng: Rng,
}

/// Serialisable, non-tensor part of an [`Rnd`]'s state.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RndStats {
    pub obs_stats: RunningMeanStd,
    pub bonus_stats: RunningMeanStd,
    pub rng: Rng,
}

impl Rnd {
    pub fn new(indices: Vec<usize>, config: RndConfig, seed: u64) -> Result<Self> {
        config.validate()?;
        ensure!(
            !indices.is_empty(),
            "an RND module needs at least one observation entry"
        );
        let mut rng = Rng::new(seed);
        let input = indices.len();
        let mut target_sizes = vec![input];
        target_sizes.extend(std::iter::repeat_n(
            config.hidden_size,
            config.target_hidden_layers,
        ));
        target_sizes.push(config.latent_dim);
        let mut predictor_sizes = vec![input];
        predictor_sizes.extend(std::iter::repeat_n(
            config.hidden_size,
            config.target_hidden_layers + 1,
        ));
        predictor_sizes.push(config.latent_dim);

        let gain = 2f64.sqrt();
        let mut target_store = nn::VarStore::new(Device::Cpu);
        let target = Mlp::new(
            &target_store.root(),
            &target_sizes,
            Activation::Relu,
            gain,
            gain,
            &mut rng,
        )?;
        target_store.freeze();
        let predictor_store = nn::VarStore::new(Device::Cpu);
        let predictor = Mlp::new(
            &predictor_store.root(),
            &predictor_sizes,
            Activation::Relu,
            gain,
            gain,
            &mut rng,
        )?;
        let adam = Adam::new(
            &net::named_variables(&predictor_store),
            config.learning_rate,
            1e-8,
        );
        Ok(Rnd {
            obs_stats: RunningMeanStd::new(input),
            bonus_stats: RunningMeanStd::new(1),
            indices,
            config,
            target_store,
            target,
            predictor_store,
            predictor,
            adam,
            rng,
        })
    }

    pub fn indices(&self) -> &[usize] {
        &self.indices
    }

    /// The module's entries of each row of a row-major `rows × obs_dim` batch, as f64.
    fn select(&self, obs: &[f32], obs_dim: usize) -> Result<Vec<f64>> {
        ensure!(
            obs_dim > 0 && obs.len().is_multiple_of(obs_dim),
            "batch is not a whole number of observations"
        );
        let max = self.indices.iter().copied().max().unwrap_or(0);
        ensure!(
            max < obs_dim,
            "RND index {max} is outside observations of length {obs_dim}"
        );
        let mut out = Vec::with_capacity(obs.len() / obs_dim * self.indices.len());
        for row in obs.chunks_exact(obs_dim) {
            out.extend(self.indices.iter().map(|&i| row[i] as f64));
        }
        ensure!(
            out.iter().all(|x| x.is_finite()),
            "RND given a non-finite observation"
        );
        Ok(out)
    }

    /// Normalises and clips selected states with the current statistics.
    fn normalised(&self, selected: &[f64]) -> Result<Tensor> {
        let dim = self.indices.len();
        let clip = self.config.obs_clip;
        let values: Vec<f32> = selected
            .chunks_exact(dim)
            .flat_map(|row| {
                row.iter().enumerate().map(|(j, x)| {
                    ((x - self.obs_stats.mean[j]) / self.obs_stats.std(j)).clamp(-clip, clip) as f32
                })
            })
            .collect();
        net::batch_tensor(&values, selected.len() / dim, dim)
    }

    /// Squared prediction error per row, before the bonus normalisation.
    fn squared_error(&self, x: &Tensor) -> Tensor {
        (self.predictor.forward(x) - self.target.forward(x))
            .pow_tensor_scalar(2)
            .sum_dim_intlist([1i64].as_slice(), false, Kind::Float)
    }

    /// Raw bonus (squared error, no bonus scaling) of the given observations under the current
    /// statistics; nothing is updated. Useful to watch novelty fall.
    pub fn raw_bonus(&self, obs: &[f32], obs_dim: usize) -> Result<Vec<f32>> {
        let x = self.normalised(&self.select(obs, obs_dim)?)?;
        tch::no_grad(|| net::tensor_to_vec(&self.squared_error(&x)))
    }

    /// Bonuses of a rollout's next observations: updates the state statistics with them, computes the
    /// squared errors, updates the bonus statistics and divides by the bonus std.
    pub fn compute(&mut self, next_obs: &[f32], obs_dim: usize) -> Result<Vec<f32>> {
        let selected = self.select(next_obs, obs_dim)?;
        self.obs_stats.update(&selected)?;
        let x = self.normalised(&selected)?;
        let raw = tch::no_grad(|| net::tensor_to_vec(&self.squared_error(&x)))?;
        let raw64: Vec<f64> = raw.iter().map(|&r| r as f64).collect();
        self.bonus_stats
            .update(&raw64)
            .context("RND bonus diverged")?;
        let std = self.bonus_stats.std(0);
        Ok(raw.iter().map(|&r| (r as f64 / std) as f32).collect())
    }

    /// Trains the predictor on the given observations; returns the mean training loss.
    pub fn update(&mut self, next_obs: &[f32], obs_dim: usize) -> Result<f64> {
        let x = self.normalised(&self.select(next_obs, obs_dim)?)?;
        let rows = x.size()[0] as usize;
        let mut total = 0.0;
        let mut batches = 0usize;
        for _ in 0..self.config.epochs {
            let order = self.rng.permutation(rows);
            for chunk in order.chunks(self.config.batch_size) {
                let idx = Tensor::from_slice(&chunk.iter().map(|&i| i as i64).collect::<Vec<_>>());
                let xb = x.index_select(0, &idx);
                let target = tch::no_grad(|| self.target.forward(&xb));
                let loss = (self.predictor.forward(&xb) - target)
                    .pow_tensor_scalar(2)
                    .mean(Kind::Float);
                let value = loss.double_value(&[]);
                ensure!(value.is_finite(), "RND predictor loss is {value}");
                self.adam.zero_grad();
                loss.backward();
                self.adam.step();
                total += value;
                batches += 1;
            }
        }
        Ok(if batches == 0 {
            0.0
        } else {
            total / batches as f64
        })
    }

    pub fn stats(&self) -> RndStats {
        RndStats {
            obs_stats: self.obs_stats.clone(),
            bonus_stats: self.bonus_stats.clone(),
            rng: self.rng.clone(),
        }
    }

    pub fn export(&self, prefix: &str, out: &mut Vec<(String, Tensor)>) {
        net::export_variables(
            &net::named_variables(&self.target_store),
            &format!("{prefix}.target"),
            out,
        );
        net::export_variables(
            &net::named_variables(&self.predictor_store),
            &format!("{prefix}.predictor"),
            out,
        );
        self.adam.export(&format!("{prefix}.adam"), out);
    }

    pub fn import(&mut self, prefix: &str, tensors: &TensorMap, stats: RndStats) -> Result<()> {
        ensure!(
            stats.obs_stats.dim() == self.indices.len() && stats.bonus_stats.dim() == 1,
            "checkpoint RND statistics do not match the module's input size"
        );
        net::import_variables(
            &net::named_variables(&self.target_store),
            &format!("{prefix}.target"),
            tensors,
        )?;
        net::import_variables(
            &net::named_variables(&self.predictor_store),
            &format!("{prefix}.predictor"),
            tensors,
        )?;
        self.adam.import(&format!("{prefix}.adam"), tensors)?;
        self.obs_stats = stats.obs_stats;
        self.bonus_stats = stats.bonus_stats;
        self.rng = stats.rng;
        Ok(())
    }

    /// Parameters of both networks are finite.
    pub fn is_finite(&self) -> bool {
        net::all_finite(&net::named_variables(&self.target_store))
            && net::all_finite(&net::named_variables(&self.predictor_store))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn states(seed: u64, rows: usize, dim: usize) -> Vec<f32> {
        let mut rng = Rng::new(seed);
        (0..rows * dim).map(|_| rng.normal() as f32).collect()
    }

    #[test]
    fn bonus_falls_on_revisited_states_and_stays_high_on_new_ones() {
        let dim = 4;
        let mut rnd = Rnd::new((0..dim).collect(), RndConfig::default(), 11).unwrap();
        let visited = states(1, 512, dim);
        // Novel states lie far from the visited cloud (but inside the clip range).
        let novel: Vec<f32> = states(2, 64, dim).iter().map(|x| x * 0.3 + 3.0).collect();
        rnd.compute(&visited, dim).unwrap();
        let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len() as f32;
        let before = mean(&rnd.raw_bonus(&visited, dim).unwrap());
        for _ in 0..40 {
            rnd.update(&visited, dim).unwrap();
        }
        let after = mean(&rnd.raw_bonus(&visited, dim).unwrap());
        let novel_after = mean(&rnd.raw_bonus(&novel, dim).unwrap());
        assert!(after < 0.2 * before, "visited bonus {before} -> {after}");
        assert!(
            novel_after > 3.0 * after,
            "novel {novel_after} vs visited {after}"
        );
    }

    #[test]
    fn compute_divides_by_the_running_bonus_std_and_selects_indices() {
        let obs_dim = 5;
        let mut rnd = Rnd::new(vec![1, 3], RndConfig::default(), 4).unwrap();
        let batch = states(9, 256, obs_dim);
        let bonus = rnd.compute(&batch, obs_dim).unwrap();
        let raw = rnd.raw_bonus(&batch, obs_dim).unwrap();
        let std = rnd.stats().bonus_stats.std(0) as f32;
        for (b, r) in bonus.iter().zip(&raw) {
            assert!(
                (b * std - r).abs() <= 1e-4 * r.abs().max(1.0),
                "{b} * {std} vs {r}"
            );
        }
        // Entries outside the index set do not change the bonus.
        let mut changed = batch.clone();
        for row in changed.chunks_exact_mut(obs_dim) {
            row[0] += 100.0;
            row[4] -= 7.0;
        }
        assert_eq!(raw, rnd.raw_bonus(&changed, obs_dim).unwrap());
        assert!(rnd.raw_bonus(&[f32::NAN; 5], obs_dim).is_err());
        assert!(rnd.raw_bonus(&batch, 3).is_err());
    }

    #[test]
    fn observation_normaliser_clips_to_the_range() {
        let mut rnd = Rnd::new(vec![0], RndConfig::default(), 4).unwrap();
        rnd.compute(&[0.0, 1.0, -1.0, 0.5], 1).unwrap();
        let x = rnd.normalised(&[1e6, -1e6, 0.0]).unwrap();
        let v = net::tensor_to_vec(&x).unwrap();
        assert_eq!(v[0], 5.0);
        assert_eq!(v[1], -5.0);
        assert!(v[2].abs() < 1.0);
    }
}
