//! Whether the loop held the pendulum, from the trajectory: when it first fell (|theta| beyond
//! `run.fall_angle_rad`), when the cart first stood at an end stop (|y| at
//! `plant.rail_half_length_m`), the largest |theta| and |y|, and the verdict in one line.

use serde::Serialize;

/// What the loop did to the pendulum; the same in every report (`sim`, `run`, `soak`).
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct ControlVerdict {
    /// No sample's |theta| went beyond the fall angle over the whole planned run; false: it
    /// fell; null: the run ended before its planned end upright (not judged; `summary` says when).
    pub held: Option<bool>,
    /// The first sample past the fall angle, s (null: it never fell).
    pub fell_at_s: Option<f64>,
    /// The first sample with the cart at an end stop, s (null: never, or no rail).
    pub rail_end_at_s: Option<f64>,
    /// Largest |theta| over the run, rad, and largest |y|, m; null with no sample.
    pub max_abs_theta_rad: Option<f64>,
    pub max_abs_y_m: Option<f64>,
    /// "pendulum held", "pendulum fell at 2.35 s; cart at the rail end from 2.80 s", or "not
    /// judged: the run ended at 0.45 s of its 10.00 s (upright until then)".
    pub summary: String,
}

impl ControlVerdict {
    /// The verdict line of a printed report.
    pub fn line(&self) -> String {
        match (self.max_abs_theta_rad, self.max_abs_y_m) {
            (Some(theta), Some(y)) => format!("{} (max |theta| {theta:.3} rad, max |y| {y:.3} m)", self.summary),
            // Nothing measured: no maxima to read as 0.
            _ => self.summary.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::csv::Row;
    use hil_core::Config;

    fn rows(states: &[[f64; 4]]) -> Vec<Row> {
        states.iter().enumerate().map(|(k, s)| Row { t_s: k as f64 * 0.05, state: *s, force_n: 0.0 }).collect()
    }

    #[test]
    fn the_first_sample_past_the_angle_and_at_the_stop_are_the_events() {
        let mut config = Config::default();
        config.plant.rail_half_length_m = 1.0;
        let held = ControlVerdict::of(&rows(&[[0.0, 0.0, 0.8, 0.0], [0.5, 0.0, -0.3, 0.0]]), &config);
        assert!(held.held == Some(true) && held.fell_at_s.is_none() && held.rail_end_at_s.is_none());
        assert_eq!(
            (held.max_abs_theta_rad, held.max_abs_y_m, held.summary.as_str()),
            (Some(0.8), Some(0.5), "pendulum held")
        );
        let fell = ControlVerdict::of(
            &rows(&[[0.0, 0.0, 1.2, 0.0], [0.9, 0.0, 1.6, 0.0], [1.0, 0.0, 2.5, 0.0], [-1.0, 0.0, -3.0, 0.0]]),
            &config,
        );
        assert_eq!((fell.fell_at_s, fell.rail_end_at_s), (Some(0.05), Some(0.1)));
        assert_eq!(fell.summary, "pendulum fell at 0.05 s; cart at the rail end from 0.10 s");
        assert!(fell.held == Some(false) && fell.max_abs_theta_rad == Some(3.0));
    }
}
