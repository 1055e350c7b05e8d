//! Writing, reading, `info`, and recovering bags, including a recorder killed with SIGKILL.

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use super::support::*;
use softmanip_msgs::{ActuatorCommand, IntrinsicReward, ObjectState, RobotState, StepOutcome};
use softmanip_recorder::{
    recover, Bag, BagError, BagMessage, BagWriter, ChunkCompression, OfferedQos, WriterOptions,
};

fn small_chunks() -> WriterOptions {
    WriterOptions {
        chunk_size: 4 * 1024,
        ..WriterOptions::default()
    }
}

fn write_run(bag_dir: &Path, steps: u64, options: WriterOptions) -> softmanip_recorder::BagInfo {
    let mut writer = BagWriter::create(bag_dir, options).unwrap();
    let topics = add_topics(&mut writer);
    for step in 0..steps {
        write_step(&mut writer, &topics, step);
    }
    writer.finish().unwrap()
}

/// Reads every message; returns them and the error that ended the read, if any.
fn read_all(bag: &Bag) -> (Vec<BagMessage>, Option<BagError>) {
    let mut messages = Vec::new();
    for item in bag.messages() {
        match item {
            Ok(message) => messages.push(message),
            Err(err) => return (messages, Some(err)),
        }
    }
    (messages, None)
}

#[test]
fn writes_and_reads_every_message_type() {
    let bag_dir = scratch_dir("roundtrip").join("run");
    let written = write_run(&bag_dir, 40, WriterOptions::default());
    assert!(bag_dir.join("run_0.mcap").is_file());

    let bag = Bag::open(&bag_dir).unwrap();
    assert!(bag.is_complete());
    let info = bag.info().unwrap();
    assert_eq!(info, written);
    assert_eq!(info.message_count, 200);
    assert_eq!(info.compression, ["zstd"]);
    assert_eq!(info.start_time_ns, log_time(0, 0));
    assert_eq!(info.duration_ns(), log_time(39, 4) - log_time(0, 0));
    for topic in [ROBOT, OBJECT, COMMAND, REWARD, OUTCOME] {
        let topic_info = info.topic(topic).unwrap();
        assert_eq!(topic_info.message_count, 40);
        assert_eq!(topic_info.serialization_format, "cdr");
        assert!(topic_info
            .offered_qos_yaml
            .contains("reliability: reliable"));
    }
    assert_eq!(
        info.topic(ROBOT).unwrap().type_name,
        "softmanip_msgs/msg/RobotState"
    );
    let shown = info.to_string();
    assert!(shown.contains("Messages:          200"), "{shown}");
    assert!(shown.contains("Topic: /robot/state"), "{shown}");

    let (messages, error) = read_all(&bag);
    assert!(error.is_none(), "{error:?}");
    assert_eq!(messages.len(), 200);
    for (index, message) in messages.iter().enumerate() {
        assert_is_message(message, index as u64);
        let step = index as u64 / 5;
        match index % 5 {
            0 => assert_eq!(message.decode::<RobotState>().unwrap(), robot_state(step)),
            1 => assert_eq!(message.decode::<ObjectState>().unwrap(), object_state(step)),
            2 => assert_eq!(
                message.decode::<ActuatorCommand>().unwrap(),
                actuator_command(step)
            ),
            3 => assert_eq!(
                message.decode::<IntrinsicReward>().unwrap(),
                intrinsic_reward(step)
            ),
            _ => assert_eq!(message.decode::<StepOutcome>().unwrap(), step_outcome(step)),
        }
    }
    let err = messages[0].decode::<StepOutcome>().unwrap_err();
    assert_eq!(
        err.to_string(),
        "message on topic /robot/state has type softmanip_msgs/msg/RobotState, not softmanip_msgs/msg/StepOutcome"
    );

    let metadata = std::fs::read_to_string(bag_dir.join("metadata.yaml")).unwrap();
    for line in [
        "  version: 9",
        "  storage_identifier: mcap",
        "  message_count: 200",
        "        name: \"/robot/state\"",
        "        type: \"softmanip_msgs/msg/RobotState\"",
        "            depth: 10",
        "      message_count: 40",
        "    - \"run_0.mcap\"",
    ] {
        assert!(
            metadata.lines().any(|l| l == line),
            "{line:?} not in\n{metadata}"
        );
    }
}

