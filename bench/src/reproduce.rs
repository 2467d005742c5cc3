//! `hil-bench reproduce`: every experiment of the paper's Section 4 (Figs. 5-13, Table 3), plus
//! the region of attraction, as CSVs, PNGs and a `report.md` whose verdicts are computed from the
//! trajectories.

use crate::csv::{self, Row};
use crate::metrics::{self, SettleBand};
use crate::plot::{self, Curve};
use crate::sim::{self, Controller, SimOutcome};
use anyhow::{Context, Result};
use hil_core::{Config, OutputConstraints, PlantModel};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// What to reproduce.
pub struct Options {
    /// The configuration every experiment starts from (embedded default, --config, --set).
    pub base: Config,
    /// Plant models to run every experiment with.
    pub models: Vec<PlantModel>,
    /// Fewer Table 3 repetitions and a coarser region-of-attraction sweep (for CI).
    pub quick: bool,
    /// Where the figures' traces go in Rerun (none: no Rerun work).
    pub rerun: Vec<recorder::Sink>,
}

/// One curve of a figure: a label, a colour, and the overrides that make it.
struct Case {
    slug: &'static str,
    label: &'static str,
    color: plotters::style::RGBColor,
    sets: &'static [&'static str],
}

/// A group of three figures (y, theta, u) over the same cases.
struct Group {
    /// Files start with this, e.g. "figs05-07".
    slug: &'static str,
    /// "Figs. 5-7".
    title: &'static str,
    /// Figure numbers for y, theta and u.
    numbers: [u32; 3],
    cases: &'static [Case],
}

const BLACK: plotters::style::RGBColor = plotters::style::RGBColor(0, 0, 0);
const BLUE: plotters::style::RGBColor = plotters::style::RGBColor(30, 90, 220);
const RED: plotters::style::RGBColor = plotters::style::RGBColor(210, 30, 30);
const GREEN: plotters::style::RGBColor = plotters::style::RGBColor(20, 150, 60);

const GROUPS: &[Group] = &[
    Group {
        slug: "figs05-07",
        title: "Figs. 5-7",
        numbers: [5, 6, 7],
        cases: &[
            Case { slug: "black", label: "mu 0.05, u_max 500 N", color: BLACK, sets: &[] },
            Case { slug: "blue", label: "mu 0 (no Coulomb friction)", color: BLUE, sets: &["plant.mu=0"] },
            Case { slug: "red", label: "u_max 50 N", color: RED, sets: &["mpc.u_max_n=50"] },
        ],
    },
    Group {
        slug: "figs08-10",
        title: "Figs. 8-10",
        numbers: [8, 9, 10],
        cases: &[
            Case { slug: "nc2", label: "Np 15, Nc 2", color: RED, sets: &["mpc.np=15", "mpc.nc=2"] },
            Case { slug: "nc5", label: "Np 15, Nc 5", color: BLUE, sets: &["mpc.np=15", "mpc.nc=5"] },
            Case { slug: "nc8", label: "Np 15, Nc 8", color: BLACK, sets: &["mpc.np=15", "mpc.nc=8"] },
        ],
    },
    Group {
        slug: "figs11-13",
        title: "Figs. 11-13",
        numbers: [11, 12, 13],
        cases: &[
            Case { slug: "np10", label: "Np 10, Nc 5", color: RED, sets: &["mpc.np=10", "mpc.nc=5"] },
            Case { slug: "np15", label: "Np 15, Nc 5", color: BLUE, sets: &["mpc.np=15", "mpc.nc=5"] },
            Case { slug: "np20", label: "Np 20, Nc 5", color: GREEN, sets: &["mpc.np=20", "mpc.nc=5"] },
        ],
    },
];

/// Table 3's combinations (Np, Nc) and the paper's MATLAB time for one 10 s simulation, s.
const TABLE3: [(usize, usize, f64); 5] = [(15, 2, 1.29), (15, 5, 1.35), (15, 8, 1.52), (10, 5, 1.21), (20, 5, 1.55)];

/// The paper's initial state and duration for every experiment.
const PAPER_SETS: &[&str] = &["plant.x0=[0.0, 0.0, 0.8, 0.0]", "run.duration_s=10.0"];

/// A verdict on one of the paper's claims.
#[derive(Clone, Debug, PartialEq)]
pub struct Verdict {
    pub holds: bool,
    /// The numbers that decide it.
    pub evidence: String,
}

