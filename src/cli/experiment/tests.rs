//! Tests of the experiment commands: grids, shards, Slurm, locks, runs, imports and results.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use clap::Parser;
use softmanip_run::Method;

use super::grid::{self, Grid, Shard};
use super::lock::RunLock;
use super::report::Report;
use super::runner::{run_job, run_pool, Outcome, RunContext};
use super::summary::{self, EvalSummary, Summary};
use super::{select, RunArgs};

/// A scratch folder removed when the test ends.
struct TempDir(PathBuf);

impl std::ops::Deref for TempDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn temp_dir(name: &str) -> TempDir {
    let dir = std::env::temp_dir().join(format!(
        "softmanip-experiment-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    TempDir(dir)
}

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

#[derive(Parser)]
struct RunCli {
    #[command(flatten)]
    run: RunArgs,
}

#[test]
fn presets_follow_the_paper() {
    let t1 = Grid::load("table1").unwrap();
    let jobs = t1.jobs().unwrap();
    assert_eq!(jobs.len(), 8 * 5 * 10);
    let names: BTreeSet<&str> = jobs.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names.len(), jobs.len(), "run names are unique");
    let j = jobs
        .iter()
        .find(|j| j.name == "Carrier-decomposed-rnd-s7")
        .unwrap();
    assert_eq!(j.config.body, "carrier_bot");
    assert_eq!(j.config.total_steps, 1_000_000);
    assert_eq!(j.config.params.intrinsic.beta, 1.0);
    assert_eq!(j.config.params, softmanip_run::Params::default());
    assert_eq!(j.eval_episodes, 10);
    let t4 = Grid::load("table4").unwrap().jobs().unwrap();
    assert_eq!(t4.len(), 5 * 5 * 10);
    let j = t4
        .iter()
        .find(|j| j.name == "Lifter-decomposed-rnd-lo0.7-lr0.3-s2")
        .unwrap();
    assert_eq!(
        (
            j.config.params.intrinsic.lambda_object,
            j.config.params.intrinsic.lambda_robot
        ),
        (0.7, 0.3)
    );
    assert_eq!(j.config.method, Method::DecomposedRnd);
    let beta = Grid::load("beta").unwrap().jobs().unwrap();
    assert_eq!(
        beta.len(),
        2 * 2 * 5 * 5,
        "rnd and decomposed-rnd, two β, five tasks, seeds 0-4"
    );
    let j = beta
        .iter()
        .find(|j| j.name == "Thrower-decomposed-rnd-beta0.01-s4")
        .unwrap();
    assert_eq!(j.config.params.intrinsic.beta, 0.01);
    assert_eq!(j.config.total_steps, 1_000_000);
    assert!(Grid::load("table9")
        .unwrap_err()
        .to_string()
        .contains("table9"));
}

#[test]
fn narrowing_keeps_grid_order_and_rejects_what_the_grid_lacks() {
    let mut g = Grid::load("table1").unwrap();
    let tasks = vec!["Carrier-v0".to_string(), "Pusher-v0".to_string()];
    g.narrow(
        Some(&[3, 0, 1]),
        Some(&tasks),
        Some(&[Method::Rnd, Method::Ppo]),
    )
    .unwrap();
    let jobs = g.jobs().unwrap();
    assert_eq!(jobs.len(), 3 * 2 * 2);
    assert_eq!(jobs[0].name, "Pusher-ppo-s0");
    assert_eq!(jobs[1].name, "Pusher-rnd-s0");
    assert_eq!(jobs[2].name, "Carrier-ppo-s0");
    assert_eq!(jobs.last().unwrap().name, "Carrier-rnd-s3");
    assert!(jobs.iter().enumerate().all(|(i, j)| j.index == i));
    let mut g = Grid::load("table4").unwrap();
    let err = g
        .narrow(None, None, Some(&[Method::Ppo]))
        .unwrap_err()
        .to_string();
    assert!(err.contains("--methods") && err.contains("Ppo"), "{err}");
    let mut g = Grid::load("table1").unwrap();
    assert!(g
        .narrow(Some(&[10]), None, None)
        .unwrap_err()
        .to_string()
        .contains("--seeds"));
    assert_eq!(grid::parse_seeds("0-2,7").unwrap(), vec![0, 1, 2, 7]);
    assert!(grid::parse_seeds("3-1").is_err());
    assert!(grid::parse_seeds("x").is_err());
}

#[test]
fn shards_are_disjoint_and_cover_the_grid() {
    let jobs = Grid::load("table1").unwrap().jobs().unwrap();
    for n in [1, 2, 3, 7, 400, 401] {
        let mut seen = vec![0; jobs.len()];
        for i in 0..n {
            let shard = Shard { index: i, count: n };
            for j in jobs.iter().filter(|j| shard.contains(j)) {
                seen[j.index] += 1;
            }
        }
        assert!(seen.iter().all(|&c| c == 1), "{n} shards");
    }
    assert_eq!(
        "2/5".parse::<Shard>().unwrap(),
        Shard { index: 2, count: 5 }
    );
    for bad in ["5/5", "1/0", "1", "a/b"] {
        assert!(bad.parse::<Shard>().is_err(), "{bad}");
    }
}

#[test]
fn slurm_script_has_one_array_task_per_job() {
    let cli = RunCli::try_parse_from([
        "run",
        "table1",
        "--seeds",
        "0-4",
        "--tasks",
        "Pusher-v0,Carrier-v0",
    ])
    .unwrap();
    let (g, jobs, run_args, out) = select(&cli.run.selection).unwrap();
    assert_eq!(jobs.len(), 80);
    let script = grid::slurm_script(&g, jobs.len(), &run_args, &out);
    let lines: Vec<&str> = script.lines().collect();
    assert_eq!(lines[0], "#!/bin/bash");
    // sbatch reads #SBATCH lines only before the first command.
    let first_command = lines.iter().position(|l| !l.starts_with('#')).unwrap();
    let directives: Vec<&str> = lines
        .iter()
        .filter(|l| l.starts_with("#SBATCH"))
        .copied()
        .collect();
    assert!(
        lines[..first_command]
            .iter()
            .filter(|l| l.starts_with("#SBATCH"))
            .count()
            == directives.len()
    );
    assert!(directives.contains(&"#SBATCH --array=0-79"), "{script}");
    assert!(directives
        .iter()
        .all(|d| d.starts_with("#SBATCH --") && !d.contains(' ') || d.split_once(' ').is_some()));
    let exec = lines.iter().find(|l| l.starts_with("exec ")).unwrap();
    let words: Vec<&str> = exec.split_whitespace().collect();
    assert_eq!(
        &words[..4],
        &[
            "exec",
            "\"${SOFTMANIP_BIN:-softmanip}\"",
            "experiment",
            "run"
        ]
    );
    assert_eq!(
        &words[words.len() - 2..],
        &["--job", "\"$SLURM_ARRAY_TASK_ID\""]
    );
    // Every array index selects a different job of the same plan.
    let mut names = BTreeSet::new();
    for k in 0..jobs.len() {
        let mut argv = vec!["run".to_string()];
        argv.extend(words[4..words.len() - 1].iter().map(|w| w.to_string()));
        argv.push(k.to_string());
        let cli = RunCli::try_parse_from(&argv).unwrap();
        assert_eq!(cli.run.job, Some(k));
        let (_, again, _, _) = select(&cli.run.selection).unwrap();
        assert_eq!(again, jobs);
        names.insert(again[k].name.clone());
    }
    assert_eq!(names.len(), jobs.len());
}

#[test]
fn grid_files_are_checked_before_anything_runs() {
    let dir = temp_dir("bad-grids");
    let cases = [
        (
            "tasks = [\"Pusher-v0\"]\nmethods = [\"ppo\"]\nseeds = [0]\nsteppes = 3\n",
            "steppes",
        ),
        (
            "tasks = [\"Pusher-v0\"]\nmethods = [\"pop\"]\nseeds = [0]\n",
            "pop",
        ),
        (
            "tasks = [\"Pusher-v0\"]\nmethods = [\"ppo\"]\nseeds = [0]\n[set]\nbetta = 1\n",
            "betta",
        ),
        (
            "tasks = [\"Nope-v0\"]\nmethods = [\"ppo\"]\nseeds = [0]\n",
            "Nope-v0",
        ),
        (
            "tasks = [\"Pusher-v0\"]\nmethods = [\"ppo\"]\nseeds = [0, 0]\n",
            "twice",
        ),
    ];
    for (i, (text, needle)) in cases.iter().enumerate() {
        let path = dir.join(format!("g{i}.toml"));
        std::fs::write(&path, text).unwrap();
        let err = format!("{:#}", Grid::load(path.to_str().unwrap()).unwrap_err());
        assert!(
            err.contains(needle) && err.contains(&format!("g{i}.toml")),
            "{err}"
        );
    }
    let path = dir.join("vars.toml");
    std::fs::write(
        &path,
        "name = \"abl\"\ntasks = [\"Pusher-v0\"]\nmethods = [\"decomposed-rnd\"]\nseeds = [0]\nsteps = 64\n[bodies]\n\"Pusher-v0\" = \"carry_bot\"\n[set.rnd]\nlearning_rate = 0.002\n[[variants]]\nname = \"even\"\nset = { lambda_object = 0.5, lambda_robot = 0.5 }\n",
    )
    .unwrap();
    let jobs = Grid::load(path.to_str().unwrap()).unwrap().jobs().unwrap();
    assert_eq!(jobs.len(), 1);
    assert_eq!(jobs[0].name, "Pusher-decomposed-rnd-even-s0");
    assert_eq!(jobs[0].config.body, "carry_bot");
    assert_eq!(jobs[0].config.params.intrinsic.rnd.learning_rate, 0.002);
    assert_eq!(jobs[0].config.params.intrinsic.lambda_object, 0.5);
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

fn hand_summary(
    grid: &str,
    task: &str,
    method: &str,
    variant: &str,
    seed: u64,
    ret: f64,
    lambdas: (f64, f64),
) -> Summary {
    Summary {
        grid: grid.into(),
        run: format!("{task}-{method}{variant}-s{seed}"),
        task: task.into(),
        method: method.into(),
        variant: variant.into(),
        seed,
        config: serde_json::json!({"params": {"lambda_object": lambdas.0, "lambda_robot": lambdas.1}}),
        eval: EvalSummary {
            mean_return: ret,
            std_return: 0.0,
            episodes: 10,
            seed: Some(0),
        },
        eval_stochastic: None,
        curve: (0..=10)
            .map(|i| (i * 1000, ret * i as f64 / 10.0 + seed as f64 * 0.1))
            .collect(),
        steps: 10_000,
        wall_time_s: 100.0,
        steps_per_s: 100.0,
        git_commit: "c0ffee".into(),
        diagnostics: Default::default(),
        source: "hand-made".into(),
    }
}

fn is_png(path: &Path) -> bool {
    std::fs::read(path).is_ok_and(|b| b.len() > 1000 && b.starts_with(b"\x89PNG\r\n\x1a\n"))
}

#[test]
fn results_tables_and_plots_from_hand_made_summaries() {
    let g = Grid::load("table1").unwrap();
    let mut runs = Vec::new();
    for (seed, (a, b)) in [(1.0, 2.0), (2.0, 4.0), (3.0, 6.0), (4.0, 8.0), (5.0, 10.0)]
        .into_iter()
        .enumerate()
    {
        runs.push(hand_summary(
            "table1",
            "Pusher-v0",
            "ppo",
            "",
            seed as u64,
            a,
            (0.9, 0.1),
        ));
        runs.push(hand_summary(
            "table1",
            "Pusher-v0",
            "rnd",
            "",
            seed as u64,
            b,
            (0.9, 0.1),
        ));
    }
    runs.push(hand_summary(
        "table1",
        "Carrier-v0",
        "ppo",
        "",
        0,
        7.0,
        (0.9, 0.1),
    ));
    let report = Report::new(&g, &runs, &[]).unwrap();
    let md = report.markdown();
    let row = |label: &str| {
        md.lines()
            .find(|l| l.starts_with(&format!("| {label} |")))
            .unwrap()
            .to_string()
    };
    // Paper layout: methods as rows in the paper's order, tasks as columns.
    assert!(
        md.contains("| Algorithm | Pusher-v0 | Carrier-v0 |"),
        "{md}"
    );
    assert!(md.find("| Vanilla PPO |").unwrap() < md.find("| RND |").unwrap());
    // ppo: mean 3, sample std √2.5; rnd: mean 6, std √10; rnd is best on Pusher.
    assert!(
        row("Vanilla PPO").contains("3.00 ± 1.58 (n=5) · paper 6.59 ± 0.38"),
        "{md}"
    );
    assert!(
        row("Vanilla PPO").contains("**7.00** (n=1) · paper 6.76 ± 0.90"),
        "{md}"
    );
    assert!(
        row("RND").contains("**6.00 ± 3.16** (n=5) · paper 5.66 ± 0.78"),
        "{md}"
    );
    // The last 10 % of ppo's curves are the points at 9k and 10k steps: 0.95·(seed + 1) + 0.1·seed
    // on average, so 3.05 ± 1.05·√2.5 over seeds 0–4.
    let finals = &md[md.find("## Final training return").unwrap()..md.find("## IQM").unwrap()];
    assert!(
        finals.contains("| Vanilla PPO | 3.05 ± 1.66 (n=5) | 6.65 (n=1) |"),
        "{finals}"
    );
    // IQM of 2,4,6,8,10 drops one value at each end: 6.
    let iqm_section = &md[md.find("## IQM").unwrap()..md.find("## Welch").unwrap()];
    assert!(iqm_section.contains("| RND | 6.00 ["), "{iqm_section}");
    // Welch: t = 3/√2.5 = 1.90, df = 6.25/1.0625 = 5.9.
    let welch = &md[md.find("## Welch").unwrap()..md.find("## Compute").unwrap()];
    let (_, _, p) =
        super::stats::welch_t_test(&[2.0, 4.0, 6.0, 8.0, 10.0], &[1.0, 2.0, 3.0, 4.0, 5.0])
            .unwrap();
    assert!(
        welch.contains(&format!("| RND | p = {p:.3} (t = 1.90, df = 5.9) | — |")),
        "{welch}"
    );
    assert!(
        welch.contains("| Vanilla PPO | (baseline) | (baseline) |"),
        "{welch}"
    );
    // Two rows: Welch's ANOVA is the t-test squared; Carrier has one seed of one row, no test.
    let anova = &md[md.find("## Do the rows differ?").unwrap()..md.find("## Compute").unwrap()];
    assert!(
        anova.contains(&format!(
            "- Pusher-v0: F = 3.60 (df = 1, 5.9), p = {p:.3} over 2 rows"
        )),
        "{anova}"
    );
    assert!(
        anova.contains("- Carrier-v0: — (fewer than two rows"),
        "{anova}"
    );
    let dir = temp_dir("plots");
    super::plots::learning_curves(&report, "Pusher-v0", &dir.join("c.png")).unwrap();
    super::plots::bars_vs_paper(&report, &dir.join("b.png")).unwrap();
    assert!(is_png(&dir.join("c.png")) && is_png(&dir.join("b.png")));
    // The mean curve of the band: seeds offset by 0.1 each, so the mean at step 0 is 0.2.
    let cell = &report.cells[&(
        super::report::RowKey {
            method: "ppo".into(),
            variant: String::new(),
        },
        "Pusher-v0".into(),
    )];
    let curve = super::plots::mean_curve(&cell.runs);
    assert_eq!(curve.len(), 100);
    assert!(
        (curve[0].1 - 0.2).abs() < 1e-12 && (curve[99].1 - 3.2).abs() < 1e-12,
        "{:?}",
        (curve[0], curve[99])
    );
}

#[test]
fn table4_results_compare_with_table_iv_and_plot_against_lambda() {
    let g = Grid::load("table4").unwrap();
    let mut runs = Vec::new();
    for &(lo, lr) in &grid::TABLE4_LAMBDAS {
        for seed in 0..3 {
            let variant = grid::lambda_variant_name(lo, lr);
            runs.push(hand_summary(
                "table4",
                "Carrier-v0",
                "decomposed-rnd",
                &variant,
                seed,
                10.0 * lo + seed as f64,
                (lo, lr),
            ));
        }
    }
    let ppo: Vec<Summary> = (0..3)
        .map(|s| {
            hand_summary(
                "table1",
                "Carrier-v0",
                "ppo",
                "",
                s,
                5.0 + s as f64,
                (0.9, 0.1),
            )
        })
        .collect();
    let report = Report::new(&g, &runs, &ppo).unwrap();
    let md = report.markdown();
    assert!(md.contains("| (λo, λr) | Carrier-v0 |"), "{md}");
    assert!(
        md.contains("| lo0.95-lr0.05 | **10.50 ± 1.00** (n=3) · paper 7.07 ± 1.51 |"),
        "{md}"
    );
    assert!(
        md.contains("| lo0.6-lr0.4 | 7.00 ± 1.00 (n=3) · paper 5.87 ± 2.34 |"),
        "{md}"
    );
    // PPO comes from Table I's summaries: 7.0 ± 1 against 6.0 ± 1 gives t = 1.22, df = 4.
    assert!(md.contains("(PPO from grid table1's summaries)"));
    assert!(
        md.contains("| lo0.6-lr0.4 | p = 0.288 (t = 1.22, df = 4.0) |"),
        "{md}"
    );
    let dir = temp_dir("lambda");
    super::plots::return_vs_lambda(&report, &dir.join("l.png")).unwrap();
    assert!(is_png(&dir.join("l.png")));
}

#[test]
fn curves_are_subsampled_to_at_most_200_points() {
    let points: Vec<u64> = (0..1000).collect();
    let kept = summary::subsample(&points, summary::MAX_CURVE_POINTS);
    assert_eq!(kept.len(), 200);
    assert_eq!((kept[0], kept[199]), (0, 999));
    assert!(kept.windows(2).all(|w| w[0] < w[1]));
    assert_eq!(summary::subsample(&points[..50], 200).len(), 50);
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
fn results_find_run_folders_of_own_imported_and_copied_runs() {
    let args = |runs: Option<&str>| super::ResultsArgs {
        grid: "table4".into(),
        results: PathBuf::from("docs/results"),
        gifs: true,
        metrics: Vec::new(),
        runs: runs.map(PathBuf::from),
    };
    let mut s = hand_summary(
        "table4",
        "Pusher-v0",
        "decomposed-rnd",
        "x",
        0,
        1.0,
        (0.9, 0.1),
    );
    s.run = "Pusher-decomposed-rnd-lo0.9-lr0.1-s0".into();
    let folder = |a: &super::ResultsArgs, s: &Summary| super::run_folder(a, "table4", s);
    s.source = "experiment run".into();
    assert_eq!(
        folder(&args(None), &s),
        Path::new("runs/table4/Pusher-decomposed-rnd-lo0.9-lr0.1-s0")
    );
    assert_eq!(
        folder(&args(Some("/r/t4")), &s),
        Path::new("/r/t4/Pusher-decomposed-rnd-lo0.9-lr0.1-s0")
    );
    s.source = "imported from /old/Pusher-0".into();
    assert_eq!(folder(&args(None), &s), Path::new("/old/Pusher-0"));
    // A copy of Table I's run lives in Table I's folder, beside this grid's.
    s.source = "same settings as table1/Pusher-decomposed-rnd-s0 (experiment run)".into();
    assert_eq!(
        folder(&args(None), &s),
        Path::new("runs/table1/Pusher-decomposed-rnd-s0")
    );
    assert_eq!(
        folder(&args(Some("/r/t4")), &s),
        Path::new("/r/table1/Pusher-decomposed-rnd-s0")
    );
    s.source = "same settings as table1/Pusher-decomposed-rnd-s0 (imported from runs/q/P0)".into();
    assert_eq!(folder(&args(None), &s), Path::new("runs/q/P0"));
}
