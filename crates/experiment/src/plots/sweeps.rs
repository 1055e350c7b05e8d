//! Plots of a grid that sweeps one setting: Table IV's return against λo, the β study's
//! against β.

use std::path::Path;

use anyhow::Result;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use softmanip_ppo::plot::{
    draw_error as draw_err, draw_legend, legend_line, register_font, PALETTE,
};

use super::super::grid::PaperTable;
use super::super::report::{lambdas, Report};
use super::super::stats::mean_std;
use super::super::summary::Summary;
use super::{error_bar, rows_on, LEGEND_ROOM};

/// The sweep plots `report`'s grid has, drawn into `dir`, as the Markdown that shows them.
pub fn sweep_plots(report: &Report, dir: &Path) -> Result<String> {
    let grid = report.grid;
    let mut md = String::new();
    if grid.paper == Some(PaperTable::Table4) {
        return_vs_lambda(report, &dir.join("return-vs-lambda.png"))?;
        md += &format!("![return against λo]({}/return-vs-lambda.png)\n", grid.name);
    }
    let sweeps_beta = |o: &String| o.starts_with("beta=");
    if grid
        .variants
        .iter()
        .any(|v| v.overrides.iter().any(sweeps_beta))
    {
        return_vs_beta(report, &dir.join("return-vs-beta.png"))?;
        md += &format!("![return against β]({}/return-vs-beta.png)\n", grid.name);
    }
    Ok(md)
}

/// Table IV: final return against λo per task, ours (mean ± std) and the paper's.
pub fn return_vs_lambda(report: &Report, path: &Path) -> Result<()> {
    let err = draw_err(path);
    let root = task_figure(path, report.tasks.len())?;
    for (panel, task) in root
        .split_evenly((report.tasks.len().max(1), 1))
        .iter()
        .zip(&report.tasks)
    {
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
        let caption = format!("{task}: final evaluation return against λo (λr = 1 − λo)");
        let mut chart = panel_chart(panel, caption, (x0, x1), (y0, y1), path)?;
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
            draw_points(
                &mut chart,
                points,
                offset,
                0.008,
                colour,
                label.to_string(),
                path,
            )?;
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 12, path)?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}
/// (β, mean, std) of one method's final evaluation return, one point per β.
pub type Points = Vec<(f64, f64, f64)>;

fn beta_of(run: &Summary) -> f64 {
    run.config["params"]["beta"].as_f64().unwrap_or(f64::NAN)
}

/// Each method's (β, mean, std) of the final evaluation return on `task`, in the grid's method
/// order: its rows, and at Table I's β Table I's runs of that method on the grid's seeds.
pub fn beta_points(report: &Report, task: &str) -> Vec<(String, Points)> {
    let seeds: std::collections::BTreeSet<u64> = report
        .cells
        .values()
        .flat_map(|c| c.runs.iter().map(|s| s.seed))
        .collect();
    let mut methods: Vec<&str> = Vec::new();
    for row in &report.rows {
        if !methods.contains(&row.method.as_str()) {
            methods.push(&row.method);
        }
    }
    methods
        .into_iter()
        .map(|method| {
            let mut points: Vec<(f64, f64, f64)> = rows_on(report, task)
                .into_iter()
                .filter(|(_, _, c)| c.runs[0].method == method)
                .map(|(_, _, c)| (beta_of(c.runs[0]), c.mean, c.std))
                .collect();
            let reference: Vec<&Summary> = report
                .reference
                .iter()
                .filter(|s| s.method == method && s.variant.is_empty() && s.task == task)
                .filter(|s| seeds.contains(&s.seed))
                .collect();
            if let Some(first) = reference.first() {
                let returns: Vec<f64> = reference.iter().map(|s| s.eval.mean_return).collect();
                let (m, sd) = mean_std(&returns);
                points.push((beta_of(first), m, sd));
            }
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
            (method.to_string(), points)
        })
        .collect()
}

