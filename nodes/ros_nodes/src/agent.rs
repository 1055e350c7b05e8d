//! The PPO agent node: `softmanip_ppo::Trainer` driving remote simulators over DDS.
//!
//! Each simulator namespace becomes a [`DdsEnv`], an `Environment` whose `step` publishes the
//! command for the current step and waits for that step's outcome and the next state. The trainer
//! is the one `softmanip train` runs, so checkpoints, `config.json` and `metrics.jsonl` have the
//! same form, and with the simulator's reset seeds (`softmanip_ppo::trainer::reset_seed`) a
//! lockstep run reproduces an in-process run with the same seed step for step.
//!
//! With an intrinsic method the bonuses are, by default (`intrinsic_source: topic`), the ones the
//! intrinsic_reward node publishes on each namespace's `reward/intrinsic` (see
//! [`crate::remote_intrinsic`]); `intrinsic_source: local` computes them in process instead.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Result};
use futures::StreamExt;
use softmanip_msgs::{
    ActuatorCommand, Header, IntrinsicReward as IntrinsicRewardMsg, ObjectState, RobotState,
    RosMessage, StepOutcome as StepOutcomeMsg,
};
use softmanip_ppo::{Method, Params, RunConfig, Trainer};
use softmanip_ros::qos;
use softmanip_ros::ros2_client::{ParameterValue, Publisher};
use softmanip_sim::{Environment, ObsLayout, SimError, StepInfo, StepOutcome};

use crate::common::{self, ParamDecl, RosNode};
use crate::remote_intrinsic::RemoteIntrinsic;

pub fn params() -> Vec<ParamDecl> {
    use ParameterValue::*;
    vec![
        ParamDecl::fixed(
            "task",
            String("Pusher-v0".into()),
            "task the simulators run",
        ),
        ParamDecl::fixed(
            "body",
            String("pusher_bot".into()),
            "robot body the simulators run",
        ),
        ParamDecl::fixed("method", String("ppo".into()), "ppo, rnd or decomposed-rnd").checked(
            |v| match v {
                String(s) if s.parse::<Method>().is_ok() => Ok(()),
                other => Err(format!("must be ppo, rnd or decomposed-rnd, got {other:?}")),
            },
        ),
        ParamDecl::fixed("seed", Integer(0), "run seed").checked(common::non_negative_int),
        ParamDecl::fixed(
            "total_steps",
            Integer(1_000_000),
            "environment steps over all envs",
        )
        .checked(common::positive_int),
        ParamDecl::fixed(
            "params_file",
            String(std::string::String::new()),
            "TOML hyper-parameters",
        ),
        ParamDecl::fixed(
            "set",
            StringArray(vec![]),
            "KEY=VALUE hyper-parameter overrides",
        ),
        ParamDecl::fixed(
            "envs",
            StringArray(vec![std::string::String::new()]),
            "simulator namespaces, in environment order ('' = this node's namespace)",
        ),
        ParamDecl::fixed("out", String("runs/agent".into()), "run folder"),
        ParamDecl::fixed("resume", Boolean(false), "continue the run in `out`"),
        ParamDecl::fixed(
            "intrinsic_source",
            String("topic".into()),
            "topic: train on the intrinsic_reward node's reward/intrinsic; local: compute it in process",
        )
        .checked(|v| match v {
            String(s) if s == "topic" || s == "local" => Ok(()),
            other => Err(format!("must be topic or local, got {other:?}")),
        }),
        ParamDecl::fixed(
            "reply_timeout_s",
            Double(30.0),
            "give up on a silent simulator",
        )
        .checked(common::non_negative_double),
    ]
}

/// One state message pair as it arrives.
#[derive(Default)]
struct Partial {
    robot: Option<Vec<f64>>,
    object: Option<Vec<f64>>,
}

enum Incoming {
    Robot(RobotState),
    Object(ObjectState),
    Outcome(StepOutcomeMsg),
}

struct Inbox {
    rx: mpsc::Receiver<Incoming>,
    commands: Publisher<ActuatorCommand>,
    states: BTreeMap<(u64, u32), Partial>,
    outcomes: BTreeMap<u64, StepOutcomeMsg>,
    step: u64,
    episode: u32,
    episode_step: usize,
    last_command: Option<ActuatorCommand>,
}

struct Link {
    name: String,
    inbox: Mutex<Inbox>,
    timeout: Duration,
    stop: Arc<AtomicBool>,
}

