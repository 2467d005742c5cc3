//! The plant in wall time, as the real-time loop integrates it: the force acting now held up to
//! each moment the loop looks (its wake-up, the answer's arrival, the next sample), the new one
//! from the moment it is applied. The real-time process and `hil-bench replay` both step the plant
//! through this one type, so that a run's records replay it with the same integrator calls.

use crate::{Plant, State};

/// A [`Plant`] stepped along a wall clock in ns.
#[derive(Clone, Debug)]
pub struct WallTime {
    plant: Plant,
    /// The time the state is at, ns (the clock's, or from sample 0 in a replay).
    time_ns: u64,
    /// The force acting from `time_ns` on, N.
    force_n: f64,
}

impl WallTime {
    /// `plant` at `start_ns` under zero force.
    pub fn new(plant: Plant, start_ns: u64) -> WallTime {
        WallTime { plant, time_ns: start_ns, force_n: 0.0 }
    }

    /// Integrates the force acting up to `at_ns` (nothing when `at_ns` is not later: time never
    /// goes back, nor is an interval integrated twice).
    pub fn advance_to(&mut self, at_ns: u64) {
        self.plant.step(self.force_n, at_ns.saturating_sub(self.time_ns) as f64 * 1e-9);
        self.time_ns = self.time_ns.max(at_ns);
    }

    /// The force acting from now on, N.
    pub fn set_force(&mut self, force_n: f64) {
        self.force_n = force_n;
    }

    pub fn force_n(&self) -> f64 {
        self.force_n
    }

    pub fn state(&self) -> State {
        self.plant.state()
    }

    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// Lockstep: the plant stepped a whole period with `force_n` held, the clock left alone.
    pub fn step_period(&mut self, force_n: f64, period_s: f64) {
        self.force_n = force_n;
        self.plant.step(force_n, period_s);
    }
}
