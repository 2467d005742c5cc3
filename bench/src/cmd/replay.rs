//! `hil-bench replay`: a real-time run re-integrated from its records (crate::replay) and
//! compared with its trajectory bit for bit. Exit 1 where they differ (a defect of the records
//! or of the plant's determinism), 2 for a run that cannot be replayed.

use crate::exit::UsageError;
use crate::replay::{DEPARTS_RAD, Pacing, Prepared, ReplayReport, Replayed, replay};
use anyhow::Context;
use clap::Args;
use hil_core::Config;
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct ReplayArgs {
    /// The run's report (`run --report`): it holds the configuration and names the records.
    #[arg(value_name = "RUN.json")]
    pub run_report: PathBuf,
    /// The timing records, when they are neither where the report says nor beside it by name.
    #[arg(long, value_name = "FILE")]
    pub timing: Option<PathBuf>,
    /// Write the replayed trajectory here (as `run --csv`).
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Replay with this built-in controller under the run's recorded timing (it answers the
    /// samples the run's controller answered; a recorded miss stays a miss) instead of the
    /// recorded forces.
    #[arg(long, value_enum, value_name = "KIND")]
    pub controller: Option<super::shared::ControllerArg>,
    /// Override a key of the run's configuration for the controller (repeatable), e.g.
    /// mpc.w_du=0.01, controller.lqr_r=0.1; implies a replay with a controller.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Let --set change the plant's keys: then it is a counterfactual on another plant, not a
    /// replay of this one.
    #[arg(long)]
    pub allow_plant_change: bool,
    /// What if each applied answer's delay after the plant's wake-up were this many times the
    /// recorded one (an answer then past the deadline is a miss); implies a replay with a controller.
    #[arg(long, value_name = "FACTOR")]
    pub delay_scale: Option<f64>,
    /// What if each applied answer came this much later (e.g. 5ms; after --delay-scale).
    #[arg(long, value_name = "TIME")]
    pub extra_delay: Option<String>,
    /// What if the run had missed nothing: every sample answered, a recorded miss at the delay of
    /// the answer before it (the safe state stays).
    #[arg(long)]
    pub no_misses: bool,
    /// With a controller: write its report here (verdict, metrics, where it departs from the run).
    #[arg(long, value_name = "FILE.json")]
    pub report: Option<PathBuf>,
}

