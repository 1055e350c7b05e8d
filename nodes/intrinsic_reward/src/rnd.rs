//! Random network distillation (Burda et al.) on a chosen subset of the observation, built as
//! RLeXplore builds it for vector observations.
//!
//! A frozen, orthogonally initialised target network maps a normalised state to a latent vector; a
//! predictor of the same shape (obs → 256 → ReLU → 128) is trained with Adam to reproduce it. The raw
//! bonus of a state is the squared prediction error averaged over the latent dimensions, so it is
//! large on states unlike those trained on and falls as they are revisited. States are normalised
//! component-wise by a running mean and variance (warmed up with random-action steps before
//! training) and clipped to [−clip, clip]. Scaling of raw bonuses lives in [`crate::scale`].

use anyhow::{ensure, Result};
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

use crate::net::{self, Net, TensorMap, WeightInit};
use crate::stats::RunningMeanStd;
use softmanip_seeds::Rng;

/// RND network and training settings. Defaults are RLeXplore's RND for vector observations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RndConfig {
    /// Width of the hidden layers of target and predictor (ReLU MLPs).
    pub hidden_size: usize,
    /// Hidden layers of the target network (RLeXplore: 1).
    pub hidden_layers: usize,
    /// Extra hidden layers of the predictor beyond the target's. RLeXplore uses 0 (same shape);
    /// Burda et al.'s original RND gives the predictor more capacity than the target.
    pub predictor_extra_layers: usize,
    /// Size of the latent vector both networks output.
    pub latent_dim: usize,
    /// Adam learning rate of the predictor.
    pub learning_rate: f64,
    /// Minibatch size of the predictor's training on a rollout.
    pub batch_size: usize,
    /// Passes over the rollout's states per update.
    pub epochs: usize,
    /// Normalised states are clipped to [−obs_clip, obs_clip].
    pub obs_clip: f64,
    /// Initial weights of both networks (RLeXplore's RND: orthogonal; inside its NGU: PyTorch's
    /// default).
    pub weight_init: WeightInit,
}

impl Default for RndConfig {
    fn default() -> Self {
        RndConfig {
            hidden_size: 256,
            hidden_layers: 1,
            predictor_extra_layers: 0,
            latent_dim: 128,
            learning_rate: 1e-3,
            batch_size: 256,
            epochs: 1,
            obs_clip: 5.0,
            weight_init: WeightInit::Orthogonal,
        }
    }
}

impl RndConfig {
    pub fn validate(&self) -> Result<()> {
        ensure!(
            (1..=4096).contains(&self.hidden_size) && (1..=4096).contains(&self.latent_dim),
            "RND hidden_size and latent_dim must lie in 1..=4096"
        );
        ensure!(
            self.hidden_layers <= 8 && self.predictor_extra_layers <= 8,
            "RND hidden_layers and predictor_extra_layers must be at most 8"
        );
        ensure!(
            (1..=1 << 20).contains(&self.batch_size) && (1..=1000).contains(&self.epochs),
            "RND batch_size must lie in 1..=1048576 and epochs in 1..=1000"
        );
        ensure!(
            self.learning_rate.is_finite() && self.learning_rate > 0.0 && self.learning_rate < 1.0,
            "RND learning_rate must lie in (0, 1)"
        );
        ensure!(
            self.obs_clip.is_finite() && self.obs_clip > 0.0,
            "RND obs_clip must be positive"
        );
        Ok(())
    }
}

/// Steps per batch of the observation warm-up (rllte-core 1.0.1's `num_steps` in
/// `init_normalization`, which merges 20 such batches).
pub const WARMUP_BLOCK_STEPS: usize = 128;

/// Running mean/variance normalisation of the selected observation entries, clipped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObsNormaliser {
    pub indices: Vec<usize>,
    pub stats: RunningMeanStd,
    pub clip: f64,
}

impl ObsNormaliser {
    pub fn new(indices: Vec<usize>, clip: f64) -> Result<Self> {
        ensure!(
            !indices.is_empty(),
            "an observation normaliser needs at least one observation entry"
        );
        Ok(ObsNormaliser {
            stats: RunningMeanStd::new(indices.len()),
            indices,
            clip,
        })
    }

    pub fn dim(&self) -> usize {
        self.indices.len()
    }

    /// The selected entries of each row of a row-major `rows × obs_dim` batch, as f64.
    pub fn select(&self, obs: &[f32], obs_dim: usize) -> Result<Vec<f64>> {
        ensure!(
            obs_dim > 0 && obs.len().is_multiple_of(obs_dim),
            "batch is not a whole number of observations"
        );
        let max = self.indices.iter().copied().max().unwrap_or(0);
        ensure!(
            max < obs_dim,
            "observation index {max} is outside observations of length {obs_dim}"
        );
        let mut out = Vec::with_capacity(obs.len() / obs_dim * self.indices.len());
        for row in obs.chunks_exact(obs_dim) {
            out.extend(self.indices.iter().map(|&i| row[i] as f64));
        }
        ensure!(
            out.iter().all(|x| x.is_finite()),
            "given a non-finite observation"
        );
        Ok(out)
    }

