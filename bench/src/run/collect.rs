//! What the taps take off the run's channels, turned into the run's results as it comes, in
//! memory that does not grow with the run: each record is held back for a short window (its
//! answer and its torque frame may come after it), then fed to the online figures (hops,
//! deadline, safety, faults, the bus, the trajectory) and to the CSV's writer, and dropped.

use super::ring::Ring;
use super::supervise::Supervised;
use crate::csv::{self, Row};
use crate::faults::Action;
use crate::loops::{LoopKind, Mode};
use crate::report::{self, RunReport};
use crate::trajectory::TrajectoryStats;
use hil_core::Config;
use hil_core::fault::Fault;
use hil_core::messages::{BridgeRecord, ForceMsg, LinkRecord, PlantRecord};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};

/// Where a run writes as it goes.
#[derive(Clone, Copy, Default)]
pub struct Outputs<'a> {
    pub csv: Option<&'a Path>,
    /// `<stem>.<hop>.hlog` for each hop (the report's file without its extension).
    pub hlog_stem: Option<&'a Path>,
    /// The timing records (crate::timing::path_for).
    pub timing: Option<&'a Path>,
}

/// Samples after a fall kept with run.stop_on_fall, the safe state's first moments.
pub const SAMPLES_AFTER_FALL: u64 = 3;

/// How long a record waits for its answer and its torque frame before it is counted, s; an
/// answer later than that counts as none.
const HOLD_S: f64 = 2.0;

/// The run's figures so far, and the records still held back.
pub struct Collector<'a> {
    config: &'a Config,
    kind: LoopKind,
    start_ns: u64,
    pub(super) samples: u64,
    hold: usize,
    /// Plant records (with a real drive: the bridge's states) not counted yet, oldest first.
    held: VecDeque<PlantRecord>,
    held_states: VecDeque<BridgeRecord>,
    answers: Ring<ForceMsg>,
    /// Answers to a seq already answered (the first is kept).
    duplicate_answers: u64,
    torques_by_frame: Ring<BridgeRecord>,
    torques_by_seq: Ring<BridgeRecord>,
    /// With a real drive, the force applied since the last torque frame in time, N.
    real_drive_force_n: f64,
    /// With run.stop_on_fall: the sample at which the pendulum fell.
    pub(super) fell_seq: Option<u64>,
    /// CAN loop with run.force_timeout_fails: the sample at which can-bridge's force timeout
    /// latched zero torque; the run's figures stop there.
    bridge_off_seq: Option<u64>,
    /// Plant records taken (those after a fall's last one included) and states published.
    pub plant_records: u64,
    /// Plant records that came after the loop had ended, tallied and not counted.
    plant_records_after_loop: u64,
    /// The plant's last record: how its loop ended, and how many records it sent.
    plant_exit: Option<PlantRecord>,
    pub states_published: u64,
    trajectory: TrajectoryStats,
    hops: report::HopSet,
    deadline: report::DeadlineStats,
    safety: report::SafetyStats,
    faults: report::FaultStats,
    can: report::CanStats,
    /// A controller on another computer: the link's figures.
    remote: Option<report::RemoteStats>,
    paths: report::PathCounter,
    csv: Option<csv::Stream>,
    /// The timing records beside the CSV (crate::timing).
    timing: Option<csv::Stream<crate::timing::TimingRow>>,
}

