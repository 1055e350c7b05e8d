//! A Python Cyclone DDS subscriber (the stand-in for `ros2 topic echo`), with types built from
//! msgs/msg/*.msg, decodes what a ros2-client publisher with our types and QoS sends.
//!
//! Opens DDS, so it runs only inside a loopback-only network namespace:
//! `scripts/test.sh (or scripts/loopback-only cargo test ...)`.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use crate::util::{assert_loopback_only, peer_python};
use softmanip_msgs::{message_type_name, Header, RobotState, Time};
use softmanip_ros::ros2_client::{Name, NodeName, NodeOptions};
use softmanip_ros::{qos, DdsEnvironment, DiscoveryRange};

fn state(step: u64) -> RobotState {
    RobotState {
        header: Header::new(Time::from_nanos(step as i64 * 10_000_000), "world"),
        step,
        episode: 1,
        point_positions: vec![step as f64, 0.5, 1.0 + step as f64, 0.75],
        point_velocities: vec![0.125, -0.25, 0.375, -0.5],
        center_of_mass: [0.5 + step as f64, 0.625],
        center_of_mass_velocity: [0.25, -0.375],
        features: vec![step as f64 * 0.5; 3],
        episode_end: false,
    }
}

#[test]
fn cyclone_subscriber_decodes_our_robot_state() {
    assert_loopback_only();
    let python = peer_python();
    let wanted = 5;
    let mut echo = Command::new(&python)
        .arg(crate::util::root().join("tests/peers/dds_echo.py"))
        .args(["/robot/state", "RobotState", &wanted.to_string(), "30"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let (lines_tx, lines) = mpsc::channel();
    let stdout = echo.stdout.take().unwrap();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if lines_tx.send(line).is_err() {
                break;
            }
        }
    });

    let environment = DdsEnvironment {
        domain_id: 0,
        discovery: DiscoveryRange::Localhost,
    };
    let context = environment.open_context().unwrap();
    let mut node = context
        .new_node(
            NodeName::new("/softmanip_test", "state_publisher").unwrap(),
            NodeOptions::new().enable_rosout(true),
        )
        .unwrap();
    let spinner = node.spinner().unwrap();
    std::thread::spawn(move || futures::executor::block_on(spinner.spin()));
    let topic = node
        .create_topic(
            &Name::new("/robot", "state").unwrap(),
            message_type_name::<RobotState>(),
            &qos::rclcpp_default(),
        )
        .unwrap();
    let publisher = node.create_publisher::<RobotState>(&topic, None).unwrap();

    // Volatile QoS: samples sent before discovery completes are not delivered, so keep
    // publishing (paced) until the echo has printed enough.
    let mut received = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut step = 0;
    while received.len() < wanted && Instant::now() < deadline {
        publisher.publish(state(step)).unwrap();
        step += 1;
        std::thread::sleep(Duration::from_millis(50));
        while let Ok(line) = lines.try_recv() {
            if line != "ready" {
                received.push(line);
            }
        }
    }
    let status = echo.wait().unwrap();
    while let Ok(line) = lines.try_recv() {
        if line != "ready" {
            received.push(line);
        }
    }
    assert!(
        status.success() && received.len() >= wanted,
        "echo got {received:?}"
    );
    for line in &received[..wanted] {
        let decoded: serde_json::Value = serde_json::from_str(line).unwrap();
        let step = decoded["step"].as_u64().unwrap();
        assert_eq!(
            decoded,
            serde_json::to_value(state(step)).unwrap(),
            "step {step}"
        );
    }
}
