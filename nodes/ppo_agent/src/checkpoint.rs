//! Checkpoints: everything a run needs to continue exactly (weights, Adam moments, module state,
//! RNG, environment bookkeeping), written next to the previous one and swapped in, with a manifest
//! holding a SHA-256 digest of each file and the run's identity, so a damaged checkpoint or another
//! run's is refused with a message naming the file instead of being loaded.

use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, ensure, Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use sha2::{Digest, Sha256};
use softmanip_intrinsic::net::{self, TensorMap};
use softmanip_seeds::Rng;
use softmanip_sim::Environment;
use tch::Tensor;

use crate::policy::ActorCritic;
use softmanip_seeds::reset_seed;

use crate::trainer::Trainer;
use softmanip_run::{RunConfig, CHECKPOINT_DIR, METRICS_FILE};

const TENSORS_FILE: &str = "tensors.ot";
const STATE_FILE: &str = "state.json";
const MANIFEST_FILE: &str = "manifest.json";
const CHECKPOINT_VERSION: u32 = 2;

type NamedTensors = Vec<(String, Tensor)>;

#[derive(Serialize, Deserialize)]
pub(crate) struct EnvSnapshot {
    episode_index: u64,
    episode_return: f64,
    episode_length: usize,
    episode_start: bool,
    episode_actions: Vec<f64>,
    obs: Vec<f64>,
}

#[derive(Serialize, Deserialize)]
pub(crate) struct CheckpointState {
    version: u32,
    global_step: u64,
    updates: u64,
    episodes: u64,
    rng: Rng,
    recent_returns: Vec<f64>,
    envs: Vec<EnvSnapshot>,
    intrinsic: Option<Value>,
}

/// What a checkpoint belongs to; a checkpoint is only loaded into the same run.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunIdentity {
    pub task: String,
    pub body: String,
    pub method: String,
    pub seed: u64,
    pub obs_dim: usize,
    pub action_dim: usize,
    pub n_envs: usize,
}

impl RunIdentity {
    pub fn of(config: &RunConfig, obs_dim: usize, action_dim: usize) -> Self {
        RunIdentity {
            task: config.task.clone(),
            body: config.body.clone(),
            method: config.method.as_str().to_string(),
            seed: config.seed,
            obs_dim,
            action_dim,
            n_envs: config.params.n_envs,
        }
    }
}

/// `Pusher-v0 with pusher_bot (decomposed-rnd, seed 0, 1 environment, 74 observations, 16
/// actions)`: every field, in words.
impl std::fmt::Display for RunIdentity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let plural = |n: usize, what: &str| format!("{n} {what}{}", if n == 1 { "" } else { "s" });
        write!(
            f,
            "{} with {} ({}, seed {}, {}, {}, {})",
            self.task,
            self.body,
            self.method,
            self.seed,
            plural(self.n_envs, "environment"),
            plural(self.obs_dim, "observation"),
            plural(self.action_dim, "action")
        )
    }
}

impl RunIdentity {
    /// The fields in which `other` differs, named as a user would: `["task", "seed"]`.
    pub fn differences(&self, other: &RunIdentity) -> Vec<&'static str> {
        [
            ("task", self.task != other.task),
            ("body", self.body != other.body),
            ("method", self.method != other.method),
            ("seed", self.seed != other.seed),
            ("observation size", self.obs_dim != other.obs_dim),
            ("action size", self.action_dim != other.action_dim),
            ("number of environments", self.n_envs != other.n_envs),
        ]
        .into_iter()
        .filter_map(|(name, differs)| differs.then_some(name))
        .collect()
    }
}

/// `a`, `a and b`, `a, b and c`.
fn and_list(items: &[&str]) -> String {
    match items {
        [] => String::new(),
        [only] => (*only).to_string(),
        [rest @ .., last] => format!("{} and {last}", rest.join(", ")),
    }
}

#[derive(Debug, Serialize, Deserialize)]
struct Manifest {
    version: u32,
    identity: RunIdentity,
    /// (file name, lowercase hex SHA-256 of its bytes).
    files: Vec<(String, String)>,
}

fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// How a resumed run continues the episode that was in progress at the checkpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResumeEpisodes {
    /// Reset with the episode's seed and replay its actions, so the run continues exactly as if
    /// it had not stopped. Needs an environment that reproduces itself (the simulator).
    Replay,
    /// Start the next episode instead; the interrupted one is dropped. For state sources that
    /// cannot be replayed (a real robot, a remote simulator).
    Restart,
}

/// Checks a checkpoint folder's manifest against its files and the expected identity; returns the
/// verified tensors and state text.
fn read_verified(dir: &Path, identity: &RunIdentity) -> Result<(TensorMap, String)> {
    let manifest_path = dir.join(MANIFEST_FILE);
    // Checkpoints from before the manifest hold the same files without it; their
    // contents cannot be checked, so they are refused with the reason rather than as missing.
    ensure!(
        manifest_path.exists() || !dir.join(TENSORS_FILE).exists(),
        "checkpoint {} has no {MANIFEST_FILE}: an earlier softmanip wrote it, and this build \
         (version {CHECKPOINT_VERSION}) reads only checkpoints whose files a manifest vouches for",
        dir.display()
    );
    let text = fs::read_to_string(&manifest_path)
        .with_context(|| format!("reading checkpoint manifest {}", manifest_path.display()))?;
    let manifest: Manifest = serde_json::from_str(&text).map_err(|e| {
        anyhow!(
            "checkpoint manifest {} is corrupt: {e}",
            manifest_path.display()
        )
    })?;
    ensure!(
        manifest.version == CHECKPOINT_VERSION,
        "checkpoint {} has version {}, this build reads version {CHECKPOINT_VERSION}",
        dir.display(),
        manifest.version
    );
    ensure!(
        &manifest.identity == identity,
        "checkpoint {} belongs to another run: it was trained on {}; this run is {}: they differ in {}",
        manifest_path.display(),
        manifest.identity,
        identity,
        and_list(&manifest.identity.differences(identity))
    );
    let mut verified = Vec::new();
    for name in [TENSORS_FILE, STATE_FILE] {
        let path = dir.join(name);
        let bytes = fs::read(&path)
            .with_context(|| format!("reading checkpoint file {}", path.display()))?;
        let want = manifest
            .files
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, d)| d.as_str())
            .ok_or_else(|| {
                anyhow!(
                    "checkpoint manifest {} lacks {name}",
                    manifest_path.display()
                )
            })?;
        ensure!(
            sha256_hex(&bytes) == want,
            "checkpoint file {} is corrupt (its SHA-256 differs from the manifest's)",
            path.display()
        );
        verified.push(bytes);
    }
    let tensors = net::load_tensors(&dir.join(TENSORS_FILE))?;
    let state = String::from_utf8(verified.pop().unwrap_or_default()).map_err(|_| {
        anyhow!(
            "checkpoint state {} is not UTF-8",
            dir.join(STATE_FILE).display()
        )
    })?;
    Ok((tensors, state))
}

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
        let dir = self.out.join(CHECKPOINT_DIR);
        let tmp = self.out.join(format!("{CHECKPOINT_DIR}.tmp"));
        let old = self.out.join(format!("{CHECKPOINT_DIR}.old"));
        if tmp.exists() {
            fs::remove_dir_all(&tmp)?;
        }
        fs::create_dir_all(&tmp)?;
        net::save_tensors(&tmp.join(TENSORS_FILE), &tensors)?;
        let state_text = serde_json::to_string(&state)?;
        fs::write(tmp.join(STATE_FILE), &state_text)?;
        let manifest = Manifest {
            version: CHECKPOINT_VERSION,
            identity: self.identity(),
            files: vec![
                (
                    TENSORS_FILE.to_string(),
                    sha256_hex(&fs::read(tmp.join(TENSORS_FILE))?),
                ),
                (STATE_FILE.to_string(), sha256_hex(state_text.as_bytes())),
            ],
        };
        fs::write(
            tmp.join(MANIFEST_FILE),
            serde_json::to_string_pretty(&manifest)?,
        )?;
        if dir.exists() {
            if old.exists() {
                fs::remove_dir_all(&old)?;
            }
            fs::rename(&dir, &old)?;
        }
        fs::rename(&tmp, &dir)?;
        if old.exists() {
            fs::remove_dir_all(&old)?;
        }
        Ok(())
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

