//! `hil-bench run`: plant and controller as separate processes (crate::run), in real time or in
//! lockstep, over shared memory or a CAN bus; the report, its CSV and .hlog files.

use super::shared::{
    ConfigArgs, LoopArgs, RerunArgs, RunFailed, check_controller, check_expectations, duration_flag,
    judge_expectations, write_outputs,
};
use crate::exit::UsageError;
use clap::{Args, ValueEnum};
use hil_core::Config;
use std::path::PathBuf;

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
    /// With `--controller bus` CMD is the program on the CAN bus (a stand-in for a board): it
    /// finds HIL_CAN_IF, HIL_CONFIG, HIL_CART_NODE and HIL_PENDULUM_NODE in its environment.
    #[arg(long, value_name = "CMD")]
    pub controller_cmd: Option<String>,
    /// With `--controller remote`: the Zenoh endpoint a target joins on (sets remote.listen), e.g.
    /// tcp/192.168.1.10:7447; on the target, `hil-bench join ENDPOINT --token TOKEN`.
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Option<String>,
    /// With `--controller remote`: the token a target must present (sets remote.token; without
    /// one, a token is made for the run and printed).
    #[arg(long, value_name = "TOKEN")]
    pub token: Option<String>,
    /// First measure the host's floor for this long (e.g. 5s): a bare timer thread per loop CPU
    /// with the loop's knobs; the report's host_floor compares the loop with it.
    #[arg(long, value_name = "TIME")]
    pub baseline: Option<String>,
    /// The length of each interval of the .hlog files, e.g. 1s (the default, run.hlog_interval_s),
    /// 100ms: HdrHistogram's log readers then show each hop's latency over time.
    #[arg(long, value_name = "TIME")]
    pub hlog_interval: Option<String>,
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

/// A run, checked and ready to start.
pub struct PreparedRun {
    pub config: Config,
    pub mode: crate::loops::Mode,
    pub kind: crate::loops::LoopKind,
    /// `--baseline`, s.
    pub baseline_s: Option<f64>,
}