impl Verdict {
    fn word(&self) -> &'static str {
        if self.holds { "**holds**" } else { "**does not hold**" }
    }
}

/// A simulated curve with what the report says of it.
struct CurveRun {
    case: &'static Case,
    rows: Vec<Row>,
    outcome_counts: controller_proc::PathCounts,
}

/// Settled: the first time after which |y| and |theta| stay in the band, before the run ends.
fn settling(rows: &[Row]) -> Option<f64> {
    metrics::settling_time_s(rows, SettleBand::default())
}

fn fmt_settling(t: Option<f64>) -> String {
    t.map_or("not settled".into(), |t| format!("{t:.2} s"))
}

/// Coulomb friction causes the stable fluctuation: with friction, theta keeps a peak-to-peak of
/// at least 1 mrad over 6-10 s while staying upright, and at least ten times that without.
pub fn fluctuation_verdict(with_friction: &[Row], without_friction: &[Row]) -> Verdict {
    let pp = |rows: &[Row]| metrics::peak_to_peak(rows, 6.0, |r| r.state[2]);
    let upright = |rows: &[Row]| rows.iter().filter(|r| r.t_s >= 6.0).all(|r| r.state[2].abs() < 0.1);
    let (with, without) = (pp(with_friction), pp(without_friction));
    let holds = upright(with_friction) && upright(without_friction) && with >= 1e-3 && with >= 10.0 * without;
    let evidence = format!(
        "theta peak-to-peak over 6-10 s: {:.2} mrad with mu = 0.05, {:.3} mrad with mu = 0 (ratio {}); upright after 6 s: {} / {}",
        with * 1e3,
        without * 1e3,
        if without > 0.0 { format!("{:.0}", with / without) } else { "inf".into() },
        upright(with_friction),
        upright(without_friction)
    );
    Verdict { holds, evidence }
}

/// Linear MPC respects the force limit and still controls: |u| never above 50 N, and it settles.
pub fn force_limit_verdict(limited: &[Row], u_max_n: f64) -> Verdict {
    let max_u = metrics::max_abs(limited, |r| r.force_n);
    let settled = settling(limited);
    Verdict {
        holds: max_u <= u_max_n + 1e-9 && settled.is_some(),
        evidence: format!("max |u| = {max_u:.2} N (limit {u_max_n} N); settling {}", fmt_settling(settled)),
    }
}

/// Larger horizons improve the response: settling time does not grow as Nc (at Np 15) and Np
/// (at Nc 5) grow. A run that never settles counts as infinitely slow.
pub fn horizon_verdict(by_nc: &[(usize, Option<f64>)], by_np: &[(usize, Option<f64>)]) -> Verdict {
    let key = |t: Option<f64>| t.unwrap_or(f64::INFINITY);
    let monotone = |v: &[(usize, Option<f64>)]| v.windows(2).all(|w| key(w[1].1) <= key(w[0].1));
    let list = |v: &[(usize, Option<f64>)], name: &str| {
        v.iter().map(|(n, t)| format!("{name} {n}: {}", fmt_settling(*t))).collect::<Vec<_>>().join(", ")
    };
    Verdict {
        holds: monotone(by_nc) && monotone(by_np),
        evidence: format!("settling at Np 15: {}; at Nc 5: {}", list(by_nc, "Nc"), list(by_np, "Np")),
    }
}

/// Computation time grows with the horizons: with a QP solved on every step (as the paper did),
/// the mean time per MPC step rises with Nc (at Np 15) and with Np (at Nc 5).
pub fn computation_verdict(table: &[TimingRow]) -> Verdict {
    let mean = |np: usize, nc: usize| table.iter().find(|r| r.np == np && r.nc == nc).map(|r| r.clarabel.mean_step_us);
    let series = |pairs: &[(usize, usize)]| pairs.iter().map(|&(np, nc)| mean(np, nc)).collect::<Option<Vec<f64>>>();
    let increasing = |v: &Option<Vec<f64>>| v.as_ref().is_some_and(|v| v.windows(2).all(|w| w[1] > w[0]));
    let by_nc = series(&[(15, 2), (15, 5), (15, 8)]);
    let by_np = series(&[(10, 5), (15, 5), (20, 5)]);
    let show = |v: &Option<Vec<f64>>| {
        v.as_ref().map_or("missing".into(), |v| v.iter().map(|m| format!("{m:.2}")).collect::<Vec<_>>().join(" < "))
    };
    Verdict {
        holds: increasing(&by_nc) && increasing(&by_np),
        evidence: format!(
            "mean µs per MPC step with Clarabel on every step, Nc 2/5/8 at Np 15: {}; Np 10/15/20 at Nc 5: {}",
            show(&by_nc),
            show(&by_np)
        ),
    }
}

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

