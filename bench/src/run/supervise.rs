//! Supervising a run: wait until every process is connected, send START, then until the last
//! sample drain hil-bench's taps, send the faults' signals when they are due and watch for a
//! process that dies (then command the safe state and record a few more periods).

use super::collect::{Collector, Outputs};
use super::process::Proc;
use super::taps::{Taps, drain, drain_up_to};
use crate::faults::Action;
use crate::loops::{LoopKind, Mode};
use anyhow::Result;
use hil_core::Config;
use hil_core::ipc::RunServices;
use hil_core::messages::{Command, PlantRecord};
use hil_core::rt::now_ns;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::Node;
use iceoryx2::service::ipc::Service as Ipc;
use std::time::{Duration, Instant};

/// What the run's supervisor is given.
pub struct Run<'a> {
    pub config: &'a Config,
    pub mode: Mode,
    pub kind: LoopKind,
    pub run_id: &'a str,
    pub node: &'a Node<Ipc>,
    pub services: &'a RunServices,
    pub taps: &'a Taps,
    pub commands: &'a Publisher<Ipc, Command, ()>,
    /// The controller as the messages name it: "controller-proc", or "the controller `CMD`".
    pub controller: &'a str,
    pub faults: &'a [hil_core::fault::Fault],
    /// Where the CSV and the .hlog files are written as the run goes.
    pub outputs: Outputs<'a>,
    /// With the controller on the bus: hil-bench's socket on it, open before anything started,
    /// on which the board's engaging of the drive is awaited.
    pub board_bus: Option<&'a can_bridge::bus::Bus>,
}

/// How the supervised part of a run went, and what it collected.
pub struct Supervised<'a> {
    /// The run's figures, and what is still held back.
    pub collector: Collector<'a>,
    pub end_ns: u64,
    /// The process that died during the run.
    pub died: Option<&'static str>,
    /// Ctrl-C or SIGTERM, and the phase it came in.
    pub interrupted: Option<Phase>,
    /// A tap that failed, in words.
    pub broken: Option<String>,
    /// Why the loop never started (a controller that never connected, a process dead at start).
    pub not_started: Option<String>,
    /// Answers for samples never sent, and the first of them: (its seq, the sample the plant
    /// was at).
    pub unsent_answers: (u64, Option<(u64, u64)>),
}

/// Where in a run a signal stopped it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Waiting for the processes (or an external controller) to connect.
    Connecting,
    /// Between START and the last sample.
    Running,
}

impl Phase {
    pub fn name(self) -> &'static str {
        match self {
            Phase::Connecting => "while waiting for the processes to connect",
            Phase::Running => "during the run",
        }
    }
}