#[test]
fn every_compression_reads_back() {
    for (name, compression) in [
        ("lz4", ChunkCompression::Lz4),
        ("none", ChunkCompression::None),
    ] {
        let bag_dir = scratch_dir(&format!("compression-{name}")).join("run");
        let options = WriterOptions {
            compression,
            ..small_chunks()
        };
        let info = write_run(&bag_dir, 30, options);
        assert!(info.chunk_count > 1);
        let (messages, error) = read_all(&Bag::open(&bag_dir).unwrap());
        assert!(error.is_none(), "{name}: {error:?}");
        assert_eq!(messages.len(), 150);
        messages
            .iter()
            .enumerate()
            .for_each(|(i, m)| assert_is_message(m, i as u64));
    }
}

#[test]
fn writer_rejects_misuse_with_clear_errors() {
    let root = scratch_dir("misuse");
    std::fs::write(root.join("occupied").join("x"), b"")
        .or_else(|_| {
            std::fs::create_dir_all(root.join("occupied"))
                .and_then(|()| std::fs::write(root.join("occupied").join("x"), b""))
        })
        .unwrap();
    let err = BagWriter::create(root.join("occupied"), WriterOptions::default())
        .err()
        .unwrap();
    assert!(
        err.to_string().contains("already exists and is not empty"),
        "{err}"
    );

    let mut writer = BagWriter::create(root.join("bag"), WriterOptions::default()).unwrap();
    let qos = OfferedQos::RCLCPP_DEFAULT;
    let robot = writer.add_topic_for::<RobotState>(ROBOT, &qos).unwrap();
    assert_eq!(
        writer.add_topic_for::<RobotState>(ROBOT, &qos).unwrap(),
        robot
    );
    let err = writer
        .add_topic_for::<StepOutcome>(ROBOT, &qos)
        .unwrap_err();
    assert_eq!(
        err.to_string(),
        "topic /robot/state is already recorded with type softmanip_msgs/msg/RobotState, not softmanip_msgs/msg/StepOutcome"
    );
    assert!(matches!(
        writer.add_topic_for::<RobotState>("robot/state", &qos),
        Err(BagError::InvalidTopicName(_))
    ));
    let err = writer
        .write_message(robot, 0, 0, &step_outcome(0))
        .unwrap_err();
    assert!(err
        .to_string()
        .contains("has type softmanip_msgs/msg/StepOutcome, not softmanip_msgs/msg/RobotState"));
    writer.finish().unwrap();
}

#[test]
fn opening_something_else_names_the_problem() {
    let root = scratch_dir("not-a-bag");
    let err = Bag::open(root.join("missing")).err().unwrap();
    assert!(err.to_string().starts_with("no bag at "), "{err}");
    let err = Bag::open(&root).err().unwrap();
    assert!(err.to_string().ends_with("holds no .mcap file"), "{err}");
    std::fs::write(root.join("x.mcap"), b"this is a text file").unwrap();
    let err = Bag::open(root.join("x.mcap")).err().unwrap();
    assert!(
        err.to_string()
            .contains("is not an MCAP file: it does not start with the MCAP magic bytes"),
        "{err}"
    );
    std::fs::write(root.join("y.mcap"), b"").unwrap();
    let err = Bag::open(&root).err().unwrap();
    assert!(
        err.to_string()
            .contains("several .mcap files (x.mcap, y.mcap)"),
        "{err}"
    );
}

