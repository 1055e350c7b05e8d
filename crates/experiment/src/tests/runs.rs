//! Running jobs: locks, determinism across workers and interruptions, runs imported from
//! elsewhere, and a job another grid already ran.

use std::path::{Path, PathBuf};

use clap::Parser;

use super::{run_job, run_pool, summary, temp_dir, Grid, Outcome, RunContext, RunLock};

/// Two tasks × two methods × two seeds of a few hundred steps: seconds to run.
const TINY_GRID: &str = r#"
tasks = ["Pusher-v0", "Carrier-v0"]
methods = ["ppo", "rnd"]
seeds = "0-1"
steps = 128
eval_episodes = 1
[set]
n_steps = 64
batch_size = 32
n_epochs = 1
obs_warmup_steps = 16
"#;

fn tiny_grid(dir: &Path) -> PathBuf {
    let path = dir.join("tiny.toml");
    std::fs::write(&path, TINY_GRID).unwrap();
    path
}

#[test]
fn a_lock_refuses_a_second_runner_and_a_dead_holder_is_taken_over() {
    let dir = temp_dir("lock");
    let path = dir.join("run.lock");
    let first = RunLock::try_acquire(&path).unwrap().unwrap();
    let holder = RunLock::try_acquire(&path)
        .unwrap()
        .err()
        .expect("second runner refused");
    assert!(
        holder.contains(&format!("pid {}", std::process::id())),
        "{holder}"
    );
    drop(first);
    drop(
        RunLock::try_acquire(&path)
            .unwrap()
            .expect("free after release"),
    );
    // A file left by a runner that died (no flock held) does not block.
    std::fs::write(&path, "pid 999999999 on elsewhere\n").unwrap();
    assert!(RunLock::try_acquire(&path).unwrap().is_ok());
}

fn context(dir: &Path, grid: &str) -> RunContext {
    RunContext {
        grid: grid.to_string(),
        out: dir.join("runs"),
        summaries: dir.join("results").join(grid),
        git_commit: "test".to_string(),
    }
}

#[test]
fn a_locked_job_is_left_alone() {
    let dir = temp_dir("locked-job");
    let g = Grid::load(tiny_grid(&dir).to_str().unwrap()).unwrap();
    let jobs = g.jobs().unwrap();
    let ctx = context(&dir, &g.name);
    std::fs::create_dir_all(&ctx.out).unwrap();
    let _held = RunLock::try_acquire(&ctx.out.join(format!("{}.lock", jobs[0].name)))
        .unwrap()
        .unwrap();
    let outcome = run_job(&ctx, &jobs[0], &mut |_| {}).unwrap();
    assert!(matches!(outcome, Outcome::Locked(_)), "{outcome:?}");
    assert!(!ctx.out.join(&jobs[0].name).exists());
    let report = run_pool(&ctx, &jobs[..1], 1, false);
    assert_eq!(report.locked.len(), 1);
    assert_eq!(report.locked[0].0, jobs[0].name);
    assert!(report.locked[0]
        .1
        .contains(&format!("pid {}", std::process::id())));
}

/// metrics.jsonl without its wall-clock fields.
fn metrics_without_timing(run: &Path) -> Vec<serde_json::Value> {
    softmanip_run::metrics_without_timing(run).unwrap()
}

