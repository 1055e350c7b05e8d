//! `softmanip experiment results`: the Markdown tables and PNG plots of a grid, built from its
//! committed summaries alone.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use anyhow::{anyhow, Result};
use plotters::prelude::*;
use softmanip_ppo::plot::{
    draw_error as draw_err, draw_legend, legend_line, register_font, PALETTE,
};

use super::grid::{Grid, PaperTable};
use super::paper;
use super::stats::{
    iqm, iqm_bootstrap_ci, mean_std, seed_of, welch_anova, welch_t_test, BOOTSTRAP_REPS,
};
use super::summary::Summary;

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
    /// PPO's final returns per task, for the t-tests (from this grid or, for Table IV, Table I's).
    pub baseline: BTreeMap<String, Vec<f64>>,
}

fn lambdas(s: &Summary) -> (f64, f64) {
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
        let mut baseline: BTreeMap<String, Vec<f64>> = BTreeMap::new();
        for s in source.iter().filter(is_ppo) {
            baseline
                .entry(s.task.clone())
                .or_default()
                .push(s.eval.mean_return);
        }
        Ok(Report {
            grid,
            rows,
            tasks,
            cells,
            baseline,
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

    fn table<F: Fn(&RowKey, &str, &Cell) -> String>(&self, first: &str, cell: F) -> String {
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
            "\n## IQM with 95% bootstrap confidence interval\n\nInterquartile mean over seeds with a percentile-bootstrap interval ({BOOTSTRAP_REPS} resamples of the seeds, seeded), as the rliable library reports per task.\n"
        );
        md += &self.table(first, |_, _, c| {
            format!("{:.2} [{:.2}, {:.2}]", c.iqm, c.ci.0, c.ci.1)
        });
        let _ = writeln!(
            md,
            "\n## Welch's t-test against PPO\n\nTwo-sided p-value of each row against vanilla PPO's runs on the same task{} (unequal variances); — where either side has fewer than two seeds.\n",
            if grid.paper == Some(PaperTable::Table4) { " (PPO from grid table1's summaries)" } else { "" }
        );
        md += &self.table(first, |row, task, c| {
            if row.method == "ppo" && row.variant.is_empty() {
                return "(baseline)".to_string();
            }
            match self
                .baseline
                .get(task)
                .and_then(|b| welch_t_test(&c.returns, b))
            {
                Some((t, df, p)) => format!("{} (t = {t:.2}, df = {df:.1})", p_value(p)),
                None => "—".to_string(),
            }
        });
        let _ = writeln!(
            md,
            "\n## Do the rows differ?\n\nWelch's one-way ANOVA per task over the rows with at least two seeds (no equal-variance assumption): the chance of mean differences at least this large if every row had the same mean.\n"
        );
        for task in &self.tasks {
            let groups: Vec<(String, &[f64])> = self
                .rows
                .iter()
                .filter_map(|r| self.cells.get(&(r.clone(), task.clone())).map(|c| (r, c)))
                .filter(|(_, c)| c.returns.len() >= 2)
                .map(|(r, c)| (row_label(grid, r), c.returns.as_slice()))
                .collect();
            let samples: Vec<&[f64]> = groups.iter().map(|g| g.1).collect();
            let line = match welch_anova(&samples) {
                Some((f, d1, d2, p)) => format!(
                    "F = {f:.2} (df = {d1:.0}, {d2:.1}), {} over {} rows",
                    p_value(p),
                    groups.len()
                ),
                None => "— (fewer than two rows with two seeds and some spread)".to_string(),
            };
            let _ = writeln!(md, "- {task}: {line}");
        }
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

/// A p-value as papers print it: three decimals, or "p < 0.001".
fn p_value(p: f64) -> String {
    if p < 0.001 {
        "p < 0.001".to_string()
    } else {
        format!("p = {p:.3}")
    }
}

// ---- plots ----

/// Linear interpolation of a curve at `x` (curves are sorted by step).
fn interpolate(curve: &[(u64, f64)], x: f64) -> f64 {
    let i = curve.partition_point(|p| (p.0 as f64) < x);
    if i == 0 {
        return curve[0].1;
    }
    if i == curve.len() {
        return curve[curve.len() - 1].1;
    }
    let ((x0, y0), (x1, y1)) = (
        (curve[i - 1].0 as f64, curve[i - 1].1),
        (curve[i].0 as f64, curve[i].1),
    );
    if x1 == x0 {
        y1
    } else {
        y0 + (y1 - y0) * (x - x0) / (x1 - x0)
    }
}

/// (step, mean, std) points of a cell's training curves.
pub type MeanCurve = Vec<(f64, f64, f64)>;

/// Mean and sample std over seeds of the training curves, on 100 steps all of them cover.
pub fn mean_curve(runs: &[&Summary]) -> MeanCurve {
    let curves: Vec<&[(u64, f64)]> = runs.iter().map(|s| s.curve.as_slice()).collect();
    mean_of_curves(&curves)
}

/// Mean and sample std over curves, on 100 steps all of them cover (empty curves left out).
pub fn mean_of_curves(curves: &[&[(u64, f64)]]) -> MeanCurve {
    let curves: Vec<&[(u64, f64)]> = curves.iter().copied().filter(|c| !c.is_empty()).collect();
    if curves.is_empty() {
        return Vec::new();
    }
    let start = curves.iter().map(|c| c[0].0).max().unwrap_or(0) as f64;
    let end = curves.iter().map(|c| c[c.len() - 1].0).min().unwrap_or(0) as f64;
    let n = 100;
    (0..n)
        .map(|i| {
            let x = if end > start {
                start + (end - start) * i as f64 / (n - 1) as f64
            } else {
                start
            };
            let ys: Vec<f64> = curves.iter().map(|c| interpolate(c, x)).collect();
            let (m, s) = mean_std(&ys);
            (x, m, s)
        })
        .collect()
}

/// A vertical ± `s` bar at `x` with caps `cap` wide (plotters' ErrorBar needs a feature we do not build).
fn error_bar(x: f64, m: f64, s: f64, cap: f64, colour: RGBColor) -> Vec<PathElement<(f64, f64)>> {
    let style = colour.stroke_width(2);
    vec![
        PathElement::new(vec![(x, m - s), (x, m + s)], style),
        PathElement::new(vec![(x - cap, m - s), (x + cap, m - s)], style),
        PathElement::new(vec![(x - cap, m + s), (x + cap, m + s)], style),
    ]
}

/// The rows of `report` that have a cell on `task`, each with its label, its colour (the row's
/// place in the table, so a method keeps its colour in every plot) and its cell.
fn rows_on<'r>(report: &'r Report, task: &str) -> Vec<(String, RGBColor, &'r Cell<'r>)> {
    report
        .rows
        .iter()
        .enumerate()
        .filter_map(|(i, r)| {
            report
                .cells
                .get(&(r.clone(), task.to_string()))
                .map(|c| (row_label(report.grid, r), PALETTE[i % PALETTE.len()], c))
        })
        .collect()
}

/// One curve of a plot: its legend, colour and points.
type Series = (String, RGBColor, MeanCurve);

pub fn learning_curves(report: &Report, task: &str, path: &Path) -> Result<()> {
    let series: Vec<Series> = rows_on(report, task)
        .into_iter()
        .map(|(label, colour, c)| {
            let legend = format!("{label} (n={})", c.runs.len());
            (legend, colour, mean_curve(&c.runs))
        })
        .filter(|(_, _, c)| !c.is_empty())
        .collect();
    let title = format!(
        "{task}: training return, mean ± std over seeds ({})",
        report.grid.name
    );
    draw_mean_curves(path, &title, "mean training episode return", &series, false)
}

/// A training metric of every row on `task`, from each run's own metrics (`curve_of` gives a
/// run's (step, value) points, None where the run folder is not at hand). With `log10`, values
/// are averaged as logarithms (geometric mean × / ÷ geometric std) on a log axis, for ratios
/// that span decades; values ≤ 0 are left out there. Returns the rows drawn.
pub fn metric_curves(
    report: &Report,
    task: &str,
    key: &str,
    log10: bool,
    curve_of: impl Fn(&Summary) -> Option<Vec<(u64, f64)>>,
    path: &Path,
) -> Result<usize> {
    let mut series = Vec::new();
    for (label, colour, cell) in rows_on(report, task) {
        let curves: Vec<Vec<(u64, f64)>> = cell
            .runs
            .iter()
            .filter_map(|s| curve_of(s))
            .map(|c| {
                c.into_iter()
                    .filter(|p| p.1.is_finite() && (!log10 || p.1 > 0.0))
                    .map(|(x, y)| (x, if log10 { y.log10() } else { y }))
                    .collect::<Vec<_>>()
            })
            .filter(|c| !c.is_empty())
            .collect();
        let refs: Vec<&[(u64, f64)]> = curves.iter().map(Vec::as_slice).collect();
        let mean = mean_of_curves(&refs);
        if !mean.is_empty() {
            series.push((format!("{label} (n={})", curves.len()), colour, mean));
        }
    }
    let title = format!(
        "{task}: {key}, {} over seeds ({})",
        if log10 {
            "geometric mean × / ÷ std"
        } else {
            "mean ± std"
        },
        report.grid.name
    );
    draw_mean_curves(path, &title, key, &series, log10)?;
    Ok(series.len())
}

/// An axis tick short enough for the label area: 0.25, 3.2, 160, 2e4, -1.5.
fn tick(v: f64) -> String {
    match v.abs() {
        a if a >= 1e4 => format!("{v:.0e}"),
        a if a >= 100.0 => format!("{v:.0}"),
        a if a >= 1.0 || a == 0.0 => format!("{v:.1}"),
        _ => format!("{v:.2}"),
    }
}

/// Mean curves with their ± std bands against environment steps; with `log10` the values are
/// logarithms and the axis is labelled in the original units.
fn draw_mean_curves(
    path: &Path,
    title: &str,
    y_desc: &str,
    series: &[Series],
    log10: bool,
) -> Result<()> {
    register_font();
    let err = draw_err(path);
    let x_max = series
        .iter()
        .flat_map(|s| s.2.iter())
        .map(|p| p.0)
        .fold(1.0, f64::max);
    let (lo, hi) = series
        .iter()
        .flat_map(|s| s.2.iter())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.1 - p.2), hi.max(p.1 + p.2))
        });
    let (lo, hi) = if lo.is_finite() {
        (lo, hi.max(lo + 1e-6))
    } else {
        (0.0, 1.0)
    };
    let pad = 0.05 * (hi - lo);
    let root = BitMapBackend::new(path, (1000, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..x_max, (lo - pad)..(hi + pad))
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc("environment steps")
        .y_desc(y_desc)
        .x_label_formatter(&|x| softmanip_ppo::plot::steps_label(*x))
        .y_label_formatter(&|y| {
            if log10 {
                tick(10f64.powf(*y))
            } else {
                tick(*y)
            }
        })
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| err(&e))?;
    for &(ref label, colour, ref curve) in series {
        let band: Vec<(f64, f64)> = curve
            .iter()
            .map(|p| (p.0, p.1 + p.2))
            .chain(curve.iter().rev().map(|p| (p.0, p.1 - p.2)))
            .collect();
        chart
            .draw_series(std::iter::once(Polygon::new(band, colour.mix(0.15))))
            .map_err(|e| err(&e))?;
        chart
            .draw_series(LineSeries::new(
                curve.iter().map(|p| (p.0, p.1)),
                colour.stroke_width(2),
            ))
            .map_err(|e| err(&e))?
            .label(label.clone())
            .legend(legend_line(colour, 3));
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft, 14, path)?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

