//! The smoke launch end to end: its bag read by Cyclone DDS, mcap-ros2-support and rosbags, its
//! offline rewards recomputed, and the bag played back into a second recorder.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use super::{
    check, launch_from, launch_in, only_output, ros_args, softmanip_on, start_peer, stdout,
};
use crate::util::{
    assert_loopback_only, bag_as_json, decode_value, peer_python, root, scratch_dir, softmanip,
    NodeProcess,
};

/// The smoke launch exits 0 by itself; its bag is complete, the third-party readers decode every
/// message to what the Rust reader sees, and the offline rewards equal the recorded ones.
#[test]
fn smoke_launch_records_a_bag_peers_read_and_rewards_recompute() {
    assert_loopback_only();
    let domain = 11;
    let dir = scratch_dir("ros-smoke");
    let file = launch_in(&dir, "smoke.launch.yaml", 1024);
    let echoed = dir.join("echoed.jsonl");
    let echo = start_peer(
        domain,
        &["echo_all.py", echoed.to_str().unwrap(), "60"],
        &[
            "/robot/state=softmanip_msgs/RobotState",
            "/object/state=softmanip_msgs/ObjectState",
            "/step/outcome=softmanip_msgs/StepOutcome",
            "/robot/command=softmanip_msgs/ActuatorCommand",
            "/reward/intrinsic=softmanip_msgs/IntrinsicReward",
            "/clock=rosgraph_msgs/Clock:best_effort",
            "/rosout=rcl_interfaces/Log:latched",
        ],
    );
    let output = launch_from(domain, &dir, &file);
    check(&output, "softmanip launch smoke");
    let echo = echo.wait_with_output().unwrap();
    check(&echo, "echo_all.py (Cyclone DDS)");
    let bag = only_output(&dir.join("bags"), "rosbag2_");
    let run = only_output(&dir.join("runs"), "ppo_agent_");
    let stamp = |p: &Path, prefix: &str| {
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        name.strip_prefix(prefix).unwrap().to_owned()
    };
    assert_eq!(
        stamp(&bag, "rosbag2_"),
        stamp(&run, "ppo_agent_"),
        "a launch gives its bag and run folder one stamp"
    );
    check_echoed_against_bag(&echoed, &bag);
    let info = softmanip(&["bag", "info", bag.to_str().unwrap()]);
    check(&info, "bag info");
    let info_text = stdout(&info);
    for topic in [
        "/robot/state",
        "/object/state",
        "/robot/command",
        "/step/outcome",
        "/robot/markers",
    ] {
        assert!(
            info_text.contains(topic),
            "{topic} missing from:\n{info_text}"
        );
    }
    assert!(run.join("metrics.jsonl").exists());
    assert!(run.join("checkpoint").exists());

    // Expected values from the Rust reader, checked by mcap-ros2-support and rosbags.
    let expected = bag_as_json(&bag);
    let expected_path = dir.join("expected.json");
    std::fs::write(&expected_path, expected).unwrap();
    let peer = Command::new(peer_python())
        .arg(root().join("tests/peers/check_bag.py"))
        .arg(&bag)
        .arg(&expected_path)
        .output()
        .unwrap();
    check(&peer, "check_bag.py");
    let markers = Command::new(peer_python())
        .arg(root().join("tests/peers/check_markers.py"))
        .arg(&bag)
        .output()
        .unwrap();
    check(&markers, "check_markers.py");

    let rewards = softmanip(&[
        "bag",
        "rewards",
        bag.to_str().unwrap(),
        "--params",
        root().join("params/smoke.toml").to_str().unwrap(),
        "--json",
    ]);
    check(&rewards, "bag rewards");
    let report: serde_json::Value = serde_json::from_str(stdout(&rewards).trim()).unwrap();
    assert!(report["rollouts"].as_u64().unwrap() >= 1, "{report}");
    if report["compared"].as_u64().unwrap() > 0 {
        assert_eq!(report["max_abs_diff"].as_f64().unwrap(), 0.0, "{report}");
    }

    replayed_bag_records_identically(domain, &dir, &bag);
}

