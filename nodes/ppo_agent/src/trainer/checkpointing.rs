//! The trainer's side of a checkpoint: what it exports (weights, Adam moments, the module, RNG,
//! episode bookkeeping) and how it restores a run from one, replaying interrupted episodes.

use super::*;
use crate::checkpoint::{CheckpointState, EnvSnapshot};
use softmanip_intrinsic::net;
use softmanip_run::checkpoint::{self, read_verified, CHECKPOINT_VERSION, STATE_FILE};
use softmanip_run::RunIdentity;
use tch::Tensor;

type NamedTensors = Vec<(String, Tensor)>;

impl<E: Environment + Clone + Send> Trainer<E> {
    pub(crate) fn export_tensors(&self) -> Result<(NamedTensors, Option<Value>)> {
        let mut tensors = Vec::new();
        net::export_variables(&self.model.variables(), "model", &mut tensors);
        self.model.export_adam(&self.adam, "adam", &mut tensors);
        let intrinsic = match &self.intrinsic {
            Some(module) => Some(module.export(&mut tensors)?),
            None => None,
        };
        Ok((tensors, intrinsic))
    }

    /// Writes the checkpoint next to the old one, then swaps, so a crash never leaves no checkpoint.
    pub fn save_checkpoint(&self) -> Result<()> {
        let (tensors, intrinsic) = self.export_tensors()?;
        let state = CheckpointState {
            version: CHECKPOINT_VERSION,
            global_step: self.global_step,
            updates: self.updates,
            episodes: self.episodes,
            rng: self.rng.clone(),
            recent_returns: self.recent_returns.iter().copied().collect(),
            envs: self
                .slots
                .iter()
                .map(|s| EnvSnapshot {
                    episode_index: s.episode_index,
                    episode_return: s.episode_return,
                    episode_length: s.episode_length,
                    episode_start: s.episode_start,
                    episode_actions: s.episode_actions.clone(),
                    obs: s.obs.clone(),
                })
                .collect(),
            intrinsic,
        };
        let state_text = serde_json::to_string(&state)?;
        checkpoint::write(
            &self.out.join(CHECKPOINT_DIR),
            &self.identity(),
            &tensors,
            &state_text,
        )
    }

    fn identity(&self) -> RunIdentity {
        RunIdentity::of(&self.config, self.obs_dim, self.action_dim)
    }

    pub(crate) fn load_checkpoint(&mut self, episodes: ResumeEpisodes) -> Result<()> {
        let dir = checkpoint_dir(&self.out)?;
        let state_path = dir.join(STATE_FILE);
        let (tensors, text) = read_verified(&dir, &self.identity())?;
        let state: CheckpointState = serde_json::from_str(&text)
            .map_err(|e| anyhow!("checkpoint state {} is corrupt: {e}", state_path.display()))?;
        ensure!(
            state.version == CHECKPOINT_VERSION,
            "checkpoint version {} is not supported",
            state.version
        );
        ensure!(
            state.envs.len() == self.slots.len(),
            "checkpoint has {} environments, the run has {}",
            state.envs.len(),
            self.slots.len()
        );
        self.model.load_variables("model", &tensors)?;
        self.model.import_adam(&mut self.adam, "adam", &tensors)?;
        match (&mut self.intrinsic, state.intrinsic) {
            (Some(module), Some(s)) => module.import(&tensors, s)?,
            (None, None) => {}
            _ => bail!("checkpoint and run disagree on whether there is an intrinsic reward"),
        }
        self.global_step = state.global_step;
        self.updates = state.updates;
        self.episodes = state.episodes;
        self.rng = state.rng;
        self.recent_returns = state.recent_returns.into();
        let seed = self.config.seed;
        for (i, (slot, snap)) in self.slots.iter_mut().zip(state.envs).enumerate() {
            if episodes == ResumeEpisodes::Restart {
                // The interrupted episode is dropped; the next one starts with its own seed.
                let episode = snap.episode_index + u64::from(!snap.episode_start);
                slot.obs = slot.env.reset(Some(reset_seed(seed, i, episode)));
                slot.episode_start = true;
                slot.episode_index = episode;
                slot.episode_return = 0.0;
                slot.episode_length = 0;
                slot.episode_actions.clear();
                continue;
            }
            // Rebuild the simulator state: the seeded reset of this episode, then its actions.
            let mut obs = slot
                .env
                .reset(Some(reset_seed(seed, i, snap.episode_index)));
            for action in snap.episode_actions.chunks(self.action_dim) {
                obs = slot
                    .env
                    .step(action)
                    .map_err(|e| anyhow!("replaying environment {i}'s episode: {e}"))?
                    .obs;
            }
            ensure!(
                obs == snap.obs,
                "environment {i} does not reproduce its checkpointed state on replay, so the run cannot \
                 resume exactly"
            );
            slot.obs = obs;
            slot.episode_start = snap.episode_start;
            slot.episode_index = snap.episode_index;
            slot.episode_return = snap.episode_return;
            slot.episode_length = snap.episode_length;
            slot.episode_actions = snap.episode_actions;
        }
        self.restore_metrics()?;
        Ok(())
    }

    /// Drops metrics lines written after the checkpoint and rebuilds the learning curve.
    fn restore_metrics(&mut self) -> Result<()> {
        let path = self.out.join(METRICS_FILE);
        let text = fs::read_to_string(&path).unwrap_or_default();
        let kept: Vec<&str> = text.lines().take(self.updates as usize).collect();
        ensure!(
            kept.len() as u64 == self.updates,
            "{} has {} lines but the checkpoint is at update {}",
            path.display(),
            kept.len(),
            self.updates
        );
        self.curve.clear();
        for line in &kept {
            let v: Value = serde_json::from_str(line)
                .map_err(|e| anyhow!("{} is corrupt: {e}", path.display()))?;
            if let (Some(step), Some(ret)) = (
                v["global_step"].as_u64(),
                v["charts/episodic_return"].as_f64(),
            ) {
                self.curve.push((step, ret));
            }
        }
        let mut body = kept.join("\n");
        if !body.is_empty() {
            body.push('\n');
        }
        fs::write(&path, body)?;
        Ok(())
    }
}