/// One panel per task: our mean ± std beside the paper's, per row.
pub fn bars_vs_paper(report: &Report, path: &Path) -> Result<()> {
    register_font();
    let err = draw_err(path);
    let n_tasks = report.tasks.len().max(1);
    let root = BitMapBackend::new(path, (1100, 320 * n_tasks as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let labels: Vec<String> = report
        .rows
        .iter()
        .map(|r| row_label(report.grid, r))
        .collect();
    for (panel, task) in root.split_evenly((n_tasks, 1)).iter().zip(&report.tasks) {
        let cells: Vec<Option<&Cell>> = report
            .rows
            .iter()
            .map(|r| report.cells.get(&(r.clone(), task.clone())))
            .collect();
        let values = cells.iter().flatten().flat_map(|c| {
            let mut v = vec![c.mean - c.std, c.mean + c.std, 0.0];
            if let Some((m, s)) = c.paper {
                v.extend([m - s, m + s]);
            }
            v
        });
        let (lo, hi) = values.fold((0.0f64, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
        let pad = 0.08 * (hi - lo).max(1e-6);
        let mut chart = ChartBuilder::on(panel)
            .caption(
                format!("{task}: final evaluation return, ours vs paper"),
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(50)
            .build_cartesian_2d(-0.5..(labels.len() as f64 - 0.5), (lo - pad)..(hi + pad))
            .map_err(|e| err(&e))?;
        let names = labels.clone();
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(labels.len())
            .x_label_formatter(&move |x| {
                let i = x.round();
                if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < names.len() {
                    names[i as usize].clone()
                } else {
                    String::new()
                }
            })
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(|e| err(&e))?;
        let ours = PALETTE[0];
        let theirs = RGBColor(170, 170, 170);
        for (i, cell) in cells.iter().enumerate() {
            let Some(c) = cell else { continue };
            let x = i as f64;
            let mut bar = |x0: f64, (m, s): (f64, f64), colour: RGBColor| -> Result<()> {
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x0, 0.0), (x0 + 0.35, m)],
                        colour.filled(),
                    )))
                    .map_err(|e| err(&e))?;
                chart
                    .draw_series(error_bar(x0 + 0.175, m, s, 0.06, BLACK))
                    .map_err(|e| err(&e))?;
                Ok(())
            };
            bar(x - 0.37, (c.mean, c.std), ours)?;
            if let Some(p) = c.paper {
                bar(x + 0.02, p, theirs)?;
            }
        }
        // Legend entries only: empty rectangles outside the plotted range.
        for (colour, label) in [(ours, "ours (mean ± std over seeds)"), (theirs, "paper")] {
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(-10.0, 0.0), (-10.0, 0.0)],
                    colour.filled(),
                )))
                .map_err(|e| err(&e))?
                .label(label)
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 14, y + 5)], colour.filled())
                });
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 12, path)?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

