//! The recorder node: records every softmanip topic of a run into `bags/NAME` (MCAP, ros2
//! profile, metadata.yaml). Topics come from the `topics` parameter or, when it is empty, from
//! DDS discovery (every `rt/...` topic whose type is one of softmanip_msgs).

use std::collections::HashSet;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Result};
use futures::StreamExt;
use softmanip_msgs::{
    ActuatorCommand, IntrinsicReward, MarkerArray, MessageKind, ObjectState, RobotState,
    RosMessage, StepOutcome,
};
use softmanip_recorder::{BagWriter, OfferedQos, TopicId, WriterOptions};
use softmanip_ros::qos;
use softmanip_ros::ros2_client::ParameterValue;
use tokio::sync::mpsc::UnboundedSender;

use crate::common::{self, ParamDecl, RosNode};

pub fn params() -> Vec<ParamDecl> {
    use ParameterValue::*;
    vec![
        ParamDecl::fixed("bag", String("bags/run".into()), "bag directory to create"),
        ParamDecl::fixed(
            "topics",
            StringArray(vec![]),
            "topics to record (relative names resolve in the node's namespace); empty: discover",
        ),
        ParamDecl::fixed(
            "flush_period_s",
            Double(1.0),
            "close the open chunk this often",
        )
        .checked(common::non_negative_double),
        ParamDecl::fixed(
            "idle_timeout_s",
            Double(0.0),
            "finish after this long without a message, once one arrived (0: never)",
        )
        .checked(common::non_negative_double),
        ParamDecl::fixed(
            "stop",
            Boolean(false),
            "set true to finish the bag and exit",
        )
        .dynamic(),
    ]
}

/// One received sample, already serialised (re-encoding our types gives the wire bytes).
struct Sample {
    topic: TopicId,
    log_time_ns: u64,
    publish_time_ns: u64,
    payload: Result<Vec<u8>, String>,
}

fn record<M: RosMessage + Send + Sync + 'static>(
    node: &mut RosNode,
    writer: &mut BagWriter,
    topic: &str,
    tx: UnboundedSender<Sample>,
) -> Result<()> {
    // Markers are transient-local (their world geometry is sent once): a transient-local reader
    // also gets what was published before it matched.
    let (offered, wanted) = if M::NAME == MarkerArray::NAME {
        (crate::markers::OFFERED_QOS, crate::markers::qos())
    } else {
        (OfferedQos::RCLCPP_DEFAULT, qos::rclcpp_default())
    };
    let id = writer.add_topic_for::<M>(topic, &offered)?;
    let subscription = node.subscription::<M>(topic, &wanted)?;
    tokio::spawn(async move {
        let stream = subscription.async_stream();
        futures::pin_mut!(stream);
        while let Some(item) = stream.next().await {
            let log_time_ns = common::now_ns();
            let sample = match item {
                Ok((message, info)) => Sample {
                    topic: id,
                    log_time_ns,
                    publish_time_ns: info
                        .source_timestamp()
                        .map_or(log_time_ns, |t| t.to_nanos().max(0) as u64),
                    payload: message.to_cdr().map_err(|e| e.to_string()),
                },
                Err(e) => Sample {
                    topic: id,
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

/// The softmanip type a topic of a run carries, from its last two name tokens.
pub fn kind_by_name(topic: &str) -> Option<MessageKind> {
    let mut tokens = topic.rsplit('/');
    let last = tokens.next()?;
    let parent = tokens.next().unwrap_or("");
    Some(match (parent, last) {
        ("robot", "state") => MessageKind::RobotState,
        ("object", "state") => MessageKind::ObjectState,
        ("robot", "command") => MessageKind::ActuatorCommand,
        ("reward", "intrinsic") => MessageKind::IntrinsicReward,
        ("step", "outcome") => MessageKind::StepOutcome,
        ("robot", "markers") => MessageKind::MarkerArray,
        _ => return None,
    })
}

/// `pkg::msg::dds_::Name_` → the softmanip kind, for discovered topics.
fn kind_by_dds_type(dds_type: &str) -> Option<MessageKind> {
    MessageKind::ALL
        .into_iter()
        .find(|kind| match kind.type_name().rsplit_once("/msg/") {
            Some((pkg, name)) => dds_type == format!("{pkg}::msg::dds_::{name}_"),
            None => false,
        })
}

/// `softmanip node recorder --ros-args ...`
pub fn run(args: &[String]) -> Result<()> {
    common::runtime()?.block_on(serve(args))
}

async fn serve(args: &[String]) -> Result<()> {
    let started = RosNode::start(args, "/", "recorder", params())?;
    if !started.own_args.is_empty() {
        bail!("recorder: unexpected arguments {:?}", started.own_args);
    }
    let mut node = started.node;
    let bag = node.string("bag")?;
    let flush_period = Duration::from_secs_f64(node.double("flush_period_s")?.max(0.01));
    let idle = node.double("idle_timeout_s")?;
    let mut writer = BagWriter::create(&bag, WriterOptions::default())?;
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
    let mut recorded: HashSet<String> = HashSet::new();
    let listed = node.strings("topics")?;
    let discover = listed.is_empty();
    for topic in &listed {
        let resolved = node.resolve(topic)?;
        let kind = kind_by_name(&resolved)
            .ok_or_else(|| anyhow!("topic {resolved}: not a softmanip topic name (robot/state, object/state, robot/command, reward/intrinsic, step/outcome, robot/markers)"))?;
        add(&mut node, &mut writer, &resolved, kind, &tx)?;
        recorded.insert(resolved);
    }
    node.info(&format!(
        "recording into {bag}: {}",
        if discover {
            "discovering topics".to_owned()
        } else {
            format!("{recorded:?}")
        }
    ));
    let participant = node.participant();
    let shutdown = common::shutdown_signal();
    tokio::pin!(shutdown);
    let mut flush = tokio::time::interval(flush_period);
    let mut scan = tokio::time::interval(Duration::from_millis(250));
    let mut last_message: Option<Instant> = None;
    let mut since_flush = 0u64;
    loop {
        tokio::select! {
            r = &mut shutdown => { r?; node.info("interrupted"); break; }
            _ = flush.tick() => {
                if since_flush > 0 {
                    writer.flush()?;
                    since_flush = 0;
                }
                if node.drain().iter().any(|(n, v)| n == "stop" && *v == ParameterValue::Boolean(true)) {
                    node.info("told to stop");
                    break;
                }
                if idle > 0.0 && last_message.is_some_and(|t| t.elapsed().as_secs_f64() > idle) {
                    node.info(&format!("no message for {idle} s"));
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
                    if let Some(kind) = kind_by_dds_type(topic.type_name()) {
                        add(&mut node, &mut writer, ros_name, kind, &tx)?;
                        node.info(&format!("recording {ros_name} ({kind})"));
                        recorded.insert(ros_name.to_owned());
                    }
                }
            }
            sample = rx.recv() => {
                let Some(sample) = sample else { break };
                match sample.payload {
                    Ok(payload) => {
                        writer.write(sample.topic, sample.log_time_ns, sample.publish_time_ns, &payload)?;
                        since_flush += 1;
                        last_message = Some(Instant::now());
                    }
                    Err(why) => node.drop_input("bad sample", &why),
                }
            }
        }
    }
    let info = writer.finish()?;
    node.info(&format!(
        "wrote {} messages on {} topics to {bag}; {}",
        info.message_count,
        info.topics.len(),
        node.counters.summary()
    ));
    common::linger().await;
    Ok(())
}
