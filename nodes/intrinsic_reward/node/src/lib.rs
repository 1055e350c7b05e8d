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

mod params;

pub use params::params;

use std::path::PathBuf;
use std::sync::mpsc;
use std::time::Duration;

use anyhow::{anyhow, Result};
use softmanip_msgs::topics;
use softmanip_msgs::{IntrinsicReward, Time};
use softmanip_ros::qos;
use softmanip_ros::ros2_client::{ParameterValue, Publisher};
use softmanip_ros::{ros_drain, ros_drop_input, ros_info, ros_warn};
use softmanip_run::{Method, Params, RunConfig};
use softmanip_sim::Environment;

use softmanip_bridge::dds_env::{subscribe_namespace, Incoming, LossCounter, ObsBuilder};
use softmanip_learning_bridge::{ActionStall, IntrinsicEngine};
use softmanip_ros::shell::{self, RosNode, RunParameters};

/// `softmanip node intrinsic_reward --ros-args ...`
pub fn run(args: &[String]) -> Result<()> {
    shell::run_node(args, "intrinsic_reward", params(), serve)
}

// One async task per node, as in ros2-client's examples: parameters, topics, then the select
// loop, read top to bottom (over ~100 lines on purpose; the engine it drives is a library).
async fn serve(mut node: RosNode) -> Result<()> {
    let run = RunParameters::read(&node)?;
    let (task, body, namespaces) = (run.task, run.body, run.envs);
    let method: Method = node.string("method")?.parse()?;
    let mut params = Params::load(run.params_file.as_deref(), &run.overrides)?;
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
        seed: run.seed,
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
        reward_topics.push(node.resolve_in(ns, topics::INTRINSIC_REWARD.name())?);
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
    let mut stall = ActionStall::new(method, engine.awaited_action_topic());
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
                        Incoming::Robot(_) => heard[env].0 = true,
                        Incoming::Object(_) => heard[env].1 = true,
                        _ => {}
                    }
                    stall.saw(&incoming);
                    incoming.store(&mut engine.envs[env]);
                }
                if let Some(warning) = stall.warning(Duration::from_secs(5)) {
                    ros_warn!(node, "{warning}");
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
                    for (e, message) in result.messages(|| Time::from_nanos(shell::now_ns() as i64)) {
                        publishers[e].publish(message)
                            .map_err(|e| anyhow!("publishing reward/intrinsic: {e:?}"))?;
                        pacer.tick().await;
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