/// What `run` checks before it starts anything: the configuration, the loop and mode, the faults,
/// the controller, `--baseline`, the expectations.
pub fn prepare(args: &RunArgs) -> Result<PreparedRun, UsageError> {
    let timing = crate::timing::path_for(args.csv.as_deref(), args.report.as_deref());
    let mut outputs = vec![("--csv", args.csv.as_deref()), ("--report", args.report.as_deref())];
    outputs.push(("the timing file", timing.as_deref()));
    outputs.extend(args.rerun.save_paths().map(|path| ("--rerun save=", Some(path))));
    super::shared::check_outputs(&outputs)?;
    let mut sets = args.run.sets()?;
    if let Some(interface) = &args.can_if {
        sets.push(format!("can.interface={interface:?}"));
    }
    if let Some(listen) = &args.listen {
        sets.push(format!("remote.listen={listen:?}"));
    }
    if let Some(token) = &args.token {
        sets.push(format!("remote.token={token:?}"));
    }
    if let Some(text) = &args.hlog_interval {
        sets.push(format!("run.hlog_interval_s={:?}", duration_flag("--hlog-interval", text, "1s, 100ms")?));
    }
    let config = args.config.load(&sets)?;
    super::shared::check_some_samples(&config, args.run.duration.as_deref())?;
    let mode = if args.lockstep { crate::loops::Mode::Lockstep } else { crate::loops::Mode::RealTime };
    let on_bus = config.controller.kind == hil_core::ControllerKind::Bus;
    let remote = config.controller.kind == hil_core::ControllerKind::Remote;
    if remote {
        check_remote(args, &config)?;
    }
    if let (Some(_), Some(flag)) = (&args.controller_cmd, args.run.controller)
        && flag != super::shared::ControllerArg::Bus
    {
        return Err(UsageError::Message(format!(
            "--controller-cmd is the controller, and so is --controller {}: give one (or --controller bus with \
             --controller-cmd for a program on the CAN bus)",
            format!("{flag:?}").to_lowercase()
        )));
    }
    let kind = match (args.mode, args.drive) {
        (LoopArg::Can, DriveArg::Emulator) if on_bus => crate::loops::LoopKind::CanBoard,
        (LoopArg::Sil, _) if on_bus => {
            return Err(UsageError::Message(
                "controller.kind = \"bus\" (--controller bus) is a controller on the CAN bus: it needs --mode can"
                    .into(),
            ));
        }
        (LoopArg::Can, DriveArg::External) if on_bus => {
            return Err(UsageError::Message(
                "--controller bus with --drive external leaves nothing of the bench's on the bus: a board is tested \
                 against the drive emulator (--drive emulator)"
                    .into(),
            ));
        }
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
    let pairs = config.can.pairs_per_sample(config.mpc.dt_s);
    if kind == crate::loops::LoopKind::CanBoard && mode == crate::loops::Mode::Lockstep && pairs > 1 {
        return Err(UsageError::Message(format!(
            "--lockstep --controller bus needs one encoder pair per sample, and can.encoder_rate_hz = {} sends {pairs}: \
             the plant waits for the answer to each sample's pair, and a board answering the others would be \
             answering out of step (set can.encoder_rate_hz = 0)",
            config.can.encoder_rate_hz
        )));
    }
    crate::faults::check(&args.faults, kind, mode, &config).map_err(UsageError::Message)?;
    let external = args.controller_cmd.as_deref();
    match external {
        _ if on_bus || remote => {}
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
        Some(text) => {
            let s = duration_flag("--baseline", text, "5s, 2.5s")?;
            super::shared::check_floor_duration("--baseline", text, s, config.mpc.dt_s)?;
            Some(s)
        }
    };
    let mut skeleton = crate::run::skeleton(&config, mode, kind, &args.faults, external);
    skeleton.host_floor = baseline_s.map(|s| crate::floor::HostFloor::empty(&config, kind.on_can(), s));
    // The report's .hlog files are outputs too: none may be another output's file.
    let hlogs = super::shared::hlog_paths(args.report.as_deref(), &skeleton);
    outputs.extend(hlogs.iter().map(|path| ("--report's .hlog file", Some(path.as_path()))));
    super::shared::check_outputs(&outputs)?;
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
    check_expectations(&args.expect, &skeleton, &format!("a {} run's report", skeleton.head.mode), args.list_paths)?;
    Ok(PreparedRun { config, mode, kind, baseline_s })
}

pub fn run(args: &RunArgs) -> anyhow::Result<()> {
    let PreparedRun { mut config, mode, kind, baseline_s } = prepare(args)?;
    if args.list_paths {
        return Ok(());
    }
    if config.controller.kind == hil_core::ControllerKind::Remote {
        if config.remote.token.is_empty() {
            config.remote.token = crate::remote::make_token()?;
        }
        let tls = if config.remote.listen.starts_with("tls/") {
            " --tls-root-ca CA.pem (CA.pem: the authority that signed remote.tls_certificate)"
        } else {
            ""
        };
        eprintln!(
            "hil-bench: waiting for a target; on it run: hil-bench join {} --token {}{tls}",
            config.remote.listen, config.remote.token
        );
    }
    warn_unread_by_run(args, kind, mode);
    let external = args.controller_cmd.as_deref();
    let floor = baseline_s.map(|s| {
        eprintln!("hil-bench: measuring the host's floor for {s} s (--baseline)");
        crate::floor::measure(&config, kind.on_can(), s)
    });
    let mut outcome = if crate::interrupt::requested() {
        // Stopped while the floor was measured: nothing started; the report says so.
        crate::run::not_started(&config, mode, kind, &args.faults, external, "while measuring the host's floor")
    } else {
        let stem = super::shared::hlog_stem(args.report.as_deref())?;
        let timing = crate::timing::path_for(args.csv.as_deref(), args.report.as_deref());
        let outputs =
            crate::run::Outputs { csv: args.csv.as_deref(), hlog_stem: stem.as_deref(), timing: timing.as_deref() };
        crate::run::run(&config, mode, kind, &args.rerun.sinks, &args.faults, external, outputs)?
    };
    if let Some(mut floor) = floor {
        floor.compare(outcome.report.deadline.misses, outcome.report.head.samples_recorded);
        outcome.report.host_floor = Some(floor);
    }
    // Everything measured is written, whether or not the run completed.
    write_outputs(&mut outcome, args.csv.as_deref(), args.report.as_deref())?;
    let judged = judge_expectations(&args.expect, &outcome.report);
    if outcome.failed {
        return Err(RunFailed(outcome.report.head.outcome.clone()).into());
    }
    judged
}

/// What a run with a controller on another computer needs: an endpoint to listen on, given; no
/// program of ours in the controller's place; the faults the link can carry.
fn check_remote(args: &RunArgs, config: &Config) -> Result<(), UsageError> {
    if config.remote.listen.is_empty() {
        return Err(UsageError::Message(
            "--controller remote needs --listen ENDPOINT (remote.listen): the address a target joins on, e.g. \
             tcp/192.168.1.10:7447 (no default: nothing listens on every interface unasked)"
                .into(),
        ));
    }
    // The certificate and its key are read by remote-link as it starts: a missing one is said
    // here, before anything starts.
    for (key, path) in [
        ("remote.tls_certificate", &config.remote.tls_certificate),
        ("remote.tls_private_key", &config.remote.tls_private_key),
    ] {
        if !path.is_empty()
            && let Err(e) = std::fs::File::open(path)
        {
            return Err(UsageError::Message(format!("{key} {path:?}: {e}")));
        }
    }
    if args.controller_cmd.is_some() {
        return Err(UsageError::Message(
            "--controller-cmd runs a controller here, and --controller remote is one on another computer: give it to \
             `hil-bench join` there"
                .into(),
        ));
    }
    use hil_core::fault::{Fault, Target};
    if let Some(f) = args.faults.iter().find(|f| f.target() == Target::Controller && f.injected_by_target()) {
        return Err(UsageError::Message(format!(
            "--fault {f}: controller-proc injects this fault into its own answers, and the controller is on another \
             computer; kill:controller and stall:controller reach it through the link, delay:link and drop:link act \
             on the link itself"
        )));
    }
    if args.lockstep
        && let Some(f) = args.faults.iter().find(|f| matches!(f, Fault::LinkDrop { .. }))
    {
        return Err(UsageError::Message(format!(
            "--fault {f}: in lockstep the plant waits for every answer, and a dropped state is never answered: run it \
             without --lockstep"
        )));
    }
    Ok(())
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
    if kind == LoopKind::CanBoard {
        let bridged = |table: &str, key: &str| !matches!((table, key), ("can", "force_timeout_s" | "bridge_cpu"));
        args.config
            .warn_unread(bridged, "there is no can-bridge with --controller bus (the drive's watchdog is its safety)");
    }
    if mode == Mode::Lockstep {
        let waits = |table: &str, key: &str| {
            !matches!((table, key), ("run", "deadline_us" | "force_timeout_s" | "force_timeout_fails"))
        };
        args.config.warn_unread(waits, "in lockstep the plant waits for every answer: no deadline, no force timeout");
    }
}
