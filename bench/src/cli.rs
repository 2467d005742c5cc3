//! Command-line interface of `hil-bench`: flag definitions and the commands behind them.

use crate::csv;
use crate::metrics::{self, SettleBand};
use crate::sim::{self, SimOutcome};
use anyhow::Context;
use clap::{Args, Parser, Subcommand, ValueEnum};
use hil_core::Config;
use hil_core::messages::ForceMsg;
use std::path::PathBuf;

#[derive(Parser, Debug)]
#[command(
    name = "hil-bench",
    version,
    about = "Hardware-in-the-loop bench for an MPC-controlled inverted pendulum on a cart",
    long_about = "Hardware-in-the-loop bench for an MPC-controlled inverted pendulum on a cart.\n\n\
        The plant is the nonlinear cart-pole with Coulomb friction of the paper's two-step model; \
        the controller is their linear MPC, its QP solved by Clarabel. The embedded default \
        configuration is the paper's Tables 1 and 2 (see `hil-bench config`)."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Closed loop in one process, as fast as it runs, deterministic; prints a summary.
    Sim(SimArgs),
    /// Plant and controller as separate processes over iceoryx2 shared memory, paced by the wall
    /// clock (or in lockstep); reports per-hop latency histograms and deadline misses.
    Run(RunArgs),
    /// Every experiment of the paper's Section 4 (Figs. 5-13, Table 3) and the region of
    /// attraction: CSVs, PNGs and report.md with a verdict on each of the paper's conclusions.
    Reproduce(ReproduceArgs),
    /// A long real-time run of the 1 kHz loop (configs/1khz.toml) under a CPU load of its own:
    /// misses and latency tails, with and without load (`--load 0`).
    Soak(SoakArgs),
    /// Prints the effective configuration (embedded default, --config, --set) as TOML.
    Config(ConfigArgs),
    /// Runs a test plan (TOML: cases of sim, run or soak with their expectations): one folder per
    /// case, summary.md and summary.json, JUnit XML; exit 1 when a case failed, 2 for a bad plan.
    Test(TestArgs),
    /// Every combination of the real-time knobs (keep_cpu_awake, SCHED_FIFO where permitted,
    /// pinning, the wait strategy), each as a bare timer-thread pair and as the real loop: a table
    /// with the best marked, whether this host can keep the deadline, and a configuration.
    HostCheck(HostCheckArgs),
    /// Two reports (or two `test` folders, case by case) side by side: per hop p50/p99/p99.9/max,
    /// misses, CPU per process, metrics; exit 1 when a figure got worse beyond the threshold.
    Compare(CompareArgs),
}

#[derive(Args, Debug)]
pub struct TestArgs {
    /// The plan (TOML; see plans/acceptance.toml).
    #[arg(value_name = "PLAN.toml")]
    pub plan: PathBuf,
    /// Folder for the results (replaced as a whole when the plan ends).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Also write a JUnit XML file (one testcase per case).
    #[arg(long, value_name = "FILE.xml")]
    pub junit: Option<PathBuf>,
    /// Run only this case (its name or its folder's name; repeatable).
    #[arg(long, value_name = "NAME")]
    pub only: Vec<String>,
}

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
}

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// The reference: a report JSON or a `hil-bench test` folder.
    #[arg(value_name = "BASE")]
    pub base: PathBuf,
    /// The one to judge, of the same kind.
    #[arg(value_name = "NEW")]
    pub new: PathBuf,
    /// A figure is worse when it grew by more than this, % (times also by at least 1 µs).
    #[arg(long, value_name = "PCT", default_value_t = 10.0)]
    pub threshold: f64,
    /// Print the rows as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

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

#[derive(Args, Debug)]
pub struct ReproduceArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Folder for the results (replaced as a whole when the run succeeds).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Plant model(s) to run every experiment with.
    #[arg(long, value_enum, default_value_t = ModelArg::Both)]
    pub model: ModelArg,
    /// 3 instead of 20 repetitions for Table 3, 0.1 rad instead of 0.05 rad steps for the
    /// region of attraction.
    #[arg(long)]
    pub quick: bool,
    #[command(flatten)]
    pub rerun: RerunArgs,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModelArg {
    Lagrange,
    Paper,
    Both,
}

