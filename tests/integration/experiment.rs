//! `softmanip experiment` as a user runs it: a runner killed mid-run resumes to the same numbers,
//! a second runner is refused while the first holds a job, and bad selections fail in one line.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::util::{scratch_dir, softmanip};

const GRID: &str = r#"
tasks = ["Pusher-v0"]
methods = ["ppo"]
seeds = [0]
steps = 1920
eval_episodes = 1
[set]
n_steps = 64
batch_size = 32
n_epochs = 1
"#;

fn run_args<'a>(grid: &'a str, dir: &'a str) -> Vec<String> {
    [
        "experiment",
        "run",
        grid,
        "--out",
        &format!("{dir}/runs"),
        "--results",
        &format!("{dir}/results"),
        "--quiet",
    ]
    .map(String::from)
    .to_vec()
}

fn metrics_without_timing(run: &Path) -> Vec<serde_json::Value> {
    softmanip_run::metrics_without_timing(run).unwrap()
}

#[test]
fn experiment_run_killed_midway_resumes_to_the_same_numbers() {
    let dir = scratch_dir("experiment_kill");
    let grid = dir.join("one.toml");
    std::fs::write(&grid, GRID).unwrap();
    let (grid, killed, clean) = (
        grid.to_str().unwrap(),
        dir.join("killed"),
        dir.join("clean"),
    );
    let (killed, clean) = (killed.to_str().unwrap(), clean.to_str().unwrap());
    let mut child = Command::new(env!("CARGO_BIN_EXE_softmanip"))
        .args(run_args(grid, killed))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let run = Path::new(killed).join("runs/Pusher-ppo-s0");
    let deadline = Instant::now() + Duration::from_secs(120);
    while std::fs::read_to_string(run.join("metrics.jsonl")).map_or(0, |t| t.lines().count()) < 3 {
        assert!(Instant::now() < deadline, "the run never got going");
        std::thread::sleep(Duration::from_millis(5));
    }
    // Frozen mid-run (a run of 30 short updates outpaces any sleep-then-kill), it still holds its
    // job: a second runner of the same job is refused.
    let stopped = Command::new("kill")
        .args(["-STOP", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(stopped.success());
    let mut second = run_args(grid, killed);
    second.extend(["--job".into(), "0".into()]);
    let refused = softmanip(&second.iter().map(String::as_str).collect::<Vec<_>>());
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("being run by") && stderr.contains(&format!("pid {}", child.id())),
        "{stderr}"
    );
    child.kill().unwrap();
    child.wait().unwrap();
    let summary = Path::new(killed).join("results/one/Pusher-ppo-s0.json");
    assert!(!summary.exists(), "killed before the end");
    assert!(metrics_without_timing(&run).len() < 30);
    // Rerun: the dead runner's lock is taken over and the run continues from its checkpoint.
    for (target, label) in [(killed, "resumed"), (clean, "clean")] {
        let out = softmanip(
            &run_args(grid, target)
                .iter()
                .map(String::as_str)
                .collect::<Vec<_>>(),
        );
        assert!(
            out.status.success(),
            "{label}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let clean_run = Path::new(clean).join("runs/Pusher-ppo-s0");
    assert_eq!(
        metrics_without_timing(&run),
        metrics_without_timing(&clean_run)
    );
    assert_eq!(metrics_without_timing(&run).len(), 30);
    let eval = |r: &Path| std::fs::read_to_string(r.join("eval.json")).unwrap();
    assert_eq!(eval(&run), eval(&clean_run));
    assert!(summary.exists());
}

#[test]
fn the_number_of_workers_does_not_change_any_run() {
    // Two jobs trained one after the other, then side by side in one process.
    let dir = scratch_dir("experiment_jobs");
    let grid = dir.join("two.toml");
    std::fs::write(&grid, GRID.replace("seeds = [0]", "seeds = [0, 1]")).unwrap();
    let grid = grid.to_str().unwrap();
    for jobs in ["1", "2"] {
        let target = dir.join(format!("jobs{jobs}"));
        let mut args = run_args(grid, target.to_str().unwrap());
        args.extend(["--jobs".into(), jobs.into()]);
        let out = softmanip(&args.iter().map(String::as_str).collect::<Vec<_>>());
        assert!(
            out.status.success(),
            "--jobs {jobs}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    for run in ["Pusher-ppo-s0", "Pusher-ppo-s1"] {
        let (one, two) = (
            dir.join("jobs1/runs").join(run),
            dir.join("jobs2/runs").join(run),
        );
        assert_eq!(metrics_without_timing(&one).len(), 30, "{run}");
        assert_eq!(
            metrics_without_timing(&one),
            metrics_without_timing(&two),
            "{run}"
        );
        let eval = |r: &Path| std::fs::read_to_string(r.join("eval.json")).unwrap();
        assert_eq!(eval(&one), eval(&two), "{run}");
    }
    // Each summary names the commit the binary was built from.
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("jobs2/results/two/Pusher-ppo-s0.json")).unwrap(),
    )
    .unwrap();
    let head = Command::new("git")
        .args(["rev-parse", "HEAD"])
        .output()
        .unwrap();
    let head = String::from_utf8_lossy(&head.stdout).trim().to_owned();
    let commit = summary["git_commit"].as_str().unwrap();
    assert!(
        commit == head || commit == format!("{head}-dirty"),
        "{commit} vs HEAD {head}"
    );
    // The two seeds are different runs.
    assert_ne!(
        metrics_without_timing(&dir.join("jobs1/runs/Pusher-ppo-s0")),
        metrics_without_timing(&dir.join("jobs1/runs/Pusher-ppo-s1"))
    );
    results_draw_the_best_seed_from_its_run_folder(grid, &dir.join("jobs2"));
}

/// `softmanip results GRID --gifs --metric ...`: the table from the summaries, and the best seed's
/// evaluation episode as a GIF and training metrics as plots where the run folders are at hand (a
/// note, not a failure, where they are not).
// One scenario (~125 lines): the same results command with and without the run folders at hand.
fn results_draw_the_best_seed_from_its_run_folder(grid: &str, target: &Path) {
    let results = target.join("results");
    let report = |runs: &Path| {
        let out = softmanip(&[
            "results",
            grid,
            "--results",
            results.to_str().unwrap(),
            "--runs",
            runs.to_str().unwrap(),
            "--gifs",
            "--metric",
            "losses/value_loss",
            "--metric",
            "charts/action_std:log",
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        (
            std::fs::read_to_string(results.join("two.md")).unwrap(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let (md, _) = report(&target.join("runs"));
    let best = |s: &str| -> f64 {
        let v: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(results.join(format!("two/{s}.json"))).unwrap(),
        )
        .unwrap();
        v["eval"]["mean_return"].as_f64().unwrap()
    };
    let seed = if best("Pusher-ppo-s1") > best("Pusher-ppo-s0") {
        1
    } else {
        0
    };
    assert!(
        md.contains(&format!(
            "Pusher-v0, ppo, seed {seed}: ![Pusher-v0 ppo](two/best-pusher-ppo.gif)"
        )),
        "{md}"
    );
    let gif = std::fs::read(results.join("two/best-pusher-ppo.gif")).unwrap();
    assert_eq!(&gif[..6], b"GIF89a");
    for plot in [
        "losses_value_loss-pusher.png",
        "charts_action_std-pusher.png",
    ] {
        assert!(md.contains(&format!("](two/{plot})")), "{md}");
        let png = std::fs::read(results.join("two").join(plot)).unwrap();
        assert_eq!(&png[1..4], b"PNG", "{plot}");
    }
    std::fs::remove_file(results.join("two/best-pusher-ppo.gif")).unwrap();
    let (md, stderr) = report(&target.join("elsewhere"));
    assert!(
        stderr.contains("Pusher-v0, ppo: no run folder here, so no GIF"),
        "{stderr}"
    );
    assert!(
        stderr.contains(
            "Pusher-v0: no run here has losses/value_loss (in its summary or folder), so no plot"
        ),
        "{stderr}"
    );
    assert!(
        !md.contains(".gif") && !md.contains("losses_value_loss"),
        "{md}"
    );
    assert!(!results.join("two/losses_value_loss-pusher.png").exists());
    assert!(!results.join("two/best-pusher-ppo.gif").exists());
    // The summaries keep the diagnostics, so those plots come back without the run folders...
    assert!(md.contains("](two/charts_action_std-pusher.png)"), "{md}");
    let out = softmanip(&["results", grid, "--results", results.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let md = std::fs::read_to_string(results.join("two.md")).unwrap();
    for plot in [
        "charts_action_std-pusher.png",
        "losses_explained_variance-pusher.png",
    ] {
        assert!(md.contains(&format!("](two/{plot})")), "{md}");
    }
    // ... and `summarize --diagnostics` rewrites them alone from a run folder.
    let path = results.join("two/Pusher-ppo-s0.json");
    let before: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let mut stripped = before.clone();
    stripped.as_object_mut().unwrap().remove("diagnostics");
    stripped["git_commit"] = "0ld".into();
    std::fs::write(&path, stripped.to_string()).unwrap();
    let out = softmanip(&[
        "experiment",
        "summarize",
        target.join("runs/Pusher-ppo-s0").to_str().unwrap(),
        "--grid",
        grid,
        "--results",
        results.to_str().unwrap(),
        "--diagnostics",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let after: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(after["diagnostics"], before["diagnostics"]);
    assert!(
        after["diagnostics"]["charts/action_std"]
            .as_array()
            .unwrap()
            .len()
            > 10
    );
    assert_eq!(
        after["git_commit"], "0ld",
        "--diagnostics keeps every other field"
    );
}

#[test]
fn a_listing_piped_into_head_ends_quietly() {
    use std::io::{BufRead, BufReader};
    // 4,000 jobs: more listing than a pipe buffers, so the writer meets the closed pipe.
    let dir = scratch_dir("experiment_pipe");
    let grid = dir.join("big.toml");
    std::fs::write(
        &grid,
        r#"tasks = ["Pusher-v0", "Carrier-v0", "Lifter-v0", "Catcher-v0", "Thrower-v0"]
methods = ["ppo", "gsde", "rnd", "decomposed-rnd", "e3b", "pseudo-counts", "disagreement", "ngu"]
seeds = "0-99"
steps = 1000
"#,
    )
    .unwrap();
    let runs = dir.join("runs");
    let mut child = Command::new(env!("CARGO_BIN_EXE_softmanip"))
        .args(["experiment", "plan", grid.to_str().unwrap(), "--out"])
        .arg(&runs)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    assert!(first.contains("job"), "{first}");
    // The reader is gone (as `| head -1` leaves it) with most of the listing still to write.
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn experiment_selection_errors_are_one_line_with_exit_code_2() {
    let cases: [(&[&str], &str); 4] = [
        (
            &["experiment", "plan", "table1", "--tasks", "Walker-v0"],
            "\"Walker-v0\" is not in grid table1",
        ),
        (
            &["experiment", "plan", "table1", "--seeds", "4-2"],
            "--seeds",
        ),
        (
            &["experiment", "plan", "nosuchgrid"],
            "neither table1, table4, beta nor a TOML file",
        ),
        (
            &["experiment", "run", "table1", "--job", "400", "--quiet"],
            "--job 400: the plan has jobs 0 to 399",
        ),
    ];
    for (args, needle) in cases {
        let out = softmanip(args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    }
}