impl<'a> Collector<'a> {
    /// The figures of a run of `config` whose sample 0 is at `start_ns`, writing `outputs` as it
    /// goes (a file that cannot be opened is an error now).
    pub fn new(
        config: &'a Config,
        kind: LoopKind,
        faults: &[Fault],
        start_ns: u64,
        outputs: Outputs,
    ) -> anyhow::Result<Collector<'a>> {
        let period_s = config.mpc.dt_s;
        let hold = ((HOLD_S / period_s).ceil() as usize).clamp(64, 32_768);
        let clock = report::IntervalClock { start_ns, interval_ns: (config.run.hlog_interval_s * 1e9).round() as u64 };
        let remote = config.controller.kind == hil_core::ControllerKind::Remote;
        let mut hops = report::HopSet::new(
            kind.on_can(),
            kind == LoopKind::CanExternal,
            kind == LoopKind::CanBoard,
            remote,
            clock,
        );
        if let Some(stem) = outputs.hlog_stem {
            hops.open_logs(stem)?;
        }
        let csv = outputs.csv.map(csv::Stream::open).transpose()?;
        let timing = outputs.timing.map(csv::Stream::open).transpose()?;
        let ring = 2 * hold + 64;
        Ok(Collector {
            config,
            kind,
            start_ns,
            samples: config.samples() as u64,
            hold,
            held: VecDeque::with_capacity(hold + 1),
            held_states: VecDeque::new(),
            answers: Ring::new(ring),
            duplicate_answers: 0,
            torques_by_frame: Ring::new(if kind.on_can() { ring } else { 1 }),
            torques_by_seq: Ring::new(if kind == LoopKind::CanExternal { ring } else { 1 }),
            real_drive_force_n: 0.0,
            fell_seq: None,
            bridge_off_seq: None,
            plant_records: 0,
            plant_records_after_loop: 0,
            plant_exit: None,
            states_published: 0,
            trajectory: TrajectoryStats::new(config),
            hops,
            deadline: report::DeadlineStats::new(config.run.deadline_us),
            safety: report::SafetyStats::new(config, start_ns),
            faults: report::FaultStats::new(config, faults, kind.on_can()),
            can: report::CanStats::new(start_ns, kind == LoopKind::CanBoard),
            remote: remote.then(|| report::RemoteStats::new(&config.remote.listen)),
            paths: report::PathCounter::default(),
            csv,
            timing,
        })
    }

    /// A plant record off the tap. Returns true when it is the pendulum's fall (run.stop_on_fall):
    /// the run then ends [`SAMPLES_AFTER_FALL`] samples later, the same records every time
    /// however late hil-bench saw it.
    pub fn plant(&mut self, r: &PlantRecord) -> bool {
        if r.is_exit() {
            self.plant_exit = Some(*r);
            return false;
        }
        // After the run's end (a fall's last samples kept, the bridge's actuator off): tallied
        // as after the end, in no figure.
        if self.fell_seq.is_some_and(|seq| r.seq > seq + SAMPLES_AFTER_FALL)
            || self.bridge_off_seq.is_some_and(|seq| r.seq > seq)
        {
            self.plant_records_after_loop += 1;
            return false;
        }
        self.plant_records += 1;
        let run = &self.config.run;
        let fell = run.stop_on_fall && self.fell_seq.is_none() && r.state[2].abs() > run.fall_angle_rad;
        if fell {
            self.fell_seq = Some(r.seq);
        }
        self.held.push_back(*r);
        while self.held.len() > self.hold {
            self.count_oldest();
        }
        fell
    }

    /// A plant record that came after the loop ended: only tallied (the run's figures stop where
    /// its loop did), so that the plant's last record can say whether any was lost.
    pub fn plant_after_loop(&mut self, r: &PlantRecord) {
        if r.is_exit() {
            self.plant_exit = Some(*r);
        } else {
            self.plant_records_after_loop += 1;
        }
    }

    /// A lockstep run: the figures that need a schedule (the plant's wake-up lateness) are not kept.
    pub fn lockstep(&mut self) {
        self.hops.unpaced();
    }

    /// The plant's last record, once it came: everything the plant sent came before it.
    pub fn plant_exit(&self) -> Option<&PlantRecord> {
        self.plant_exit.as_ref()
    }

    /// The plant's records that never reached hil-bench, by its last record's count (None until
    /// that record came).
    pub fn plant_records_lost(&self) -> Option<u64> {
        self.plant_exit.map(|e| e.seq.saturating_sub(self.plant_records + self.plant_records_after_loop))
    }

    /// An answer off the force tap (one for a sample beyond the run is not kept); of two to one
    /// seq the first is kept, as the plant applies it, and the second counted.
    pub fn answer(&mut self, f: &ForceMsg) {
        match self.answers.get(f.seq) {
            _ if f.seq >= self.samples => {}
            Some(_) => self.duplicate_answers += 1,
            None => self.answers.insert(f.seq, *f),
        }
    }

    /// One of can-bridge's records.
    pub fn bridge(&mut self, b: &BridgeRecord) {
        // A real drive streams on: what came after the last planned sample is not the run's.
        let beyond =
            matches!(b.kind, BridgeRecord::STATE | BridgeRecord::TORQUE) && b.seq >= self.samples && b.seq != u64::MAX;
        if self.kind == LoopKind::CanExternal && beyond {
            return;
        }
        if b.kind == BridgeRecord::EVENT_FORCE_TIMEOUT && self.config.run.force_timeout_fails {
            self.bridge_off_seq.get_or_insert(b.seq);
        }
        self.can.bridge(b);
        self.safety.bridge(b);
        self.faults.torque(b);
        match b.kind {
            BridgeRecord::TORQUE => {
                self.hops.torque(b);
                self.torques_by_frame.insert(b.torque_frame_index, *b);
                if self.kind == LoopKind::CanExternal {
                    self.torques_by_seq.insert_first(b.seq, *b);
                }
            }
            BridgeRecord::STATE => {
                self.states_published += 1;
                if self.kind == LoopKind::CanExternal && b.seq < self.samples {
                    self.held_states.push_back(*b);
                    while self.held_states.len() > self.hold {
                        self.count_oldest_state();
                    }
                }
            }
            _ => {}
        }
    }

    /// One of remote-link's records.
    pub fn link(&mut self, l: &LinkRecord) {
        let timed = if l.seq < self.samples { self.hops.link(l) } else { None };
        if let Some(remote) = &mut self.remote {
            remote.link(l, timed);
        }
    }

    /// remote-link's exit record (its final counters) has come.
    pub fn link_exited(&self) -> bool {
        self.remote.as_ref().is_none_or(|r| r.exited)
    }

    /// Samples done: recorded by the plant (or, with a real drive, published by the bridge).
    pub fn recorded(&self) -> u64 {
        if self.kind == LoopKind::CanExternal { self.states_published } else { self.plant_records }
    }

    /// The sample at which can-bridge's force timeout latched zero torque, when that ends the
    /// run (run.force_timeout_fails).
    pub fn bridge_off_seq(&self) -> Option<u64> {
        self.bridge_off_seq
    }

    fn bridge_actuator_off(&self) -> bool {
        self.bridge_off_seq.is_some()
    }

    /// can-bridge's exit record (its final counters) has come.
    pub fn bridge_exited(&self) -> bool {
        self.can.exited()
    }

    fn count_oldest(&mut self) {
        if let Some(r) = self.held.pop_front() {
            self.count(r);
        }
    }

    /// With a real drive there are no plant records: the bridge's states stand in for them. A
    /// sample is "taken" when its first encoder frame reached the bridge and "applied" when its
    /// torque frame was written to the bus, the last point this host sees.
    fn count_oldest_state(&mut self) {
        let Some(s) = self.held_states.pop_front() else {
            return;
        };
        let deadline_ns = (self.config.run.deadline_us * 1e3) as u64;
        let torque = self.torques_by_seq.get(s.seq).copied().filter(|t| t.to_ns <= s.from_ns + deadline_ns);
        if let Some(t) = torque {
            self.real_drive_force_n = t.torque_nm / self.config.can.pulley_radius_m;
        }
        self.count(PlantRecord {
            seq: s.seq,
            scheduled_ns: s.from_ns,
            woke_ns: s.from_ns,
            state: s.state,
            force_n: self.real_drive_force_n,
            applied_ns: torque.map_or(0, |t| t.to_ns),
            missed: u32::from(torque.is_none()),
            torque_frame_index: torque.map_or(0, |t| t.torque_frame_index),
            ..PlantRecord::default()
        });
    }

    /// One sample into every figure, and its row into the CSV.
    fn count(&mut self, mut r: PlantRecord) {
        // CAN loop: the drive knows only the torque frame it applied; the bridge's record says
        // which sample's force that frame carried, and the force tap holds the answer.
        let torque = if self.kind.on_can() && r.torque_frame_index > 0 {
            self.torques_by_frame.get(r.torque_frame_index).copied()
        } else {
            None
        };
        if let Some(f) = torque.and_then(|t| self.answers.get(t.seq)) {
            r.force = *f;
        }
        self.hops.record(&r, torque.as_ref());
        self.hops.answer(&r, self.answers.get(r.seq));
        self.deadline.push(&r, self.answers.get(r.seq));
        self.safety.record(&r);
        self.faults.record(&r, self.answers.get(r.seq));
        self.can.record(&r);
        if r.missed == 0 && r.force.sent_ns != 0 {
            self.paths.count(r.force.path);
        }
        let row = Row { t_s: r.seq as f64 * self.config.mpc.dt_s, state: r.state, force_n: r.force_n };
        self.trajectory.push(&row);
        if let Some(csv) = &mut self.csv {
            csv.push(row);
        }
        if let Some(timing) = &mut self.timing {
            timing.push(crate::timing::TimingRow::of(&r, self.answers.get(r.seq), self.start_ns));
        }
    }

    /// Counts what is still held, closes the .hlog files and the CSV (under their names).
    fn flush(&mut self) -> anyhow::Result<Vec<PathBuf>> {
        while !self.held.is_empty() {
            self.count_oldest();
        }
        while !self.held_states.is_empty() {
            self.count_oldest_state();
        }
        let written = self.hops.finish_logs(self.trajectory.rows(), self.config.mpc.dt_s);
        let csv = self.csv.take().map(csv::Stream::finish).transpose();
        let timing = self.timing.take().map(csv::Stream::finish).transpose();
        let written = written?;
        csv?;
        timing?;
        Ok(written)
    }
}