/// What `replay` checks before it integrates anything: the report, its loop, its records, the
/// output.
pub fn prepare(args: &ReplayArgs) -> Result<Prepared, UsageError> {
    let refuse = |why: String| UsageError::Message(format!("{}: {why}", args.run_report.display()));
    let text = hil_core::config::read_limited(&args.run_report, 1 << 30)
        .map_err(|e| refuse(format!("cannot be read: {e}")))?;
    let report: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| refuse(format!("not a report (JSON: {e})")))?;
    let mode = report["mode"].as_str().unwrap_or_default();
    let pacing = match mode {
        "real-time" => Pacing::RealTime,
        "lockstep" => Pacing::Lockstep,
        "sim" => return Err(refuse("a sim's report: sim is deterministic already, run it again".into())),
        m if m.contains("external drive") => {
            return Err(refuse(format!(
                "a run on a real drive ({m}): the plant was a rig, there is no model to re-integrate"
            )));
        }
        m if m.contains("CAN") => {
            return Err(refuse(format!(
                "a run of the CAN loop ({m}): its drive emulator's records do not yet hold the torque changes \
                 within a sample; replay takes the shared-memory loop (local or remote, real-time or lockstep)"
            )));
        }
        m => return Err(refuse(format!("mode {m:?}: not a run's report (real-time or lockstep)"))),
    };
    let recorded: Config = serde_json::from_value(report["config"].clone())
        .map_err(|e| refuse(format!("its configuration does not read: {e}")))?;
    recorded.validate()?;
    let mut sets = args.sets.clone();
    if let Some(kind) = args.controller {
        use super::shared::ControllerArg;
        let name = match kind {
            ControllerArg::Mpc => "mpc",
            ControllerArg::Lqr => "lqr",
            ControllerArg::None => "none",
            other => {
                return Err(UsageError::Message(format!(
                    "--controller {}: a replay runs a built-in controller (mpc, lqr or none)",
                    format!("{other:?}").to_lowercase()
                )));
            }
        };
        if let Some(set) = args.sets.iter().find(|s| s.trim_start().starts_with("controller.kind")) {
            return Err(UsageError::Message(format!(
                "--controller {name} and --set {set} both choose the controller: give one"
            )));
        }
        sets.insert(0, format!("controller.kind={name:?}"));
    }
    let config = recorded.with_sets(&sets)?;
    let recorded_config = recorded.clone();
    if config.mpc.dt_s != recorded.mpc.dt_s {
        return Err(UsageError::Message(format!(
            "mpc.dt_s = {}: the records are of samples every {} s; a replay keeps the run's period",
            config.mpc.dt_s, recorded.mpc.dt_s
        )));
    }
    if config.plant != recorded.plant && !args.allow_plant_change {
        return Err(UsageError::Message(
            "--set changes the plant's keys ([plant]): the replay would integrate another plant than the run's; \
             --allow-plant-change makes it a counterfactual on purpose"
                .into(),
        ));
    }
    let what_if_timing = crate::replay::WhatIf {
        delay_scale: match args.delay_scale {
            Some(x) if !(x.is_finite() && (0.0..=1000.0).contains(&x)) => {
                return Err(UsageError::Message(format!("--delay-scale {x}: a factor from 0 to 1000")));
            }
            x => x.unwrap_or(1.0),
        },
        extra_delay_ns: match &args.extra_delay {
            Some(text) => match super::shared::duration_flag("--extra-delay", text, "5ms, 0.002")? {
                s if s > 60.0 => {
                    return Err(UsageError::Message(format!("--extra-delay {text}: a time from 0 to 60 s")));
                }
                s => (s * 1e9).round() as i64,
            },
            None => 0,
        },
        no_misses: args.no_misses,
    };
    // Any of the three flags asks for a what-if, even one that changes nothing (--delay-scale 1).
    let what_if = args.delay_scale.is_some() || args.extra_delay.is_some() || args.no_misses;
    if what_if && pacing == Pacing::Lockstep {
        return Err(refuse(
            "a lockstep run: its plant waited for every answer, there is no timing to change (--delay-scale, \
             --extra-delay, --no-misses take a real-time run)"
                .into(),
        ));
    }
    let with_controller = !sets.is_empty() || what_if;
    // The run's controller re-run needs to be one of ours.
    let builtin = report["controller"]["command"].is_null()
        && matches!(report["controller"]["kind"].as_str(), Some("mpc" | "lqr" | "none"));
    if with_controller && args.controller.is_none() && !builtin {
        return Err(refuse(format!(
            "its controller was {} (not a built-in one): give the controller to replay with, --controller mpc|lqr|none",
            report["controller"]["command"].as_str().map_or_else(
                || format!("{:?}", report["controller"]["kind"].as_str().unwrap_or("unknown")),
                |c| format!("the program `{c}`")
            )
        )));
    }
    if with_controller {
        super::shared::check_controller(&config)?;
    } else if args.report.is_some() {
        return Err(UsageError::Message(
            "--report: a replay of the recorded forces has no report of its own (its verdict is the run's); \
             --report goes with --controller, --set, --delay-scale, --extra-delay or --no-misses"
                .into(),
        ));
    }
    let mut faults = Vec::new();
    for spec in report["faults"].as_array().into_iter().flatten().filter_map(|f| f["spec"].as_str()) {
        faults.push(spec.parse::<hil_core::fault::Fault>().map_err(|e| refuse(format!("its fault {spec:?}: {e}")))?);
    }
    // Beside the report by the name it gives (a folder copied or moved whole: the files that came
    // with the report, not those at the old place), else where the report says; for the timing
    // records without a name, the name a run gives them beside its report (run.json -> run.timing.csv).
    let named = |key: &str| -> Option<PathBuf> {
        let Some(recorded) = report["records"][key].as_str().map(PathBuf::from) else {
            let beside = crate::timing::path_for(None, Some(&args.run_report)).filter(|_| key == "timing")?;
            return beside.is_file().then_some(beside);
        };
        let beside = args.run_report.with_file_name(recorded.file_name()?);
        if beside.is_file() {
            return Some(beside);
        }
        recorded.is_file().then_some(recorded)
    };
    let timing = match &args.timing {
        Some(path) if path.is_file() => path.clone(),
        Some(path) => {
            return Err(UsageError::Message(format!("--timing {}: not a file (the timing records)", path.display())));
        }
        None => named("timing").ok_or_else(|| {
            refuse(format!(
                "no timing records: the report names {} and none is beside it (a run writes them beside its --csv, \
                 or beside its --report; give them with --timing FILE)",
                report["records"]["timing"].as_str().map_or("none".to_string(), |p| format!("{p:?}"))
            ))
        })?,
    };
    let recorded = named("csv");
    if let (None, Some(named)) = (&recorded, report["records"]["csv"].as_str()) {
        return Err(refuse(format!(
            "the run's trajectory {named:?} (named by the report) is not there, nor beside the report: nothing to \
             compare the replay with"
        )));
    }
    super::shared::check_outputs(&[("--csv", args.csv.as_deref()), ("--report", args.report.as_deref())])?;
    for (flag, out) in [("--csv", &args.csv), ("--report", &args.report)] {
        let Some(out) = out else { continue };
        let key = super::shared::same_file_key(out);
        let inputs =
            [("the run's report", Some(args.run_report.as_path())), ("the timing records", Some(timing.as_path()))];
        for (what, input) in inputs.into_iter().chain([("the recorded trajectory", recorded.as_deref())]) {
            if let Some(input) = input
                && key.is_some()
                && super::shared::same_file_key(input) == key
            {
                return Err(UsageError::Message(format!(
                    "{flag} {} is {what} ({}): the replay would overwrite what it replays",
                    out.display(),
                    input.display()
                )));
            }
        }
    }
    let samples_recorded = report["samples_recorded"].as_u64().unwrap_or(0);
    let own_controller = with_controller && !what_if && builtin && config == recorded_config;
    Ok(Prepared {
        own_controller,
        report_misses: report["deadline"]["misses"].as_u64(),
        report_max_theta_rad: report["control"]["max_abs_theta_rad"].as_f64(),
        config,
        with_controller,
        faults,
        what_if: what_if_timing,
        pacing,
        timing_file: timing,
        recorded,
        samples_recorded,
    })
}

