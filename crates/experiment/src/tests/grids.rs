//! Grids: the presets, narrowing, shards, the Slurm array script, and grid files checked before
//! anything runs.

use std::collections::BTreeSet;

use clap::Parser;
use softmanip_run::Method;

use super::{grid, select, temp_dir, Grid, RunArgs, Shard};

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
