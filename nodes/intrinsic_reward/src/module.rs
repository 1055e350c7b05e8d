//! The interface every intrinsic-reward module implements, in RLeXplore's shape, and the weighted RND
//! sums that implement the paper's decomposed bonus and the whole-state baseline.

use anyhow::{anyhow, ensure, Context, Result};
use serde::{Deserialize, Serialize};
use tch::Tensor;

use crate::net::TensorMap;
use crate::rnd::{Rnd, RndConfig, RndStats};
use crate::rng::derive_seed;

/// One vectorised environment step, as a module's `watch` sees it. Arrays are row-major, one row per
/// environment; `next_obs` is the state the step reached (the final state of an episode that ended,
/// not the reset state that follows it).
#[derive(Debug, Clone, Copy)]
pub struct Transition<'a> {
    pub obs: &'a [f32],
    pub actions: &'a [f32],
    pub rewards: &'a [f32],
    pub dones: &'a [bool],
    pub next_obs: &'a [f32],
}

/// A whole rollout, `len` transitions stored in the order they happened (time-major, environments
/// interleaved), with the same conventions as [`Transition`].
#[derive(Debug, Clone, Copy)]
pub struct Rollout<'a> {
    pub obs: &'a [f32],
    pub actions: &'a [f32],
    pub next_obs: &'a [f32],
    pub dones: &'a [bool],
    pub obs_dim: usize,
    pub action_dim: usize,
    pub len: usize,
}

impl Rollout<'_> {
    fn check(&self) -> Result<()> {
        ensure!(
            self.obs.len() == self.len * self.obs_dim
                && self.next_obs.len() == self.len * self.obs_dim
                && self.actions.len() == self.len * self.action_dim
                && self.dones.len() == self.len,
            "rollout arrays do not match {} transitions",
            self.len
        );
        Ok(())
    }
}

/// The bonus of each transition of a rollout and per-component means for logging.
#[derive(Debug, Clone, PartialEq)]
pub struct Bonus {
    /// What is added to the extrinsic reward of each transition.
    pub total: Vec<f32>,
    /// (name, mean over the rollout), e.g. `robot`, `object`, `total`.
    pub components: Vec<(String, f64)>,
}

