//! The intrinsic-reward node: the run's intrinsic-reward module, built by the library
//! (`softmanip_run::build_intrinsic`, as `softmanip train` builds it), driven through the
//! `IntrinsicReward` trait exactly as the in-process trainer drives it, from messages: the states,
//! commands and outcomes of each environment are paired by step (`softmanip_msgs::pairing`), and
//! `softmanip_intrinsic::feed::RolloutFeed` turns them into the trainer's calls (the observation
//! warm-up, `watch` per vectorised step, `compute` and `update` per rollout). The bonuses of each
//! rollout go out on `reward/intrinsic`, paced, with the λ the module used. So every method of
//! the library works over DDS with no code here, and λ has one source of truth: the module.
//!
//! RND and decomposed RND read states only: they need nothing but `robot/state` and
//! `object/state` (episode ends from `step/outcome` where the source publishes it, else from the
//! states' `episode_end`), so any state source drives them, with or without an agent.
//! Methods that learn from actions (e3b, pseudo-counts, disagreement, ngu) take them from
//! `agent/policy_action`, the policy's raw samples that the agent publishes beside each command,
//! as the in-process trainer passes them (commands are clipped to the bounds); so every method
//! matches in-process training bit for bit. Without that topic (another agent, a bag recorded
//! without it) set `action_source` to `command` and they learn from the clipped commands.

pub mod rewards;

pub use rewards::{run_bag_rewards, RewardsArgs};

use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;

use anyhow::{anyhow, bail, Context, Result};
use softmanip_intrinsic::feed::{EnvTransition, FeedItem, RolloutFeed, Rows};
use softmanip_intrinsic::{IntrinsicReward as Module, Rollout, Transition};
use softmanip_msgs::pairing::StepPairs;
use softmanip_msgs::{Header, IntrinsicReward, Time};
use softmanip_ros::qos;
use softmanip_ros::ros2_client::{ParameterValue, Publisher};
use softmanip_ros::{ros_drain, ros_drop_input, ros_info, ros_warn};
use softmanip_run::{Method, Params, RunConfig};
use softmanip_sim::{from_env_action, Environment, ObsLayout};

use softmanip_bridge::dds_env::{
    subscribe_namespace, Incoming, LossCounter, ObsBuilder, COMMAND_TOPIC, POLICY_ACTION_TOPIC,
};
use softmanip_ros::shell::{self, ParamDecl, RosNode};

const METHODS: &str = "rnd, decomposed-rnd, e3b, pseudo-counts, disagreement, ngu";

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
            "intrinsic-reward method, as `softmanip train --method`",
        )
        .checked(|v| match v {
            String(s) if s.parse::<Method>().is_ok_and(Method::has_intrinsic) => Ok(()),
            other => Err(format!("must be one of {METHODS}, got {other:?}")),
        })
        .constraints("one of: rnd, decomposed-rnd, e3b, pseudo-counts, disagreement, ngu"),
        ParamDecl::fixed("seed", Integer(0), "run seed").at_least_int(0),
        ParamDecl::fixed(
            "params_file",
            String(std::string::String::new()),
            "TOML hyper-parameters, the agent's (n_steps, beta, obs_warmup_steps, method settings)",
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
            Double(defaults.intrinsic.lambda_robot),
            "decomposed-rnd: weight λr of the robot bonus; a change applies from the next rollout",
        )
        .double_range(0.0, 1.0)
        .dynamic(),
        ParamDecl::fixed(
            "lambda_object",
            Double(defaults.intrinsic.lambda_object),
            "decomposed-rnd: weight λo of the object bonus; a change applies from the next rollout",
        )
        .double_range(0.0, 1.0)
        .dynamic(),
        ParamDecl::fixed(
            "resume",
            Boolean(false),
            "serving an agent that resumes its run: no observation warm-up (the run had it); the module is restored from `checkpoint` when that holds one, else it starts afresh",
        ),
        ParamDecl::fixed(
            "checkpoint",
            String(std::string::String::new()),
            "folder where the module's state is saved after every rollout ('' = not saved); with resume = true it is restored from there",
        ),
        ParamDecl::fixed(
            "action_source",
            String("policy".into()),
            "methods that learn from actions: 'policy' waits for the agent's raw samples on agent/policy_action (as in-process training), 'command' uses the clipped robot/command",
        )
        .checked(|v| match v {
            String(s) if s == "policy" || s == "command" => Ok(()),
            other => Err(format!("must be policy or command, got {other:?}")),
        })
        .constraints("one of: policy, command"),
        ParamDecl::fixed(
            "publish_per_ms",
            Integer(1),
            "bonuses published per millisecond at a rollout's end; at 1 a default-QoS (KeepLast 10) rclpy subscriber sees every one",
        )
        .at_least_int(1),
    ]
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

