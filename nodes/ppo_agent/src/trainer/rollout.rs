//! Collecting experience: each environment's slot and episode bookkeeping, the observation
//! warm-up before training, and one rollout of `n_steps` vectorised steps (policy samples, gSDE's
//! noise, environment steps, episode ends and resets, the module's `watch`).

use super::*;

/// One environment and the bookkeeping of its current episode.
pub(crate) struct EnvSlot<E> {
    pub(crate) env: E,
    pub(crate) obs: Vec<f64>,
    pub(crate) episode_start: bool,
    pub(crate) episode_index: u64,
    pub(crate) episode_return: f64,
    pub(crate) episode_length: usize,
    /// Actions sent since the last reset, replayed on resume to rebuild the simulator state.
    pub(crate) episode_actions: Vec<f64>,
}

/// (return, length) of an episode that ended during a rollout.
pub(super) type FinishedEpisode = (f64, usize);

pub(super) fn check_obs(obs: &[f64], dim: usize, what: &str) -> Result<()> {
    ensure!(
        obs.len() == dim,
        "{what}: observation has {} entries, expected {dim}",
        obs.len()
    );
    if let Some(i) = obs.iter().position(|x| !x.is_finite()) {
        bail!("{what}: observation entry {i} is {}", obs[i]);
    }
    Ok(())
}

pub(super) fn step_all<E: Environment + Send>(
    slots: &mut [EnvSlot<E>],
    actions: &[f64],
    action_dim: usize,
    pool: Option<&rayon::ThreadPool>,
) -> Result<Vec<Result<StepOutcome, SimError>>> {
    use rayon::prelude::*;
    match pool {
        // Each environment steps on its own, so which worker runs it cannot change a result. A
        // worker's panic comes back here (rayon re-raises it) and becomes the run's error.
        Some(pool) if slots.len() > 1 => {
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                pool.install(|| {
                    slots
                        .par_iter_mut()
                        .zip(actions.par_chunks_exact(action_dim))
                        .map(|(slot, a)| slot.env.step(a))
                        .collect()
                })
            }))
            .map_err(|_| anyhow!("an environment worker thread panicked"))
        }
        _ => Ok(slots
            .iter_mut()
            .zip(actions.chunks_exact(action_dim))
            .map(|(slot, a)| slot.env.step(a))
            .collect()),
    }
}

impl<E: Environment + Clone + Send> Trainer<E> {
    /// RLeXplore's observation warm-up: each environment takes `obs_warmup_steps` uniformly random
    /// actions, continued to the end of the episode then in progress, and the module merges the
    /// transitions into its observation statistics. Training then starts at the next episode, so a
    /// state source that resets itself at episode ends (the DDS simulator) follows without a
    /// mid-episode reset. Not training steps: no step count, metric or PPO update sees them.
    pub(super) fn warm_up(&mut self) -> Result<()> {
        let steps = self.config.params.intrinsic.obs_warmup_steps;
        let Some(module) = &mut self.intrinsic else {
            return Ok(());
        };
        if steps == 0 || !module.wants_warmup() {
            return Ok(());
        }
        let (n_envs, obs_dim, action_dim) = (self.slots.len(), self.obs_dim, self.action_dim);
        let mut rng = Rng::new(derive_seed(self.config.seed, 3));
        let (mut obs, mut actions, mut next_obs, mut dones) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut action = vec![0f64; action_dim];
        let mut raw = vec![0f32; action_dim];
        let mut taken = 0usize;
        let mut in_episode = vec![true; n_envs];
        // Vectorised like training: every environment steps until all have passed `steps` and
        // finished their episode; an environment that is done waits (its rows are not recorded).
        while in_episode.iter().any(|&b| b) {
            for (e, slot) in self.slots.iter_mut().enumerate() {
                if !in_episode[e] {
                    continue;
                }
                for (r, a) in raw.iter_mut().zip(action.iter_mut()) {
                    *r = (2.0 * rng.uniform() - 1.0) as f32;
                    *a = to_env_action(*r, self.bounds);
                }
                slot.env.policy_action(&raw);
                let outcome = slot
                    .env
                    .step(&action)
                    .map_err(|err| anyhow!("environment {e} rejected a warm-up step: {err}"))?;
                check_obs(
                    &outcome.obs,
                    obs_dim,
                    &format!("environment {e} in the warm-up"),
                )?;
                obs.extend(slot.obs.iter().map(|&x| x as f32));
                actions.extend_from_slice(&raw);
                next_obs.extend(outcome.obs.iter().map(|&x| x as f32));
                let done = outcome.terminated || outcome.truncated;
                dones.push(done);
                if done {
                    slot.episode_index += 1;
                    slot.obs =
                        slot.env
                            .reset(Some(reset_seed(self.config.seed, e, slot.episode_index)));
                    check_obs(&slot.obs, obs_dim, &format!("environment {e} after reset"))?;
                    if taken + 1 >= steps {
                        in_episode[e] = false;
                    }
                } else {
                    slot.obs = outcome.obs;
                }
            }
            taken += 1;
        }
        let rollout = Rollout {
            obs: &obs,
            actions: &actions,
            next_obs: &next_obs,
            dones: &dones,
            obs_dim,
            action_dim,
            n_envs: 1,
            len: dones.len(),
        };
        module.warmup(&rollout)
    }

    /// Fills the buffer with `n_steps` vectorised steps. Returns the (return, length) of episodes
    /// that ended and V of the observations after the rollout.
    // One piece on purpose (~140 lines): the order of its random draws, steps, resets and the
    // module's `watch` is what makes a seed's run reproducible, and it reads best in sequence.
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
                let values = self.sample_gaussian_actions(
                    &obs_batch,
                    (&std, log_prob_const),
                    &mut raw_actions,
                    &mut env_actions,
                );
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
                    finished.push(self.finish_episode(e)?);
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

    /// Gaussian actions for a batch of observations: mean + σ·noise with one normal draw per
    /// action entry, environment by environment; their log-probabilities pushed to the buffer
    /// (`log_prob_const` = Σ log σ + ½ log 2π per action); returns V(s).
    fn sample_gaussian_actions(
        &mut self,
        obs: &[f32],
        (std, log_prob_const): (&[f32], f32),
        raw_actions: &mut [f32],
        env_actions: &mut [f64],
    ) -> Vec<f32> {
        let (n_envs, action_dim) = (self.slots.len(), self.action_dim);
        let mean = self.model.action_mean(obs, n_envs);
        let values = self.model.value(obs, n_envs);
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
        values
    }

    /// Environment `e`'s episode just ended: counts it, and resets the environment with the next
    /// episode's seed. Returns the episode's (return, length).
    fn finish_episode(&mut self, e: usize) -> Result<FinishedEpisode> {
        let recent_episodes = self.config.params.recent_episodes;
        let slot = &mut self.slots[e];
        let episode = (slot.episode_return, slot.episode_length);
        self.episodes += 1;
        if self.recent_returns.len() == recent_episodes {
            self.recent_returns.pop_front();
        }
        self.recent_returns.push_back(slot.episode_return);
        slot.episode_index += 1;
        slot.episode_return = 0.0;
        slot.episode_length = 0;
        slot.episode_actions.clear();
        slot.obs = slot
            .env
            .reset(Some(reset_seed(self.config.seed, e, slot.episode_index)));
        check_obs(
            &slot.obs,
            self.obs_dim,
            &format!("environment {e} after reset"),
        )?;
        slot.episode_start = true;
        Ok(episode)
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
