//! The region of attraction (not in the paper): per model and output-constraint policy, the
//! largest initial angle from which the loop settles from every angle below it.

use super::Options;
use super::cases::{config_for, model_name, policy_name, settling, simulate};
use anyhow::Result;
use hil_core::OutputConstraints;
use std::fmt::Write as _;

pub fn roa_angles(quick: bool) -> Vec<f64> {
    let step = if quick { 0.1 } else { 0.05 };
    (1..).map(|i| i as f64 * step).take_while(|a| *a <= 1.5 + 1e-9).map(|a| (a * 100.0).round() / 100.0).collect()
}

/// Sweeps the initial angle for each model and policy; writes the section of the report.
pub fn write(options: &Options, progress: &indicatif::ProgressBar, report: &mut String) -> Result<()> {
    let angles = roa_angles(options.quick);
    let _ = writeln!(report, "## Region of attraction\n");
    let _ = writeln!(
        report,
        "Not in the paper. For each model and output-constraint policy: the largest initial angle \
         theta0 (X0 = [0, 0, theta0, 0], steps of {} rad up to 1.5 rad) such that the loop settles \
         within 10 s from every angle up to it; and any larger angles from which it settles again.\n",
        angles[0]
    );
    let _ = writeln!(report, "| model | policy | largest theta0 caught from all below (rad) | also caught |");
    let _ = writeln!(report, "|---|---|---|---|");
    for &model in &options.models {
        for policy in [OutputConstraints::Drop, OutputConstraints::Soft, OutputConstraints::Off] {
            let mut caught = Vec::new();
            for &angle in &angles {
                let x0 = format!("plant.x0=[0.0, 0.0, {angle}, 0.0]");
                let policy_set = format!("mpc.output_constraints={}", policy_name(policy));
                let config = config_for(&options.base, model, &[&policy_set, &x0])?;
                caught.push(settling(&simulate(&config)?.rows).is_some());
                progress.inc(1);
            }
            let contiguous = caught.iter().take_while(|c| **c).count();
            let largest = if contiguous == 0 { "none".to_string() } else { format!("{:.2}", angles[contiguous - 1]) };
            let also: Vec<String> = angles
                .iter()
                .zip(&caught)
                .skip(contiguous)
                .filter(|(_, c)| **c)
                .map(|(a, _)| format!("{a:.2}"))
                .collect();
            let _ = writeln!(
                report,
                "| {} | {} | {largest} | {} |",
                model_name(model),
                policy_name(policy),
                if also.is_empty() { "-".into() } else { also.join(", ") }
            );
        }
    }
    let _ = writeln!(report);
    Ok(())
}
