//! Every topic of the suite, declared once: its name, relative so that namespaces (one per
//! environment) and `--ros-args -r` remapping apply, beside the message type it carries. Nodes,
//! the bridge, the recorder and the tools take names from here, so a publisher and its
//! subscribers cannot disagree on a name or a type.

use std::marker::PhantomData;

use crate::{
    ActuatorCommand, IntrinsicReward, MarkerArray, MessageKind, ObjectState, RobotState,
    StepOutcome,
};

/// A topic name that carries messages of type `M`.
pub struct Topic<M> {
    name: &'static str,
    message: PhantomData<fn() -> M>,
}

impl<M> Topic<M> {
    const fn new(name: &'static str) -> Self {
        Topic {
            name,
            message: PhantomData,
        }
    }

    /// The relative name, e.g. `robot/state`.
    pub const fn name(&self) -> &'static str {
        self.name
    }

    /// Whether `topic` (absolute or relative, in any namespace) is this topic.
    pub fn matches(&self, topic: &str) -> bool {
        topic == self.name
            || topic
                .strip_suffix(self.name)
                .is_some_and(|ns| ns.ends_with('/'))
    }
}

impl<M> Clone for Topic<M> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<M> Copy for Topic<M> {}

/// The robot's voxel state, published by the state source after each reset and step.
pub const ROBOT_STATE: Topic<RobotState> = Topic::new("robot/state");
/// The manipulated object's state, published with each robot state.
pub const OBJECT_STATE: Topic<ObjectState> = Topic::new("object/state");
/// The reward and episode end of each step, where the state source computes them.
pub const STEP_OUTCOME: Topic<StepOutcome> = Topic::new("step/outcome");
/// The actuator targets the agent sends for the next step.
pub const ROBOT_COMMAND: Topic<ActuatorCommand> = Topic::new("robot/command");
/// The policy's raw samples beside each command (before clipping), for modules that learn from
/// actions.
pub const POLICY_ACTION: Topic<ActuatorCommand> = Topic::new("agent/policy_action");
/// The intrinsic-reward node's bonus for each step.
pub const INTRINSIC_REWARD: Topic<IntrinsicReward> = Topic::new("reward/intrinsic");
/// The robot and world as RViz / Foxglove markers.
pub const ROBOT_MARKERS: Topic<MarkerArray> = Topic::new("robot/markers");

/// The namespace of one of the suite's topics (`/env0/robot/state` → `/env0`, `/robot/state` →
/// ``): the environment it belongs to.
pub fn namespace_of(topic: &str) -> &str {
    let mut cut = topic.trim_end_matches('/');
    for _ in 0..2 {
        cut = cut.rsplit_once('/').map_or("", |(head, _)| head);
    }
    cut
}

/// The type a topic of a run carries: which of the suite's topics it is, in any namespace (for
/// the recorder's `topics` parameter, which names topics without types).
pub fn kind_of(topic: &str) -> Option<MessageKind> {
    [
        (ROBOT_STATE.matches(topic), MessageKind::RobotState),
        (OBJECT_STATE.matches(topic), MessageKind::ObjectState),
        (ROBOT_COMMAND.matches(topic), MessageKind::ActuatorCommand),
        // The agent's raw policy samples, for replaying action-based intrinsic rewards.
        (POLICY_ACTION.matches(topic), MessageKind::ActuatorCommand),
        (
            INTRINSIC_REWARD.matches(topic),
            MessageKind::IntrinsicReward,
        ),
        (STEP_OUTCOME.matches(topic), MessageKind::StepOutcome),
        (ROBOT_MARKERS.matches(topic), MessageKind::MarkerArray),
    ]
    .into_iter()
    .find_map(|(matches, kind)| matches.then_some(kind))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_topic_matches_itself_in_any_namespace_and_nothing_else() {
        assert!(ROBOT_STATE.matches("robot/state"));
        assert!(ROBOT_STATE.matches("/robot/state"));
        assert!(ROBOT_STATE.matches("/env3/robot/state"));
        assert!(!ROBOT_STATE.matches("/env3/myrobot/state"));
        assert!(!ROBOT_STATE.matches("/robot/state/x"));
        assert!(!OBJECT_STATE.matches("/robot/state"));
    }

    #[test]
    fn listed_topics_are_known_by_their_last_two_names() {
        for (topic, kind) in [
            ("/env0/robot/state", MessageKind::RobotState),
            ("/robot/command", MessageKind::ActuatorCommand),
            ("/env1/agent/policy_action", MessageKind::ActuatorCommand),
            ("/reward/intrinsic", MessageKind::IntrinsicReward),
        ] {
            assert_eq!(kind_of(topic), Some(kind), "{topic}");
        }
        assert_eq!(kind_of("/robot/policy_action"), None);
        assert_eq!(kind_of("/chatter"), None);
    }

    #[test]
    fn a_topic_s_namespace_is_what_precedes_its_two_names() {
        assert_eq!(namespace_of("/env0/robot/state"), "/env0");
        assert_eq!(namespace_of("/a/b/reward/intrinsic"), "/a/b");
        assert_eq!(namespace_of("/robot/state"), "");
        assert_eq!(namespace_of("robot/state"), "");
    }
}
