//! A run's checkpoint folder on disk, for every writer (the trainer, the intrinsic-reward node):
//! a tensor archive and a state text, written next to the previous checkpoint and swapped in, with
//! a manifest holding a SHA-256 digest of each file and the run's identity, so a damaged
//! checkpoint or another run's is refused with a message naming the file instead of being loaded.

use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, ensure, Context, Result};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use softmanip_intrinsic::net::{self, TensorMap};
use tch::Tensor;

use crate::RunConfig;

pub const TENSORS_FILE: &str = "tensors.ot";
pub const STATE_FILE: &str = "state.json";
pub const MANIFEST_FILE: &str = "manifest.json";
pub const CHECKPOINT_VERSION: u32 = 2;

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

/// Writes a checkpoint into `dir`: the files go to `dir.tmp` first, which then replaces `dir`
/// (the old one kept as `dir.old` until the swap is done), so a crash never leaves none.
pub fn write(
    dir: &Path,
    identity: &RunIdentity,
    tensors: &[(String, Tensor)],
    state_text: &str,
) -> Result<()> {
    let tmp = sibling(dir, "tmp");
    let old = sibling(dir, "old");
    if tmp.exists() {
        fs::remove_dir_all(&tmp)?;
    }
    fs::create_dir_all(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    net::save_tensors(&tmp.join(TENSORS_FILE), tensors)?;
    fs::write(tmp.join(STATE_FILE), state_text)?;
    let manifest = Manifest {
        version: CHECKPOINT_VERSION,
        identity: identity.clone(),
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
        fs::rename(dir, &old)?;
    }
    fs::rename(&tmp, dir)?;
    if old.exists() {
        fs::remove_dir_all(&old)?;
    }
    Ok(())
}

/// The checkpoint [`write()`] left in `dir`, or the previous one if a crash interrupted the swap;
/// None when there is neither.
pub fn find(dir: &Path) -> Option<PathBuf> {
    [dir.to_path_buf(), sibling(dir, "old")]
        .into_iter()
        .find(|d| d.join(STATE_FILE).exists())
}

/// `dir` with `.suffix` appended to its last component.
fn sibling(dir: &Path, suffix: &str) -> PathBuf {
    let mut name = dir.file_name().unwrap_or_default().to_os_string();
    name.push(format!(".{suffix}"));
    dir.with_file_name(name)
}

/// Checks a checkpoint folder's manifest against its files and the expected identity; returns the
/// verified tensors and state text.
pub fn read_verified(dir: &Path, identity: &RunIdentity) -> Result<(TensorMap, String)> {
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

    /// What `write` leaves is what `find` and `read_verified` give back; a second write replaces
    /// the first; a swap cut off after the old checkpoint was moved aside is still found; a
    /// changed byte is refused naming the file.
    #[test]
    fn written_checkpoints_read_back_survive_an_interrupted_swap_and_refuse_damage() {
        let root = std::env::temp_dir().join(format!("softmanip-ckpt-{}", std::process::id()));
        let _ = fs::remove_dir_all(&root);
        fs::create_dir_all(&root).unwrap();
        let dir = root.join("checkpoint");
        assert_eq!(find(&dir), None);
        let tensors = |x: f32| vec![("w".to_string(), Tensor::from_slice(&[x, 2.0]))];
        write(&dir, &identity(), &tensors(1.0), "{\"n\": 1}").unwrap();
        write(&dir, &identity(), &tensors(3.0), "{\"n\": 2}").unwrap();
        let found = find(&dir).unwrap();
        let (read, state) = read_verified(&found, &identity()).unwrap();
        assert_eq!(state, "{\"n\": 2}");
        assert_eq!(Vec::<f32>::try_from(&read["w"]).unwrap(), [3.0, 2.0]);
        assert!(!sibling(&dir, "tmp").exists() && !sibling(&dir, "old").exists());

        fs::rename(&dir, sibling(&dir, "old")).unwrap();
        assert_eq!(find(&dir), Some(sibling(&dir, "old")));
        fs::rename(sibling(&dir, "old"), &dir).unwrap();

        fs::write(dir.join(STATE_FILE), "{\"n\": 3}").unwrap();
        let err = format!("{:#}", read_verified(&dir, &identity()).unwrap_err());
        assert!(err.contains("state.json is corrupt"), "{err}");
        fs::remove_dir_all(&root).unwrap();
    }
}
