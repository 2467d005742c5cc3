//! The closed loop in one process, as fast as it runs: sample, control, hold the force for one
//! period while the plant integrates. Deterministic: the same configuration gives the same bits.

use crate::csv::Row;
use controller_proc::{Mpc, MpcError, PathCounts, SolvePath};
use hil_core::Config;
use plant_proc::{Friction, Plant};
use std::time::{Duration, Instant};

/// What computes the force.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Controller {
    /// The paper's MPC.
    Mpc,
    /// u = 0 (open loop).
    None,
}

/// Per-sample facts beside the CSV row.
#[derive(Clone, Copy, Debug)]
pub struct SampleInfo {
    pub path: Option<SolvePath>,
    pub iterations: u32,
    /// Controller computation time, ns (0 without a controller).
    pub solve_ns: u64,
    /// Friction forces at the sample, with the new force applied.
    pub friction: Friction,
}

/// A finished simulation.
pub struct SimOutcome {
    pub rows: Vec<Row>,
    pub samples: Vec<SampleInfo>,
    pub counts: PathCounts,
    /// Wall time of the whole loop.
    pub wall: Duration,
}

pub fn simulate(config: &Config, controller: Controller) -> Result<SimOutcome, MpcError> {
    simulate_with(config, controller, true)
}

/// As [`simulate`]; `fast_path: false` makes Clarabel solve every step's QP (for timing the
/// solver itself; the trajectory is the same to solver precision).
pub fn simulate_with(config: &Config, controller: Controller, fast_path: bool) -> Result<SimOutcome, MpcError> {
    let started = Instant::now();
    let n = config.samples();
    let dt_s = config.mpc.dt_s;
    let mut plant = Plant::new(&config.plant);
    let mut mpc = match controller {
        Controller::Mpc => {
            let mut mpc = Mpc::new(&config.plant, &config.mpc)?;
            mpc.set_fast_path(fast_path);
            Some(mpc)
        }
        Controller::None => None,
    };
    let mut rows = Vec::with_capacity(n);
    let mut samples = Vec::with_capacity(n);
    for k in 0..n {
        let state = plant.state();
        let mut info = SampleInfo { path: None, iterations: 0, solve_ns: 0, friction: Friction::default() };
        let force_n = match mpc.as_mut() {
            Some(mpc) => {
                let t0 = Instant::now();
                let step = mpc.step(&state)?;
                info.solve_ns = t0.elapsed().as_nanos() as u64;
                info.path = Some(step.path);
                info.iterations = step.iterations;
                step.force_n
            }
            None => 0.0,
        };
        info.friction = plant.friction(force_n);
        rows.push(Row { t_s: k as f64 * dt_s, state, force_n });
        samples.push(info);
        plant.step(force_n, dt_s);
    }
    Ok(SimOutcome { rows, samples, counts: mpc.map(|m| m.counts()).unwrap_or_default(), wall: started.elapsed() })
}
