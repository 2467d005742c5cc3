//! A linear-quadratic regulator, u = -K x clamped to ±u_max: the plant linearized upright with
//! its viscous friction and hinge damping, held over the control period, K from the discrete
//! algebraic Riccati equation solved once at start-up.

use crate::model::{discretize, linearize_damped};
use hil_core::{ControllerConfig, PlantConfig};
use nalgebra::{Matrix4, Vector4};

/// Why no LQR could be built from the configuration.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LqrError {
    #[error(
        "the LQR's Riccati equation did not converge with controller.lqr_q = {q:?}, controller.lqr_r = {r} at \
         mpc.dt_s = {dt_s} s: the pendulum's angle must be weighted (lqr_q[2] > 0)"
    )]
    NoSolution { q: [f64; 4], r: f64, dt_s: f64 },
    #[error(
        "the LQR with controller.lqr_q = {q:?}, controller.lqr_r = {r} does not stabilize the linearized plant at \
         mpc.dt_s = {dt_s} s (closed-loop eigenvalue of modulus {modulus:.6}); weight the angle (lqr_q[2]) more"
    )]
    Unstable { q: [f64; 4], r: f64, dt_s: f64, modulus: f64 },
}

/// The regulator: its gain, and the model it was designed on.
#[derive(Clone, Debug)]
pub struct Lqr {
    /// K of u = -K x, for x = [y, y_dot, theta, theta_dot].
    gain: [f64; 4],
    /// Force limit, N.
    u_max_n: f64,
    /// The discrete model A_d, B_d and the Riccati solution P.
    pub ad: Matrix4<f64>,
    pub bd: Vector4<f64>,
    pub p: Matrix4<f64>,
    pub q: Matrix4<f64>,
    pub r: f64,
}

impl Lqr {
    /// Designs the regulator for `plant` at the period `dt_s`, limited to ±`u_max_n`.
    pub fn new(plant: &PlantConfig, controller: &ControllerConfig, dt_s: f64, u_max_n: f64) -> Result<Lqr, LqrError> {
        let (a, b) = linearize_damped(plant);
        let (ad, bd) = discretize(&a, &b, dt_s);
        let q = Matrix4::from_diagonal(&Vector4::from(controller.lqr_q));
        let r = controller.lqr_r;
        let no_solution = || LqrError::NoSolution { q: controller.lqr_q, r, dt_s };
        let p = solve_dare(&ad, &bd, &q, r).ok_or_else(no_solution)?;
        let k = (bd.transpose() * p * ad) / (r + (bd.transpose() * p * bd)[0]);
        let gain = [k[0], k[1], k[2], k[3]];
        let closed = ad - bd * k;
        let modulus = closed.complex_eigenvalues().iter().map(|e| e.norm()).fold(0.0, f64::max);
        if !modulus.is_finite() || modulus >= 1.0 {
            return Err(LqrError::Unstable { q: controller.lqr_q, r, dt_s, modulus });
        }
        Ok(Lqr { gain, u_max_n, ad, bd, p, q, r })
    }

    /// K of u = -K x.
    pub fn gain(&self) -> [f64; 4] {
        self.gain
    }

    /// The force for `state`, clamped to ±u_max_n, N (NaN for a non-finite state).
    pub fn force_n(&self, state: &[f64; 4]) -> f64 {
        let u: f64 = -(0..4).map(|i| self.gain[i] * state[i]).sum::<f64>();
        u.clamp(-self.u_max_n, self.u_max_n)
    }

    /// ‖P - (A'PA - A'PB (R + B'PB)^-1 B'PA + Q)‖ / ‖P‖ (Frobenius): 0 for the exact solution.
    pub fn riccati_residual(&self) -> f64 {
        let (a, b, p) = (&self.ad, &self.bd, &self.p);
        let pb = p * b;
        let s = self.r + (b.transpose() * pb)[0];
        let rhs = a.transpose() * p * a - (a.transpose() * pb) * (pb.transpose() * a) / s + self.q;
        (p - rhs).norm() / p.norm()
    }
}

/// The stabilizing solution of P = A'PA - A'PB (r + B'PB)^-1 B'PA + Q by the structure-preserving
/// doubling algorithm (quadratic convergence: a few dozen iterations even at 1 kHz, where the
/// plain Riccati recursion needs tens of thousands), then two refining Riccati steps.
fn solve_dare(a: &Matrix4<f64>, b: &Vector4<f64>, q: &Matrix4<f64>, r: f64) -> Option<Matrix4<f64>> {
    let identity = Matrix4::identity();
    let (mut ak, mut gk, mut hk) = (*a, b * b.transpose() / r, *q);
    for _ in 0..200 {
        let w = (identity + gk * hk).try_inverse()?;
        let next_a = ak * w * ak;
        let next_g = gk + ak * w * gk * ak.transpose();
        let next_h = hk + ak.transpose() * hk * w * ak;
        let change = (next_h - hk).norm();
        (ak, gk, hk) = (next_a, (next_g + next_g.transpose()) * 0.5, (next_h + next_h.transpose()) * 0.5);
        if !hk.iter().all(|v| v.is_finite()) {
            return None;
        }
        if change <= 1e-15 * hk.norm() {
            let mut p = hk;
            for _ in 0..2 {
                let pb = p * b;
                let s = r + (b.transpose() * pb)[0];
                p = a.transpose() * p * a - (a.transpose() * pb) * (pb.transpose() * a) / s + q;
                p = (p + p.transpose()) * 0.5;
            }
            return Some(p);
        }
    }
    None
}
