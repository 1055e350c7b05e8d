//! `softmanip experiment results`: the Markdown tables of a grid, built from its committed
//! summaries alone (the plots are in `plots.rs`).

use std::collections::BTreeMap;
use std::fmt::Write as _;

use anyhow::{anyhow, Result};

use super::grid::{Grid, PaperTable};
use super::paper;
use super::stats::{iqm, iqm_bootstrap_ci, mean_std, seed_of, BOOTSTRAP_REPS};
use super::summary::Summary;

mod significance;

/// One table row: a method with its variant.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct RowKey {
    pub method: String,
    pub variant: String,
}

/// The numbers of one (row, task) cell.
#[derive(Debug, Clone)]
pub struct Cell<'a> {
    pub runs: Vec<&'a Summary>,
    pub returns: Vec<f64>,
    pub mean: f64,
    pub std: f64,
    pub iqm: f64,
    pub ci: (f64, f64),
    pub paper: Option<(f64, f64)>,
}

pub struct Report<'a> {
    pub grid: &'a Grid,
    pub rows: Vec<RowKey>,
    pub tasks: Vec<String>,
    pub cells: BTreeMap<(RowKey, String), Cell<'a>>,
    /// PPO's runs per task, for the t-tests (from this grid or, for Table IV and β, Table I's).
    pub baseline: BTreeMap<String, Vec<&'a Summary>>,
    /// Table I's summaries beside a grid that varies one of its settings (empty for Table I).
    pub reference: &'a [Summary],
}

pub(super) fn lambdas(s: &Summary) -> (f64, f64) {
    let p = &s.config["params"];
    (
        p["lambda_object"].as_f64().unwrap_or(f64::NAN),
        p["lambda_robot"].as_f64().unwrap_or(f64::NAN),
    )
}

pub fn row_label(grid: &Grid, row: &RowKey) -> String {
    match (grid.paper, row.variant.is_empty()) {
        (Some(PaperTable::Table1), true) => paper::method_label(&row.method).to_string(),
        (_, true) => row.method.clone(),
        (Some(PaperTable::Table4), false) => row.variant.clone(),
        (_, false) => format!("{} {}", row.method, row.variant),
    }
}

impl<'a> Report<'a> {
    pub fn new(
        grid: &'a Grid,
        summaries: &'a [Summary],
        baseline_runs: &'a [Summary],
    ) -> Result<Self> {
        let mut groups: BTreeMap<(RowKey, String), Vec<&Summary>> = BTreeMap::new();
        for s in summaries {
            let key = RowKey {
                method: s.method.clone(),
                variant: s.variant.clone(),
            };
            groups.entry((key, s.task.clone())).or_default().push(s);
        }
        if groups.is_empty() {
            return Err(anyhow!("grid {} has no summaries yet", grid.name));
        }
        // Rows in the grid's order (Table I: the paper's), then any the grid no longer lists.
        let mut rows: Vec<RowKey> = Vec::new();
        let method_order: Vec<String> = match grid.paper {
            Some(PaperTable::Table1) => paper::TABLE1.iter().map(|r| r.0.to_string()).collect(),
            _ => grid
                .methods
                .iter()
                .map(|m| m.as_str().to_string())
                .collect(),
        };
        for m in &method_order {
            for v in &grid.variants {
                let key = RowKey {
                    method: m.clone(),
                    variant: v.name.clone(),
                };
                if groups.keys().any(|(k, _)| *k == key) {
                    rows.push(key);
                }
            }
        }
        for (k, _) in groups.keys() {
            if !rows.contains(k) {
                rows.push(k.clone());
            }
        }
        let mut tasks: Vec<String> = grid
            .tasks
            .iter()
            .filter(|t| groups.keys().any(|(_, gt)| gt == *t))
            .cloned()
            .collect();
        for (_, t) in groups.keys() {
            if !tasks.contains(t) {
                tasks.push(t.clone());
            }
        }
        let mut cells = BTreeMap::new();
        for ((row, task), runs) in groups {
            let returns: Vec<f64> = runs.iter().map(|s| s.eval.mean_return).collect();
            let (mean, std) = mean_std(&returns);
            let label = format!("{}/{}/{}/{}", grid.name, row.method, row.variant, task);
            let paper = match grid.paper {
                Some(PaperTable::Table1) if row.variant.is_empty() => {
                    paper::table1(&task, &row.method)
                }
                Some(PaperTable::Table4) => {
                    let (lo, lr) = lambdas(runs[0]);
                    paper::table4(&task, lo, lr)
                }
                _ => None,
            };
            cells.insert(
                (row, task),
                Cell {
                    iqm: iqm(&returns),
                    ci: iqm_bootstrap_ci(&returns, BOOTSTRAP_REPS, seed_of(&label)),
                    runs,
                    returns,
                    mean,
                    std,
                    paper,
                },
            );
        }
        // PPO from this grid when it has any, else from the given baseline runs (Table I's for Table IV).
        let is_ppo = |s: &&Summary| s.method == "ppo" && s.variant.is_empty();
        let source = if summaries.iter().any(|s| is_ppo(&s)) {
            summaries
        } else {
            baseline_runs
        };
        let mut baseline: BTreeMap<String, Vec<&Summary>> = BTreeMap::new();
        for s in source.iter().filter(is_ppo) {
            baseline.entry(s.task.clone()).or_default().push(s);
        }
        Ok(Report {
            grid,
            rows,
            tasks,
            cells,
            baseline,
            reference: baseline_runs,
        })
    }

