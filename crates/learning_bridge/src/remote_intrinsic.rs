//! The agent's view of the intrinsic-reward node: an `IntrinsicReward` module whose bonuses are
//! the `reward/intrinsic` messages that node publishes, so the agent trains on exactly what the
//! node computed (and a user can swap in another bonus source on that topic).
//!
//! `watch` notes which step of which environment each transition of the rollout is, `compute`
//! waits for those steps' messages, and `update` does nothing: the node trains its own
//! predictors on the same states. `wants_warmup` answers as the run's own module would, so the
//! trainer drives the environments through the observation warm-up that the node, seeing the
//! same transitions, feeds to its module.
//!
//! λ has one source of truth, the node's module: the λ each message names is what this reports
//! as its weights (the trainer writes them to metrics.jsonl every update), and each change is
//! recorded with the global step from which it applied, in `lambda.json` in the run folder; the
//! first values also go into config.json's `params`, so the run's config says what was used.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, ensure, Result};
use softmanip_intrinsic::net::TensorMap;
use softmanip_intrinsic::{Bonus, IntrinsicReward, Rollout, Transition};
use softmanip_msgs::IntrinsicReward as IntrinsicRewardMsg;
use softmanip_run::{Method, RunConfig};
use tch::Tensor;

use softmanip_bridge::dds_env::DdsEnv;

/// One environment's bonus topic and the bonuses that arrived on it, by step.
struct Source {
    topic: String,
    env: DdsEnv,
    bonuses: BTreeMap<u64, IntrinsicRewardMsg>,
}

pub struct RemoteIntrinsic {
    name: String,
    method: Method,
    sources: Vec<Source>,
    rx: mpsc::Receiver<(usize, IntrinsicRewardMsg)>,
    /// (environment, step) of every transition watched since the last `compute`, in rollout
    /// order (time-major, environments interleaved).
    pending: Vec<(usize, u64)>,
    timeout: Duration,
    stop: Arc<AtomicBool>,
    wants_warmup: bool,
    /// Vectorised steps watched over the run (the trainer's global step / n_envs).
    watched: u64,
    /// Every λ the node used, from the global step it applied from.
    schedule: Vec<LambdaChange>,
    run_dir: PathBuf,
}

/// λ as the node applied it from `global_step` on.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LambdaChange {
    pub global_step: u64,
    pub lambda_robot: f64,
    pub lambda_object: f64,
}

/// The run folder's record of the λ actually used.
pub const LAMBDA_FILE: &str = "lambda.json";

/// What `export` writes, so a resume checks it continues a run that used remote bonuses and
/// keeps the λ record.
#[derive(serde::Serialize, serde::Deserialize)]
struct State {
    source: String,
    #[serde(default)]
    watched: u64,
    #[serde(default)]
    schedule: Vec<LambdaChange>,
}

const SOURCE: &str = "topic";

/// How long one wait for a message may block before checking the stop flag and deadline.
const POLL: Duration = Duration::from_millis(50);