/// A run's results before the processes' summaries are added.
pub struct Collected {
    pub report: RunReport,
    pub hops: Vec<report::Hop>,
    pub start_ns: u64,
    pub run_s: f64,
    pub died: Option<&'static str>,
    /// Interrupted, broken off by a tap that failed, or short of its samples.
    pub ended_early: bool,
    /// Writing the CSV or a .hlog file failed.
    pub write_error: Option<anyhow::Error>,
}

/// The results of a supervised run.
pub fn collect(
    config: &Config,
    mode: Mode,
    kind: LoopKind,
    supervised: Supervised,
    faults: &[Fault],
    actions: &mut [Action],
    controller_cmd: Option<&str>,
) -> Collected {
    let Supervised { mut collector, end_ns, died, interrupted, broken, not_started, unsent_answers } = supervised;
    let write_error = collector.flush().err();
    let fell_seq = collector.fell_seq;
    let controller_name = match controller_cmd {
        Some(cmd) => format!("the controller `{cmd}`"),
        None => "controller-proc".into(),
    };
    let samples = config.samples() as u64;
    let recorded = collector.trajectory.rows();
    let lost = collector.plant_records_lost();
    let actuator_off = collector.plant_exit.is_some_and(|e| e.kind == PlantRecord::EXIT_ACTUATOR_OFF)
        || collector.bridge_actuator_off();
    let outcome = match (died, interrupted) {
        (Some("controller-proc"), _) if controller_cmd.is_some() => {
            format!("the controller `{}` died", controller_cmd.unwrap_or_default())
        }
        (Some("remote-link"), _) if collector.remote.as_ref().is_some_and(|r| r.summary.target_left) => {
            "the remote target left the run (remote-link ended)".into()
        }
        (Some(name), _) => format!("{name} died"),
        (None, _) if not_started.is_some() => format!("not started: {}", not_started.as_deref().unwrap_or_default()),
        (None, _) if broken.is_some() => format!("failed: {}", broken.as_deref().unwrap_or_default()),
        (None, Some(_)) => "interrupted".into(),
        (None, None) if unsent_answers.0 > 0 => {
            let (seq, at) = unsent_answers.1.unwrap_or_default();
            format!(
                "failed: {controller_name} answered seq {seq} at sample {at}, a sample never sent ({} such answers; \
                 docs/protocol.md, answers)",
                unsent_answers.0
            )
        }
        (None, None) if fell_seq.is_some() => format!(
            "stopped: the pendulum fell at {:.3} s (run.stop_on_fall)",
            fell_seq.unwrap_or_default() as f64 * config.mpc.dt_s
        ),
        (None, None) if lost.is_some_and(|n| n > 0) => {
            let exit = collector.plant_exit.unwrap_or_default();
            format!(
                "incomplete: plant-proc's loop ended normally ({}, {} records sent), but {} of its {} records never \
                 reached hil-bench",
                PlantRecord::exit_name(exit.kind),
                exit.seq,
                lost.unwrap_or_default(),
                exit.seq
            )
        }
        // The force timeout latched zero force and run.force_timeout_fails ended the loop there.
        (None, None) if actuator_off => "actuator off".into(),
        (None, None) if recorded >= samples => "completed".into(),
        _ => "incomplete".into(),
    };
    // A signal never sent (its process was gone) is reported as not sent.
    for action in actions.iter_mut().filter(|a| a.sent_ns == u64::MAX) {
        action.sent_ns = 0;
    }
    let c = &collector;
    let safety = c.safety.finish();
    let facts = report::RunFacts {
        config,
        lockstep: mode == Mode::Lockstep,
        board: kind == LoopKind::CanBoard,
        safety: &safety,
        bus: c.can.counters,
        start_ns: c.start_ns,
    };
    let fault_reports = c.faults.finish(faults, actions, &facts);
    let controller = report::ControllerSummary::of(config, controller_cmd, &c.paths);
    let mut head = report::ReportHead::of(mode_name(mode, kind, config), config, &c.trajectory, outcome, controller);
    head.interruption = interrupted.map(|phase| report::Interruption::now(phase.name()));
    head.plant_records_sent = collector.plant_exit.map(|e| e.seq);
    head.plant_records_lost = lost;
    head.plant_records_after_end = collector.plant_exit.map(|_| collector.plant_records_after_loop);
    let hops = std::mem::take(&mut collector.hops.hops);
    let deadline = report::DeadlineSummary {
        answers_for_unsent_samples: unsent_answers.0,
        duplicate_answers: collector.duplicate_answers,
        ..std::mem::replace(&mut collector.deadline, report::DeadlineStats::new(0.0)).finish()
    };
    head.say_whose_hold(deadline.misses);
    let report = RunReport {
        head,
        hops: hops.iter().map(report::summarize).collect(),
        deadline,
        processes: Vec::new(),
        rerun: Vec::new(),
        faults: fault_reports,
        safety,
        soak: None,
        host_floor: None,
        can: kind.on_can().then(|| collector.can.finish(&config.can.interface)),
        remote: collector.remote.take().map(|r| r.summary),
        records: report::Records::default(),
        config: config.clone(),
    };
    Collected {
        ended_early: interrupted.is_some()
            || unsent_answers.0 > 0
            || broken.is_some()
            || not_started.is_some()
            || actuator_off
            || lost.is_some_and(|n| n > 0)
            || (died.is_none() && fell_seq.is_none() && recorded < samples),
        report,
        hops,
        start_ns: collector.start_ns,
        run_s: (end_ns.saturating_sub(collector.start_ns)) as f64 * 1e-9,
        died,
        write_error,
    }
}

/// The run's loop and mode, in words.
fn mode_name(mode: Mode, kind: LoopKind, config: &Config) -> String {
    match (mode, kind) {
        (Mode::RealTime, LoopKind::Sil) => "real-time".into(),
        (Mode::Lockstep, LoopKind::Sil) => "lockstep".into(),
        (Mode::RealTime, LoopKind::Can) => format!("real-time, CAN on {}", config.can.interface),
        (Mode::Lockstep, LoopKind::Can) => format!("lockstep, CAN on {}", config.can.interface),
        (_, LoopKind::CanExternal) => format!("real-time, CAN on {}, external drive", config.can.interface),
        (Mode::RealTime, LoopKind::CanBoard) => {
            format!("real-time, CAN on {}, controller on the bus", config.can.interface)
        }
        (Mode::Lockstep, LoopKind::CanBoard) => {
            format!("lockstep, CAN on {}, controller on the bus", config.can.interface)
        }
    }
}
