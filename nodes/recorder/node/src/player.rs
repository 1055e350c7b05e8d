//! `softmanip bag play`: publishes a bag's topics again, at the recorded pace, as fast as DDS
//! delivers without loss, or in lockstep with a live agent.

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Result};
use clap::Args;
use futures::StreamExt;
use softmanip_msgs::topics;
use softmanip_msgs::{
    ActuatorCommand, IntrinsicReward, MarkerArray, MessageKind, ObjectState, RobotState,
    StepOutcome,
};
use softmanip_recorder::{Bag, BagMessage, Pacer};
use softmanip_ros::qos;
use softmanip_ros::ros2_client::Publisher;
use softmanip_ros::{ros_drop_input, ros_info, ros_warn};

use softmanip_ros::shell::{self, RosNode};

#[derive(Debug, Clone, Args)]
pub struct PlayArgs {
    /// The bag directory or its .mcap file.
    pub bag: PathBuf,
    /// Speed relative to the recorded pace (2.0 = twice as fast).
    #[arg(long, default_value_t = 1.0, value_parser = shell::parse_rate)]
    pub rate: f64,
    /// As fast as possible, paced at --per-ms messages per millisecond so RustDDS drops none.
    #[arg(long, conflicts_with = "lockstep")]
    pub fast: bool,
    /// Stand in for the simulator: replay states and outcomes, and after each step wait for the
    /// live agent's command (recorded commands are not replayed).
    #[arg(long)]
    pub lockstep: bool,
    /// Burst pacing for --fast and --lockstep.
    #[arg(long, default_value_t = 10)]
    pub per_ms: usize,
    /// Only these topics (default: all).
    #[arg(long = "topic")]
    pub topics: Vec<String>,
    /// Wait at most this long in all (0 to 86400 s) for a subscriber on every topic before
    /// playing.
    #[arg(long, default_value_t = 5.0, value_parser = shell::parse_seconds)]
    pub wait_s: f64,
    /// Node name, namespace and topic remaps: `--ros-args -r /robot/state:=/replay/robot/state`.
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    pub ros_args: Vec<String>,
}

enum AnyPublisher {
    Robot(Publisher<RobotState>),
    Object(Publisher<ObjectState>),
    Command(Publisher<ActuatorCommand>),
    Reward(Publisher<IntrinsicReward>),
    Outcome(Publisher<StepOutcome>),
    Markers(Publisher<MarkerArray>),
}

impl AnyPublisher {
    fn new(node: &mut RosNode, topic: &str, kind: MessageKind) -> Result<Self> {
        let q = qos::writer();
        Ok(match kind {
            MessageKind::RobotState => AnyPublisher::Robot(node.publisher(topic, &q)?),
            MessageKind::ObjectState => AnyPublisher::Object(node.publisher(topic, &q)?),
            MessageKind::ActuatorCommand => AnyPublisher::Command(node.publisher(topic, &q)?),
            MessageKind::IntrinsicReward => AnyPublisher::Reward(node.publisher(topic, &q)?),
            MessageKind::StepOutcome => AnyPublisher::Outcome(node.publisher(topic, &q)?),
            MessageKind::MarkerArray => {
                AnyPublisher::Markers(node.publisher(topic, &softmanip_bridge::markers::qos())?)
            }
        })
    }

    fn publish(&self, m: &BagMessage) -> Result<()> {
        let failed = |e: String| anyhow!("publishing {}: {e}", m.topic);
        match self {
            AnyPublisher::Robot(p) => p.publish(m.decode()?).map_err(|e| failed(format!("{e:?}"))),
            AnyPublisher::Object(p) => p.publish(m.decode()?).map_err(|e| failed(format!("{e:?}"))),
            AnyPublisher::Command(p) => {
                p.publish(m.decode()?).map_err(|e| failed(format!("{e:?}")))
            }
            AnyPublisher::Reward(p) => p.publish(m.decode()?).map_err(|e| failed(format!("{e:?}"))),
            AnyPublisher::Outcome(p) => {
                p.publish(m.decode()?).map_err(|e| failed(format!("{e:?}")))
            }
            AnyPublisher::Markers(p) => {
                p.publish(m.decode()?).map_err(|e| failed(format!("{e:?}")))
            }
        }
    }
}

