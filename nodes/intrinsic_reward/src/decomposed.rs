//! Weighted sums of RND bonuses: the paper's decomposed bonus `λr·RND(robot) + λo·RND(object)` and
//! the whole-state RND baseline, which is the same code with one part over every entry and λ = 1.

use anyhow::{anyhow, bail, ensure, Context, Result};
use serde::{Deserialize, Serialize};
use tch::Tensor;

use crate::module::{mean, Bonus, IntrinsicReward, Rollout};
use crate::net::TensorMap;
use crate::rnd::{Rnd, RndConfig, RndStats};
use crate::scale::{BonusScale, Coefficient};
use softmanip_seeds::derive_seed;

struct Part {
    name: String,
    /// λ of this part; changeable at run time.
    weight: f64,
    rnd: Rnd,
    /// Each part is normalised by the running std of its own raw bonuses and weighted β·(1 − κ)^k.
    scale: BonusScale,
}

/// Σₖ λₖ · β(1 − κ)^k · RNDₖ(state restricted to part k) / σₖ (paper eq. (3) with RLeXplore's
/// scaling of each RND).
pub struct WeightedRnd {
    name: String,
    parts: Vec<Part>,
}

#[derive(Serialize, Deserialize)]
struct PartState {
    weight: f64,
    rnd: RndStats,
    scale: BonusScale,
}

#[derive(Serialize, Deserialize)]
struct WeightedRndState {
    parts: Vec<PartState>,
}

fn check_weight(name: &str, weight: f64) -> Result<()> {
    ensure!(
        weight.is_finite() && weight >= 0.0,
        "weight of intrinsic part {name} must be ≥ 0, got {weight}"
    );
    Ok(())
}

