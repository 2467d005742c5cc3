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

/// A finished simulation.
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

pub fn simulate(config: &Config, kind: ControllerKind) -> anyhow::Result<SimOutcome> {
    simulate_with(config, kind, true)
}

/// As [`simulate`]; `fast_path: false` makes the MPC's Clarabel solve every step's QP (for
/// timing the solver itself; the trajectory is the same to solver precision).
pub fn simulate_with(config: &Config, kind: ControllerKind, fast_path: bool) -> anyhow::Result<SimOutcome> {
    let started = Instant::now();
    let n = config.samples();
    let dt_s = config.mpc.dt_s;
    let mut plant = Plant::new(&config.plant);
    let mut controller = BuiltIn::new(config, kind)?;
    if let Some(mpc) = controller.mpc() {
        mpc.set_fast_path(fast_path);
    }
    let mut rows = Vec::with_capacity(n);
    let mut samples = Vec::with_capacity(n);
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
        rows.push(Row { t_s: k as f64 * dt_s, state, force_n });
        samples.push(SampleInfo { path: answer.path, iterations: answer.iterations, solve_ns, friction });
        plant.step(force_n, dt_s);
    }
    let lqr_gain = match &controller {
        BuiltIn::Lqr(lqr) => Some(lqr.gain()),
        _ => None,
    };
    let counts = controller.mpc().map(|m| m.counts()).unwrap_or_default();
    Ok(SimOutcome { rows, samples, counts, lqr_gain, wall: started.elapsed(), interrupted })
}

/// True when the sample's force was computed by a controller (not `none`).
pub fn computed(info: &SampleInfo) -> bool {
    info.path != ForceMsg::PATH_NONE
}

/// `sim`'s report of a finished simulation (or, of an empty one, the skeleton that `--expect`
/// paths are checked against).
pub fn report(config: &Config, outcome: &SimOutcome) -> crate::report::SimReport {
    use crate::metrics::quantile;
    let controller = crate::report::ControllerSummary::new(config, None, outcome.samples.iter().map(|i| i.path));
    let solve = controller
        .paths
        .keys()
        .map(|name| {
            let mut us: Vec<f64> = outcome
                .samples
                .iter()
                .filter(|i| ForceMsg::path_name(i.path) == name.as_str())
                .map(|i| i.solve_ns as f64 / 1e3)
                .collect();
            us.sort_by(f64::total_cmp);
            let q = |q: f64| (!us.is_empty()).then(|| quantile(&us, q));
            crate::report::SolveSummary {
                name: name.clone(),
                count: us.len() as u64,
                p50_us: q(0.5),
                p90_us: q(0.9),
                p99_us: q(0.99),
                max_us: us.last().copied(),
            }
        })
        .collect();
    let ended = if outcome.interrupted { "interrupted" } else { "completed" };
    let mut head = crate::report::ReportHead::of("sim".into(), config, &outcome.rows, ended.into(), controller);
    if outcome.interrupted {
        head.interruption = Some(crate::report::Interruption::now("during the simulation"));
    }
    crate::report::SimReport { head, solve, wall_s: outcome.wall.as_secs_f64(), config: config.clone() }
}

impl SimOutcome {
    /// A simulation of no samples.
    pub fn empty() -> SimOutcome {
        SimOutcome {
            rows: Vec::new(),
            samples: Vec::new(),
            counts: PathCounts::default(),
            lqr_gain: None,
            wall: Duration::ZERO,
            interrupted: false,
        }
    }
}