#[test]
fn truncated_bags_read_up_to_their_last_chunk_and_recover() {
    let source_dir = scratch_dir("truncate-source").join("run");
    let full = write_run(&source_dir, 120, small_chunks());
    assert!(full.chunk_count >= 10, "{full:?}");
    let bytes = std::fs::read(&full.mcap_path).unwrap();

    let mut previous_count = 0;
    let cuts: Vec<usize> = (1..=23).map(|k| bytes.len() * k / 24).collect();
    for cut in cuts {
        let bag_dir = scratch_dir(&format!("truncated-{cut}")).join("run");
        std::fs::create_dir_all(&bag_dir).unwrap();
        let mcap_path = bag_dir.join("run_0.mcap");
        std::fs::write(&mcap_path, &bytes[..cut]).unwrap();

        let bag = Bag::open(&bag_dir).unwrap();
        assert!(!bag.is_complete());
        let (messages, error) = read_all(&bag);
        let error = error.expect("a truncated bag must end in an error");
        let text = error.to_string();
        assert!(matches!(error, BagError::Incomplete { .. }), "{text}");
        assert!(text.contains("is incomplete"), "{text}");
        assert!(text.contains("softmanip bag recover"), "{text}");
        messages
            .iter()
            .enumerate()
            .for_each(|(i, m)| assert_is_message(m, i as u64));
        assert!(messages.len() >= previous_count, "cut {cut}");
        previous_count = messages.len();

        let info = bag.info().unwrap();
        assert!(!info.complete);
        assert_eq!(info.message_count, messages.len() as u64);
        assert!(info.problem.is_some());
        drop(bag);

        let report = recover(&bag_dir, &WriterOptions::default()).unwrap();
        assert!(!report.was_complete);
        assert_eq!(
            report.messages_recovered,
            messages.len() as u64,
            "cut {cut}"
        );
        let backup = report.backup_path.clone().expect("the original is kept");
        assert_eq!(std::fs::read(&backup).unwrap(), &bytes[..cut], "cut {cut}");
        let recovered = Bag::open(&bag_dir).unwrap();
        assert!(recovered.is_complete());
        let info = recovered.info().unwrap();
        assert!(info.complete);
        assert_eq!(info.message_count, messages.len() as u64);
        let (again, error) = read_all(&recovered);
        assert!(error.is_none(), "{error:?}");
        assert_eq!(again, messages);
        assert!(bag_dir.join("metadata.yaml").is_file());
        assert!(!bag_dir.join("run_0.mcap.recovering").exists());
    }
    // Most of the run survives the last cut: all but the final chunk or so.
    assert!(
        previous_count as u64 > full.message_count * 3 / 4,
        "{previous_count}"
    );
}

#[test]
fn a_damaged_chunk_is_reported_and_recovery_keeps_what_precedes_it() {
    let bag_dir = scratch_dir("damaged").join("run");
    let full = write_run(&bag_dir, 60, small_chunks());
    let mut bytes = std::fs::read(&full.mcap_path).unwrap();
    // Walk the records (opcode, u64 length, body) to the first chunk past the middle, and flip
    // bytes in its compressed data.
    let mut offset = 8;
    let chunk_end = loop {
        let length = u64::from_le_bytes(bytes[offset + 1..offset + 9].try_into().unwrap()) as usize;
        let end = offset + 9 + length;
        if bytes[offset] == 0x06 && offset > bytes.len() / 2 {
            break end;
        }
        offset = end;
    };
    for byte in &mut bytes[chunk_end - 12..chunk_end - 4] {
        *byte ^= 0x5a;
    }
    std::fs::write(&full.mcap_path, &bytes).unwrap();

    let bag = Bag::open(&bag_dir).unwrap();
    let (messages, error) = read_all(&bag);
    let error = error.expect("damage must be reported");
    assert!(matches!(error, BagError::Corrupt { .. }), "{error}");
    assert!(error.to_string().contains("is corrupt after"), "{error}");
    assert!(!messages.is_empty() && (messages.len() as u64) < full.message_count);
    messages
        .iter()
        .enumerate()
        .for_each(|(i, m)| assert_is_message(m, i as u64));
    drop(bag);

    // Recovery steps over the damaged chunk and keeps the chunks after it too.
    let report = recover(&bag_dir, &WriterOptions::default()).unwrap();
    assert_eq!(report.dropped.len(), 1, "{report}");
    let lost = report.dropped[0]
        .messages
        .expect("counted from the message indexes");
    assert!(lost > 0);
    assert_eq!(
        report.messages_recovered + lost,
        full.message_count,
        "{report}"
    );
    assert!(report.messages_recovered > messages.len() as u64);
    let (again, error) = read_all(&Bag::open(&bag_dir).unwrap());
    assert!(error.is_none(), "{error:?}");
    assert_eq!(again.len() as u64, report.messages_recovered);
    assert_eq!(&again[..messages.len()], &messages[..]);
}

