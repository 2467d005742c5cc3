//! The controllers of the loop behind one interface: the paper's linear MPC (Section 3: the
//! linearized cart-pole, its exact discretization, the augmented incremental model and a
//! constrained QP per step, solved exactly by an unconstrained fast path when no constraint binds
//! and otherwise by a dense dual active-set method, with Clarabel where it fails or when asked),
//! an LQR, and none.

pub mod active_set;
pub mod controller;
pub mod horizon;
mod lqr;
pub mod model;
mod mpc;
pub mod process;
mod qp;

pub use controller::{Answer, BuildError, BuiltIn, Controller, explain};
pub use horizon::HorizonError;
pub use lqr::{Lqr, LqrError};
pub use mpc::{ACTIVE_SET_KKT_TOLERANCE, Mpc, MpcError, MpcStep, PathCounts, QpView, SolvePath};
pub use qp::QpLayout;
