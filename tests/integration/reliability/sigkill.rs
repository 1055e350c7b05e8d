//! A launcher killed with SIGKILL takes its nodes with it, and the recorder still finishes its bag.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use softmanip_recorder::Bag;

use crate::util::{assert_loopback_only, scratch_dir};

/// Issue 12, defect 7: SIGKILL of `softmanip launch` left its nodes running with the bag open.
/// The kernel now sends each node SIGTERM when the launcher dies; the recorder finishes its bag.
#[test]
fn a_launcher_killed_with_sigkill_takes_its_nodes_with_it() {
    assert_loopback_only();
    let dir = scratch_dir("launch-sigkill");
    let bag = dir.join("bag");
    let file = dir.join("kill.launch.yaml");
    std::fs::write(
        &file,
        format!(
            "launch:\n  - node: {{pkg: softmanip, exec: recorder, name: recorder, param: [{{name: bag, value: {}}}, {{name: topics, value: [robot/state]}}, {{name: flush_period_s, value: 0.2}}]}}\n  - node: {{pkg: softmanip, exec: simulator, name: simulator, param: [{{name: body, value: pusher_bot}}, {{name: resend_period_s, value: 0.05}}]}}\n",
            bag.display()
        ),
    )
    .unwrap();
    let mut launcher = Command::new(env!("CARGO_BIN_EXE_softmanip"))
        .args(["launch", file.to_str().unwrap()])
        .env("ROS_DOMAIN_ID", "21")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = BufReader::new(launcher.stderr.take().unwrap());
    let (pids_tx, pids_rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in stderr.lines().map_while(Result::ok) {
            // "[launch] started recorder (recorder) pid 1234"
            if let Some(pid) = line.strip_prefix("[launch] started ").and_then(|rest| {
                rest.rsplit_once(" pid ")
                    .and_then(|(_, pid)| pid.trim().parse::<u32>().ok())
            }) {
                let _ = pids_tx.send(pid);
            }
        }
    });
    let pids: Vec<u32> = (0..2)
        .map(|_| {
            pids_rx
                .recv_timeout(Duration::from_secs(30))
                .expect("nodes start")
        })
        .collect();
    let mcap = bag.join("bag_0.mcap");
    let deadline = Instant::now() + Duration::from_secs(30);
    while std::fs::metadata(&mcap).map_or(0, |m| m.len()) < 2_000 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(100));
    }
    launcher.kill().unwrap(); // SIGKILL
    launcher.wait().unwrap();

    let alive = |pid: &u32| {
        std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .is_ok_and(|stat| !stat.rsplit(") ").next().unwrap_or("").starts_with('Z'))
    };
    let deadline = Instant::now() + Duration::from_secs(30);
    while pids.iter().any(alive) && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(100));
    }
    let survivors: Vec<&u32> = pids.iter().filter(|pid| alive(pid)).collect();
    for pid in &survivors {
        // SAFETY: kill(2) with SIGKILL on a pid this test saw started: leave nothing running.
        unsafe { kill(**pid as i32, 9) };
    }
    assert!(
        survivors.is_empty(),
        "nodes outlived the launcher: {survivors:?}"
    );
    let info = Bag::open(&bag).unwrap().info().unwrap();
    assert!(
        info.complete,
        "the recorder did not finish its bag: {info:?}"
    );
}

extern "C" {
    fn kill(pid: i32, sig: i32) -> i32;
}
