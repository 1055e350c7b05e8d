//! Helpers shared by the integration tests.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The workspace root (where `Cargo.toml` of the `softmanip` package lives).
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A file under `tests/data/`.
pub fn data(rel: &str) -> PathBuf {
    root().join("tests/data").join(rel)
}

/// Runs the `softmanip` binary built for these tests.
pub fn softmanip(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_softmanip"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("run softmanip")
}

/// A fresh scratch directory under the target directory, removed first if it exists.
pub fn scratch_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create scratch dir");
    dir
}

/// Fails unless this process is in a loopback-only network namespace: tests that open DDS must
/// never reach a real network. `/proc/net/dev` is per namespace (unlike `/sys/class/net`, which
/// keeps showing the host's interfaces until sysfs is remounted).
pub fn assert_loopback_only() {
    let interfaces: Vec<String> = std::fs::read_to_string("/proc/net/dev")
        .unwrap_or_default()
        .lines()
        .skip(2)
        .filter_map(|line| line.split(':').next().map(|name| name.trim().to_owned()))
        .collect();
    assert_eq!(
        interfaces,
        ["lo"],
        "this test opens DDS and must run in a loopback-only network namespace: \
         scripts/test.sh (or scripts/loopback-only cargo test ...)"
    );
}

/// The Python with the third-party peers (cyclonedds, mcap, rosbags): `SOFTMANIP_PEER_PYTHON` or
/// `.venv-peers/bin/python`. A missing one fails the test: a peer test that skips proves nothing.
pub fn peer_python() -> PathBuf {
    venv_python(
        "SOFTMANIP_PEER_PYTHON",
        ".venv-peers",
        "tests/peers/setup-venv.sh",
    )
}

/// The Python of a test venv: `$VAR`, else `VENV/bin/python` in the repository; a missing one fails
/// the test, naming the script that makes it.
pub fn venv_python(var: &str, venv: &str, setup: &str) -> PathBuf {
    let python = std::env::var_os(var)
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join(venv).join("bin/python"));
    assert!(
        python.exists(),
        "no {venv} python at {}: run {setup} (scripts/test.sh does)",
        python.display()
    );
    python
}

/// A real rclpy (ROS 2 Kilted, Fast DDS) with softmanip_msgs built for it, set up by
/// scripts/setup-rclpy.sh (scripts/test.sh runs it): `python SCRIPT` from tests/peers under its
/// environment (`SOFTMANIP_RCLPY_ENV`, default `.venv-rclpy/env.sh`). A missing one fails the test.
pub fn rclpy_command(script: &str) -> Command {
    let env = std::env::var_os("SOFTMANIP_RCLPY_ENV")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join(".venv-rclpy/env.sh"));
    assert!(
        env.exists(),
        "no rclpy environment at {}: run scripts/setup-rclpy.sh (scripts/test.sh does)",
        env.display()
    );
    let mut command = Command::new("bash");
    command
        .arg("-c")
        .arg(r#"source "$0" && exec python "$@""#)
        .arg(env)
        .arg(root().join("tests/peers").join(script))
        .current_dir(root());
    command
}

/// A node process of the test, stopped (SIGINT, then SIGKILL) when dropped so a failed assert
/// leaves nothing running; its stderr goes to a file for the failure message.
pub struct NodeProcess {
    child: std::process::Child,
    log: std::path::PathBuf,
}

impl NodeProcess {
    pub fn start(domain: u16, dir: &std::path::Path, exec: &str, ros_args: &[String]) -> Self {
        let log = dir.join(format!("{exec}.log"));
        let child = Command::new(env!("CARGO_BIN_EXE_softmanip"))
            .env("ROS_DOMAIN_ID", domain.to_string())
            .args(["node", exec, "--ros-args"])
            .args(ros_args)
            .current_dir(root())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap();
        NodeProcess { child, log }
    }

    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    pub fn running(&mut self) -> bool {
        self.child.try_wait().unwrap().is_none()
    }

    /// Waits up to `timeout` for the node to exit by itself.
    pub fn wait(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if let Some(status) = self.child.try_wait().unwrap() {
                return Some(status);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        None
    }

    /// SIGINT, as Ctrl-C or `softmanip launch` stops a node; returns its exit status.
    pub fn interrupt(&mut self) -> Option<std::process::ExitStatus> {
        let _ = Command::new("kill")
            .args(["-INT", &self.child.id().to_string()])
            .status();
        self.wait(Duration::from_secs(10))
    }
}

impl Drop for NodeProcess {
    fn drop(&mut self) {
        if self.running() && self.interrupt().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Every message of a bag as the Rust reader decodes it, in the form tests/peers/check_bag.py
/// compares third-party readers against.
pub fn bag_as_json(bag: &Path) -> String {
    use softmanip_recorder::Bag;
    let bag = Bag::open(bag).unwrap();
    let messages: Vec<serde_json::Value> = bag
        .messages()
        .map(|m| {
            let m = m.unwrap();
            let kind = softmanip_msgs::MessageKind::from_type_name(&m.type_name).unwrap();
            serde_json::json!({
                "topic": &*m.topic, "type": &*m.type_name, "log_time": m.log_time_ns,
                "publish_time": m.publish_time_ns, "value": decode_value(kind, &m.data),
            })
        })
        .collect();
    serde_json::json!({"compression": "zstd", "messages": messages}).to_string()
}

/// A message's payload decoded as its kind and written as serde writes it.
pub fn decode_value(kind: softmanip_msgs::MessageKind, data: &[u8]) -> serde_json::Value {
    use softmanip_msgs::*;
    match kind {
        MessageKind::RobotState => serde_json::to_value(RobotState::from_cdr(data).unwrap()),
        MessageKind::ObjectState => serde_json::to_value(ObjectState::from_cdr(data).unwrap()),
        MessageKind::ActuatorCommand => {
            serde_json::to_value(ActuatorCommand::from_cdr(data).unwrap())
        }
        MessageKind::IntrinsicReward => {
            serde_json::to_value(IntrinsicReward::from_cdr(data).unwrap())
        }
        MessageKind::StepOutcome => serde_json::to_value(StepOutcome::from_cdr(data).unwrap()),
        MessageKind::MarkerArray => serde_json::to_value(MarkerArray::from_cdr(data).unwrap()),
    }
    .unwrap()
}