/// One step's bonus as published: the named parts (decomposed RND's robot and object, before
/// λ) and the total the agent adds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepBonus {
    pub step: u64,
    pub ir: f64,
    pub io: f64,
    pub total: f64,
}

/// What one rollout gave.
pub struct RolloutResult {
    /// Per environment, its bonuses in step order.
    pub bonuses: Vec<Vec<StepBonus>>,
    /// (λr, λo) the module used (0 for a module without those parts).
    pub lambda: (f64, f64),
    pub mean_total: f64,
    pub losses: Vec<(String, f64)>,
}

/// The module and the message plumbing around it, without ROS: also what `bag rewards` runs.
pub struct IntrinsicEngine {
    module: Box<dyn Module>,
    feed: RolloutFeed,
    pub envs: Vec<StepPairs>,
    builder: ObsBuilder,
    bounds: (f64, f64),
    obs_dim: usize,
    action_dim: usize,
    /// The module reads actions (else transitions need none).
    reads_actions: bool,
    /// Actions from `agent/policy_action` (raw samples) rather than from the commands.
    policy_actions: bool,
    pub rollouts: u64,
}

impl IntrinsicEngine {
    /// `config.params.n_envs` must be the number of environments. With `policy_actions`, a module
    /// that reads actions waits for the agent's raw samples of each step.
    pub fn new(
        config: &RunConfig,
        template: &softmanip_sim::Env,
        policy_actions: bool,
    ) -> Result<Self> {
        let layout: &ObsLayout = template.obs_layout();
        let action_dim = template.action_dim();
        let module = softmanip_run::build_intrinsic(config, layout, action_dim)?
            .ok_or_else(|| anyhow!("method {} has no intrinsic reward", config.method.as_str()))?;
        let p = &config.params;
        let warmup = if module.wants_warmup() {
            p.intrinsic.obs_warmup_steps
        } else {
            0
        };
        Ok(IntrinsicEngine {
            feed: RolloutFeed::new(p.n_envs, p.n_steps, warmup),
            envs: (0..p.n_envs).map(|_| StepPairs::default()).collect(),
            builder: ObsBuilder::new(layout)?,
            bounds: template.action_bounds(),
            obs_dim: layout.dim,
            action_dim,
            reads_actions: module.uses_actions(),
            policy_actions: policy_actions && module.uses_actions(),
            module,
            rollouts: 0,
        })
    }

    pub fn module(&self) -> &dyn Module {
        self.module.as_ref()
    }

