//! Issue 21: `experiment plan --format slurm` on a real Slurm. scripts/slurm-local.sh starts a
//! one-node cluster (slurmctld, slurmd, munge) in a network namespace of its own, the array script
//! of a tiny grid (2 tasks × 2 seeds of 3 updates) is submitted with `sbatch` from a fresh folder
//! that has no `runs/` yet, and every job must leave its summary; `experiment results` tabulates
//! them, and a second submission of the same script skips every job.
//!
//! Needs root (munge, and a namespace per cluster): `#[ignore]`d in the plain suite, and run by
//! scripts/test.sh where it is root, as on CI.

use std::path::Path;
use std::process::{Child, Command, Output};
use std::time::{Duration, Instant};

use crate::util::{root, scratch_dir, softmanip};

const GRID: &str = r#"
name = "slurm-tiny"
tasks = ["Pusher-v0", "Carrier-v0"]
methods = ["ppo"]
seeds = "0-1"
steps = 192
eval_episodes = 1
[set]
n_steps = 64
batch_size = 32
n_epochs = 1
"#;

/// A network namespace that lives as long as its `sleep`, with 192.0.2.1 added to loopback: Slurm
/// resolves its listening address with AI_ADDRCONFIG, which finds nothing where loopback's own
/// addresses are all there is. Nothing in it reaches past loopback.
struct Namespace {
    holder: Child,
    slurm_dir: std::path::PathBuf,
}

impl Namespace {
    fn new(slurm_dir: &Path) -> Namespace {
        let holder = Command::new("unshare")
            .args(["--net", "--", "bash", "-c"])
            .arg("ip link set lo up && ip addr add 192.0.2.1/32 dev lo && exec sleep 3600")
            .spawn()
            .expect("unshare (util-linux) starts a network namespace");
        // Wait for the address: the namespace is ready once the holder has exec'd sleep.
        let deadline = Instant::now() + Duration::from_secs(10);
        let ns = Namespace {
            holder,
            slurm_dir: slurm_dir.to_path_buf(),
        };
        while !ns
            .run("ip", &["addr", "show", "lo"])
            .stdout
            .windows(9)
            .any(|w| w == b"192.0.2.1")
        {
            assert!(Instant::now() < deadline, "the namespace never came up");
            std::thread::sleep(Duration::from_millis(50));
        }
        ns
    }

    fn command(&self, program: &str) -> Command {
        let mut c = Command::new("nsenter");
        c.arg(format!("--net=/proc/{}/ns/net", self.holder.id()))
            .arg("--")
            .arg(program)
            .env("SLURM_LOCAL_DIR", &self.slurm_dir)
            .env("SLURM_CONF", self.slurm_dir.join("slurm.conf"));
        c
    }

    fn run(&self, program: &str, args: &[&str]) -> Output {
        self.command(program).args(args).output().expect("nsenter")
    }
}

impl Drop for Namespace {
    fn drop(&mut self) {
        let _ = self.run(
            root().join("scripts/slurm-local.sh").to_str().unwrap(),
            &["stop"],
        );
        let _ = self.holder.kill();
        let _ = self.holder.wait();
    }
}

fn ok(what: &str, out: &Output) -> String {
    assert!(
        out.status.success(),
        "{what}: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Submits the script and waits (bounded) until the array has left the queue.
fn submit_and_wait(ns: &Namespace, work: &Path, script: &Path) -> Duration {
    let start = Instant::now();
    let out = ns
        .command("sbatch")
        .args(["--parsable", "--chdir"])
        .arg(work)
        .arg(script)
        .env("SOFTMANIP_BIN", env!("CARGO_BIN_EXE_softmanip"))
        .output()
        .unwrap();
    let job = ok("sbatch", &out).trim().to_string();
    loop {
        let queue = ok(
            "squeue",
            &ns.run("squeue", &["-h", "-j", &job, "-o", "%i %T"]),
        );
        if queue.trim().is_empty() {
            return start.elapsed();
        }
        assert!(
            start.elapsed() < Duration::from_secs(600),
            "job {job} still queued after 10 minutes:\n{queue}"
        );
        std::thread::sleep(Duration::from_millis(500));
    }
}

#[test]
#[ignore = "needs root and Slurm; scripts/test.sh runs it where it is root"]
fn an_array_script_runs_a_grid_on_a_real_slurm_and_a_resubmission_skips_it() {
    let base = scratch_dir("slurm");
    let (work, slurm_dir) = (base.join("checkout"), base.join("cluster"));
    std::fs::create_dir_all(&work).unwrap();
    std::fs::write(work.join("tiny.toml"), GRID).unwrap();
    let ns = Namespace::new(&slurm_dir);
    let started = Instant::now();
    ok(
        "scripts/slurm-local.sh start",
        &ns.run(
            root().join("scripts/slurm-local.sh").to_str().unwrap(),
            &["start"],
        ),
    );
    let startup = started.elapsed();

    // The plan is written where the user stands, with relative paths, as the README says.
    let plan = Command::new(env!("CARGO_BIN_EXE_softmanip"))
        .args(["experiment", "plan", "tiny.toml", "--format", "slurm"])
        .current_dir(&work)
        .output()
        .unwrap();
    let script = ok("experiment plan --format slurm", &plan);
    assert!(script.contains("#SBATCH --array=0-3"), "{script}");
    assert!(
        work.join("runs/slurm-tiny").is_dir(),
        "plan creates the log folder"
    );
    let script_path = work.join("tiny.sbatch");
    std::fs::write(&script_path, &script).unwrap();

    let first = submit_and_wait(&ns, &work, &script_path);
    let summaries = work.join("docs/results/slurm-tiny");
    let logs: Vec<_> = std::fs::read_dir(work.join("runs/slurm-tiny"))
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with("slurm-"))
        .collect();
    assert_eq!(logs.len(), 4, "one log per array task");
    for name in [
        "Pusher-ppo-s0",
        "Pusher-ppo-s1",
        "Carrier-ppo-s0",
        "Carrier-ppo-s1",
    ] {
        let path = summaries.join(format!("{name}.json"));
        assert!(
            path.exists(),
            "{name} has no summary; logs: {:?}",
            logs.iter()
                .map(|l| std::fs::read_to_string(l.path()).unwrap_or_default())
                .collect::<Vec<_>>()
        );
    }
    let results = softmanip(&[
        "experiment",
        "results",
        work.join("tiny.toml").to_str().unwrap(),
        "--results",
        work.join("docs/results").to_str().unwrap(),
    ]);
    ok("experiment results", &results);
    let table = std::fs::read_to_string(work.join("docs/results/slurm-tiny.md")).unwrap();
    assert!(table.contains("(n=2)"), "{table}");

    // Resubmitted: every job finds its summary and trains nothing.
    let before: Vec<_> = std::fs::read_dir(&summaries)
        .unwrap()
        .map(|e| e.unwrap().metadata().unwrap().modified().unwrap())
        .collect();
    let second = submit_and_wait(&ns, &work, &script_path);
    let after: Vec<_> = std::fs::read_dir(&summaries)
        .unwrap()
        .map(|e| e.unwrap().metadata().unwrap().modified().unwrap())
        .collect();
    assert_eq!(before, after, "a resubmission rewrote a summary");
    eprintln!(
        "slurm: cluster up in {:.1} s, the 4-job grid in {:.1} s, its resubmission in {:.1} s",
        startup.as_secs_f64(),
        first.as_secs_f64(),
        second.as_secs_f64()
    );
}
