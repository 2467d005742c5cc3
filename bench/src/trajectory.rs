//! The closed-loop figures and the control verdict of a trajectory, computed row by row as it
//! comes, in constant memory: what every report opens with, for a run of any length.

use crate::csv::Row;
use crate::metrics::{Metrics, SettleBand, TAIL_FROM};
use crate::verdict::ControlVerdict;
use hil_core::Config;

/// A trajectory's figures so far. The fluctuation window (peak-to-peak) starts at a time known
/// in advance: 0.6 of the planned duration (a run that ended before it has no sample there: null).
#[derive(Clone, Debug)]
pub struct TrajectoryStats {
    band: SettleBand,
    fall_angle_rad: f64,
    /// `plant.rail_half_length_m` (0: no rail).
    rail_m: f64,
    /// Where the fluctuation window starts, s.
    tail_from_s: f64,
    rows: u64,
    /// The first row of the current stay inside the band, s.
    settled_since: Option<f64>,
    /// Largest |y| m, |theta| rad, |u| N.
    max_abs: [f64; 3],
    /// Smallest and largest y, theta, u in the fluctuation window.
    tail_lo: [f64; 3],
    tail_hi: [f64; 3],
    fell_at_s: Option<f64>,
    rail_end_at_s: Option<f64>,
    /// The samples the run planned, and its period, s (None: the rows in hand are the whole run).
    planned: Option<(u64, f64)>,
}

impl TrajectoryStats {
    /// The figures of a run of `config` (its fluctuation window from 0.6 of the planned duration).
    pub fn new(config: &Config) -> TrajectoryStats {
        let planned_s = config.samples() as f64 * config.mpc.dt_s;
        let mut stats =
            TrajectoryStats::with(config.run.fall_angle_rad, config.plant.rail_half_length_m, TAIL_FROM * planned_s);
        stats.planned = Some((config.samples() as u64, config.mpc.dt_s));
        stats
    }

    pub fn with(fall_angle_rad: f64, rail_m: f64, tail_from_s: f64) -> TrajectoryStats {
        TrajectoryStats {
            band: SettleBand::default(),
            fall_angle_rad,
            rail_m,
            tail_from_s,
            rows: 0,
            settled_since: None,
            max_abs: [0.0; 3],
            tail_lo: [f64::INFINITY; 3],
            tail_hi: [f64::NEG_INFINITY; 3],
            fell_at_s: None,
            rail_end_at_s: None,
            planned: None,
        }
    }

    /// The figures of rows in hand, the window from 0.6 of the time they span.
    pub fn of(rows: &[Row], dt_s: f64, fall_angle_rad: f64, rail_m: f64) -> TrajectoryStats {
        let duration_s = rows.last().map_or(0.0, |r| r.t_s + dt_s);
        let mut stats = TrajectoryStats::with(fall_angle_rad, rail_m, TAIL_FROM * duration_s);
        rows.iter().for_each(|r| stats.push(r));
        stats
    }

    pub fn push(&mut self, r: &Row) {
        self.rows += 1;
        let [y, _, theta, _] = r.state;
        let values = [y, theta, r.force_n];
        let inside = y.abs() <= self.band.y_m && theta.abs() <= self.band.theta_rad;
        self.settled_since = if inside { self.settled_since.or(Some(r.t_s)) } else { None };
        for (max, v) in self.max_abs.iter_mut().zip(values) {
            *max = max.max(v.abs());
        }
        if r.t_s >= self.tail_from_s - 1e-12 {
            for ((lo, hi), v) in self.tail_lo.iter_mut().zip(&mut self.tail_hi).zip(values) {
                *lo = lo.min(v);
                *hi = hi.max(v);
            }
        }
        if self.fell_at_s.is_none() && theta.abs() > self.fall_angle_rad {
            self.fell_at_s = Some(r.t_s);
        }
        // The plant puts a cart that reaches a stop exactly on it.
        if self.rail_end_at_s.is_none() && self.rail_m > 0.0 && y.abs() >= self.rail_m {
            self.rail_end_at_s = Some(r.t_s);
        }
    }

