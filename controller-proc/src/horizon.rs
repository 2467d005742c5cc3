//! Whether the MPC can be built for a horizon: the condensed QP's Hessian H = 2 (G'QG + w_du I)
//! is formed from the squares of the prediction matrix G, which grows as the pendulum's unstable
//! mode, e^(λ Np dt). Beyond some horizon H is no longer positive definite in floating point, or
//! so ill-conditioned that a step has no correct digit; such a configuration is refused, with
//! the longest horizon (and the smallest w_du) that would work.

use crate::model::{PredictionModel, hessian, output_weights};
use hil_core::{MpcConfig, PlantConfig};
use nalgebra::DMatrix;

/// The largest condition number accepted: cond(H) ε < 0.1, so that the step keeps about one
/// correct digit at worst (the paper's case has 7.4e5).
pub const MAX_CONDITION: f64 = 0.1 / f64::EPSILON;

/// Why the MPC cannot be built: the horizon, and what would work; the message says what grows.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct HorizonError {
    pub np: usize,
    pub nc: usize,
    pub dt_s: f64,
    /// cond(H), None where H is not positive definite as computed.
    pub condition: Option<f64>,
    /// The longest np (at this dt_s, nc and w_du) that builds, if any.
    pub longest_np: Option<usize>,
    /// The smallest w_du (a power of ten times this one) with which this horizon builds.
    pub w_du_that_builds: Option<f64>,
    /// Names mpc.np, mpc.nc and mpc.dt_s, the unstable mode's growth over the horizon, the
    /// Hessian's condition, and the remedies.
    pub message: String,
}

/// Refuses a horizon whose Hessian is not positive definite or too ill-conditioned.
pub fn check(plant: &PlantConfig, mpc: &MpcConfig) -> Result<(), HorizonError> {
    let model = PredictionModel::new(plant, mpc.dt_s, mpc.np, mpc.nc);
    let found = match condition(&model, mpc) {
        Some(c) if c < MAX_CONDITION => return Ok(()),
        other => other,
    };
    let rate_per_s = model.a.complex_eigenvalues().iter().map(|e| e.re).fold(f64::NEG_INFINITY, f64::max);
    let horizon_s = mpc.np as f64 * mpc.dt_s;
    let builds_at = |np: usize| {
        let model = PredictionModel::new(plant, mpc.dt_s, np, mpc.nc);
        condition(&model, mpc).is_some_and(|c| c < MAX_CONDITION)
    };
    let longest_np = longest(mpc.nc, mpc.np - 1, builds_at);
    let w_du_that_builds = (1..=30)
        .map(|k| mpc.w_du * 10f64.powi(k))
        .find(|&w_du| condition(&model, &MpcConfig { w_du, ..mpc.clone() }).is_some_and(|c| c < MAX_CONDITION));
    let conditioning = match found {
        Some(c) => format!("has condition number {c:.1e}, beyond the {MAX_CONDITION:.1e} a step can bear"),
        None => "is not positive definite in floating point".into(),
    };
    let mut remedies = Vec::new();
    if let Some(np) = longest_np {
        remedies.push(format!(
            "the longest horizon that builds at this mpc.dt_s and mpc.nc is mpc.np = {np} ({:.3} s)",
            np as f64 * mpc.dt_s
        ));
    }
    if let Some(w_du) = w_du_that_builds {
        remedies.push(format!("this horizon builds with mpc.w_du = {w_du:.0e}"));
    }
    let remedy = if remedies.is_empty() { "use a shorter horizon".to_string() } else { remedies.join("; or ") };
    let exponent = rate_per_s * horizon_s;
    let growth =
        if exponent.exp().is_finite() { format!("{:.1e}", exponent.exp()) } else { format!("e^{exponent:.0}") };
    let message = format!(
        "`mpc.np` = {} with `mpc.nc` = {} at `mpc.dt_s` = {} s cannot be built: the pendulum's unstable mode grows as \
         e^({rate_per_s:.2} t), by {growth} over the {horizon_s} s horizon, and the QP's Hessian (formed from the \
         squares of the predictions, beside w_du = {}) {conditioning}; {remedy}",
        mpc.np, mpc.nc, mpc.dt_s, mpc.w_du
    );
    Err(HorizonError {
        np: mpc.np,
        nc: mpc.nc,
        dt_s: mpc.dt_s,
        condition: found,
        longest_np,
        w_du_that_builds,
        message,
    })
}

/// Above this many moves the condition number is estimated from the Cholesky factor's diagonal
/// (a lower bound) instead of computed from the eigenvalues (O(nc³) at every start).
const EXACT_CONDITION_UP_TO_NC: usize = 64;

fn condition(model: &PredictionModel, mpc: &MpcConfig) -> Option<f64> {
    let h: DMatrix<f64> = hessian(&model.g, &output_weights(mpc.w_y, mpc.w_theta, mpc.np), mpc.w_du);
    let factor = h.clone().cholesky()?;
    if h.nrows() > EXACT_CONDITION_UP_TO_NC {
        let diagonal = factor.l_dirty().diagonal();
        let (lo, hi) = (diagonal.min(), diagonal.max());
        return (lo > 0.0 && hi.is_finite()).then_some((hi / lo).powi(2));
    }
    let eigenvalues = h.symmetric_eigenvalues();
    let (lo, hi) = (eigenvalues.min(), eigenvalues.max());
    (lo > 0.0 && hi.is_finite()).then_some(hi / lo)
}

/// The largest n in lo..=hi with `ok(n)`, if `ok(lo)`; `ok` holds up to some n and fails beyond.
fn longest(lo: usize, hi: usize, ok: impl Fn(usize) -> bool) -> Option<usize> {
    if hi < lo || !ok(lo) {
        return None;
    }
    let (mut good, mut bad) = (lo, hi + 1);
    while bad - good > 1 {
        let mid = good + (bad - good) / 2;
        if ok(mid) { good = mid } else { bad = mid }
    }
    Some(good)
}

#[cfg(test)]
mod tests {
    use super::longest;

    #[test]
    fn the_search_finds_the_last_horizon_that_works() {
        for edge in [3, 4, 10, 57, 99] {
            assert_eq!(longest(3, 99, |n| n <= edge), Some(edge), "edge {edge}");
        }
        assert_eq!(longest(3, 99, |_| false), None);
        assert_eq!(longest(5, 4, |_| true), None);
    }
}
