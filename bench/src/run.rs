//! `hil-bench run`: the plant and the controller as separate processes over iceoryx2 (and, in
//! the CAN loop, can-bridge between the controller and the plant's drive emulator on a CAN bus).
//! Creates the run's services, spawns and supervises the processes, taps the channels, reports.

use crate::csv::Row;
use crate::report::{self, ProcessSummary, RunReport};
use anyhow::{Context, Result, bail};
use hil_core::Config;
use hil_core::fault::Fault;
use hil_core::ipc::{self, Access, RunServices};
use hil_core::messages::{BridgeRecord, Command, ForceMsg, PlantRecord};
use hil_core::rt::now_ns;
use iceoryx2::prelude::Node;
use iceoryx2::service::ipc::Service as Ipc;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

/// How `run` paces the plant.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    RealTime,
    Lockstep,
}

/// Which loop runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LoopKind {
    /// plant-proc <-> controller-proc over shared memory.
    Sil,
    /// plant-proc's drive emulator <-> CAN bus (`[can]`) <-> can-bridge <-> controller-proc.
    Can,
    /// A real drive and encoder <-> CAN bus <-> can-bridge <-> controller-proc.
    CanExternal,
}

impl LoopKind {
    fn on_can(self) -> bool {
        self != LoopKind::Sil
    }
}

/// Everything a finished (or failed) run produced.
pub struct RunOutcome {
    pub report: RunReport,
    pub rows: Vec<Row>,
    pub hops: Vec<report::Hop>,
    /// Seconds from the start of sample 0 to the end of the run.
    pub run_s: f64,
    /// The run did not complete (a process died, or it was interrupted).
    pub failed: bool,
}

/// Time allowed for the processes to open the services and connect (generous: an emulated
/// CPU, as in the CAN test bed, takes seconds).
const CONNECT_TIMEOUT: Duration = Duration::from_secs(30);
/// How long processes get to exit after STOP before they are killed.
const EXIT_TIMEOUT: Duration = Duration::from_secs(3);

/// A spawned process of the run.
struct Proc {
    name: &'static str,
    child: Child,
    /// Exit status, when hil-bench saw it (ns), and the CPU time it used (user + system, s).
    ended: Option<(std::process::ExitStatus, u64, f64)>,
}

impl Proc {
    fn spawn(
        name: &'static str,
        bin_dir: &Path,
        run_id: &str,
        config_path: &Path,
        lockstep: bool,
        extra_args: &[String],
    ) -> Result<Proc> {
        let exe = bin_dir.join(name);
        let mut command = std::process::Command::new(&exe);
        command.arg("--run-id").arg(run_id).arg("--config").arg(config_path).args(extra_args);
        if lockstep {
            command.arg("--lockstep");
        }
        // Own process group: Ctrl-C reaches hil-bench only, which then stops the run in order.
        command.process_group(0).stdin(Stdio::null());
        let child = command.spawn().with_context(|| {
            format!(
                "starting {} (build every binary with `cargo build --release --workspace`, or point $HIL_BIN_DIR at them)",
                exe.display()
            )
        })?;
        Ok(Proc { name, child, ended: None })
    }

    /// Notices the process's end (reaping it with its CPU usage); true if it ended just now.
    fn poll(&mut self) -> bool {
        if self.ended.is_some() {
            return false;
        }
        let mut status = 0;
        // SAFETY: an all-zero rusage is valid; wait4 only reaps our own child.
        let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
        let pid = unsafe { libc::wait4(self.child.id() as i32, &mut status, libc::WNOHANG, &mut usage) };
        if pid <= 0 {
            return false;
        }
        let seconds = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
        let cpu_s = seconds(usage.ru_utime) + seconds(usage.ru_stime);
        self.ended = Some((std::process::ExitStatus::from_raw(status), now_ns(), cpu_s));
        true
    }

