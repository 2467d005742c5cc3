//! What the loop calls once per sample: the state in, the force out, with what the report wants
//! to know of how it was computed. The built-in controllers are one enum over it.

use crate::{Lqr, LqrError, Mpc, MpcError, SolvePath};
use hil_core::messages::ForceMsg;
use hil_core::{Config, ControllerKind};

/// One sample's answer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Answer {
    /// Force to apply from this sample on, N.
    pub force_n: f64,
    /// How it was computed: a `ForceMsg::PATH_*` code (named by `ForceMsg::path_name`).
    pub path: u32,
    /// Solver iterations of this sample (0 where nothing iterates).
    pub iterations: u32,
}

/// A controller in the loop. `answer` runs on the hot path: it must not allocate, lock or log.
pub trait Controller {
    /// The force for the state sampled now, [y m, y_dot m/s, theta rad, theta_dot rad/s]. An
    /// error (a non-finite measurement) makes the caller hold the previous force.
    fn answer(&mut self, state: &[f64; 4]) -> Result<Answer, MpcError>;
}

/// The controllers `controller.kind` names.
pub enum BuiltIn {
    /// The paper's MPC (boxed, as the LQR: both are large beside `None`).
    Mpc(Box<Mpc>),
    Lqr(Box<Lqr>),
    /// Zero force, nothing computed.
    None,
}

/// Why a built-in controller could not be built.
#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    #[error(transparent)]
    Mpc(#[from] MpcError),
    #[error(transparent)]
    Lqr(#[from] LqrError),
    #[error(
        "controller.kind = \"bus\" is a controller on the CAN bus (hil-bench run --mode can), not one controller-proc runs: choose mpc, lqr or none"
    )]
    OnTheBus,
    #[error(
        "controller.kind = \"remote\" is a controller on another computer (hil-bench join there runs one), not one controller-proc runs here: choose mpc, lqr or none"
    )]
    Remote,
}

/// Why the controller `kind` cannot be built from `config`, or nothing: every controller's
/// parameter checks in one place (an MPC horizon that cannot be solved in floating point, LQR
/// weights that do not stabilize), which hil-bench runs before it starts anything and
/// [`BuiltIn::new`] before it builds.
pub fn explain(config: &Config, kind: ControllerKind) -> Result<(), BuildError> {
    match kind {
        ControllerKind::Mpc => {
            crate::horizon::check(&config.plant, &config.mpc).map_err(|e| MpcError::from(Box::new(e)))?;
        }
        // The design is the check: a Riccati solve on a 4x4 model, microseconds.
        ControllerKind::Lqr => {
            lqr_of(config)?;
        }
        ControllerKind::None => {}
        ControllerKind::Bus => return Err(BuildError::OnTheBus),
        ControllerKind::Remote => return Err(BuildError::Remote),
    }
    Ok(())
}

fn lqr_of(config: &Config) -> Result<Lqr, LqrError> {
    Lqr::new(&config.plant, &config.controller, config.mpc.dt_s, config.mpc.u_max_n)
}

impl BuiltIn {
    /// The controller `kind` with the configuration's parameters (all allocation happens here),
    /// or why it cannot be built ([`explain`]).
    pub fn new(config: &Config, kind: ControllerKind) -> Result<BuiltIn, BuildError> {
        explain(config, kind)?;
        Ok(match kind {
            ControllerKind::Mpc => {
                BuiltIn::Mpc(Box::new(Mpc::build(&config.plant, &config.mpc).map_err(MpcError::from)?))
            }
            ControllerKind::Lqr => BuiltIn::Lqr(Box::new(lqr_of(config)?)),
            ControllerKind::None => BuiltIn::None,
            ControllerKind::Bus => return Err(BuildError::OnTheBus),
            ControllerKind::Remote => return Err(BuildError::Remote),
        })
    }

    /// The MPC, if this is it (for its counters and settings).
    pub fn mpc(&mut self) -> Option<&mut Mpc> {
        match self {
            BuiltIn::Mpc(mpc) => Some(mpc),
            _ => None,
        }
    }
}

impl Controller for BuiltIn {
    fn answer(&mut self, state: &[f64; 4]) -> Result<Answer, MpcError> {
        match self {
            BuiltIn::Mpc(mpc) => {
                let step = mpc.step(state)?;
                Ok(Answer { force_n: step.force_n, path: path_code(step.path), iterations: step.iterations })
            }
            BuiltIn::Lqr(lqr) => {
                if let Some(index) = state.iter().position(|v| !v.is_finite()) {
                    return Err(MpcError::NonFiniteState { index, value: state[index] });
                }
                Ok(Answer { force_n: lqr.force_n(state), path: ForceMsg::PATH_LQR, iterations: 0 })
            }
            BuiltIn::None => Ok(Answer { force_n: 0.0, path: ForceMsg::PATH_NONE, iterations: 0 }),
        }
    }
}

/// The message's code for an MPC step's path.
pub fn path_code(path: SolvePath) -> u32 {
    match path {
        SolvePath::Unconstrained => ForceMsg::PATH_FAST,
        SolvePath::ActiveSet => ForceMsg::PATH_ACTIVE_SET,
        SolvePath::Clarabel => ForceMsg::PATH_CLARABEL,
        SolvePath::Failed => ForceMsg::PATH_FAILED,
    }
}