    /// The topic whose message every transition waits for besides the states and outcomes
    /// (`None` for a module that reads no actions).
    pub fn awaited_action_topic(&self) -> Option<&'static str> {
        match (self.reads_actions, self.policy_actions) {
            (false, _) => None,
            (true, true) => Some(POLICY_ACTION_TOPIC),
            (true, false) => Some(COMMAND_TOPIC),
        }
    }

    /// Writes the module's state (networks, optimisers, running statistics, the rollout count
    /// its weight decays with) to `dir`: each file to a temporary name first, then renamed, so
    /// a node killed meanwhile leaves the previous checkpoint whole.
    pub fn save(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating the checkpoint folder {}", dir.display()))?;
        let mut tensors = Vec::new();
        let state = serde_json::json!({
            "method": self.module.name(),
            "rollouts": self.rollouts,
            "module": self.module.export(&mut tensors)?,
        });
        let (tensors_path, state_path) = checkpoint_files(dir);
        let tmp = dir.join("module.ot.tmp");
        softmanip_intrinsic::net::save_tensors(&tmp, &tensors)?;
        std::fs::rename(&tmp, &tensors_path)?;
        let tmp = dir.join("module.json.tmp");
        std::fs::write(&tmp, serde_json::to_vec_pretty(&state)?)?;
        std::fs::rename(&tmp, &state_path)?;
        Ok(())
    }

    /// Restores what [`IntrinsicEngine::save`] wrote; `Ok(false)` when `dir` holds no checkpoint.
    pub fn restore(&mut self, dir: &Path) -> Result<bool> {
        let (tensors_path, state_path) = checkpoint_files(dir);
        if !state_path.exists() {
            return Ok(false);
        }
        let text = std::fs::read_to_string(&state_path)
            .with_context(|| format!("reading {}", state_path.display()))?;
        let state: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| anyhow!("{} is malformed: {e}", state_path.display()))?;
        let method = state["method"].as_str().unwrap_or_default();
        if method != self.module.name() {
            bail!(
                "{} holds a {method:?} module, this node runs {:?}",
                state_path.display(),
                self.module.name()
            );
        }
        let tensors = softmanip_intrinsic::net::load_tensors(&tensors_path)?;
        self.module
            .import(&tensors, state["module"].clone())
            .with_context(|| format!("restoring the module from {}", dir.display()))?;
        self.rollouts = state["rollouts"].as_u64().unwrap_or(0);
        Ok(true)
    }

    fn weight(&self, part: &str) -> f64 {
        self.module
            .weights()
            .into_iter()
            .find(|(n, _)| n == part)
            .map_or(0.0, |(_, w)| w)
    }

    pub fn lambda(&self) -> (f64, f64) {
        (self.weight("robot"), self.weight("object"))
    }

    /// Changes a part's weight (λ) from the next rollout on.
    pub fn set_weight(&mut self, part: &str, value: f64) -> Result<()> {
        self.module.set_weight(part, value)
    }

    /// Environment `env`'s transition `step`, once what the module reads of it has arrived: the
    /// state it acted on and the state it reached always; its outcome where the source publishes
    /// outcomes (else the states' `episode_end` tells where episodes end, and the reward, which no
    /// module reads, is 0); its action only for a module that reads actions (else zeros).
    fn transition(&self, env: usize, step: u64) -> Option<EnvTransition> {
        let pairs = &self.envs[env];
        let (episode, reward, done) = if pairs.outcomes_heard() {
            let outcome = pairs.outcome_of(step)?;
            let done = outcome.terminated || outcome.truncated;
            (outcome.episode, outcome.reward as f32, Some(done))
        } else {
            (pairs.acting_episode(step)?, 0.0, None)
        };
        let obs = pairs.state(step, episode)?;
        let next = pairs.state(step + 1, episode)?;
        let done = done.unwrap_or_else(|| pairs.ends_episode(step + 1, episode));
        let action: Vec<f32> = if !self.reads_actions {
            vec![0.0; self.action_dim]
        } else if self.policy_actions {
            pairs
                .policy_action_of(step)?
                .iter()
                .map(|&a| a as f32)
                .collect()
        } else {
            pairs
                .command_of(step)?
                .iter()
                .map(|&t| from_env_action(t, self.bounds))
                .collect()
        };
        let mut obs_row = Vec::with_capacity(self.obs_dim);
        self.builder.build_f32_into(obs, &mut obs_row);
        let mut next_row = Vec::with_capacity(self.obs_dim);
        self.builder.build_f32_into(next, &mut next_row);
        Some(EnvTransition {
            obs: obs_row,
            action,
            reward,
            done,
            next_obs: next_row,
        })
    }

    fn rollout<'a>(&self, rows: &'a Rows, n_envs: usize) -> Rollout<'a> {
        Rollout {
            obs: &rows.obs,
            actions: &rows.actions,
            next_obs: &rows.next_obs,
            dones: &rows.dones,
            obs_dim: self.obs_dim,
            action_dim: self.action_dim,
            n_envs,
            len: rows.len(),
        }
    }

    /// Feeds every complete transition to the module; returns the rollouts that finished.
    pub fn advance(&mut self) -> Result<Vec<RolloutResult>> {
        for env in 0..self.envs.len() {
            loop {
                let step = self.feed.next_index(env);
                let Some(t) = self.transition(env, step) else {
                    break;
                };
                self.feed.push(env, t);
                self.envs[env].forget_before(step + 1);
            }
        }
        let n_envs = self.envs.len();
        let mut done = Vec::new();
        while let Some(item) = self.feed.next_call() {
            match item {
                FeedItem::Warmup(rows) => {
                    let rollout = self.rollout(&rows, 1);
                    self.module.warmup(&rollout)?;
                }
                FeedItem::Step(rows) => self.module.watch(&Transition {
                    obs: &rows.obs,
                    actions: &rows.actions,
                    rewards: &rows.rewards,
                    dones: &rows.dones,
                    next_obs: &rows.next_obs,
                })?,
                FeedItem::Rollout { rows, first_steps } => {
                    let lambda = self.lambda();
                    let rollout = self.rollout(&rows, n_envs);
                    let bonus = self.module.compute(&rollout)?;
                    let losses = self.module.update(&rollout)?;
                    let part =
                        |name: &str| bonus.parts.iter().find(|(n, _)| n == name).map(|(_, v)| v);
                    let (robot, object) = (part("robot"), part("object"));
                    let mut bonuses = vec![Vec::new(); n_envs];
                    for (i, &total) in bonus.total.iter().enumerate() {
                        let (t, e) = (i / n_envs, i % n_envs);
                        bonuses[e].push(StepBonus {
                            step: first_steps[e] + t as u64,
                            ir: robot.map_or(0.0, |v| v[i] as f64),
                            io: object.map_or(0.0, |v| v[i] as f64),
                            total: total as f64,
                        });
                    }
                    let mean_total = bonus.total.iter().map(|&x| x as f64).sum::<f64>()
                        / bonus.total.len().max(1) as f64;
                    self.rollouts += 1;
                    done.push(RolloutResult {
                        bonuses,
                        lambda,
                        mean_total,
                        losses,
                    });
                }
            }
        }
        Ok(done)
    }
}

