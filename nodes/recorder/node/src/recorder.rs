//! The recorder node: records every softmanip topic of a run into `bags/NAME` (MCAP, ros2
//! profile, metadata.yaml). Topics come from the `topics` parameter or, when it is empty, from
//! DDS discovery (every `rt/...` topic whose type is one of softmanip_msgs).
//!
//! Nothing is lost silently: the subscriptions are Reliable with KeepAll history, every sample
//! goes to the bag, and the node counts each publisher's samples by their RTPS sequence numbers,
//! so a sample the network or a writer lost before it reached us shows as a gap and is reported
//! (a warning at the end, per topic) instead of "no input dropped".

mod params;

pub use params::params;

use std::collections::{BTreeMap, HashSet};
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use futures::StreamExt;
use softmanip_msgs::topics;
use softmanip_msgs::{
    ActuatorCommand, IntrinsicReward, MarkerArray, MessageKind, ObjectState, RobotState,
    RosMessage, StepOutcome,
};
use softmanip_recorder::{BagWriter, OfferedQos, TopicId, TopicTally, WriterOptions};
use softmanip_ros::qos;
use softmanip_ros::ros2_client::{Gid, ParameterValue};
use softmanip_ros::{ros_drain, ros_drop_input, ros_info, ros_warn};
use tokio::sync::mpsc::UnboundedSender;

use softmanip_ros::shell::{self, RosNode};

/// One received sample, already serialised (re-encoding our types gives the wire bytes).
struct Sample {
    topic: TopicId,
    name: std::sync::Arc<str>,
    log_time_ns: u64,
    publish_time_ns: u64,
    /// The writer and its sequence number (absent for an undecodable sample).
    origin: Option<(Gid, i64)>,
    payload: Result<Vec<u8>, String>,
}

fn record<M: RosMessage + Send + Sync + 'static>(
    node: &mut RosNode,
    writer: &mut BagWriter,
    topic: &str,
    tx: UnboundedSender<Sample>,
) -> Result<()> {
    // Markers are transient-local (their world geometry is sent once): a transient-local reader
    // also gets what was published before it matched. Everything else: KeepAll, so nothing the
    // writers deliver is dropped here.
    let (offered, wanted) = if M::NAME == MarkerArray::NAME {
        (
            softmanip_bridge::markers::OFFERED_QOS,
            softmanip_bridge::markers::qos(),
        )
    } else {
        (OfferedQos::RCLCPP_DEFAULT, qos::keep_all())
    };
    let id = writer.add_topic_for::<M>(topic, &offered)?;
    let subscription = node.subscription::<M>(topic, &wanted)?;
    let name: std::sync::Arc<str> = topic.into();
    tokio::spawn(async move {
        let stream = subscription.async_stream();
        futures::pin_mut!(stream);
        while let Some(item) = stream.next().await {
            let log_time_ns = shell::now_ns();
            let sample = match item {
                Ok((message, info)) => Sample {
                    topic: id,
                    name: name.clone(),
                    origin: Some((info.publisher_gid(), info.sequence_number())),
                    log_time_ns,
                    publish_time_ns: info
                        .source_timestamp()
                        .map_or(log_time_ns, |t| t.to_nanos().max(0) as u64),
                    payload: message.to_cdr().map_err(|e| e.to_string()),
                },
                Err(e) => Sample {
                    topic: id,
                    name: name.clone(),
                    origin: None,
                    log_time_ns,
                    publish_time_ns: log_time_ns,
                    payload: Err(format!("undecodable sample: {e:?}")),
                },
            };
            if tx.send(sample).is_err() {
                break;
            }
        }
    });
    Ok(())
}

fn add(
    node: &mut RosNode,
    writer: &mut BagWriter,
    topic: &str,
    kind: MessageKind,
    tx: &UnboundedSender<Sample>,
) -> Result<()> {
    let tx = tx.clone();
    match kind {
        MessageKind::RobotState => record::<RobotState>(node, writer, topic, tx),
        MessageKind::ObjectState => record::<ObjectState>(node, writer, topic, tx),
        MessageKind::ActuatorCommand => record::<ActuatorCommand>(node, writer, topic, tx),
        MessageKind::IntrinsicReward => record::<IntrinsicReward>(node, writer, topic, tx),
        MessageKind::StepOutcome => record::<StepOutcome>(node, writer, topic, tx),
        MessageKind::MarkerArray => record::<MarkerArray>(node, writer, topic, tx),
    }
}

/// `softmanip node recorder --ros-args ...`
pub fn run(args: &[String]) -> Result<()> {
    shell::run_node(args, "recorder", params(), serve)
}