/// Connects, starts and supervises the run until its last sample (or a death, an interrupt, a
/// failed tap); `actions` get the times their signals were sent.
pub fn supervise<'a>(run: &Run<'a>, procs: &mut [Proc], actions: &mut [Action]) -> Result<Supervised<'a>> {
    let ready = |procs: &mut [Proc]| match run.board_bus {
        Some(bus) => super::board::wait_for_board(run, bus, procs),
        None => super::rehearse::rehearse(run, procs),
    };
    let started = super::connect::wait_until_connected(run, procs)
        .and_then(|connected| Ok(connected && ready(procs)?))
        .and_then(|ready| {
            if !ready {
                return Ok(None);
            }
            procs.iter_mut().for_each(Proc::find_program);
            run.taps.connect()?;
            super::connect::send_start(run, procs).map(Some)
        });
    let start_ns = match started {
        Ok(Some(start_ns)) => start_ns,
        // Interrupted before the loop, or it could not start (a controller that never connected,
        // a process dead at start): no safe state needed; the report says why, its CSV empty.
        not_started => {
            let mut collector = Collector::new(run.config, run.kind, run.faults, now_ns(), run.outputs)?;
            // What the link counted while no target joined (wrong tokens, refused joins).
            let _ = run.taps.connect().map(|()| drain(&run.taps.link, "link record", |l| collector.link(l)));
            let not_started = not_started.err().map(|e| format!("{e:#}"));
            return Ok(Supervised {
                collector,
                end_ns: 0,
                died: None,
                interrupted: not_started.is_none().then_some(Phase::Connecting),
                broken: None,
                not_started,
                unsent_answers: (0, None),
            });
        }
    };
    let samples = run.config.samples() as u64;
    let mut records = Collector::new(run.config, run.kind, run.faults, start_ns, run.outputs)?;
    if run.mode == Mode::Lockstep {
        records.lockstep();
    }
    let progress = crate::progress::bar(samples, "samples");
    progress.set_message("run");
    let mut watch = Watch::new(run, start_ns);
    let lockstep_timeout = Duration::from_secs_f64(run.config.run.lockstep_timeout_s);
    let mut broken = None;
    let mut interrupted = None;
    loop {
        // A tap that cannot receive (a publisher it cannot connect to) ends the run like a death:
        // safe state, then the report of what was measured so far.
        if let Err(why) = watch.drain(run, &mut records) {
            eprintln!("hil-bench: {why}; safe state, ending the run and reporting what was measured");
            let _ = run.commands.send_copy(Command { kind: Command::SAFE, start_ns: 0 });
            broken = Some(why);
            break;
        }
        // The plant's last record after its last sample: nothing more will come (a record
        // lost on the way is counted as lost, not awaited).
        if records.recorded() >= samples || records.plant_exit().is_some_and(|e| e.waits_for_stop()) {
            break;
        }
        // Lockstep has no deadline: a controller that stops answering (or answers another seq)
        // would hang the run; it fails instead, naming the sample and what came.
        if run.mode == Mode::Lockstep && broken.is_none() && watch.progress_at.elapsed() > lockstep_timeout {
            let why = watch.lockstep_stall(run);
            eprintln!("hil-bench: {why}; safe state, ending the run and reporting what was measured");
            // The safe state is recorded for a few periods, as after a death, and at least one
            // sample of it (a loaded machine's plant may take longer than those periods).
            let _ = run.commands.send_copy(Command { kind: Command::SAFE, start_ns: 0 });
            watch.safe_since.get_or_insert_with(Instant::now);
            watch.await_safe_record = true;
            broken = Some(why);
        }
        if watch.fall_recorded() {
            break;
        }
        // can-bridge's force timeout latched zero torque (run.force_timeout_fails): the run ends
        // at that sample, once it is recorded.
        if records.bridge_off_seq().is_some_and(|seq| records.recorded() > seq) {
            eprintln!("hil-bench: can-bridge's force timeout latched zero torque; ending the run (actuator off)");
            break;
        }
        resend_start_until_recorded(run, &mut watch, &records, start_ns);
        send_due_signals(run, actions, procs, start_ns);
        if let Err(why) = watch.notice_death(run, procs, &mut records, start_ns) {
            broken.get_or_insert(why);
        }
        if watch.memory_read_at.elapsed() >= Duration::from_secs(1) {
            watch.memory_read_at = Instant::now();
            procs.iter_mut().for_each(Proc::note_memory);
            progress.set_position(records.recorded());
        }
        if watch.safe_state_recorded() {
            break;
        }
        let _ = run.node.wait(watch.poll);
        // Ctrl-C or SIGTERM: the safe state first, recorded for a few periods as after a death.
        if crate::interrupt::requested() && interrupted.is_none() {
            interrupted = Some(Phase::Running);
            eprintln!(
                "hil-bench: {}; safe state, then stopping the run and reporting what was measured",
                crate::interrupt::signal_name().unwrap_or("interrupted")
            );
            let _ = run.commands.send_copy(Command { kind: Command::SAFE, start_ns: 0 });
            watch.safe_since.get_or_insert_with(Instant::now);
            watch.await_safe_record = true;
        }
        if run.mode == Mode::RealTime && now_ns() > start_ns + samples * watch.period_ns + 2_000_000_000 {
            eprintln!("hil-bench: the plant stopped reporting; ending the run");
            break;
        }
    }
    let end_ns = now_ns();
    // A process that ended before the loop did died during the run, even when a starved bench
    // saw the loop's end first (a controller that exits, then the force timeout's actuator off).
    if interrupted.is_none()
        && let Err(why) = watch.notice_death(run, procs, &mut records, start_ns)
    {
        broken.get_or_insert(why);
    }
    progress.finish_and_clear();
    procs.iter_mut().for_each(Proc::note_memory);
    let ended = (interrupted.is_some(), watch.died.is_some() || broken.is_some(), watch.unsent_answers);
    if let Err(why) = super::last_records::take(run, procs, &mut records, ended) {
        broken.get_or_insert(why);
    }
    // The last answers, which may reach the force tap after the plant records that end the
    // loop (no record comes after them to be drained with).
    if let Err(why) = watch.drain_answers(run, &mut records, true) {
        broken.get_or_insert(why);
    }
    let unsent_answers = (watch.unsent_answers, watch.first_unsent);
    Ok(Supervised {
        collector: records,
        end_ns,
        died: watch.died,
        interrupted,
        broken,
        not_started: None,
        unsent_answers,
    })
}