/// The β study at a glance: each method's final evaluation return against β (log axis; β = 1 is
/// Table I's runs on the grid's seeds) beside Table I's PPO, its mean and ± one std.
pub fn return_vs_beta(report: &Report, path: &Path) -> Result<()> {
    let err = draw_err(path);
    let root = task_figure(path, report.tasks.len())?;
    for (panel, task) in root
        .split_evenly((report.tasks.len().max(1), 1))
        .iter()
        .zip(&report.tasks)
    {
        let methods = beta_points(report, task);
        let ppo = report
            .baseline
            .get(task)
            .map(|runs| mean_std(&runs.iter().map(|s| s.eval.mean_return).collect::<Vec<_>>()));
        let log_points: Vec<(f64, f64, f64)> = methods
            .iter()
            .flat_map(|(_, p)| p.iter().map(|&(b, m, s)| (b.log10(), m, s)))
            .filter(|p| p.0.is_finite())
            .collect();
        let spans = log_points.iter().map(|p| (p.1 - p.2, p.1 + p.2));
        let spans = spans.chain(ppo.map(|(m, s)| (m - s, m + s)));
        let (y0, y1) = spans.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (a, b)| {
            (lo.min(a), hi.max(b))
        });
        let (y0, y1) = if y0.is_finite() {
            (y0, y1.max(y0 + 1e-6))
        } else {
            (0.0, 1.0)
        };
        let (x0, x1) = log_points
            .iter()
            .fold((0.0f64, 0.0f64), |(lo, hi), p| (lo.min(p.0), hi.max(p.0)));
        let (x0, x1) = (x0 - 0.2, x1 + 0.2);
        let caption = format!("{task}: final evaluation return against the bonus scale β");
        let mut chart = panel_chart(panel, caption, (x0, x1), (y0, y1), path)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_desc("β (log scale)")
            .x_labels(((x1 - x0).round() as usize + 1).max(2))
            // Six digits: ticks at whole powers of ten print as 0.01, 0.1, 1.
            .x_label_formatter(&|x| format!("{}", (10f64.powf(*x) * 1e6).round() / 1e6))
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(|e| err(&e))?;
        if let Some((m, s)) = ppo {
            let grey = RGBColor(150, 150, 150);
            for (y, width) in [(m, 2), (m - s, 1), (m + s, 1)] {
                let series = LineSeries::new([(x0, y), (x1, y)], grey.stroke_width(width));
                let drawn = chart.draw_series(series).map_err(|e| err(&e))?;
                if width == 2 {
                    drawn
                        .label("PPO, Table I (mean, ± std)")
                        .legend(legend_line(grey, 3));
                }
            }
        }
        // The methods' points sit slightly apart so both error bars stay visible.
        for (i, (method, points)) in methods.iter().enumerate() {
            let colour = PALETTE[i % PALETTE.len()];
            let offset = 0.06 * (i as f64 - 0.5);
            let log: Points = points.iter().map(|&(b, m, s)| (b.log10(), m, s)).collect();
            let label = format!("{method} (mean ± std over seeds)");
            draw_points(&mut chart, &log, offset, 0.03, colour, label, path)?;
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 12, path)?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

/// A sweep panel's chart: x0..x1 across, the data's y0..y1 with a pad below and room above for
/// the legend.
fn panel_chart<'a, 'b>(
    panel: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    caption: String,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    path: &Path,
) -> Result<Chart<'a, 'b>> {
    let pad = 0.08 * (y1 - y0);
    ChartBuilder::on(panel)
        .caption(caption, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(50)
        .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + LEGEND_ROOM * (y1 - y0)))
        .map_err(|e| draw_err(path)(&e))
}

type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// One series of (x, mean, std) points moved `offset` right (so two series' bars stay apart):
/// ± std bars with caps `cap` wide, dots, and the line through them, named `label` in the legend.
fn draw_points(
    chart: &mut Chart,
    points: &[(f64, f64, f64)],
    offset: f64,
    cap: f64,
    colour: RGBColor,
    label: String,
    path: &Path,
) -> Result<()> {
    let err = draw_err(path);
    let moved: Points = points.iter().map(|&(x, m, s)| (x + offset, m, s)).collect();
    chart
        .draw_series(
            moved
                .iter()
                .flat_map(|p| error_bar(p.0, p.1, p.2, cap, colour)),
        )
        .map_err(|e| err(&e))?;
    chart
        .draw_series(
            moved
                .iter()
                .map(|p| Circle::new((p.0, p.1), 4, colour.filled())),
        )
        .map_err(|e| err(&e))?;
    chart
        .draw_series(LineSeries::new(
            moved.iter().map(|p| (p.0, p.1)),
            colour.stroke_width(2),
        ))
        .map_err(|e| err(&e))?
        .label(label)
        .legend(legend_line(colour, 3));
    Ok(())
}

/// A white figure of one 900 × 300 panel per task, the sweep plots' page.
fn task_figure(path: &Path, tasks: usize) -> Result<DrawingArea<BitMapBackend<'_>, Shift>> {
    register_font();
    let root = BitMapBackend::new(path, (900, 300 * tasks.max(1) as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(path)(&e))?;
    Ok(root)
}