impl RemoteIntrinsic {
    /// `envs[i]` and `topics[i]` belong to environment i; `rx` carries the validated messages of
    /// every topic tagged with their environment index.
    /// `wants_warmup` is what the run's own module answers; `run_dir` receives the λ record.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        method: Method,
        envs: Vec<DdsEnv>,
        topics: Vec<String>,
        rx: mpsc::Receiver<(usize, IntrinsicRewardMsg)>,
        timeout: Duration,
        stop: Arc<AtomicBool>,
        wants_warmup: bool,
        run_dir: &Path,
    ) -> Result<Self> {
        ensure!(
            method != Method::Ppo,
            "method ppo has no intrinsic reward to receive"
        );
        ensure!(
            envs.len() == topics.len() && !envs.is_empty(),
            "one reward/intrinsic topic per environment is needed"
        );
        Ok(RemoteIntrinsic {
            name: format!("{} (from reward/intrinsic)", method.as_str()),
            method,
            sources: envs
                .into_iter()
                .zip(topics)
                .map(|(env, topic)| Source {
                    topic,
                    env,
                    bonuses: BTreeMap::new(),
                })
                .collect(),
            rx,
            pending: Vec::new(),
            timeout,
            stop,
            wants_warmup,
            watched: 0,
            schedule: Vec::new(),
            run_dir: run_dir.to_owned(),
        })
    }

    /// Notes the λ of a rollout's bonuses; a change is recorded in the run folder.
    fn note_lambda(
        &mut self,
        global_step: u64,
        (lambda_robot, lambda_object): (f64, f64),
    ) -> Result<()> {
        if self
            .schedule
            .last()
            .is_some_and(|c| (c.lambda_robot, c.lambda_object) == (lambda_robot, lambda_object))
        {
            return Ok(());
        }
        self.schedule.push(LambdaChange {
            global_step,
            lambda_robot,
            lambda_object,
        });
        write_lambda_record(&self.run_dir, &self.schedule)
    }

    fn take(&mut self, (env, m): (usize, IntrinsicRewardMsg)) {
        if let Some(source) = self.sources.get_mut(env) {
            source.bonuses.insert(m.step, m);
        }
    }

    fn first_missing(&self) -> Option<(usize, u64)> {
        self.pending
            .iter()
            .copied()
            .find(|(e, s)| !self.sources[*e].bonuses.contains_key(s))
    }
}

/// Writes `lambda.json` and puts the first λ into config.json's `params`.
fn write_lambda_record(run_dir: &Path, schedule: &[LambdaChange]) -> Result<()> {
    std::fs::write(
        run_dir.join(LAMBDA_FILE),
        serde_json::to_string_pretty(&serde_json::json!({ "changes": schedule }))?,
    )?;
    let Some(first) = schedule.first() else {
        return Ok(());
    };
    let mut config = RunConfig::load(run_dir)?;
    config.params.intrinsic.lambda_robot = first.lambda_robot;
    config.params.intrinsic.lambda_object = first.lambda_object;
    config.save(run_dir)?;
    Ok(())
}

fn mean(values: impl Iterator<Item = f64>, n: usize) -> f64 {
    if n == 0 {
        0.0
    } else {
        values.sum::<f64>() / n as f64
    }
}

impl IntrinsicReward for RemoteIntrinsic {
    fn name(&self) -> &str {
        &self.name
    }

    fn wants_warmup(&self) -> bool {
        self.wants_warmup
    }

    /// The node warms its own module up from the same transitions.
    fn warmup(&mut self, _rollout: &Rollout<'_>) -> Result<()> {
        Ok(())
    }

    fn weights(&self) -> Vec<(String, f64)> {
        match (self.method, self.schedule.last()) {
            (Method::DecomposedRnd, Some(c)) => vec![
                ("robot".to_owned(), c.lambda_robot),
                ("object".to_owned(), c.lambda_object),
            ],
            _ => Vec::new(),
        }
    }

    fn watch(&mut self, step: &Transition<'_>) -> Result<()> {
        ensure!(
            step.dones.len() == self.sources.len(),
            "a step of {} environments, but bonuses come for {}",
            step.dones.len(),
            self.sources.len()
        );
        for (e, source) in self.sources.iter().enumerate() {
            let taken = source.env.steps_taken();
            let Some(index) = taken.checked_sub(1) else {
                bail!("environment {e} has not stepped, so its transition has no step index");
            };
            self.pending.push((e, index));
        }
        self.watched += 1;
        Ok(())
    }

