//! A verdict on each of the paper's conclusions, computed from the trajectories and timings.

use super::Options;
use super::cases::{fmt_settling, model_name, settling};
use super::figures::GroupRun;
use super::table3::TimingRow;
use crate::csv::Row;
use crate::metrics;
use std::fmt::Write as _;

/// A verdict on one of the paper's claims.
#[derive(Clone, Debug, PartialEq)]
pub struct Verdict {
    pub holds: bool,
    /// The numbers that decide it.
    pub evidence: String,
}

impl Verdict {
    pub fn word(&self) -> &'static str {
        if self.holds { "**holds**" } else { "**does not hold**" }
    }
}

/// Coulomb friction causes the stable fluctuation: with friction, theta keeps a peak-to-peak of
/// at least 1 mrad over 6-10 s while staying upright, and at least ten times that without.
pub fn fluctuation_verdict(with_friction: &[Row], without_friction: &[Row]) -> Verdict {
    let pp = |rows: &[Row]| metrics::peak_to_peak(rows, 6.0, |r| r.state[2]);
    let upright = |rows: &[Row]| rows.iter().filter(|r| r.t_s >= 6.0).all(|r| r.state[2].abs() < 0.1);
    let (with, without) = (pp(with_friction), pp(without_friction));
    let holds = upright(with_friction) && upright(without_friction) && with >= 1e-3 && with >= 10.0 * without;
    let evidence = format!(
        "theta peak-to-peak over 6-10 s: {:.2} mrad with mu = 0.05, {:.3} mrad with mu = 0 (ratio {}); upright after 6 s: {} / {}",
        with * 1e3,
        without * 1e3,
        if without > 0.0 { format!("{:.0}", with / without) } else { "inf".into() },
        upright(with_friction),
        upright(without_friction)
    );
    Verdict { holds, evidence }
}

/// Linear MPC respects the force limit and still controls: |u| never above 50 N, and it settles.
pub fn force_limit_verdict(limited: &[Row], u_max_n: f64) -> Verdict {
    let max_u = metrics::max_abs(limited, |r| r.force_n);
    let settled = settling(limited);
    Verdict {
        holds: max_u <= u_max_n + 1e-9 && settled.is_some(),
        evidence: format!("max |u| = {max_u:.2} N (limit {u_max_n} N); settling {}", fmt_settling(settled)),
    }
}

/// Larger horizons improve the response: settling time does not grow as Nc (at Np 15) and Np
/// (at Nc 5) grow. A run that never settles counts as infinitely slow.
pub fn horizon_verdict(by_nc: &[(usize, Option<f64>)], by_np: &[(usize, Option<f64>)]) -> Verdict {
    let key = |t: Option<f64>| t.unwrap_or(f64::INFINITY);
    let monotone = |v: &[(usize, Option<f64>)]| v.windows(2).all(|w| key(w[1].1) <= key(w[0].1));
    let list = |v: &[(usize, Option<f64>)], name: &str| {
        v.iter().map(|(n, t)| format!("{name} {n}: {}", fmt_settling(*t))).collect::<Vec<_>>().join(", ")
    };
    Verdict {
        holds: monotone(by_nc) && monotone(by_np),
        evidence: format!("settling at Np 15: {}; at Nc 5: {}", list(by_nc, "Nc"), list(by_np, "Np")),
    }
}

/// Computation time grows with the horizons: with a QP solved on every step (as the paper did),
/// the mean time per MPC step rises with Nc (at Np 15) and with Np (at Nc 5).
pub fn computation_verdict(table: &[TimingRow]) -> Verdict {
    let mean = |np: usize, nc: usize| table.iter().find(|r| r.np == np && r.nc == nc).map(|r| r.clarabel.mean_step_us);
    let series = |pairs: &[(usize, usize)]| pairs.iter().map(|&(np, nc)| mean(np, nc)).collect::<Option<Vec<f64>>>();
    let increasing = |v: &Option<Vec<f64>>| v.as_ref().is_some_and(|v| v.windows(2).all(|w| w[1] > w[0]));
    let by_nc = series(&[(15, 2), (15, 5), (15, 8)]);
    let by_np = series(&[(10, 5), (15, 5), (20, 5)]);
    let show = |v: &Option<Vec<f64>>| v.as_ref().map_or("missing".into(), |v| ordered(v));
    Verdict {
        holds: increasing(&by_nc) && increasing(&by_np),
        evidence: format!(
            "mean µs per MPC step with Clarabel on every step, Nc 2/5/8 at Np 15: {}; Np 10/15/20 at Nc 5: {}",
            show(&by_nc),
            show(&by_np)
        ),
    }
}

/// The figures with the relation that holds between each two (`<`, `>`, or `≈` within 1 %):
/// "53.32 < 82.64 > 61.20".
fn ordered(values: &[f64]) -> String {
    let mut text = values.first().map_or(String::new(), |v| format!("{v:.2}"));
    for w in values.windows(2) {
        let relation = if (w[1] - w[0]).abs() <= 0.01 * w[0].abs().max(w[1].abs()) {
            "≈"
        } else if w[1] > w[0] {
            "<"
        } else {
            ">"
        };
        text.push_str(&format!(" {relation} {:.2}", w[1]));
    }
    text
}