/// The run's checkpoint folder, or the previous one if a crash interrupted the swap.
pub(crate) fn checkpoint_dir(run: &Path) -> Result<PathBuf> {
    let dir = run.join(CHECKPOINT_DIR);
    if dir.join(STATE_FILE).exists() {
        return Ok(dir);
    }
    let old = run.join(format!("{CHECKPOINT_DIR}.old"));
    if old.join(STATE_FILE).exists() {
        return Ok(old);
    }
    bail!(
        "{} has no checkpoint yet (the run stopped before its first update finished); run the same \
         train command without --resume to start it afresh",
        run.display()
    )
}

/// Loads only the policy of a run's checkpoint (for evaluation).
pub fn load_policy(
    run: &Path,
    config: &RunConfig,
    obs_dim: usize,
    action_dim: usize,
) -> Result<ActorCritic> {
    load_policy_from(&checkpoint_dir(run)?, config, obs_dim, action_dim)
}

/// Loads the policy of a given checkpoint folder (a run's `checkpoint/` or a copy of one),
/// verified against its manifest and the run's identity.
pub fn load_policy_from(
    checkpoint: &Path,
    config: &RunConfig,
    obs_dim: usize,
    action_dim: usize,
) -> Result<ActorCritic> {
    let identity = RunIdentity::of(config, obs_dim, action_dim);
    let (tensors, _) = read_verified(checkpoint, &identity)?;
    let mut model = ActorCritic::new(
        obs_dim,
        action_dim,
        &config.params,
        config.method.uses_sde(),
        &mut Rng::new(0),
    )?;
    model
        .load_variables("model", &tensors)
        .context("the checkpoint does not fit this task's observation and action sizes")?;
    ensure!(
        model.is_finite(),
        "the checkpointed policy has non-finite parameters"
    );
    Ok(model)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn identity() -> RunIdentity {
        RunIdentity {
            task: "Pusher-v0".into(),
            body: "pusher_bot".into(),
            method: "decomposed-rnd".into(),
            seed: 0,
            obs_dim: 74,
            action_dim: 16,
            n_envs: 1,
        }
    }

    /// Issue 22: another run's checkpoint was refused with both identities as Rust Debug
    /// structures (`RunIdentity { task: "Pusher-v0", ... }`).
    #[test]
    fn another_runs_checkpoint_is_refused_in_words_naming_what_differs() {
        let dir = std::env::temp_dir().join(format!("softmanip-identity-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let manifest = Manifest {
            version: CHECKPOINT_VERSION,
            identity: identity(),
            files: vec![],
        };
        fs::write(
            dir.join(MANIFEST_FILE),
            serde_json::to_string(&manifest).unwrap(),
        )
        .unwrap();
        let this = RunIdentity {
            seed: 3,
            n_envs: 2,
            ..identity()
        };
        let err = format!("{:#}", read_verified(&dir, &this).unwrap_err());
        assert_eq!(
            err,
            format!(
                "checkpoint {} belongs to another run: it was trained on Pusher-v0 with pusher_bot \
                 (decomposed-rnd, seed 0, 1 environment, 74 observations, 16 actions); this run \
                 is Pusher-v0 with pusher_bot (decomposed-rnd, seed 3, 2 environments, 74 \
                 observations, 16 actions): they differ in seed and number of environments",
                dir.join(MANIFEST_FILE).display()
            )
        );
        let other = RunIdentity {
            task: "Carrier-v0".into(),
            body: "carrier_bot".into(),
            obs_dim: 72,
            ..identity()
        };
        assert_eq!(
            identity().differences(&other),
            ["task", "body", "observation size"]
        );
        fs::remove_dir_all(&dir).unwrap();
    }
}