fn config_for(base: &Config, model: PlantModel, extra: &[&str]) -> Result<Config> {
    let mut sets: Vec<String> = PAPER_SETS.iter().map(|s| s.to_string()).collect();
    sets.push(format!("plant.model={}", model_name(model)));
    sets.extend(extra.iter().map(|s| s.to_string()));
    Ok(base.with_sets(&sets)?)
}

fn model_name(model: PlantModel) -> &'static str {
    match model {
        PlantModel::Lagrange => "lagrange",
        PlantModel::Paper => "paper",
    }
}

fn policy_name(policy: OutputConstraints) -> &'static str {
    match policy {
        OutputConstraints::Drop => "drop",
        OutputConstraints::Soft => "soft",
        OutputConstraints::Off => "off",
    }
}

fn simulate(config: &Config) -> Result<SimOutcome> {
    Ok(sim::simulate(config, Controller::Mpc)?)
}

/// Runs everything into `out` (through a temporary folder renamed at the end, so `out` is never
/// half written); `progress` is told about each simulation.
pub fn reproduce(options: &Options, out: &Path, progress: &indicatif::ProgressBar) -> Result<PathBuf> {
    let partial = PathBuf::from(format!("{}.partial-{}", out.display(), std::process::id()));
    let _ = std::fs::remove_dir_all(&partial);
    std::fs::create_dir_all(&partial).with_context(|| format!("creating {}", partial.display()))?;
    let result = write_all(options, &partial, progress);
    if let Err(e) = result {
        let _ = std::fs::remove_dir_all(&partial);
        return Err(e);
    }
    if out.exists() {
        let old = PathBuf::from(format!("{}.old-{}", out.display(), std::process::id()));
        std::fs::rename(out, &old).with_context(|| format!("moving the old {} aside", out.display()))?;
        std::fs::rename(&partial, out)?;
        let _ = std::fs::remove_dir_all(&old);
    } else {
        std::fs::rename(&partial, out).with_context(|| format!("renaming to {}", out.display()))?;
    }
    Ok(out.join("report.md"))
}

/// Simulations `reproduce` will run, for the progress bar.
pub fn planned_simulations(options: &Options) -> u64 {
    let curves = GROUPS.iter().map(|g| g.cases.len()).sum::<usize>() * options.models.len();
    let timing = TABLE3.len() * table3_runs(options.quick);
    let roa = options.models.len() * 3 * roa_angles(options.quick).len();
    (curves + timing + roa) as u64
}

fn table3_runs(quick: bool) -> usize {
    if quick { 3 } else { 20 }
}

fn roa_angles(quick: bool) -> Vec<f64> {
    let step = if quick { 0.1 } else { 0.05 };
    (1..).map(|i| i as f64 * step).take_while(|a| *a <= 1.5 + 1e-9).map(|a| (a * 100.0).round() / 100.0).collect()
}