pub fn run_bag_play(args: PlayArgs) -> Result<()> {
    shell::runtime()?.block_on(play(args))
}

// One async task per node, as in ros2-client's examples: parameters, topics, then the select
// loop, read top to bottom (over ~100 lines on purpose; the engine it drives is a library).
async fn play(args: PlayArgs) -> Result<()> {
    let mut ros_args = args.ros_args.clone();
    if !ros_args.is_empty() && ros_args[0] != "--ros-args" {
        bail!("bag play: unexpected arguments {ros_args:?} (ROS arguments go after --ros-args)");
    }
    if ros_args.is_empty() {
        ros_args.push("--ros-args".into());
    }
    let started = RosNode::start(&ros_args, "/", "player", Vec::new())?;
    let mut node = started.node;
    let bag = Bag::open(&args.bag)?;
    let messages: Vec<BagMessage> = bag
        .messages()
        .filter(|m| {
            let m = match m {
                Ok(m) => m,
                Err(_) => return true,
            };
            (args.topics.is_empty() || args.topics.iter().any(|t| **t == *m.topic))
                && !(args.lockstep && kind_of(m) == Some(MessageKind::ActuatorCommand))
        })
        .collect::<Result<_, _>>()?;
    let mut publishers: HashMap<String, AnyPublisher> = HashMap::new();
    let mut targets = Vec::new();
    for m in &messages {
        if publishers.contains_key(&*m.topic) {
            continue;
        }
        let kind = kind_of(m).ok_or_else(|| {
            anyhow!(
                "topic {}: type {} is not a softmanip message",
                m.topic,
                m.type_name
            )
        })?;
        let target = node.resolve(&m.topic)?;
        targets.push(target.clone());
        publishers.insert(
            m.topic.to_string(),
            AnyPublisher::new(&mut node, &target, kind)?,
        );
    }
    let waits = targets.iter().map(|t| node.wait_for_subscription(t));
    if !wait_all_within(Duration::from_secs_f64(args.wait_s), waits).await {
        let unheard: Vec<&str> = targets
            .iter()
            .filter(|t| node.subscription_count(t) == 0)
            .map(String::as_str)
            .collect();
        if !unheard.is_empty() {
            ros_warn!(
                node,
                "no subscriber after {} s on {}: playing anyway (--wait-s waits longer)",
                args.wait_s,
                unheard.join(", ")
            );
        }
    }
    // Lockstep: one command subscription per namespace that has robot states.
    let mut commands = HashMap::new();
    if args.lockstep {
        for topic in publishers.keys() {
            if topics::ROBOT_STATE.matches(topic) {
                let ns = topics::namespace_of(topic).to_owned();
                let name = node.resolve(&format!("{ns}/{}", topics::ROBOT_COMMAND.name()))?;
                commands.insert(
                    ns,
                    node.subscription::<ActuatorCommand>(&name, &qos::keep_all())?,
                );
            }
        }
    }
    ros_info!(
        node,
        "playing {} messages on {} topics from {}{}",
        messages.len(),
        publishers.len(),
        args.bag.display(),
        if args.lockstep {
            " in lockstep"
        } else if args.fast {
            " as fast as possible"
        } else {
            ""
        }
    );
    let started_at = Instant::now();
    let mut pacer = Pacer::new(args.rate);
    let mut burst = shell::BurstPacer::new(args.per_ms);
    let mut last_state_step: HashMap<String, u64> = HashMap::new();
    for m in &messages {
        if args.lockstep && kind_of(m) == Some(MessageKind::RobotState) {
            let state: RobotState = m.decode()?;
            let ns = topics::namespace_of(&m.topic).to_owned();
            if let Some(&previous) = last_state_step.get(&ns) {
                if previous != state.step {
                    wait_command(&node, &commands, &ns, previous).await;
                }
            }
            last_state_step.insert(ns, state.step);
        }
        if args.fast || args.lockstep {
            burst.tick().await;
        } else {
            let delay = pacer.delay_until_due(m.log_time_ns, Instant::now());
            if !delay.is_zero() {
                tokio::time::sleep(delay).await;
            }
        }
        publishers[&*m.topic].publish(m)?;
    }
    ros_info!(
        node,
        "played {} messages in {:.2} s",
        messages.len(),
        started_at.elapsed().as_secs_f64()
    );
    // A sample lost on the wire is repaired only after the reader answers the writer's next
    // heartbeat (every 100 ms in RustDDS while unacknowledged), and the repair dies with this
    // process. ros2-client does not expose the writer's acknowledgement wait (rosbag2's
    // `--wait-for-all-acked`), so the player stays for several heartbeat rounds: a busy machine
    // lost the last sample of a fast replay with the nodes' usual 300 ms.
    tokio::time::sleep(REPAIR_GRACE).await;
    Ok(())
}