/// A simulator node seen through DDS as an `Environment`.
#[derive(Clone)]
pub struct DdsEnv {
    link: Arc<Link>,
    layout: ObsLayout,
    robot_indices: Arc<Vec<usize>>,
    object_indices: Arc<Vec<usize>>,
    action_dim: usize,
    bounds: (f64, f64),
    max_episode_steps: usize,
}

/// How long one wait for a message may block before checking the stop flag and deadline.
const POLL: Duration = Duration::from_millis(50);

impl DdsEnv {
    fn io(&self, detail: String) -> SimError {
        SimError::Io(format!("{}: {detail}", self.link.name))
    }

    fn obs(&self, partial: &Partial) -> Option<Vec<f64>> {
        let (robot, object) = (partial.robot.as_ref()?, partial.object.as_ref()?);
        let mut obs = vec![0.0; self.layout.dim];
        for (&i, &x) in self.robot_indices.iter().zip(robot) {
            obs[i] = x;
        }
        for (&i, &x) in self.object_indices.iter().zip(object) {
            obs[i] = x;
        }
        Some(obs)
    }

    /// Receives until `ready` yields a value; resends the last command when the simulator
    /// republishes the state it is still waiting on (our command was lost).
    fn wait<T>(
        &self,
        inbox: &mut Inbox,
        mut ready: impl FnMut(&Inbox) -> Option<T>,
    ) -> Result<T, SimError> {
        let deadline = Instant::now() + self.link.timeout;
        loop {
            if let Some(value) = ready(inbox) {
                return Ok(value);
            }
            if self.link.stop.load(Ordering::Relaxed) {
                return Err(self.io("stopped".into()));
            }
            if Instant::now() > deadline {
                return Err(self.io(format!(
                    "no answer within {:.0} s at step {}",
                    self.link.timeout.as_secs_f64(),
                    inbox.step
                )));
            }
            match inbox.rx.recv_timeout(POLL) {
                Ok(Incoming::Robot(m)) => {
                    let resent = inbox
                        .last_command
                        .as_ref()
                        .is_some_and(|c| c.step == m.step);
                    inbox.states.entry((m.step, m.episode)).or_default().robot = Some(m.features);
                    if resent {
                        if let Some(command) = inbox.last_command.clone() {
                            inbox
                                .commands
                                .publish(command)
                                .map_err(|e| self.io(format!("resending a command: {e:?}")))?;
                        }
                    }
                }
                Ok(Incoming::Object(m)) => {
                    inbox.states.entry((m.step, m.episode)).or_default().object = Some(m.features);
                }
                Ok(Incoming::Outcome(m)) => {
                    inbox.outcomes.insert(m.step, m);
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    return Err(self.io("the node's subscriptions closed".into()))
                }
            }
        }
    }
}

impl DdsEnv {
    /// Steps this environment has taken: the step index of its next command.
    pub fn steps_taken(&self) -> u64 {
        self.link
            .inbox
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .step
    }
}

impl Environment for DdsEnv {
    fn obs_layout(&self) -> &ObsLayout {
        &self.layout
    }

    fn action_dim(&self) -> usize {
        self.action_dim
    }

    fn action_bounds(&self) -> (f64, f64) {
        self.bounds
    }

    fn max_episode_steps(&self) -> usize {
        self.max_episode_steps
    }

    /// The simulator resets itself, with the seed rule the trainer uses; this waits for the
    /// state of the new episode. The trait has no error path, so a silent simulator gives an
    /// empty observation, which the trainer reports as such.
    fn reset(&mut self, _seed: Option<u64>) -> Vec<f64> {
        let link = self.link.clone();
        let mut inbox = link.inbox.lock().unwrap_or_else(|e| e.into_inner());
        let key = if inbox.step == 0 && inbox.last_command.is_none() {
            (0, 0)
        } else {
            (inbox.step, inbox.episode + 1)
        };
        let obs = self.wait(&mut inbox, |inbox| {
            inbox.states.get(&key).and_then(|p| self.obs(p))
        });
        match obs {
            Ok(obs) => {
                inbox.episode = key.1;
                inbox.episode_step = 0;
                inbox.states.retain(|k, _| *k >= key);
                obs
            }
            Err(e) => {
                eprintln!("softmanip agent: reset: {e}");
                Vec::new()
            }
        }
    }

