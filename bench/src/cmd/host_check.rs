//! `hil-bench host-check`: every combination of the real-time knobs as a timer pair and as the
//! loop (crate::host_check), the table, the verdict and the best knobs' configuration.

use super::shared::{ConfigArgs, check_controller, duration_flag, preset_or_file_noting_keys, progress_bar};
use crate::exit::UsageError;
use clap::Args;
use hil_core::Config;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct HostCheckArgs {
    /// The loop: the 1 kHz preset, or this TOML file instead; --set overrides after it.
    #[command(flatten)]
    pub config: ConfigArgs,
    /// The loop's rate, Hz (sets mpc.dt_s, and a 0.5 s prediction horizon).
    #[arg(long, value_name = "HZ", default_value_t = 1000.0)]
    pub rate: f64,
    /// The deadline after each sample, µs (sets run.deadline_us).
    #[arg(long, value_name = "N", default_value_t = 500.0)]
    pub deadline_us: f64,
    /// How long each combination runs, as a timer pair and again as the loop.
    #[arg(long, value_name = "TIME", default_value = "20s")]
    pub duration: String,
    /// Write the configuration with the best knobs here.
    #[arg(long, value_name = "FILE")]
    pub write_config: Option<PathBuf>,
    /// With --write-config: when Ctrl-C stops the sweep, still write the best of the rows that
    /// completed (otherwise an interrupted sweep writes no configuration).
    #[arg(long, requires = "write_config")]
    pub best_of_completed: bool,
}

/// What `host-check` checks before it measures anything: the duration, the rate, the loop's
/// configuration and controller. The loop's configuration, and the duration per combination, s.
pub fn prepare(args: &HostCheckArgs) -> Result<(Config, hil_core::config::SetKeys, f64), UsageError> {
    super::shared::check_outputs(&[("--write-config", args.write_config.as_deref())])?;
    let duration_s = duration_flag("--duration", &args.duration, "20s, 2s")?;
    if !(args.rate.is_finite() && args.rate > 0.0) {
        return Err(UsageError::Message(format!("--rate {}: a rate in Hz > 0", args.rate)));
    }
    let dt_s = 1.0 / args.rate;
    let mut sets = vec![
        format!("mpc.dt_s={dt_s:?}"),
        format!("mpc.np={}", ((0.5 / dt_s).round() as usize).max(15)),
        format!("run.deadline_us={:?}", args.deadline_us),
    ];
    sets.extend(args.config.sets.iter().cloned());
    let (base, set_keys) = preset_or_file_noting_keys(&args.config, &sets)?;
    // Each combination's floor is measured for the duration.
    super::shared::check_floor_duration("--duration", &args.duration, duration_s, base.mpc.dt_s)?;
    check_controller(&base)?;
    Ok((base, set_keys, duration_s))
}

pub fn run(args: &HostCheckArgs) -> anyhow::Result<()> {
    let (base, set_keys, duration_s) = prepare(args)?;
    let combinations = crate::host_check::combinations(crate::host_check::fifo_permitted());
    let progress = progress_bar(combinations.len() as u64, "combinations");
    let mut rows = Vec::new();
    for knobs in combinations {
        progress.set_message(format!("{knobs:?}"));
        let row = crate::host_check::measure(&base, knobs, duration_s)?;
        progress.inc(1);
        let interrupted = row.outcome == "interrupted";
        rows.push(row);
        // Ctrl-C stops the loop it lands in (and so the sweep): the table has what ran.
        if interrupted {
            break;
        }
    }
    progress.finish_and_clear();
    let interrupted = crate::interrupt::requested();
    crate::output::print(&crate::host_check::render(&rows, &base, interrupted));
    let write = args.write_config.as_ref().filter(|_| !interrupted || args.best_of_completed);
    if interrupted && args.write_config.is_some() && write.is_none() {
        crate::output::print("wrote no configuration (--best-of-completed writes the best of the completed rows)\n");
    }
    if let (Some(path), Some(best)) = (write, crate::host_check::best(&rows)) {
        let text = crate::host_check::config_with(&base, &set_keys, rows[best].knobs);
        Config::from_toml_str(&text)?;
        crate::report::write_atomically(path, text.as_bytes())?;
        crate::output::print(&format!(
            "wrote {} (the best knobs{})\n",
            path.display(),
            if interrupted { " of the completed rows" } else { "" }
        ));
    }
    if interrupted {
        return Err(crate::interrupt::Interrupted { phase: "during host-check's sweep".into() }.into());
    }
    Ok(())
}