    /// Kills the process and reaps it.
    fn kill(&mut self) {
        let _ = self.child.kill();
        while !self.poll() && self.ended.is_none() {
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    fn summary(&self, start_ns: u64, run_s: f64, died: bool) -> ProcessSummary {
        let cpu_s = self.ended.map(|(_, _, cpu)| cpu);
        let (ended, ended_at_s) = match self.ended {
            Some((status, at_ns, _)) => {
                let text = match (status.code(), status.signal()) {
                    (Some(code), _) => format!("exited {code}"),
                    (None, Some(sig)) => format!("killed by signal {sig}"),
                    _ => "ended".into(),
                };
                (text, Some((at_ns as f64 - start_ns as f64) * 1e-9))
            }
            None => ("still running".into(), None),
        };
        ProcessSummary {
            name: self.name.into(),
            pid: self.child.id(),
            ended,
            ended_at_s,
            died,
            cpu_s,
            cpu_percent: cpu_s.map(|c| if run_s > 0.0 { 100.0 * c / run_s } else { 0.0 }),
        }
    }
}

/// A subscriber of hil-bench's on `channel`, with room for every sample between two polls.
fn tap<T: std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + Copy + 'static>(
    channel: &ipc::Channel<T>,
    what: &str,
) -> Result<iceoryx2::port::subscriber::Subscriber<Ipc, T, ()>> {
    channel
        .subscriber_builder()
        .buffer_size(ipc::TAP_BUFFER)
        .create()
        .map_err(|e| anyhow::anyhow!("creating the {what} tap: {e:?}"))
}

/// Where plant-proc and controller-proc are: `$HIL_BIN_DIR`, or beside this executable.
fn bin_dir() -> Result<PathBuf> {
    if let Some(dir) = std::env::var_os("HIL_BIN_DIR") {
        return Ok(PathBuf::from(dir));
    }
    let exe = std::env::current_exe().context("locating hil-bench")?;
    Ok(exe.parent().context("hil-bench has no folder")?.to_path_buf())
}

/// Runs the loop for `config.run.duration_s` (in lockstep: for that many samples).
pub fn run(
    config: &Config,
    mode: Mode,
    kind: LoopKind,
    rerun: &[recorder::Sink],
    faults: &[Fault],
) -> Result<RunOutcome> {
    // Set-up. The CAN loop needs its interface: say so before starting anything.
    if kind.on_can() {
        can_bridge::bus::Bus::open(&config.can.interface).with_context(|| {
            format!(
                "the CAN loop needs can.interface = {:?} (this kernel may have no CAN: tests/vcan-vm/run runs the loop in a VM)",
                config.can.interface
            )
        })?;
    }
    let run_id = format!("{}-{}", std::process::id(), now_ns() % 1_000_000_000_000);
    let node = ipc::node(&format!("bench-{run_id}"))?;
    // A run killed with -9 leaves its nodes' resources; remove them before creating ours.
    let cleanup = node.try_cleanup_dead_nodes();
    if cleanup.cleanups > 0 || cleanup.failed_cleanups > 0 {
        eprintln!(
            "hil-bench: removed {} dead iceoryx2 nodes of earlier runs ({} could not be removed)",
            cleanup.cleanups, cleanup.failed_cleanups
        );
    }
    let services = RunServices::new(&node, &run_id, Access::Create)?;
    let records = tap(&services.record, "record")?;
    let forces = tap(&services.force, "force")?;
    let bridge_records = tap(&services.bridge_record, "bridge record")?;
    let commands = services.command.publisher_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?;

    let run_dir = std::env::temp_dir().join(format!("hil-bench-{run_id}"));
    std::fs::create_dir_all(&run_dir).with_context(|| format!("creating {}", run_dir.display()))?;
    let config_path = run_dir.join("config.toml");
    std::fs::write(&config_path, config.to_toml_string()).context("writing the run's configuration")?;

    let bins = bin_dir()?;
    // The recorder is opened before anything starts: a viewer that cannot be reached is an error
    // now, not a hole in the traces later.
    let live = if rerun.is_empty() {
        None
    } else {
        let name = format!("run {}", if kind.on_can() { "can" } else { "sil" });
        let rec = recorder::Recorder::open(&name, rerun)?;
        rec.layout("", crate::traces::settled_window_s(config), true);
        rec.geometry(crate::traces::geometry(config));
        Some(rec)
    };
    let lockstep = mode == Mode::Lockstep;
    let processes: &[(&'static str, &[&str])] = match kind {
        LoopKind::Sil => &[("plant-proc", &[]), ("controller-proc", &[])],
        LoopKind::Can => &[("plant-proc", &["--io", "can"]), ("can-bridge", &[]), ("controller-proc", &[])],
        LoopKind::CanExternal => &[("can-bridge", &[]), ("controller-proc", &[])],
    };
    let mut procs = Vec::with_capacity(processes.len());
    for (name, extra_args) in processes {
        // Each process is handed the faults it injects itself (answers held or replaced, a lossy bus).
        let mut args: Vec<String> = extra_args.iter().map(|a| a.to_string()).collect();
        for fault in faults.iter().filter(|f| f.injected_by_target() && f.target().process() == *name) {
            args.extend(["--fault".to_string(), fault.to_string()]);
        }
        match Proc::spawn(name, &bins, &run_id, &config_path, lockstep, &args) {
            Ok(p) => procs.push(p),
            Err(e) => {
                procs.iter_mut().for_each(Proc::kill);
                let _ = std::fs::remove_dir_all(&run_dir);
                return Err(e);
            }
        }
    }
    let taps = Taps { records: &records, forces: &forces, bridge: &bridge_records, live: live.as_ref() };
    let mut actions = crate::faults::schedule(faults);
    let outcome =
        supervise(config, mode, kind, &run_id, &node, &services, &taps, &commands, &mut procs, faults, &mut actions);
    // A process still stopped by a stall fault is let go, so that it can hear STOP.
    for p in procs.iter_mut().filter(|p| p.ended.is_none()) {
        // SAFETY: a signal to our own child.
        unsafe { libc::kill(p.child.id() as i32, libc::SIGCONT) };
    }
    // Whatever happened: stop everyone, reap, remove the run folder.
    let _ = commands.send_copy(Command { kind: Command::STOP, start_ns: 0 });
    let deadline = Instant::now() + EXIT_TIMEOUT;
    for p in procs.iter_mut() {
        while !p.poll() && p.ended.is_none() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(2));
        }
        if p.ended.is_none() {
            p.kill();
        }
    }
    let _ = std::fs::remove_dir_all(&run_dir);
    let mut collected = outcome?;
    if let Some(rec) = live {
        rec.histograms(crate::traces::percentile_curves(&collected.hops));
        collected.report.rerun = rec.finish();
        for sink in collected.report.rerun.iter().filter(|s| !s.complete) {
            eprintln!("hil-bench: --rerun {}: {}", sink.sink, sink.error.as_deref().unwrap_or("incomplete"));
        }
    }
    let start_ns = collected.start_ns;
    collected.report.processes =
        procs.iter().map(|p| p.summary(start_ns, collected.run_s, collected.died == Some(p.name))).collect();
    Ok(RunOutcome {
        failed: collected.died.is_some() || collected.ended_early,
        report: collected.report,
        rows: collected.rows,
        hops: collected.hops,
        run_s: collected.run_s,
    })
}

