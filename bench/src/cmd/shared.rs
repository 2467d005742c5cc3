//! What the commands share: the flag groups (where the configuration comes from, where the loop
//! starts, where the traces go), the checks every loop command makes before it runs, and how a
//! run's outputs are written.

use crate::csv;
use crate::exit::UsageError;
use anyhow::Context;
use clap::{Args, ValueEnum};
use hil_core::Config;
use std::path::PathBuf;

/// Where the configuration comes from.
#[derive(Args, Debug, Clone, Default)]
pub struct ConfigArgs {
    /// TOML file overriding the embedded default key by key (a partial file is fine).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Override one key after the file, e.g. --set mpc.np=20 --set plant.model=paper (repeatable).
    #[arg(long = "set", value_name = "TABLE.KEY=VALUE")]
    pub sets: Vec<String>,
}

/// Where the traces go (`sim`, `run`, `reproduce`). Without the flag no Rerun work is done.
#[derive(Args, Debug, Clone, Default)]
pub struct RerunArgs {
    /// Log the traces to Rerun: `spawn` (start the viewer), `connect` or `connect=URL` (a
    /// running viewer; default rerun+http://127.0.0.1:9876/proxy), `save=FILE.rrd`. Repeatable:
    /// `--rerun save=run.rrd --rerun connect`.
    #[arg(long = "rerun", value_name = "SINK")]
    pub sinks: Vec<recorder::Sink>,
}

impl RerunArgs {
    /// The files the `save=` sinks write.
    pub fn save_paths(&self) -> impl Iterator<Item = &std::path::Path> {
        self.sinks.iter().filter_map(|s| match s {
            recorder::Sink::Save(path) => Some(path.as_path()),
            _ => None,
        })
    }
}

/// Where the loop starts and how long it runs (`sim` and `run`).
#[derive(Args, Debug, Clone, Default)]
pub struct LoopArgs {
    /// Initial state: cart position m, cart velocity m/s, angle rad (0 upright, positive
    /// anticlockwise), angular velocity rad/s [default: plant.x0, 0,0,0.8,0].
    #[arg(long, value_name = "Y,Y_DOT,THETA,THETA_DOT", allow_hyphen_values = true)]
    pub x0: Option<String>,
    /// Duration: simulated time for `sim`, wall-clock time for `run`; seconds, or with a unit
    /// (10, 10s, 1.5m, 500ms) [default: run.duration_s, 10].
    #[arg(long, value_name = "TIME", allow_hyphen_values = true)]
    pub duration: Option<String>,
    /// The controller (sets controller.kind): the paper's MPC, the LQR of [controller], none
    /// (u = 0 N, for open-loop checks), `bus`: a board on the CAN bus (`run --mode can`,
    /// optionally started with --controller-cmd), or `remote`: on another computer (`run
    /// --listen`, `hil-bench join` there) [default: controller.kind, mpc].
    #[arg(long, value_enum)]
    pub controller: Option<ControllerArg>,
}

impl LoopArgs {
    /// The flags as `--set` overrides.
    pub fn sets(&self) -> Result<Vec<String>, UsageError> {
        let mut sets = Vec::new();
        if let Some(x0) = &self.x0 {
            sets.push(format!("plant.x0=[{}]", x0_flag(x0)?));
        }
        if let Some(text) = &self.duration {
            sets.push(format!("run.duration_s={:?}", duration_flag("--duration", text, "10, 10s, 1.5m")?));
        }
        if let Some(controller) = self.controller {
            let kind = match controller {
                ControllerArg::Mpc => "mpc",
                ControllerArg::Lqr => "lqr",
                ControllerArg::None => "none",
                ControllerArg::Bus => "bus",
                ControllerArg::Remote => "remote",
            };
            sets.push(format!("controller.kind={kind}"));
        }
        Ok(sets)
    }
}