/// START again (same sample 0) every 100 ms until the first sample is recorded: on a slow
/// machine a subscriber counted as connected can still miss a message sent at that moment (a
/// plant that never heard START was seen in the 1-vCPU CAN guest), and every process ignores a
/// START once started.
fn resend_start_until_recorded(run: &Run, watch: &mut Watch, records: &Collector, start_ns: u64) {
    let now = now_ns();
    if records.recorded() == 0 && now >= watch.next_start_ns {
        let _ = run.commands.send_copy(Command { kind: Command::START, start_ns });
        watch.next_start_ns = now + 100_000_000;
    }
}

/// The injected faults' signals that are due, sent to their processes (a process already gone
/// gets none: its action is marked u64::MAX).
fn send_due_signals(run: &Run, actions: &mut [Action], procs: &mut [Proc], start_ns: u64) {
    let now = now_ns();
    let remote = run.config.controller.kind == hil_core::ControllerKind::Remote;
    for action in actions.iter_mut().filter(|a| a.sent_ns == 0 && now >= start_ns + a.after_ns) {
        let link_alive = procs.iter().any(|p| p.name == "remote-link" && p.ended.is_none());
        if remote && action.process == "controller-proc" && link_alive {
            // The controller is on the target: the link carries the signal to it.
            let command = Command { kind: Command::SIGNAL_TARGET, start_ns: action.signal as u64 };
            action.sent_ns = if run.commands.send_copy(command).is_ok() { now_ns() } else { u64::MAX };
        } else if let Some(p) = procs.iter_mut().find(|p| p.name == action.process && p.ended.is_none()) {
            p.signal(action.signal);
            action.sent_ns = now_ns();
        } else {
            action.sent_ns = u64::MAX;
        }
    }
}

/// The supervisor's view between two polls: deaths, the safe state, the states a real drive's
/// bridge published.
struct Watch<'a> {
    live: Option<&'a recorder::Recorder>,
    geometry: recorder::CartPole,
    epoch_offset_ns: i64,
    period_ns: u64,
    poll: Duration,
    died: Option<&'static str>,
    safe_since: Option<Instant>,
    /// How long to record the safe state after a death.
    safe_for: Duration,
    /// With run.stop_on_fall, the first sample whose |theta| passed the fall angle.
    fell_seq: Option<u64>,
    /// The newest sample recorded.
    last_seq: u64,
    /// When START is to be sent again if nothing has been recorded by then, ns.
    next_start_ns: u64,
    /// The pendulum has fallen, the cart has stood at a stop (each an event, once).
    seen_fall: bool,
    seen_rail_end: bool,
    /// When a sample was last recorded (or sample 0 was due): lockstep's progress.
    progress_at: Instant,
    /// Sample 0's time and the samples planned, for telling an answer for an unsent sample.
    start_ns: u64,
    samples: u64,
    /// The newest answer's seq.
    last_answer_seq: Option<u64>,
    /// A sample has been recorded.
    progress_recorded: bool,
    /// After SAFE for a stalled lockstep controller or a signal: end only once a sample of the
    /// safe state is recorded (bounded), and whether one was.
    await_safe_record: bool,
    safe_recorded: bool,
    unsent_answers: u64,
    /// The first answer for an unsent sample: its seq, and the sample the plant was at.
    first_unsent: Option<(u64, u64)>,
    /// When the processes' peak memory was last read.
    memory_read_at: Instant,
}

