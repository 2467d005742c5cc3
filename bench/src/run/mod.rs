//! `hil-bench run`: the plant and the controller as separate processes over iceoryx2 (and, in
//! the CAN loop, can-bridge between the controller and the plant's drive emulator on a CAN bus).
//! Set-up (services, taps, the processes), supervision until the last sample, then the stop of
//! every process, whatever happened, and the results.

mod board;
mod collect;
mod connect;
mod last_records;
pub(crate) mod process;
mod rehearse;
mod ring;
mod supervise;
mod taps;

use crate::loops::{LoopKind, Mode};
use crate::report::{self, RunReport};
use anyhow::{Context, Result};
use hil_core::Config;
use hil_core::fault::Fault;
use hil_core::ipc::{self, Access, RunServices};
use hil_core::messages::Command;
use hil_core::rt::now_ns;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::service::ipc::Service as Ipc;
use process::Proc;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use supervise::Run;
use taps::Taps;

pub use crate::report::peak_rss_kib;
pub use collect::{Collector, Outputs};

/// Everything a finished (or failed) run produced (its CSV and .hlog files are written by then).
pub struct RunOutcome {
    pub report: RunReport,
    /// The CSV and the .hlog files were written as the run went (false: it never started).
    pub streamed: bool,
    /// Seconds from the start of sample 0 to the end of the run.
    pub run_s: f64,
    /// The run did not complete (a process died, or it was interrupted).
    pub failed: bool,
    /// Writing the CSV, the timing records or a .hlog file failed: the command fails with it,
    /// once the report is written.
    pub write_error: Option<anyhow::Error>,
}

/// How long processes get to exit after STOP before they are killed.
const EXIT_TIMEOUT: Duration = Duration::from_secs(3);

/// Runs the loop for `config.run.duration_s` (in lockstep: for that many samples), with the
/// user's program `controller_cmd` as the controller when given; the CSV and the .hlog files
/// (`outputs`) are written as it goes.
pub fn run(
    config: &Config,
    mode: Mode,
    kind: LoopKind,
    rerun: &[recorder::Sink],
    faults: &[Fault],
    controller_cmd: Option<&str>,
    outputs: Outputs,
) -> Result<RunOutcome> {
    // Set-up. The CAN loop needs its interface: say so before starting anything. With the
    // controller on the bus, the socket stays open: the board's first frames are watched on it.
    let board_bus = if kind.on_can() {
        let bus = can_bridge::bus::Bus::open(&config.can.interface).with_context(|| {
            format!(
                "the CAN loop needs can.interface = {:?} (this kernel may have no CAN: tests/vcan-vm/run runs the loop in a VM)",
                config.can.interface
            )
        })?;
        (kind == LoopKind::CanBoard).then_some(bus)
    } else {
        None
    };
    let run_id = format!("{}-{}", std::process::id(), now_ns() % 1_000_000_000_000);
    let node = ipc::node(&format!("bench-{run_id}"))?;
    clean_up_dead_nodes(&node);
    let services = RunServices::new(&node, &run_id, Access::Create)?;
    // The recorder is opened before anything starts: a viewer that cannot be reached is an error
    // now, not a hole in the traces later.
    let taps = Taps::new(&services, open_recorder(config, kind, rerun)?)?;
    let commands = services.command.publisher_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    remove_dead_runs_folders("hil-bench-");
    let run_dir = std::env::temp_dir().join(format!("hil-bench-{run_id}"));
    let config_path = write_run_config(config, &run_dir)?;
    let started = Started { config, kind, mode, faults, run_id: &run_id, config_path: &config_path, controller_cmd };
    let mut procs = match spawn_processes(&started) {
        Ok(procs) => procs,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&run_dir);
            return Err(e);
        }
    };

    // The run.
    let mut actions = crate::faults::schedule(faults);
    let controller = match controller_cmd {
        Some(cmd) => format!("the controller `{cmd}`"),
        None if kind == LoopKind::CanBoard => format!("the controller on {} (--controller bus)", config.can.interface),
        None if config.controller.kind == hil_core::ControllerKind::Remote => {
            format!("the remote controller (a target joining on {})", config.remote.listen)
        }
        None => "controller-proc".into(),
    };
    let run = Run {
        config,
        mode,
        kind,
        run_id: &run_id,
        node: &node,
        services: &services,
        taps: &taps,
        commands: &commands,
        controller: &controller,
        faults,
        outputs,
        board_bus: board_bus.as_ref(),
    };
    let supervised = supervise::supervise(&run, &mut procs, &mut actions);

    // After the run, whatever happened: stop everyone, reap, remove the run folder. Stopped by a
    // signal before START, a process that never connected cannot hear STOP: it is killed soon.
    let before_start =
        matches!(&supervised, Ok(s) if s.interrupted == Some(supervise::Phase::Connecting) || s.not_started.is_some());
    // A program on the bus hears no STOP (it speaks CAN only): SIGTERM, to idle the drive and go.
    if kind == LoopKind::CanBoard {
        procs.iter_mut().filter(|p| p.command.is_some() && p.ended.is_none()).for_each(|p| p.signal(libc::SIGTERM));
    }
    let stop_ns = hil_core::rt::now_ns();
    let end_code = supervised.as_ref().map_or(Command::END_FAILED, supervise::Supervised::end_code);
    let timeout = if before_start { Duration::from_millis(300) } else { EXIT_TIMEOUT };
    stop_processes(&mut procs, &commands, end_code, timeout);
    let _ = std::fs::remove_dir_all(&run_dir);
    // A process killed (by a fault, or for not stopping) leaves its ports behind.
    let _ = node.try_cleanup_dead_nodes();
    let mut collected = collect::collect(config, mode, kind, supervised?, faults, &mut actions, controller_cmd);
    if let Some(rec) = taps.live {
        rec.histograms(crate::traces::percentile_curves(&collected.hops));
        collected.report.rerun = rec.finish();
        for sink in collected.report.rerun.iter().filter(|s| !s.complete) {
            eprintln!("hil-bench: --rerun {}: {}", sink.sink, sink.error.as_deref().unwrap_or("incomplete"));
        }
    }
    let start_ns = collected.start_ns;
    collected.report.processes = procs.iter().map(|p| p.summary(start_ns, collected.died == Some(p.name))).collect();
    let mut failed = collected.died.is_some() || collected.ended_early;
    // A run that went well until STOP fails when a process then ends badly: the outcome says who
    // and how, and what the loop had done.
    let bad = if before_start { Vec::new() } else { ended_badly_after_stop(&procs, stop_ns, kind) };
    if !failed && !bad.is_empty() {
        let head = &mut collected.report.head;
        head.outcome = format!("{} (the loop: {})", bad.join("; "), head.outcome);
        eprintln!("hil-bench: {}", bad.join("; "));
        failed = true;
    }
    let write_error = collected.write_error.take();
    Ok(RunOutcome { failed, report: collected.report, streamed: true, run_s: collected.run_s, write_error })
}

