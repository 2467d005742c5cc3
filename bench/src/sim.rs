//! The closed loop in one process, as fast as it runs: sample, control, hold the force for one
//! period while the plant integrates. Deterministic: the same configuration gives the same bits.

use crate::csv::Row;
use controller_proc::{BuiltIn, Controller, PathCounts};
use hil_core::messages::ForceMsg;
use hil_core::{Config, ControllerKind};
use plant_proc::{Friction, Plant};
use std::time::{Duration, Instant};

/// Per-sample facts beside the CSV row.
#[derive(Clone, Copy, Debug)]
pub struct SampleInfo {
    /// How the force was computed (`ForceMsg::PATH_*`).
    pub path: u32,
    pub iterations: u32,
    /// Controller computation time, ns.
    pub solve_ns: u64,
    /// Friction forces at the sample, with the new force applied.
    pub friction: Friction,
}

/// A finished simulation, its rows in hand (`reproduce`, tests): [`simulate_each`] streams them.
pub struct SimOutcome {
    pub rows: Vec<Row>,
    pub samples: Vec<SampleInfo>,
    /// The MPC's steps by path (zero for the other controllers).
    pub counts: PathCounts,
    /// The LQR's gain K, when the LQR closed the loop.
    pub lqr_gain: Option<[f64; 4]>,
    /// Wall time of the whole loop.
    pub wall: Duration,
    /// A signal stopped it before its last sample (crate::interrupt).
    pub interrupted: bool,
}

/// What a simulation ends with beside its samples.
#[derive(Clone, Copy, Debug)]
pub struct SimTotals {
    /// The MPC's steps by path (zero for the other controllers).
    pub counts: PathCounts,
    /// The LQR's gain K, when the LQR closed the loop.
    pub lqr_gain: Option<[f64; 4]>,
    /// Wall time of the whole loop.
    pub wall: Duration,
    /// A signal stopped it before its last sample (crate::interrupt).
    pub interrupted: bool,
}

pub fn simulate(config: &Config, kind: ControllerKind) -> anyhow::Result<SimOutcome> {
    simulate_with(config, kind, true)
}

/// As [`simulate`]; `fast_path: false` makes the MPC's Clarabel solve every step's QP (for
/// timing the solver itself; the trajectory is the same to solver precision).
pub fn simulate_with(config: &Config, kind: ControllerKind, fast_path: bool) -> anyhow::Result<SimOutcome> {
    let (mut rows, mut samples) = (Vec::with_capacity(config.samples()), Vec::with_capacity(config.samples()));
    let totals = simulate_each(config, kind, fast_path, &mut |row, info| {
        rows.push(*row);
        samples.push(*info);
    })?;
    let SimTotals { counts, lqr_gain, wall, interrupted } = totals;
    Ok(SimOutcome { rows, samples, counts, lqr_gain, wall, interrupted })
}

/// The closed loop, each sample handed to `each` as it is computed (nothing kept: a run of any
/// length in constant memory).
pub fn simulate_each(
    config: &Config,
    kind: ControllerKind,
    fast_path: bool,
    each: &mut dyn FnMut(&Row, &SampleInfo),
) -> anyhow::Result<SimTotals> {
    let started = Instant::now();
    let n = config.samples();
    let dt_s = config.mpc.dt_s;
    let mut plant = Plant::new(&config.plant);
    let mut controller = BuiltIn::new(config, kind)?;
    if let Some(mpc) = controller.mpc() {
        mpc.set_fast_path(fast_path);
    }
    let mut interrupted = false;
    for k in 0..n {
        // Ctrl-C ends a long simulation at once, with the samples so far (one atomic load a step).
        if crate::interrupt::requested() {
            interrupted = true;
            break;
        }
        let state = plant.state();
        let t0 = Instant::now();
        let answer = controller.answer(&state)?;
        let solve_ns = if kind == ControllerKind::None { 0 } else { t0.elapsed().as_nanos() as u64 };
        let force_n = answer.force_n;
        let friction = plant.friction(force_n);
        let info = SampleInfo { path: answer.path, iterations: answer.iterations, solve_ns, friction };
        each(&Row { t_s: k as f64 * dt_s, state, force_n }, &info);
        plant.step(force_n, dt_s);
    }
    let lqr_gain = match &controller {
        BuiltIn::Lqr(lqr) => Some(lqr.gain()),
        _ => None,
    };
    let counts = controller.mpc().map(|m| m.counts()).unwrap_or_default();
    Ok(SimTotals { counts, lqr_gain, wall: started.elapsed(), interrupted })
}