/// `--x0`'s four numbers, checked as typed (the error quotes the flag, not the key it sets).
fn x0_flag(text: &str) -> Result<String, UsageError> {
    let refuse = |why: String| {
        UsageError::Message(format!(
            "--x0 {text}: {why} (four finite numbers, comma-separated: y m, y_dot m/s, theta rad, theta_dot rad/s)"
        ))
    };
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != 4 {
        return Err(refuse(format!("{} numbers", parts.len())));
    }
    let mut numbers = Vec::with_capacity(4);
    for part in parts {
        match part.parse::<f64>() {
            Ok(v) if v.is_finite() => numbers.push(format!("{v:?}")),
            _ => return Err(refuse(format!("{part:?} is not a finite number"))),
        }
    }
    Ok(numbers.join(","))
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ControllerArg {
    Mpc,
    Lqr,
    None,
    /// A board (or a program standing in for one) on the CAN bus: `run --mode can` only.
    Bus,
    /// A controller on another computer, which joins with `hil-bench join` (`run --listen`).
    Remote,
}

/// Refuses a loop of no sample (a duration shorter than one control period) and a duration
/// that is not a whole number of periods (it used to be rounded in silence: 0.025, 0.049 and
/// 0.075 s all ran one 0.05 s sample), naming `--duration` when the user gave it, else the key,
/// and the nearest valid durations.
pub fn check_some_samples(config: &Config, duration_flag_given: Option<&str>) -> Result<(), UsageError> {
    let dt_s = config.mpc.dt_s;
    let periods = config.run.duration_s / dt_s;
    let whole = periods.round();
    // A tolerance for the division's rounding only (0.3 / 0.05 = 5.999999999999999).
    if whole >= 1.0 && (periods - whole).abs() <= 1e-9 * whole {
        return Ok(());
    }
    let what = match duration_flag_given {
        Some(text) => format!("--duration {text}"),
        None => format!("run.duration_s = {}", config.run.duration_s),
    };
    let seconds = |n: f64| {
        let text = format!("{:.9}", n * dt_s);
        let text = text.trim_end_matches('0').trim_end_matches('.').to_string();
        format!("{text} s ({n} sample{})", if n == 1.0 { "" } else { "s" })
    };
    if periods < 1.0 {
        return Err(UsageError::Message(format!(
            "{what}: shorter than one control period (mpc.dt_s = {dt_s} s): the loop would run no sample; the \
             shortest run is {}",
            seconds(1.0)
        )));
    }
    Err(UsageError::Message(format!(
        "{what}: not a whole number of control periods (mpc.dt_s = {dt_s} s, {periods:.3} periods): give {} or {}",
        seconds(periods.floor()),
        seconds(periods.ceil())
    )))
}

/// Refuses a measurement of the host's floor shorter than a second or than 20 periods: a few
/// wake-ups say nothing of the host.
pub fn check_floor_duration(flag: &str, text: &str, duration_s: f64, dt_s: f64) -> Result<(), UsageError> {
    let least_s = (20.0 * dt_s).max(1.0);
    if duration_s.is_nan() || duration_s > 86_400.0 {
        return Err(UsageError::Message(format!("{flag} {text}: the host's floor is measured for at most a day")));
    }
    if duration_s < least_s {
        return Err(UsageError::Message(format!(
            "{flag} {text}: the host's floor needs at least {least_s} s (1 s, and 20 periods of mpc.dt_s = {dt_s} s)"
        )));
    }
    Ok(())
}

/// Refuses, before anything runs, an output flag whose path cannot be written (its folder missing
/// or read-only, the path a folder): the measurement must not be lost after the run.
/// At most one of them may be `-` (stdout); the summary then goes to stderr ([`crate::output::print`]).
pub fn check_outputs(outputs: &[(&str, Option<&std::path::Path>)]) -> Result<(), UsageError> {
    for (flag, path) in outputs {
        if let Some(path) = path {
            crate::output::check(flag, path)?;
        }
    }
    // Two outputs on one file (by name, through a symlink, or a hard link): the second would
    // overwrite the first.
    let files: Vec<(&str, &std::path::Path, std::path::PathBuf)> =
        outputs.iter().filter_map(|(flag, path)| Some((*flag, (*path)?, same_file_key((*path)?)?))).collect();
    for (i, (flag_a, path_a, key_a)) in files.iter().enumerate() {
        if let Some((flag_b, path_b, _)) = files[i + 1..].iter().find(|(_, _, key_b)| key_b == key_a) {
            return Err(UsageError::Message(format!(
                "{} and {} name the same file: the second would overwrite the first; give each its own path",
                crate::output::given(flag_a, path_a),
                crate::output::given(flag_b, path_b)
            )));
        }
    }
    let on_stdout = |p: &std::path::Path| matches!(crate::output::target(p), Ok(crate::output::Target::Stdout));
    let to_stdout: Vec<&str> =
        outputs.iter().filter(|(_, p)| p.is_some_and(on_stdout)).map(|(flag, _)| *flag).collect();
    match to_stdout.as_slice() {
        [] | [_] => Ok(()),
        flags => Err(UsageError::Message(format!(
            "{} would all write to stdout (-): one output at most can, give the others a path",
            flags.join(" and ")
        ))),
    }
}

/// What makes two output paths one file: an existing file's device and inode (a hard link, a
/// symlink), else its folder's canonical path and its name; None for stdout and streams.
pub fn same_file_key(path: &std::path::Path) -> Option<std::path::PathBuf> {
    use std::os::unix::fs::MetadataExt;
    let crate::output::Target::File(file) = crate::output::target(path).ok()? else {
        return None;
    };
    if let Ok(m) = std::fs::metadata(&file) {
        return Some(std::path::PathBuf::from(format!("inode {}:{}", m.dev(), m.ino())));
    }
    let folder = match file.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => dir.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    Some(folder.canonicalize().ok()?.join(file.file_name()?))
}

/// Refuses, before anything runs, a controller that cannot be built (exit 2, as a bad key):
/// controller-proc's own explanation ([`controller_proc::explain`]), the one `BuiltIn::new` gives.
pub fn check_controller(config: &Config) -> Result<(), UsageError> {
    controller_proc::explain(config, config.controller.kind).map_err(|e| UsageError::Message(e.to_string()))
}

impl ConfigArgs {
    /// Says once, on stderr, of each `--set` whose key the command does not read (`reads` says
    /// which it reads; `what` names the command and what it reads instead) that it has no effect.
    pub fn warn_unread(&self, reads: impl Fn(&str, &str) -> bool, what: &str) {
        for set in &self.sets {
            let key = set.split_once('=').map_or(set.as_str(), |(key, _)| key).trim();
            if let Some((table, name)) = key.split_once('.')
                && !reads(table, name)
            {
                eprintln!("hil-bench: --set {set} has no effect: {what}");
            }
        }
    }

    /// Loads the configuration, with extra `--set`-style overrides from other flags last.
    pub fn load(&self, extra_sets: &[String]) -> Result<Config, UsageError> {
        let mut sets = self.sets.clone();
        sets.extend_from_slice(extra_sets);
        Ok(Config::load(self.config.as_deref(), &sets)?)
    }
}

/// Refuses expectations whose paths are not in `skeleton`, a report of the kind the command
/// will write with nothing measured; with `list_paths`, prints every path it has instead.
pub fn check_expectations(
    expect: &[crate::expect::Expectation],
    skeleton: &impl serde::Serialize,
    what: &str,
    list_paths: bool,
) -> Result<(), UsageError> {
    let skeleton = serde_json::to_value(skeleton).map_err(|e| UsageError::Message(e.to_string()))?;
    if list_paths {
        for path in crate::expect::leaf_paths(&skeleton) {
            crate::output::print(&format!("{path}\n"));
        }
    }
    expect.iter().try_for_each(|e| e.validate(&skeleton, what)).map_err(UsageError::Message)
}

/// Some expectations did not hold (the report is written): exit status 1.
#[derive(Debug, thiserror::Error)]
#[error("{violated} of {total} expectations violated")]
pub struct ExpectationsFailed {
    pub violated: usize,
    pub total: usize,
}

/// Checks the expectations against the written report, one line each on stdout.
pub fn judge_expectations(expect: &[crate::expect::Expectation], report: &impl serde::Serialize) -> anyhow::Result<()> {
    if expect.is_empty() {
        return Ok(());
    }
    let report = serde_json::to_value(report)?;
    let checked: Vec<_> = expect.iter().map(|e| e.check(&report)).collect();
    for c in &checked {
        crate::output::print(&format!("expect {c}\n"));
    }
    let violated = checked.iter().filter(|c| !c.holds).count();
    if violated > 0 {
        return Err(ExpectationsFailed { violated, total: checked.len() }.into());
    }
    Ok(())
}

/// The run did not complete, or a process ended badly after it: its outputs are written, the
/// exit status is non-zero.
#[derive(Debug, thiserror::Error)]
#[error("the run failed: {0}")]
pub struct RunFailed(pub String);

/// The .hlog files' stem beside `--report`'s file (none without one, or for a stream).
pub fn hlog_stem(report: Option<&std::path::Path>) -> anyhow::Result<Option<std::path::PathBuf>> {
    Ok(report.map(crate::report::hlog_stem).transpose()?.flatten())
}

/// The .hlog files a run's report at `report` gets beside it, one per hop of `skeleton` (none
/// for a report to a stream or to stdout).
pub fn hlog_paths(report: Option<&std::path::Path>, skeleton: &crate::report::RunReport) -> Vec<std::path::PathBuf> {
    let stem = report.and_then(|r| crate::output::target(r).ok()?.file().map(|f| f.with_extension("")));
    let Some(stem) = stem else { return Vec::new() };
    skeleton.hops.iter().map(|h| std::path::PathBuf::from(format!("{}.{}.hlog", stem.display(), h.name))).collect()
}

/// Writes a run's report where asked (its CSV and .hlog files were written as it went; a run
/// that never started gets a CSV of no row), and prints the report.
pub fn write_outputs(
    outcome: &mut crate::run::RunOutcome,
    csv: Option<&std::path::Path>,
    report: Option<&std::path::Path>,
) -> anyhow::Result<()> {
    let timing = crate::timing::path_for(csv, report);
    if !outcome.streamed {
        if let Some(path) = csv {
            csv::write_file(path, &[]).with_context(|| format!("writing {}", path.display()))?;
        }
        if let Some(path) = &timing {
            csv::write_lines::<crate::timing::TimingRow>(path, &[])
                .with_context(|| format!("writing {}", path.display()))?;
        }
    }
    // The report names its records (absolute: `replay` may run from elsewhere).
    let absolute =
        |p: &std::path::Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf()).display().to_string();
    let file = |p: &std::path::Path| p != std::path::Path::new("-") && std::fs::metadata(p).is_ok_and(|m| m.is_file());
    outcome.report.records = crate::report::Records {
        csv: csv.filter(|p| file(p)).map(absolute),
        timing: timing.as_deref().filter(|p| file(p)).map(absolute),
    };
    // The report and the summary whatever failed before them (a full disk under the CSV); then
    // the first failure is the command's.
    let written = report.map_or(Ok(()), |path| crate::report::write_json(path, &outcome.report));
    crate::output::print(&crate::report::render(&outcome.report));
    outcome.write_error.take().map_or(Ok(()), Err).and(written)
}