    pub fn update(&mut self, selected: &[f64]) -> Result<()> {
        self.stats.update(selected)
    }

    /// The observation warm-up as rllte's `init_normalization` merges it: blocks of
    /// [`WARMUP_BLOCK_STEPS`] steps of every environment (rows time-major), each one batch (with
    /// the unbiased variance, the blocking changes the result); a shorter last block is merged
    /// too (rllte's 2,560 steps are 20 whole blocks).
    pub fn warm_up(&mut self, selected: &[f64], n_envs: usize) -> Result<()> {
        ensure!(n_envs > 0, "a warm-up needs at least one environment");
        for block in selected.chunks(WARMUP_BLOCK_STEPS * n_envs * self.dim()) {
            self.stats.update(block)?;
        }
        Ok(())
    }

    /// Normalises and clips selected rows with the current statistics, as a `rows × dim` tensor.
    pub fn apply(&self, selected: &[f64]) -> Result<Tensor> {
        let dim = self.dim();
        let clip = self.clip;
        let values: Vec<f32> = selected
            .chunks_exact(dim)
            .flat_map(|row| {
                row.iter().enumerate().map(|(j, x)| {
                    ((x - self.stats.mean[j]) / self.stats.std(j)).clamp(-clip, clip) as f32
                })
            })
            .collect();
        net::batch_tensor(&values, selected.len() / dim, dim)
    }

    /// Selects and normalises without touching the statistics.
    pub fn normalise(&self, obs: &[f32], obs_dim: usize) -> Result<Tensor> {
        self.apply(&self.select(obs, obs_dim)?)
    }
}

/// One RND over the observation entries `indices`; produces raw (unscaled) bonuses.
#[derive(Debug)]
pub struct Rnd {
    config: RndConfig,
    target: Net,
    predictor: Net,
    normaliser: ObsNormaliser,
    rng: Rng,
}

/// Serialisable, non-tensor part of an [`Rnd`]'s state.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RndStats {
    pub obs_stats: RunningMeanStd,
    pub rng: Rng,
}

impl Rnd {
    pub fn new(indices: Vec<usize>, config: RndConfig, seed: u64) -> Result<Self> {
        config.validate()?;
        let normaliser = ObsNormaliser::new(indices, config.obs_clip)?;
        let mut rng = Rng::new(seed);
        let sizes = |extra: usize| {
            let mut sizes = vec![normaliser.dim()];
            sizes.extend(std::iter::repeat_n(
                config.hidden_size,
                config.hidden_layers + extra,
            ));
            sizes.push(config.latent_dim);
            sizes
        };
        let target = Net::relu_with_init(&sizes(0), config.weight_init, None, &mut rng)?;
        let predictor = Net::relu_with_init(
            &sizes(config.predictor_extra_layers),
            config.weight_init,
            Some(config.learning_rate),
            &mut rng,
        )?;
        Ok(Rnd {
            config,
            target,
            predictor,
            normaliser,
            rng,
        })
    }

    pub fn indices(&self) -> &[usize] {
        &self.normaliser.indices
    }

    pub fn target(&self) -> &Net {
        &self.target
    }

    pub fn predictor(&self) -> &Net {
        &self.predictor
    }

    pub fn obs_stats(&self) -> &RunningMeanStd {
        &self.normaliser.stats
    }

    /// Squared prediction error per row, averaged over the latent dimensions.
    fn squared_error(&self, x: &Tensor) -> Tensor {
        (self.predictor.forward(x) - self.target.forward(x))
            .pow_tensor_scalar(2)
            .mean_dim([1i64].as_slice(), false, Kind::Float)
    }

    /// Merges the warm-up's observations (time-major over `n_envs` environments) into the
    /// normalisation statistics only, in rllte's 128-step blocks.
    pub fn warmup(&mut self, obs: &[f32], obs_dim: usize, n_envs: usize) -> Result<()> {
        let selected = self.normaliser.select(obs, obs_dim)?;
        self.normaliser.warm_up(&selected, n_envs)
    }

    /// Raw bonus of the given observations under the current statistics; nothing is updated.
    pub fn raw_bonus(&self, obs: &[f32], obs_dim: usize) -> Result<Vec<f32>> {
        let x = self.normaliser.normalise(obs, obs_dim)?;
        tch::no_grad(|| net::tensor_to_vec(&self.squared_error(&x)))
    }

    /// Raw bonuses of a rollout's next observations, after merging its observations into the
    /// statistics (rllte's `BaseReward.compute` moves them with `samples["observations"]`).
    pub fn compute(&mut self, obs: &[f32], next_obs: &[f32], obs_dim: usize) -> Result<Vec<f32>> {
        let seen = self.normaliser.select(obs, obs_dim)?;
        self.normaliser.update(&seen)?;
        let x = self.normaliser.normalise(next_obs, obs_dim)?;
        tch::no_grad(|| net::tensor_to_vec(&self.squared_error(&x)))
    }