pub fn run(args: &ReplayArgs) -> anyhow::Result<()> {
    let prepared = prepare(args)?;
    // With an output on stdout the text goes to stderr (as for every command).
    if [&args.csv, &args.report].into_iter().flatten().any(|p| p == Path::new("-")) {
        crate::output::take_stdout();
    }
    let started = std::time::Instant::now();
    let mut stats = crate::trajectory::TrajectoryStats::new(&prepared.config);
    let replayed = match &args.csv {
        Some(path) => {
            let mut found = None;
            crate::output::write(path, |out| {
                found = Some(replay(&prepared, Some(out), &mut stats));
                Ok(())
            })?;
            found.context("the replay did not run")??
        }
        None => replay(&prepared, None, &mut stats)?,
    };
    let took_s = started.elapsed().as_secs_f64();
    let controller = prepared.with_controller.then(|| format!("{:?}", prepared.config.controller.kind).to_lowercase());
    let what = format!(
        "replay{}: {} samples re-integrated from {} ({}, {:.3} s)",
        controller.as_ref().map_or(String::new(), |c| format!(" with {c} under the run's timing")),
        replayed.samples,
        prepared.timing_file.display(),
        if prepared.pacing == Pacing::Lockstep { "lockstep" } else { "real time" },
        took_s
    );
    if replayed.samples != prepared.samples_recorded {
        crate::output::print(&format!("{what}\n"));
        anyhow::bail!(
            "the records hold {} samples, the report counts {}: records of another run, or cut short",
            replayed.samples,
            prepared.samples_recorded
        );
    }
    if let Some(recorded) = &prepared.recorded
        && replayed.recorded_rows != replayed.samples
    {
        crate::output::print(&format!("{what}\n"));
        anyhow::bail!(
            "{} holds {} rows, the records {} samples",
            recorded.display(),
            replayed.recorded_rows,
            replayed.samples
        );
    }
    // The report and its records must be of one run: its misses and its largest |theta| are
    // the records' (a report copied beside another run's files, or edited, is found here).
    let their_max_theta = match (&prepared.recorded, prepared.with_controller) {
        (Some(_), _) => Some(replayed.recorded_max_theta_rad),
        (None, false) => stats.verdict().max_abs_theta_rad,
        (None, true) => None,
    };
    let disagree = |what: &str, report: String, records: String| {
        crate::output::print(&format!("{what}\n"));
        anyhow::anyhow!(
            "the report says {report}, its records {records}: the report of another run, or one edited ({} against {})",
            args.run_report.display(),
            prepared.timing_file.display()
        )
    };
    if let Some(misses) = prepared.report_misses
        && misses != replayed.recorded_misses
    {
        return Err(disagree(&what, format!("{misses} misses"), format!("{} misses", replayed.recorded_misses)));
    }
    if let (Some(report), Some(records)) = (prepared.report_max_theta_rad, their_max_theta)
        && report.to_bits() != records.to_bits()
        && replayed.samples > 0
    {
        return Err(disagree(&what, format!("max |theta| {report} rad"), format!("{records} rad")));
    }
    if prepared.with_controller {
        with_controller(args, &prepared, &replayed, &stats, &what)?;
        // The run's own controller and configuration give the run again, or the records (or the
        // plant's determinism) are at fault.
        if prepared.own_controller
            && let Some(d) = &replayed.first
        {
            anyhow::bail!(
                "the run's own controller and configuration did not give the run again: it differs at sample {} \
                 ({} recorded {}, replayed {}); the records or the plant's determinism are at fault",
                d.seq,
                d.column,
                d.recorded,
                d.replayed
            );
        }
        return Ok(());
    }
    let Some(recorded) = &prepared.recorded else {
        crate::output::print(&format!("{what}; the run wrote no trajectory (no --csv) to compare with\n"));
        return Ok(());
    };
    match &replayed.first {
        None => {
            crate::output::print(&format!("{what}: equal to {} bit for bit\n", recorded.display()));
            Ok(())
        }
        Some(d) if d.recorded.is_nan() && d.replayed.is_nan() => {
            crate::output::print(&format!("{what}\n"));
            anyhow::bail!(
                "the replay differs from {} at sample {} in its line's text only (the same numbers written otherwise, \
                 or a carriage return): not the bytes a run writes; {} of {} rows differ",
                recorded.display(),
                d.seq,
                replayed.differing,
                replayed.samples
            )
        }
        Some(d) => {
            crate::output::print(&format!("{what}\n"));
            anyhow::bail!(
                "the replay differs from {} at sample {} (t {} s): {} recorded {}, replayed {} (|difference| {:.3e}); \
                 {} of {} rows differ",
                recorded.display(),
                d.seq,
                d.t_s,
                d.column,
                d.recorded,
                d.replayed,
                (d.recorded - d.replayed).abs(),
                replayed.differing,
                replayed.samples
            )
        }
    }
}