    fn step(&mut self, action: &[f64]) -> Result<StepOutcome, SimError> {
        let link = self.link.clone();
        let mut inbox = link.inbox.lock().unwrap_or_else(|e| e.into_inner());
        let step = inbox.step;
        let command = ActuatorCommand {
            header: Header::new(
                softmanip_msgs::Time::from_nanos(common::now_ns() as i64),
                "",
            ),
            step,
            targets: action.to_vec(),
        };
        inbox
            .commands
            .publish(command.clone())
            .map_err(|e| self.io(format!("publishing the command: {e:?}")))?;
        inbox.last_command = Some(command);
        let (outcome, obs) = self.wait(&mut inbox, |inbox| {
            let outcome = inbox.outcomes.get(&step)?;
            let obs = self.obs(inbox.states.get(&(step + 1, outcome.episode))?)?;
            Some((outcome.clone(), obs))
        })?;
        inbox.step = step + 1;
        inbox.episode_step += 1;
        inbox.outcomes.retain(|k, _| *k > step);
        inbox.states.retain(|k, _| k.0 > step);
        Ok(StepOutcome {
            obs,
            reward: outcome.reward,
            terminated: outcome.terminated,
            truncated: outcome.truncated,
            info: StepInfo {
                episode_step: inbox.episode_step,
                unstable: outcome.unstable,
                success: outcome.success,
            },
        })
    }
}

/// Bad input seen by a reader task, logged by the node's main task.
type Report = (String, String);

/// Samples missing from each writer's sequence numbers: RustDDS can drop samples of unpaced
/// bursts even on Reliable topics, and a gap is how a reader notices.
#[derive(Default)]
pub struct LossCounter {
    last: Mutex<std::collections::HashMap<(softmanip_ros::ros2_client::Gid, &'static str), i64>>,
    lost: std::sync::atomic::AtomicU64,
    received: std::sync::atomic::AtomicU64,
}

impl LossCounter {
    fn see(&self, gid: softmanip_ros::ros2_client::Gid, topic: &'static str, sequence: i64) {
        self.received.fetch_add(1, Ordering::Relaxed);
        let mut last = self.last.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(previous) = last.insert((gid, topic), sequence) {
            if sequence > previous + 1 {
                self.lost
                    .fetch_add((sequence - previous - 1) as u64, Ordering::Relaxed);
            }
        }
    }

    pub fn lost(&self) -> u64 {
        self.lost.load(Ordering::Relaxed)
    }

