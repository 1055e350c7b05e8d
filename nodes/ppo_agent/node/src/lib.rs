//! The PPO agent node: `softmanip_ppo::Trainer` driving remote simulators over DDS.
//!
//! Each simulator namespace becomes a [`DdsEnv`](softmanip_bridge::dds_env::DdsEnv), an `Environment` whose `step` publishes the
//! command for the current step and waits for that step's outcome and the next state. The trainer
//! is the one `softmanip train` runs, so checkpoints, `config.json` and `metrics.jsonl` have the
//! same form, and with the simulator's reset seeds (`softmanip_seeds::reset_seed`) a
//! lockstep run reproduces an in-process run with the same seed step for step.
//!
//! A resumed run starts a fresh episode in every environment instead of replaying the interrupted
//! one (`ResumeEpisodes::Restart`): no real robot or other state source can replay actions and
//! give the same observations back, and a restarted simulator node starts at its first episode.
//!
//! With an intrinsic method the bonuses are, by default (`intrinsic_source: topic`), the ones the
//! intrinsic_reward node publishes on each namespace's `reward/intrinsic` (see
//! `softmanip_learning_bridge::remote_intrinsic`); `intrinsic_source: local` computes them in process
//! instead.

mod params;

pub use params::params;

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::Duration;

use anyhow::{anyhow, bail, Result};
use softmanip_msgs::topics;
use softmanip_msgs::{IntrinsicReward as IntrinsicRewardMsg, RosMessage};
use softmanip_ros::qos;
use softmanip_ros::{ros_drain, ros_drop_input, ros_error, ros_info};
use softmanip_run::{Method, Params, RunConfig};

use softmanip_bridge::dds_env::{connect, spawn_reader, LossCounter, Report};
use softmanip_learning_bridge::{start_trainer, RemoteBonuses};
use softmanip_ros::shell::{self, RosNode, RunParameters};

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
        let topic = node.resolve_in(ns, topics::INTRINSIC_REWARD.name())?;
        let subscription = node.subscription::<IntrinsicRewardMsg>(&topic, &qos::keep_all())?;
        ros_info!(
            node,
            "waiting for the intrinsic reward publisher on {topic}"
        );
        if tokio::time::timeout(timeout, node.wait_for_publisher(&topic))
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
    shell::run_node(args, "ppo_agent", params(), serve)
}

// One async task per node, as in ros2-client's examples: parameters, topics, then the select
// loop, read top to bottom (over ~100 lines on purpose; the engine it drives is a library).
async fn serve(mut node: RosNode) -> Result<()> {
    let run = RunParameters::read(&node)?;
    let (task, body, seed, namespaces) = (run.task, run.body, run.seed, run.envs);
    let method: Method = node.string("method")?.parse()?;
    let mut params = Params::load(run.params_file.as_deref(), &run.overrides)?;
    params.n_envs = namespaces.len();
    let resume = node.boolean("resume")?;
    let out = match node.string("out")? {
        named if !named.is_empty() => PathBuf::from(named),
        _ if resume => bail!("resume:=true needs the run folder to continue: set out"),
        _ => softmanip_ros::stamp::timestamped(
            std::path::Path::new("runs"),
            "ppo_agent",
            &softmanip_ros::stamp::current_stamp(),
        ),
    };
    let remote_bonuses = method.has_intrinsic() && node.string("intrinsic_source")? == "topic";
    if resume && remote_bonuses {
        // λ is the intrinsic node's; the run's config holds the λ it first used.
        let saved = RunConfig::load(&out)?;
        params.intrinsic.lambda_robot = saved.params.intrinsic.lambda_robot;
        params.intrinsic.lambda_object = saved.params.intrinsic.lambda_object;
    }
    params.validate()?;
    let config = RunConfig {
        task: task.clone(),
        body: body.clone(),
        method,
        seed,
        total_steps: node.uint("total_steps")?,
        params,
    };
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
    let remote = if remote_bonuses {
        Some(subscribe_bonuses(&mut node, &namespaces, timeout, &report_tx).await?)
    } else {
        None
    };
    drop(report_tx);
    ros_info!(
        node,
        "{} on {task} ({body}), seed {seed}, {} environment(s) {:?}, run folder {}",
        method.as_str(),
        envs.len(),
        namespaces,
        out.display()
    );

    let (done_tx, done_rx) = tokio::sync::oneshot::channel();
    let trainer_out = out.clone();
    let remote_stop = stop.clone();
    std::thread::Builder::new()
        .name("trainer".into())
        .spawn(move || {
            let result = (|| {
                tch::manual_seed(config.seed as i64);
                let bonuses = remote.map(|(topics, rx)| RemoteBonuses {
                    topics,
                    rx,
                    timeout,
                    stop: remote_stop,
                });
                let mut trainer = start_trainer(config, &trainer_out, envs, bonuses, resume)?;
                trainer.run(None, false)
            })();
            let _ = done_tx.send(result);
        })?;
    let shutdown = shell::shutdown_signal();
    tokio::pin!(shutdown);
    tokio::pin!(done_rx);
    let mut ticker = tokio::time::interval(Duration::from_millis(200));
    let mut interrupted = false;
    let result = loop {
        tokio::select! {
            r = &mut shutdown, if !interrupted => {
                r?;
                interrupted = true;
                ros_info!(node, "interrupted; stopping the trainer (the last checkpoint stays)");
                stop.store(true, Ordering::Relaxed);
            }
            Some((reason, detail)) = reports.recv() => ros_drop_input!(node, &reason, &detail),
            _ = ticker.tick() => { ros_drain!(node); }
            r = &mut done_rx => break r.map_err(|_| anyhow!("the trainer thread died"))?,
        }
    };
    match result {
        Ok(summary) => {
            ros_info!(
                node,
                "trained {} steps in {} updates ({} episodes, recent return {}); metrics in {}; {}",
                summary.global_step,
                summary.updates,
                summary.episodes,
                summary
                    .recent_return
                    .map_or("n/a".to_owned(), |r| format!("{r:.3}")),
                out.join(softmanip_run::METRICS_FILE).display(),
                node.counters.summary()
            );
            shell::linger().await;
            Ok(())
        }
        Err(_) if interrupted => Ok(()),
        Err(e) => {
            ros_error!(node, "{e:#}");
            Err(e)
        }
    }
}
