//! Every hyper-parameter of a training run, in one struct.
//!
//! Defaults are Stable-Baselines3's PPO defaults (the paper kept them for every method) and the paper's
//! best intrinsic weights. Values come, in increasing precedence, from the defaults, a TOML parameter
//! file (`--params FILE`), `--set key=value` overrides, and the dedicated command-line flags.

use std::path::Path;

use anyhow::{anyhow, bail, ensure, Context, Result};
use serde::{Deserialize, Serialize};
use softmanip_intrinsic::IntrinsicParams;

/// Where the intrinsic bonus enters PPO (see [`Params::intrinsic_integration`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum IntrinsicIntegration {
    /// Added to each step's advantage and value target after GAE on the extrinsic reward.
    Advantage,
    /// Added to the reward before GAE.
    Reward,
}

impl IntrinsicIntegration {
    pub fn as_str(self) -> &'static str {
        match self {
            IntrinsicIntegration::Advantage => "advantage",
            IntrinsicIntegration::Reward => "reward",
        }
    }
}

/// Hyper-parameters of PPO, the intrinsic reward and the trainer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Environment steps per environment between two PPO updates (SB3 `n_steps`).
    pub n_steps: usize,
    /// Minibatch size of the PPO update (SB3 `batch_size`).
    pub batch_size: usize,
    /// Passes over the rollout per PPO update (SB3 `n_epochs`).
    pub n_epochs: usize,
    /// Adam learning rate, constant.
    pub learning_rate: f64,
    /// Adam epsilon (SB3 sets 1e-5, PyTorch's default is 1e-8).
    pub adam_eps: f64,
    /// Discount factor.
    pub gamma: f64,
    /// GAE λ, the bias/variance trade-off of the advantage estimate.
    pub gae_lambda: f64,
    /// PPO clip range ε of the probability ratio (paper eq. (5)).
    pub clip_range: f64,
    /// Weight of the value loss in the total loss.
    pub vf_coef: f64,
    /// Weight of the entropy bonus in the total loss.
    pub ent_coef: f64,
    /// Gradients are rescaled to at most this joint L2 norm before each Adam step.
    pub max_grad_norm: f64,
    /// Normalise advantages to zero mean and unit std within each minibatch.
    pub normalize_advantage: bool,
    /// Hidden layer widths of the policy MLP (tanh).
    pub policy_hidden: Vec<usize>,
    /// Hidden layer widths of the value MLP (tanh), separate from the policy's.
    pub value_hidden: Vec<usize>,
    /// Initial log standard deviation of the state-independent Gaussian policy.
    pub log_std_init: f64,
    /// Where the intrinsic bonus enters PPO. `advantage` (default, the paper's stack: SB3 with
    /// RLeXplore's callback): GAE runs on the extrinsic reward only, then each step's bonus is added
    /// once, undiscounted, to its advantage and its value target. `reward`: the bonus is added to the
    /// reward before GAE (RLeXplore's CleanRL example), which weighs it several times more.
    pub intrinsic_integration: IntrinsicIntegration,
    /// β, κ, λ, the observation warm-up and each module's settings, at the top level of a
    /// parameter file as if they were fields of this struct.
    #[serde(flatten)]
    pub intrinsic: IntrinsicParams,
    /// Environments stepped in lock-step; each contributes `n_steps` transitions per update.
    pub n_envs: usize,
    /// Threads that step the environments in parallel (0: one per core, at most `n_envs`), kept
    /// for the whole run. Default 1: on a 2-core machine waking the workers every step costs about
    /// what it saves (Pusher-v0, 2 envs, `bench train`: 4,700–5,800 env steps/s with 2 threads,
    /// 5,300–5,500 with 1), and a grid gains more from one single-threaded run per core
    /// (`experiment run --jobs`).
    pub env_threads: usize,
    /// Threads libtorch may use inside one operation. 1 keeps results bit-identical across runs.
    pub torch_threads: usize,
    /// Write a checkpoint every this many updates (and at the end).
    pub checkpoint_every: usize,
    /// Redraw the learning-curve PNG every this many updates (and at the end).
    pub plot_every: usize,
    /// Episode returns averaged for the progress bar's "recent return".
    pub recent_episodes: usize,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            n_steps: 2048,
            batch_size: 64,
            n_epochs: 10,
            learning_rate: 3e-4,
            adam_eps: 1e-5,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip_range: 0.2,
            vf_coef: 0.5,
            ent_coef: 0.0,
            max_grad_norm: 0.5,
            normalize_advantage: true,
            policy_hidden: vec![64, 64],
            value_hidden: vec![64, 64],
            log_std_init: 0.0,
            intrinsic_integration: IntrinsicIntegration::Advantage,
            intrinsic: IntrinsicParams::default(),
            n_envs: 1,
            env_threads: 1,
            torch_threads: 1,
            checkpoint_every: 1,
            plot_every: 10,
            recent_episodes: 20,
        }
    }
}

