//! The intrinsic-reward node: pairs robot and object states by step, and at the end of each
//! rollout of `n_steps` computes the (decomposed) RND bonus of every transition, publishes it on
//! `reward/intrinsic` with its components, and trains the predictors (paper Algorithm 1).
//!
//! The networks, seeds and rollout order are those of `softmanip train` (`WeightedRnd` parts
//! seeded `derive_seed(derive_seed(seed, 1), k)`, time-major with environments interleaved), so
//! the node's bonuses equal the in-process ones for the same states.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{anyhow, bail, Result};
use futures::StreamExt;
use softmanip_intrinsic::rng::derive_seed;
use softmanip_intrinsic::Rnd;
use softmanip_msgs::pairing::StepPairs;
use softmanip_msgs::{
    Header, IntrinsicReward, ObjectState, RobotState, RosMessage, StepOutcome as StepOutcomeMsg,
    Time,
};
use softmanip_ppo::{Method, Params};
use softmanip_ros::qos;
use softmanip_ros::ros2_client::{ParameterValue, Publisher};
use softmanip_sim::{Environment, ObsLayout};

use crate::common::{self, ParamDecl, RosNode};
use crate::dds_env::ObsBuilder;

pub fn params() -> Vec<ParamDecl> {
    use ParameterValue::*;
    let defaults = Params::default();
    vec![
        ParamDecl::fixed(
            "task",
            String("Pusher-v0".into()),
            "task (gives the observation layout)",
        ),
        ParamDecl::fixed("body", String("pusher_bot".into()), "robot body"),
        ParamDecl::fixed(
            "method",
            String("decomposed-rnd".into()),
            "rnd or decomposed-rnd",
        )
        .checked(|v| match v {
            String(s) if s == "rnd" || s == "decomposed-rnd" => Ok(()),
            other => Err(format!("must be rnd or decomposed-rnd, got {other:?}")),
        })
        .constraints("one of: rnd, decomposed-rnd"),
        ParamDecl::fixed("seed", Integer(0), "run seed").at_least_int(0),
        ParamDecl::fixed(
            "params_file",
            String(std::string::String::new()),
            "TOML hyper-parameters (n_steps, beta, rnd.*)",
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
        ParamDecl::fixed(
            "lambda_robot",
            Double(defaults.lambda_robot),
            "weight λr of the robot bonus",
        )
        .double_range(0.0, 1.0)
        .dynamic(),
        ParamDecl::fixed(
            "lambda_object",
            Double(defaults.lambda_object),
            "weight λo of the object bonus",
        )
        .double_range(0.0, 1.0)
        .dynamic(),
        ParamDecl::fixed(
            "publish_per_ms",
            Integer(1),
            "bonuses published per millisecond at a rollout's end; at 1 a default-QoS (KeepLast 10) rclpy subscriber sees every one",
        )
        .at_least_int(1),
    ]
}

/// Collects transitions of several environments into rollouts of `n_steps` steps each.
pub struct Assembler {
    pub envs: Vec<StepPairs>,
    n_steps: u64,
    pub start: u64,
    builder: ObsBuilder,
}

impl Assembler {
    pub fn new(n_envs: usize, n_steps: usize, builder: ObsBuilder) -> Self {
        Assembler {
            envs: (0..n_envs).map(|_| StepPairs::default()).collect(),
            n_steps: n_steps as u64,
            start: 0,
            builder,
        }
    }

    /// The next rollout's next-observations (time-major, environments interleaved) once every
    /// transition of it has arrived.
    pub fn ready(&mut self) -> Option<(u64, Vec<f32>)> {
        let end = self.start + self.n_steps;
        let complete = self
            .envs
            .iter()
            .all(|env| (self.start..end).all(|s| env.next_obs(s).is_some()));
        if !complete {
            return None;
        }
        let mut next_obs =
            Vec::with_capacity((self.n_steps as usize) * self.envs.len() * self.builder.dim);
        for s in self.start..end {
            for env in &self.envs {
                self.builder.build_f32_into(env.next_obs(s)?, &mut next_obs);
            }
        }
        let start = self.start;
        self.start = end;
        for env in &mut self.envs {
            env.forget_before(end);
        }
        Some((start, next_obs))
    }
}

/// One transition's bonus.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bonus {
    pub ir: f64,
    pub io: f64,
    pub total: f64,
}

/// The RND parts and weights, as `softmanip train` builds them.
pub struct IntrinsicCore {
    decomposed: bool,
    parts: Vec<Rnd>,
    beta: f64,
    pub lambda_robot: f64,
    pub lambda_object: f64,
    obs_dim: usize,
}

