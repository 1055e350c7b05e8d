//! Deterministic sample runs shared by the recorder's tests.

use softmanip_msgs::{
    ActuatorCommand, Header, IntrinsicReward, ObjectState, RobotState, RosMessage, StepOutcome,
    Time,
};
use softmanip_recorder::{BagMessage, BagWriter, OfferedQos, TopicId};

pub const ROBOT: &str = "/robot/state";
pub const OBJECT: &str = "/object/state";
pub const COMMAND: &str = "/robot/command";
pub const REWARD: &str = "/reward/intrinsic";
pub const OUTCOME: &str = "/step/outcome";

/// Log time of step 0; steps are 10 ms apart, topics 1 µs apart within a step.
pub const T0: u64 = 1_700_000_000_000_000_000;

pub fn log_time(step: u64, topic_index: u64) -> u64 {
    T0 + step * 10_000_000 + topic_index * 1_000
}

/// Values that differ per step and per entry and are exact in JSON and in every reader.
fn value(step: u64, salt: u64, i: usize) -> f64 {
    (step as f64) * 0.25 + (salt as f64) * 1000.0 + (i as f64) * 0.5 - 3.125
}

pub fn header(step: u64) -> Header {
    Header::new(Time::from_nanos(step as i64 * 10_000_000), "world")
}

pub fn robot_state(step: u64) -> RobotState {
    let points = 3 + (step % 3) as usize;
    RobotState {
        header: header(step),
        step,
        episode: (step / 7) as u32,
        point_positions: (0..2 * points).map(|i| value(step, 1, i)).collect(),
        point_velocities: (0..2 * points).map(|i| value(step, 2, i)).collect(),
        center_of_mass: [value(step, 3, 0), value(step, 3, 1)],
        center_of_mass_velocity: [value(step, 4, 0), value(step, 4, 1)],
        features: (0..5).map(|i| value(step, 5, i)).collect(),
        episode_end: false,
    }
}

pub fn object_state(step: u64) -> ObjectState {
    ObjectState {
        header: header(step),
        step,
        episode: (step / 7) as u32,
        point_positions: (0..8).map(|i| value(step, 6, i)).collect(),
        point_velocities: (0..8).map(|i| value(step, 7, i)).collect(),
        center_of_mass: [value(step, 8, 0), value(step, 8, 1)],
        center_of_mass_velocity: [value(step, 9, 0), value(step, 9, 1)],
        orientation: value(step, 10, 0),
        angular_velocity: value(step, 11, 0),
        features: (0..4).map(|i| value(step, 12, i)).collect(),
        episode_end: false,
    }
}

pub fn actuator_command(step: u64) -> ActuatorCommand {
    ActuatorCommand {
        header: header(step),
        step,
        targets: (0..4).map(|i| value(step, 13, i)).collect(),
    }
}

pub fn intrinsic_reward(step: u64) -> IntrinsicReward {
    IntrinsicReward {
        header: header(step),
        step,
        ir: value(step, 14, 0),
        io: value(step, 14, 1),
        lambda_robot: 0.5,
        lambda_object: 2.0,
        total: 0.5 * value(step, 14, 0) + 2.0 * value(step, 14, 1),
    }
}

pub fn step_outcome(step: u64) -> StepOutcome {
    StepOutcome {
        header: header(step),
        step,
        episode: (step / 7) as u32,
        reward: value(step, 15, 0),
        terminated: step % 7 == 6,
        truncated: step % 11 == 10,
        success: step % 5 == 4,
        unstable: step % 13 == 12,
    }
}

pub struct Topics {
    pub robot: TopicId,
    pub object: TopicId,
    pub command: TopicId,
    pub reward: TopicId,
    pub outcome: TopicId,
}

pub fn add_topics(writer: &mut BagWriter) -> Topics {
    let qos = OfferedQos::RCLCPP_DEFAULT;
    Topics {
        robot: writer.add_topic_for::<RobotState>(ROBOT, &qos).unwrap(),
        object: writer.add_topic_for::<ObjectState>(OBJECT, &qos).unwrap(),
        command: writer
            .add_topic_for::<ActuatorCommand>(COMMAND, &qos)
            .unwrap(),
        reward: writer
            .add_topic_for::<IntrinsicReward>(REWARD, &qos)
            .unwrap(),
        outcome: writer.add_topic_for::<StepOutcome>(OUTCOME, &qos).unwrap(),
    }
}

/// Writes the five messages of one step.
pub fn write_step(writer: &mut BagWriter, topics: &Topics, step: u64) {
    let publish = step * 10_000_000;
    writer
        .write_message(topics.robot, log_time(step, 0), publish, &robot_state(step))
        .unwrap();
    writer
        .write_message(
            topics.object,
            log_time(step, 1),
            publish,
            &object_state(step),
        )
        .unwrap();
    writer
        .write_message(
            topics.command,
            log_time(step, 2),
            publish,
            &actuator_command(step),
        )
        .unwrap();
    writer
        .write_message(
            topics.reward,
            log_time(step, 3),
            publish,
            &intrinsic_reward(step),
        )
        .unwrap();
    writer
        .write_message(
            topics.outcome,
            log_time(step, 4),
            publish,
            &step_outcome(step),
        )
        .unwrap();
}

/// The message written as the `index`-th of a run (5 per step, in topic order).
pub fn expected_payload(index: u64) -> (&'static str, Vec<u8>) {
    let step = index / 5;
    match index % 5 {
        0 => (ROBOT, robot_state(step).to_cdr().unwrap()),
        1 => (OBJECT, object_state(step).to_cdr().unwrap()),
        2 => (COMMAND, actuator_command(step).to_cdr().unwrap()),
        3 => (REWARD, intrinsic_reward(step).to_cdr().unwrap()),
        _ => (OUTCOME, step_outcome(step).to_cdr().unwrap()),
    }
}

/// The decoded value of the `index`-th message as JSON, for the Python peers.
pub fn expected_json(index: u64) -> serde_json::Value {
    let step = index / 5;
    match index % 5 {
        0 => serde_json::to_value(robot_state(step)),
        1 => serde_json::to_value(object_state(step)),
        2 => serde_json::to_value(actuator_command(step)),
        3 => serde_json::to_value(intrinsic_reward(step)),
        _ => serde_json::to_value(step_outcome(step)),
    }
    .unwrap()
}

/// Checks that a message read back is the `index`-th one written.
pub fn assert_is_message(message: &BagMessage, index: u64) {
    let (topic, payload) = expected_payload(index);
    assert_eq!(&*message.topic, topic, "message {index}");
    assert_eq!(message.data, payload, "message {index} payload");
    assert_eq!(message.log_time_ns, log_time(index / 5, index % 5));
    assert_eq!(
        message.sequence as u64,
        index / 5,
        "message {index} sequence"
    );
}

pub fn scratch_dir(name: &str) -> std::path::PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
