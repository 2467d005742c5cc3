//! Figs. 5-13: each group's curves simulated per model, written as CSVs (and Rerun traces), the
//! group's table of metrics and its three PNGs.

use super::Options;
use super::cases::{Case, GROUPS, Group, config_for, fmt_settling, model_name, settling, simulate};
use crate::csv::{self, Row};
use crate::metrics;
use crate::plot::{self, Curve};
use anyhow::{Context, Result};
use hil_core::PlantModel;
use std::fmt::Write as _;
use std::path::Path;

/// A simulated curve with what the report says of it.
pub struct CurveRun {
    pub case: &'static Case,
    pub rows: Vec<Row>,
    pub outcome_counts: controller_proc::PathCounts,
    /// run.fall_angle_rad of the curve's configuration, rad.
    pub fall_angle_rad: f64,
}

/// Every group's curves for one model.
pub struct GroupRun {
    pub model: PlantModel,
    pub group: &'static str,
    pub curves: Vec<CurveRun>,
}

/// Runs, writes and draws every figure group; returns the curves for the verdicts.
pub fn write(
    options: &Options,
    dir: &Path,
    rec: Option<&recorder::Recorder>,
    progress: &indicatif::ProgressBar,
    report: &mut String,
) -> Result<Vec<GroupRun>> {
    let mut runs = Vec::new();
    for group in GROUPS {
        let _ = writeln!(report, "## {}\n", group.title);
        for &model in &options.models {
            let curves = simulate_group(options, group, model, dir, rec, progress)?;
            let _ = writeln!(report, "### Model `{}`\n", model_name(model));
            write_table(report, &curves);
            draw(report, group, model, &curves, dir)?;
            runs.push(GroupRun { model, group: group.slug, curves });
        }
    }
    Ok(runs)
}

/// The group's curves for `model`, each written as a CSV (and traced to Rerun).
fn simulate_group(
    options: &Options,
    group: &'static Group,
    model: PlantModel,
    dir: &Path,
    rec: Option<&recorder::Recorder>,
    progress: &indicatif::ProgressBar,
) -> Result<Vec<CurveRun>> {
    let mut curves = Vec::new();
    for case in group.cases {
        let config = config_for(&options.base, model, case.sets)?;
        let outcome = simulate(&config)?;
        if let Some(rec) = rec {
            // Each curve its own subtree, e.g. figs05-07/lagrange/black/plant/theta.
            let prefix = format!("{}/{}/{}/", group.slug, model_name(model), case.slug);
            rec.trace(&prefix, crate::traces::trace_of_sim(&outcome), crate::traces::geometry(&config));
        }
        let name = format!("{}_{}_{}.csv", group.slug, model_name(model), case.slug);
        csv::write_file(&dir.join(&name), &outcome.rows).with_context(|| format!("writing {name}"))?;
        let fall_angle_rad = config.run.fall_angle_rad;
        curves.push(CurveRun { case, rows: outcome.rows, outcome_counts: outcome.counts, fall_angle_rad });
        progress.inc(1);
    }
    Ok(curves)
}

/// One row of metrics per curve.
fn write_table(report: &mut String, curves: &[CurveRun]) {
    let _ = writeln!(
        report,
        "| case | fell | settling | overshoot theta (rad) | max abs y (m) | max abs u (N) | p-p y 6-10 s (m) | p-p theta 6-10 s (rad) | p-p u 6-10 s (N) | QP steps fast/active-set/clarabel/failed |"
    );
    let _ = writeln!(report, "|---|---|---|---|---|---|---|---|---|---|");
    for c in curves {
        let r = &c.rows;
        // A pendulum that fell (or spun round) has no overshoot to speak of.
        let fell_at = r.iter().find(|row| row.state[2].abs() > c.fall_angle_rad).map(|row| row.t_s);
        let overshoot = match fell_at {
            Some(_) => "—".to_string(),
            None => format!("{:.3}", metrics::overshoot(r, |r| r.state[2])),
        };
        let _ = writeln!(
            report,
            "| {} | {} | {} | {} | {:.3} | {:.1} | {:.2e} | {:.2e} | {:.2e} | {}/{}/{}/{} |",
            c.case.label,
            fell_at.map_or("no".to_string(), |t| format!("at {t:.2} s")),
            fmt_settling(settling(r)),
            overshoot,
            metrics::max_abs(r, |r| r.state[0]),
            metrics::max_abs(r, |r| r.force_n),
            metrics::peak_to_peak(r, 6.0, |r| r.state[0]),
            metrics::peak_to_peak(r, 6.0, |r| r.state[2]),
            metrics::peak_to_peak(r, 6.0, |r| r.force_n),
            c.outcome_counts.unconstrained,
            c.outcome_counts.active_set,
            c.outcome_counts.clarabel,
            c.outcome_counts.failed
        );
    }
    let _ = writeln!(report);
}

/// A quantity a figure shows: its axis label, short name, and value of a row.
type Quantity = (&'static str, &'static str, fn(&Row) -> f64);

const QUANTITIES: [Quantity; 3] = [
    ("cart position y (m)", "y", |r| r.state[0]),
    ("pendulum angle theta (rad)", "theta", |r| r.state[2]),
    ("control force u (N)", "u", |r| r.force_n),
];

/// The group's three figures (y, theta, u) for `model`, linked from the report.
fn draw(report: &mut String, group: &Group, model: PlantModel, curves: &[CurveRun], dir: &Path) -> Result<()> {
    for &(stem, figure, quantity) in group.figures {
        let (axis, short, value) = QUANTITIES[quantity];
        let file = format!("{stem}_{}.png", model_name(model));
        let plotted: Vec<Curve> = curves
            .iter()
            .map(|c| Curve {
                label: c.case.label,
                color: c.case.color,
                rows: &c.rows,
                fit_zoom: settling(&c.rows).is_some(),
            })
            .collect();
        let title = format!("{figure}: {short}, model {}", model_name(model));
        plot::figure(&dir.join(&file), &title, axis, &plotted, value).with_context(|| format!("drawing {file}"))?;
        let _ = writeln!(report, "![{figure}, {}]({file})", model_name(model));
    }
    let _ = writeln!(report);
    Ok(())
}