#[derive(Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    #[command(flatten)]
    pub run: LoopArgs,
    /// The plant waits for each answer instead of the clock: deterministic, and its CSV equals
    /// `sim --csv` byte for byte (latencies are then not real-time figures).
    #[arg(long)]
    pub lockstep: bool,
    /// The loop: `sil`, plant and controller over shared memory; `can`, the plant's drive
    /// emulator on a CAN bus, can-bridge between the bus and the controller.
    #[arg(long, value_enum, default_value_t = LoopArg::Sil)]
    pub mode: LoopArg,
    /// The CAN interface (sets can.interface), e.g. vcan0 or can0.
    #[arg(long, value_name = "IFACE")]
    pub can_if: Option<String>,
    /// With `--mode can`: who is on the bus. `emulator` starts plant-proc's drive emulator;
    /// `external` starts only can-bridge and controller-proc, for a real drive and encoder (the
    /// CSV then holds the states as the bridge measured them).
    #[arg(long, value_enum, default_value_t = DriveArg::Emulator)]
    pub drive: DriveArg,
    /// Write the trajectory here (as `sim --csv`): t s, y m, y_dot m/s, theta rad, theta_dot
    /// rad/s, u N (the force applied after sample k).
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    #[command(flatten)]
    pub rerun: RerunArgs,
    /// Write the JSON report here (hops, deadline, processes, config), and one HdrHistogram
    /// interval log per hop beside it (FILE stem + .<hop>.hlog, values in ns).
    #[arg(long, value_name = "FILE.json")]
    pub report: Option<PathBuf>,
    /// Inject a fault (repeatable): kill:controller@2s, kill:bridge@2s,
    /// stall:controller@2s+300ms, delay:controller=2ms@1s..3s, nan:controller@2s[..2.5s],
    /// force:controller=1e6@2s..2.1s, can-drop:5%, can-corrupt:1%. Times from sample 0.
    #[arg(long = "fault", value_name = "SPEC")]
    pub faults: Vec<hil_core::fault::Fault>,
    /// Your controller in the loop, in controller-proc's place: CMD runs through `/bin/sh -c` in
    /// this folder, finds the run in its environment (HIL_RUN_ID, HIL_CONFIG, HIL_IOX2_CONFIG,
    /// ...) and speaks docs/protocol.md, e.g. 'python3 python/examples/lqr.py'.
    #[arg(long, value_name = "CMD", conflicts_with = "controller")]
    pub controller_cmd: Option<String>,
    /// First measure the host's floor for this long (e.g. 5s): a bare timer thread per loop CPU
    /// with the loop's knobs; the report's host_floor compares the loop with it.
    #[arg(long, value_name = "TIME")]
    pub baseline: Option<String>,
    /// Check the report after it is written (repeatable): PATH OP VALUE, e.g. 'deadline.rate <=
    /// 1e-4', 'metrics.settling_s <= 5', 'safety.holds == true' (docs/report.md lists the
    /// paths). A violated one prints its value and bound and the exit status is 1.
    #[arg(long = "expect", value_name = "EXPR")]
    pub expect: Vec<crate::expect::Expectation>,
    /// Print every path this command's report has (for --expect), given the other flags, and exit.
    #[arg(long)]
    pub list_paths: bool,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum DriveArg {
    Emulator,
    External,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum LoopArg {
    Sil,
    Can,
}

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

#[derive(Args, Debug)]
pub struct SimArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    #[command(flatten)]
    pub run: LoopArgs,
    /// Write the trajectory here: t s, y m, y_dot m/s, theta rad, theta_dot rad/s, u N, one row
    /// per control sample.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    #[command(flatten)]
    pub rerun: RerunArgs,
    /// Write the JSON report here: metrics, solve times per path, controller, configuration
    /// (the run report's shape where they overlap).
    #[arg(long, value_name = "FILE.json")]
    pub report: Option<PathBuf>,
    /// Check the report after it is written (repeatable): PATH OP VALUE, e.g. 'deadline.rate <=
    /// 1e-4', 'metrics.settling_s <= 5', 'safety.holds == true' (docs/report.md lists the
    /// paths). A violated one prints its value and bound and the exit status is 1.
    #[arg(long = "expect", value_name = "EXPR")]
    pub expect: Vec<crate::expect::Expectation>,
    /// Print every path this command's report has (for --expect), given the other flags, and exit.
    #[arg(long)]
    pub list_paths: bool,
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

/// Where the loop starts and how long it runs (`sim` and `run`).
#[derive(Args, Debug, Clone, Default)]
pub struct LoopArgs {
    /// Initial state: cart position m, cart velocity m/s, angle rad (0 upright, positive
    /// anticlockwise), angular velocity rad/s [default: plant.x0, 0,0,0.8,0].
    #[arg(long, value_name = "Y,Y_DOT,THETA,THETA_DOT", allow_hyphen_values = true)]
    pub x0: Option<String>,
    /// Duration, s: simulated time for `sim`, wall-clock time for `run` [default:
    /// run.duration_s, 10].
    #[arg(long, value_name = "SECONDS", allow_hyphen_values = true)]
    pub duration: Option<f64>,
    /// The controller (sets controller.kind): the paper's MPC, the LQR of [controller], or none
    /// (u = 0 N, for open-loop checks) [default: controller.kind, mpc].
    #[arg(long, value_enum)]
    pub controller: Option<ControllerArg>,
}

impl LoopArgs {
    /// The flags as `--set` overrides.
    fn sets(&self) -> Vec<String> {
        let mut sets = Vec::new();
        if let Some(x0) = &self.x0 {
            sets.push(format!("plant.x0=[{x0}]"));
        }
        if let Some(d) = self.duration {
            sets.push(format!("run.duration_s={d:?}"));
        }
        if let Some(controller) = self.controller {
            let kind = match controller {
                ControllerArg::Mpc => "mpc",
                ControllerArg::Lqr => "lqr",
                ControllerArg::None => "none",
            };
            sets.push(format!("controller.kind={kind}"));
        }
        sets
    }
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ControllerArg {
    Mpc,
    Lqr,
    None,
}

/// A configuration or a combination of flags that cannot be used: exit status 2, as for bad flags.
#[derive(Debug, thiserror::Error)]
pub enum UsageError {
    #[error(transparent)]
    Config(#[from] hil_core::ConfigError),
    #[error("{0}")]
    Message(String),
}

/// Refuses, before anything runs, a controller that cannot be built: an MPC horizon that cannot
/// be solved in floating point, LQR weights that do not stabilize (exit 2, as a bad key).
fn check_controller(config: &Config) -> Result<(), UsageError> {
    let c = config;
    let failed = |e: &dyn std::fmt::Display| UsageError::Message(e.to_string());
    match config.controller.kind {
        hil_core::ControllerKind::Mpc => controller_proc::horizon::check(&c.plant, &c.mpc).map_err(|e| failed(&e)),
        hil_core::ControllerKind::Lqr => controller_proc::Lqr::new(&c.plant, &c.controller, c.mpc.dt_s, c.mpc.u_max_n)
            .map(|_| ())
            .map_err(|e| failed(&e)),
        hil_core::ControllerKind::None => Ok(()),
    }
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

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Sim(args) => sim_command(&args),
        Command::Run(args) => run_command(&args),
        Command::Reproduce(args) => reproduce_command(&args),
        Command::Soak(args) => soak_command(&args),
        Command::Config(args) => {
            print!("{}", args.load(&[])?.to_toml_string());
            Ok(())
        }
        Command::Test(args) => test_command(&args),
        Command::HostCheck(args) => host_check_command(&args),
        Command::Compare(args) => compare_command(&args),
    }
}

/// What `sim`, `run` and `soak` check before they run anything (the configuration, the
/// controller, the faults, the expectations against their kind of report), without running:
/// the effective configuration. Other commands check nothing here.
pub fn check(cli: &Cli) -> Result<Option<Config>, UsageError> {
    Ok(match &cli.command {
        Command::Sim(args) => Some(prepare_sim(args)?),
        Command::Run(args) => Some(prepare_run(args)?.config),
        Command::Soak(args) => Some(prepare_soak(args)?.0),
        _ => None,
    })
}

/// Refuses expectations whose paths are not in `skeleton`, a report of the kind the command
/// will write with nothing measured; with `list_paths`, prints every path it has instead.
fn check_expectations(
    expect: &[crate::expect::Expectation],
    skeleton: &impl serde::Serialize,
    what: &str,
    list_paths: bool,
) -> Result<(), UsageError> {
    let skeleton = serde_json::to_value(skeleton).map_err(|e| UsageError::Message(e.to_string()))?;
    if list_paths {
        for path in crate::expect::leaf_paths(&skeleton) {
            println!("{path}");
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
fn judge_expectations(expect: &[crate::expect::Expectation], report: &impl serde::Serialize) -> anyhow::Result<()> {
    if expect.is_empty() {
        return Ok(());
    }
    let report = serde_json::to_value(report)?;
    let checked: Vec<_> = expect.iter().map(|e| e.check(&report)).collect();
    for c in &checked {
        println!("expect {c}");
    }
    let violated = checked.iter().filter(|c| !c.holds).count();
    if violated > 0 {
        return Err(ExpectationsFailed { violated, total: checked.len() }.into());
    }
    Ok(())
}

/// What the one-process closed loop reads: the plant, the controller and the duration.
fn sim_reads(table: &str, key: &str) -> bool {
    matches!(table, "plant" | "mpc" | "controller") || matches!((table, key), ("run", "duration_s" | "fall_angle_rad"))
}

fn prepare_sim(args: &SimArgs) -> Result<Config, UsageError> {
    let config = args.config.load(&args.run.sets())?;
    check_controller(&config)?;
    check_expectations(&args.expect, &sim::report(&config, &SimOutcome::empty()), "sim's report", args.list_paths)?;
    Ok(config)
}

fn sim_command(args: &SimArgs) -> anyhow::Result<()> {
    let config = prepare_sim(args)?;
    if args.list_paths {
        return Ok(());
    }
    args.config.warn_unread(sim_reads, "sim reads [plant], [mpc], [controller], run.duration_s and run.fall_angle_rad");
    let outcome = sim::simulate(&config, config.controller.kind)?;
    if let Some(path) = &args.csv {
        csv::write_file(path, &outcome.rows).with_context(|| format!("writing {}", path.display()))?;
    }
    let report = sim::report(&config, &outcome);
    if let Some(path) = &args.report {
        crate::report::write_json(path, &report)?;
    }
    if !args.rerun.sinks.is_empty() {
        let rec = recorder::Recorder::open("sim", &args.rerun.sinks)?;
        rec.layout("", crate::traces::settled_window_s(&config), false);
        rec.trace("", crate::traces::trace_of_sim(&outcome), crate::traces::geometry(&config));
        crate::traces::finish_batch(rec)?;
    }
    print!("{}", summary(&config, &outcome, &report));
    judge_expectations(&args.expect, &report)
}

/// The run did not complete: its outputs are written, the exit status is non-zero.
#[derive(Debug, thiserror::Error)]
#[error("the run did not complete: {0}")]
pub struct RunFailed(pub String);

/// A run, checked and ready to start.
struct PreparedRun {
    config: Config,
    mode: crate::loops::Mode,
    kind: crate::loops::LoopKind,
    /// `--baseline`, s.
    baseline_s: Option<f64>,
}

fn prepare_run(args: &RunArgs) -> Result<PreparedRun, UsageError> {
    let mut sets = args.run.sets();
    if let Some(interface) = &args.can_if {
        sets.push(format!("can.interface={interface:?}"));
    }
    let config = args.config.load(&sets)?;
    let mode = if args.lockstep { crate::loops::Mode::Lockstep } else { crate::loops::Mode::RealTime };
    let kind = match (args.mode, args.drive) {
        (LoopArg::Sil, DriveArg::Emulator) => crate::loops::LoopKind::Sil,
        (LoopArg::Can, DriveArg::Emulator) => crate::loops::LoopKind::Can,
        (LoopArg::Can, DriveArg::External) if args.lockstep => {
            return Err(UsageError::Message("--lockstep needs the emulator: a real drive does not wait".into()));
        }
        (LoopArg::Can, DriveArg::External) => crate::loops::LoopKind::CanExternal,
        (LoopArg::Sil, DriveArg::External) => {
            return Err(UsageError::Message("--drive external needs --mode can".into()));
        }
    };
    crate::faults::check(&args.faults, kind, mode, &config).map_err(UsageError::Message)?;
    let external = args.controller_cmd.as_deref();
    match external {
        Some(command) => crate::faults::check_external(&args.faults, command).map_err(UsageError::Message)?,
        None => check_controller(&config)?,
    }
    let baseline_s = match &args.baseline {
        None => None,
        Some(_) if mode == crate::loops::Mode::Lockstep => {
            return Err(UsageError::Message(
                "--baseline measures wake-ups against the deadline, and --lockstep has no deadline".into(),
            ));
        }
        Some(text) => Some(duration_flag("--baseline", text, "5s, 2.5s")?),
    };
    let mut skeleton = crate::run::skeleton(&config, mode, kind, &args.faults, external);
    skeleton.host_floor = baseline_s.map(|s| crate::floor::HostFloor::empty(&config, kind.on_can(), s));
    skeleton.rerun = args
        .rerun
        .sinks
        .iter()
        .map(|sink| recorder::SinkSummary {
            sink: sink.to_string(),
            logged: 0,
            dropped: 0,
            unsent: 0,
            complete: false,
            error: None,
        })
        .collect();
    check_expectations(&args.expect, &skeleton, &format!("a {} run's report", skeleton.mode), args.list_paths)?;
    Ok(PreparedRun { config, mode, kind, baseline_s })
}

fn run_command(args: &RunArgs) -> anyhow::Result<()> {
    let PreparedRun { config, mode, kind, baseline_s } = prepare_run(args)?;
    if args.list_paths {
        return Ok(());
    }
    warn_unread_by_run(args, kind, mode);
    let external = args.controller_cmd.as_deref();
    let floor = baseline_s.map(|s| crate::floor::measure(&config, kind.on_can(), s));
    let mut outcome = crate::run::run(&config, mode, kind, &args.rerun.sinks, &args.faults, external)?;
    if let Some(mut floor) = floor {
        floor.compare(outcome.report.deadline.misses, outcome.report.samples_recorded);
        outcome.report.host_floor = Some(floor);
    }
    // Everything measured is written, whether or not the run completed.
    write_outputs(&outcome, args.csv.as_deref(), args.report.as_deref())?;
    let judged = judge_expectations(&args.expect, &outcome.report);
    if outcome.failed {
        return Err(RunFailed(outcome.report.outcome.clone()).into());
    }
    judged
}

/// The keys and flags a run of this loop and mode ignores: the bus in the shared-memory loop; the
/// deadline and the plant's force timeout in lockstep, where the plant waits for every answer.
fn warn_unread_by_run(args: &RunArgs, kind: crate::loops::LoopKind, mode: crate::loops::Mode) {
    use crate::loops::{LoopKind, Mode};
    if kind == LoopKind::Sil {
        args.config
            .warn_unread(|table, _| table != "can", "the shared-memory loop reads no [can] key (use --mode can)");
        if let Some(interface) = &args.can_if {
            eprintln!(
                "hil-bench: --can-if {interface} has no effect: the shared-memory loop uses no bus (use --mode can)"
            );
        }
    }
    if mode == Mode::Lockstep {
        let waits = |table: &str, key: &str| !matches!((table, key), ("run", "deadline_us" | "force_timeout_s"));
        args.config.warn_unread(waits, "in lockstep the plant waits for every answer: no deadline, no force timeout");
    }
}

/// Writes a run's CSV and report (with its .hlog files) where asked, and prints the report.
fn write_outputs(
    outcome: &crate::run::RunOutcome,
    csv: Option<&std::path::Path>,
    report: Option<&std::path::Path>,
) -> anyhow::Result<()> {
    if let Some(path) = csv {
        csv::write_file(path, &outcome.rows).with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = report {
        crate::report::write_json(path, &outcome.report)?;
        crate::report::write_hlogs(path, &outcome.hops, outcome.run_s)?;
    }
    print!("{}", crate::report::render(&outcome.report));
    Ok(())
}

/// A soak's configuration (the 1 kHz preset unless --config) and duration, checked.
fn prepare_soak(args: &SoakArgs) -> Result<(Config, f64), UsageError> {
    let duration_s = duration_flag("--duration", &args.duration, "10m, 60s")?;
    let mut sets = args.config.sets.clone();
    sets.push(format!("run.duration_s={duration_s:?}"));
    let config = preset_or_file(&args.config, &sets)?;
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

/// The loop of `soak` and `host-check`: the 1 kHz preset, or `--config`'s file over the embedded
/// default; `sets` after either.
fn preset_or_file(args: &ConfigArgs, sets: &[String]) -> Result<Config, hil_core::ConfigError> {
    match &args.config {
        Some(file) => Config::load(Some(file), sets),
        None => Config::from_toml_str(crate::soak::PRESET).and_then(|preset| preset.with_sets(sets)),
    }
}

/// A time flag's value in seconds; the error names the flag, the value and examples.
fn duration_flag(flag: &str, text: &str, examples: &str) -> Result<f64, UsageError> {
    hil_core::fault::duration_s(text)
        .map_err(|why| UsageError::Message(format!("{flag} {text}: {why} (e.g. {examples})")))
}

/// A progress bar of `len` `units` on stderr (drawn only when stderr is a terminal).
fn progress_bar(len: u64, units: &str) -> indicatif::ProgressBar {
    let progress = indicatif::ProgressBar::new(len);
    progress.set_style(
        indicatif::ProgressStyle::with_template(&format!("{{msg}} [{{bar:40}}] {{pos}}/{{len}} {units}, {{elapsed}}"))
            .expect("a valid template")
            .progress_chars("=> "),
    );
    progress
}

/// How long a soak measures the host's floor first: 5 s, or the soak's duration if shorter.
fn floor_s(duration_s: f64) -> f64 {
    duration_s.min(5.0)
}

fn soak_command(args: &SoakArgs) -> anyhow::Result<()> {
    let (config, duration_s) = prepare_soak(args)?;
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
    let outcome = crate::run::run(&config, mode, kind, &[], &[], args.controller_cmd.as_deref());
    let mips = load.stop();
    let mut outcome = outcome?;
    outcome.report.soak = Some(crate::soak::SoakSummary { load_threads, load_mips_per_thread: mips, duration_s });
    floor.compare(outcome.report.deadline.misses, outcome.report.samples_recorded);
    outcome.report.host_floor = Some(floor);
    write_outputs(&outcome, args.csv.as_deref(), args.report.as_deref())?;
    let r = &outcome.report;
    let hop = |name: &str| r.hops.iter().find(|h| h.name == name);
    let (lp, wake) = (hop("loop_sample_to_applied"), hop("plant_wakeup_lateness"));
    println!(
        "soak: {duration_s} s, {load_threads} load threads ({mips:.0} M iterations/s each): {} misses of {} (rate {:.2e}), \
         loop p99.9 {:.1} µs max {:.1} µs, wake-up lateness p99.9 {:.1} µs max {:.1} µs, safety {}",
        r.deadline.misses,
        r.samples_recorded,
        r.deadline.rate,
        lp.map_or(0.0, |h| h.p999_us),
        lp.map_or(0.0, |h| h.max_us),
        wake.map_or(0.0, |h| h.p999_us),
        wake.map_or(0.0, |h| h.max_us),
        if r.safety.holds { "held" } else { "VIOLATED" }
    );
    let judged = judge_expectations(&args.expect, r);
    if outcome.failed || !r.safety.holds {
        return Err(RunFailed(r.outcome.clone()).into());
    }
    judged
}

fn test_command(args: &TestArgs) -> anyhow::Result<()> {
    let plan = crate::plan::load(&args.plan, &args.only)?;
    let progress = progress_bar(plan.cases.len() as u64, "cases");
    let result = crate::plan::run(&plan, &args.out, args.junit.as_deref(), &progress)?;
    progress.finish_and_clear();
    println!(
        "{} cases: {} passed, {} failed, {} skipped{} in {:.1} s; wrote {}{}",
        plan.cases.len(),
        result.passed,
        result.failed,
        result.skipped,
        if result.interrupted { ", interrupted" } else { "" },
        result.time_s,
        args.out.join("summary.md").display(),
        args.junit.as_ref().map_or_else(String::new, |j| format!(" and {}", j.display()))
    );
    if result.exit_code() != 0 {
        return Err(PlanFailed { failed: result.failed, interrupted: result.interrupted }.into());
    }
    Ok(())
}

/// A plan with a failed case, or interrupted: exit status 1.
#[derive(Debug, thiserror::Error)]
#[error("{failed} cases failed{}", if *interrupted { " (interrupted)" } else { "" })]
pub struct PlanFailed {
    pub failed: usize,
    pub interrupted: bool,
}

fn host_check_command(args: &HostCheckArgs) -> anyhow::Result<()> {
    let duration_s = duration_flag("--duration", &args.duration, "20s, 2s")?;
    if !(args.rate.is_finite() && args.rate > 0.0) {
        return Err(UsageError::Message(format!("--rate {}: a rate in Hz > 0", args.rate)).into());
    }
    let dt_s = 1.0 / args.rate;
    let mut sets = vec![
        format!("mpc.dt_s={dt_s:?}"),
        format!("mpc.np={}", ((0.5 / dt_s).round() as usize).max(15)),
        format!("run.deadline_us={:?}", args.deadline_us),
    ];
    sets.extend(args.config.sets.iter().cloned());
    let base = preset_or_file(&args.config, &sets)?;
    check_controller(&base)?;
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
    print!("{}", crate::host_check::render(&rows, &base));
    if let (Some(path), Some(best)) = (&args.write_config, crate::host_check::best(&rows)) {
        let text = crate::host_check::config_with(&base, rows[best].knobs);
        Config::from_toml_str(&text)?;
        crate::report::write_atomically(path, text.as_bytes())?;
        println!("wrote {} (the best knobs)", path.display());
    }
    Ok(())
}

fn compare_command(args: &CompareArgs) -> anyhow::Result<()> {
    if !(args.threshold.is_finite() && args.threshold >= 0.0) {
        return Err(UsageError::Message(format!("--threshold {}: a percentage >= 0", args.threshold)).into());
    }
    let rows = crate::compare::compare(&args.base, &args.new, args.threshold)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        print!("{}", crate::compare::render(&rows, args.threshold));
    }
    let worse = rows.iter().filter(|r| r.worse).count();
    if worse > 0 {
        return Err(Worse(worse).into());
    }
    Ok(())
}

/// Figures that got worse: exit status 1.
#[derive(Debug, thiserror::Error)]
#[error("{0} figures got worse")]
pub struct Worse(pub usize);

fn reproduce_command(args: &ReproduceArgs) -> anyhow::Result<()> {
    use hil_core::PlantModel;
    let base = args.config.load(&[])?;
    args.config.warn_unread(
        sim_reads,
        "reproduce simulates in one process: it reads [plant], [mpc], run.duration_s and run.fall_angle_rad",
    );
    let models = match args.model {
        ModelArg::Lagrange => vec![PlantModel::Lagrange],
        ModelArg::Paper => vec![PlantModel::Paper],
        ModelArg::Both => vec![PlantModel::Lagrange, PlantModel::Paper],
    };
    let options = crate::reproduce::Options { base, models, quick: args.quick, rerun: args.rerun.sinks.clone() };
    let progress = progress_bar(crate::reproduce::planned_simulations(&options), "simulations");
    progress.set_message("reproducing");
    let report = crate::reproduce::reproduce(&options, &args.out, &progress)?;
    progress.finish_and_clear();
    println!("wrote {} (and the CSVs and PNGs beside it)", report.display());
    Ok(())
}

/// The summary `sim` prints: the figures of its report, and the MPC's path counts.
fn summary(config: &Config, outcome: &SimOutcome, report: &crate::report::SimReport) -> String {
    use std::fmt::Write;
    let rows = &outcome.rows;
    let (p, m) = (&config.plant, &config.mpc);
    let duration_s = rows.len() as f64 * m.dt_s;
    let tail_from_s = metrics::TAIL_FROM * duration_s;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "sim: model {:?}, mu {}, Np {}, Nc {}, dt {} s, u_max {} N, outputs {:?}, x0 {:?}, {} s ({} samples), controller {:?}",
        p.model, p.mu, m.np, m.nc, m.dt_s, m.u_max_n, m.output_constraints, p.x0, duration_s, rows.len(),
        config.controller.kind
    )
    .map(|_| ());
    if let Some(k) = outcome.lqr_gain {
        let _ = writeln!(
            s,
            "  LQR gain K           [{:.6}, {:.6}, {:.6}, {:.6}] (u = -K x; lqr_q {:?}, lqr_r {})",
            k[0], k[1], k[2], k[3], config.controller.lqr_q, config.controller.lqr_r
        );
    }
    let _ = writeln!(s, "  {}", report.control.line());
    let metrics = &report.metrics;
    let settling = match metrics.settling_s {
        Some(t) => format!("{t:.2} s"),
        None => "not settled".into(),
    };
    let _ = writeln!(s, "  settling time        {settling}  ({})", SettleBand::default());
    let _ = writeln!(
        s,
        "  max |y|, |theta|, |u| {:.4} m, {:.4} rad, {:.2} N",
        metrics.max_abs_y_m, metrics.max_abs_theta_rad, metrics.max_abs_u_n
    );
    let _ = writeln!(
        s,
        "  fluctuation, peak-to-peak over {tail_from_s:.1}-{duration_s:.1} s: y {:.3e} m, theta {:.3e} rad, u {:.3e} N",
        metrics.ptp_y_m, metrics.ptp_theta_rad, metrics.ptp_u_n
    );
    if config.controller.kind == hil_core::ControllerKind::Mpc {
        qp_summary(&mut s, outcome);
    }
    // `none` computes nothing: its zero solve times are no line.
    for path in report.solve.iter().filter(|p| p.count > 0 && p.name != ForceMsg::path_name(ForceMsg::PATH_NONE)) {
        let us = |v: Option<f64>| v.unwrap_or(f64::NAN);
        let _ = writeln!(
            s,
            "  solve µs, {:<8}     p50 {:.2}  p90 {:.2}  p99 {:.2}  max {:.2}  (n {})",
            path.name,
            us(path.p50_us),
            us(path.p90_us),
            us(path.p99_us),
            us(path.max_us),
            path.count
        );
    }
    let _ = writeln!(s, "  wall time            {:.2} ms", outcome.wall.as_secs_f64() * 1e3);
    s
}

/// The MPC's part of the summary: steps by QP path, iterations and solve times.
fn qp_summary(s: &mut String, outcome: &SimOutcome) {
    use std::fmt::Write;
    let c = outcome.counts;
    let _ = writeln!(
        s,
        "  QP steps             fast {}, active-set {}, clarabel {} (outputs dropped {}), failed {}; \
         active-set fell back to Clarabel {}, robust retries {}",
        c.unconstrained, c.active_set, c.clarabel, c.outputs_dropped, c.failed, c.active_set_fallbacks, c.retries
    );
    for (path, what) in [
        (ForceMsg::PATH_ACTIVE_SET, "rows added and dropped"),
        (ForceMsg::PATH_CLARABEL, "summed over a step's solves"),
    ] {
        let mut iterations: Vec<f64> =
            outcome.samples.iter().filter(|i| i.path == path).map(|i| i.iterations as f64).collect();
        if !iterations.is_empty() {
            iterations.sort_by(f64::total_cmp);
            let _ = writeln!(
                s,
                "  {:<10} iterations p50 {}  max {} ({what})",
                ForceMsg::path_name(path),
                metrics::quantile(&iterations, 0.5),
                iterations[iterations.len() - 1]
            );
        }
    }
}
