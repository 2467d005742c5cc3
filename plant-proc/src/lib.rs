//! The nonlinear cart-pole of the paper's Section 2 (Coulomb friction through the normal force,
//! viscous cart friction, hinge damping), integrated over one control interval with the force held,
//! the process that runs it in real time, and the ODrive drive emulator that attaches it to a
//! CAN bus.

pub mod drive;
pub mod emulator;
mod integrator;
mod model;
pub mod process;
mod wall;

pub use integrator::{DormandPrince, IntervalStats};
pub use model::{Derivative, Friction, Mode, PlantParams, State, coulomb_coefficient, viscous_coefficient};
pub use wall::WallTime;

use hil_core::PlantConfig;

/// The simulated plant: its parameters, its state and its integrator.
#[derive(Clone, Debug)]
pub struct Plant {
    params: PlantParams,
    state: State,
    integrator: DormandPrince,
}

impl Plant {
    /// A plant at `config.x0`.
    pub fn new(config: &PlantConfig) -> Plant {
        Plant::with_state(config, config.x0)
    }

    /// A plant at `state` [y m, y_dot m/s, theta rad, theta_dot rad/s].
    pub fn with_state(config: &PlantConfig, state: State) -> Plant {
        Plant {
            params: PlantParams::from_config(config),
            state,
            integrator: DormandPrince::new(config.integrator_rtol, config.integrator_atol),
        }
    }

    /// The current state [y m, y_dot m/s, theta rad, theta_dot rad/s].
    pub fn state(&self) -> State {
        self.state
    }

    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// Advances the state by `interval_s` with the force `force_n` held (zero-order hold).
    pub fn step(&mut self, force_n: f64, interval_s: f64) -> IntervalStats {
        let params = &self.params;
        self.integrator.integrate(
            &mut self.state,
            interval_s,
            |x| params.mode(x, force_n),
            |x, mode| params.derivative_held(x, force_n, mode).dx,
            |x| params.past_stop_m(x),
            |x| params.impact(x),
        )
    }

    /// The friction forces acting now, with `force_n` applied (for logging).
    pub fn friction(&self, force_n: f64) -> Friction {
        let mode = self.params.mode(&self.state, force_n);
        self.params.derivative_held(&self.state, force_n, mode).friction
    }

    /// The end stop the cart is held at (+1, -1), or 0 when it is free or there is no rail.
    pub fn at_stop(&self, force_n: f64) -> i8 {
        self.params.mode(&self.state, force_n).stop
    }

    /// Mechanical energy (kinetic plus potential, zero with the pendulum level), J.
    pub fn energy_j(&self) -> f64 {
        self.params.energy_j(&self.state)
    }
}
