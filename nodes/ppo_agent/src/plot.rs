//! PNG plots: the learning curve of a run, and the pieces every softmanip chart shares (font,
//! palette, axis labels, legend). Text is rendered with an embedded DejaVu Sans through plotters'
//! ab_glyph backend, so no fontconfig or system font is needed.

use std::path::Path;
use std::sync::Once;

use anyhow::{anyhow, Result};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::FontStyle;

static REGISTER_FONT: Once = Once::new();

/// Makes "sans-serif" the embedded DejaVu Sans; call before drawing text.
pub fn register_font() {
    REGISTER_FONT.call_once(|| {
        // The font is compiled in and valid; a failure would only leave text unrendered.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

/// Turns a plotters error into one that names the file being drawn.
pub fn draw_error(path: &Path) -> impl Fn(&dyn std::fmt::Display) -> anyhow::Error + '_ {
    move |e| anyhow!("drawing {}: {e}", path.display())
}

/// Draws mean training episode return (extrinsic) against environment steps.
pub fn learning_curve(path: &Path, points: &[(u64, f64)], title: &str) -> Result<()> {
    learning_curves(path, &[("", points.to_vec())], title)
}

/// Step counts as axis labels: 250k, 1.5M.
pub fn steps_label(x: f64) -> String {
    if x >= 1e6 {
        format!("{:.1}M", x / 1e6)
    } else if x >= 1e3 {
        format!("{:.0}k", x / 1e3)
    } else {
        format!("{x:.0}")
    }
}

/// Colours of successive series: the Okabe–Ito hues (colour-blind safe), then grey and black,
/// enough for Table I's eight methods.
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(120, 120, 120),
    RGBColor(0, 0, 0),
];

/// A legend swatch: a short line in the series' colour.
pub fn legend_line(colour: RGBColor, width: u32) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(width))
}

/// Draws the labelled series' legend in a framed, half-transparent box at `position`.
pub fn draw_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    position: SeriesLabelPosition,
    font_size: u32,
    path: &Path,
) -> Result<()> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", font_size))
        .draw()
        .map_err(|e| draw_error(path)(&e))
}

/// Several labelled curves of episodic return against environment steps on one chart; a series
/// with an empty label gets no legend entry.
pub fn learning_curves(path: &Path, series: &[(&str, Vec<(u64, f64)>)], title: &str) -> Result<()> {
    register_font();
    let err = draw_error(path);
    let root = BitMapBackend::new(path, (900, 540)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let all = || series.iter().flat_map(|(_, points)| points.iter());
    let x_max = all().map(|p| p.0).max().unwrap_or(1).max(1) as f64;
    let (mut y_min, mut y_max) = all().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
        (lo.min(p.1), hi.max(p.1))
    });
    if !y_min.is_finite() {
        (y_min, y_max) = (-1.0, 1.0);
    }
    let pad = ((y_max - y_min) * 0.08).max(0.05);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 24))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..x_max, (y_min - pad)..(y_max + pad))
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc("environment steps")
        .y_desc("episodic return (extrinsic)")
        .x_label_formatter(&|x| steps_label(*x))
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(|e| err(&e))?;
    for (i, (label, points)) in series.iter().enumerate() {
        let colour = PALETTE[i % PALETTE.len()];
        let drawn = chart
            .draw_series(LineSeries::new(
                points.iter().map(|&(x, y)| (x as f64, y)),
                colour.stroke_width(2),
            ))
            .map_err(|e| err(&e))?;
        if !label.is_empty() {
            drawn.label(*label).legend(legend_line(colour, 2));
        }
    }
    if series.iter().any(|(label, _)| !label.is_empty()) {
        draw_legend(&mut chart, SeriesLabelPosition::UpperLeft, 15, path)?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_a_png_with_text() {
        let dir = std::env::temp_dir().join(format!("softmanip-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let with_text = dir.join("curve.png");
        learning_curve(&with_text, &[(0, -1.0), (1000, 0.5), (2000, 2.0)], "title").unwrap();
        let bytes = std::fs::read(&with_text).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        // Empty history still draws axes (no NaN ranges).
        learning_curve(&dir.join("empty.png"), &[], "empty").unwrap();
        let two = [
            ("a", vec![(0, 0.0), (10, 1.0)]),
            ("b", vec![(0, 1.0), (10, 0.0)]),
        ];
        learning_curves(&dir.join("two.png"), &two, "two").unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