    pub fn received(&self) -> u64 {
        self.received.load(Ordering::Relaxed)
    }
}

/// Subscribes to one simulator namespace and returns its environment; reader tasks check each
/// message (shape, finiteness) and forward the good ones.
pub(crate) fn connect(
    node: &mut RosNode,
    ns: &str,
    template: &softmanip_sim::Env,
    timeout: Duration,
    stop: Arc<AtomicBool>,
    reports: tokio::sync::mpsc::UnboundedSender<Report>,
    losses: Arc<LossCounter>,
) -> Result<DdsEnv> {
    let layout = template.obs_layout().clone();
    let robot_indices = layout.robot_indices();
    let object_indices = layout.object_indices();
    let mut covered = vec![false; layout.dim];
    for &i in robot_indices.iter().chain(&object_indices) {
        covered[i] = true;
    }
    if covered.iter().any(|c| !c) {
        bail!("the observation has entries outside the robot and object parts, which the state messages do not carry");
    }
    let (tx, rx) = mpsc::channel();
    let robot = node
        .subscription::<RobotState>(&node.resolve_in(ns, "robot/state")?, &qos::rclcpp_default())?;
    let object = node.subscription::<ObjectState>(
        &node.resolve_in(ns, "object/state")?,
        &qos::rclcpp_default(),
    )?;
    let outcome = node.subscription::<StepOutcomeMsg>(
        &node.resolve_in(ns, "step/outcome")?,
        &qos::rclcpp_default(),
    )?;
    let commands = node.publisher::<ActuatorCommand>(
        &node.resolve_in(ns, "robot/command")?,
        &qos::rclcpp_default(),
    )?;
    let (nr, no) = (robot_indices.len(), object_indices.len());
    spawn_reader(
        robot,
        tx.clone(),
        reports.clone(),
        losses.clone(),
        move |m: RobotState| {
            m.validate().map_err(|e| e.to_string())?;
            check_len("robot features", m.features.len(), nr)?;
            Ok(Incoming::Robot(m))
        },
    );
    spawn_reader(
        object,
        tx.clone(),
        reports.clone(),
        losses.clone(),
        move |m: ObjectState| {
            m.validate().map_err(|e| e.to_string())?;
            check_len("object features", m.features.len(), no)?;
            Ok(Incoming::Object(m))
        },
    );
    spawn_reader(outcome, tx, reports, losses, |m: StepOutcomeMsg| {
        m.validate().map_err(|e| e.to_string())?;
        Ok(Incoming::Outcome(m))
    });
    let name = if ns.is_empty() {
        node.identity.namespace().to_owned()
    } else {
        ns.to_owned()
    };
    Ok(DdsEnv {
        link: Arc::new(Link {
            name: format!("simulator in {name}"),
            inbox: Mutex::new(Inbox {
                rx,
                commands,
                states: BTreeMap::new(),
                outcomes: BTreeMap::new(),
                step: 0,
                episode: 0,
                episode_step: 0,
                last_command: None,
            }),
            timeout,
            stop,
        }),
        layout,
        robot_indices: Arc::new(robot_indices),
        object_indices: Arc::new(object_indices),
        action_dim: template.action_dim(),
        bounds: template.action_bounds(),
        max_episode_steps: template.max_episode_steps(),
    })
}

pub(crate) fn check_len(what: &str, got: usize, expected: usize) -> Result<(), String> {
    if got == expected {
        Ok(())
    } else {
        Err(format!("{what} has {got} entries, expected {expected}"))
    }
}

fn spawn_reader<M, T>(
    subscription: softmanip_ros::ros2_client::Subscription<M>,
    tx: mpsc::Sender<T>,
    reports: tokio::sync::mpsc::UnboundedSender<Report>,
    losses: Arc<LossCounter>,
    check: impl Fn(M) -> Result<T, String> + Send + 'static,
) where
    M: RosMessage + 'static + Send + Sync,
    T: Send + 'static,
{
    let kind = M::NAME;
    tokio::spawn(async move {
        let stream = subscription.async_stream();
        futures::pin_mut!(stream);
        while let Some(item) = stream.next().await {
            let verdict = match item {
                Ok((message, info)) => {
                    losses.see(info.publisher_gid(), kind, info.sequence_number());
                    check(message)
                }
                Err(e) => Err(format!("undecodable sample: {e:?}")),
            };
            match verdict {
                Ok(value) => {
                    if tx.send(value).is_err() {
                        break;
                    }
                }
                Err(why) => {
                    let _ = reports.send((format!("bad {kind}"), why));
                }
            }
        }
    });
}

/// Bonus messages of every environment, tagged with its index.
type BonusFeed = (Vec<String>, mpsc::Receiver<(usize, IntrinsicRewardMsg)>);

/// Subscribes to each namespace's `reward/intrinsic` and waits until a publisher matched: the
/// intrinsic_reward node creates its publishers only once it receives every simulator's states,
/// so after this wait the first step cannot run before the node listens.
async fn subscribe_bonuses(
    node: &mut RosNode,
    namespaces: &[String],
    timeout: Duration,
    reports: &tokio::sync::mpsc::UnboundedSender<Report>,
) -> Result<BonusFeed> {
    let (tx, rx) = mpsc::channel();
    let mut topics = Vec::new();
    for (i, ns) in namespaces.iter().enumerate() {
        let topic = node.resolve_in(ns, "reward/intrinsic")?;
        let subscription =
            node.subscription::<IntrinsicRewardMsg>(&topic, &qos::rclcpp_default())?;
        node.info(&format!(
            "waiting for the intrinsic reward publisher on {topic}"
        ));
        if tokio::time::timeout(timeout, subscription.wait_for_publisher(&node.node))
            .await
            .is_err()
        {
            bail!(
                "nothing publishes {topic} after {:.0} s: start an intrinsic_reward node for \
                 these envs, or set intrinsic_source:=local",
                timeout.as_secs_f64()
            );
        }
        let tx = tx.clone();
        spawn_reader(
            subscription,
            tx,
            reports.clone(),
            Arc::new(LossCounter::default()),
            move |m: IntrinsicRewardMsg| {
                m.validate().map_err(|e| e.to_string())?;
                Ok((i, m))
            },
        );
        topics.push(topic);
    }
    Ok((topics, rx))
}

/// `softmanip node ppo_agent --ros-args ...`
pub fn run(args: &[String]) -> Result<()> {
    common::runtime()?.block_on(serve(args))
}

async fn serve(args: &[String]) -> Result<()> {
    let started = RosNode::start(args, "/", "ppo_agent", params())?;
    if !started.own_args.is_empty() {
        bail!("ppo_agent: unexpected arguments {:?}", started.own_args);
    }
    let mut node = started.node;
    let task = node.string("task")?;
    let body = node.string("body")?;
    let method: Method = node.string("method")?.parse()?;
    let seed = node.uint("seed")?;
    let params_file = node.string("params_file")?;
    let mut params = if params_file.is_empty() {
        Params::default()
    } else {
        Params::from_file(&PathBuf::from(&params_file))?
    }
    .with_overrides(&node.strings("set")?)?;
    let namespaces = node.strings("envs")?;
    if namespaces.is_empty() {
        bail!("parameter envs is empty: the agent needs at least one simulator");
    }
    params.n_envs = namespaces.len();
    params.validate()?;
    let config = RunConfig {
        task: task.clone(),
        body: body.clone(),
        method,
        seed,
        total_steps: node.uint("total_steps")?,
        params,
    };
    let out = PathBuf::from(node.string("out")?);
    let resume = node.boolean("resume")?;
    let timeout = Duration::from_secs_f64(node.double("reply_timeout_s")?.max(0.1));
    let template = softmanip_sim::make(&task, &body).map_err(|e| anyhow!("{e}"))?;
    let stop = Arc::new(AtomicBool::new(false));
    let (report_tx, mut reports) = tokio::sync::mpsc::unbounded_channel();
    let envs = namespaces
        .iter()
        .map(|ns| {
            connect(
                &mut node,
                ns,
                &template,
                timeout,
                stop.clone(),
                report_tx.clone(),
                Arc::new(LossCounter::default()),
            )
        })
        .collect::<Result<Vec<_>>>()?;
    let remote = if method != Method::Ppo && node.string("intrinsic_source")? == "topic" {
        Some(subscribe_bonuses(&mut node, &namespaces, timeout, &report_tx).await?)
    } else {
        None
    };
    drop(report_tx);
    node.info(&format!(
        "{} on {task} ({body}), seed {seed}, {} environment(s) {:?}, run folder {}",
        method.as_str(),
        envs.len(),
        namespaces,
        out.display()
    ));

    let (done_tx, done_rx) = tokio::sync::oneshot::channel();
    let trainer_out = out.clone();
    let remote_stop = stop.clone();
    std::thread::Builder::new()
        .name("trainer".into())
        .spawn(move || {
            let result = (|| {
                tch::manual_seed(config.seed as i64);
                let mut trainer = match remote {
                    Some((topics, rx)) => {
                        let module: Box<dyn softmanip_intrinsic::IntrinsicReward> =
                            Box::new(RemoteIntrinsic::new(
                                method,
                                envs.clone(),
                                topics,
                                rx,
                                timeout,
                                remote_stop,
                            )?);
                        if resume {
                            Trainer::resume_with_intrinsic(
                                config,
                                &trainer_out,
                                envs,
                                module,
                                softmanip_ppo::ResumeEpisodes::Replay,
                            )?
                        } else {
                            Trainer::new_with_intrinsic(config, &trainer_out, envs, module)?
                        }
                    }
                    None if resume => Trainer::resume(config, &trainer_out, envs)?,
                    None => Trainer::new(config, &trainer_out, envs)?,
                };
                trainer.run(None, false)
            })();
            let _ = done_tx.send(result);
        })?;
    let shutdown = common::shutdown_signal();
    tokio::pin!(shutdown);
    tokio::pin!(done_rx);
    let mut ticker = tokio::time::interval(Duration::from_millis(200));
    let mut interrupted = false;
    let result = loop {
        tokio::select! {
            r = &mut shutdown, if !interrupted => {
                r?;
                interrupted = true;
                node.info("interrupted; stopping the trainer (the last checkpoint stays)");
                stop.store(true, Ordering::Relaxed);
            }
            Some((reason, detail)) = reports.recv() => node.drop_input(&reason, &detail),
            _ = ticker.tick() => { node.drain(); }
            r = &mut done_rx => break r.map_err(|_| anyhow!("the trainer thread died"))?,
        }
    };
    match result {
        Ok(summary) => {
            node.info(&format!(
                "trained {} steps in {} updates ({} episodes, recent return {}); metrics in {}; {}",
                summary.global_step,
                summary.updates,
                summary.episodes,
                summary
                    .recent_return
                    .map_or("n/a".to_owned(), |r| format!("{r:.3}")),
                out.join(softmanip_ppo::trainer::METRICS_FILE).display(),
                node.counters.summary()
            ));
            common::linger().await;
            Ok(())
        }
        Err(_) if interrupted => Ok(()),
        Err(e) => {
            node.error(&format!("{e:#}"));
            Err(e)
        }
    }
}
