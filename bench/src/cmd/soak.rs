//! `hil-bench soak`: a long real-time run of the 1 kHz loop under a CPU load of its own, beside
//! the host's floor measured just before it.

use super::shared::{
    ConfigArgs, RunFailed, check_controller, check_expectations, duration_flag, judge_expectations, preset_or_file,
    write_outputs,
};
use crate::exit::UsageError;
use anyhow::Context;
use clap::Args;
use hil_core::Config;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct SoakArgs {
    /// The loop: the 1 kHz preset, or this TOML file instead (over the embedded default); and
    /// --set overrides after it.
    #[command(flatten)]
    pub config: ConfigArgs,
    /// How long: 10m, 60s, 1.5m.
    #[arg(long, value_name = "TIME", default_value = "10m")]
    pub duration: String,
    /// Busy threads to run beside the loop (default: one per CPU; 0: no load).
    #[arg(long, value_name = "THREADS")]
    pub load: Option<usize>,
    /// Write the JSON report here (as `run --report`, with the load), and the .hlog files.
    #[arg(long, value_name = "FILE.json")]
    pub report: Option<PathBuf>,
    /// The length of each interval of the .hlog files, e.g. 1s (the default, run.hlog_interval_s),
    /// 100ms: HdrHistogram's log readers then show each hop's latency over time.
    #[arg(long, value_name = "TIME")]
    pub hlog_interval: Option<String>,
    /// Write the trajectory here (as `run --csv`).
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Soak your controller instead of controller-proc (as `run --controller-cmd`).
    #[arg(long, value_name = "CMD")]
    pub controller_cmd: Option<String>,
    /// Check the report after it is written (repeatable): PATH OP VALUE, e.g. 'deadline.rate <=
    /// 1e-4', 'metrics.settling_s <= 5', 'safety.holds == true' (docs/report.md lists the
    /// paths). A violated one prints its value and bound and the exit status is 1.
    #[arg(long = "expect", value_name = "EXPR")]
    pub expect: Vec<crate::expect::Expectation>,
    /// Print every path this command's report has (for --expect), given the other flags, and exit.
    #[arg(long)]
    pub list_paths: bool,
}

/// A soak's configuration (the 1 kHz preset unless --config) and duration, checked.
pub fn prepare(args: &SoakArgs) -> Result<(Config, f64), UsageError> {
    let timing = crate::timing::path_for(args.csv.as_deref(), args.report.as_deref());
    super::shared::check_outputs(&[
        ("--csv", args.csv.as_deref()),
        ("--report", args.report.as_deref()),
        ("the timing file", timing.as_deref()),
    ])?;
    let duration_s = duration_flag("--duration", &args.duration, "10m, 60s")?;
    let mut sets = args.config.sets.clone();
    sets.push(format!("run.duration_s={duration_s:?}"));
    if let Some(text) = &args.hlog_interval {
        sets.push(format!("run.hlog_interval_s={:?}", duration_flag("--hlog-interval", text, "1s, 100ms")?));
    }
    let config = preset_or_file(&args.config, &sets)?;
    // The floor is measured for as long as the soak, up to 5 s.
    super::shared::check_floor_duration("--duration", &args.duration, floor_s(duration_s), config.mpc.dt_s)?;
    if args.controller_cmd.is_none() {
        check_controller(&config)?;
    }
    let (mode, kind) = (crate::loops::Mode::RealTime, crate::loops::LoopKind::Sil);
    let mut skeleton = crate::run::skeleton(&config, mode, kind, &[], args.controller_cmd.as_deref());
    skeleton.soak = Some(crate::soak::SoakSummary { load_threads: 0, load_mips_per_thread: 0.0, duration_s });
    skeleton.host_floor = Some(crate::floor::HostFloor::empty(&config, false, floor_s(duration_s)));
    check_expectations(&args.expect, &skeleton, "a soak's report", args.list_paths)?;
    Ok((config, duration_s))
}

/// How long a soak measures the host's floor first: 5 s, or the soak's duration if shorter.
fn floor_s(duration_s: f64) -> f64 {
    duration_s.min(5.0)
}

pub fn run(args: &SoakArgs) -> anyhow::Result<()> {
    let (config, duration_s) = prepare(args)?;
    if args.list_paths {
        return Ok(());
    }
    args.config.warn_unread(|table, _| table != "can", "a soak runs the shared-memory loop, which reads no [can] key");
    args.config.warn_unread(|table, key| (table, key) != ("run", "duration_s"), "a soak lasts --duration");
    let load_threads = args.load.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    eprintln!(
        "hil-bench soak: {duration_s} s at {:.0} Hz, {load_threads} busy threads beside the loop",
        1.0 / config.mpc.dt_s
    );
    let load = crate::soak::Load::start(load_threads).context("starting the load threads")?;
    // The floor under the same load, on the loop's CPUs with its knobs, just before it.
    let mut floor = crate::floor::measure(&config, false, floor_s(duration_s));
    let (mode, kind) = (crate::loops::Mode::RealTime, crate::loops::LoopKind::Sil);
    let outcome = if crate::interrupt::requested() {
        let phase = "while measuring the host's floor";
        Ok(crate::run::not_started(&config, mode, kind, &[], args.controller_cmd.as_deref(), phase))
    } else {
        super::shared::hlog_stem(args.report.as_deref()).and_then(|stem| {
            let timing = crate::timing::path_for(args.csv.as_deref(), args.report.as_deref());
            let outputs =
                crate::run::Outputs { csv: args.csv.as_deref(), hlog_stem: stem.as_deref(), timing: timing.as_deref() };
            crate::run::run(&config, mode, kind, &[], &[], args.controller_cmd.as_deref(), outputs)
        })
    };
    let mips = load.stop();
    let mut outcome = outcome?;
    outcome.report.soak = Some(crate::soak::SoakSummary { load_threads, load_mips_per_thread: mips, duration_s });
    floor.compare(outcome.report.deadline.misses, outcome.report.head.samples_recorded);
    outcome.report.host_floor = Some(floor);
    write_outputs(&mut outcome, args.csv.as_deref(), args.report.as_deref())?;
    let r = &outcome.report;
    let hop = |name: &str| r.hops.iter().find(|h| h.name == name);
    // The loop's tail from every answer, late ones included (an applied answer is in time).
    let (lp, wake) = (hop("loop_sample_to_answer"), hop("plant_wakeup_lateness"));
    crate::output::print(&format!(
        "soak: {duration_s} s, {load_threads} load threads ({mips:.0} M iterations/s each): {} misses of {} (rate {:.2e}), \
         loop p99.9 {:.1} µs max {:.1} µs, wake-up lateness p99.9 {:.1} µs max {:.1} µs, safety {}\n",
        r.deadline.misses,
        r.head.samples_recorded,
        r.deadline.rate.unwrap_or(f64::NAN),
        lp.and_then(|h| h.p999_us).unwrap_or(f64::NAN),
        lp.and_then(|h| h.max_us).unwrap_or(f64::NAN),
        wake.and_then(|h| h.p999_us).unwrap_or(f64::NAN),
        wake.and_then(|h| h.max_us).unwrap_or(f64::NAN),
        if r.safety.holds { "held" } else { "VIOLATED" }
    ));
    let judged = judge_expectations(&args.expect, r);
    if outcome.failed || !r.safety.holds {
        return Err(RunFailed(r.head.outcome.clone()).into());
    }
    judged
}