impl Params {
    /// How every command and node loads its parameters: the defaults, then the TOML file if one is
    /// named, then the `key=value` overrides; validated.
    pub fn load(file: Option<&Path>, overrides: &[String]) -> Result<Self> {
        match file {
            Some(path) => Params::from_file(path)?,
            None => Params::default(),
        }
        .with_overrides(overrides)
    }

    /// Reads a TOML parameter file; fields it leaves out keep their defaults.
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading parameter file {}", path.display()))?;
        let params: Params = toml::from_str(&text).map_err(|e| {
            let line_of = |offset: usize| text[..offset.min(text.len())].matches('\n').count() + 1;
            // A value of the flattened intrinsic settings reaches serde without its place in the
            // file, so its error spans the document from its start; find the entry that fails.
            let line = match e.span() {
                Some(span) if span.start == 0 => failing_entry_line(&text).or(Some(1)),
                span => span.map(|span| line_of(span.start)),
            };
            let place = line.map_or(String::new(), |l| format!(" line {l}:"));
            anyhow!(
                "parameter file {}:{place} {}",
                path.display(),
                e.message().split_whitespace().collect::<Vec<_>>().join(" ")
            )
        })?;
        params.validate()?;
        Ok(params)
    }

    /// Applies `key=value` overrides (dotted keys reach nested tables, e.g. `rnd.learning_rate=1e-4`);
    /// the value is parsed as TOML, so `policy_hidden=[128,128]` works.
    pub fn with_overrides(self, assignments: &[String]) -> Result<Self> {
        if assignments.is_empty() {
            return Ok(self);
        }
        let mut table = toml::Value::try_from(&self)?;
        for assignment in assignments {
            ensure!(
                !assignment.contains(['\n', '\r']),
                "override {assignment:?} holds a line break; give one KEY=VALUE per --set"
            );
            let (key, value) = assignment
                .split_once('=')
                .ok_or_else(|| anyhow!("override {assignment:?} is not key=value"))?;
            // Parsed as TOML so numbers, booleans and arrays keep their type; anything else is a string.
            let value = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
                Ok(mut t) => t
                    .remove("v")
                    .unwrap_or_else(|| toml::Value::String(value.trim().to_string())),
                Err(_) => toml::Value::String(value.trim().to_string()),
            };
            let parts: Vec<&str> = key.trim().split('.').collect();
            let (last, nesting) = parts
                .split_last()
                .ok_or_else(|| anyhow!("empty override key"))?;
            let mut slot = &mut table;
            for part in nesting {
                slot = slot
                    .as_table_mut()
                    .and_then(|m| m.get_mut(*part))
                    .ok_or_else(|| anyhow!("unknown parameter {key:?}"))?;
            }
            let map = slot
                .as_table_mut()
                .ok_or_else(|| anyhow!("override key {key:?} does not name a table field"))?;
            if !map.contains_key(*last) {
                bail!("unknown parameter {key:?}");
            }
            map.insert(last.to_string(), value);
        }
        let params: Params = table
            .try_into()
            .map_err(|e| anyhow!("parameter override: {e}"))?;
        params.validate()?;
        Ok(params)
    }

    /// Checks every field against a range that keeps the numbers representable (f32 tensors,
    /// buffer sizes that fit in memory), so a bad value fails here with its name, never later.
    pub fn validate(&self) -> Result<()> {
        let counts = [
            ("n_steps", self.n_steps, 1 << 20),
            ("batch_size", self.batch_size, 1 << 24),
            ("n_epochs", self.n_epochs, 1000),
            ("n_envs", self.n_envs, 1024),
            ("torch_threads", self.torch_threads, 256),
            ("checkpoint_every", self.checkpoint_every, 1 << 30),
            ("plot_every", self.plot_every, 1 << 30),
            ("recent_episodes", self.recent_episodes, 1 << 20),
        ];
        for (name, v, max) in counts {
            ensure!(
                (1..=max).contains(&v),
                "{name} must lie in 1..={max}, got {v}"
            );
        }
        ensure!(
            self.env_threads <= 1024,
            "env_threads must lie in 0..=1024, got {}",
            self.env_threads
        );
        let rollout = self.n_steps * self.n_envs;
        ensure!(
            rollout <= 1 << 24,
            "n_steps × n_envs = {rollout} transitions per rollout is more than 16777216"
        );
        // (name, value, exclusive lower bound 0, inclusive upper bound)
        let positive = [
            ("learning_rate", self.learning_rate, 1.0),
            ("adam_eps", self.adam_eps, 1.0),
            ("clip_range", self.clip_range, 10.0),
            ("max_grad_norm", self.max_grad_norm, 1e6),
        ];
        for (name, v, max) in positive {
            ensure!(
                v.is_finite() && v > 0.0 && v <= max,
                "{name} must lie in (0, {max}], got {v}"
            );
        }
        for (name, v) in [("gamma", self.gamma), ("gae_lambda", self.gae_lambda)] {
            ensure!(
                (0.0..=1.0).contains(&v),
                "{name} must lie in [0, 1], got {v}"
            );
        }
        let non_negative = [
            ("vf_coef", self.vf_coef, 1e6),
            ("ent_coef", self.ent_coef, 1e6),
        ];
        for (name, v, max) in non_negative {
            ensure!(
                v.is_finite() && (0.0..=max).contains(&v),
                "{name} must lie in [0, {max}], got {v}"
            );
        }
        ensure!(
            (-20.0..=5.0).contains(&self.log_std_init),
            "log_std_init must lie in [-20, 5], got {}",
            self.log_std_init
        );
        for (name, widths) in [
            ("policy_hidden", &self.policy_hidden),
            ("value_hidden", &self.value_hidden),
        ] {
            ensure!(
                !widths.is_empty()
                    && widths.len() <= 16
                    && widths.iter().all(|w| (1..=4096).contains(w)),
                "{name} must hold 1 to 16 layer widths in 1..=4096, got {widths:?}"
            );
        }
        self.intrinsic.validate()
    }
}

