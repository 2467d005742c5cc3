//! The paper's linear MPC (Section 3): the linearized cart-pole, its exact discretization, the
//! augmented incremental model and a constrained QP per step, solved exactly by an unconstrained
//! fast path when no constraint binds and by Clarabel otherwise.

pub mod horizon;
pub mod model;
mod mpc;
pub mod process;
mod qp;

pub use horizon::HorizonError;
pub use mpc::{Mpc, MpcError, MpcStep, PathCounts, QpView, SolvePath};
pub use qp::QpLayout;