/// True when the sample's force was computed by a controller (not `none`).
pub fn computed(info: &SampleInfo) -> bool {
    info.path != ForceMsg::PATH_NONE
}

/// A simulation's figures, fed sample by sample in constant memory: the trajectory's, and per
/// path the solve times and iterations as HdrHistograms (3 significant digits).
pub struct SimStats {
    pub trajectory: crate::trajectory::TrajectoryStats,
    paths: crate::report::PathCounter,
    /// Per path code: solve times, ns, and iterations.
    solve_ns: std::collections::BTreeMap<u32, hdrhistogram::Histogram<u64>>,
    iterations: std::collections::BTreeMap<u32, hdrhistogram::Histogram<u64>>,
}

/// A histogram of values from 1 to an hour in ns, 3 significant digits.
fn histogram() -> hdrhistogram::Histogram<u64> {
    hdrhistogram::Histogram::new_with_bounds(1, 3_600_000_000_000, 3).expect("valid bounds")
}

impl SimStats {
    pub fn new(config: &Config) -> SimStats {
        SimStats {
            trajectory: crate::trajectory::TrajectoryStats::new(config),
            paths: crate::report::PathCounter::default(),
            solve_ns: Default::default(),
            iterations: Default::default(),
        }
    }

    /// The figures of a simulation in hand (its window from 0.6 of the planned duration).
    pub fn of(config: &Config, outcome: &SimOutcome) -> SimStats {
        let mut stats = SimStats::new(config);
        outcome.rows.iter().zip(&outcome.samples).for_each(|(row, info)| stats.push(row, info));
        stats
    }

    pub fn push(&mut self, row: &Row, info: &SampleInfo) {
        self.trajectory.push(row);
        self.paths.count(info.path);
        // The paths are few (a controller's own): their histograms are made once each.
        self.solve_ns.entry(info.path).or_insert_with(histogram).saturating_record(info.solve_ns);
        self.iterations.entry(info.path).or_insert_with(histogram).saturating_record(u64::from(info.iterations));
    }

    /// The median and the largest iterations count of `path`'s steps (None: it took none).
    pub fn iterations(&self, path: u32) -> Option<(u64, u64)> {
        let h = self.iterations.get(&path).filter(|h| !h.is_empty())?;
        Some((h.value_at_quantile(0.5), h.max()))
    }
}

/// `sim`'s report of a finished simulation (or, of an empty one, the skeleton that `--expect`
/// paths are checked against).
pub fn report(config: &Config, stats: &SimStats, totals: &SimTotals) -> crate::report::SimReport {
    let controller = crate::report::ControllerSummary::of(config, None, &stats.paths);
    let solve = controller
        .paths
        .keys()
        .map(|name| {
            let mut h = histogram();
            for (_, path_h) in stats.solve_ns.iter().filter(|(code, _)| ForceMsg::path_name(**code) == name.as_str()) {
                let _ = h.add(path_h);
            }
            let us = |ns: u64| ns as f64 / 1e3;
            let q = |q: f64| (!h.is_empty()).then(|| us(h.value_at_quantile(q)));
            crate::report::SolveSummary {
                name: name.clone(),
                count: h.len(),
                p50_us: q(0.5),
                p90_us: q(0.9),
                p99_us: q(0.99),
                max_us: (!h.is_empty()).then(|| us(h.max())),
            }
        })
        .collect();
    let ended = if totals.interrupted { "interrupted" } else { "completed" };
    let mut head = crate::report::ReportHead::of("sim".into(), config, &stats.trajectory, ended.into(), controller);
    if totals.interrupted {
        head.interruption = Some(crate::report::Interruption::now("during the simulation"));
    }
    crate::report::SimReport { head, solve, wall_s: totals.wall.as_secs_f64(), config: config.clone() }
}

impl SimTotals {
    /// A simulation of no samples.
    pub fn empty() -> SimTotals {
        SimTotals { counts: PathCounts::default(), lqr_gain: None, wall: Duration::ZERO, interrupted: false }
    }
}
