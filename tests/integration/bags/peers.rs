//! Third-party readers (mcap + mcap-ros2-support, rosbags) read the bags this crate writes.
//!
//! They run in the Python venv given by `SOFTMANIP_PEER_PYTHON` (default: `.venv-peers/bin/python`
//! at the workspace root). Without it these tests fail and say how to create it: a peer test that
//! silently skips proves nothing.

use std::path::{Path, PathBuf};
use std::process::Command;

use super::support::*;
use softmanip_recorder::{recover, BagWriter, WriterOptions};

const SETUP_HINT: &str =
    "run tests/peers/setup-venv.sh (it installs scripts/peers-requirements.txt into .venv-peers)";

fn peer_python() -> PathBuf {
    let python = std::env::var_os("SOFTMANIP_PEER_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| crate::util::root().join(".venv-peers/bin/python"));
    let probe = Command::new(&python)
        .args(["-c", "import mcap, mcap_ros2, rosbags"])
        .output();
    match probe {
        Ok(output) if output.status.success() => python,
        Ok(output) => panic!(
            "the peer python {} lacks mcap, mcap-ros2-support or rosbags ({}); {SETUP_HINT}",
            python.display(),
            String::from_utf8_lossy(&output.stderr).trim()
        ),
        Err(err) => panic!(
            "no peer python at {} ({err}); {SETUP_HINT}",
            python.display()
        ),
    }
}

/// Runs tests/peers/check_bag.py on the bag, expecting the first `count` messages of the run.
fn check_with_peers(bag_dir: &Path, count: u64, compression: &str) {
    let messages: Vec<serde_json::Value> = (0..count)
        .map(|index| {
            let (topic, _) = expected_payload(index);
            let type_name = match index % 5 {
                0 => "softmanip_msgs/msg/RobotState",
                1 => "softmanip_msgs/msg/ObjectState",
                2 => "softmanip_msgs/msg/ActuatorCommand",
                3 => "softmanip_msgs/msg/IntrinsicReward",
                _ => "softmanip_msgs/msg/StepOutcome",
            };
            serde_json::json!({
                "topic": topic,
                "type": type_name,
                "log_time": log_time(index / 5, index % 5),
                "publish_time": index / 5 * 10_000_000,
                "value": expected_json(index),
            })
        })
        .collect();
    let expected_path = bag_dir.with_extension("expected.json");
    let document = serde_json::json!({ "compression": compression, "messages": messages });
    std::fs::write(&expected_path, serde_json::to_vec(&document).unwrap()).unwrap();

    let script = crate::util::root().join("tests/peers/check_bag.py");
    let output = Command::new(peer_python())
        .arg(&script)
        .arg(bag_dir)
        .arg(&expected_path)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    println!("{stdout}");
    assert!(
        output.status.success(),
        "peer readers rejected {}:\n{stdout}\n{stderr}",
        bag_dir.display()
    );
    for reader in [
        "mcap-ros2-support",
        "rosbags (bag directory",
        "rosbags (.mcap file)",
    ] {
        assert!(
            stdout.contains(&format!("ok: {reader}")),
            "{reader} did not report:\n{stdout}\n{stderr}"
        );
    }
}

#[test]
fn peers_decode_every_message_of_a_recorded_run() {
    let bag_dir = scratch_dir("peers-run").join("run");
    let mut writer = BagWriter::create(
        &bag_dir,
        WriterOptions {
            chunk_size: 8 * 1024,
            ..WriterOptions::default()
        },
    )
    .unwrap();
    let topics = add_topics(&mut writer);
    for step in 0..60 {
        write_step(&mut writer, &topics, step);
    }
    let info = writer.finish().unwrap();
    assert!(info.chunk_count > 1);
    check_with_peers(&bag_dir, 300, "zstd");
}

#[test]
fn peers_decode_a_recovered_bag() {
    let bag_dir = scratch_dir("peers-recovered").join("run");
    let mut writer = BagWriter::create(
        &bag_dir,
        WriterOptions {
            chunk_size: 4 * 1024,
            ..WriterOptions::default()
        },
    )
    .unwrap();
    let topics = add_topics(&mut writer);
    for step in 0..80 {
        write_step(&mut writer, &topics, step);
    }
    let info = writer.finish().unwrap();
    // What a killed recorder leaves: the file cut inside a later chunk, no summary, no metadata.
    let bytes = std::fs::read(&info.mcap_path).unwrap();
    std::fs::write(&info.mcap_path, &bytes[..bytes.len() * 2 / 3]).unwrap();
    std::fs::remove_file(bag_dir.join("metadata.yaml")).unwrap();

    let report = recover(&bag_dir, &WriterOptions::default()).unwrap();
    assert!(report.messages_recovered > 100, "{report}");
    check_with_peers(&bag_dir, report.messages_recovered, "zstd");
}
