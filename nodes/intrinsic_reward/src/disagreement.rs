//! Disagreement (Pathak et al. 2019) as RLeXplore builds it: an ensemble of forward models predicts
//! the embedding φ(s′) of the next observation from (φ(s), a), with φ a frozen random encoder of
//! normalised observations; the bonus is the ensemble's variance averaged over the latent entries.
//!
//! Every default and schedule follows rllte-core 1.0.1's `xplore/reward/disagreement.py`: the encoder
//! is orthogonal (its `weight_init="orthogonal"`), the forward models get PyTorch's default
//! initialisation (rllte builds them without passing `weight_init`), the variance is torch's default
//! unbiased one, the running observation statistics take each rollout's observations `s` (its base
//! class, `common/prototype/base_reward.py`), and minibatch k of a shuffled epoch trains member
//! k mod M.

use anyhow::{anyhow, ensure, Result};
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

use crate::module::{Bonus, IntrinsicReward, Rollout};
use crate::net::{self, Net, TensorMap, WeightInit};
use crate::rnd::ObsNormaliser;
use crate::scale::{BonusScale, Coefficient};
use softmanip_seeds::Rng;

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
    /// Each transition of a minibatch enters the loss with this probability (rllte's random mask).
    pub update_proportion: f64,
}

impl Default for DisagreementConfig {
    fn default() -> Self {
        DisagreementConfig {
            latent_dim: 128,
            ensemble_size: 4,
            learning_rate: 1e-3,
            batch_size: 256,
            obs_clip: 5.0,
            update_proportion: 1.0,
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
        ensure!(
            self.update_proportion > 0.0 && self.update_proportion <= 1.0,
            "disagreement.update_proportion must lie in (0, 1]"
        );
        Ok(())
    }
}

/// Variance over the ensemble (dim 0 of `[M, B, L]`), averaged over latent entries: `[B]`. Unbiased
/// (÷ (M − 1)), as rllte's `th.var(preds, dim=0)` with torch's default correction.
pub fn ensemble_variance(predictions: &Tensor) -> Tensor {
    predictions
        .var_correction(Some([0i64].as_slice()), 1, false)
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
        // rllte's `ForwardDynamicsModel(latent_dim, action_dim, encoder_model)` takes the default
        // `weight_init="default"`: weights and biases uniform in ±1/√fan_in.
        let members = (0..config.ensemble_size)
            .map(|_| {
                Net::relu_with_init(
                    &[latent + action_dim, 256, latent],
                    WeightInit::TorchDefault,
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
        self.normaliser.warm_up(&selected, rollout.n_envs)
    }

    fn compute(&mut self, rollout: &Rollout<'_>) -> Result<Bonus> {
        rollout.check()?;
        // rllte's `BaseReward.compute` updates the statistics with `samples["observations"]` (the
        // warm-up, `init_normalization`, with the next observations it steps to).
        let selected = self.normaliser.select(rollout.obs, rollout.obs_dim)?;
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
        let p = self.config.update_proportion;
        let (mut total, mut batches) = (0.0, 0usize);
        // rllte: `ensemble_idx = _idx % ensemble_size`, `_idx` counting the minibatches of this
        // update from 0.
        for (b, chunk) in order.chunks(self.config.batch_size).enumerate() {
            let idx = net::index_tensor(chunk);
            let mask = (p < 1.0).then(|| {
                let keep: Vec<f32> = chunk
                    .iter()
                    .map(|_| (self.rng.uniform() < p) as u8 as f32)
                    .collect();
                Tensor::from_slice(&keep)
            });
            let member = &mut self.members[b % self.config.ensemble_size];
            let squared = (member.forward(&input.index_select(0, &idx))
                - next_h.index_select(0, &idx))
            .pow_tensor_scalar(2);
            // Per sample the mean over latent entries, then Σ mask·loss / max(Σ mask, 1); without a
            // mask that is the mean over all entries.
            let loss = match &mask {
                Some(m) => {
                    let per_sample = squared.mean_dim([1i64].as_slice(), false, Kind::Float);
                    (per_sample * m).sum(Kind::Float) / m.sum(Kind::Float).clamp_min(1.0)
                }
                None => squared.mean(Kind::Float),
            };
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
    fn unbiased_variance_over_four_members_averaged_over_latent_entries() {
        // 4 members, 2 samples, 3 latent entries.
        let values: Vec<f32> = (0..24).map(|i| ((i * 7) % 11) as f32 * 0.5).collect();
        let predictions = Tensor::from_slice(&values).view([4, 2, 3]);
        let got = net::tensor_to_vec(&ensemble_variance(&predictions)).unwrap();
        for (b, g) in got.iter().enumerate() {
            let mut per_entry = 0.0f64;
            for l in 0..3 {
                let xs: Vec<f64> = (0..4).map(|m| values[m * 6 + b * 3 + l] as f64).collect();
                let mean = xs.iter().sum::<f64>() / 4.0;
                // th.var's default correction: ÷ (M − 1).
                per_entry += xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 3.0;
            }
            let want = per_entry / 3.0;
            assert!((*g as f64 - want).abs() < 1e-5, "{g} vs {want}");
        }
        // Two members predicting 0 and 2: ((0 − 1)² + (2 − 1)²) / (2 − 1) = 2, not 1.
        let pair = Tensor::from_slice(&[0.0f32, 2.0]).view([2, 1, 1]);
        assert_eq!(
            net::tensor_to_vec(&ensemble_variance(&pair)).unwrap(),
            [2.0]
        );
    }

    fn exported(d: &Disagreement) -> TensorMap {
        let mut out = Vec::new();
        d.export(&mut out).unwrap();
        out.into_iter().collect()
    }

    fn values(t: &Tensor) -> Vec<f64> {
        net::tensor_to_vec(t)
            .unwrap()
            .into_iter()
            .map(f64::from)
            .collect()
    }

    #[test]
    fn forward_models_get_torch_default_init_and_the_encoder_stays_orthogonal() {
        let (obs_dim, action_dim) = (5, 3);
        let coefficient = Coefficient::new(1.0, 0.0).unwrap();
        let config = DisagreementConfig::default();
        let d = Disagreement::new(obs_dim, action_dim, coefficient, &config, 4).unwrap();
        let t = exported(&d);
        // Member layers: (128 + 3) → 256 and 256 → 128. U(−1/√fan_in, 1/√fan_in) has variance
        // 1/(3·fan_in); the ~33k weights of each layer estimate it to about 0.5 %.
        for m in 0..config.ensemble_size {
            for (layer, fan_in) in [(0, 131.0f64), (1, 256.0)] {
                let prefix = format!("intrinsic.disagreement.member{m}.layer{layer}");
                let bound = 1.0 / fan_in.sqrt();
                let w = values(&t[&format!("{prefix}.weight")]);
                let b = values(&t[&format!("{prefix}.bias")]);
                assert!(w.iter().chain(&b).all(|x| x.abs() <= bound), "{prefix}");
                let n = w.len() as f64;
                let mean = w.iter().sum::<f64>() / n;
                let var = w.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
                let want = 1.0 / (3.0 * fan_in);
                assert!((var / want - 1.0).abs() < 0.05, "{prefix}: {var} vs {want}");
                assert!(mean.abs() < 0.05 * bound, "{prefix}: mean {mean}");
                // Biases are drawn too (orthogonal init leaves them at 0).
                let bias_var = b.iter().map(|x| x * x).sum::<f64>() / b.len() as f64;
                assert!((bias_var / want - 1.0).abs() < 0.3, "{prefix}: {bias_var}");
            }
        }
        assert_ne!(
            values(&t["intrinsic.disagreement.member0.layer0.weight"]),
            values(&t["intrinsic.disagreement.member1.layer0.weight"])
        );
        // The frozen encoder (rllte passes weight_init="orthogonal"): WᵀW = 2·I, zero biases.
        let w = t["intrinsic.disagreement.encoder.layer0.weight"].to_kind(Kind::Double);
        assert_eq!(w.size(), [256, obs_dim as i64]);
        let gram = w.transpose(0, 1).matmul(&w);
        let eye = Tensor::eye(obs_dim as i64, (Kind::Double, tch::Device::Cpu)) * 2.0;
        assert!((gram - eye).abs().max().double_value(&[]) < 1e-4);
        assert!(values(&t["intrinsic.disagreement.encoder.layer0.bias"])
            .iter()
            .all(|&x| x == 0.0));
    }

    fn random_rollout_data(len: usize, obs_dim: usize, action_dim: usize) -> [Vec<f32>; 3] {
        let mut rng = Rng::new(len as u64);
        let mut draw = |n: usize| (0..n).map(|_| rng.normal() as f32).collect::<Vec<f32>>();
        [
            draw(len * obs_dim),
            draw(len * action_dim),
            draw(len * obs_dim),
        ]
    }

    fn rollout<'a>(data: &'a [Vec<f32>; 3], dones: &'a [bool], obs_dim: usize) -> Rollout<'a> {
        Rollout {
            obs: &data[0],
            actions: &data[1],
            next_obs: &data[2],
            dones,
            obs_dim,
            action_dim: data[1].len() / dones.len(),
            n_envs: 1,
            len: dones.len(),
        }
    }

    fn member_steps(d: &Disagreement) -> Vec<i64> {
        let t = exported(d);
        (0..d.members.len())
            .map(|m| t[&format!("intrinsic.disagreement.member{m}.adam.step")].int64_value(&[0]))
            .collect()
    }

    #[test]
    fn minibatch_k_of_each_update_trains_member_k_mod_4() {
        let (obs_dim, action_dim) = (3, 2);
        let coefficient = Coefficient::new(1.0, 0.0).unwrap();
        let config = DisagreementConfig::default();
        let mut d = Disagreement::new(obs_dim, action_dim, coefficient, &config, 1).unwrap();
        // 2048 transitions: 8 minibatches of 256, two per member.
        let data = random_rollout_data(2048, obs_dim, action_dim);
        let dones = vec![false; 2048];
        d.update(&rollout(&data, &dones, obs_dim)).unwrap();
        assert_eq!(member_steps(&d), [2, 2, 2, 2]);
        // 1280 transitions: 5 minibatches; the count restarts at member 0 in every update.
        let data = random_rollout_data(1280, obs_dim, action_dim);
        let dones = vec![false; 1280];
        d.update(&rollout(&data, &dones, obs_dim)).unwrap();
        assert_eq!(member_steps(&d), [4, 3, 3, 3]);
        d.update(&rollout(&data, &dones, obs_dim)).unwrap();
        assert_eq!(member_steps(&d), [6, 4, 4, 4]);
        // The frozen encoder never moves and has no optimiser.
        assert!(!exported(&d).contains_key("intrinsic.disagreement.encoder.adam.step"));
    }

    #[test]
    fn observation_statistics_take_the_observations_not_the_next_ones() {
        let (obs_dim, action_dim) = (3, 1);
        let coefficient = Coefficient::new(1.0, 0.0).unwrap();
        let config = DisagreementConfig::default();
        let mut d = Disagreement::new(obs_dim, action_dim, coefficient, &config, 1).unwrap();
        let data = random_rollout_data(64, obs_dim, action_dim);
        let dones = vec![false; 64];
        d.compute(&rollout(&data, &dones, obs_dim)).unwrap();
        let stats_of = |obs: &[f32]| {
            let mut n = ObsNormaliser::new((0..obs_dim).collect(), config.obs_clip).unwrap();
            n.update(&n.select(obs, obs_dim).unwrap()).unwrap();
            n
        };
        assert_eq!(d.normaliser, stats_of(&data[0]));
        assert_ne!(d.normaliser, stats_of(&data[2]));
    }

    #[test]
    fn a_minibatch_whose_mask_keeps_nothing_has_zero_loss_and_validation() {
        let (obs_dim, action_dim) = (3, 2);
        let coefficient = Coefficient::new(1.0, 0.0).unwrap();
        let config = DisagreementConfig {
            update_proportion: 1e-12,
            ..DisagreementConfig::default()
        };
        let mut d = Disagreement::new(obs_dim, action_dim, coefficient, &config, 1).unwrap();
        let data = random_rollout_data(300, obs_dim, action_dim);
        let dones = vec![false; 300];
        let metrics = d.update(&rollout(&data, &dones, obs_dim)).unwrap();
        assert_eq!(metrics, vec![("forward_model_loss".to_string(), 0.0)]);
        for (p, ok) in [(1.0, true), (0.5, true), (0.0, false), (1.5, false)] {
            let config = DisagreementConfig {
                update_proportion: p,
                ..DisagreementConfig::default()
            };
            assert_eq!(config.validate().is_ok(), ok, "{p}");
        }
    }
}