impl<'a> Watch<'a> {
    fn new(run: &Run<'a>, start_ns: u64) -> Watch<'a> {
        let period_ns = (run.config.mpc.dt_s * 1e9).round() as u64;
        // On CAN the drive's own watchdog may be what makes it safe (a dead bridge): record past it.
        let after_death = match run.kind {
            LoopKind::Sil => Duration::ZERO,
            LoopKind::Can | LoopKind::CanExternal | LoopKind::CanBoard => {
                Duration::from_secs_f64(run.config.can.watchdog_timeout_s.max(run.config.can.force_timeout_s))
            }
        };
        Watch {
            live: run.taps.live.as_ref(),
            geometry: crate::traces::geometry(run.config),
            epoch_offset_ns: crate::traces::epoch_offset_ns(),
            period_ns,
            poll: Duration::from_micros(((period_ns / 4) / 1000).clamp(100, 1000)),
            died: None,
            safe_since: None,
            safe_for: Duration::from_nanos(3 * period_ns).max(Duration::from_millis(20)) + after_death,
            fell_seq: None,
            last_seq: 0,
            next_start_ns: now_ns() + 100_000_000,
            seen_fall: false,
            seen_rail_end: false,
            progress_at: Instant::now() + Duration::from_nanos(start_ns.saturating_sub(now_ns())),
            start_ns,
            samples: run.config.samples() as u64,
            last_answer_seq: None,
            progress_recorded: false,
            await_safe_record: false,
            safe_recorded: false,
            unsent_answers: 0,
            first_unsent: None,
            memory_read_at: Instant::now(),
        }
    }

    /// The sample the plant is at: the one after the newest recorded.
    fn current_sample(&self, recorded_any: bool) -> u64 {
        if recorded_any { self.last_seq + 1 } else { 0 }
    }

    /// Why a lockstep run stopped progressing: the sample awaited, and what the controller sent.
    fn lockstep_stall(&self, run: &Run) -> String {
        let awaited = self.current_sample(self.progress_recorded);
        let answered = match self.last_answer_seq {
            // A board's answers are frames to the drive, which hil-bench does not read.
            _ if run.kind == LoopKind::CanBoard => "; no Set_Input_Torque came after its encoder estimates".into(),
            Some(seq) if seq != awaited => format!("; its last answer was for seq {seq}"),
            Some(_) => "; its answer came but the plant did not go on".into(),
            None => "; it sent no answer at all".into(),
        };
        format!(
            "{} has not answered sample {awaited} within run.lockstep_timeout_s = {} s{answered}",
            run.controller, run.config.run.lockstep_timeout_s
        )
    }

    /// Takes the answers the force tap holds; `after_run`: the loop has ended, and an answer
    /// beyond the run is to a state sent after its last sample (a real drive streams on until
    /// STOP, and so does can-bridge), not a violation.
    fn drain_answers(&mut self, run: &Run, records: &mut Collector, after_run: bool) -> Result<(), String> {
        let (plant_at, mode) = (self.current_sample(self.progress_recorded), run.mode);
        drain(&run.taps.forces, "force", |f| {
            // A second answer to the rehearsal (REHEARSE is sent again on a slow start) is not a sample's.
            if f.seq == hil_core::messages::StateMsg::REHEARSAL_SEQ || (after_run && f.seq >= self.samples) {
                return;
            }
            self.last_answer_seq = Some(f.seq);
            // A state is published at its sample's time at the earliest: an answer seen before
            // that time (or beyond the run) cannot be for a state the plant sent. (In lockstep
            // the plant waits for the right seq; a wrong one stalls it, and the timeout names it.)
            let due_ns = self.start_ns.saturating_add(f.seq.saturating_mul(self.period_ns));
            let unsent = f.seq >= self.samples || (mode == Mode::RealTime && now_ns() < due_ns);
            if unsent {
                self.unsent_answers += 1;
                if self.first_unsent.is_none() {
                    self.first_unsent = Some((f.seq, plant_at));
                    eprintln!(
                        "hil-bench: {} answered seq {}, a sample never sent (the plant was at sample {plant_at}): \
                         a protocol violation (docs/protocol.md); the run will fail",
                        run.controller, f.seq
                    );
                }
            }
            records.answer(f);
        })
    }

    /// Takes what every tap holds, in passes: the answers and the bridge's and link's records,
    /// then at most [`PLANT_RECORDS_PER_PASS`] plant records. Each answer and torque record is
    /// published before the plant record that names it, and a plant record is counted a hold
    /// (64 samples at least) after it came, so every one counted finds them. (One pass taking
    /// every plant record there was never ended while the loop ran faster than hil-bench took
    /// them: in a slow guest the last answers came after the last plant record, 64-96 of 100
    /// matched.)
    fn drain(&mut self, run: &Run, records: &mut Collector) -> Result<(), String> {
        loop {
            self.drain_answers(run, records, false)?;
            drain(&run.taps.bridge, "bridge record", |b| records.bridge(b))?;
            drain(&run.taps.link, "link record", |l| records.link(l))?;
            if self.drain_plant_records(run, records)? < PLANT_RECORDS_PER_PASS {
                return Ok(());
            }
        }
    }

    /// Takes up to [`PLANT_RECORDS_PER_PASS`] plant records; returns how many.
    fn drain_plant_records(&mut self, run: &Run, records: &mut Collector) -> Result<usize, String> {
        drain_up_to(&run.taps.records, "plant record", PLANT_RECORDS_PER_PASS, |r| {
            let fell = records.plant(r);
            if r.is_exit() {
                return;
            }
            self.safe_recorded |= r.safe != 0;
            self.last_seq = self.last_seq.max(r.seq);
            self.progress_at = Instant::now();
            self.progress_recorded = true;
            if fell {
                self.fell_seq = Some(r.seq);
                // The plant of the shared-memory loop is safe already (and in lockstep a SAFE
                // would end its waits for answers); on CAN the bridge is told.
                if run.kind.on_can() {
                    let _ = run.commands.send_copy(Command { kind: Command::SAFE, start_ns: 0 });
                }
                eprintln!("hil-bench: the pendulum fell at sample {}; safe state (run.stop_on_fall)", r.seq);
            }
            if let Some(live) = self.live {
                let mut sample = crate::traces::live_sample(r, run.config, self.epoch_offset_ns);
                let rail_m = run.config.plant.rail_half_length_m;
                if !self.seen_fall && r.state[2].abs() > run.config.run.fall_angle_rad {
                    self.seen_fall = true;
                    sample.event = Some("pendulum fell: |theta| beyond run.fall_angle_rad");
                } else if !self.seen_rail_end && rail_m > 0.0 && r.state[0].abs() >= rail_m {
                    self.seen_rail_end = true;
                    sample.event = Some("cart at the rail end (plant.rail_half_length_m)");
                }
                live.offer(&sample, self.geometry);
            }
        })
    }

    /// A process that ended during the run: the safe state for the others. A plant that ended
    /// is first drained of everything it sent (it is all on the tap by now); one whose last
    /// record says it ran every sample and that exited 0 ended normally, not by dying.
    fn notice_death(
        &mut self,
        run: &Run,
        procs: &mut [Proc],
        records: &mut Collector,
        start_ns: u64,
    ) -> Result<(), String> {
        if self.died.is_some() {
            return Ok(());
        }
        for p in procs.iter_mut() {
            if !p.poll() {
                continue;
            }
            let mut last = String::new();
            if p.name == "plant-proc" {
                while self.drain_plant_records(run, records)? == PLANT_RECORDS_PER_PASS {}
                let exited_0 = p.ended.is_some_and(|(status, _, _)| status.success());
                match records.plant_exit() {
                    Some(e) if e.waits_for_stop() && exited_0 => continue,
                    Some(e) => {
                        last = format!("; its last record: {}, {} records sent", PlantRecord::exit_name(e.kind), e.seq)
                    }
                    None => last = "; it sent no last record".into(),
                }
            }
            self.died = Some(p.name);
            let how = p.summary(start_ns, true).ended;
            eprintln!("hil-bench: {} ended during the run ({how}{last}); safe state", p.label());
            let _ = run.commands.send_copy(Command { kind: Command::SAFE, start_ns: 0 });
            self.safe_since = Some(Instant::now());
        }
        Ok(())
    }

    /// After a fall (run.stop_on_fall), a few samples of the safe state have been recorded.
    fn fall_recorded(&self) -> bool {
        self.fell_seq.is_some_and(|seq| self.last_seq >= seq + super::collect::SAMPLES_AFTER_FALL)
    }

    /// After a death, a few periods of the safe state have been recorded.
    fn safe_state_recorded(&self) -> bool {
        // Told to wait for a record of the safe state: until one came, or 5 s more at most.
        let waited = |since: Instant| {
            !self.await_safe_record || self.safe_recorded || since.elapsed() > self.safe_for + Duration::from_secs(5)
        };
        self.safe_since.is_some_and(|since| since.elapsed() > self.safe_for && waited(since))
    }
}

/// Plant records taken in one pass of [`Watch::drain`], well below the collector's hold.
const PLANT_RECORDS_PER_PASS: usize = 16;
