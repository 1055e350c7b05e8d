//! One update of the trainer (the body of the paper's Algorithm 1), read top to bottom: collect a
//! rollout (`rollout.rs`), the module's bonus on it and the module's training, advantages with the
//! bonus, the PPO update, and the metrics line (`metrics.rs`).

use super::*;

impl<E: Environment + Clone + Send> Trainer<E> {
    pub(super) fn train_one_update(
        &mut self,
        bar: &indicatif::ProgressBar,
    ) -> Result<Map<String, Value>> {
        let mut timing = Timing::default();
        let (finished, last_values) = self.collect_rollout(&mut timing, bar)?;
        let p = self.config.params.clone();
        let buffer = &self.buffer;
        let rollout = Rollout {
            obs: &buffer.obs,
            actions: &buffer.actions,
            next_obs: &buffer.next_obs,
            dones: &buffer.dones,
            obs_dim: self.obs_dim,
            action_dim: self.action_dim,
            n_envs: p.n_envs,
            len: buffer.len(),
        };
        // RLeXplore's order: the module computes the rollout's bonuses and trains on the rollout
        // before PPO updates the policy.
        let started = Instant::now();
        let (bonus, intrinsic_losses) = match &mut self.intrinsic {
            Some(module) => {
                let bonus = module.compute(&rollout)?;
                let losses = module.update(&rollout)?;
                ensure!(
                    module.is_finite(),
                    "intrinsic-reward parameters became non-finite"
                );
                (Some(bonus), losses)
            }
            None => (None, Vec::new()),
        };
        let weights = self
            .intrinsic
            .as_ref()
            .map(|m| m.weights())
            .unwrap_or_default();
        timing.intrinsic += started.elapsed().as_secs_f64();
        let zeros = vec![0f32; buffer.len()];
        let bonus_per_step = bonus.as_ref().map_or(&zeros, |b| &b.total);
        let (advantages, returns) = advantages_and_returns(
            buffer,
            bonus_per_step,
            &last_values,
            &self
                .slots
                .iter()
                .map(|s| s.episode_start)
                .collect::<Vec<_>>(),
            &p,
        )?;
        let started = Instant::now();
        let stats = ppo_update(
            &mut self.model,
            &mut self.adam,
            buffer,
            &advantages,
            &returns,
            &p,
            &mut self.rng,
        )?;
        timing.ppo += started.elapsed().as_secs_f64();
        self.updates += 1;

        Ok(self.metrics_line(UpdateRecord {
            finished: &finished,
            stats: &stats,
            returns: &returns,
            bonus: bonus.as_ref(),
            bonus_per_step,
            intrinsic_losses,
            weights,
            timing,
        }))
    }
}
