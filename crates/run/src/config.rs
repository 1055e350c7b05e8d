//! A run's identity and files: [`RunConfig`] (written to `config.json`), the names of the files
//! in a run folder, and the run's intrinsic-reward module as the trainer and the intrinsic-reward
//! node both build it.

use std::fs;
use std::path::Path;

use anyhow::{anyhow, Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use softmanip_intrinsic::{build_module, IntrinsicReward, ModuleShape};
use softmanip_seeds::derive_seed;

use crate::{Method, Params};

/// Everything that defines a run; written to `config.json` in the run folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    pub task: String,
    pub body: String,
    pub method: Method,
    pub seed: u64,
    pub total_steps: u64,
    pub params: Params,
}

pub const CONFIG_FILE: &str = "config.json";
pub const METRICS_FILE: &str = "metrics.jsonl";
pub const CURVE_FILE: &str = "learning_curve.png";
pub const CHECKPOINT_DIR: &str = "checkpoint";

/// Metric keys that measure wall-clock time and so differ between otherwise identical runs.
pub fn is_timing_metric(key: &str) -> bool {
    key == "charts/SPS" || key.starts_with("time/")
}

/// A run's metrics.jsonl without its wall-clock fields: what two runs of one seed must agree on.
pub fn metrics_without_timing(run_dir: &Path) -> Result<Vec<Value>> {
    let path = run_dir.join(METRICS_FILE);
    let text = fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    text.lines()
        .enumerate()
        .map(|(i, line)| {
            let mut metrics: Map<String, Value> = serde_json::from_str(line)
                .with_context(|| format!("{} line {}", path.display(), i + 1))?;
            metrics.retain(|k, _| !is_timing_metric(k));
            Ok(Value::Object(metrics))
        })
        .collect()
}

impl RunConfig {
    /// Writes `config.json` into `run_dir`: the one writer of that file.
    pub fn save(&self, run_dir: &Path) -> Result<()> {
        let path = run_dir.join(CONFIG_FILE);
        fs::write(&path, serde_json::to_string_pretty(self)?)
            .with_context(|| format!("writing {}", path.display()))
    }

    pub fn load(run_dir: &Path) -> Result<Self> {
        let path = run_dir.join(CONFIG_FILE);
        let text = fs::read_to_string(&path).with_context(|| {
            format!(
                "{} is not a run folder (no readable {CONFIG_FILE})",
                run_dir.display()
            )
        })?;
        let config: RunConfig = serde_json::from_str(&text)
            .map_err(|e| anyhow!("{} is malformed: {e}", path.display()))?;
        config.params.validate()?;
        Ok(config)
    }
}

/// The intrinsic-reward module of a run's method (None for ppo and gsde), built exactly as the
/// in-process trainer builds it: seeded from `derive_seed(run seed, 1)`, with the run's n_envs.
pub fn build_intrinsic(
    config: &RunConfig,
    layout: &softmanip_sim::ObsLayout,
    action_dim: usize,
) -> Result<Option<Box<dyn IntrinsicReward>>> {
    let Some(method) = config.method.intrinsic() else {
        return Ok(None);
    };
    let shape = ModuleShape {
        obs_dim: layout.dim,
        robot_indices: layout.robot_indices(),
        object_indices: layout.object_indices(),
        action_dim,
        n_envs: config.params.n_envs,
    };
    let seed = derive_seed(config.seed, 1);
    build_module(method, &config.params.intrinsic, &shape, seed).map(Some)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_saved_config_loads_back_equal() {
        let dir = std::env::temp_dir().join(format!("softmanip-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let config = RunConfig {
            task: "Carrier-v0".into(),
            body: "carrier_bot".into(),
            method: Method::DecomposedRnd,
            seed: 3,
            total_steps: 4096,
            params: Params::default(),
        };
        config.save(&dir).unwrap();
        assert_eq!(RunConfig::load(&dir).unwrap(), config);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
