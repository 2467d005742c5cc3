//! Dormand-Prince 5(4) with error control, on fixed-size arrays (no allocation).
//!
//! Near zero cart velocity the Coulomb ramp is stiff (time constant about 0.15 ms with the
//! paper's parameters); the error control shrinks the step there and grows it again after.

use crate::State;

const A: [[f64; 6]; 7] = [
    [0.0; 6],
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0, 0.0, 0.0],
    [9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0, 0.0],
    [35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0],
];
/// Fifth-order solution minus the embedded fourth-order one.
const E: [f64; 7] =
    [71.0 / 57600.0, 0.0, -71.0 / 16695.0, 71.0 / 1920.0, -17253.0 / 339200.0, 22.0 / 525.0, -1.0 / 40.0];

/// Integrator work over one call of [`DormandPrince::integrate`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct IntervalStats {
    /// Steps accepted.
    pub accepted: u32,
    /// Steps rejected by the error control.
    pub rejected: u32,
    /// Steps taken at the minimum step size without meeting the tolerance.
    pub forced: u32,
}

/// The integrator, with the step size it proposes for the next interval.
#[derive(Clone, Debug)]
pub struct DormandPrince {
    /// Relative tolerance per component.
    pub rtol: f64,
    /// Absolute tolerance per component.
    pub atol: f64,
    /// Step proposed for the next step, s (0 before the first call).
    next_step_s: f64,
}

impl DormandPrince {
    pub fn new(rtol: f64, atol: f64) -> DormandPrince {
        DormandPrince { rtol, atol, next_step_s: 0.0 }
    }

    /// Integrates ẋ = f(x, mode) from 0 to `interval_s` in place. `mode(x)` is evaluated at the
    /// start of each step and held for all its stages: a right-hand side that switches (viscous
    /// friction appearing at |v| = v_c) is then smooth within every step, and the error control
    /// does not chase the switch with ever smaller steps (it did: millions of rejected steps when
    /// the cart hovered at v_c). A switch takes effect at the next step; steps there are short.
    ///
    /// `past(x)` says how far x lies beyond a boundary (an end stop; negative inside): a step
    /// that would end beyond it by more than `atol` is cut, by the secant, to end at it, and the
    /// state that reached it is handed to `impact` (which puts it back on the boundary).
    pub fn integrate<M: Copy + PartialEq>(
        &mut self,
        x: &mut State,
        interval_s: f64,
        mode: impl Fn(&State) -> M,
        f: impl Fn(&State, M) -> State,
        past: impl Fn(&State) -> f64,
        impact: impl Fn(&mut State),
    ) -> IntervalStats {
        let mut stats = IntervalStats::default();
        // A zero, negative or NaN interval: nothing to integrate.
        if interval_s.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return stats;
        }
        let min_step_s = interval_s * 1e-12;
        let mut h = if self.next_step_s > 0.0 { self.next_step_s.min(interval_s) } else { interval_s * 1e-3 };
        let mut t = 0.0;
        let mut k = [[0.0; 4]; 7];
        let mut m = mode(x);
        k[0] = f(x, m);
        while t < interval_s {
            let start_mode = mode(x);
            if start_mode != m {
                m = start_mode;
                k[0] = f(x, m);
            }
            let last = t + h >= interval_s * (1.0 - 1e-12);
            let step = if last { interval_s - t } else { h };
            let mut stage = [0.0; 4];
            for s in 1..7 {
                for i in 0..4 {
                    let mut acc = 0.0;
                    for j in 0..s {
                        acc += A[s][j] * k[j][i];
                    }
                    stage[i] = x[i] + step * acc;
                }
                k[s] = f(&stage, m);
            }
            // stage now holds the fifth-order solution (row 7 of A is its weights, FSAL).
            let mut err = 0.0f64;
            for i in 0..4 {
                let mut e = 0.0;
                for s in 0..7 {
                    e += E[s] * k[s][i];
                }
                let scale = self.atol + self.rtol * x[i].abs().max(stage[i].abs());
                err = err.max((step * e).abs() / scale);
            }

            let factor = if err == 0.0 { 5.0 } else { (0.9 * err.powf(-0.2)).clamp(0.2, 5.0) };
            let beyond = past(&stage);
            if (err <= 1.0 || step <= min_step_s) && beyond > self.atol && step > min_step_s {
                // The step crossed the boundary: retry it ending where the secant puts the crossing.
                let before = (-past(x)).max(0.0);
                stats.rejected += 1;
                h = (step * (before / (before + beyond)).clamp(0.01, 0.99)).max(min_step_s);
                continue;
            }
            if err <= 1.0 || step <= min_step_s {
                if err > 1.0 {
                    stats.forced += 1;
                }
                stats.accepted += 1;
                *x = stage;
                k[0] = k[6];
                if beyond >= 0.0 {
                    impact(x);
                    m = mode(x);
                    k[0] = f(x, m);
                }
                t = if last { interval_s } else { t + step };
                // A clipped last step says nothing about the step size the dynamics allow.
                if !last || factor < 1.0 {
                    h = step * factor;
                }
            } else {
                stats.rejected += 1;
                h = (step * factor.min(1.0)).max(min_step_s);
            }
        }
        self.next_step_s = h;
        stats
    }
}