/// The report of what `collector` was fed, as a run that ended by itself writes it (its
/// processes not listed).
pub fn report_of(
    config: &Config,
    mode: Mode,
    kind: LoopKind,
    collector: Collector,
    faults: &[Fault],
    controller_cmd: Option<&str>,
) -> RunReport {
    let supervised = supervise::Supervised {
        collector,
        end_ns: 0,
        died: None,
        interrupted: None,
        broken: None,
        not_started: None,
        unsent_answers: (0, None),
    };
    let mut actions = crate::faults::schedule(faults);
    collect::collect(config, mode, kind, supervised, faults, &mut actions, controller_cmd).report
}

/// The outcome of a run a signal stopped before it started anything (`phase` says when): its
/// report has no sample, its outcome is "interrupted".
pub fn not_started(
    config: &Config,
    mode: Mode,
    kind: LoopKind,
    faults: &[Fault],
    controller_cmd: Option<&str>,
    phase: &str,
) -> RunOutcome {
    let mut report = skeleton(config, mode, kind, faults, controller_cmd);
    report.processes.clear();
    report.head.outcome = "interrupted".into();
    report.head.interruption = Some(report::Interruption::now(phase));
    RunOutcome { report, streamed: false, run_s: 0.0, failed: true, write_error: None }
}

/// A run killed with -9 leaves its nodes' resources; removes them before creating ours.
fn clean_up_dead_nodes(node: &iceoryx2::prelude::Node<Ipc>) {
    let cleanup = node.try_cleanup_dead_nodes();
    if cleanup.cleanups > 0 || cleanup.failed_cleanups > 0 {
        eprintln!(
            "hil-bench: removed {} dead iceoryx2 nodes of earlier runs ({} could not be removed)",
            cleanup.cleanups, cleanup.failed_cleanups
        );
    }
}

/// The Rerun recorder of a live run, when there are sinks.
fn open_recorder(config: &Config, kind: LoopKind, rerun: &[recorder::Sink]) -> Result<Option<recorder::Recorder>> {
    if rerun.is_empty() {
        return Ok(None);
    }
    let name = format!("run {}", if kind.on_can() { "can" } else { "sil" });
    let rec = recorder::Recorder::open(&name, rerun)?;
    rec.layout("", crate::traces::settled_window_s(config), true);
    rec.geometry(crate::traces::geometry(config));
    Ok(Some(rec))
}