#[test]
fn the_same_seeds_give_the_same_numbers_whatever_the_workers_and_interruptions() {
    let dir = temp_dir("determinism");
    let g = Grid::load(tiny_grid(&dir).to_str().unwrap()).unwrap();
    let jobs = g.jobs().unwrap();
    let serial = context(&dir.join("serial"), &g.name);
    let report = run_pool(&serial, &jobs, 1, false);
    assert!(report.failed.is_empty(), "{:?}", report.failed);
    assert_eq!(report.finished, jobs.len());
    // Two workers, and one run interrupted after its first update (a kill between checkpoints).
    let parallel = context(&dir.join("parallel"), &g.name);
    let job = &jobs[1];
    let env = softmanip_sim::make(&job.config.task, &job.config.body).unwrap();
    let mut trainer =
        softmanip_ppo::Trainer::new(job.config.clone(), &parallel.out.join(&job.name), vec![env])
            .unwrap();
    trainer.run(Some(1), false).unwrap();
    drop(trainer);
    // As the runner stamps a run it starts; another build's stamp is refused (below).
    let stamp = parallel.out.join(&job.name).join(crate::runner::BUILD_FILE);
    std::fs::write(&stamp, format!("{}\n", parallel.git_commit)).unwrap();
    let report = run_pool(&parallel, &jobs, 2, false);
    assert!(report.failed.is_empty(), "{:?}", report.failed);
    for j in &jobs {
        let a = summary::read_summaries(&serial.summaries).unwrap();
        let b = summary::read_summaries(&parallel.summaries).unwrap();
        let (a, b) = (
            a.iter().find(|s| s.run == j.name).unwrap(),
            b.iter().find(|s| s.run == j.name).unwrap(),
        );
        assert_eq!(
            (&a.eval, &a.curve, a.steps),
            (&b.eval, &b.curve, b.steps),
            "{}",
            j.name
        );
        assert_eq!(
            metrics_without_timing(&serial.out.join(&j.name)),
            metrics_without_timing(&parallel.out.join(&j.name)),
            "{}",
            j.name
        );
    }
    // A second pass finds everything done and trains nothing.
    let report = run_pool(&parallel, &jobs, 2, false);
    assert_eq!((report.finished, report.already_done), (0, jobs.len()));
    // The grid changed (more steps): its old summaries are an error, not a finished job.
    let mut longer = jobs[0].clone();
    longer.config.total_steps = 192;
    let err = format!(
        "{:#}",
        run_job(&parallel, &longer, &mut |_| {}).unwrap_err()
    );
    assert!(
        err.contains("other settings") && err.contains(&longer.name),
        "{err}"
    );
}

#[test]
fn finished_runs_from_elsewhere_are_imported_as_summaries() {
    let dir = temp_dir("import");
    let g = Grid::load(tiny_grid(&dir).to_str().unwrap()).unwrap();
    let jobs = g.jobs().unwrap();
    // Trained and evaluated as the lead's queue does it, with plain `train` and `eval`.
    let job = &jobs[2];
    let run = dir.join("queue").join(&job.name);
    let argv = [
        "train",
        "--task",
        "Carrier-v0",
        "--method",
        "ppo",
        "--steps",
        "128",
        "--seed",
        "0",
        "--quiet",
        "--out",
        run.to_str().unwrap(),
    ];
    #[derive(Parser)]
    struct TrainCli {
        #[command(flatten)]
        train: softmanip_ppo::TrainArgs,
    }
    let mut train = TrainCli::try_parse_from(argv).unwrap().train;
    train.overrides = [
        "n_steps=64",
        "batch_size=32",
        "n_epochs=1",
        "obs_warmup_steps=16",
    ]
    .map(String::from)
    .to_vec();
    softmanip_ppo::run_train(train).unwrap();
    let eval = softmanip_ppo::evaluate_run(&run, 1, 0, softmanip_ppo::ActionChoice::Deterministic)
        .unwrap();
    std::fs::write(
        run.join("eval.json"),
        serde_json::json!({"mean_return": eval.mean_return, "std_return": eval.std_return, "episodes": 1}).to_string(),
    )
    .unwrap();
    let found = summary::job_of_run(&jobs, &run).unwrap();
    assert_eq!(found.name, job.name);
    let imported = summary::summarize(&g.name, found, &run, "c0ffee", "imported").unwrap();
    // The same job run by `experiment run` gives the same summary numbers.
    let ctx = context(&dir, &g.name);
    assert_eq!(run_job(&ctx, job, &mut |_| {}).unwrap(), Outcome::Finished);
    let ours = summary::read_summaries(&ctx.summaries).unwrap().remove(0);
    assert_eq!(
        (imported.eval.mean_return, &imported.curve, imported.steps),
        (ours.eval.mean_return, &ours.curve, ours.steps)
    );
    assert_eq!(imported.config, ours.config);
    // `experiment run` also evaluates with sampled actions; the imported eval.json had none.
    assert_eq!(imported.eval_stochastic, None);
    let stochastic = ours.eval_stochastic.expect("a stochastic evaluation");
    assert_eq!(stochastic.episodes, 1);
    assert_ne!(stochastic.mean_return, ours.eval.mean_return);
    // A run with other settings is refused, naming the setting.
    let other = Grid::load("table1").unwrap().jobs().unwrap();
    let err = format!("{:#}", summary::job_of_run(&other, &run).unwrap_err());
    assert!(
        err.contains("n_steps") && err.contains("total_steps"),
        "{err}"
    );
}

