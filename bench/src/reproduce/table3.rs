//! Table 3: the computation time of repeated 10 s simulations per horizon pair, as run (the
//! fast path where no constraint binds), and with a QP solved on every step, as the paper's
//! MATLAB did: by the active-set method, and by Clarabel.

use super::Options;
use super::cases::{TABLE3, config_for, model_name};
use crate::sim;
use anyhow::Result;
use hil_core::QpSolver;
use std::fmt::Write as _;

/// Computation time of repeated 10 s simulations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Timing {
    /// The whole 10 s closed loop (MPC and plant), ms.
    pub mean_run_ms: f64,
    pub std_run_ms: f64,
    /// One MPC step, µs.
    pub mean_step_us: f64,
    pub std_step_us: f64,
}

/// One line of Table 3.
#[derive(Clone, Debug, PartialEq)]
pub struct TimingRow {
    pub np: usize,
    pub nc: usize,
    pub runs: usize,
    /// As the controller runs: the fast path where no constraint binds.
    pub fast: Timing,
    /// The active-set method on every step.
    pub active_set: Timing,
    /// Clarabel on every step, as the paper's MATLAB solved a QP on every step.
    pub clarabel: Timing,
    /// The paper's MATLAB time for one 10 s simulation, s.
    pub paper_s: f64,
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len().max(1) as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (mean, var.sqrt())
}

pub fn table3_runs(quick: bool) -> usize {
    if quick { 3 } else { 20 }
}

/// Measures every combination of [`TABLE3`].
pub fn measure(options: &Options, progress: &indicatif::ProgressBar) -> Result<Vec<TimingRow>> {
    let repetitions = table3_runs(options.quick);
    let mut table = Vec::new();
    for (np, nc, paper_s) in TABLE3 {
        let config = config_for(&options.base, options.models[0], &[&format!("mpc.np={np}"), &format!("mpc.nc={nc}")])?;
        let mut timings = [(Vec::new(), Vec::new()), (Vec::new(), Vec::new()), (Vec::new(), Vec::new())];
        let ways = [(true, QpSolver::ActiveSet), (false, QpSolver::ActiveSet), (false, QpSolver::Clarabel)];
        for _ in 0..repetitions {
            for ((fast_path, solver), (run_ms, step_us)) in ways.into_iter().zip(timings.iter_mut()) {
                let mut config = config.clone();
                config.mpc.qp_solver = solver;
                let outcome = super::cases::interrupted_or(sim::simulate_with(
                    &config,
                    hil_core::ControllerKind::Mpc,
                    fast_path,
                )?)?;
                run_ms.push(outcome.wall.as_secs_f64() * 1e3);
                let solve_ns: u64 = outcome.samples.iter().map(|s| s.solve_ns).sum();
                step_us.push(solve_ns as f64 / 1e3 / outcome.samples.len().max(1) as f64);
            }
            progress.inc(1);
        }
        let stats = |(run_ms, step_us): &(Vec<f64>, Vec<f64>)| {
            let ((mean_run_ms, std_run_ms), (mean_step_us, std_step_us)) = (mean_std(run_ms), mean_std(step_us));
            Timing { mean_run_ms, std_run_ms, mean_step_us, std_step_us }
        };
        table.push(TimingRow {
            np,
            nc,
            runs: repetitions,
            fast: stats(&timings[0]),
            active_set: stats(&timings[1]),
            clarabel: stats(&timings[2]),
            paper_s,
        });
    }
    Ok(table)
}

/// Table 3's section of the report.
pub fn write(report: &mut String, options: &Options, table: &[TimingRow], machine: &str) {
    let repetitions = table3_runs(options.quick);
    let _ = writeln!(report, "## Table 3\n");
    let _ = writeln!(
        report,
        "Each combination simulated {repetitions} times (model `{}`, the closed loop of 200 MPC steps \
         and the plant integration), on {machine}, {} build. Mean ± standard deviation. The \
         paper's figures are MATLAB 2012a on an i7-3667U.\n",
        model_name(options.models[0]),
        if cfg!(debug_assertions) { "debug" } else { "release" }
    );
    let _ = writeln!(
        report,
        "\"As run\" is the controller as it runs (the exact unconstrained fast path whenever no \
         constraint binds, the active-set method otherwise); \"active set every step\" and \
         \"Clarabel every step\" solve the QP on every step with that solver, as the paper's \
         MATLAB did.\n"
    );
    let _ = writeln!(
        report,
        "| Np | Nc | as run: 10 s (ms) | as run: per step (µs) | active set every step: 10 s (ms) | active set every step: per step (µs) | Clarabel every step: 10 s (ms) | Clarabel every step: per step (µs) | paper: 10 s (s) | paper / ours (Clarabel) |"
    );
    let _ = writeln!(report, "|---|---|---|---|---|---|---|---|---|---|");
    for r in table {
        let _ = writeln!(
            report,
            "| {} | {} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.1} ± {:.1} | {:.2} | {:.0}x |",
            r.np,
            r.nc,
            r.fast.mean_run_ms,
            r.fast.std_run_ms,
            r.fast.mean_step_us,
            r.fast.std_step_us,
            r.active_set.mean_run_ms,
            r.active_set.std_run_ms,
            r.active_set.mean_step_us,
            r.active_set.std_step_us,
            r.clarabel.mean_run_ms,
            r.clarabel.std_run_ms,
            r.clarabel.mean_step_us,
            r.clarabel.std_step_us,
            r.paper_s,
            r.paper_s * 1e3 / r.clarabel.mean_run_ms
        );
    }
    let _ = writeln!(report);
}
