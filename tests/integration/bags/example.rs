//! The example bag shipped in bags/example_pusher (made by scripts/make-example-bag.sh), which the
//! README's replay and render commands use: it stays small, complete and current (it decodes as
//! today's softmanip_msgs), third-party readers (mcap + mcap-ros2-support, rosbags) decode every
//! message to what the Rust reader sees, and `bag info`, `bag rewards` and `render --bag` work on it.

use std::process::Command;

use crate::util::{bag_as_json, peer_python, root, scratch_dir, softmanip};

fn example() -> std::path::PathBuf {
    root().join("bags/example_pusher")
}

fn check(output: &std::process::Output, what: &str) -> String {
    assert!(
        output.status.success(),
        "{what}: {}\n{}",
        output.status,
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8_lossy(&output.stdout).into_owned()
}

#[test]
fn the_example_bag_is_small_complete_and_read_by_independent_readers() {
    let bag = example();
    let size: u64 = std::fs::read_dir(&bag)
        .unwrap_or_else(|e| {
            panic!(
                "{}: {e} (scripts/make-example-bag.sh makes it)",
                bag.display()
            )
        })
        .map(|e| e.unwrap().metadata().unwrap().len())
        .sum();
    assert!(
        size < 1 << 20,
        "the example bag is {size} bytes, over 1 MiB"
    );
    let info = check(
        &softmanip(&["bag", "info", bag.to_str().unwrap()]),
        "bag info",
    );
    assert!(
        info.lines()
            .any(|l| l.starts_with("Complete:") && l.trim_end().ends_with("yes")),
        "{info}"
    );
    for topic in [
        "/robot/state",
        "/object/state",
        "/robot/command",
        "/step/outcome",
        "/reward/intrinsic",
        "/robot/markers",
    ] {
        assert!(info.contains(topic), "{topic} missing from:\n{info}");
    }
    let dir = scratch_dir("example-bag");
    let expected = dir.join("expected.json");
    std::fs::write(&expected, bag_as_json(&bag)).unwrap();
    let peers = Command::new(peer_python())
        .arg(root().join("tests/peers/check_bag.py"))
        .arg(&bag)
        .arg(&expected)
        .output()
        .unwrap();
    check(&peers, "check_bag.py");
}

#[test]
fn the_readme_commands_work_on_the_example_bag() {
    let bag = example();
    let bag = bag.to_str().unwrap();
    let rewards = check(
        &softmanip(&[
            "bag",
            "rewards",
            bag,
            "--params",
            root().join("params/smoke.toml").to_str().unwrap(),
            "--set",
            "n_steps=128",
            "--json",
        ]),
        "bag rewards",
    );
    let report: serde_json::Value = serde_json::from_str(rewards.trim()).unwrap();
    assert_eq!(report["rollouts"], 2, "{report}");
    assert_eq!(report["compared"], 256, "{report}");
    assert_eq!(report["max_abs_diff"].as_f64(), Some(0.0), "{report}");
    let frame = scratch_dir("example-bag-render").join("frame.png");
    check(
        &softmanip(&[
            "render",
            "--bag",
            bag,
            "--frame",
            "100",
            "--out",
            frame.to_str().unwrap(),
        ]),
        "render --bag",
    );
    let decoder = png::Decoder::new(std::fs::File::open(&frame).unwrap());
    let info = decoder.read_info().unwrap().info().clone();
    assert!(info.width > 0 && info.height > 0);
}