fn write_all(options: &Options, dir: &Path, progress: &indicatif::ProgressBar) -> Result<()> {
    let mut report = String::new();
    let machine = machine_description();
    let _ = writeln!(report, "# The paper's Section 4, reproduced\n");
    let _ = writeln!(
        report,
        "Generated by `hil-bench reproduce`{} on {machine}; {} build. Every number below is computed \
         from the CSVs in this folder.\n",
        if options.quick { " --quick" } else { "" },
        if cfg!(debug_assertions) { "debug" } else { "release" }
    );
    let b = &options.base;
    let _ = writeln!(
        report,
        "Base configuration: the paper's Tables 1 and 2 (embedded default and any --config/--set), \
         X0 = [0, 0, 0.8, 0], T = 10 s, dt = {} s, output constraints `{}`.\n",
        b.mpc.dt_s,
        policy_name(b.mpc.output_constraints)
    );
    let band = SettleBand::default();
    let _ = writeln!(
        report,
        "## Definitions\n\n\
         - **Settling time**: the first sample time t_s such that {band} until the end of the run \
         (10 s); \"not settled\" when the last sample is outside.\n\
         - **Overshoot**: the largest swing of theta past zero, opposite to the initial angle, rad.\n\
         - **Peak-to-peak 6-10 s**: max - min of y, theta and u over the samples with 6 s <= t <= 10 s \
         (the paper's zoomed insets: the \"stable fluctuation\").\n\
         - **QP steps**: MPC steps solved by the unconstrained fast path / by Clarabel / failed \
         (force held).\n"
    );

    // Figures 5-13.
    let rec =
        if options.rerun.is_empty() { None } else { Some(recorder::Recorder::open("reproduce", &options.rerun)?) };
    let mut runs: Vec<(PlantModel, &'static str, Vec<CurveRun>)> = Vec::new();
    for group in GROUPS {
        let _ = writeln!(report, "## {}\n", group.title);
        for &model in &options.models {
            let mut curves = Vec::new();
            for case in group.cases {
                let config = config_for(&options.base, model, case.sets)?;
                let outcome = simulate(&config)?;
                if let Some(rec) = &rec {
                    // Each curve its own subtree, e.g. figs05-07/lagrange/black/plant/theta.
                    let prefix = format!("{}/{}/{}/", group.slug, model_name(model), case.slug);
                    rec.trace(&prefix, crate::traces::trace_of_sim(&outcome), crate::traces::geometry(&config));
                }
                let name = format!("{}_{}_{}.csv", group.slug, model_name(model), case.slug);
                csv::write_file(&dir.join(&name), &outcome.rows).with_context(|| format!("writing {name}"))?;
                curves.push(CurveRun { case, rows: outcome.rows, outcome_counts: outcome.counts });
                progress.inc(1);
            }
            let _ = writeln!(report, "### Model `{}`\n", model_name(model));
            let _ = writeln!(
                report,
                "| case | settling | overshoot theta (rad) | max abs y (m) | max abs u (N) | p-p y 6-10 s (m) | p-p theta 6-10 s (rad) | p-p u 6-10 s (N) | QP steps fast/clarabel/failed |"
            );
            let _ = writeln!(report, "|---|---|---|---|---|---|---|---|---|");
            for c in &curves {
                let r = &c.rows;
                let _ = writeln!(
                    report,
                    "| {} | {} | {:.3} | {:.3} | {:.1} | {:.2e} | {:.2e} | {:.2e} | {}/{}/{} |",
                    c.case.label,
                    fmt_settling(settling(r)),
                    metrics::overshoot(r, |r| r.state[2]),
                    metrics::max_abs(r, |r| r.state[0]),
                    metrics::max_abs(r, |r| r.force_n),
                    metrics::peak_to_peak(r, 6.0, |r| r.state[0]),
                    metrics::peak_to_peak(r, 6.0, |r| r.state[2]),
                    metrics::peak_to_peak(r, 6.0, |r| r.force_n),
                    c.outcome_counts.unconstrained,
                    c.outcome_counts.clarabel,
                    c.outcome_counts.failed
                );
            }
            let _ = writeln!(report);
            let quantities: [(&str, &str, fn(&Row) -> f64); 3] = [
                ("cart position y (m)", "y", |r| r.state[0]),
                ("pendulum angle theta (rad)", "theta", |r| r.state[2]),
                ("control force u (N)", "u", |r| r.force_n),
            ];
            for (number, (axis, short, value)) in group.numbers.iter().zip(quantities) {
                let file = format!("fig{number:02}_{}.png", model_name(model));
                let plotted: Vec<Curve> = curves
                    .iter()
                    .map(|c| Curve {
                        label: c.case.label,
                        color: c.case.color,
                        rows: &c.rows,
                        fit_zoom: settling(&c.rows).is_some(),
                    })
                    .collect();
                let title = format!("Fig. {number}: {short}, model {}", model_name(model));
                plot::figure(&dir.join(&file), &title, axis, &plotted, value)
                    .with_context(|| format!("drawing {file}"))?;
                let _ = writeln!(report, "![Fig. {number}, {}]({file})", model_name(model));
            }
            let _ = writeln!(report);
            runs.push((model, group.slug, curves));
        }
    }

    // Table 3.
    let repetitions = table3_runs(options.quick);
    let timing_model = options.models[0];
    let mut table = Vec::new();
    for (np, nc, paper_s) in TABLE3 {
        let config = config_for(&options.base, timing_model, &[&format!("mpc.np={np}"), &format!("mpc.nc={nc}")])?;
        let mut timings = [(Vec::new(), Vec::new()), (Vec::new(), Vec::new())];
        for _ in 0..repetitions {
            for (fast_path, (run_ms, step_us)) in [true, false].into_iter().zip(timings.iter_mut()) {
                let outcome = sim::simulate_with(&config, Controller::Mpc, fast_path)?;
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
            clarabel: stats(&timings[1]),
            paper_s,
        });
    }
    let _ = writeln!(report, "## Table 3\n");
    let _ = writeln!(
        report,
        "Each combination simulated {repetitions} times (model `{}`, the closed loop of 200 MPC steps \
         and the plant integration), on {machine}, {} build. Mean ± standard deviation. The \
         paper's figures are MATLAB 2012a on an i7-3667U.\n",
        model_name(timing_model),
        if cfg!(debug_assertions) { "debug" } else { "release" }
    );
    let _ = writeln!(
        report,
        "\"As run\" is the controller as it runs (the exact unconstrained fast path whenever no \
         constraint binds); \"Clarabel every step\" solves the QP with Clarabel on every step, as \
         the paper's MATLAB did.\n"
    );
    let _ = writeln!(
        report,
        "| Np | Nc | as run: 10 s (ms) | as run: per step (µs) | Clarabel every step: 10 s (ms) | Clarabel every step: per step (µs) | paper: 10 s (s) | paper / ours (Clarabel) |"
    );
    let _ = writeln!(report, "|---|---|---|---|---|---|---|---|");
    for r in &table {
        let _ = writeln!(
            report,
            "| {} | {} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.1} ± {:.1} | {:.2} | {:.0}x |",
            r.np,
            r.nc,
            r.fast.mean_run_ms,
            r.fast.std_run_ms,
            r.fast.mean_step_us,
            r.fast.std_step_us,
            r.clarabel.mean_run_ms,
            r.clarabel.std_run_ms,
            r.clarabel.mean_step_us,
            r.clarabel.std_step_us,
            r.paper_s,
            r.paper_s * 1e3 / r.clarabel.mean_run_ms
        );
    }
    let _ = writeln!(report);

    // Region of attraction.
    let angles = roa_angles(options.quick);
    let _ = writeln!(report, "## Region of attraction\n");
    let _ = writeln!(
        report,
        "Not in the paper. For each model and output-constraint policy: the largest initial angle \
         theta0 (X0 = [0, 0, theta0, 0], steps of {} rad up to 1.5 rad) such that the loop settles \
         within 10 s from every angle up to it; and any larger angles from which it settles again.\n",
        angles[0]
    );
    let _ = writeln!(report, "| model | policy | largest theta0 caught from all below (rad) | also caught |");
    let _ = writeln!(report, "|---|---|---|---|");
    for &model in &options.models {
        for policy in [OutputConstraints::Drop, OutputConstraints::Soft, OutputConstraints::Off] {
            let mut caught = Vec::new();
            for &angle in &angles {
                let x0 = format!("plant.x0=[0.0, 0.0, {angle}, 0.0]");
                let policy_set = format!("mpc.output_constraints={}", policy_name(policy));
                let config = config_for(&options.base, model, &[&policy_set, &x0])?;
                caught.push(settling(&simulate(&config)?.rows).is_some());
                progress.inc(1);
            }
            let contiguous = caught.iter().take_while(|c| **c).count();
            let largest = if contiguous == 0 { "none".to_string() } else { format!("{:.2}", angles[contiguous - 1]) };
            let also: Vec<String> = angles
                .iter()
                .zip(&caught)
                .skip(contiguous)
                .filter(|(_, c)| **c)
                .map(|(a, _)| format!("{a:.2}"))
                .collect();
            let _ = writeln!(
                report,
                "| {} | {} | {largest} | {} |",
                model_name(model),
                policy_name(policy),
                if also.is_empty() { "-".into() } else { also.join(", ") }
            );
        }
    }
    let _ = writeln!(report);

    // Verdicts.
    let _ = writeln!(report, "## Verdicts on the paper's conclusions\n");
    for &model in &options.models {
        let find = |group: &str, slug: &str| -> &[Row] {
            runs.iter()
                .find(|(m, g, _)| *m == model && *g == group)
                .and_then(|(_, _, curves)| curves.iter().find(|c| c.case.slug == slug))
                .map(|c| c.rows.as_slice())
                .unwrap_or(&[])
        };
        let _ = writeln!(report, "### Model `{}`\n", model_name(model));
        let v = fluctuation_verdict(find("figs05-07", "black"), find("figs05-07", "blue"));
        let _ = writeln!(
            report,
            "- Conclusion (3), the stable fluctuation is caused by Coulomb friction: {}. {}.",
            v.word(),
            v.evidence
        );
        let v = force_limit_verdict(find("figs05-07", "red"), 50.0);
        let _ = writeln!(
            report,
            "- Conclusion (4), linear MPC respects the 50 N force limit and still controls: {}. {}.",
            v.word(),
            v.evidence
        );
        let by_nc: Vec<(usize, Option<f64>)> =
            [(2, "nc2"), (5, "nc5"), (8, "nc8")].iter().map(|&(n, s)| (n, settling(find("figs08-10", s)))).collect();
        let by_np: Vec<(usize, Option<f64>)> = [(10, "np10"), (15, "np15"), (20, "np20")]
            .iter()
            .map(|&(n, s)| (n, settling(find("figs11-13", s))))
            .collect();
        let v = horizon_verdict(&by_nc, &by_np);
        let _ = writeln!(
            report,
            "- Conclusion (6), larger control and prediction horizons improve the response: {}. {}.",
            v.word(),
            v.evidence
        );
        let _ = writeln!(report);
    }
    let v = computation_verdict(&table);
    let _ =
        writeln!(report, "- Conclusion (5), computation time grows with the horizons: {}. {}.", v.word(), v.evidence);
    let _ = writeln!(report);
    if let Some(rec) = rec {
        crate::traces::finish_batch(rec)?;
    }
    crate::report::write_atomically(&dir.join("report.md"), report.as_bytes())
}

/// "Intel(R) Xeon(R) Processor, 2 CPUs, Linux 6.1" or what can be found.
fn machine_description() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "an unknown CPU".into());
    let cpus = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let kernel =
        std::fs::read_to_string("/proc/sys/kernel/osrelease").map(|s| s.trim().to_string()).unwrap_or_default();
    format!("{cpu}, {cpus} CPUs, Linux {kernel}")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 10 s at 0.05 s of theta(t) = f(t), y = 0.
    fn trajectory(theta: impl Fn(f64) -> f64) -> Vec<Row> {
        (0..200)
            .map(|k| {
                let t = k as f64 * 0.05;
                Row { t_s: t, state: [0.0, 0.0, theta(t), 0.0], force_n: 0.0 }
            })
            .collect()
    }

    #[test]
    fn the_fluctuation_verdict_follows_the_trajectories() {
        let decaying = |t: f64| 0.8 * (-2.0 * t).exp();
        let limit_cycle = |t: f64| decaying(t) + 0.015 * (std::f64::consts::PI * t).sin();
        assert!(fluctuation_verdict(&trajectory(limit_cycle), &trajectory(decaying)).holds);
        // No fluctuation with friction either: the claim is not supported.
        assert!(!fluctuation_verdict(&trajectory(decaying), &trajectory(decaying)).holds);
        // A pendulum that fell is no fluctuation.
        assert!(!fluctuation_verdict(&trajectory(|t| t), &trajectory(decaying)).holds);
    }

    #[test]
    fn the_force_and_horizon_verdicts_follow_the_numbers() {
        let mut rows = trajectory(|t| 0.8 * (-2.0 * t).exp());
        rows[3].force_n = 50.0;
        assert!(force_limit_verdict(&rows, 50.0).holds);
        rows[4].force_n = -50.5;
        assert!(!force_limit_verdict(&rows, 50.0).holds);
        assert!(horizon_verdict(&[(2, Some(4.0)), (5, Some(3.0))], &[(10, None), (15, Some(2.0))]).holds);
        assert!(!horizon_verdict(&[(2, Some(3.0)), (5, Some(4.0))], &[(10, Some(3.0))]).holds);
        assert!(!horizon_verdict(&[(2, Some(3.0)), (5, None)], &[]).holds);
    }

    #[test]
    fn the_computation_verdict_needs_growth_in_both_horizons() {
        let row = |np, nc, us| {
            let t = Timing { mean_run_ms: 0.0, std_run_ms: 0.0, mean_step_us: us, std_step_us: 0.0 };
            TimingRow { np, nc, runs: 1, fast: t, clarabel: t, paper_s: 0.0 }
        };
        let growing = [row(15, 2, 1.0), row(15, 5, 2.0), row(15, 8, 3.0), row(10, 5, 1.5), row(20, 5, 2.5)];
        assert!(computation_verdict(&growing).holds);
        let flat_in_np = [row(15, 2, 1.0), row(15, 5, 2.0), row(15, 8, 3.0), row(10, 5, 2.0), row(20, 5, 2.5)];
        assert!(!computation_verdict(&flat_in_np).holds);
    }
}
