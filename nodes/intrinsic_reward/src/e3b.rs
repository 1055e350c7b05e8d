//! E3B (Henaff et al. 2022) as RLeXplore builds it: the elliptical episodic bonus b = hᵀ C⁻¹ h of an
//! observation's embedding h, where C = ridge·I + Σ h hᵀ over the episode so far. C⁻¹ starts at
//! I/ridge, gets a Sherman–Morrison rank-1 update after each step and is reset at episode ends, per
//! environment. The embedding is an inverse-dynamics encoder; no observation normalisation.
//!
//! Every default and schedule follows rllte-core 1.0.1's `xplore/reward/e3b.py`: the bonus reads the
//! observation `s` (not `s′`), and each update trains encoder and head for one epoch over the whole
//! rollout in shuffled minibatches (its `DataLoader(batch_size=256, shuffle=True)`).

use anyhow::{anyhow, ensure, Result};
use serde::{Deserialize, Serialize};
use tch::Tensor;

use crate::inverse_dynamics::{rows, ActionLoss, InverseDynamics};
use crate::module::{Bonus, IntrinsicReward, Rollout};
use crate::net::{self, TensorMap, WeightInit};
use crate::scale::{BonusScale, Coefficient};
use softmanip_seeds::Rng;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct E3bConfig {
    /// Size of the embedding.
    pub latent_dim: usize,
    /// Adam learning rate of encoder and inverse-dynamics head.
    pub learning_rate: f64,
    /// Minibatch size of the update, one Adam step per minibatch over one shuffled epoch of the
    /// rollout (the last minibatch is smaller when the rollout is not a multiple of it).
    pub batch_size: usize,
    /// Ridge λ of the covariance: C⁻¹ starts at I/λ.
    pub ridge: f64,
    /// Each transition of a minibatch enters the loss with this probability (rllte's random mask).
    pub update_proportion: f64,
}

impl Default for E3bConfig {
    fn default() -> Self {
        E3bConfig {
            latent_dim: 128,
            learning_rate: 1e-3,
            batch_size: 256,
            ridge: 0.1,
            update_proportion: 1.0,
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
        ensure!(
            self.update_proportion > 0.0 && self.update_proportion <= 1.0,
            "e3b.update_proportion must lie in (0, 1]"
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
    /// Minibatch order and update masks.
    rng: Rng,
}

#[derive(Serialize, Deserialize)]
struct E3bState {
    memories: Vec<EllipticalMemory>,
    scale: BonusScale,
    /// Absent from checkpoints written before E3B shuffled its minibatches; such a checkpoint
    /// keeps the freshly seeded stream.
    #[serde(default)]
    rng: Option<Rng>,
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
                WeightInit::Orthogonal,
                &mut rng,
            )?,
            memories: vec![EllipticalMemory::new(config.latent_dim, config.ridge); n_envs],
            scale: BonusScale::new(coefficient),
            config: config.clone(),
            rng,
        })
    }
}