/// Table IV: final return against λo per task, ours (mean ± std) and the paper's.
pub fn return_vs_lambda(report: &Report, path: &Path) -> Result<()> {
    register_font();
    let err = draw_err(path);
    let n_tasks = report.tasks.len().max(1);
    let root = BitMapBackend::new(path, (900, 300 * n_tasks as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    for (panel, task) in root.split_evenly((n_tasks, 1)).iter().zip(&report.tasks) {
        let mut ours: Vec<(f64, f64, f64)> = Vec::new();
        let mut theirs: Vec<(f64, f64, f64)> = Vec::new();
        for row in &report.rows {
            if let Some(c) = report.cells.get(&(row.clone(), task.clone())) {
                let lo = lambdas(c.runs[0]).0;
                ours.push((lo, c.mean, c.std));
                if let Some((m, s)) = c.paper {
                    theirs.push((lo, m, s));
                }
            }
        }
        ours.sort_by(|a, b| a.0.total_cmp(&b.0));
        theirs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let all = || ours.iter().chain(&theirs);
        let (y0, y1) = all().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.1 - p.2), hi.max(p.1 + p.2))
        });
        let (y0, y1) = if y0.is_finite() {
            (y0, y1.max(y0 + 1e-6))
        } else {
            (0.0, 1.0)
        };
        let (x0, x1) = all().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.0), hi.max(p.0))
        });
        let (x0, x1) = if x0.is_finite() {
            (x0 - 0.03, x1.max(x0 + 1e-6) + 0.03)
        } else {
            (0.5, 1.0)
        };
        let pad = 0.08 * (y1 - y0);
        let mut chart = ChartBuilder::on(panel)
            .caption(
                format!("{task}: final evaluation return against λo (λr = 1 − λo)"),
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(50)
            .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_desc("λo")
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(|e| err(&e))?;
        // The paper's points sit slightly right of ours so both error bars stay visible.
        for (points, colour, label, offset) in [
            (&ours, PALETTE[0], "ours (mean ± std over seeds)", -0.004),
            (&theirs, RGBColor(150, 150, 150), "paper (Table IV)", 0.004),
        ] {
            chart
                .draw_series(
                    points
                        .iter()
                        .flat_map(|p| error_bar(p.0 + offset, p.1, p.2, 0.008, colour)),
                )
                .map_err(|e| err(&e))?;
            chart
                .draw_series(
                    points
                        .iter()
                        .map(|p| Circle::new((p.0 + offset, p.1), 4, colour.filled())),
                )
                .map_err(|e| err(&e))?;
            chart
                .draw_series(LineSeries::new(
                    points.iter().map(|p| (p.0 + offset, p.1)),
                    colour.stroke_width(2),
                ))
                .map_err(|e| err(&e))?
                .label(label)
                .legend(legend_line(colour, 3));
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 12, path)?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}