/// An intrinsic-reward module: watches every step, computes bonuses for a rollout, and updates
/// itself on that rollout. PPO only ever sees the bonus, so new modules (E3B, pseudo-counts,
/// disagreement, NGU) plug in without touching it.
pub trait IntrinsicReward {
    /// Short name used in logs.
    fn name(&self) -> &str;
    /// Called after each vectorised step. RND needs nothing per step; episodic modules do.
    fn watch(&mut self, step: &Transition<'_>) -> Result<()>;
    /// Bonuses for every transition of the rollout (also updates normalisation statistics).
    fn compute(&mut self, rollout: &Rollout<'_>) -> Result<Bonus>;
    /// Trains the module on the rollout; returns (name, value) training metrics.
    fn update(&mut self, rollout: &Rollout<'_>) -> Result<Vec<(String, f64)>>;
    /// Checkpoint: tensors go to `out`, everything else into the returned JSON.
    fn export(&self, out: &mut Vec<(String, Tensor)>) -> Result<serde_json::Value>;
    /// Restores what `export` wrote.
    fn import(&mut self, tensors: &TensorMap, state: serde_json::Value) -> Result<()>;
    /// All parameters finite (checked by the trainer's NaN guard).
    fn is_finite(&self) -> bool;
}

struct Part {
    name: String,
    weight: f64,
    rnd: Rnd,
}

/// β · Σₖ λₖ · RNDₖ(state restricted to part k). With the parts robot (λr) and object (λo) it is the
/// paper's eq. (3); with one part over the whole state and λ = 1 it is plain RND.
pub struct WeightedRnd {
    name: String,
    /// Scale of the whole bonus relative to the extrinsic reward (RLeXplore's `beta`, default 1).
    beta: f64,
    parts: Vec<Part>,
}

#[derive(Serialize, Deserialize)]
struct WeightedRndState {
    parts: Vec<RndStats>,
}

impl WeightedRnd {
    /// `parts` = (name, weight, observation indices).
    pub fn new(
        name: &str,
        parts: Vec<(String, f64, Vec<usize>)>,
        beta: f64,
        config: &RndConfig,
        seed: u64,
    ) -> Result<Self> {
        ensure!(
            beta.is_finite() && beta >= 0.0,
            "intrinsic coefficient beta must be ≥ 0, got {beta}"
        );
        ensure!(!parts.is_empty(), "a weighted RND needs at least one part");
        let parts = parts
            .into_iter()
            .enumerate()
            .map(|(k, (name, weight, indices))| {
                ensure!(
                    weight.is_finite() && weight >= 0.0,
                    "weight of intrinsic part {name} must be ≥ 0, got {weight}"
                );
                let rnd = Rnd::new(indices, config.clone(), derive_seed(seed, k as u64))
                    .with_context(|| format!("building the {name} RND"))?;
                Ok(Part { name, weight, rnd })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(WeightedRnd {
            name: name.to_string(),
            beta,
            parts,
        })
    }

    /// Whole-state RND over observations of length `obs_dim`.
    pub fn whole(obs_dim: usize, beta: f64, config: &RndConfig, seed: u64) -> Result<Self> {
        Self::new(
            "rnd",
            vec![("whole".into(), 1.0, (0..obs_dim).collect())],
            beta,
            config,
            seed,
        )
    }

    /// The paper's decomposition: λr · RND(robot part) + λo · RND(object part).
    #[allow(clippy::too_many_arguments)]
    pub fn decomposed(
        robot: Vec<usize>,
        object: Vec<usize>,
        lambda_robot: f64,
        lambda_object: f64,
        beta: f64,
        config: &RndConfig,
        seed: u64,
    ) -> Result<Self> {
        Self::new(
            "decomposed-rnd",
            vec![
                ("robot".into(), lambda_robot, robot),
                ("object".into(), lambda_object, object),
            ],
            beta,
            config,
            seed,
        )
    }

    pub fn beta(&self) -> f64 {
        self.beta
    }

    /// Raw (unnormalised) bonus of each part for the given observations, updating nothing.
    pub fn raw_bonus(&self, obs: &[f32], obs_dim: usize) -> Result<Vec<(String, Vec<f32>)>> {
        self.parts
            .iter()
            .map(|p| Ok((p.name.clone(), p.rnd.raw_bonus(obs, obs_dim)?)))
            .collect()
    }
}

fn mean(v: &[f32]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64
    }
}

impl IntrinsicReward for WeightedRnd {
    fn name(&self) -> &str {
        &self.name
    }

    fn watch(&mut self, _step: &Transition<'_>) -> Result<()> {
        Ok(())
    }

    fn compute(&mut self, rollout: &Rollout<'_>) -> Result<Bonus> {
        rollout.check()?;
        let mut total = vec![0f32; rollout.len];
        let mut components = Vec::with_capacity(self.parts.len() + 1);
        for part in &mut self.parts {
            let bonus = part
                .rnd
                .compute(rollout.next_obs, rollout.obs_dim)
                .with_context(|| format!("{} intrinsic reward", part.name))?;
            let scale = (self.beta * part.weight) as f32;
            for (t, b) in total.iter_mut().zip(&bonus) {
                *t += scale * b;
            }
            components.push((part.name.clone(), mean(&bonus)));
        }
        ensure!(
            total.iter().all(|x| x.is_finite()),
            "intrinsic reward is not finite"
        );
        components.push(("total".into(), mean(&total)));
        Ok(Bonus { total, components })
    }

    fn update(&mut self, rollout: &Rollout<'_>) -> Result<Vec<(String, f64)>> {
        rollout.check()?;
        self.parts
            .iter_mut()
            .map(|part| {
                let loss = part
                    .rnd
                    .update(rollout.next_obs, rollout.obs_dim)
                    .with_context(|| format!("training the {} RND predictor", part.name))?;
                Ok((format!("{}_predictor_loss", part.name), loss))
            })
            .collect()
    }

    fn export(&self, out: &mut Vec<(String, Tensor)>) -> Result<serde_json::Value> {
        for part in &self.parts {
            part.rnd.export(&format!("intrinsic.{}", part.name), out);
        }
        let state = WeightedRndState {
            parts: self.parts.iter().map(|p| p.rnd.stats()).collect(),
        };
        Ok(serde_json::to_value(state)?)
    }

    fn import(&mut self, tensors: &TensorMap, state: serde_json::Value) -> Result<()> {
        let state: WeightedRndState = serde_json::from_value(state)
            .map_err(|e| anyhow!("checkpoint intrinsic state is malformed: {e}"))?;
        ensure!(
            state.parts.len() == self.parts.len(),
            "checkpoint has {} intrinsic parts, the run has {}",
            state.parts.len(),
            self.parts.len()
        );
        for (part, stats) in self.parts.iter_mut().zip(state.parts) {
            part.rnd
                .import(&format!("intrinsic.{}", part.name), tensors, stats)?;
        }
        Ok(())
    }

    fn is_finite(&self) -> bool {
        self.parts.iter().all(|p| p.rnd.is_finite())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn rollout_data(len: usize, obs_dim: usize) -> (Vec<f32>, Vec<f32>, Vec<bool>) {
        let mut rng = Rng::new(5);
        let obs: Vec<f32> = (0..len * obs_dim).map(|_| rng.normal() as f32).collect();
        (obs, vec![0.0; len], vec![false; len])
    }

    #[test]
    fn decomposed_total_is_beta_times_weighted_sum_of_parts() {
        let (obs, actions, dones) = rollout_data(128, 6);
        let rollout = Rollout {
            obs: &obs,
            actions: &actions,
            next_obs: &obs,
            dones: &dones,
            obs_dim: 6,
            action_dim: 1,
            len: 128,
        };
        let cfg = RndConfig::default();
        let mut both =
            WeightedRnd::decomposed(vec![0, 1, 2], vec![3, 4, 5], 0.1, 0.9, 2.0, &cfg, 3).unwrap();
        let mut robot_only = WeightedRnd::new(
            "r",
            vec![("robot".into(), 1.0, vec![0, 1, 2])],
            1.0,
            &cfg,
            3,
        )
        .unwrap();
        let bonus = both.compute(&rollout).unwrap();
        let robot = robot_only.compute(&rollout).unwrap();
        let names: Vec<&str> = bonus.components.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["robot", "object", "total"]);
        // Same seed stream for part 0, so the robot part equals a lone robot RND.
        assert!((bonus.components[0].1 - robot.components[0].1).abs() < 1e-9);
        let (r, o) = (bonus.components[0].1, bonus.components[1].1);
        assert!((bonus.components[2].1 - 2.0 * (0.1 * r + 0.9 * o)).abs() < 1e-4 * (r + o));

        let zero = WeightedRnd::decomposed(vec![0], vec![1], 0.1, 0.9, 0.0, &cfg, 3).unwrap();
        let mut zero = zero;
        assert!(zero
            .compute(&rollout)
            .unwrap()
            .total
            .iter()
            .all(|&x| x == 0.0));
        assert!(WeightedRnd::decomposed(vec![0], vec![1], 0.1, f64::NAN, 1.0, &cfg, 3).is_err());
        assert!(WeightedRnd::decomposed(vec![0], vec![], 0.1, 0.9, 1.0, &cfg, 3).is_err());
    }

    #[test]
    fn export_import_restores_the_exact_bonus_stream() {
        let (obs, actions, dones) = rollout_data(64, 3);
        let rollout = Rollout {
            obs: &obs,
            actions: &actions,
            next_obs: &obs,
            dones: &dones,
            obs_dim: 3,
            action_dim: 1,
            len: 64,
        };
        let cfg = RndConfig::default();
        let mut a = WeightedRnd::whole(3, 1.0, &cfg, 1).unwrap();
        a.compute(&rollout).unwrap();
        a.update(&rollout).unwrap();
        let mut tensors = Vec::new();
        let state = a.export(&mut tensors).unwrap();
        let map: TensorMap = tensors.into_iter().map(|(k, v)| (k, v.copy())).collect();
        let mut b = WeightedRnd::whole(3, 1.0, &cfg, 99).unwrap();
        b.import(&map, state).unwrap();
        a.update(&rollout).unwrap();
        b.update(&rollout).unwrap();
        assert_eq!(a.compute(&rollout).unwrap(), b.compute(&rollout).unwrap());
        assert!(b
            .import(&TensorMap::new(), serde_json::json!({"parts": "x"}))
            .is_err());
    }
}
