//! Figures of merit of a closed-loop trajectory, computed from its rows alone.

use crate::csv::Row;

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
    fn nearest_rank_quantiles() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile(&v, 0.5), 2.0);
        assert_eq!(quantile(&v, 0.99), 4.0);
        assert_eq!(quantile(&v, 0.0), 1.0);
    }
}
