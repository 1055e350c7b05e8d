//! The in-process trainer: N environments, PPO and an optional intrinsic-reward module composed in
//! one loop with no messages (paper Algorithm 1).
//!
//! Each update collects `n_steps` vectorised steps, computes the intrinsic bonus on the rollout's
//! next states, adds it to the extrinsic reward (training only), runs PPO, trains the RND predictors,
//! logs one metrics line and writes a checkpoint. Every random number comes from seeded generators
//! whose state is checkpointed, and environments are reset with derived seeds and their current
//! episode replayed on resume, so a resumed run continues exactly as if it had not stopped.
//!
//! Its rooms: this file builds, starts and resumes a run and holds the outer loop (`run`);
//! `update.rs` is one update read top to bottom (Algorithm 1's body); `rollout.rs` collects
//! experience (environment slots, warm-up, policy samples, gSDE noise); `metrics.rs` builds the
//! metrics line; `checkpointing.rs` saves and restores the trainer's state.

use std::collections::VecDeque;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, bail, ensure, Context, Result};

use serde_json::{Map, Value};
use softmanip_intrinsic::{IntrinsicReward, Rollout, Transition};
use softmanip_seeds::{derive_seed, reset_seed, Rng};
use softmanip_sim::{to_env_action, Environment, SimError, StepOutcome};

use crate::buffer::{advantages_and_returns, explained_variance, RolloutBuffer};
use crate::checkpoint::{checkpoint_dir, ResumeEpisodes};
use crate::mlp::FlatAdam;
use crate::policy::{ActorCritic, LOG_2PI};
use crate::ppo::ppo_update;
use softmanip_run::{
    build_intrinsic, RunConfig, CHECKPOINT_DIR, CONFIG_FILE, CURVE_FILE, METRICS_FILE,
};

mod checkpointing;
mod metrics;
mod rollout;
mod update;

use metrics::UpdateRecord;
use rollout::{check_obs, EnvSlot, FinishedEpisode};

/// Seconds spent in each part of an update, for the benchmark.
#[derive(Debug, Default, Clone, Copy)]
struct Timing {
    sim: f64,
    policy: f64,
    ppo: f64,
    intrinsic: f64,
}

pub struct Trainer<E> {
    pub(crate) config: RunConfig,
    pub(crate) out: PathBuf,
    pub(crate) slots: Vec<EnvSlot<E>>,
    pub(crate) model: ActorCritic,
    pub(crate) adam: FlatAdam,
    pub(crate) intrinsic: Option<Box<dyn IntrinsicReward>>,
    pub(crate) rng: Rng,
    pub(crate) buffer: RolloutBuffer,
    pub(crate) obs_dim: usize,
    pub(crate) action_dim: usize,
    pub(crate) bounds: (f64, f64),
    pub(crate) global_step: u64,
    pub(crate) updates: u64,
    pub(crate) episodes: u64,
    pub(crate) recent_returns: VecDeque<f64>,
    /// (global_step, mean episodic return) of every update that finished an episode, for the plot.
    pub(crate) curve: Vec<(u64, f64)>,
    /// Long-lived workers that step the environments when `env_threads` > 1.
    pub(crate) env_pool: Option<rayon::ThreadPool>,
    /// TensorBoard's copy of metrics.jsonl, opened by the first `run` of this process.
    events: Option<crate::tensorboard::EventWriter>,
}

/// What `run` did.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSummary {
    pub global_step: u64,
    pub updates: u64,
    pub episodes: u64,
    /// Mean of the last `recent_episodes` training episode returns (extrinsic).
    pub recent_return: Option<f64>,
}