struct Collected {
    report: RunReport,
    rows: Vec<Row>,
    hops: Vec<report::Hop>,
    start_ns: u64,
    run_s: f64,
    died: Option<&'static str>,
    /// Interrupted, broken off by a tap that failed, or short of its samples.
    ended_early: bool,
}

/// hil-bench's subscribers on the run's channels.
struct Taps<'a> {
    records: &'a iceoryx2::port::subscriber::Subscriber<Ipc, PlantRecord, ()>,
    forces: &'a iceoryx2::port::subscriber::Subscriber<Ipc, ForceMsg, ()>,
    bridge: &'a iceoryx2::port::subscriber::Subscriber<Ipc, BridgeRecord, ()>,
    /// The Rerun recorder, fed without waiting.
    live: Option<&'a recorder::Recorder>,
}

#[allow(clippy::too_many_arguments)]
fn supervise(
    config: &Config,
    mode: Mode,
    kind: LoopKind,
    run_id: &str,
    node: &Node<Ipc>,
    services: &RunServices,
    taps: &Taps,
    commands: &iceoryx2::port::publisher::Publisher<Ipc, Command, ()>,
    procs: &mut [Proc],
    faults: &[Fault],
    actions: &mut [crate::faults::Action],
) -> Result<Collected> {
    let (records, forces) = (taps.records, taps.forces);
    let epoch_offset_ns = crate::traces::epoch_offset_ns();
    let geometry = crate::traces::geometry(config);
    // Wait until every subscriber is connected: iceoryx2 drops what is sent before.
    let connected = || match kind {
        LoopKind::Sil => services.loop_connected(2, 1, true, false),
        LoopKind::Can => services.loop_connected(3, 1, true, true),
        LoopKind::CanExternal => services.loop_connected(2, 1, false, true),
    };
    let waiting_since = Instant::now();
    while !connected() {
        for p in procs.iter_mut() {
            if p.poll() {
                bail!("{} ended before connecting ({})", p.name, p.summary(0, 0.0, true).ended);
            }
        }
        if waiting_since.elapsed() > CONNECT_TIMEOUT {
            let names: Vec<&str> = procs.iter().map(|p| p.name).collect();
            bail!("{} did not connect within {CONNECT_TIMEOUT:?}", names.join(", "));
        }
        std::thread::sleep(Duration::from_millis(1));
    }

    let samples = config.samples();
    let period_ns = (config.mpc.dt_s * 1e9).round() as u64;
    let start_ns = now_ns() + 100_000_000;
    let names: Vec<&str> = procs.iter().map(|p| p.name).collect();
    eprintln!("hil-bench: run {run_id}: {} connected; sample 0 in 100 ms", names.join(", "));
    commands
        .send_copy(Command { kind: Command::START, start_ns })
        .map_err(|e| anyhow::anyhow!("sending START: {e:?}"))?;

    // Per cycle of the supervisor: drain the taps, watch the processes.
    let mut got: Vec<PlantRecord> = Vec::with_capacity(samples);
    let mut bridge: Vec<BridgeRecord> = Vec::with_capacity(if kind.on_can() { 2 * samples + 16 } else { 0 });
    // The loop is done when the plant recorded every sample (or, with a real drive, when the
    // bridge published every state).
    let mut states_published = 0usize;
    let mut answers: Vec<Option<ForceMsg>> = vec![None; samples];
    let mut died = None;
    let mut interrupted = false;
    let mut safe_since: Option<Instant> = None;
    let after_death = match kind {
        LoopKind::Sil => Duration::ZERO,
        LoopKind::Can | LoopKind::CanExternal => {
            Duration::from_secs_f64(config.can.watchdog_timeout_s.max(config.can.force_timeout_s))
        }
    };
    let poll = Duration::from_micros(((period_ns / 4) / 1000).clamp(100, 1000));
    let mut broken: Option<String> = None;
    loop {
        // A tap that cannot receive (a publisher it cannot connect to) ends the run like a death:
        // safe state, then the report of what was measured so far.
        let drained = drain(records, "plant record", |r| {
            got.push(*r);
            if let Some(live) = taps.live {
                live.offer(&crate::traces::live_sample(r, config, epoch_offset_ns), geometry);
            }
        })
        .and_then(|()| {
            drain(forces, "force", |f| {
                if let Some(slot) = answers.get_mut(f.seq as usize) {
                    *slot = Some(*f);
                }
            })
        })
        .and_then(|()| {
            drain(taps.bridge, "bridge record", |b| {
                states_published += usize::from(b.kind == BridgeRecord::STATE);
                bridge.push(*b);
            })
        });
        if let Err(why) = drained {
            eprintln!("hil-bench: {why}; safe state, ending the run and reporting what was measured");
            let _ = commands.send_copy(Command { kind: Command::SAFE, start_ns: 0 });
            broken = Some(why);
            break;
        }
        let recorded = if kind == LoopKind::CanExternal { states_published } else { got.len() };
        if recorded >= samples {
            break;
        }
        // Injected faults: the signals that are due.
        let now = now_ns();
        for action in actions.iter_mut().filter(|a| a.sent_ns == 0 && now >= start_ns + a.after_ns) {
            if let Some(p) = procs.iter().find(|p| p.name == action.process && p.ended.is_none()) {
                // SAFETY: a signal to our own child, which has not been reaped.
                unsafe { libc::kill(p.child.id() as i32, action.signal) };
                action.sent_ns = now_ns();
            } else {
                action.sent_ns = u64::MAX;
            }
        }
        if died.is_none() {
            for p in procs.iter_mut() {
                if p.poll() {
                    died = Some(p.name);
                    let how = p.summary(start_ns, 0.0, true).ended;
                    eprintln!("hil-bench: {} ended during the run ({how}); safe state", p.name);
                    let _ = commands.send_copy(Command { kind: Command::SAFE, start_ns: 0 });
                    safe_since = Some(Instant::now());
                }
            }
        }
        // After a death, keep recording a few periods of the safe state, then end. On CAN the
        // drive's own watchdog may be what makes it safe (a dead bridge): record past it.
        if let Some(since) = safe_since
            && since.elapsed() > Duration::from_nanos(3 * period_ns).max(Duration::from_millis(20)) + after_death
        {
            break;
        }
        if node.wait(poll).is_err() {
            interrupted = true;
            eprintln!("hil-bench: interrupted; stopping the run and reporting what was measured");
            break;
        }
        if mode == Mode::RealTime && now_ns() > start_ns + samples as u64 * period_ns + 2_000_000_000 {
            eprintln!("hil-bench: the plant stopped reporting; ending the run");
            break;
        }
    }
    let end_ns = now_ns();
    got.sort_by_key(|r| r.seq);
    if kind.on_can() {
        // The bridge's final counters come as it exits (after STOP); wait briefly for them.
        let _ = commands.send_copy(Command { kind: Command::STOP, start_ns: 0 });
        let until = Instant::now() + Duration::from_millis(500);
        while !bridge.iter().any(|b| b.kind == BridgeRecord::EVENT_EXIT) && Instant::now() < until {
            if let Err(why) = drain(taps.bridge, "bridge record", |b| bridge.push(*b)) {
                broken.get_or_insert(why);
                break;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        if kind == LoopKind::CanExternal {
            // A real drive streams on: what came after the last planned sample is not the run's.
            let beyond = |b: &BridgeRecord| {
                matches!(b.kind, BridgeRecord::STATE | BridgeRecord::TORQUE)
                    && b.seq >= samples as u64
                    && b.seq != u64::MAX
            };
            bridge.retain(|b| !beyond(b));
            got = records_from_bridge(&bridge, &answers, config);
        }
        attach_forces(&mut got, &bridge, &answers);
    }
    let rows =
        got.iter().map(|r| Row { t_s: r.seq as f64 * config.mpc.dt_s, state: r.state, force_n: r.force_n }).collect();
    let mut hops = report::hops_from_records(&got, kind.on_can());
    if kind.on_can() {
        hops.extend(report::can_hops(&got, &bridge));
    }
    if kind == LoopKind::CanExternal {
        // The drive's side of the bus is not observed: only the bridge's and controller's hops.
        hops.retain(|h| {
            !matches!(
                h.name,
                "plant_wakeup_lateness" | "can_encoder_to_bridge" | "can_frame_to_drive" | "can_drive_read"
            )
        });
    }
    let mut mpc_paths = [0u64; 3];
    for r in got.iter().filter(|r| r.missed == 0) {
        mpc_paths[(r.force.path as usize).min(2)] += 1;
    }
    let outcome = match (died, interrupted) {
        (Some(name), _) => format!("{name} died"),
        (None, _) if broken.is_some() => format!("failed: {}", broken.as_deref().unwrap_or_default()),
        (None, true) => "interrupted".into(),
        (None, false) if got.len() >= samples => "completed".into(),
        _ => "incomplete".into(),
    };
    for action in actions.iter_mut().filter(|a| a.sent_ns == u64::MAX) {
        action.sent_ns = 0;
    }
    let safety = crate::faults::safety_summary(config, &got, &bridge, start_ns);
    let fault_reports = crate::faults::reports(faults, actions, config, &got, &bridge, &safety, start_ns);
    let report = RunReport {
        mode: match (mode, kind) {
            (Mode::RealTime, LoopKind::Sil) => "real-time".into(),
            (Mode::Lockstep, LoopKind::Sil) => "lockstep".into(),
            (Mode::RealTime, LoopKind::Can) => format!("real-time, CAN on {}", config.can.interface),
            (Mode::Lockstep, LoopKind::Can) => format!("lockstep, CAN on {}", config.can.interface),
            (_, LoopKind::CanExternal) => format!("real-time, CAN on {}, external drive", config.can.interface),
        },
        samples_planned: samples as u64,
        samples_recorded: got.len() as u64,
        outcome,
        hops: hops.iter().map(report::summarize).collect(),
        deadline: report::deadline_summary(&got, &answers, config.run.deadline_us),
        processes: Vec::new(),
        mpc_paths,
        rerun: Vec::new(),
        faults: fault_reports,
        safety,
        soak: None,
        can: kind.on_can().then(|| report::CanSummary::new(&config.can.interface, &bridge, &got, start_ns)),
        config: config.clone(),
    };
    Ok(Collected {
        report,
        rows,
        hops,
        start_ns,
        run_s: (end_ns.saturating_sub(start_ns)) as f64 * 1e-9,
        died,
        ended_early: interrupted || broken.is_some() || (died.is_none() && got.len() < samples),
    })
}

/// Takes every sample waiting on `tap`; an error names the tap.
fn drain<T: std::fmt::Debug + iceoryx2::prelude::ZeroCopySend>(
    tap: &iceoryx2::port::subscriber::Subscriber<Ipc, T, ()>,
    what: &str,
    mut take: impl FnMut(&T),
) -> Result<(), String> {
    loop {
        match tap.receive() {
            Ok(Some(sample)) => take(&sample),
            Ok(None) => return Ok(()),
            Err(e) => return Err(format!("receiving from the {what} service failed: {e:?}")),
        }
    }
}

/// With a real drive there are no plant records: the bridge's states stand in for them. A
/// sample is "taken" when its first encoder frame reached the bridge and "applied" when its
/// torque frame was written to the bus, the last point this host sees.
fn records_from_bridge(bridge: &[BridgeRecord], answers: &[Option<ForceMsg>], config: &Config) -> Vec<PlantRecord> {
    let deadline_ns = (config.run.deadline_us * 1e3) as u64;
    let mut torque_of: Vec<Option<&BridgeRecord>> = vec![None; answers.len()];
    for t in bridge.iter().filter(|b| b.kind == BridgeRecord::TORQUE) {
        if let Some(slot) = torque_of.get_mut(t.seq as usize)
            && slot.is_none()
        {
            *slot = Some(t);
        }
    }
    let mut force_n = 0.0;
    let mut records: Vec<PlantRecord> = Vec::new();
    for s in bridge.iter().filter(|b| b.kind == BridgeRecord::STATE && (b.seq as usize) < answers.len()) {
        let torque = torque_of[s.seq as usize].filter(|t| t.to_ns <= s.from_ns + deadline_ns);
        if let Some(t) = torque {
            force_n = t.torque_nm / config.can.pulley_radius_m;
        }
        records.push(PlantRecord {
            seq: s.seq,
            scheduled_ns: s.from_ns,
            woke_ns: s.from_ns,
            state: s.state,
            force_n,
            applied_ns: torque.map_or(0, |t| t.to_ns),
            missed: u32::from(torque.is_none()),
            torque_frame_index: torque.map_or(0, |t| t.torque_frame_index),
            ..PlantRecord::default()
        });
    }
    records
}

/// CAN loop: the drive knows only the torque frame it applied; the bridge's records say which
/// force that frame carried, and the force tap holds the controller's message for it.
fn attach_forces(records: &mut [PlantRecord], bridge: &[BridgeRecord], answers: &[Option<ForceMsg>]) {
    let mut seq_of_frame: Vec<u64> = Vec::new();
    for b in bridge.iter().filter(|b| b.kind == BridgeRecord::TORQUE) {
        let index = b.torque_frame_index as usize;
        if seq_of_frame.len() <= index {
            seq_of_frame.resize(index + 1, u64::MAX);
        }
        seq_of_frame[index] = b.seq;
    }
    for r in records.iter_mut().filter(|r| r.torque_frame_index > 0) {
        let seq = seq_of_frame.get(r.torque_frame_index as usize).copied().unwrap_or(u64::MAX);
        if let Some(Some(f)) = answers.get(seq as usize) {
            r.force = *f;
        }
    }
}