/// How long the player stays after its last sample so readers can still ask for repairs.
const REPAIR_GRACE: Duration = Duration::from_millis(1500);

/// Waits for every future, all together, and for no longer than `limit` in all: one deadline
/// shared by every topic, not `limit` per topic.
async fn wait_all_within<F: std::future::Future<Output = ()>>(
    limit: Duration,
    waits: impl IntoIterator<Item = F>,
) -> bool {
    tokio::time::timeout(limit, futures::future::join_all(waits))
        .await
        .is_ok()
}

fn kind_of(m: &BagMessage) -> Option<MessageKind> {
    MessageKind::from_type_name(&m.type_name)
}

async fn wait_command(
    node: &RosNode,
    commands: &HashMap<String, softmanip_ros::ros2_client::Subscription<ActuatorCommand>>,
    ns: &str,
    step: u64,
) {
    let Some(subscription) = commands.get(ns) else {
        return;
    };
    let stream = subscription.async_stream();
    futures::pin_mut!(stream);
    let wait = async {
        while let Some(item) = stream.next().await {
            if matches!(item, Ok((ref c, _)) if c.step >= step) {
                return;
            }
        }
    };
    if tokio::time::timeout(Duration::from_secs(10), wait)
        .await
        .is_err()
    {
        ros_drop_input!(
            node,
            "missing command",
            &format!("no command for step {step} in {ns} within 10 s"),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn the_subscriber_wait_is_one_deadline_for_all_topics() {
        // Each topic's wait ends only once all five are waiting: that finishes when the waits
        // run together under one deadline, and never when they run one after another.
        let all_waiting = std::sync::Arc::new(tokio::sync::Barrier::new(5));
        let waits = (0..5).map(|_| {
            let all_waiting = all_waiting.clone();
            async move {
                all_waiting.wait().await;
            }
        });
        assert!(wait_all_within(Duration::from_secs(60), waits).await);

        let never = (0..3).map(|_| std::future::pending::<()>());
        assert!(!wait_all_within(Duration::from_millis(1), never).await);
    }

    #[test]
    fn duration_and_rate_flags_refuse_what_would_panic_or_mislead() {
        for bad in ["inf", "-inf", "NaN", "-1", "1e300", "86401", "abc", ""] {
            assert!(shell::parse_seconds(bad).is_err(), "{bad}");
        }
        assert_eq!(shell::parse_seconds("0"), Ok(0.0));
        assert_eq!(shell::parse_seconds("2.5"), Ok(2.5));
        for bad in ["0", "-2", "inf", "NaN"] {
            assert!(shell::parse_rate(bad).is_err(), "{bad}");
        }
        assert_eq!(shell::parse_rate("2"), Ok(2.0));
    }
}