impl<E: Environment + Clone + Send> Trainer<E> {
    /// `intrinsic` replaces the module the method would build in process (see
    /// [`Trainer::new_with_intrinsic`]).
    fn build(
        config: RunConfig,
        out: &Path,
        envs: Vec<E>,
        intrinsic: Option<Box<dyn IntrinsicReward>>,
    ) -> Result<Self> {
        let p = &config.params;
        p.validate()?;
        ensure!(
            envs.len() == p.n_envs,
            "{} environments given for n_envs = {}",
            envs.len(),
            p.n_envs
        );
        let first = &envs[0];
        let layout = first.obs_layout().clone();
        let (obs_dim, action_dim, bounds) = (layout.dim, first.action_dim(), first.action_bounds());
        ensure!(
            bounds.0.is_finite() && bounds.1.is_finite() && bounds.0 < bounds.1,
            "environment action bounds {bounds:?} are not a range"
        );
        for e in &envs {
            ensure!(
                e.obs_layout() == &layout
                    && e.action_dim() == action_dim
                    && e.action_bounds() == bounds,
                "all environments of a run must have the same spaces"
            );
        }
        tch::set_num_threads(p.torch_threads as i32);
        let mut init_rng = Rng::new(derive_seed(config.seed, 0));
        let model = ActorCritic::new(
            obs_dim,
            action_dim,
            p,
            config.method.uses_sde(),
            &mut init_rng,
        )?;
        let adam = FlatAdam::new(model.parameter_count(), p.learning_rate, p.adam_eps);
        let intrinsic = match intrinsic {
            None => build_intrinsic(&config, &layout, action_dim)?,
            Some(_) if !config.method.has_intrinsic() => bail!(
                "method {} has no intrinsic reward, so none can be given to it",
                config.method.as_str()
            ),
            Some(module) => Some(module),
        };
        let env_threads = if p.env_threads == 0 {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        } else {
            p.env_threads
        }
        .min(p.n_envs);
        let env_pool = if env_threads > 1 {
            Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(env_threads)
                    .thread_name(|i| format!("env-worker-{i}"))
                    .build()
                    .context("starting the environment worker threads")?,
            )
        } else {
            None
        };
        let slots = envs
            .into_iter()
            .map(|env| EnvSlot {
                env,
                obs: Vec::new(),
                episode_start: true,
                episode_index: 0,
                episode_return: 0.0,
                episode_length: 0,
                episode_actions: Vec::new(),
            })
            .collect();
        Ok(Trainer {
            buffer: RolloutBuffer::new(p.n_steps, p.n_envs, obs_dim, action_dim),
            rng: Rng::new(derive_seed(config.seed, 2)),
            recent_returns: VecDeque::with_capacity(p.recent_episodes),
            out: out.to_path_buf(),
            config,
            slots,
            model,
            adam,
            intrinsic,
            obs_dim,
            action_dim,
            bounds,
            global_step: 0,
            updates: 0,
            episodes: 0,
            curve: Vec::new(),
            env_pool,
            events: None,
        })
    }

    /// A fresh run in `out` (created; must not already hold a run).
    pub fn new(config: RunConfig, out: &Path, envs: Vec<E>) -> Result<Self> {
        Self::create(config, out, envs, None)
    }

    /// A fresh run whose intrinsic reward comes from `module` instead of the one the method
    /// builds in process, e.g. bonuses computed by another process (the ROS 2 agent node).
    pub fn new_with_intrinsic(
        config: RunConfig,
        out: &Path,
        envs: Vec<E>,
        module: Box<dyn IntrinsicReward>,
    ) -> Result<Self> {
        Self::create(config, out, envs, Some(module))
    }

    fn create(
        config: RunConfig,
        out: &Path,
        envs: Vec<E>,
        intrinsic: Option<Box<dyn IntrinsicReward>>,
    ) -> Result<Self> {
        // A folder whose run died before its first checkpoint holds nothing to continue, so a
        // fresh start may reuse it; one with a checkpoint is only continued with --resume.
        if out.join(CONFIG_FILE).exists() && checkpoint_dir(out).is_ok() {
            bail!(
                "{} already holds a run; pass --resume to continue it or choose another --out",
                out.display()
            );
        }
        let mut trainer = Self::build(config, out, envs, intrinsic)?;
        fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        trainer.config.save(out)?;
        fs::write(out.join(METRICS_FILE), "")?;
        crate::tensorboard::remove_event_files(out)?;
        let seed = trainer.config.seed;
        for (i, slot) in trainer.slots.iter_mut().enumerate() {
            slot.obs = slot.env.reset(Some(reset_seed(seed, i, 0)));
            check_obs(
                &slot.obs,
                trainer.obs_dim,
                &format!("environment {i} after reset"),
            )?;
        }
        trainer.warm_up()?;
        Ok(trainer)
    }

    /// Continues the run in `out` from its checkpoint. `config` is the run's own (see
    /// [`RunConfig::load`]) with `total_steps` possibly raised.
    pub fn resume(config: RunConfig, out: &Path, envs: Vec<E>) -> Result<Self> {
        Self::reopen(config, out, envs, None, ResumeEpisodes::Replay)
    }

    /// [`Trainer::resume`] choosing how interrupted episodes continue: [`ResumeEpisodes::Restart`]
    /// starts each environment's next episode, for environments that cannot be replayed.
    pub fn resume_with_episodes(
        config: RunConfig,
        out: &Path,
        envs: Vec<E>,
        episodes: ResumeEpisodes,
    ) -> Result<Self> {
        Self::reopen(config, out, envs, None, episodes)
    }

    /// [`Trainer::resume`] with the intrinsic module of [`Trainer::new_with_intrinsic`]; it
    /// imports what its own `export` wrote into the checkpoint.
    pub fn resume_with_intrinsic(
        config: RunConfig,
        out: &Path,
        envs: Vec<E>,
        module: Box<dyn IntrinsicReward>,
        episodes: ResumeEpisodes,
    ) -> Result<Self> {
        Self::reopen(config, out, envs, Some(module), episodes)
    }

    fn reopen(
        config: RunConfig,
        out: &Path,
        envs: Vec<E>,
        intrinsic: Option<Box<dyn IntrinsicReward>>,
        episodes: ResumeEpisodes,
    ) -> Result<Self> {
        let saved = RunConfig::load(out)?;
        ensure!(
            RunConfig {
                total_steps: config.total_steps,
                ..saved.clone()
            } == config,
            "the resumed run's settings differ from {}",
            out.join(CONFIG_FILE).display()
        );
        let mut trainer = Self::build(config, out, envs, intrinsic)?;
        trainer.load_checkpoint(episodes)?;
        if trainer.config.total_steps != saved.total_steps {
            trainer.config.save(out)?;
        }
        Ok(trainer)
    }

    pub fn global_step(&self) -> u64 {
        self.global_step
    }

    pub fn updates(&self) -> u64 {
        self.updates
    }

    pub fn model(&self) -> &ActorCritic {
        &self.model
    }

    /// The raw actions of the last rollout, time-major.
    pub fn rollout_actions(&self) -> &[f32] {
        &self.buffer.actions
    }

    fn total_updates(&self) -> u64 {
        let per_update = (self.config.params.n_steps * self.config.params.n_envs) as u64;
        self.config.total_steps.div_ceil(per_update)
    }

    /// Trains until `total_steps` (or, for tests and schedulers, until `max_updates` more updates).
    pub fn run(&mut self, max_updates: Option<u64>, show_progress: bool) -> Result<RunSummary> {
        let total_updates = self.total_updates();
        let per_update = (self.config.params.n_steps * self.config.params.n_envs) as u64;
        let bar = if show_progress {
            let bar = indicatif::ProgressBar::new(total_updates * per_update);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{elapsed_precise} [{wide_bar}] {human_pos}/{human_len} steps, {per_sec}, {msg}, ETA {eta}",
                )
                .map_err(|e| anyhow!("progress bar template: {e}"))?
                .progress_chars("=> "),
            );
            bar.set_position(self.global_step);
            bar.reset_eta();
            bar
        } else {
            indicatif::ProgressBar::hidden()
        };
        let session_start = Instant::now();
        let session_start_step = self.global_step;
        let mut done_now = 0u64;
        let mut metrics = fs::OpenOptions::new()
            .append(true)
            .open(self.out.join(METRICS_FILE))
            .with_context(|| format!("opening {}", self.out.join(METRICS_FILE).display()))?;
        while self.updates < total_updates && max_updates.is_none_or(|m| done_now < m) {
            let update_start = Instant::now();
            let line = self.train_one_update(&bar).map_err(|e| {
                e.context(format!(
                    "training stopped at update {} (global step {}); the last good checkpoint is {}",
                    self.updates + 1,
                    self.global_step,
                    self.out.join(CHECKPOINT_DIR).display()
                ))
            })?;
            let mut line = line;
            let sps = (self.global_step - session_start_step) as f64
                / session_start.elapsed().as_secs_f64();
            line.insert("charts/SPS".into(), Value::from(sps.round()));
            line.insert(
                "time/update_s".into(),
                Value::from(update_start.elapsed().as_secs_f64()),
            );
            let events = crate::tensorboard::session(
                &mut self.events,
                &self.out,
                session_start_step,
                &self.config,
            )?;
            crate::tensorboard::log_update(events, &line)?;
            writeln!(metrics, "{}", Value::Object(line))?;
            metrics.flush()?;
            done_now += 1;
            let last = self.updates == total_updates;
            if last
                || self
                    .updates
                    .is_multiple_of(self.config.params.checkpoint_every as u64)
            {
                self.save_checkpoint()?;
            }
            if last
                || self
                    .updates
                    .is_multiple_of(self.config.params.plot_every as u64)
            {
                crate::plot::learning_curve(
                    &self.out.join(CURVE_FILE),
                    &self.curve,
                    &self.title(),
                )?;
            }
            let recent = self.recent_return();
            bar.set_message(match recent {
                Some(r) => format!("recent return {r:.3}"),
                None => "no episode finished yet".to_string(),
            });
        }
        bar.finish();
        Ok(RunSummary {
            global_step: self.global_step,
            updates: self.updates,
            episodes: self.episodes,
            recent_return: self.recent_return(),
        })
    }

    fn title(&self) -> String {
        format!(
            "{} on {} ({}), seed {}",
            self.config.method.as_str(),
            self.config.task,
            self.config.body,
            self.config.seed
        )
    }

    fn recent_return(&self) -> Option<f64> {
        (!self.recent_returns.is_empty())
            .then(|| self.recent_returns.iter().sum::<f64>() / self.recent_returns.len() as f64)
    }
}