    fn best_row(&self, task: &str) -> Option<&RowKey> {
        self.rows
            .iter()
            .filter_map(|r| {
                self.cells
                    .get(&(r.clone(), task.to_string()))
                    .map(|c| (r, c.mean))
            })
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(r, _)| r)
    }

    pub(super) fn table<F: Fn(&RowKey, &str, &Cell) -> String>(
        &self,
        first: &str,
        cell: F,
    ) -> String {
        let mut md = format!(
            "| {first} | {} |\n|---|{}\n",
            self.tasks.join(" | "),
            "---|".repeat(self.tasks.len())
        );
        for row in &self.rows {
            let _ = write!(md, "| {} |", row_label(self.grid, row));
            for task in &self.tasks {
                let text = self
                    .cells
                    .get(&(row.clone(), task.clone()))
                    .map_or("—".to_string(), |c| cell(row, task, c));
                let _ = write!(md, " {text} |");
            }
            md.push('\n');
        }
        md
    }

    // One page written top to bottom in the order a reader meets it (~170 lines on purpose).
    pub fn markdown(&self) -> String {
        let grid = self.grid;
        let first = match grid.paper {
            Some(PaperTable::Table4) => "(λo, λr)",
            _ => "Algorithm",
        };
        let paper_name = match grid.paper {
            Some(PaperTable::Table1) => "Table I",
            Some(PaperTable::Table4) => "Table IV",
            None => "",
        };
        let mut md = format!("# Results of grid `{}`\n\n", grid.name);
        let _ = writeln!(
            md,
            "Generated by `softmanip experiment results {}` from the run summaries in `docs/results/{}/`; do not edit by hand.\n",
            grid.name, grid.name
        );
        let _ = writeln!(
            md,
            "Final deterministic evaluation return ({} episodes per run). Each cell: **ours** as mean ± sample std over seeds (n = seeds; one seed: the value alone){}; the best mean per task in bold.\n",
            grid.eval_episodes,
            if grid.paper.is_some() { format!(", then the paper's {paper_name} value (mean ± std, {} seeds)", paper::PAPER_SEEDS) } else { String::new() }
        );
        md += &self.episodes_note();
        md += &self.table(first, |row, task, c| {
            // One seed has no sample std: show the value alone rather than a misleading ± 0.
            let ours = if c.returns.len() > 1 {
                format!("{:.2} ± {:.2}", c.mean, c.std)
            } else {
                format!("{:.2}", c.mean)
            };
            let ours = if self.best_row(task) == Some(row) {
                format!("**{ours}**")
            } else {
                ours
            };
            let paper = c
                .paper
                .map_or(String::new(), |(m, s)| format!(" · paper {m:.2} ± {s:.2}"));
            format!("{ours} (n={}){paper}", c.returns.len())
        });
        let _ = writeln!(
            md,
            "\n## Stochastic evaluation\n\nThe same evaluation episodes with actions sampled from the policy as in training (SB3's `deterministic=False`), extrinsic reward only: mean ± sample std over seeds of each run's mean return; n counts the runs whose summary has it (summaries written before it have none).\n"
        );
        md += &self.table(first, |_, _, c| {
            let returns: Vec<f64> = c
                .runs
                .iter()
                .filter_map(|s| s.eval_stochastic.as_ref().map(|e| e.mean_return))
                .collect();
            seed_spread(&returns)
        });
        let _ = writeln!(
            md,
            "\n## Final training return\n\nThe training curve's mean over each run's last 10 % of steps (many stochastic-policy episodes, where the evaluation above is the deterministic policy on the grid's evaluation episodes: on tasks that reset identically, one repeated episode), mean ± sample std over seeds.\n"
        );
        md += &self.table(first, |_, _, c| {
            let finals: Vec<f64> = c
                .runs
                .iter()
                .filter_map(|s| final_training_return(s))
                .collect();
            seed_spread(&finals)
        });
        let _ = writeln!(
            md,
            "\n## IQM with 95% bootstrap confidence interval\n\nInterquartile mean over seeds with a percentile-bootstrap interval ({BOOTSTRAP_REPS} resamples of the seeds, seeded), as the rliable library reports per task.\n"
        );
        md += &self.table(first, |_, _, c| {
            format!("{:.2} [{:.2}, {:.2}]", c.iqm, c.ci.0, c.ci.1)
        });
        md += &self.against_ppo(first);
        md += &self.decomposition_against_rnd();
        md += &self.rows_differ();
        let _ = writeln!(md, "\n## Compute\n\nTraining wall time per run (updates only, single-threaded), mean over the cell's seeds, and training speed.\n");
        md += &self.table(first, |_, _, c| {
            let wall: Vec<f64> = c.runs.iter().map(|s| s.wall_time_s).collect();
            let sps: Vec<f64> = c.runs.iter().map(|s| s.steps_per_s).collect();
            format!(
                "{} ({:.0} steps/s)",
                super::runner::format_duration(mean_std(&wall).0),
                mean_std(&sps).0
            )
        });
        let runs: Vec<&Summary> = self
            .cells
            .values()
            .flat_map(|c| c.runs.iter().copied())
            .collect();
        let mean_wall = runs.iter().map(|s| s.wall_time_s).sum::<f64>() / runs.len() as f64;
        // The projection uses the median: runs slowed by a loaded or paused machine (or trained by
        // an older, slower build) would stretch a mean.
        let mut walls: Vec<f64> = runs.iter().map(|s| s.wall_time_s).collect();
        walls.sort_by(f64::total_cmp);
        let median_wall = if walls.len() % 2 == 1 {
            walls[walls.len() / 2]
        } else {
            (walls[walls.len() / 2 - 1] + walls[walls.len() / 2]) / 2.0
        };
        let full = Grid::load(&grid.name)
            .ok()
            .and_then(|g| g.jobs().ok())
            .map(|j| j.len());
        let _ = writeln!(
            md,
            "\n{} runs summarised, {} of training in all, {} per run on average (median {}).{}",
            runs.len(),
            super::runner::format_duration(runs.iter().map(|s| s.wall_time_s).sum()),
            super::runner::format_duration(mean_wall),
            super::runner::format_duration(median_wall),
            match full {
                Some(n) => {
                    // As many workers as cores, as `experiment run` defaults to.
                    let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
                    format!(
                        " The whole grid ({n} runs) at the median would take {} with {cores} workers on this machine's {cores} cores.",
                        super::runner::format_duration(median_wall * n as f64 / cores as f64)
                    )
                }
                None => String::new(),
            }
        );
        let commits: std::collections::BTreeSet<&str> =
            runs.iter().map(|s| s.git_commit.as_str()).collect();
        let _ = writeln!(
            md,
            "\nCommits that wrote the summaries: {}.",
            commits
                .into_iter()
                .map(|c| format!("`{c}`"))
                .collect::<Vec<_>>()
                .join(", ")
        );
        md
    }
}