/// The line of the first top-level entry of a parameter file that does not deserialize on its
/// own (a `key = value` line, or a `[table]` header), for errors that carry no place.
fn failing_entry_line(text: &str) -> Option<usize> {
    let table: toml::Table = toml::from_str(text).ok()?;
    let (key, _) = table.into_iter().find(|(key, value)| {
        let alone = toml::Table::from_iter([(key.clone(), value.clone())]);
        toml::Value::Table(alone).try_into::<Params>().is_err()
    })?;
    text.lines()
        .position(|line| {
            let line = line.trim_start();
            let header = line
                .strip_prefix('[')
                .map(|rest| rest.trim_start_matches('['));
            match header {
                Some(rest) => rest.trim_start().starts_with(key.as_str()),
                None => line
                    .strip_prefix(key.as_str())
                    .is_some_and(|rest| rest.trim_start().starts_with('=')),
            }
        })
        .map(|i| i + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_and_overrides_layer_on_defaults() {
        let dir = std::env::temp_dir().join(format!("softmanip-params-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("p.toml");
        std::fs::write(&file, "n_steps = 128\nbeta = 0.5\n[rnd]\nlatent_dim = 32\n").unwrap();
        let p = Params::from_file(&file).unwrap();
        assert_eq!(
            (
                p.n_steps,
                p.intrinsic.beta,
                p.intrinsic.rnd.latent_dim,
                p.batch_size
            ),
            (128, 0.5, 32, 64)
        );
        let p = p
            .with_overrides(&[
                "rnd.learning_rate=1e-4".into(),
                "policy_hidden=[8, 8]".into(),
                "gamma = 0.9".into(),
            ])
            .unwrap();
        assert_eq!(
            (
                p.intrinsic.rnd.learning_rate,
                p.policy_hidden.clone(),
                p.gamma
            ),
            (1e-4, vec![8, 8], 0.9)
        );
        assert!(p.clone().with_overrides(&["no_such=1".into()]).is_err());
        assert!(p.clone().with_overrides(&["gamma=2".into()]).is_err());
        assert!(p.with_overrides(&["n_steps=fast".into()]).is_err());
        std::fs::write(&file, "n_step = 128\n").unwrap();
        assert!(Params::from_file(&file)
            .unwrap_err()
            .to_string()
            .contains("n_step"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn values_that_would_overflow_later_are_refused_up_front() {
        let base = Params::default();
        for bad in [
            "clip_range=1e39",
            "n_steps=9223372036854775807",
            "torch_threads=100000",
            "learning_rate=inf",
            "beta=-1",
            "kappa=1",
            "lambda_object=2",
            "log_std_init=1e300",
            "policy_hidden=[]",
        ] {
            let err = base.clone().with_overrides(&[bad.into()]).unwrap_err();
            let key = bad.split('=').next().unwrap();
            assert!(err.to_string().contains(key), "{bad}: {err}");
        }
        // Each factor fits, the product does not.
        let err = base
            .clone()
            .with_overrides(&["n_steps=1048576".into(), "n_envs=1024".into()])
            .unwrap_err();
        assert!(err.to_string().contains("n_steps × n_envs"), "{err}");
        let err = base
            .with_overrides(&["beta=0.5\ngamma=0.1".to_string()])
            .unwrap_err();
        assert!(err.to_string().contains("line break"), "{err}");
    }

    #[test]
    fn toml_errors_are_one_line_with_the_line_number() {
        let dir = std::env::temp_dir().join(format!("softmanip-toml-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("p.toml");
        std::fs::write(&file, "n_steps = 128\nbeta = oops\n").unwrap();
        let err = Params::from_file(&file).unwrap_err().to_string();
        assert!(!err.contains('\n'), "{err}");
        assert!(err.contains("line 2"), "{err}");
        // Wrong types, at the top level, in the flattened intrinsic settings and in a table.
        for (text, line) in [
            ("n_steps = 128\ngamma = \"x\"\n", 2),
            ("n_steps = 128\n\nbeta = \"x\"\n", 3),
            ("beta = 0.5\n[rnd]\nlatent_dim = \"x\"\n", 2),
        ] {
            std::fs::write(&file, text).unwrap();
            let err = Params::from_file(&file).unwrap_err().to_string();
            assert!(err.contains(&format!("line {line}:")), "{text:?}: {err}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Defaults, then the file, then the overrides; validated.
    #[test]
    fn load_applies_file_then_overrides() {
        let file = std::env::temp_dir().join(format!("softmanip-load-{}.toml", std::process::id()));
        std::fs::write(&file, "n_steps = 512\nbeta = 0.5\n").unwrap();
        let p = Params::load(Some(&file), &["beta=0.25".into()]).unwrap();
        assert_eq!((p.n_steps, p.intrinsic.beta), (512, 0.25));
        assert_eq!(p.gamma, Params::default().gamma);
        assert_eq!(Params::load(None, &[]).unwrap(), Params::default());
        assert!(Params::load(None, &["n_steps=0".into()]).is_err());
        std::fs::remove_file(&file).unwrap();
    }
}