impl IntrinsicCore {
    pub fn new(method: Method, layout: &ObsLayout, params: &Params, seed: u64) -> Result<Self> {
        let seed = derive_seed(seed, 1);
        let (decomposed, indices) = match method {
            Method::DecomposedRnd => (true, vec![layout.robot_indices(), layout.object_indices()]),
            Method::Rnd => (false, vec![(0..layout.dim).collect()]),
            Method::Ppo => bail!("method ppo has no intrinsic reward"),
        };
        let parts = indices
            .into_iter()
            .enumerate()
            .map(|(k, idx)| Rnd::new(idx, params.rnd.clone(), derive_seed(seed, k as u64)))
            .collect::<Result<Vec<_>>>()?;
        Ok(IntrinsicCore {
            decomposed,
            parts,
            beta: params.beta,
            lambda_robot: params.lambda_robot,
            lambda_object: params.lambda_object,
            obs_dim: layout.dim,
        })
    }

    /// Bonuses of a rollout (updates the normalisation statistics, as `compute` does in training).
    pub fn compute(&mut self, next_obs: &[f32]) -> Result<Vec<Bonus>> {
        let per_part = self
            .parts
            .iter_mut()
            .map(|rnd| rnd.compute(next_obs, self.obs_dim))
            .collect::<Result<Vec<_>>>()?;
        let n = next_obs.len() / self.obs_dim;
        // Summed in f32 with the same scales as WeightedRnd, so totals match bit for bit.
        let out = (0..n)
            .map(|i| {
                if self.decomposed {
                    let (ir, io) = (per_part[0][i], per_part[1][i]);
                    let mut total = 0f32;
                    total += (self.beta * self.lambda_robot) as f32 * ir;
                    total += (self.beta * self.lambda_object) as f32 * io;
                    Bonus {
                        ir: ir as f64,
                        io: io as f64,
                        total: total as f64,
                    }
                } else {
                    let mut total = 0f32;
                    total += self.beta as f32 * per_part[0][i];
                    Bonus {
                        ir: 0.0,
                        io: 0.0,
                        total: total as f64,
                    }
                }
            })
            .collect();
        Ok(out)
    }

    /// Trains the predictors on the rollout; returns the mean losses.
    pub fn update(&mut self, next_obs: &[f32]) -> Result<Vec<f64>> {
        self.parts
            .iter_mut()
            .map(|rnd| rnd.update(next_obs, self.obs_dim))
            .collect()
    }
}

/// Params from a TOML file plus overrides, as the agent reads them.
pub fn load_params(file: &str, overrides: &[String]) -> Result<Params> {
    let params = if file.is_empty() {
        Params::default()
    } else {
        Params::from_file(&PathBuf::from(file))?
    }
    .with_overrides(overrides)?;
    params.validate()?;
    Ok(params)
}

enum Incoming {
    Robot(RobotState),
    Object(ObjectState),
    Outcome(StepOutcomeMsg),
    Bad(String, String),
}

fn forward<M: RosMessage + Send + Sync + 'static>(
    subscription: softmanip_ros::ros2_client::Subscription<M>,
    env: usize,
    tx: tokio::sync::mpsc::UnboundedSender<(usize, Incoming)>,
    check: impl Fn(M) -> Result<Incoming, String> + Send + 'static,
) {
    tokio::spawn(async move {
        let stream = subscription.async_stream();
        futures::pin_mut!(stream);
        while let Some(item) = stream.next().await {
            let incoming = match item {
                Ok((m, _)) => {
                    check(m).unwrap_or_else(|why| Incoming::Bad(format!("bad {}", M::NAME), why))
                }
                Err(e) => Incoming::Bad(
                    format!("bad {}", M::NAME),
                    format!("undecodable sample: {e:?}"),
                ),
            };
            if tx.send((env, incoming)).is_err() {
                break;
            }
        }
    });
}

/// `softmanip node intrinsic_reward --ros-args ...`
pub fn run(args: &[String]) -> Result<()> {
    common::runtime()?.block_on(serve(args))
}