/// Removes the run folders (`<temp>/<prefix><pid>-<n>`) of this user's runs whose hil-bench is
/// gone without removing its own (killed by SIGKILL): each one's iceoryx2 files are cleaned by
/// the next run's node, and its folder by this.
pub fn remove_dead_runs_folders(prefix: &str) {
    use std::os::unix::fs::MetadataExt;
    // SAFETY: getuid cannot fail.
    let uid = unsafe { libc::getuid() };
    for entry in std::fs::read_dir(std::env::temp_dir()).into_iter().flatten().flatten() {
        let name = entry.file_name();
        let Some(pid) = name.to_str().and_then(|n| n.strip_prefix(prefix)?.split('-').next()?.parse::<i32>().ok())
        else {
            continue;
        };
        // SAFETY: signal 0 only asks whether the process exists.
        let gone = pid > 0
            && unsafe { libc::kill(pid, 0) } != 0
            && std::io::Error::last_os_error().raw_os_error() == Some(libc::ESRCH);
        if gone && entry.metadata().is_ok_and(|m| m.is_dir() && m.uid() == uid) {
            let _ = std::fs::remove_dir_all(entry.path());
        }
    }
}

/// The run's effective configuration, as the processes read it: `run_dir/config.toml`.
fn write_run_config(config: &Config, run_dir: &Path) -> Result<PathBuf> {
    std::fs::create_dir_all(run_dir).with_context(|| format!("creating {}", run_dir.display()))?;
    let config_path = run_dir.join("config.toml");
    std::fs::write(&config_path, config.to_toml_string()).context("writing the run's configuration")?;
    Ok(config_path)
}

/// What the loop's processes are started with.
struct Started<'a> {
    config: &'a Config,
    kind: LoopKind,
    mode: Mode,
    faults: &'a [Fault],
    run_id: &'a str,
    config_path: &'a Path,
    controller_cmd: Option<&'a str>,
}

/// Starts the loop's processes, each handed the faults it injects itself (answers held or
/// replaced, a lossy bus), an external controller in controller-proc's place; if one cannot
/// start, those started are killed.
fn spawn_processes(started: &Started) -> Result<Vec<Proc>> {
    let Started { kind, mode, faults, run_id, config_path, controller_cmd, config } = *started;
    let bins = process::bin_dir()?;
    // What controller-proc would set itself: an external controller gets what it inherits, and a
    // spinner of hil-bench's on its CPU (with run.keep_cpu_awake).
    let rt = hil_core::rt::RtRequest::from_run(&config.run, config.run.controller_cpu);
    if controller_cmd.is_some()
        && rt.keep_cpu_awake
        && let Err(e) = hil_core::rt::keep_cpu_awake(rt.cpu)
    {
        eprintln!("hil-bench: the system refused keep_cpu_awake for the controller's CPU: {e}; going on without it");
    }
    let mut procs = Vec::with_capacity(processes(kind).len());
    for (name, extra_args) in processes_of(kind, controller_cmd) {
        let name = &in_place_of_controller(name, config);
        let mut args: Vec<String> = extra_args.iter().map(|a| a.to_string()).collect();
        // With a board on the bus the drive emulator's socket takes the bus faults.
        let injects = |f: &Fault| match kind {
            LoopKind::CanBoard => *name == "plant-proc" && f.injected_by_target(),
            _ => f.injected_by_target() && f.target().process() == *name,
        };
        for fault in faults.iter().filter(|f| injects(f)) {
            args.extend(["--fault".to_string(), fault.to_string()]);
        }
        let lockstep = mode == Mode::Lockstep;
        let spawned = match controller_cmd {
            Some(command) if *name == "controller-proc" && kind == LoopKind::CanBoard => {
                let env = process::board_env(config, run_id, config_path, lockstep);
                Proc::spawn_external(command, &env, rt)
            }
            Some(command) if *name == "controller-proc" => {
                let iceoryx2_config = config_path.with_file_name("iceoryx2.toml");
                let env = process::external_env(run_id, config_path, &iceoryx2_config, lockstep);
                ipc::write_iceoryx2_config(&iceoryx2_config).and_then(|()| Proc::spawn_external(command, &env, rt))
            }
            _ => Proc::spawn(name, &bins, run_id, config_path, lockstep, &args),
        };
        match spawned {
            Ok(p) => procs.push(p),
            Err(e) => {
                procs.iter_mut().for_each(Proc::kill);
                return Err(e);
            }
        }
    }
    Ok(procs)
}

