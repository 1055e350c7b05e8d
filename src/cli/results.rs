//! `softmanip results`: aggregates finished runs into the Table I-style summary and learning-curve
//! plots (mean over seeds), beside the paper's figures.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use clap::Args;
use serde_json::Value;

use super::CliResult;

#[derive(Debug, Args)]
pub struct ResultsArgs {
    /// Directory whose subdirectories are runs (`softmanip train --out`), each with `eval.json`.
    #[arg(long, default_value = "runs/table1")]
    runs: PathBuf,
    /// Where to write `results.md`, one `<task>.png` per task and one GIF per task and method.
    #[arg(long, default_value = "docs/results")]
    out: PathBuf,
    /// No GIFs of the best seeds' evaluation episodes.
    #[arg(long)]
    no_gifs: bool,
}

/// The paper's Table I (final evaluation return) for the methods we implement.
fn paper_figure(task: &str, method: &str) -> Option<f64> {
    Some(match (task, method) {
        ("Pusher-v0", "ppo") => 6.59,
        ("Pusher-v0", "rnd") => 5.66,
        ("Pusher-v0", "decomposed-rnd") => 6.86,
        ("Carrier-v0", "ppo") => 6.76,
        ("Carrier-v0", "rnd") => 2.88,
        ("Carrier-v0", "decomposed-rnd") => 7.27,
        _ => return None,
    })
}

/// Runs are grouped by (task, method with its β when not the default).
type GroupKey = (String, String);
/// Per task: (method, mean learning curve) series for one plot.
type TaskCurves<'a> = BTreeMap<&'a str, Vec<(&'a str, Vec<(u64, f64)>)>>;

struct Run {
    dir: PathBuf,
    seed: u64,
    steps: u64,
    eval: f64,
    curve: Vec<(u64, f64)>,
}

fn read_json(path: &Path) -> Result<Value, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("malformed {}: {e}", path.display()))
}

fn read_run(dir: &Path) -> Result<Option<(GroupKey, Run)>, String> {
    let (config, eval) = (dir.join("config.json"), dir.join("eval.json"));
    if !config.exists() || !eval.exists() {
        return Ok(None);
    }
    let config = read_json(&config)?;
    let eval = read_json(&eval)?;
    let text = std::fs::read_to_string(dir.join("metrics.jsonl"))
        .map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut curve = Vec::new();
    for line in text.lines() {
        let m: Value = serde_json::from_str(line)
            .map_err(|e| format!("{}/metrics.jsonl: {e}", dir.display()))?;
        if let (Some(step), Some(ret)) = (
            m["global_step"].as_u64(),
            m["charts/recent_return"].as_f64(),
        ) {
            curve.push((step, ret));
        }
    }
    let method = config["method"].as_str().unwrap_or("?");
    let beta = config["params"]["beta"].as_f64().unwrap_or(1.0);
    // β only matters with a bonus; the default (1.0) keeps the plain method name.
    let label = if method == "ppo" || beta == 1.0 {
        method.to_string()
    } else {
        format!("{method} β={beta}")
    };
    let key = (config["task"].as_str().unwrap_or("?").to_string(), label);
    let run = Run {
        dir: dir.to_path_buf(),
        seed: config["seed"].as_u64().unwrap_or(0),
        steps: curve.last().map_or(0, |c| c.0),
        eval: eval["mean_return"]
            .as_f64()
            .ok_or_else(|| format!("{}: eval.json has no mean_return", dir.display()))?,
        curve,
    };
    Ok(Some((key, run)))
}

fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// Mean over seeds of the recent-return curves, at the update steps all of them reached.
fn mean_curve(runs: &[Run]) -> Vec<(u64, f64)> {
    let len = runs.iter().map(|r| r.curve.len()).min().unwrap_or(0);
    (0..len)
        .map(|i| {
            (
                runs[0].curve[i].0,
                runs.iter().map(|r| r.curve[i].1).sum::<f64>() / runs.len() as f64,
            )
        })
        .collect()
}

/// Draws evaluation episode 0 of the seed with the best evaluation return of a task and method
/// into `<task>-<method>.gif`, small enough to sit beside the table.
fn render_best_seed(out: &Path, task: &str, method: &str, runs: &[Run]) -> CliResult {
    let Some(best) = runs.iter().max_by(|a, b| a.eval.total_cmp(&b.eval)) else {
        return Ok(());
    };
    let name: String = format!("{}-{method}", task.trim_end_matches("-v0"))
        .to_lowercase()
        .replace(" β=", "-beta")
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let output = super::render::Output {
        path: out.join(format!("{name}.gif")),
        frame: None,
        fps: 25,
        every: 2,
        options: softmanip_render::RenderOptions {
            width: 320,
            height: 180,
            ..Default::default()
        },
    };
    let (scene, frames) = super::render::run_episode_frames(&best.dir, None, 0)?;
    let file = output.open()?;
    println!(
        "{} (seed {})",
        output.write(file, &scene, &frames)?,
        best.seed
    );
    Ok(())
}

pub fn run(args: ResultsArgs) -> CliResult {
    let mut groups: BTreeMap<GroupKey, Vec<Run>> = BTreeMap::new();
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(&args.runs)
        .map_err(|e| format!("cannot read {}: {e}", args.runs.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .collect();
    dirs.sort();
    for dir in dirs {
        if let Some((key, run)) = read_run(&dir)? {
            groups.entry(key).or_default().push(run);
        }
    }
    if groups.is_empty() {
        return Err(format!(
            "no finished runs (with eval.json) under {}",
            args.runs.display()
        )
        .into());
    }
    std::fs::create_dir_all(&args.out)
        .map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;
    let mut table = String::from(
        "| task | method | seeds | steps | eval return, mean ± std over seeds | per seed | paper (Table I) |\n|---|---|---|---|---|---|---|\n",
    );
    let mut by_task: TaskCurves = BTreeMap::new();
    for ((task, method), runs) in &groups {
        let evals: Vec<f64> = runs.iter().map(|r| r.eval).collect();
        let (mean, std) = mean_std(&evals);
        let per_seed: Vec<String> = runs
            .iter()
            .map(|r| format!("s{}: {:.2}", r.seed, r.eval))
            .collect();
        let steps = runs.iter().map(|r| r.steps).min().unwrap_or(0);
        let paper = paper_figure(task, method.split(' ').next().unwrap_or(method))
            .map_or("—".to_string(), |v| format!("{v:.2}"));
        table.push_str(&format!(
            "| {task} | {method} | {} | {steps} | {mean:.2} ± {std:.2} | {} | {paper} |\n",
            runs.len(),
            per_seed.join(", ")
        ));
        by_task
            .entry(task)
            .or_default()
            .push((method, mean_curve(runs)));
    }
    for (task, series) in &by_task {
        let png = args.out.join(format!(
            "{}.png",
            task.trim_end_matches("-v0").to_lowercase()
        ));
        softmanip_ppo::plot::learning_curves(
            &png,
            series,
            &format!("{task}, carry_bot: training return (mean over seeds)"),
        )?;
        println!("wrote {}", png.display());
    }
    if !args.no_gifs {
        for ((task, method), runs) in &groups {
            render_best_seed(&args.out, task, method, runs)?;
        }
    }
    let md = args.out.join("results.md");
    std::fs::write(&md, &table).map_err(|e| format!("cannot write {}: {e}", md.display()))?;
    print!("{table}");
    println!("wrote {}", md.display());
    Ok(())
}