/// A replay with a controller: its verdict, where it left the run, its report.
fn with_controller(
    args: &ReplayArgs,
    prepared: &Prepared,
    replayed: &Replayed,
    stats: &crate::trajectory::TrajectoryStats,
    what: &str,
) -> anyhow::Result<()> {
    let control = stats.verdict();
    let equal_to_run = prepared.recorded.as_ref().map(|_| replayed.first.is_none());
    let against = match (equal_to_run, replayed.departs) {
        (None, _) => "the run wrote no trajectory (no --csv) to compare with".to_string(),
        (Some(true), _) => "equal to the run bit for bit".to_string(),
        (Some(false), None) => format!("within {} mrad of the run's theta throughout", DEPARTS_RAD * 1e3),
        (Some(false), Some(d)) => format!(
            "departs from the run at sample {} (t {:.3} s, |delta theta| {:.2} mrad)",
            d.seq,
            d.t_s,
            d.dtheta_rad * 1e3
        ),
    };
    crate::output::print(&format!(
        "{what}\n  {}\n  {against}; {} misses{}{}\n",
        control.line(),
        if prepared.what_if == crate::replay::WhatIf::RECORDED {
            format!("the run's {} misses kept as", replayed.misses)
        } else {
            format!(
                "under delays x{} + {} ms{}: {}",
                prepared.what_if.delay_scale,
                prepared.what_if.extra_delay_ns as f64 * 1e-6,
                if prepared.what_if.no_misses { ", the recorded misses dropped" } else { "" },
                replayed.misses
            )
        },
        if replayed.missed_seqs.is_empty() {
            String::new()
        } else {
            format!(" (first {:?})", &replayed.missed_seqs[..replayed.missed_seqs.len().min(10)])
        },
        replayed
            .timed_out_at_s
            .map_or(String::new(), |t| format!("; the force timeout latched zero force at {t:.3} s"))
    ));
    if let Some(path) = &args.report {
        let report = ReplayReport {
            mode: "replay",
            of: std::path::absolute(&args.run_report).unwrap_or_default().display().to_string(),
            samples: replayed.samples,
            delay_scale: prepared.what_if.delay_scale,
            extra_delay_s: prepared.what_if.extra_delay_ns as f64 * 1e-9,
            no_misses: prepared.what_if.no_misses,
            misses: replayed.misses,
            missed_seqs: replayed.missed_seqs.clone(),
            force_timeout_at_s: replayed.timed_out_at_s,
            equal_to_run,
            departs: replayed.departs,
            control,
            metrics: stats.metrics(),
            config: prepared.config.clone(),
        };
        let text = serde_json::to_string_pretty(&report)? + "\n";
        crate::output::write(path, |out| out.write_all(text.as_bytes()))?;
    }
    Ok(())
}