    /// Waits for the bonus of every watched transition. The node sends a rollout's bonuses
    /// only once it holds all of the rollout's states, so this is where the agent waits for it.
    fn compute(&mut self, rollout: &Rollout<'_>) -> Result<Bonus> {
        ensure!(
            rollout.len == self.pending.len(),
            "the rollout has {} transitions but {} were watched",
            rollout.len,
            self.pending.len()
        );
        let deadline = Instant::now() + self.timeout;
        loop {
            while let Ok(item) = self.rx.try_recv() {
                self.take(item);
            }
            let Some((e, step)) = self.first_missing() else {
                break;
            };
            if self.stop.load(Ordering::Relaxed) {
                bail!("stopped while waiting for the intrinsic reward of step {step}");
            }
            if Instant::now() > deadline {
                bail!(
                    "no intrinsic reward for step {step} on {} within {:.0} s: is an \
                     intrinsic_reward node running with the same envs, seed and n_steps? \
                     (or set intrinsic_source:=local)",
                    self.sources[e].topic,
                    self.timeout.as_secs_f64()
                );
            }
            match self.rx.recv_timeout(POLL) {
                Ok(item) => self.take(item),
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    return Err(anyhow!(
                        "the reward/intrinsic subscriptions closed while step {step} on {} was due",
                        self.sources[e].topic
                    ))
                }
            }
        }
        let messages: Vec<&IntrinsicRewardMsg> = self
            .pending
            .iter()
            .map(|(e, s)| &self.sources[*e].bonuses[s])
            .collect();
        let n = messages.len();
        // The node computed each value in f32 and sent it widened, so these are the exact bonuses
        // and means of the in-process module.
        let total: Vec<f32> = messages.iter().map(|m| m.total as f32).collect();
        let total_mean = mean(total.iter().map(|&x| x as f64), n);
        let components = match self.method {
            Method::DecomposedRnd => vec![
                ("robot".to_owned(), mean(messages.iter().map(|m| m.ir), n)),
                ("object".to_owned(), mean(messages.iter().map(|m| m.io), n)),
                ("total".to_owned(), total_mean),
            ],
            // The message has no field for the whole-state bonus, only its weighted total.
            _ => vec![("total".to_owned(), total_mean)],
        };
        ensure!(
            total.iter().all(|x| x.is_finite()),
            "a received intrinsic reward is not finite"
        );
        let first = (messages[0].lambda_robot, messages[0].lambda_object);
        ensure!(
            messages
                .iter()
                .all(|m| (m.lambda_robot, m.lambda_object) == first),
            "the bonuses of one rollout name different λ"
        );
        let pending = std::mem::take(&mut self.pending);
        for (e, source) in self.sources.iter_mut().enumerate() {
            if let Some(last) = pending
                .iter()
                .filter(|(i, _)| *i == e)
                .map(|(_, s)| *s)
                .max()
            {
                source.bonuses.retain(|s, _| *s > last);
            }
        }
        if self.method == Method::DecomposedRnd {
            let n_envs = self.sources.len() as u64;
            let rollout_start = (self.watched - n as u64 / n_envs) * n_envs;
            self.note_lambda(rollout_start, first)?;
        }
        Ok(Bonus {
            total,
            components,
            parts: Vec::new(),
        })
    }

    fn update(&mut self, _rollout: &Rollout<'_>) -> Result<Vec<(String, f64)>> {
        Ok(Vec::new())
    }

    fn export(&self, _out: &mut Vec<(String, Tensor)>) -> Result<serde_json::Value> {
        Ok(serde_json::to_value(State {
            source: SOURCE.to_owned(),
            watched: self.watched,
            schedule: self.schedule.clone(),
        })?)
    }

    fn import(&mut self, _tensors: &TensorMap, state: serde_json::Value) -> Result<()> {
        match serde_json::from_value::<State>(state) {
            Ok(s) if s.source == SOURCE => {
                self.watched = s.watched;
                self.schedule = s.schedule;
                Ok(())
            }
            _ => bail!(
                "the checkpoint holds an in-process intrinsic module; resume with \
                 intrinsic_source:=local"
            ),
        }
    }

    fn is_finite(&self) -> bool {
        true
    }
}
