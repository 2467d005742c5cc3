//! Figures of merit of a closed-loop trajectory, computed from its rows alone.

use crate::csv::Row;
use serde::Serialize;

/// The closed-loop figures of a trajectory, as `sim` prints them and every report holds them.
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct Metrics {
    /// When the trajectory entered [`SettleBand::default`] for good, s (null: it never did, or
    /// the run ended before its planned end, when "for good" is not known).
    pub settling_s: Option<f64>,
    /// Largest |y|, m; |theta|, rad; |u|, N; null for a run with no sample (nothing measured).
    pub max_abs_y_m: Option<f64>,
    pub max_abs_theta_rad: Option<f64>,
    pub max_abs_u_n: Option<f64>,
    /// Peak-to-peak over the last 40 % of the run (from 0.6 of its duration): y m, theta rad, u N;
    /// null when no sample reached that window (a run that ended before it measured nothing there).
    pub ptp_y_m: Option<f64>,
    pub ptp_theta_rad: Option<f64>,
    pub ptp_u_n: Option<f64>,
    /// Some sample's |theta| was beyond `run.fall_angle_rad` (π/2 by default).
    pub fell: bool,
}

/// Where the fluctuation's window starts, as a share of the run's duration.
pub const TAIL_FROM: f64 = 0.6;

/// The band a trajectory must enter and stay in to count as settled.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SettleBand {
    /// |y| bound, m.
    pub y_m: f64,
    /// |theta| bound, rad.
    pub theta_rad: f64,
}

impl Default for SettleBand {
    /// 2 % of the paper's output limits (y_max = 1 m, theta_max = 1.2 rad).
    fn default() -> Self {
        SettleBand { y_m: 0.02, theta_rad: 0.024 }
    }
}

impl std::fmt::Display for SettleBand {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "|y| <= {} m and |theta| <= {} rad from then on", self.y_m, self.theta_rad)
    }
}

/// The first sample time after which every sample is inside `band`; None if the last one is not.
pub fn settling_time_s(rows: &[Row], band: SettleBand) -> Option<f64> {
    let inside = |r: &Row| r.state[0].abs() <= band.y_m && r.state[2].abs() <= band.theta_rad;
    let last_outside = rows.iter().rposition(|r| !inside(r));
    match last_outside {
        None => rows.first().map(|r| r.t_s),
        Some(i) if i + 1 < rows.len() => Some(rows[i + 1].t_s),
        Some(_) => None,
    }
}

/// Largest |value| over the rows.
pub fn max_abs(rows: &[Row], value: impl Fn(&Row) -> f64) -> f64 {
    rows.iter().map(|r| value(r).abs()).fold(0.0, f64::max)
}

/// Peak-to-peak of `value` over the rows with t >= from_s.
pub fn peak_to_peak(rows: &[Row], from_s: f64, value: impl Fn(&Row) -> f64) -> f64 {
    let (lo, hi) = rows
        .iter()
        .filter(|r| r.t_s >= from_s - 1e-12)
        .map(value)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if hi >= lo { hi - lo } else { 0.0 }
}

/// Overshoot of y: the largest excursion to the opposite side of y's first departure, m.
pub fn overshoot(rows: &[Row], value: impl Fn(&Row) -> f64) -> f64 {
    let first = rows.first().map(&value).unwrap_or(0.0);
    let sign = if first != 0.0 {
        first.signum()
    } else {
        rows.iter().map(&value).find(|v| *v != 0.0).map(f64::signum).unwrap_or(1.0)
    };
    rows.iter().map(|r| -sign * value(r)).fold(0.0, f64::max)
}

/// The q-quantile (0..=1) of `sorted` by the nearest-rank method; NaN when empty.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(theta: &[f64]) -> Vec<Row> {
        theta
            .iter()
            .enumerate()
            .map(|(k, &th)| Row { t_s: k as f64 * 0.5, state: [0.0, 0.0, th, 0.0], force_n: 0.0 })
            .collect()
    }

    #[test]
    fn settling_time_is_the_first_sample_of_the_final_stay_in_the_band() {
        let band = SettleBand { y_m: 1.0, theta_rad: 0.1 };
        assert_eq!(settling_time_s(&rows(&[0.5, 0.05, 0.2, 0.05, 0.0]), band), Some(1.5));
        assert_eq!(settling_time_s(&rows(&[0.5, 0.05, 0.2]), band), None);
        assert_eq!(settling_time_s(&rows(&[0.0, 0.05]), band), Some(0.0));
    }

    #[test]
    fn peak_to_peak_counts_only_the_window() {
        let r = rows(&[5.0, -5.0, 0.1, -0.2, 0.3]);
        assert!((peak_to_peak(&r, 1.0, |r| r.state[2]) - 0.5).abs() < 1e-15);
    }

    #[test]
    fn the_metrics_of_a_known_trajectory() {
        // 10 samples of 0.5 s: the tail is t >= 3 s.
        let theta = [0.5, -0.3, 0.1, 0.05, 0.0, 0.01, -0.01, 0.02, 0.0, 0.0];
        let mut r = rows(&theta);
        r[9].force_n = -7.0;
        r[7].force_n = 2.0;
        let m = Metrics::of(&r, 0.5, 0.4);
        assert_eq!(m.settling_s, Some(2.0));
        assert_eq!((m.max_abs_theta_rad, m.max_abs_u_n, m.max_abs_y_m), (Some(0.5), Some(7.0), Some(0.0)));
        // No sample, no maximum: null, not 0.
        let none = Metrics::of(&[], 0.5, 0.4);
        assert_eq!((none.max_abs_theta_rad, none.max_abs_u_n, none.max_abs_y_m), (None, None, None));
        assert!((m.ptp_theta_rad.unwrap() - 0.03).abs() < 1e-15 && m.ptp_u_n == Some(9.0) && m.ptp_y_m == Some(0.0));
        // A run that ended before its window measured no fluctuation: null, not 0.
        let mut early = crate::trajectory::TrajectoryStats::with(0.4, 0.0, 10.0);
        r.iter().for_each(|row| early.push(row));
        let m = early.metrics();
        assert_eq!((m.ptp_y_m, m.ptp_theta_rad, m.ptp_u_n), (None, None, None));
        assert!(m.fell);
        assert!(!Metrics::of(&r, 0.5, 0.6).fell);
        let never = Metrics::of(&rows(&[0.5, 0.5]), 0.5, 1.0);
        assert_eq!(never.settling_s, None);
    }

    #[test]
    fn nearest_rank_quantiles() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile(&v, 0.5), 2.0);
        assert_eq!(quantile(&v, 0.99), 4.0);
        assert_eq!(quantile(&v, 0.0), 1.0);
    }
}