#[test]
fn a_job_another_grid_already_ran_is_copied_not_trained_again() {
    let dir = temp_dir("twins");
    let g = Grid::load(tiny_grid(&dir).to_str().unwrap()).unwrap();
    let jobs = g.jobs().unwrap();
    let first = context(&dir, &g.name);
    assert_eq!(
        run_job(&first, &jobs[3], &mut |_| {}).unwrap(),
        Outcome::Finished
    );
    // A second grid whose variant restates a default: its job is the same run under another name.
    let path = dir.join("again.toml");
    let text = TINY_GRID.replace(
        "[set]",
        "[[variants]]\nname = \"same\"\nset = { lambda_object = 0.9 }\n[set]",
    );
    std::fs::write(&path, text).unwrap();
    let g2 = Grid::load(path.to_str().unwrap()).unwrap();
    let jobs2 = g2.jobs().unwrap();
    let twin = jobs2.iter().find(|j| j.config == jobs[3].config).unwrap();
    let second = context(&dir, &g2.name);
    let outcome = run_job(&second, twin, &mut |_| {}).unwrap();
    assert_eq!(outcome, Outcome::Reused(format!("tiny/{}", jobs[3].name)));
    assert!(!second.out.join(&twin.name).exists(), "nothing trained");
    let (a, b) = (
        summary::read_summaries(&first.summaries).unwrap().remove(0),
        summary::read_summaries(&second.summaries)
            .unwrap()
            .remove(0),
    );
    assert_eq!(
        (&a.eval, &a.curve, &a.config),
        (&b.eval, &b.curve, &b.config)
    );
    assert_eq!(
        (b.grid.as_str(), b.run.as_str(), b.variant.as_str()),
        ("again", twin.name.as_str(), "same")
    );
    assert!(
        b.source.starts_with("same settings as tiny/"),
        "{}",
        b.source
    );
}

#[test]
fn a_run_started_by_another_build_is_not_resumed() {
    let dir = temp_dir("other-build");
    let g = Grid::load(tiny_grid(&dir).to_str().unwrap()).unwrap();
    let job = &g.jobs().unwrap()[0];
    let ctx = context(&dir.join("runs"), &g.name);
    let run = ctx.out.join(&job.name);
    let env = softmanip_sim::make(&job.config.task, &job.config.body).unwrap();
    let mut trainer = softmanip_ppo::Trainer::new(job.config.clone(), &run, vec![env]).unwrap();
    trainer.run(Some(1), false).unwrap();
    drop(trainer);
    let stamp = run.join(crate::runner::BUILD_FILE);
    for started in [Some("0ther00"), None] {
        match started {
            Some(build) => std::fs::write(&stamp, format!("{build}\n")).unwrap(),
            None => std::fs::remove_file(&stamp).unwrap(),
        }
        let err = format!("{:#}", run_job(&ctx, job, &mut |_| {}).unwrap_err());
        let named = started.unwrap_or("(not recorded)");
        assert!(
            err.contains(named) && err.contains(&ctx.git_commit) && err.contains("move it away"),
            "{err}"
        );
        assert!(!summary::is_done(&ctx.summaries, job).unwrap());
    }
    // Its own build resumes it and finishes the job.
    std::fs::write(&stamp, format!("{}\n", ctx.git_commit)).unwrap();
    run_job(&ctx, job, &mut |_| {}).unwrap();
    assert!(summary::is_done(&ctx.summaries, job).unwrap());
}