impl WeightedRnd {
    /// `parts` = (name, weight, observation indices); part k is seeded `derive_seed(seed, k)`.
    pub fn new(
        name: &str,
        parts: Vec<(String, f64, Vec<usize>)>,
        coefficient: Coefficient,
        config: &RndConfig,
        seed: u64,
    ) -> Result<Self> {
        ensure!(!parts.is_empty(), "a weighted RND needs at least one part");
        let parts = parts
            .into_iter()
            .enumerate()
            .map(|(k, (name, weight, indices))| {
                check_weight(&name, weight)?;
                let rnd = Rnd::new(indices, config.clone(), derive_seed(seed, k as u64))
                    .with_context(|| format!("building the {name} RND"))?;
                Ok(Part {
                    name,
                    weight,
                    rnd,
                    scale: BonusScale::new(coefficient),
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(WeightedRnd {
            name: name.to_string(),
            parts,
        })
    }

    /// Whole-state RND over observations of length `obs_dim`.
    pub fn whole(
        obs_dim: usize,
        coefficient: Coefficient,
        config: &RndConfig,
        seed: u64,
    ) -> Result<Self> {
        Self::new(
            "rnd",
            vec![("whole".into(), 1.0, (0..obs_dim).collect())],
            coefficient,
            config,
            seed,
        )
    }

    /// The paper's decomposition: λr · RND(robot part) + λo · RND(object part).
    pub fn decomposed(
        (robot, lambda_robot): (Vec<usize>, f64),
        (object, lambda_object): (Vec<usize>, f64),
        coefficient: Coefficient,
        config: &RndConfig,
        seed: u64,
    ) -> Result<Self> {
        Self::new(
            "decomposed-rnd",
            vec![
                ("robot".into(), lambda_robot, robot),
                ("object".into(), lambda_object, object),
            ],
            coefficient,
            config,
            seed,
        )
    }

    /// Raw (unnormalised) bonus of each part for the given observations, updating nothing.
    pub fn raw_bonus(&self, obs: &[f32], obs_dim: usize) -> Result<Vec<(String, Vec<f32>)>> {
        self.parts
            .iter()
            .map(|p| Ok((p.name.clone(), p.rnd.raw_bonus(obs, obs_dim)?)))
            .collect()
    }
}

impl IntrinsicReward for WeightedRnd {
    fn name(&self) -> &str {
        &self.name
    }

    fn wants_warmup(&self) -> bool {
        true
    }

    fn warmup(&mut self, rollout: &Rollout<'_>) -> Result<()> {
        rollout.check()?;
        for part in &mut self.parts {
            part.rnd
                .warmup(rollout.next_obs, rollout.obs_dim, rollout.n_envs)?;
        }
        Ok(())
    }

    fn compute(&mut self, rollout: &Rollout<'_>) -> Result<Bonus> {
        rollout.check()?;
        let mut total = vec![0f32; rollout.len];
        let mut components = Vec::with_capacity(self.parts.len() + 1);
        let mut parts = Vec::with_capacity(self.parts.len());
        for part in &mut self.parts {
            let raw = part
                .rnd
                .compute(rollout.obs, rollout.next_obs, rollout.obs_dim)
                .with_context(|| format!("{} intrinsic reward", part.name))?;
            let bonus = part.scale.scale(&raw)?;
            let weight = part.weight as f32;
            for (t, b) in total.iter_mut().zip(&bonus) {
                *t += weight * b;
            }
            components.push((part.name.clone(), mean(&bonus)));
            parts.push((part.name.clone(), bonus));
        }
        ensure!(
            total.iter().all(|x| x.is_finite()),
            "intrinsic reward is not finite"
        );
        components.push(("total".into(), mean(&total)));
        Ok(Bonus {
            total,
            components,
            parts,
        })
    }

    fn update(&mut self, rollout: &Rollout<'_>) -> Result<Vec<(String, f64)>> {
        rollout.check()?;
        self.parts
            .iter_mut()
            .map(|part| {
                let loss = part
                    .rnd
                    .update(rollout.obs, rollout.obs_dim)
                    .with_context(|| format!("training the {} RND predictor", part.name))?;
                Ok((format!("{}_predictor_loss", part.name), loss))
            })
            .collect()
    }

    fn set_weight(&mut self, part: &str, weight: f64) -> Result<()> {
        check_weight(part, weight)?;
        match self.parts.iter_mut().find(|p| p.name == part) {
            Some(p) => {
                p.weight = weight;
                Ok(())
            }
            None => bail!("{} has no part named {part:?}", self.name),
        }
    }

    fn weights(&self) -> Vec<(String, f64)> {
        self.parts
            .iter()
            .map(|p| (p.name.clone(), p.weight))
            .collect()
    }

    fn export(&self, out: &mut Vec<(String, Tensor)>) -> Result<serde_json::Value> {
        for part in &self.parts {
            part.rnd.export(&format!("intrinsic.{}", part.name), out);
        }
        let state = WeightedRndState {
            parts: self
                .parts
                .iter()
                .map(|p| PartState {
                    weight: p.weight,
                    rnd: p.rnd.stats(),
                    scale: p.scale.clone(),
                })
                .collect(),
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
        for (part, saved) in self.parts.iter_mut().zip(state.parts) {
            check_weight(&part.name, saved.weight)?;
            part.rnd
                .import(&format!("intrinsic.{}", part.name), tensors, saved.rnd)?;
            part.weight = saved.weight;
            part.scale = saved.scale;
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
    use softmanip_seeds::Rng;

    fn data(len: usize, obs_dim: usize) -> (Vec<f32>, Vec<f32>, Vec<bool>) {
        let mut rng = Rng::new(5);
        let obs: Vec<f32> = (0..len * obs_dim).map(|_| rng.normal() as f32).collect();
        (obs, vec![0.0; len], vec![false; len])
    }

    fn rollout<'a>(
        obs: &'a [f32],
        actions: &'a [f32],
        dones: &'a [bool],
        obs_dim: usize,
    ) -> Rollout<'a> {
        Rollout {
            obs,
            actions,
            next_obs: obs,
            dones,
            obs_dim,
            action_dim: 1,
            n_envs: 1,
            len: dones.len(),
        }
    }

    #[test]
    fn decomposed_total_is_the_lambda_weighted_sum_of_beta_scaled_parts() {
        let (obs, actions, dones) = data(128, 6);
        let r = rollout(&obs, &actions, &dones, 6);
        let cfg = RndConfig::default();
        let beta = Coefficient::new(2.0, 0.0).unwrap();
        let mut both =
            WeightedRnd::decomposed((vec![0, 1, 2], 0.1), (vec![3, 4, 5], 0.9), beta, &cfg, 3)
                .unwrap();
        let mut robot_only = WeightedRnd::new(
            "r",
            vec![("robot".into(), 1.0, vec![0, 1, 2])],
            beta,
            &cfg,
            3,
        )
        .unwrap();
        let bonus = both.compute(&r).unwrap();
        let robot = robot_only.compute(&r).unwrap();
        let names: Vec<&str> = bonus.components.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["robot", "object", "total"]);
        // Same seed stream for part 0, so the robot part equals a lone robot RND.
        assert!((bonus.components[0].1 - robot.components[0].1).abs() < 1e-9);
        let (ir, io) = (bonus.components[0].1, bonus.components[1].1);
        assert!((bonus.components[2].1 - (0.1 * ir + 0.9 * io)).abs() < 1e-4 * (ir + io));
        // β scales each part: β = 2 gives twice β = 1.
        let mut unit = WeightedRnd::decomposed(
            (vec![0, 1, 2], 0.1),
            (vec![3, 4, 5], 0.9),
            Coefficient::new(1.0, 0.0).unwrap(),
            &cfg,
            3,
        )
        .unwrap();
        let unit = unit.compute(&r).unwrap();
        assert!((bonus.components[2].1 - 2.0 * unit.components[2].1).abs() < 1e-5);

        let mut zero = WeightedRnd::decomposed(
            (vec![0], 0.1),
            (vec![1], 0.9),
            Coefficient::new(0.0, 0.0).unwrap(),
            &cfg,
            3,
        )
        .unwrap();
        assert!(zero.compute(&r).unwrap().total.iter().all(|&x| x == 0.0));
        assert!(
            WeightedRnd::decomposed((vec![0], 0.1), (vec![1], f64::NAN), beta, &cfg, 3).is_err()
        );
        assert!(WeightedRnd::decomposed((vec![0], 0.1), (vec![], 0.9), beta, &cfg, 3).is_err());
    }

    #[test]
    fn lambda_changes_at_run_time_and_is_checkpointed() {
        let cfg = RndConfig::default();
        let beta = Coefficient::new(1.0, 0.0).unwrap();
        let mut m = WeightedRnd::decomposed((vec![0], 0.1), (vec![1], 0.9), beta, &cfg, 3).unwrap();
        m.set_weight("object", 0.6).unwrap();
        assert!(m.set_weight("object", -1.0).is_err());
        assert!(m.set_weight("elbow", 0.5).is_err());
        let mut tensors = Vec::new();
        let state = m.export(&mut tensors).unwrap();
        let map: TensorMap = tensors.into_iter().map(|(k, v)| (k, v.copy())).collect();
        let mut other =
            WeightedRnd::decomposed((vec![0], 0.1), (vec![1], 0.9), beta, &cfg, 9).unwrap();
        other.import(&map, state).unwrap();
        assert_eq!(
            other.weights(),
            vec![("robot".to_string(), 0.1), ("object".to_string(), 0.6)]
        );
    }

    #[test]
    fn export_import_restores_the_exact_bonus_stream() {
        let (obs, actions, dones) = data(64, 3);
        let r = rollout(&obs, &actions, &dones, 3);
        let cfg = RndConfig::default();
        let beta = Coefficient::new(1.0, 0.0).unwrap();
        let mut a = WeightedRnd::whole(3, beta, &cfg, 1).unwrap();
        a.warmup(&r).unwrap();
        a.compute(&r).unwrap();
        a.update(&r).unwrap();
        let mut tensors = Vec::new();
        let state = a.export(&mut tensors).unwrap();
        let map: TensorMap = tensors.into_iter().map(|(k, v)| (k, v.copy())).collect();
        let mut b = WeightedRnd::whole(3, beta, &cfg, 99).unwrap();
        b.import(&map, state).unwrap();
        a.update(&r).unwrap();
        b.update(&r).unwrap();
        assert_eq!(a.compute(&r).unwrap(), b.compute(&r).unwrap());
        assert!(b
            .import(&TensorMap::new(), serde_json::json!({"parts": "x"}))
            .is_err());
    }
}