/// The verdicts' section of the report: per model the conclusions judged from its curves, then
/// the one judged from Table 3.
pub fn write(options: &Options, runs: &[GroupRun], table: &[TimingRow], report: &mut String) {
    let _ = writeln!(report, "## Verdicts on the paper's conclusions\n");
    for &model in &options.models {
        let find = |group: &str, slug: &str| -> &[Row] {
            runs.iter()
                .find(|r| r.model == model && r.group == group)
                .and_then(|r| r.curves.iter().find(|c| c.case.slug == slug))
                .map(|c| c.rows.as_slice())
                .unwrap_or(&[])
        };
        let _ = writeln!(report, "### Model `{}`\n", model_name(model));
        let v = fluctuation_verdict(find("figs05-07", "black"), find("figs05-07", "blue"));
        let _ = writeln!(
            report,
            "- Conclusion (3), the stable fluctuation is caused by Coulomb friction: {}. {}.",
            v.word(),
            v.evidence
        );
        let v = force_limit_verdict(find("figs05-07", "red"), 50.0);
        let _ = writeln!(
            report,
            "- Conclusion (4), linear MPC respects the 50 N force limit and still controls: {}. {}.",
            v.word(),
            v.evidence
        );
        let by_nc: Vec<(usize, Option<f64>)> =
            [(2, "nc2"), (5, "nc5"), (8, "nc8")].iter().map(|&(n, s)| (n, settling(find("figs08-10", s)))).collect();
        let by_np: Vec<(usize, Option<f64>)> = [(10, "np10"), (15, "np15"), (20, "np20")]
            .iter()
            .map(|&(n, s)| (n, settling(find("figs11-13", s))))
            .collect();
        let v = horizon_verdict(&by_nc, &by_np);
        let _ = writeln!(
            report,
            "- Conclusion (6), larger control and prediction horizons improve the response: {}. {}.",
            v.word(),
            v.evidence
        );
        let v = fluctuation_verdict(find("controllers", "lqr"), find("controllers", "lqr-mu0"));
        let _ = writeln!(
            report,
            "- Not the paper's: the fluctuation comes with Coulomb friction under the LQR too (it is the plant's, \
             not the MPC's): {}. {}.",
            v.word(),
            v.evidence
        );
        let _ = writeln!(report);
    }
    let v = computation_verdict(table);
    let _ =
        writeln!(report, "- Conclusion (5), computation time grows with the horizons: {}. {}.", v.word(), v.evidence);
    let _ = writeln!(report);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reproduce::table3::Timing;

    /// 10 s at 0.05 s of theta(t) = f(t), y = 0.
    fn trajectory(theta: impl Fn(f64) -> f64) -> Vec<Row> {
        (0..200)
            .map(|k| {
                let t = k as f64 * 0.05;
                Row { t_s: t, state: [0.0, 0.0, theta(t), 0.0], force_n: 0.0 }
            })
            .collect()
    }

    #[test]
    fn the_fluctuation_verdict_follows_the_trajectories() {
        let decaying = |t: f64| 0.8 * (-2.0 * t).exp();
        let limit_cycle = |t: f64| decaying(t) + 0.015 * (std::f64::consts::PI * t).sin();
        assert!(fluctuation_verdict(&trajectory(limit_cycle), &trajectory(decaying)).holds);
        // No fluctuation with friction either: the claim is not supported.
        assert!(!fluctuation_verdict(&trajectory(decaying), &trajectory(decaying)).holds);
        // A pendulum that fell is no fluctuation.
        assert!(!fluctuation_verdict(&trajectory(|t| t), &trajectory(decaying)).holds);
    }

    #[test]
    fn the_force_and_horizon_verdicts_follow_the_numbers() {
        let mut rows = trajectory(|t| 0.8 * (-2.0 * t).exp());
        rows[3].force_n = 50.0;
        assert!(force_limit_verdict(&rows, 50.0).holds);
        rows[4].force_n = -50.5;
        assert!(!force_limit_verdict(&rows, 50.0).holds);
        assert!(horizon_verdict(&[(2, Some(4.0)), (5, Some(3.0))], &[(10, None), (15, Some(2.0))]).holds);
        assert!(!horizon_verdict(&[(2, Some(3.0)), (5, Some(4.0))], &[(10, Some(3.0))]).holds);
        assert!(!horizon_verdict(&[(2, Some(3.0)), (5, None)], &[]).holds);
    }

    #[test]
    fn the_computation_verdict_needs_growth_in_both_horizons() {
        let row = |np, nc, us| {
            let t = Timing { mean_run_ms: 0.0, std_run_ms: 0.0, mean_step_us: us, std_step_us: 0.0 };
            TimingRow { np, nc, runs: 1, fast: t, active_set: t, clarabel: t, paper_s: 0.0 }
        };
        let growing = [row(15, 2, 1.0), row(15, 5, 2.0), row(15, 8, 3.0), row(10, 5, 1.5), row(20, 5, 2.5)];
        assert!(computation_verdict(&growing).holds);
        let flat_in_np = [row(15, 2, 1.0), row(15, 5, 2.0), row(15, 8, 3.0), row(10, 5, 2.0), row(20, 5, 2.5)];
        assert!(!computation_verdict(&flat_in_np).holds);
    }

    #[test]
    fn the_relations_printed_are_the_ones_that_hold() {
        assert_eq!(ordered(&[458.44, 241.82, 498.16]), "458.44 > 241.82 < 498.16");
        assert_eq!(ordered(&[100.0, 100.5, 150.0]), "100.00 ≈ 100.50 < 150.00");
        assert_eq!(ordered(&[]), "");
    }
}