async fn serve(args: &[String]) -> Result<()> {
    let started = RosNode::start(args, "/", "intrinsic_reward", params())?;
    if !started.own_args.is_empty() {
        bail!(
            "intrinsic_reward: unexpected arguments {:?}",
            started.own_args
        );
    }
    let mut node = started.node;
    let task = node.string("task")?;
    let body = node.string("body")?;
    let method: Method = node.string("method")?.parse()?;
    let seed = node.uint("seed")?;
    let mut params = load_params(&node.string("params_file")?, &node.strings("set")?)?;
    params.lambda_robot = node.double("lambda_robot")?;
    params.lambda_object = node.double("lambda_object")?;
    let namespaces = node.strings("envs")?;
    if namespaces.is_empty() {
        bail!("parameter envs is empty");
    }
    let per_ms = node.uint("publish_per_ms")? as usize;
    let env = softmanip_sim::make(&task, &body).map_err(|e| anyhow!("{e}"))?;
    let layout = env.obs_layout().clone();
    let builder = ObsBuilder::new(&layout)?;
    tch::set_num_threads(params.torch_threads as i32);
    let mut core = IntrinsicCore::new(method, &layout, &params, seed)?;
    let mut assembler = Assembler::new(namespaces.len(), params.n_steps, builder.clone());

    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
    let mut reward_topics = Vec::new();
    // Created once every environment's states arrive: an agent that waits for these publishers
    // then knows this node hears the simulators, so no early state is lost to late discovery.
    let mut publishers: Vec<Publisher<IntrinsicReward>> = Vec::new();
    let mut heard = vec![(false, false); namespaces.len()];
    for (i, ns) in namespaces.iter().enumerate() {
        let b = builder.clone();
        forward(
            node.subscription::<RobotState>(
                &node.resolve_in(ns, "robot/state")?,
                &qos::keep_all(),
            )?,
            i,
            tx.clone(),
            move |m| b.check_robot(&m).map(|()| Incoming::Robot(m)),
        );
        let b = builder.clone();
        forward(
            node.subscription::<ObjectState>(
                &node.resolve_in(ns, "object/state")?,
                &qos::keep_all(),
            )?,
            i,
            tx.clone(),
            move |m| b.check_object(&m).map(|()| Incoming::Object(m)),
        );
        forward(
            node.subscription::<StepOutcomeMsg>(
                &node.resolve_in(ns, "step/outcome")?,
                &qos::keep_all(),
            )?,
            i,
            tx.clone(),
            |m| {
                m.validate()
                    .map(|()| Incoming::Outcome(m))
                    .map_err(|e| e.to_string())
            },
        );
        reward_topics.push(node.resolve_in(ns, "reward/intrinsic")?);
    }
    drop(tx);
    node.info(&format!(
        "{} over {} environment(s) {namespaces:?}, rollouts of {} steps, λr = {}, λo = {}, β = {}",
        method.as_str(),
        namespaces.len(),
        params.n_steps,
        core.lambda_robot,
        core.lambda_object,
        params.beta
    ));
    let shutdown = common::shutdown_signal();
    tokio::pin!(shutdown);
    let mut ticker = tokio::time::interval(Duration::from_millis(100));
    let mut rollouts = 0u64;
    loop {
        tokio::select! {
            r = &mut shutdown => { r?; break; }
            _ = ticker.tick() => {
                for (name, value) in node.drain() {
                    if let ParameterValue::Double(x) = value {
                        match name.as_str() {
                            "lambda_robot" => core.lambda_robot = x,
                            "lambda_object" => core.lambda_object = x,
                            _ => {}
                        }
                    }
                }
            }
            item = rx.recv() => {
                let Some((env, incoming)) = item else { break };
                let transitions = &mut assembler.envs[env];
                match incoming {
                    Incoming::Robot(m) => { heard[env].0 = true; transitions.robot(m) }
                    Incoming::Object(m) => { heard[env].1 = true; transitions.object(m) }
                    Incoming::Outcome(m) => transitions.outcome(m),
                    Incoming::Bad(reason, why) => { node.drop_input(&reason, &why); continue; }
                }
                if publishers.is_empty() && heard.iter().all(|&(r, o)| r && o) {
                    for topic in &reward_topics {
                        publishers.push(node.publisher(topic, &qos::writer())?);
                    }
                    node.info(&format!("every simulator heard; publishing on {reward_topics:?}"));
                }
                while let Some((start, next_obs)) = assembler.ready() {
                    let bonuses = tokio::task::block_in_place(|| core.compute(&next_obs))?;
                    let n_envs = namespaces.len();
                    let mut pacer = common::BurstPacer::new(per_ms);
                    for (k, bonus) in bonuses.iter().enumerate() {
                        let step = start + (k / n_envs) as u64;
                        publishers[k % n_envs].publish(IntrinsicReward {
                            header: Header::new(Time::from_nanos(common::now_ns() as i64), ""),
                            step,
                            ir: bonus.ir,
                            io: bonus.io,
                            lambda_robot: core.lambda_robot,
                            lambda_object: core.lambda_object,
                            total: bonus.total,
                        }).map_err(|e| anyhow!("publishing reward/intrinsic: {e:?}"))?;
                        pacer.tick().await;
                    }
                    let losses = tokio::task::block_in_place(|| core.update(&next_obs))?;
                    rollouts += 1;
                    let mean = bonuses.iter().map(|b| b.total).sum::<f64>() / bonuses.len().max(1) as f64;
                    node.info(&format!("rollout {rollouts} (steps {start}..): mean bonus {mean:.4}, predictor losses {losses:?}"));
                }
            }
        }
    }
    node.info(&format!(
        "stopping after {rollouts} rollouts; {}",
        node.counters.summary()
    ));
    common::linger().await;
    Ok(())
}