impl Report<'_> {
    /// Which tasks' evaluation episodes all start from the same state, checked by resetting each
    /// task's environment with the evaluation's seeds: there, deterministic actions repeat one
    /// episode, and each seed contributes one number whatever `eval_episodes` says.
    fn episodes_note(&self) -> String {
        let (mut same, mut differ) = (Vec::new(), Vec::new());
        for task in &self.tasks {
            let Some(run) = self
                .cells
                .iter()
                .find(|((_, t), _)| t == task)
                .map(|(_, c)| c.runs[0])
            else {
                continue;
            };
            let body = run.config["body"].as_str().unwrap_or("");
            let seed = run.eval.seed.unwrap_or(0);
            match identical_starts(task, body, seed, run.eval.episodes) {
                Some(true) => same.push(task.as_str()),
                Some(false) => differ.push(task.as_str()),
                None => {}
            }
        }
        let mut note = String::new();
        if !same.is_empty() {
            let _ = write!(
                note,
                "Every evaluation episode of {} starts from the same state, so with deterministic actions a run's {} evaluation episodes there are one episode repeated: each seed contributes one number. ",
                same.join(", "),
                self.grid.eval_episodes
            );
        }
        if !differ.is_empty() {
            let _ = write!(
                note,
                "{} start{} each episode from a different state. ",
                differ.join(", "),
                if differ.len() == 1 { "s" } else { "" }
            );
        }
        if note.is_empty() {
            note
        } else {
            format!("{}\n\n", note.trim_end())
        }
    }
}