    /// Trains the predictor on a rollout's observations (rllte's `RND.update` reads
    /// `samples["observations"]`); returns the mean training loss.
    pub fn update(&mut self, obs: &[f32], obs_dim: usize) -> Result<f64> {
        let x = self.normaliser.normalise(obs, obs_dim)?;
        let rows = x.size()[0] as usize;
        let mut total = 0.0;
        let mut batches = 0usize;
        for _ in 0..self.config.epochs {
            let order = self.rng.permutation(rows);
            for chunk in order.chunks(self.config.batch_size) {
                let idx = net::index_tensor(chunk);
                let xb = x.index_select(0, &idx);
                let target = tch::no_grad(|| self.target.forward(&xb));
                let loss = (self.predictor.forward(&xb) - target)
                    .pow_tensor_scalar(2)
                    .mean(Kind::Float);
                let value = loss.double_value(&[]);
                ensure!(value.is_finite(), "RND predictor loss is {value}");
                self.predictor.minimise(&loss);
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
            obs_stats: self.normaliser.stats.clone(),
            rng: self.rng.clone(),
        }
    }

    pub fn export(&self, prefix: &str, out: &mut Vec<(String, Tensor)>) {
        self.target.export(&format!("{prefix}.target"), out);
        self.predictor.export(&format!("{prefix}.predictor"), out);
    }

    pub fn import(&mut self, prefix: &str, tensors: &TensorMap, stats: RndStats) -> Result<()> {
        ensure!(
            stats.obs_stats.dim() == self.normaliser.dim(),
            "checkpoint RND statistics do not match the module's input size"
        );
        self.target.import(&format!("{prefix}.target"), tensors)?;
        self.predictor
            .import(&format!("{prefix}.predictor"), tensors)?;
        self.normaliser.stats = stats.obs_stats;
        self.rng = stats.rng;
        Ok(())
    }

    /// Parameters of both networks are finite.
    pub fn is_finite(&self) -> bool {
        self.target.is_finite() && self.predictor.is_finite()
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
        rnd.compute(&visited, &visited, dim).unwrap();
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
    fn predictor_has_the_target_shape_and_bonus_is_the_mean_over_latent_dims() {
        let obs_dim = 5;
        let rnd = Rnd::new(vec![1, 3], RndConfig::default(), 4).unwrap();
        assert_eq!(
            rnd.target().weight_shapes(),
            vec![vec![256, 2], vec![128, 256]]
        );
        assert_eq!(
            rnd.predictor().weight_shapes(),
            rnd.target().weight_shapes()
        );
        let batch = states(9, 16, obs_dim);
        let raw = rnd.raw_bonus(&batch, obs_dim).unwrap();
        // Independent formula: mean over the 128 latent entries of (predictor − target)².
        let x = rnd.normaliser.normalise(&batch, obs_dim).unwrap();
        let diff = rnd.predictor().forward(&x) - rnd.target().forward(&x);
        let diff = net::tensor_to_vec(&diff).unwrap();
        for (row, r) in diff.chunks_exact(128).zip(&raw) {
            let want = row.iter().map(|d| d * d).sum::<f32>() / 128.0;
            assert!((want - r).abs() <= 1e-5 * want.max(1e-3), "{want} vs {r}");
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
        let deeper = RndConfig {
            predictor_extra_layers: 1,
            ..RndConfig::default()
        };
        let rnd = Rnd::new(vec![0], deeper, 4).unwrap();
        assert_eq!(rnd.predictor().weight_shapes().len(), 3);
    }

    #[test]
    fn warmup_merges_blocks_of_128_steps_of_every_environment_as_rllte_does() {
        let (obs_dim, n_envs) = (3, 2);
        let mut rnd = Rnd::new(vec![0, 2], RndConfig::default(), 4).unwrap();
        let batch = states(3, 2560 * n_envs, obs_dim);
        rnd.warmup(&batch, obs_dim, n_envs).unwrap();
        let selected: Vec<f64> = batch
            .chunks_exact(obs_dim)
            .flat_map(|r| [r[0] as f64, r[2] as f64])
            .collect();
        // rllte's init_normalization: 20 updates of 128 steps × n_envs rows each.
        let mut blocks = RunningMeanStd::new(2);
        for block in selected.chunks(128 * n_envs * 2) {
            blocks.update(block).unwrap();
        }
        assert_eq!(*rnd.obs_stats(), blocks);
        // With unbiased block variances the blocking is visible: one batch gives another variance.
        let mut whole = RunningMeanStd::new(2);
        whole.update(&selected).unwrap();
        assert!((whole.var[0] - blocks.var[0]).abs() > 1e-4 * whole.var[0]);
        assert!((whole.mean[0] - blocks.mean[0]).abs() < 1e-9);
    }

    #[test]
    fn observation_normaliser_clips_to_the_range() {
        let mut norm = ObsNormaliser::new(vec![0], 5.0).unwrap();
        norm.update(&[0.0, 1.0, -1.0, 0.5]).unwrap();
        let v = net::tensor_to_vec(&norm.apply(&[1e6, -1e6, 0.0]).unwrap()).unwrap();
        assert_eq!(v[0], 5.0);
        assert_eq!(v[1], -5.0);
        assert!(v[2].abs() < 1.0);
    }
}