    /// Rows seen.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    pub fn metrics(&self) -> Metrics {
        // No sample in the window: nothing measured there.
        let ptp = |i: usize| (self.tail_hi[i] >= self.tail_lo[i]).then(|| self.tail_hi[i] - self.tail_lo[i]);
        Metrics {
            // "For good" is unknown for a run that ended before its planned end: not measured.
            settling_s: self.settled_since.filter(|_| self.planned.is_none_or(|(samples, _)| self.rows >= samples)),
            max_abs_y_m: self.max_abs(0),
            max_abs_theta_rad: self.max_abs(1),
            max_abs_u_n: self.max_abs(2),
            ptp_y_m: ptp(0),
            ptp_theta_rad: ptp(1),
            ptp_u_n: ptp(2),
            fell: self.fell_at_s.is_some(),
        }
    }

    /// The largest |y|, |theta|, |u| (index 0, 1, 2) of the rows seen; None before the first.
    fn max_abs(&self, i: usize) -> Option<f64> {
        (self.rows > 0).then_some(self.max_abs[i])
    }

    /// Held only where it was earned: a fall is a fall whenever it came, but a pendulum upright
    /// when the run ended before its planned end was not held by anything: not judged (null).
    pub fn verdict(&self) -> ControlVerdict {
        let short = self.planned.filter(|&(samples, _)| self.rows < samples);
        let (held, mut summary) = match (self.fell_at_s, short) {
            (None, Some(_)) if self.rows == 0 => (None, "not judged: no sample was taken".to_string()),
            (Some(t), _) => (Some(false), format!("pendulum fell at {t:.2} s")),
            (None, None) => (Some(true), "pendulum held".to_string()),
            (None, Some((samples, dt_s))) => (
                None,
                format!(
                    "not judged: the run ended at {:.2} s of its {:.2} s (upright until then)",
                    self.rows as f64 * dt_s,
                    samples as f64 * dt_s
                ),
            ),
        };
        if let Some(t) = self.rail_end_at_s {
            summary.push_str(&format!("; cart at the rail end from {t:.2} s"));
        }
        ControlVerdict {
            held,
            fell_at_s: self.fell_at_s,
            rail_end_at_s: self.rail_end_at_s,
            max_abs_theta_rad: self.max_abs(1),
            max_abs_y_m: self.max_abs(0),
            summary,
        }
    }
}

impl Metrics {
    /// The figures of `rows` (one per control sample of `dt_s`): the run lasts until the last
    /// row's sample ends.
    pub fn of(rows: &[Row], dt_s: f64, fall_angle_rad: f64) -> Metrics {
        TrajectoryStats::of(rows, dt_s, fall_angle_rad, 0.0).metrics()
    }
}

impl ControlVerdict {
    /// The verdict on `rows` under `config`.
    pub fn of(rows: &[Row], config: &Config) -> ControlVerdict {
        let (fall_angle_rad, rail_m) = (config.run.fall_angle_rad, config.plant.rail_half_length_m);
        TrajectoryStats::of(rows, config.mpc.dt_s, fall_angle_rad, rail_m).verdict()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The streamed figures equal the slice functions' on a trajectory that leaves and re-enters
    /// the band, falls and reaches the rail's end.
    #[test]
    fn streamed_figures_equal_the_whole_trajectory_figures() {
        let rows: Vec<Row> = (0..2000)
            .map(|k| {
                let t_s = k as f64 * 0.01;
                let theta = 2.0 * (-t_s).exp() * (7.0 * t_s).cos() + if k == 1500 { 0.1 } else { 0.0 };
                let y = 3.0 * (0.5 * t_s).sin() * (-0.4 * t_s).exp();
                Row { t_s, state: [y, 0.0, theta, 0.0], force_n: (3.0 * t_s).sin() * 10.0 }
            })
            .collect();
        let stats = TrajectoryStats::of(&rows, 0.01, 1.5, 1.0);
        let band = SettleBand::default();
        assert_eq!(stats.metrics().settling_s, crate::metrics::settling_time_s(&rows, band));
        assert!(stats.metrics().settling_s.is_some_and(|t| t > 15.0), "the kick at 15 s restarts settling");
        let tail_from_s = 0.6 * 20.0;
        let ptp = crate::metrics::peak_to_peak(&rows, tail_from_s, |r| r.force_n);
        assert!((stats.metrics().ptp_u_n.unwrap() - ptp).abs() < 1e-12 && ptp > 19.0);
        assert_eq!(stats.metrics().max_abs_theta_rad, Some(crate::metrics::max_abs(&rows, |r| r.state[2])));
        let fell = rows.iter().find(|r| r.state[2].abs() > 1.5).map(|r| r.t_s);
        let rail = rows.iter().find(|r| r.state[0].abs() >= 1.0).map(|r| r.t_s);
        assert_eq!((stats.verdict().fell_at_s, stats.verdict().rail_end_at_s), (fell, rail));
        assert!(fell.is_some() && rail.is_some());
    }
}
