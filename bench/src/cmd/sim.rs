//! `hil-bench sim`: the closed loop in one process (crate::sim), its CSV, report and traces, and
//! the summary it prints.

use super::shared::{ConfigArgs, LoopArgs, RerunArgs, check_controller, check_expectations, judge_expectations};
use crate::csv;
use crate::exit::UsageError;
use crate::metrics::{self, SettleBand};
use crate::sim::{self, SimStats, SimTotals};
use clap::Args;
use hil_core::Config;
use hil_core::messages::ForceMsg;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct SimArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    #[command(flatten)]
    pub run: LoopArgs,
    /// Write the trajectory here: t s, y m, y_dot m/s, theta rad, theta_dot rad/s, u N, one row
    /// per control sample.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    #[command(flatten)]
    pub rerun: RerunArgs,
    /// Write the JSON report here: metrics, solve times per path, controller, configuration
    /// (the run report's shape where they overlap).
    #[arg(long, value_name = "FILE.json")]
    pub report: Option<PathBuf>,
    /// Check the report after it is written (repeatable): PATH OP VALUE, e.g. 'deadline.rate <=
    /// 1e-4', 'metrics.settling_s <= 5', 'safety.holds == true' (docs/report.md lists the
    /// paths). A violated one prints its value and bound and the exit status is 1.
    #[arg(long = "expect", value_name = "EXPR")]
    pub expect: Vec<crate::expect::Expectation>,
    /// Print every path this command's report has (for --expect), given the other flags, and exit.
    #[arg(long)]
    pub list_paths: bool,
}

/// What the one-process closed loop reads: the plant, the controller and the duration.
fn sim_reads(table: &str, key: &str) -> bool {
    matches!(table, "plant" | "mpc" | "controller") || matches!((table, key), ("run", "duration_s" | "fall_angle_rad"))
}

/// What `sim` checks before it runs: the configuration, the controller, the expectations.
pub fn prepare(args: &SimArgs) -> Result<Config, UsageError> {
    let mut outputs = vec![("--csv", args.csv.as_deref()), ("--report", args.report.as_deref())];
    outputs.extend(args.rerun.save_paths().map(|path| ("--rerun save=", Some(path))));
    super::shared::check_outputs(&outputs)?;
    let config = args.config.load(&args.run.sets()?)?;
    super::shared::check_some_samples(&config, args.run.duration.as_deref())?;
    check_controller(&config)?;
    let skeleton = sim::report(&config, &SimStats::new(&config), &SimTotals::empty());
    check_expectations(&args.expect, &skeleton, "sim's report", args.list_paths)?;
    Ok(config)
}

pub fn run(args: &SimArgs) -> anyhow::Result<()> {
    let config = prepare(args)?;
    if args.list_paths {
        return Ok(());
    }
    args.config.warn_unread(sim_reads, "sim reads [plant], [mpc], [controller], run.duration_s and run.fall_angle_rad");
    // Everything is written as the samples come: a simulation of any length in constant memory.
    let mut csv = args.csv.as_deref().map(csv::Stream::open).transpose()?;
    let mut trace = match args.rerun.sinks.is_empty() {
        true => None,
        false => {
            let rec = recorder::Recorder::open("sim", &args.rerun.sinks)?;
            rec.layout("", crate::traces::settled_window_s(&config), false);
            Some(crate::traces::SimTrace::new(rec, &config))
        }
    };
    let mut stats = SimStats::new(&config);
    let progress = crate::progress::bar(config.samples() as u64, "samples");
    progress.set_message("sim");
    let totals = sim::simulate_each(&config, config.controller.kind, true, &mut |row, info| {
        stats.push(row, info);
        if stats.trajectory.rows().is_multiple_of(4096) {
            progress.set_position(stats.trajectory.rows());
        }
        if let Some(csv) = &mut csv {
            csv.push(*row);
        }
        if let Some(trace) = &mut trace {
            trace.push(row, info);
        }
    })?;
    progress.finish_and_clear();
    // Every output is written, whichever fails (a full disk under the CSV keeps the report); the
    // first failure is the command's error, after the summary.
    let csv_written = csv.map_or(Ok(()), csv::Stream::finish);
    let report = sim::report(&config, &stats, &totals);
    let report_written = args.report.as_deref().map_or(Ok(()), |path| crate::report::write_json(path, &report));
    let trace_written = trace.map_or(Ok(()), crate::traces::SimTrace::finish);
    crate::output::print(&summary(&config, &stats, &totals, &report));
    csv_written.and(report_written).and(trace_written)?;
    if totals.interrupted {
        return Err(crate::interrupt::Interrupted { phase: "during the simulation".into() }.into());
    }
    judge_expectations(&args.expect, &report)
}

