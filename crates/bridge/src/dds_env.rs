//! A simulator node (or any state source speaking our topics) seen through DDS as a
//! `softmanip_sim::Environment`, plus what the nodes share to read the topics: observation
//! assembly from the state messages' feature blocks, checked reader tasks, and loss counting by
//! the writers' sequence numbers. Nothing here links libtorch.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{bail, Result};
use futures::StreamExt;
use softmanip_msgs::pairing::{Features, StepPairs};
use softmanip_msgs::topics;
use softmanip_msgs::{
    ActuatorCommand, Header, ObjectState, RobotState, RosMessage, StepOutcome as StepOutcomeMsg,
};
use softmanip_ros::qos;
use softmanip_ros::ros2_client::{Gid, Publisher, Subscription};
use softmanip_sim::{Environment, ObsLayout, SimError, StepInfo, StepOutcome};

use softmanip_ros::shell::{self, RosNode};

/// Rebuilds full observations from the feature blocks of the state messages.
#[derive(Debug, Clone)]
pub struct ObsBuilder {
    pub dim: usize,
    pub robot: Vec<usize>,
    pub object: Vec<usize>,
}

impl ObsBuilder {
    /// Fails when the layout has entries outside the robot and object parts, which the state
    /// messages do not carry.
    pub fn new(layout: &ObsLayout) -> Result<Self> {
        let builder = ObsBuilder {
            dim: layout.dim,
            robot: layout.robot_indices(),
            object: layout.object_indices(),
        };
        let mut covered = vec![false; builder.dim];
        for &i in builder.robot.iter().chain(&builder.object) {
            covered[i] = true;
        }
        if covered.iter().any(|c| !c) {
            bail!("the observation has entries outside the robot and object parts, which the state messages do not carry");
        }
        Ok(builder)
    }

    /// The observation of one state.
    pub fn build(&self, (robot, object): Features<'_>) -> Vec<f64> {
        let mut out = vec![0.0; self.dim];
        for (&i, &x) in self.robot.iter().zip(robot) {
            out[i] = x;
        }
        for (&i, &x) in self.object.iter().zip(object) {
            out[i] = x;
        }
        out
    }

    /// Appends the observation of one state to `out` in f32, as the learners store it.
    pub fn build_f32_into(&self, features: Features<'_>, out: &mut Vec<f32>) {
        out.extend(self.build(features).into_iter().map(|x| x as f32));
    }

    /// Checks one state message's feature block against the layout.
    pub fn check_robot(&self, m: &RobotState) -> Result<(), String> {
        m.validate().map_err(|e| e.to_string())?;
        check_len("robot features", m.features.len(), self.robot.len())
    }

    pub fn check_object(&self, m: &ObjectState) -> Result<(), String> {
        m.validate().map_err(|e| e.to_string())?;
        check_len("object features", m.features.len(), self.object.len())
    }
}

pub fn check_len(what: &str, got: usize, expected: usize) -> Result<(), String> {
    if got == expected {
        Ok(())
    } else {
        Err(format!("{what} has {got} entries, expected {expected}"))
    }
}

/// Bad input seen by a reader task, logged by the node's main task.
pub type Report = (String, String);

/// Samples missing from each writer's sequence numbers: a Reliable reader can still miss samples
/// the writer's history overwrote before they were repaired, and a gap is how it notices.
#[derive(Default)]
pub struct LossCounter {
    last: Mutex<HashMap<(Gid, &'static str), i64>>,
    lost: AtomicU64,
    received: AtomicU64,
}

impl LossCounter {
    /// Notes one sample; returns how many samples of that writer were skipped before it.
    pub fn see(&self, gid: Gid, topic: &'static str, sequence: i64) -> u64 {
        self.received.fetch_add(1, Ordering::Relaxed);
        let mut last = self.last.lock().unwrap_or_else(|e| e.into_inner());
        let skipped = match last.insert((gid, topic), sequence) {
            Some(previous) if sequence > previous + 1 => (sequence - previous - 1) as u64,
            _ => 0,
        };
        self.lost.fetch_add(skipped, Ordering::Relaxed);
        skipped
    }