/// What a module that reads actions says when states keep coming but its actions do not.
fn action_stall_message(method: Method, topic: &str, command_seen: bool) -> String {
    let method = method.as_str();
    let fix = if topic != POLICY_ACTION_TOPIC {
        "run an agent that publishes them, or use rnd / decomposed-rnd, which read states only"
    } else if command_seen {
        "commands arrive on robot/command; with an agent that does not publish its raw samples, set action_source:=command"
    } else {
        "no agent seems to be running; with one that publishes only robot/command, set action_source:=command"
    };
    format!(
        "{method} learns from actions, so no bonus goes out until each step's action arrives on {topic}; states have come for 5 s without one ({fix})"
    )
}

fn checkpoint_files(dir: &Path) -> (PathBuf, PathBuf) {
    (dir.join("module.ot"), dir.join("module.json"))
}

/// `softmanip node intrinsic_reward --ros-args ...`
pub fn run(args: &[String]) -> Result<()> {
    shell::runtime()?.block_on(serve(args))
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
    let namespaces = node.strings("envs")?;
    if namespaces.is_empty() {
        bail!("parameter envs is empty");
    }
    let mut params = load_params(&node.string("params_file")?, &node.strings("set")?)?;
    params.intrinsic.lambda_robot = node.double("lambda_robot")?;
    params.intrinsic.lambda_object = node.double("lambda_object")?;
    params.n_envs = namespaces.len();
    if node.boolean("resume")? {
        params.intrinsic.obs_warmup_steps = 0;
    }
    params.validate()?;
    let config = RunConfig {
        task: task.clone(),
        body: body.clone(),
        method,
        seed: node.uint("seed")?,
        total_steps: 0,
        params,
    };
    let per_ms = node.uint("publish_per_ms")? as usize;
    let template = softmanip_sim::make(&task, &body).map_err(|e| anyhow!("{e}"))?;
    tch::set_num_threads(config.params.torch_threads as i32);
    let policy_actions = node.string("action_source")? == "policy";
    let mut engine = IntrinsicEngine::new(&config, &template, policy_actions)?;
    let builder = ObsBuilder::new(template.obs_layout())?;
    let checkpoint = node.string("checkpoint")?;
    let checkpoint = (!checkpoint.is_empty()).then(|| PathBuf::from(checkpoint));
    if node.boolean("resume")? {
        match &checkpoint {
            Some(dir) if engine.restore(dir)? => ros_info!(
                node,
                "module restored from {} after {} rollouts",
                dir.display(),
                engine.rollouts
            ),
            Some(dir) => ros_warn!(
                node,
                "resume: {} holds no module checkpoint; the module starts afresh",
                dir.display()
            ),
            None => ros_warn!(
                node,
                "resume without a checkpoint folder: the module starts afresh"
            ),
        }
    }

    let (tx, rx) = mpsc::channel();
    let (report_tx, mut reports) = tokio::sync::mpsc::unbounded_channel();
    let mut reward_topics = Vec::new();
    for (i, ns) in namespaces.iter().enumerate() {
        subscribe_namespace(
            &mut node,
            ns,
            &builder,
            Some(template.action_dim()),
            move |m| (i, m),
            tx.clone(),
            report_tx.clone(),
            std::sync::Arc::new(LossCounter::default()),
        )?;
        reward_topics.push(node.resolve_in(ns, "reward/intrinsic")?);
    }
    drop((tx, report_tx));
    let (lr, lo) = engine.lambda();
    ros_info!(
        node,
        "{} ({}) over {} environment(s) {namespaces:?}, rollouts of {} steps, β = {}, λr = {lr}, λo = {lo}, warm-up {} steps{}",
        method.as_str(),
        engine.module().name(),
        namespaces.len(),
        config.params.n_steps,
        config.params.intrinsic.beta,
        config.params.intrinsic.obs_warmup_steps,
        if engine.module().wants_warmup() { "" } else { " (not used by this method)" },
    );
    // Created once every environment's states arrive: an agent that waits for these publishers
    // then knows this node hears the simulators, so no early state is lost to late discovery.
    let mut publishers: Vec<Publisher<IntrinsicReward>> = Vec::new();
    let mut heard = vec![(false, false); namespaces.len()];
    // A module that reads actions waits for each step's action: a source without an agent (or
    // an agent that publishes no raw samples) would stall it silently, so say once what it awaits.
    let awaited = engine.awaited_action_topic();
    let (mut first_state, mut stall_warned) = (None, false);
    let (mut command_seen, mut awaited_seen) = (false, false);
    let shutdown = shell::shutdown_signal();
    tokio::pin!(shutdown);
    let mut ticker = tokio::time::interval(Duration::from_millis(2));
    let mut since_params = 0u32;
    loop {
        tokio::select! {
            r = &mut shutdown => { r?; break; }
            Some((reason, detail)) = reports.recv() => ros_drop_input!(node, &reason, &detail),
            _ = ticker.tick() => {
                since_params += 1;
                if since_params >= 50 {
                    since_params = 0;
                    for (name, value) in ros_drain!(node) {
                        if let (Some(part), ParameterValue::Double(x)) =
                            (name.strip_prefix("lambda_"), value)
                        {
                            if let Err(e) = engine.set_weight(part, x) {
                                ros_warn!(node, "parameter {name}: {e:#}");
                            }
                        }
                    }
                }
                let mut got = false;
                while let Ok((env, incoming)) = rx.try_recv() {
                    got = true;
                    match &incoming {
                        Incoming::Robot(_) => {
                            heard[env].0 = true;
                            first_state.get_or_insert_with(std::time::Instant::now);
                        }
                        Incoming::Object(_) => heard[env].1 = true,
                        Incoming::Command(_) => {
                            command_seen = true;
                            awaited_seen |= awaited == Some(COMMAND_TOPIC);
                        }
                        Incoming::PolicyAction(_) => awaited_seen |= awaited == Some(POLICY_ACTION_TOPIC),
                        _ => {}
                    }
                    incoming.store(&mut engine.envs[env]);
                }
                if let Some(topic) = awaited.filter(|_| !awaited_seen && !stall_warned) {
                    if first_state.is_some_and(|t: std::time::Instant| t.elapsed() > Duration::from_secs(5)) {
                        stall_warned = true;
                        ros_warn!(node, "{}", action_stall_message(method, topic, command_seen));
                    }
                }
                if !got {
                    continue;
                }
                if publishers.is_empty() && heard.iter().all(|&(r, o)| r && o) {
                    for topic in &reward_topics {
                        publishers.push(node.publisher(topic, &qos::writer())?);
                    }
                    ros_info!(node, "every state source heard; publishing on {reward_topics:?}");
                }
                let finished = tokio::task::block_in_place(|| engine.advance())?;
                for result in finished {
                    let mut pacer = shell::BurstPacer::new(per_ms);
                    let (lambda_robot, lambda_object) = result.lambda;
                    let longest = result.bonuses.iter().map(Vec::len).max().unwrap_or(0);
                    // Time-major across environments, as the agent consumes them.
                    for t in 0..longest {
                        for (e, bonuses) in result.bonuses.iter().enumerate() {
                            let Some(b) = bonuses.get(t) else { continue };
                            publishers[e].publish(IntrinsicReward {
                                header: Header::new(Time::from_nanos(shell::now_ns() as i64), ""),
                                step: b.step,
                                ir: b.ir,
                                io: b.io,
                                lambda_robot,
                                lambda_object,
                                total: b.total,
                            }).map_err(|e| anyhow!("publishing reward/intrinsic: {e:?}"))?;
                            pacer.tick().await;
                        }
                    }
                    if let Some(dir) = &checkpoint {
                        // A full disk must not stop the bonuses; the previous checkpoint stays whole.
                        if let Err(e) = tokio::task::block_in_place(|| engine.save(dir)) {
                            ros_warn!(node, "saving the module to {}: {e:#}", dir.display());
                        }
                    }
                    let losses: Vec<f64> = result.losses.iter().map(|(_, v)| *v).collect();
                    ros_info!(
                        node,
                        "rollout {} (steps {}..): mean bonus {:.4}, λr = {lambda_robot}, λo = {lambda_object}, predictor losses {losses:?}",
                        engine.rollouts,
                        result.bonuses.first().and_then(|b| b.first()).map_or(0, |b| b.step),
                        result.mean_total,
                    );
                }
            }
        }
    }
    ros_info!(
        node,
        "stopping after {} rollouts; {}",
        engine.rollouts,
        node.counters.summary()
    );
    shell::linger().await;
    Ok(())
}
