//! The PNG plots of `softmanip experiment results`: learning curves and training metrics per
//! task, ours against the paper, Table IV's return against λo and the β study's against β.

use std::path::Path;

use anyhow::{Context, Result};
use plotters::prelude::*;
use softmanip_ppo::plot::{
    draw_error as draw_err, draw_legend, legend_line, register_font, PALETTE,
};

use super::report::{row_label, Cell, Report};
use super::stats::mean_std;
use super::summary::Summary;

pub(crate) mod sweeps;
pub use sweeps::sweep_plots;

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
/// that span decades; values ≤ 0 are left out there. Returns the rows drawn (no file without
/// any).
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
    if !series.is_empty() {
        draw_mean_curves(path, &title, key, &series, log10)?;
    }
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

/// Head-room above the data, as a fraction of its range, where a panel's legend sits without
/// hiding an error bar.
const LEGEND_ROOM: f64 = 0.45;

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
            .build_cartesian_2d(
                -0.5..(labels.len() as f64 - 0.5),
                (lo - pad)..(hi + LEGEND_ROOM * (hi - lo).max(1e-6)),
            )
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

/// Removes the PNGs of `dir` that the page `md` does not show (as `{grid}/NAME.png`): the plots of
/// an earlier page (a task or metric no longer drawn, say after a grid started over) would sit
/// beside the new ones, out of date. The grid folder's PNGs are this command's own; GIFs, slow to
/// make and drawn only on request, stay. Returns what it removed.
pub fn remove_unshown(dir: &Path, grid: &str, md: &str) -> Result<Vec<String>> {
    let mut removed = Vec::new();
    for entry in std::fs::read_dir(dir).with_context(|| format!("cannot read {}", dir.display()))? {
        let path = entry?.path();
        let Some(name) = path.file_name().and_then(|n| n.to_str()) else {
            continue;
        };
        if name.ends_with(".png") && !md.contains(&format!("{grid}/{name})")) {
            std::fs::remove_file(&path)
                .with_context(|| format!("cannot remove {}", path.display()))?;
            removed.push(name.to_string());
        }
    }
    removed.sort();
    Ok(removed)
}