#[test]
fn recovering_a_complete_bag_only_rewrites_its_metadata() {
    let bag_dir = scratch_dir("complete-recover").join("run");
    write_run(&bag_dir, 10, WriterOptions::default());
    std::fs::remove_file(bag_dir.join("metadata.yaml")).unwrap();
    let report = recover(&bag_dir, &WriterOptions::default()).unwrap();
    assert!(report.was_complete);
    assert_eq!(report.messages_recovered, 50);
    assert!(bag_dir.join("metadata.yaml").is_file());
}

const CHILD_BAG_ENV: &str = "SOFTMANIP_RECORDER_CHILD_BAG";

/// Not a test of its own: the recording process that `recorder_killed_with_sigkill_recovers`
/// starts and kills. It records until killed (or a minute has passed).
#[test]
#[ignore = "run as a child process by recorder_killed_with_sigkill_recovers"]
fn child_recorder_until_killed() {
    let Ok(bag_dir) = std::env::var(CHILD_BAG_ENV) else {
        return;
    };
    let mut writer = BagWriter::create(
        &bag_dir,
        WriterOptions {
            chunk_size: 16 * 1024,
            ..WriterOptions::default()
        },
    )
    .unwrap();
    let topics = add_topics(&mut writer);
    let started = Instant::now();
    let mut step = 0;
    while started.elapsed() < Duration::from_secs(60) {
        write_step(&mut writer, &topics, step);
        step += 1;
        if step % 200 == 0 {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    writer.finish().unwrap();
}

#[test]
fn recorder_killed_with_sigkill_recovers() {
    let bag_dir = scratch_dir("sigkill").join("run");
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "bags::recording::child_recorder_until_killed",
            "--ignored",
            "--nocapture",
        ])
        .env(CHILD_BAG_ENV, &bag_dir)
        .spawn()
        .unwrap();
    let mcap_path = bag_dir.join("run_0.mcap");
    let deadline = Instant::now() + Duration::from_secs(30);
    while std::fs::metadata(&mcap_path).map_or(0, |m| m.len()) < 512 * 1024 {
        assert!(
            Instant::now() < deadline,
            "the child recorder wrote too little"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL on Unix
    child.wait().unwrap();

    let bag = Bag::open(&bag_dir).unwrap();
    assert!(!bag.is_complete());
    let (messages, error) = read_all(&bag);
    assert!(
        matches!(error, Some(BagError::Incomplete { .. })),
        "{error:?}"
    );
    assert!(
        messages.len() > 100,
        "only {} messages readable",
        messages.len()
    );
    messages
        .iter()
        .enumerate()
        .for_each(|(i, m)| assert_is_message(m, i as u64));
    drop(bag);

    let report = recover(&bag_dir, &WriterOptions::default()).unwrap();
    assert_eq!(report.messages_recovered, messages.len() as u64);
    let info = Bag::open(&bag_dir).unwrap().info().unwrap();
    assert!(info.complete);
    assert_eq!(info.message_count, messages.len() as u64);
}