    pub fn lost(&self) -> u64 {
        self.lost.load(Ordering::Relaxed)
    }

    pub fn received(&self) -> u64 {
        self.received.load(Ordering::Relaxed)
    }

    /// Writers seen so far.
    pub fn writers(&self) -> usize {
        self.last.lock().unwrap_or_else(|e| e.into_inner()).len()
    }
}

/// Reads `subscription` on the current tokio runtime: each sample is counted by `losses`,
/// checked by `check`, and sent to `tx`; bad samples go to `reports`.
pub fn spawn_reader<M, T>(
    subscription: Subscription<M>,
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

/// One message of a simulator namespace, checked.
pub enum Incoming {
    Robot(RobotState),
    Object(ObjectState),
    Outcome(StepOutcomeMsg),
    Command(ActuatorCommand),
    PolicyAction(ActuatorCommand),
}

impl Incoming {
    pub fn store(self, pairs: &mut StepPairs) {
        match self {
            Incoming::Robot(m) => pairs.robot(m),
            Incoming::Object(m) => pairs.object(m),
            Incoming::Outcome(m) => pairs.outcome(m),
            Incoming::Command(m) => pairs.command(m),
            Incoming::PolicyAction(m) => pairs.policy_action(m),
        }
    }
}

/// Subscribes to a namespace's `robot/state`, `object/state` and `step/outcome` (and, with
/// `action_dim`, `robot/command` and `agent/policy_action`), checking each message against
/// `builder` and `action_dim`.
// One reader task per topic needs each of these; a struct for them would only rename them.
#[allow(clippy::too_many_arguments)]
pub fn subscribe_namespace<T: Send + 'static>(
    node: &mut RosNode,
    ns: &str,
    builder: &ObsBuilder,
    action_dim: Option<usize>,
    tag: impl Fn(Incoming) -> T + Send + Sync + Clone + 'static,
    tx: mpsc::Sender<T>,
    reports: tokio::sync::mpsc::UnboundedSender<Report>,
    losses: Arc<LossCounter>,
) -> Result<()> {
    let q = qos::keep_all();
    let robot = node.subscription_on(ns, topics::ROBOT_STATE, &q)?;
    let object = node.subscription_on(ns, topics::OBJECT_STATE, &q)?;
    let outcome = node.subscription_on(ns, topics::STEP_OUTCOME, &q)?;
    let (b, t) = (builder.clone(), tag.clone());
    spawn_reader(
        robot,
        tx.clone(),
        reports.clone(),
        losses.clone(),
        move |m: RobotState| {
            b.check_robot(&m)?;
            Ok(t(Incoming::Robot(m)))
        },
    );
    let (b, t) = (builder.clone(), tag.clone());
    spawn_reader(
        object,
        tx.clone(),
        reports.clone(),
        losses.clone(),
        move |m: ObjectState| {
            b.check_object(&m)?;
            Ok(t(Incoming::Object(m)))
        },
    );
    let t = tag.clone();
    spawn_reader(
        outcome,
        tx.clone(),
        reports.clone(),
        losses.clone(),
        move |m: StepOutcomeMsg| {
            m.validate().map_err(|e| e.to_string())?;
            Ok(t(Incoming::Outcome(m)))
        },
    );
    if let Some(dim) = action_dim {
        let commands = node.subscription_on(ns, topics::ROBOT_COMMAND, &q)?;
        let t = tag.clone();
        spawn_reader(
            commands,
            tx.clone(),
            reports.clone(),
            losses.clone(),
            move |m: ActuatorCommand| {
                m.validate_for(dim).map_err(|e| e.to_string())?;
                Ok(t(Incoming::Command(m)))
            },
        );
        let samples = node.subscription_on(ns, topics::POLICY_ACTION, &q)?;
        spawn_reader(samples, tx, reports, losses, move |m: ActuatorCommand| {
            m.validate_for(dim).map_err(|e| e.to_string())?;
            Ok(tag(Incoming::PolicyAction(m)))
        });
    }
    Ok(())
}

struct Inbox {
    rx: mpsc::Receiver<Incoming>,
    commands: Publisher<ActuatorCommand>,
    policy_actions: Publisher<ActuatorCommand>,
    /// The sample behind the next command, published with it.
    policy_action: Option<Vec<f64>>,
    pairs: StepPairs,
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
    builder: ObsBuilder,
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
                Ok(incoming) => {
                    let resent = matches!(&incoming, Incoming::Robot(m)
                        if inbox.last_command.as_ref().is_some_and(|c| c.step == m.step));
                    incoming.store(&mut inbox.pairs);
                    if resent {
                        if let Some(command) = inbox.last_command.clone() {
                            inbox
                                .commands
                                .publish(command)
                                .map_err(|e| self.io(format!("resending a command: {e:?}")))?;
                        }
                    }
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    return Err(self.io("the node's subscriptions closed".into()))
                }
            }
        }
    }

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
            inbox
                .pairs
                .state(key.0, key.1)
                .map(|f| self.builder.build(f))
        });
        match obs {
            Ok(obs) => {
                inbox.episode = key.1;
                inbox.episode_step = 0;
                inbox.pairs.forget_episodes_before(key.0, key.1);
                obs
            }
            Err(e) => {
                eprintln!("softmanip agent: reset: {e}");
                Vec::new()
            }
        }
    }

    fn policy_action(&mut self, sample: &[f32]) {
        let mut inbox = self.link.inbox.lock().unwrap_or_else(|e| e.into_inner());
        inbox.policy_action = Some(sample.iter().map(|&a| a as f64).collect());
    }

    fn step(&mut self, action: &[f64]) -> Result<StepOutcome, SimError> {
        let link = self.link.clone();
        let mut inbox = link.inbox.lock().unwrap_or_else(|e| e.into_inner());
        let step = inbox.step;
        let header = Header::new(softmanip_msgs::Time::from_nanos(shell::now_ns() as i64), "");
        if let Some(sample) = inbox.policy_action.take() {
            let sample = ActuatorCommand {
                header: header.clone(),
                step,
                targets: sample,
            };
            inbox
                .policy_actions
                .publish(sample)
                .map_err(|e| self.io(format!("publishing the policy action: {e:?}")))?;
        }
        let command = ActuatorCommand {
            header,
            step,
            targets: action.to_vec(),
        };
        inbox
            .commands
            .publish(command.clone())
            .map_err(|e| self.io(format!("publishing the command: {e:?}")))?;
        inbox.last_command = Some(command);
        let (outcome, obs) = self.wait(&mut inbox, |inbox| {
            let outcome = inbox.pairs.outcome_of(step)?;
            let obs = self.builder.build(inbox.pairs.next_obs(step)?);
            Some((outcome.clone(), obs))
        })?;
        inbox.step = step + 1;
        inbox.episode_step += 1;
        inbox.pairs.forget_before(step + 1);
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

/// Subscribes to one simulator namespace and returns its environment; reader tasks check each
/// message (shape, finiteness) and forward the good ones.
pub fn connect(
    node: &mut RosNode,
    ns: &str,
    template: &softmanip_sim::Env,
    timeout: Duration,
    stop: Arc<AtomicBool>,
    reports: tokio::sync::mpsc::UnboundedSender<Report>,
    losses: Arc<LossCounter>,
) -> Result<DdsEnv> {
    let layout = template.obs_layout().clone();
    let builder = ObsBuilder::new(&layout)?;
    let (tx, rx) = mpsc::channel();
    subscribe_namespace(node, ns, &builder, None, |m| m, tx, reports, losses)?;
    let commands = node.publisher_on(ns, topics::ROBOT_COMMAND, &qos::writer())?;
    let policy_actions = node.publisher_on(ns, topics::POLICY_ACTION, &qos::writer())?;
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
                policy_actions,
                policy_action: None,
                pairs: StepPairs::default(),
                step: 0,
                episode: 0,
                episode_step: 0,
                last_command: None,
            }),
            timeout,
            stop,
        }),
        layout,
        builder,
        action_dim: template.action_dim(),
        bounds: template.action_bounds(),
        max_episode_steps: template.max_episode_steps(),
    })
}