/// Whether the `episodes` evaluation resets of `task` (seeds as `softmanip_ppo::evaluate` draws
/// them) all give the same observation; None when the task or body cannot be built here.
fn identical_starts(task: &str, body: &str, seed: u64, episodes: usize) -> Option<bool> {
    use softmanip_sim::Environment;
    let mut env = softmanip_sim::make(task, body).ok()?;
    let first = env.reset(Some(softmanip_seeds::eval_reset_seed(seed, 0)));
    Some((1..episodes).all(|k| env.reset(Some(softmanip_seeds::eval_reset_seed(seed, k))) == first))
}

/// A cell of per-seed values: mean ± sample std (n), the value alone for one seed, — for none.
fn seed_spread(values: &[f64]) -> String {
    match values.len() {
        0 => "—".to_string(),
        1 => format!("{:.2} (n=1)", values[0]),
        n => {
            let (m, sd) = mean_std(values);
            format!("{m:.2} ± {sd:.2} (n={n})")
        }
    }
}

/// The mean of a run's training curve over its last 10 % of steps; None without a curve.
pub fn final_training_return(run: &Summary) -> Option<f64> {
    let last = run.curve.last()?.0 as f64;
    let tail: Vec<f64> = run
        .curve
        .iter()
        .filter(|p| p.0 as f64 >= 0.9 * last)
        .map(|p| p.1)
        .collect();
    Some(tail.iter().sum::<f64>() / tail.len() as f64)
}

/// A p-value as papers print it: three decimals, or "p < 0.001".
pub(super) fn p_value(p: f64) -> String {
    if p < 0.001 {
        "p < 0.001".to_string()
    } else {
        format!("p = {p:.3}")
    }
}

#[cfg(test)]
mod tests {
    use super::identical_starts;

    #[test]
    fn only_catcher_starts_its_evaluation_episodes_apart() {
        for (task, body) in [("Pusher-v0", "pusher_bot"), ("Thrower-v0", "thrower_bot")] {
            assert_eq!(identical_starts(task, body, 0, 10), Some(true), "{task}");
        }
        assert_eq!(
            identical_starts("Catcher-v0", "catcher_bot", 0, 10),
            Some(false)
        );
        assert_eq!(identical_starts("Nope-v0", "pusher_bot", 0, 10), None);
    }
}