/// The loop's processes, with their own arguments (with a board on the bus, the program
/// standing in for it stands in controller-proc's place).
fn processes(kind: LoopKind) -> &'static [(&'static str, &'static [&'static str])] {
    match kind {
        LoopKind::Sil => &[("plant-proc", &[]), ("controller-proc", &[])],
        LoopKind::Can => &[("plant-proc", &["--io", "can"]), ("can-bridge", &[]), ("controller-proc", &[])],
        LoopKind::CanExternal => &[("can-bridge", &[]), ("controller-proc", &[])],
        LoopKind::CanBoard => &[("plant-proc", &["--io", "can"]), ("controller-proc", &[])],
    }
}

/// The process that stands in controller-proc's place: remote-link for a controller on another
/// computer (the bench's end of the link), else controller-proc.
fn in_place_of_controller(name: &'static str, config: &Config) -> &'static str {
    if name == "controller-proc" && config.controller.kind == hil_core::ControllerKind::Remote {
        "remote-link"
    } else {
        name
    }
}

/// The processes hil-bench starts: with a board on the bus and no `--controller-cmd`, the
/// drive emulator alone (the board is not ours to start).
fn processes_of(kind: LoopKind, controller_cmd: Option<&str>) -> &'static [(&'static str, &'static [&'static str])] {
    let all = processes(kind);
    if kind == LoopKind::CanBoard && controller_cmd.is_none() { &all[..1] } else { all }
}

/// The report a run of this loop, mode, faults and controller writes, with nothing measured:
/// what `--expect` paths are checked against before the run.
pub fn skeleton(
    config: &Config,
    mode: Mode,
    kind: LoopKind,
    faults: &[Fault],
    controller_cmd: Option<&str>,
) -> RunReport {
    // Without outputs there is nothing to open, nothing that can fail.
    let collector = collect::Collector::new(config, kind, faults, 0, Outputs::default()).expect("no output to open");
    let mut report = report_of(config, mode, kind, collector, faults, controller_cmd);
    report.processes = processes_of(kind, controller_cmd)
        .iter()
        .map(|&(name, _)| report::ProcessSummary {
            name: in_place_of_controller(name, config).into(),
            command: controller_cmd.filter(|_| name == "controller-proc").map(str::to_string),
            pid: 0,
            ended: String::new(),
            exit_code: None,
            signal: None,
            ended_at_s: None,
            died: false,
            killed_at_stop: false,
            cpu_s: None,
            life_s: None,
            cpu_percent: None,
            max_rss_kib: None,
        })
        .collect();
    report
}

/// STOP, with how the run ended (`end_code`), to every process (one still stopped by a stall
/// fault is let go first, so that it can hear it); those that do not exit within `timeout` are killed. All are reaped.
fn stop_processes(procs: &mut [Proc], commands: &Publisher<Ipc, Command, ()>, end_code: u64, timeout: Duration) {
    for p in procs.iter_mut().filter(|p| p.ended.is_none()) {
        p.signal(libc::SIGCONT);
    }
    let _ = commands.send_copy(Command { kind: Command::STOP, start_ns: end_code });
    let deadline = Instant::now() + timeout;
    for p in procs.iter_mut() {
        while !p.poll() && p.ended.is_none() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(2));
        }
        if p.ended.is_none() {
            p.kill();
            p.killed_at_stop = true;
        }
    }
}

/// What ended badly after STOP, said as the outcome does: a non-zero exit, a death by a signal
/// (but the SIGTERM a board's program is sent), a process killed for not exiting. docs/protocol.md:
/// "anything else, or a death by a signal, is reported as your controller failing".
fn ended_badly_after_stop(procs: &[Proc], stop_ns: u64, kind: LoopKind) -> Vec<String> {
    use std::os::unix::process::ExitStatusExt;
    let mut bad = Vec::new();
    for p in procs {
        let Some((status, at_ns, _)) = p.ended else { continue };
        let termed_board = kind == LoopKind::CanBoard && p.command.is_some() && status.signal() == Some(libc::SIGTERM);
        if at_ns < stop_ns || status.success() || termed_board {
            continue;
        }
        let how = match (p.killed_at_stop, status.code(), status.signal()) {
            (true, ..) => format!("did not exit within {:.0} s of STOP and was killed", EXIT_TIMEOUT.as_secs_f64()),
            (false, Some(code), _) => format!("exited {code} after STOP"),
            (false, None, Some(signal)) => format!("was killed by signal {signal} after STOP"),
            _ => "ended abnormally after STOP".into(),
        };
        bad.push(format!("{} {how}", p.label()));
    }
    bad
}