// One async task per node, as in ros2-client's examples: parameters, topics, then the select
// loop, read top to bottom (over ~100 lines on purpose; the engine it drives is a library).
async fn serve(mut node: RosNode) -> Result<()> {
    let bag = match node.string("bag")? {
        named if !named.is_empty() => named,
        _ => softmanip_ros::stamp::timestamped(
            std::path::Path::new("bags"),
            "rosbag2",
            &softmanip_ros::stamp::current_stamp(),
        )
        .display()
        .to_string(),
    };
    let flush_period = Duration::from_secs_f64(node.double("flush_period_s")?.max(0.01));
    let idle = node.double("idle_timeout_s")?;
    let mut writer = BagWriter::create(&bag, WriterOptions::default())?;
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
    let mut recorded: HashSet<String> = HashSet::new();
    let listed = node.strings("topics")?;
    let discover = listed.is_empty();
    for topic in &listed {
        let resolved = node.resolve(topic)?;
        let kind = topics::kind_of(&resolved)
            .ok_or_else(|| anyhow!("topic {resolved}: not a softmanip topic name (robot/state, object/state, robot/command, agent/policy_action, reward/intrinsic, step/outcome, robot/markers)"))?;
        add(&mut node, &mut writer, &resolved, kind, &tx)?;
        recorded.insert(resolved);
    }
    ros_info!(
        node,
        "recording into {bag}: {}",
        if discover {
            "discovering topics".to_owned()
        } else {
            format!("{recorded:?}")
        }
    );
    let participant = node.participant();
    let shutdown = shell::shutdown_signal();
    tokio::pin!(shutdown);
    let mut flush = tokio::time::interval(flush_period);
    let mut scan = tokio::time::interval(Duration::from_millis(250));
    let mut last_message: Option<Instant> = None;
    let mut since_flush = 0u64;
    let mut tallies: BTreeMap<std::sync::Arc<str>, TopicTally<Gid>> = BTreeMap::new();
    loop {
        tokio::select! {
            r = &mut shutdown => { r?; ros_info!(node, "interrupted"); break; }
            _ = flush.tick() => {
                if since_flush > 0 {
                    writer.flush()?;
                    since_flush = 0;
                }
                if ros_drain!(node).iter().any(|(n, v)| n == "stop" && *v == ParameterValue::Boolean(true)) {
                    ros_info!(node, "told to stop");
                    break;
                }
                if idle > 0.0 && last_message.is_some_and(|t| t.elapsed().as_secs_f64() > idle) {
                    ros_info!(node, "no message for {idle} s");
                    break;
                }
            }
            _ = scan.tick(), if discover => {
                for topic in participant.discovered_topics() {
                    let dds_name = topic.topic_name().clone();
                    let Some(ros_name) = dds_name.strip_prefix("rt") else { continue };
                    if recorded.contains(ros_name) {
                        continue;
                    }
                    if let Some(kind) = MessageKind::from_dds_type(topic.type_name()) {
                        add(&mut node, &mut writer, ros_name, kind, &tx)?;
                        ros_info!(node, "recording {ros_name} ({kind})");
                        recorded.insert(ros_name.to_owned());
                    }
                }
            }
            sample = rx.recv() => {
                let Some(sample) = sample else { break };
                if let Some((gid, sequence)) = sample.origin {
                    tallies.entry(sample.name.clone()).or_default().see(gid, sequence);
                }
                match sample.payload {
                    Ok(payload) => {
                        writer.write(sample.topic, sample.log_time_ns, sample.publish_time_ns, &payload)?;
                        since_flush += 1;
                        last_message = Some(Instant::now());
                    }
                    Err(why) => ros_drop_input!(node, "bad sample", &why),
                }
            }
        }
    }
    let info = writer.finish()?;
    let received: u64 = tallies.values().map(|t| t.received).sum();
    let missing: Vec<String> = tallies
        .iter()
        .filter(|(_, t)| t.missing > 0)
        .map(|(topic, t)| format!("{topic}: {} of {}", t.missing, t.missing + t.received))
        .collect();
    ros_info!(
        node,
        "wrote {} messages on {} topics to {bag} ({received} received from {} writers); {}",
        info.message_count,
        info.topics.len(),
        tallies.values().map(TopicTally::writers).sum::<usize>(),
        node.counters.summary()
    );
    if received == 0 {
        ros_warn!(node, "received nothing");
    } else if missing.is_empty() {
        ros_info!(
            node,
            "no gaps in any writer's sequence numbers: every published sample was recorded"
        );
    } else {
        ros_warn!(
            node,
            "samples published but never received (gaps in the writers' sequence numbers), so not in the bag: {}",
            missing.join(", ")
        );
    }
    shell::linger().await;
    Ok(())
}
