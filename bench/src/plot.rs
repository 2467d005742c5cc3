//! Figures as PNG: one quantity of several trajectories, over the whole run and zoomed to the
//! settled part (6-10 s), as the paper shows them.

use crate::csv::Row;
use anyhow::{Result, anyhow};
use plotters::prelude::*;
use std::path::Path;

/// One trajectory on a figure.
pub struct Curve<'a> {
    pub label: &'a str,
    pub color: RGBColor,
    pub rows: &'a [Row],
    /// Whether the zoom's scale is fitted to this curve (false for a loop that failed, so the
    /// others' small fluctuation stays visible; the curve is then clipped).
    pub fit_zoom: bool,
}

/// Draws `value` of every curve against t: the whole run on the left, 6 s to the end on the
/// right, with a legend and labelled axes.
pub fn figure(path: &Path, title: &str, axis: &str, curves: &[Curve], value: fn(&Row) -> f64) -> Result<()> {
    let end_s = curves.iter().filter_map(|c| c.rows.last()).map(|r| r.t_s).fold(0.0, f64::max).max(1e-3);
    let root = BitMapBackend::new(path, (1400, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let root = root.titled(title, ("sans-serif", 26)).map_err(|e| anyhow!("{e}"))?;
    let (left, right) = root.split_horizontally(860);
    panel(&left, curves, value, Span { from_s: 0.0, to_s: end_s, zoom: false }, axis, "whole run")?;
    let zoom = Span { from_s: 6.0_f64.min(end_s * 0.6), to_s: end_s, zoom: true };
    panel(&right, curves, value, zoom, axis, "zoom on the settled part (unsettled runs clipped)")?;
    root.present().map_err(|e| anyhow!("writing {}: {e}", path.display()))?;
    Ok(())
}

/// The time span a panel shows; a zoomed one fits its y range to the settled curves.
#[derive(Clone, Copy)]
struct Span {
    from_s: f64,
    to_s: f64,
    zoom: bool,
}

fn panel(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    curves: &[Curve],
    value: fn(&Row) -> f64,
    span: Span,
    axis: &str,
    caption: &str,
) -> Result<()> {
    let Span { from_s, to_s, zoom } = span;
    let fitted = |c: &&Curve| !zoom || c.fit_zoom || curves.iter().all(|c| !c.fit_zoom);
    let (lo, hi) = curves
        .iter()
        .filter(fitted)
        .flat_map(|c| c.rows.iter())
        .filter(|r| r.t_s >= from_s - 1e-9 && r.t_s <= to_s + 1e-9)
        .map(value)
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (-1.0, 1.0) };
    let pad = ((hi - lo) * 0.08).max(1e-9 * (1.0 + hi.abs()));
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(from_s..to_s, (lo - pad)..(hi + pad))
        .map_err(|e| anyhow!("{e}"))?;
    chart
        .configure_mesh()
        .x_desc("time t (s)")
        .y_desc(axis)
        .y_label_formatter(&|v| format_tick(*v, hi - lo))
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    for c in curves {
        let color = c.color;
        chart
            .draw_series(LineSeries::new(
                c.rows.iter().filter(|r| r.t_s >= from_s - 1e-9).map(|r| (r.t_s, value(r))),
                color.stroke_width(2),
            ))
            .map_err(|e| anyhow!("{e}"))?
            .label(c.label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    Ok(())
}

/// Tick labels with as many digits as the range needs.
fn format_tick(v: f64, range: f64) -> String {
    if range < 1e-3 || v.abs() >= 1e4 {
        format!("{v:.2e}")
    } else if range < 0.1 {
        format!("{v:.4}")
    } else {
        format!("{v:.2}")
    }
}