/// The loop of `soak` and `host-check`: the 1 kHz preset, or `--config`'s file over the embedded
/// default; `sets` after either.
pub fn preset_or_file(args: &ConfigArgs, sets: &[String]) -> Result<Config, hil_core::ConfigError> {
    Ok(preset_or_file_noting_keys(args, sets)?.0)
}

/// As [`preset_or_file`], with the keys the file (or the preset) and the sets gave. The preset's
/// keys are given keys as a file's are: its `deadline_us = 500.0` stays 500 µs under another
/// `mpc.dt_s`, as with `--config configs/1khz.toml`.
pub fn preset_or_file_noting_keys(
    args: &ConfigArgs,
    sets: &[String],
) -> Result<(Config, hil_core::config::SetKeys), hil_core::ConfigError> {
    match &args.config {
        Some(file) => Config::load_noting_keys(Some(file), sets),
        None => Config::from_text_noting_keys(Some((crate::soak::PRESET, "the 1 kHz preset")), sets),
    }
}

/// A time flag's value in seconds; the error names the flag, the value and examples.
/// A bare number is seconds (its range is the key's it sets); a number with a unit (s, ms, us, m,
/// h) is read as a fault's times are, up to 1e6 s.
pub fn duration_flag(flag: &str, text: &str, examples: &str) -> Result<f64, UsageError> {
    if let Ok(seconds) = text.trim().parse::<f64>() {
        if !seconds.is_finite() || seconds < 0.0 {
            return Err(UsageError::Message(format!("{flag} {text}: a time >= 0 (e.g. {examples})")));
        }
        return Ok(seconds);
    }
    hil_core::fault::duration_s(text)
        .map_err(|why| UsageError::Message(format!("{flag} {text}: {why} (e.g. {examples})")))
}

pub use crate::progress::bar as progress_bar;