/// The summary `sim` prints: the figures of its report, and the MPC's path counts.
fn summary(config: &Config, stats: &SimStats, totals: &SimTotals, report: &crate::report::SimReport) -> String {
    use std::fmt::Write;
    let samples = stats.trajectory.rows();
    let (p, m) = (&config.plant, &config.mpc);
    let duration_s = samples as f64 * m.dt_s;
    // The fluctuation's window is the planned run's last 40 %.
    let planned_s = config.samples() as f64 * m.dt_s;
    let (tail_from_s, tail_to_s) = (metrics::TAIL_FROM * planned_s, planned_s);
    let mut s = String::new();
    let x0: Vec<String> = p.x0.iter().map(|&v| readable(v)).collect();
    let _ = writeln!(
        s,
        "sim: model {}, mu {}, Np {}, Nc {}, dt {} s, u_max {} N, outputs {}, x0 [{}], {} s ({} samples), controller {}",
        toml_name(&p.model),
        readable(p.mu),
        m.np,
        m.nc,
        readable(m.dt_s),
        readable(m.u_max_n),
        toml_name(&m.output_constraints),
        x0.join(", "),
        readable(duration_s),
        samples,
        toml_name(&config.controller.kind)
    );
    if let Some(k) = totals.lqr_gain {
        let _ = writeln!(
            s,
            "  LQR gain K           [{:.6}, {:.6}, {:.6}, {:.6}] (u = -K x; lqr_q {:?}, lqr_r {})",
            k[0], k[1], k[2], k[3], config.controller.lqr_q, config.controller.lqr_r
        );
    }
    let _ = writeln!(s, "  {}", report.head.control.line());
    let metrics = &report.head.metrics;
    let settling = match metrics.settling_s {
        Some(t) => format!("{t:.2} s"),
        None => "not settled".into(),
    };
    let _ = writeln!(s, "  settling time        {settling}  ({})", SettleBand::default());
    let _ = writeln!(
        s,
        "  max |y|, |theta|, |u| {:.4} m, {:.4} rad, {:.2} N",
        metrics.max_abs_y_m.unwrap_or(f64::NAN),
        metrics.max_abs_theta_rad.unwrap_or(f64::NAN),
        metrics.max_abs_u_n.unwrap_or(f64::NAN)
    );
    let _ = writeln!(
        s,
        "  fluctuation, peak-to-peak over {tail_from_s:.1}-{tail_to_s:.1} s: y {} m, theta {} rad, u {} N",
        metrics.ptp_y_m.map_or_else(|| "—".into(), readable),
        metrics.ptp_theta_rad.map_or_else(|| "—".into(), readable),
        metrics.ptp_u_n.map_or_else(|| "—".into(), readable)
    );
    if config.controller.kind == hil_core::ControllerKind::Mpc {
        qp_summary(&mut s, stats, totals);
    }
    // `none` computes nothing: its zero solve times are no line.
    for path in report.solve.iter().filter(|p| p.count > 0 && p.name != ForceMsg::path_name(ForceMsg::PATH_NONE)) {
        let us = |v: Option<f64>| v.unwrap_or(f64::NAN);
        let _ = writeln!(
            s,
            "  solve µs, {:<8}     p50 {:.2}  p90 {:.2}  p99 {:.2}  max {:.2}  (n {})",
            path.name,
            us(path.p50_us),
            us(path.p90_us),
            us(path.p99_us),
            us(path.max_us),
            path.count
        );
    }
    let _ = writeln!(s, "  wall time            {:.2} ms", totals.wall.as_secs_f64() * 1e3);
    s
}

/// The MPC's part of the summary: steps by QP path, iterations and solve times.
fn qp_summary(s: &mut String, stats: &SimStats, totals: &SimTotals) {
    use std::fmt::Write;
    let c = totals.counts;
    let _ = writeln!(
        s,
        "  QP steps             fast {}, active-set {}, clarabel {} (outputs dropped {}), failed {}; \
         active-set fell back to Clarabel {}, robust retries {}",
        c.unconstrained, c.active_set, c.clarabel, c.outputs_dropped, c.failed, c.active_set_fallbacks, c.retries
    );
    for (path, what) in [
        (ForceMsg::PATH_ACTIVE_SET, "rows added and dropped"),
        (ForceMsg::PATH_CLARABEL, "summed over a step's solves"),
    ] {
        if let Some((p50, max)) = stats.iterations(path) {
            let _ = writeln!(s, "  {:<10} iterations p50 {p50}  max {max} ({what})", ForceMsg::path_name(path));
        }
    }
}

/// A configuration value's name as the TOML file spells it (`lagrange`, `off`, `mpc`).
fn toml_name(value: &impl serde::Serialize) -> String {
    serde_json::to_value(value).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default()
}

/// A number as a person reads it: four significant digits between 1e-3 and 1e5 (0.03174, 4.45,
/// 1311), otherwise in exponent form (1e308, 2.5e-7); integers as they are.
fn readable(v: f64) -> String {
    let magnitude = v.abs();
    if v == v.trunc() && magnitude < 1e6 {
        format!("{v}")
    } else if (1e-3..1e5).contains(&magnitude) {
        let decimals = (3 - magnitude.log10().floor() as i32).max(0) as usize;
        let text = format!("{v:.decimals$}");
        // Trailing zeros say nothing here: 4.450 is 4.45.
        if text.contains('.') { text.trim_end_matches('0').trim_end_matches('.').to_string() } else { text }
    } else {
        format!("{v:e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_and_names_read_as_a_person_writes_them() {
        assert_eq!(readable(4.450), "4.45");
        assert_eq!(readable(1e308), "1e308");
        assert_eq!(readable(0.05), "0.05");
        assert_eq!(readable(0.031742), "0.03174");
        assert_eq!(readable(500.0), "500");
        assert_eq!(readable(2.5e-7), "2.5e-7");
        assert_eq!(readable(0.0), "0");
        assert_eq!(toml_name(&hil_core::PlantModel::Lagrange), "lagrange");
        assert_eq!(toml_name(&hil_core::ControllerKind::Mpc), "mpc");
    }
}
