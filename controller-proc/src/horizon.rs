//! Whether the MPC can be built for a horizon: the condensed QP's Hessian H = 2 (G'QG + w_du I)
//! is formed from the squares of the prediction matrix G, which grows as the pendulum's unstable
//! mode, e^(λ Np dt). Beyond some horizon H is no longer positive definite in floating point, or
//! so ill-conditioned that a step has no correct digit; such a configuration is refused, with
//! the longest horizon (and the smallest w_du) that would work.

use crate::model::{PredictionModel, hessian, output_weights};
use hil_core::{MpcConfig, PlantConfig};
use nalgebra::{DMatrix, DVector};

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
    match condition(&model, mpc) {
        Some(c) if c < MAX_CONDITION => Ok(()),
        found => Err(refusal(plant, mpc, &model, found)),
    }
}

/// The refusal of a horizon whose Hessian has condition `found` (None: not positive definite),
/// with the remedies that would work.
pub(crate) fn refusal(
    plant: &PlantConfig,
    mpc: &MpcConfig,
    model: &PredictionModel,
    found: Option<f64>,
) -> HorizonError {
    let rate_per_s = model.a.complex_eigenvalues().iter().map(|e| e.re).fold(f64::NEG_INFINITY, f64::max);
    let horizon_s = mpc.np as f64 * mpc.dt_s;
    let builds_at = |np: usize| {
        let model = PredictionModel::new(plant, mpc.dt_s, np, mpc.nc);
        condition(&model, mpc).is_some_and(|c| c < MAX_CONDITION)
    };
    let longest_np = longest(mpc.nc, mpc.np - 1, builds_at);
    let w_du_that_builds = (1..=30)
        .map(|k| mpc.w_du * 10f64.powi(k))
        .find(|&w_du| condition(model, &MpcConfig { w_du, ..mpc.clone() }).is_some_and(|c| c < MAX_CONDITION));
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
    HorizonError { np: mpc.np, nc: mpc.nc, dt_s: mpc.dt_s, condition: found, longest_np, w_du_that_builds, message }
}

/// Up to this many moves the condition number comes from all the eigenvalues; above it (the
/// O(nc³) eigen-decomposition would dominate the start) from the extreme two alone.
const EXACT_CONDITION_UP_TO_NC: usize = 64;

fn condition(model: &PredictionModel, mpc: &MpcConfig) -> Option<f64> {
    let h: DMatrix<f64> = hessian(&model.g, &output_weights(mpc.w_y, mpc.w_theta, mpc.np), mpc.w_du);
    let factor = h.clone().cholesky()?;
    let (lo, hi) = if h.nrows() > EXACT_CONDITION_UP_TO_NC {
        (1.0 / largest_eigenvalue(h.nrows(), |v| factor.solve(v)), largest_eigenvalue(h.nrows(), |v| &h * v))
    } else {
        let eigenvalues = h.symmetric_eigenvalues();
        (eigenvalues.min(), eigenvalues.max())
    };
    (lo > 0.0 && hi.is_finite()).then_some(hi / lo)
}

/// The largest eigenvalue of a symmetric positive definite operator, by power iteration to a
/// relative change of 1e-9 (at most 1 000 products), from a start that no eigenvector of a
/// Hessian is orthogonal to in practice. Applied to H^-1 it gives 1/λ_min. The ratio is a lower
/// bound on cond(H) that comes within 0.1 % of the eigenvalues' (the unit test), where the ratio
/// of the Cholesky factor's diagonal, used before, was off by orders of magnitude.
fn largest_eigenvalue(n: usize, apply: impl Fn(&DVector<f64>) -> DVector<f64>) -> f64 {
    let mut v = DVector::from_fn(n, |i, _| 1.0 + (i as f64 * 0.618_033_988_7).fract());
    v /= v.norm();
    let mut estimate = 0.0;
    for _ in 0..1000 {
        let w = apply(&v);
        let next = v.dot(&w);
        let norm = w.norm();
        if !(norm.is_finite() && norm > 0.0) {
            return f64::NAN;
        }
        v = w / norm;
        if (next - estimate).abs() <= 1e-9 * next.abs() {
            return next;
        }
        estimate = next;
    }
    estimate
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
    use super::{PredictionModel, condition, hessian, longest, output_weights};
    use hil_core::Config;

    #[test]
    fn the_search_finds_the_last_horizon_that_works() {
        for edge in [3, 4, 10, 57, 99] {
            assert_eq!(longest(3, 99, |n| n <= edge), Some(edge), "edge {edge}");
        }
        assert_eq!(longest(3, 99, |_| false), None);
        assert_eq!(longest(5, 4, |_| true), None);
    }

    /// Above 64 moves the condition number comes from power iterations; it must be the one the
    /// eigenvalues give, well conditioned or not (the Cholesky diagonal's ratio, used before,
    /// let a Hessian of condition ~1e17 through and the MPC's own factorization then failed).
    #[test]
    fn the_iterated_condition_is_the_eigenvalues_one() {
        for (cart_mass_kg, w_du) in [(0.0105, 9.0e-7), (1.0, 9.0e-7), (0.5, 1.0), (0.0219, 1e-3)] {
            let sets = [
                format!("plant.cart_mass_kg={cart_mass_kg}"),
                "plant.pole_mass_kg=0.103".into(),
                "plant.half_length_m=1.8".into(),
                "mpc.np=108".into(),
                "mpc.nc=65".into(),
                "mpc.dt_s=0.027".into(),
                format!("mpc.w_du={w_du}"),
            ];
            let config = Config::load(None, &sets).unwrap();
            let model = PredictionModel::new(&config.plant, config.mpc.dt_s, config.mpc.np, config.mpc.nc);
            let h = hessian(&model.g, &output_weights(config.mpc.w_y, config.mpc.w_theta, config.mpc.np), w_du);
            let eigenvalues = h.symmetric_eigenvalues();
            let exact = eigenvalues.max() / eigenvalues.min();
            // Once cond(H) ε nears 1 the eigenvalue solver's own λ_min has no digit left (it
            // may even come out negative): agreement is asked for where both are meaningful.
            let meaningful = eigenvalues.min() > 0.0 && exact < 1e12;
            match condition(&model, &config.mpc) {
                Some(iterated) if meaningful => {
                    assert!((iterated / exact - 1.0).abs() < 1e-3, "{sets:?}: {iterated:e} vs {exact:e}")
                }
                Some(iterated) => assert!(iterated > 1e12, "{sets:?}: {iterated:e} vs {exact:e}"),
                None => assert!(!meaningful, "{sets:?}: refused, condition {exact:e}"),
            }
        }
    }
}
