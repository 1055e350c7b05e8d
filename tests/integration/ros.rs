//! The ROS 2 node suite with real peers: launch files, bags read by mcap-ros2-support and
//! rosbags, replay, offline rewards, recovery after SIGKILL, and lockstep DDS vs in-process
//! training. Every test here opens DDS, so it runs only inside a loopback-only network
//! namespace (scripts/test.sh runs `cargo test` under scripts/loopback-only).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use crate::util::{peer_python, root};

mod inputs;
mod lockstep;
mod recorder;
mod resume;
mod smoke;

/// Each test runs its DDS processes on its own ROS domain: the tests run in parallel, and several
/// use the same topic names.
const ENV_DOMAIN: &str = "ROS_DOMAIN_ID";

/// `softmanip ARGS` with its DDS participants on `domain`.
fn softmanip_on(domain: u16, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_softmanip"))
        .args(args)
        .current_dir(root())
        .env(ENV_DOMAIN, domain.to_string())
        .output()
        .expect("run softmanip")
}

/// A launch file copied into `dir` with its parameter files made absolute, to be run from `dir`
/// ([`launch_from`]) so its default, timestamped outputs land in `dir/runs` and `dir/bags`.
fn launch_in(dir: &Path, file: &str, steps: u64) -> PathBuf {
    let text = std::fs::read_to_string(root().join("launch_scripts").join(file)).unwrap();
    let text = text
        .replace("params/", &format!("{}/params/", root().display()))
        .replace("value: 4096", &format!("value: {steps}"));
    let path = dir.join(file);
    std::fs::write(&path, text).unwrap();
    path
}

/// `softmanip launch FILE` run from `dir`, with its DDS participants on `domain`.
fn launch_from(domain: u16, dir: &Path, file: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_softmanip"))
        .args(["launch", file.to_str().unwrap()])
        .current_dir(dir)
        .env(ENV_DOMAIN, domain.to_string())
        .output()
        .expect("run softmanip launch")
}

/// The one entry of `dir` whose name starts with `prefix` (a default, timestamped output).
fn only_output(dir: &Path, prefix: &str) -> PathBuf {
    let found: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with(prefix))
        .collect();
    assert_eq!(
        found.len(),
        1,
        "outputs {prefix}* in {}: {found:?}",
        dir.display()
    );
    found.into_iter().next().unwrap()
}

fn stdout(output: &std::process::Output) -> String {
    String::from_utf8_lossy(&output.stdout).into_owned()
}

fn check(output: &std::process::Output, what: &str) {
    assert!(
        output.status.success(),
        "{what} failed: {}\n{}",
        output.status,
        String::from_utf8_lossy(&output.stderr)
    );
}

/// Starts a peer script from tests/peers with `args` then `more`, and waits for its `ready`.
fn start_peer(domain: u16, args: &[&str], more: &[&str]) -> std::process::Child {
    use std::io::BufRead;
    let mut child = Command::new(peer_python())
        .env(ENV_DOMAIN, domain.to_string())
        .arg(root().join("tests/peers").join(args[0]))
        .args(&args[1..])
        .args(more)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    std::io::BufReader::new(child.stdout.as_mut().unwrap())
        .read_line(&mut first)
        .unwrap();
    assert_eq!(first.trim(), "ready", "{} did not start", args[0]);
    child
}

fn metrics(run: &Path) -> Vec<serde_json::Map<String, serde_json::Value>> {
    std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| match serde_json::from_str(l).unwrap() {
            serde_json::Value::Object(m) => m,
            other => panic!("metrics line is not an object: {other}"),
        })
        .collect()
}

fn ros_args(args: &[&str]) -> Vec<String> {
    args.iter().map(|a| a.to_string()).collect()
}

/// The lockstep benchmark's commander (commands only, no raw policy samples) driving a simulator
/// node of its own in namespace `ns` for `steps` steps.
fn lockstep_commander(domain: u16, ns: &str, steps: u64) -> std::process::Output {
    let bench = softmanip_on(
        domain,
        &[
            "bench",
            "lockstep",
            "--steps",
            &steps.to_string(),
            "--body",
            "pusher_bot",
            "--ns",
            ns,
            "--no-in-process",
        ],
    );
    check(&bench, "bench lockstep");
    bench
}