/// What Cyclone decoded on each topic equals what the recorder wrote (same values, field by
/// field, with the types built from msgs/), and /clock and /rosout carry sensible content.
fn check_echoed_against_bag(echoed: &Path, bag: &Path) {
    use softmanip_recorder::Bag;
    let mut recorded: std::collections::HashMap<String, Vec<serde_json::Value>> =
        Default::default();
    for m in Bag::open(bag).unwrap().messages() {
        let m = m.unwrap();
        let kind = softmanip_msgs::MessageKind::from_type_name(&m.type_name).unwrap();
        recorded
            .entry(m.topic.to_string())
            .or_default()
            .push(decode_value(kind, &m.data));
    }
    let mut seen = std::collections::BTreeMap::<String, usize>::new();
    for line in std::fs::read_to_string(echoed).unwrap().lines() {
        let sample: serde_json::Value = serde_json::from_str(line).unwrap();
        let (topic, value) = (sample["topic"].as_str().unwrap(), &sample["value"]);
        *seen.entry(topic.to_owned()).or_default() += 1;
        match topic {
            "/clock" => assert!(value["clock"]["sec"].as_i64().unwrap() >= 0, "{value}"),
            "/rosout" => {
                let name = value["name"].as_str().unwrap();
                assert!(
                    ["simulator", "intrinsic_reward", "ppo_agent", "recorder"].contains(&name),
                    "{value}"
                );
                assert!(
                    [10, 20, 30, 40, 50].contains(&value["level"].as_u64().unwrap()),
                    "{value}"
                );
                assert!(!value["msg"].as_str().unwrap().is_empty(), "{value}");
            }
            _ => assert!(
                recorded.get(topic).is_some_and(|r| r.contains(value)),
                "Cyclone decoded a {topic} sample that the bag does not hold: {value}"
            ),
        }
    }
    assert_eq!(seen.len(), 7, "topics Cyclone decoded: {seen:?}");
}

/// `softmanip bag play --fast` of a bag, recorded by a second recorder, gives the same topics,
/// the same messages in the same order on each topic, byte for byte.
fn replayed_bag_records_identically(domain: u16, dir: &Path, bag: &Path) {
    use softmanip_recorder::Bag;
    let by_topic = |path: &Path| {
        let mut out = std::collections::BTreeMap::<String, Vec<Vec<u8>>>::new();
        for m in Bag::open(path).unwrap().messages() {
            let m = m.unwrap();
            out.entry(m.topic.to_string()).or_default().push(m.data);
        }
        out
    };
    let original = by_topic(bag);
    let topics: Vec<&str> = original.keys().map(String::as_str).collect();
    let replay = dir.join("bags/replay");
    let mut recorder = NodeProcess::start(
        domain,
        dir,
        "recorder",
        &ros_args(&[
            "-r",
            "__node:=rerecorder",
            "-p",
            &format!("bag:={}", replay.display()),
            "-p",
            &format!("topics:=[{}]", topics.join(", ")),
            "-p",
            "idle_timeout_s:=2.0",
        ]),
    );
    let play = softmanip_on(domain, &["bag", "play", bag.to_str().unwrap(), "--fast"]);
    check(&play, "bag play --fast");
    let status = recorder.wait(Duration::from_secs(30));
    assert!(
        status.is_some_and(|s| s.success()),
        "the second recorder did not finish: {status:?}\n{}",
        recorder.log()
    );
    let again = by_topic(&replay);
    assert_eq!(
        again.keys().collect::<Vec<_>>(),
        original.keys().collect::<Vec<_>>()
    );
    for (topic, messages) in &original {
        let replayed = &again[topic];
        assert_eq!(
            replayed.len(),
            messages.len(),
            "{topic}: {} messages replayed and recorded, {} in the bag",
            replayed.len(),
            messages.len()
        );
        if let Some(i) = (0..messages.len()).find(|&i| replayed[i] != messages[i]) {
            panic!("{topic}: message {i} differs after replay");
        }
    }
    // With nobody listening any more, the player plays anyway and says which topics went unheard.
    let unheard = softmanip_on(
        domain,
        &[
            "bag",
            "play",
            bag.to_str().unwrap(),
            "--fast",
            "--wait-s",
            "0.5",
        ],
    );
    check(&unheard, "bag play --fast --wait-s 0.5 without subscribers");
    let stderr = String::from_utf8_lossy(&unheard.stderr);
    assert!(
        stderr.contains("no subscriber after 0.5 s on ") && stderr.contains("/step/outcome"),
        "{stderr}"
    );
}
