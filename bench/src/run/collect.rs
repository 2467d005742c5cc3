//! From what the taps collected to the run's results: the CAN loop's records completed from the
//! bridge's, the trajectory rows, the hops' histograms and the report.

use super::supervise::Supervised;
use crate::csv::Row;
use crate::faults::Action;
use crate::loops::{LoopKind, Mode, Records};
use crate::report::{self, RunReport};
use hil_core::Config;
use hil_core::fault::Fault;
use hil_core::messages::{BridgeRecord, ForceMsg, PlantRecord};

/// A run's results before the processes' summaries are added.
pub struct Collected {
    pub report: RunReport,
    pub rows: Vec<Row>,
    pub hops: Vec<report::Hop>,
    pub start_ns: u64,
    pub run_s: f64,
    pub died: Option<&'static str>,
    /// Interrupted, broken off by a tap that failed, or short of its samples.
    pub ended_early: bool,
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
    let Supervised { mut records, end_ns, died, interrupted, broken, fell_seq, unsent_answers } = supervised;
    let controller_name = match controller_cmd {
        Some(cmd) => format!("the controller `{cmd}`"),
        None => "controller-proc".into(),
    };
    if kind.on_can() {
        complete_can_records(config, kind, &mut records);
    }
    // A run stopped at the fall ends a fixed number of samples after it, however late hil-bench
    // saw it (in lockstep the plant runs ahead): the same records every time.
    if let Some(seq) = fell_seq {
        records.plant.retain(|r| r.seq <= seq + super::supervise::SAMPLES_AFTER_FALL);
    }
    let Records { start_ns, plant: ref got, ref bridge, ref answers } = records;
    let samples = config.samples();
    let rows: Vec<Row> =
        got.iter().map(|r| Row { t_s: r.seq as f64 * config.mpc.dt_s, state: r.state, force_n: r.force_n }).collect();
    let clock = report::IntervalClock { start_ns, interval_ns: (config.run.hlog_interval_s * 1e9).round() as u64 };
    let hops = hops(kind, got, bridge, clock);
    let outcome = match (died, interrupted) {
        (Some("controller-proc"), _) if controller_cmd.is_some() => {
            format!("the controller `{}` died", controller_cmd.unwrap_or_default())
        }
        (Some(name), _) => format!("{name} died"),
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
        (None, None) if got.len() >= samples => "completed".into(),
        _ => "incomplete".into(),
    };
    // A signal never sent (its process was gone) is reported as not sent.
    for action in actions.iter_mut().filter(|a| a.sent_ns == u64::MAX) {
        action.sent_ns = 0;
    }
    let safety = report::safety_summary(config, got, bridge, start_ns);
    let facts =
        report::RunFacts { config, lockstep: mode == Mode::Lockstep, records: got, bridge, safety: &safety, start_ns };
    let fault_reports = report::fault_reports(faults, actions, &facts);
    let controller = report::ControllerSummary::new(
        config,
        controller_cmd,
        got.iter().filter(|r| r.missed == 0 && r.force.sent_ns != 0).map(|r| r.force.path),
    );
    let mut head = report::ReportHead::of(mode_name(mode, kind, config), config, &rows, outcome, controller);
    head.interruption = interrupted.map(|phase| report::Interruption::now(phase.name()));
    let report = RunReport {
        head,
        hops: hops.iter().map(report::summarize).collect(),
        deadline: report::DeadlineSummary {
            answers_for_unsent_samples: unsent_answers.0,
            ..report::deadline_summary(got, answers, config.run.deadline_us)
        },
        processes: Vec::new(),
        rerun: Vec::new(),
        faults: fault_reports,
        safety,
        soak: None,
        host_floor: None,
        can: kind.on_can().then(|| report::CanSummary::new(&config.can.interface, bridge, got, start_ns)),
        config: config.clone(),
    };
    Collected {
        ended_early: interrupted.is_some()
            || unsent_answers.0 > 0
            || broken.is_some()
            || (died.is_none() && fell_seq.is_none() && got.len() < samples),
        report,
        rows,
        hops,
        start_ns,
        run_s: (end_ns.saturating_sub(start_ns)) as f64 * 1e-9,
        died,
    }
}

/// The CAN loop's plant records with the controller's force of each torque frame; with a real
/// drive, records made from the bridge's states (what came after the last planned sample is not
/// the run's: a real drive streams on).
fn complete_can_records(config: &Config, kind: LoopKind, records: &mut Records) {
    if kind == LoopKind::CanExternal {
        let samples = config.samples() as u64;
        let beyond = |b: &BridgeRecord| {
            matches!(b.kind, BridgeRecord::STATE | BridgeRecord::TORQUE) && b.seq >= samples && b.seq != u64::MAX
        };
        records.bridge.retain(|b| !beyond(b));
        records.plant = records_from_bridge(&records.bridge, &records.answers, config);
    }
    attach_forces(&mut records.plant, &records.bridge, &records.answers);
}

/// The hops measured in this loop.
fn hops(
    kind: LoopKind,
    got: &[PlantRecord],
    bridge: &[BridgeRecord],
    clock: report::IntervalClock,
) -> Vec<report::Hop> {
    let mut hops = report::hops_from_records(got, kind.on_can(), clock);
    if kind.on_can() {
        hops.extend(report::can_hops(got, bridge, clock));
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
    hops
}

/// The controller, and its answers applied in time by path.
fn mode_name(mode: Mode, kind: LoopKind, config: &Config) -> String {
    match (mode, kind) {
        (Mode::RealTime, LoopKind::Sil) => "real-time".into(),
        (Mode::Lockstep, LoopKind::Sil) => "lockstep".into(),
        (Mode::RealTime, LoopKind::Can) => format!("real-time, CAN on {}", config.can.interface),
        (Mode::Lockstep, LoopKind::Can) => format!("lockstep, CAN on {}", config.can.interface),
        (_, LoopKind::CanExternal) => format!("real-time, CAN on {}, external drive", config.can.interface),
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