/// rllte's `DataLoader(dataset, batch_size, shuffle=True)` over `len` transitions: one epoch in a
/// fresh random order, every transition exactly once, the last minibatch short when `batch_size`
/// does not divide `len` (`drop_last=False`).
fn shuffled_batches(rng: &mut Rng, len: usize, batch_size: usize) -> Vec<Vec<usize>> {
    rng.permutation(len)
        .chunks(batch_size)
        .map(<[usize]>::to_vec)
        .collect()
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
        let p = self.config.update_proportion;
        let (mut total, mut batches) = (0.0, 0usize);
        for idx in shuffled_batches(&mut self.rng, rollout.len, self.config.batch_size) {
            // rllte draws `th.rand(len(im_loss)) < update_proportion` per minibatch; at 1 every
            // transition counts, so nothing is drawn.
            let mask = (p < 1.0).then(|| {
                let keep: Vec<f32> = idx
                    .iter()
                    .map(|_| (self.rng.uniform() < p) as u8 as f32)
                    .collect();
                Tensor::from_slice(&keep)
            });
            // rllte multiplies the (batch × action_dim) MSE by a (batch) mask, which does not
            // broadcast for continuous actions (1.0.1 fails there); with the mask expanded over
            // the action dimensions its loss is Σᵢ maskᵢ Σₐ (âᵢₐ − aᵢₐ)² / max(Σ mask, 1): per
            // sample the SUM over action dimensions, averaged over the kept samples.
            total += self.model.train_step(
                &rows(rollout.obs, rollout.obs_dim, &idx)?,
                &rows(rollout.next_obs, rollout.obs_dim, &idx)?,
                &rows(rollout.actions, rollout.action_dim, &idx)?,
                mask.as_ref(),
                ActionLoss::SumOverActions,
            )?;
            batches += 1;
        }
        // rllte logs the mean of the minibatch losses.
        Ok(vec![(
            "inverse_dynamics_loss".into(),
            total / batches.max(1) as f64,
        )])
    }

    fn export(&self, out: &mut Vec<(String, Tensor)>) -> Result<serde_json::Value> {
        self.model.export("intrinsic.e3b", out);
        Ok(serde_json::to_value(E3bState {
            memories: self.memories.clone(),
            scale: self.scale.clone(),
            rng: Some(self.rng.clone()),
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
        if let Some(rng) = state.rng {
            self.rng = rng;
        }
        Ok(())
    }

    fn is_finite(&self) -> bool {
        self.model.is_finite()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::inverse_dynamics::action_loss;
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

    /// Random observations, actions and next observations of `len` transitions.
    fn random_data(len: usize, obs_dim: usize, action_dim: usize, seed: u64) -> [Vec<f32>; 3] {
        let mut rng = Rng::new(seed);
        let mut draw = |n: usize| (0..n).map(|_| rng.normal() as f32).collect::<Vec<f32>>();
        [
            draw(len * obs_dim),
            draw(len * action_dim),
            draw(len * obs_dim),
        ]
    }

    fn rollout<'a>(
        data: &'a [Vec<f32>; 3],
        dones: &'a [bool],
        obs_dim: usize,
        action_dim: usize,
        n_envs: usize,
    ) -> Rollout<'a> {
        Rollout {
            obs: &data[0],
            actions: &data[1],
            next_obs: &data[2],
            dones,
            obs_dim,
            action_dim,
            n_envs,
            len: dones.len(),
        }
    }

    fn adam_steps(out: &[(String, Tensor)], key: &str) -> i64 {
        out.iter()
            .find(|(name, _)| name == key)
            .map(|(_, t)| t.int64_value(&[0]))
            .unwrap_or_else(|| panic!("no {key}"))
    }

    #[test]
    fn update_visits_every_transition_once_in_shuffled_minibatches_of_256() {
        // rllte: DataLoader(batch_size=256, shuffle=True, drop_last=False), one epoch per update.
        let mut rng = Rng::new(4);
        let batches = shuffled_batches(&mut rng, 2048, E3bConfig::default().batch_size);
        assert_eq!(batches.len(), 8);
        assert!(batches.iter().all(|b| b.len() == 256));
        let mut seen: Vec<usize> = batches.concat();
        assert_ne!(seen, (0..2048).collect::<Vec<_>>(), "not shuffled");
        seen.sort_unstable();
        assert_eq!(seen, (0..2048).collect::<Vec<_>>());
        // 600 = 256 + 256 + 88, and the next epoch has a new order.
        let short = shuffled_batches(&mut rng, 600, 256);
        assert_eq!(
            short.iter().map(Vec::len).collect::<Vec<_>>(),
            [256, 256, 88]
        );
        assert_ne!(shuffled_batches(&mut rng, 600, 256), short);
    }

    #[test]
    fn update_takes_one_adam_step_per_minibatch_of_the_whole_rollout() {
        let (obs_dim, action_dim, n_envs) = (3, 2, 2);
        let coefficient = Coefficient::new(1.0, 0.0).unwrap();
        let config = E3bConfig::default();
        let mut e3b = E3b::new(obs_dim, action_dim, n_envs, coefficient, &config, 3).unwrap();
        // 1024 steps × 2 environments = 2048 transitions = 8 minibatches of 256.
        let data = random_data(2048, obs_dim, action_dim, 5);
        let dones = vec![false; 2048];
        e3b.update(&rollout(&data, &dones, obs_dim, action_dim, n_envs))
            .unwrap();
        let mut out = Vec::new();
        e3b.export(&mut out).unwrap();
        assert_eq!(adam_steps(&out, "intrinsic.e3b.encoder.adam.step"), 8);
        assert_eq!(adam_steps(&out, "intrinsic.e3b.head.adam.step"), 8);
        // 600 transitions: 256 + 256 + 88, three more steps.
        let data = random_data(600, obs_dim, action_dim, 6);
        let dones = vec![false; 600];
        e3b.update(&rollout(&data, &dones, obs_dim, action_dim, n_envs))
            .unwrap();
        let mut out = Vec::new();
        e3b.export(&mut out).unwrap();
        assert_eq!(adam_steps(&out, "intrinsic.e3b.encoder.adam.step"), 11);
    }

    #[test]
    fn inverse_dynamics_loss_sums_over_action_dimensions_like_an_expanded_mask() {
        // B = 3 samples, A = 2 action dimensions; squared errors [1, 4], [1, 1], [4, 0], so the
        // per-sample sums are 5, 2, 4.
        let predicted = Tensor::from_slice(&[1.0f32, 2.0, 0.0, 0.0, 3.0, 1.0]).view([3, 2]);
        let actions = Tensor::from_slice(&[0.0f32, 0.0, 1.0, -1.0, 1.0, 1.0]).view([3, 2]);
        let loss = |mask: Option<&[f32]>, reduction| {
            let mask = mask.map(Tensor::from_slice);
            action_loss(&predicted, &actions, mask.as_ref(), reduction).double_value(&[])
        };
        let sum = ActionLoss::SumOverActions;
        let close = |a: f64, b: f64| assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        // (im_loss * mask[:, None]).sum() / max(mask.sum(), 1):
        close(loss(None, sum), 11.0 / 3.0);
        close(loss(Some(&[1.0, 1.0, 1.0]), sum), 11.0 / 3.0);
        close(loss(Some(&[1.0, 0.0, 1.0]), sum), 9.0 / 2.0);
        close(loss(Some(&[0.0, 1.0, 0.0]), sum), 2.0);
        close(loss(Some(&[0.0, 0.0, 0.0]), sum), 0.0);
        // The per-element mean is A = 2 times smaller.
        close(loss(None, ActionLoss::MeanOverActions), 11.0 / 6.0);
    }

    #[test]
    fn e3b_trains_on_the_summed_action_loss() {
        // One minibatch (len ≤ 256): the reported loss is, before the step, the mean over samples
        // of the squared error summed over the A = 3 action dimensions: A × the per-element mean
        // that the same network (same seed, same draws) gives.
        let (obs_dim, action_dim, n_envs, seed) = (4, 3, 1, 11);
        let config = E3bConfig::default();
        let coefficient = Coefficient::new(1.0, 0.0).unwrap();
        let mut e3b = E3b::new(obs_dim, action_dim, n_envs, coefficient, &config, seed).unwrap();
        let mut twin = InverseDynamics::new(
            obs_dim,
            action_dim,
            config.latent_dim,
            config.learning_rate,
            WeightInit::Orthogonal,
            &mut Rng::new(seed),
        )
        .unwrap();
        let data = random_data(200, obs_dim, action_dim, 12);
        let dones = vec![false; 200];
        let got = e3b
            .update(&rollout(&data, &dones, obs_dim, action_dim, n_envs))
            .unwrap()[0]
            .1;
        let t = |v: &[f32], cols| net::batch_tensor(v, 200, cols).unwrap();
        let mean = twin
            .train_step(
                &t(&data[0], obs_dim),
                &t(&data[2], obs_dim),
                &t(&data[1], action_dim),
                None,
                ActionLoss::MeanOverActions,
            )
            .unwrap();
        let want = action_dim as f64 * mean;
        assert!((got - want).abs() < 1e-5 * want, "{got} vs {want}");
    }

    #[test]
    fn bonus_reads_the_observation_not_the_next_one() {
        let (obs_dim, action_dim, n_envs) = (3, 1, 2);
        let coefficient = Coefficient::new(1.0, 0.0).unwrap();
        let make = || {
            E3b::new(
                obs_dim,
                action_dim,
                n_envs,
                coefficient,
                &E3bConfig::default(),
                7,
            )
        };
        let data = random_data(8, obs_dim, action_dim, 8);
        let mut other_next = data.clone();
        other_next[2] = random_data(8, obs_dim, action_dim, 9)[2].clone();
        let mut other_obs = data.clone();
        other_obs[0] = other_next[2].clone();
        let dones = vec![false; 8];
        let bonus = |d: &[Vec<f32>; 3]| {
            make()
                .unwrap()
                .compute(&rollout(d, &dones, obs_dim, action_dim, n_envs))
                .unwrap()
                .total
        };
        assert_eq!(bonus(&data), bonus(&other_next));
        assert_ne!(bonus(&data), bonus(&other_obs));
    }

    #[test]
    fn checkpoint_carries_the_minibatch_stream_and_reads_states_without_it() {
        let (obs_dim, action_dim, n_envs) = (3, 2, 1);
        let coefficient = Coefficient::new(1.0, 0.0).unwrap();
        let config = E3bConfig::default();
        let data = random_data(600, obs_dim, action_dim, 13);
        let dones = vec![false; 600];
        let r = rollout(&data, &dones, obs_dim, action_dim, n_envs);
        let mut a = E3b::new(obs_dim, action_dim, n_envs, coefficient, &config, 1).unwrap();
        a.update(&r).unwrap();
        let mut out = Vec::new();
        let state = a.export(&mut out).unwrap();
        let tensors: TensorMap = out.into_iter().collect();
        let mut b = E3b::new(obs_dim, action_dim, n_envs, coefficient, &config, 2).unwrap();
        b.import(&tensors, state.clone()).unwrap();
        // Same weights, moments and shuffling stream: the next epoch is the same.
        assert_eq!(a.update(&r).unwrap(), b.update(&r).unwrap());
        // A state written before E3B kept its stream still loads.
        let mut old = state;
        old.as_object_mut().unwrap().remove("rng").unwrap();
        let mut c = E3b::new(obs_dim, action_dim, n_envs, coefficient, &config, 2).unwrap();
        c.import(&tensors, old).unwrap();
    }

    #[test]
    fn a_minibatch_whose_mask_keeps_nothing_has_zero_loss() {
        // Σ mask·loss / max(Σ mask, 1) = 0 / 1 when no transition is kept.
        let (obs_dim, action_dim, n_envs) = (3, 2, 1);
        let config = E3bConfig {
            update_proportion: 1e-12,
            ..E3bConfig::default()
        };
        let coefficient = Coefficient::new(1.0, 0.0).unwrap();
        let mut e3b = E3b::new(obs_dim, action_dim, n_envs, coefficient, &config, 1).unwrap();
        let data = random_data(300, obs_dim, action_dim, 2);
        let dones = vec![false; 300];
        let metrics = e3b
            .update(&rollout(&data, &dones, obs_dim, action_dim, n_envs))
            .unwrap();
        assert_eq!(metrics, vec![("inverse_dynamics_loss".to_string(), 0.0)]);
    }

    #[test]
    fn update_proportion_must_lie_in_the_unit_interval() {
        for (p, ok) in [(1.0, true), (0.5, true), (0.0, false), (1.5, false)] {
            let config = E3bConfig {
                update_proportion: p,
                ..E3bConfig::default()
            };
            assert_eq!(config.validate().is_ok(), ok, "{p}");
        }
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
