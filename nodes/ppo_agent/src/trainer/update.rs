//! One update of the trainer, read top to bottom: collect a rollout (policy samples, environment
//! steps, episode bookkeeping), the intrinsic bonus on its next states, advantages, the PPO update,
//! and the metrics line.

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

        let mut m = Map::new();
        let f = |x: f64| Value::from(x);
        m.insert("global_step".into(), Value::from(self.global_step));
        m.insert("update".into(), Value::from(self.updates));
        if !finished.is_empty() {
            let n = finished.len() as f64;
            let ret = finished.iter().map(|(r, _)| r).sum::<f64>() / n;
            let len = finished.iter().map(|(_, l)| *l as f64).sum::<f64>() / n;
            m.insert("charts/episodic_return".into(), f(ret));
            m.insert("charts/episodic_length".into(), f(len));
            self.curve.push((self.global_step, ret));
        }
        m.insert("charts/episodes".into(), Value::from(finished.len()));
        if let Some(r) = self.recent_return() {
            m.insert("charts/recent_return".into(), f(r));
        }
        let ext_mean =
            buffer.extrinsic.iter().map(|&x| x as f64).sum::<f64>() / buffer.len() as f64;
        m.insert("charts/extrinsic_reward".into(), f(ext_mean));
        let log_std = self.model.log_std();
        let std_mean =
            log_std.iter().map(|l| (*l as f64).exp()).sum::<f64>() / log_std.len() as f64;
        m.insert("charts/action_std".into(), f(std_mean));
        m.insert("losses/value_loss".into(), f(stats.value_loss));
        m.insert("losses/policy_loss".into(), f(stats.policy_loss));
        m.insert("losses/entropy".into(), f(-stats.entropy_loss));
        m.insert("losses/approx_kl".into(), f(stats.approx_kl));
        m.insert("losses/clipfrac".into(), f(stats.clip_fraction));
        m.insert("losses/grad_norm".into(), f(stats.grad_norm));
        // Undefined (constant returns, e.g. a one-step rollout): left out rather than logged as null.
        let explained = explained_variance(&buffer.values, &returns);
        if explained.is_finite() {
            m.insert("losses/explained_variance".into(), f(explained));
        }
        match &bonus {
            Some(b) => {
                for (name, value) in &b.components {
                    m.insert(format!("intrinsic/{name}"), f(*value));
                }
            }
            None => {
                m.insert("intrinsic/total".into(), f(0.0));
            }
        }
        for (name, value) in intrinsic_losses {
            m.insert(format!("intrinsic/{name}"), f(value));
        }
        for (name, value) in weights {
            m.insert(format!("intrinsic/lambda_{name}"), f(value));
        }
        // How loud the bonus is against the task's reward: mean |bonus| / mean |extrinsic|.
        let mean_abs =
            |v: &[f32]| v.iter().map(|x| x.abs() as f64).sum::<f64>() / v.len().max(1) as f64;
        let extrinsic = mean_abs(&buffer.extrinsic);
        m.insert(
            "intrinsic/bonus_to_extrinsic".into(),
            f(if extrinsic > 0.0 {
                mean_abs(bonus_per_step) / extrinsic
            } else {
                0.0
            }),
        );
        m.insert("time/sim_s".into(), f(timing.sim));
        m.insert("time/policy_s".into(), f(timing.policy));
        m.insert("time/ppo_s".into(), f(timing.ppo));
        m.insert("time/intrinsic_s".into(), f(timing.intrinsic));
        Ok(m)
    }

    /// Fills the buffer with `n_steps` vectorised steps. Returns the (return, length) of episodes
    /// that ended and V of the observations after the rollout.
    pub(super) fn collect_rollout(
        &mut self,
        timing: &mut Timing,
        bar: &indicatif::ProgressBar,
    ) -> Result<(Vec<FinishedEpisode>, Vec<f32>)> {
        let p = self.config.params.clone();
        let (n_envs, obs_dim, action_dim) = (p.n_envs, self.obs_dim, self.action_dim);
        self.buffer.clear();
        let log_std = self.model.log_std().to_vec();
        let std: Vec<f32> = log_std.iter().map(|l| l.exp()).collect();
        let log_prob_const: f32 = log_std.iter().map(|l| l + 0.5 * LOG_2PI as f32).sum();
        // gSDE: one exploration matrix per environment for the whole rollout (SB3's
        // sde_sample_freq = -1).
        let exploration = if self.model.sde() {
            self.model.sample_exploration(n_envs, &mut self.rng)
        } else {
            Vec::new()
        };
        let mut finished = Vec::new();
        let mut obs_batch = vec![0f32; n_envs * obs_dim];
        let mut raw_actions = vec![0f32; n_envs * action_dim];
        let mut env_actions = vec![0f64; n_envs * action_dim];
        let mut rewards_now = vec![0f32; n_envs];
        let mut dones_now = vec![false; n_envs];
        let mut next_now = vec![0f32; n_envs * obs_dim];
        for _ in 0..p.n_steps {
            let started = Instant::now();
            for (row, slot) in obs_batch.chunks_exact_mut(obs_dim).zip(&self.slots) {
                for (o, &x) in row.iter_mut().zip(&slot.obs) {
                    *o = x as f32;
                }
            }
            if self.model.sde() {
                let values = self.sample_sde_actions(
                    &obs_batch,
                    &exploration,
                    &mut raw_actions,
                    &mut env_actions,
                )?;
                self.buffer.values.extend_from_slice(&values);
            } else {
                let mean = self.model.action_mean(&obs_batch, n_envs);
                let values = self.model.value(&obs_batch, n_envs);
                for e in 0..n_envs {
                    let mut squared = 0f32;
                    for (j, sigma) in std.iter().enumerate() {
                        let k = e * action_dim + j;
                        let noise = self.rng.normal() as f32;
                        squared += noise * noise;
                        raw_actions[k] = mean[k] + sigma * noise;
                        env_actions[k] = to_env_action(raw_actions[k], self.bounds);
                    }
                    self.buffer.log_probs.push(-0.5 * squared - log_prob_const);
                }
                self.buffer.values.extend_from_slice(&values);
            }
            timing.policy += started.elapsed().as_secs_f64();

            let started = Instant::now();
            for (slot, sample) in self
                .slots
                .iter_mut()
                .zip(raw_actions.chunks_exact(action_dim))
            {
                slot.env.policy_action(sample);
            }
            let outcomes = step_all(
                &mut self.slots,
                &env_actions,
                action_dim,
                self.env_pool.as_ref(),
            )?;
            timing.sim += started.elapsed().as_secs_f64();

            self.buffer.obs.extend_from_slice(&obs_batch);
            self.buffer.actions.extend_from_slice(&raw_actions);
            let mut truncated_final: Vec<(usize, Vec<f32>)> = Vec::new();
            for (e, outcome) in outcomes.into_iter().enumerate() {
                let step = self.global_step + e as u64;
                let outcome = outcome.map_err(|err| {
                    anyhow!("environment {e} rejected a step at global step {step}: {err}")
                })?;
                check_obs(
                    &outcome.obs,
                    obs_dim,
                    &format!("environment {e} at global step {step}"),
                )?;
                ensure!(
                    outcome.reward.is_finite(),
                    "environment {e} returned a non-finite reward ({}) at global step {step}",
                    outcome.reward
                );
                let slot = &mut self.slots[e];
                self.buffer.episode_starts.push(slot.episode_start);
                slot.episode_actions
                    .extend_from_slice(&env_actions[e * action_dim..(e + 1) * action_dim]);
                slot.episode_return += outcome.reward;
                slot.episode_length += 1;
                rewards_now[e] = outcome.reward as f32;
                let done = outcome.terminated || outcome.truncated;
                dones_now[e] = done;
                let next: Vec<f32> = outcome.obs.iter().map(|&x| x as f32).collect();
                next_now[e * obs_dim..(e + 1) * obs_dim].copy_from_slice(&next);
                if outcome.truncated && !outcome.terminated {
                    truncated_final.push((e, next));
                }
                if done {
                    finished.push((slot.episode_return, slot.episode_length));
                    self.episodes += 1;
                    if self.recent_returns.len() == p.recent_episodes {
                        self.recent_returns.pop_front();
                    }
                    self.recent_returns.push_back(slot.episode_return);
                    slot.episode_index += 1;
                    slot.episode_return = 0.0;
                    slot.episode_length = 0;
                    slot.episode_actions.clear();
                    slot.obs =
                        slot.env
                            .reset(Some(reset_seed(self.config.seed, e, slot.episode_index)));
                    check_obs(&slot.obs, obs_dim, &format!("environment {e} after reset"))?;
                    slot.episode_start = true;
                } else {
                    slot.obs = outcome.obs;
                    slot.episode_start = false;
                }
            }
            let mut bootstrap = vec![0f32; n_envs];
            if !truncated_final.is_empty() {
                let started = Instant::now();
                let flat: Vec<f32> = truncated_final
                    .iter()
                    .flat_map(|(_, o)| o.iter().copied())
                    .collect();
                let v = self.model.value(&flat, truncated_final.len());
                for ((e, _), v) in truncated_final.iter().zip(v) {
                    bootstrap[*e] = (p.gamma * v as f64) as f32;
                }
                timing.policy += started.elapsed().as_secs_f64();
            }
            self.buffer
                .truncation_bootstrap
                .extend_from_slice(&bootstrap);
            self.buffer.extrinsic.extend_from_slice(&rewards_now);
            self.buffer.dones.extend_from_slice(&dones_now);
            self.buffer.next_obs.extend_from_slice(&next_now);
            if let Some(module) = &mut self.intrinsic {
                module.watch(&Transition {
                    obs: &obs_batch,
                    actions: &raw_actions,
                    rewards: &rewards_now,
                    dones: &dones_now,
                    next_obs: &next_now,
                })?;
            }
            self.global_step += n_envs as u64;
            bar.set_position(self.global_step);
        }
        for (row, slot) in obs_batch.chunks_exact_mut(obs_dim).zip(&self.slots) {
            for (o, &x) in row.iter_mut().zip(&slot.obs) {
                *o = x as f32;
            }
        }
        let last_values = self.model.value(&obs_batch, n_envs);
        Ok((finished, last_values))
    }

    /// gSDE's actions for a batch of observations: mean + z(s)ᵀE with each environment's matrix E,
    /// their log-probabilities under N(μ(s), σ(s)²) pushed to the buffer; returns V(s).
    pub(super) fn sample_sde_actions(
        &mut self,
        obs: &[f32],
        exploration: &[Vec<f32>],
        raw_actions: &mut [f32],
        env_actions: &mut [f64],
    ) -> Result<Vec<f32>> {
        let action_dim = self.action_dim;
        let n_envs = exploration.len();
        let pass = self.model.policy_pass(obs, n_envs);
        let (mean, features) = (pass.output(), pass.last_hidden());
        let sigma = self.model.sde_std(features, n_envs);
        let values = self.model.value(obs, n_envs);
        let n_features = features.len() / n_envs;
        for (e, matrix) in exploration.iter().enumerate() {
            let z = &features[e * n_features..(e + 1) * n_features];
            let mut log_prob = 0f32;
            for j in 0..action_dim {
                let k = e * action_dim + j;
                let noise: f32 = z
                    .iter()
                    .enumerate()
                    .map(|(i, zi)| zi * matrix[i * action_dim + j])
                    .sum();
                raw_actions[k] = mean[k] + noise;
                env_actions[k] = to_env_action(raw_actions[k], self.bounds);
                let s = sigma[k];
                log_prob += -0.5 * (noise / s).powi(2) - s.ln() - 0.5 * LOG_2PI as f32;
            }
            self.buffer.log_probs.push(log_prob);
        }
        Ok(values)
    }
}
