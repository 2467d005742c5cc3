//! `hil-bench run --fault`: which faults a loop can take, the signals hil-bench sends on
//! schedule, and what the report says each fault did and what the safety logic did about it.

use crate::run::LoopKind;
use hil_core::Config;
use hil_core::fault::{Fault, Target};
use hil_core::messages::{BridgeRecord, PlantRecord};
use hil_core::safety;
use serde::Serialize;

/// Refuses a fault the loop cannot take, naming it and why.
pub fn check(faults: &[Fault], kind: LoopKind, config: &Config) -> Result<(), String> {
    let duration_s = config.run.duration_s;
    for fault in faults {
        let present = match fault.target() {
            Target::Controller => true,
            Target::Plant => kind != LoopKind::CanExternal,
            Target::Bridge => kind != LoopKind::Sil,
        };
        if !present {
            let why = match fault.target() {
                Target::Bridge => "there is no can-bridge in the shared-memory loop (use --mode can)",
                _ => "there is no plant-proc with --drive external",
            };
            return Err(format!("--fault {fault}: {why}"));
        }
        if fault.at_s() >= duration_s {
            return Err(format!(
                "--fault {fault}: starts at {} s, not before the run's end (run.duration_s = {duration_s})",
                fault.at_s()
            ));
        }
    }
    Ok(())
}

/// A signal hil-bench sends during the run.
#[derive(Clone, Copy, Debug)]
pub struct Action {
    /// When, ns after sample 0.
    pub after_ns: u64,
    pub process: &'static str,
    pub signal: i32,
    /// The fault it belongs to (index into the run's faults).
    pub fault: usize,
    /// When it was sent, ns (CLOCK_MONOTONIC; 0 until then).
    pub sent_ns: u64,
}

/// The signals of `faults`, in time order.
pub fn schedule(faults: &[Fault]) -> Vec<Action> {
    let ns = |s: f64| (s * 1e9).round() as u64;
    let mut actions = Vec::new();
    for (i, fault) in faults.iter().enumerate() {
        let action = |after_ns, process, signal| Action { after_ns, process, signal, fault: i, sent_ns: 0 };
        match *fault {
            Fault::Kill { target, at_s } => actions.push(action(ns(at_s), target.process(), libc::SIGKILL)),
            Fault::Stall { target, at_s, for_s } => {
                actions.push(action(ns(at_s), target.process(), libc::SIGSTOP));
                actions.push(action(ns(at_s + for_s), target.process(), libc::SIGCONT));
            }
            _ => {}
        }
    }
    actions.sort_by_key(|a| a.after_ns);
    actions
}

/// What one fault did, for the report.
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct FaultReport {
    /// The fault as given (canonical form).
    pub spec: String,
    /// When hil-bench sent its signals: (seconds after sample 0, signal name).
    pub signals: Vec<(f64, String)>,
    /// The samples the fault covers, s from sample 0 (a kill: from then to the end).
    pub window_s: (f64, f64),
    /// Samples in the window, and how many of them missed their deadline.
    pub samples: u64,
    pub misses: u64,
    /// What happened, in words (with times).
    pub effect: String,
}

/// What the actuator (the plant, or the bus and drive) was given over the whole run: the
/// guarantees the bench makes.
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct SafetySummary {
    /// The force limit, N.
    pub u_max_n: f64,
    /// The largest |force| the actuator applied, N (at most u_max_n).
    pub max_abs_force_applied_n: f64,
    /// Samples where the applied force was NaN or infinite (always 0).
    pub non_finite_applied: u64,
    /// Answers beyond ±u_max_n clamped, and non-finite answers replaced by zero, by the plant
    /// (shared memory) or by can-bridge (CAN).
    pub forces_clamped: u64,
    pub non_finite_refused: u64,
    /// The controller fell silent for the force timeout: zero force from then on, s after sample 0.
    pub force_timeout_at_s: Option<f64>,
    /// hil-bench commanded the safe state (a process died), s after sample 0.
    pub safe_state_at_s: Option<f64>,
    /// From this time on to the end the applied force was zero, s after sample 0.
    pub zero_force_from_s: Option<f64>,
    /// max_abs_force_applied_n <= u_max_n and non_finite_applied == 0.
    pub holds: bool,
}

/// The safety figures of a run from the plant's records (and can-bridge's, on CAN).
pub fn safety_summary(
    config: &Config,
    records: &[PlantRecord],
    bridge: &[BridgeRecord],
    start_ns: u64,
) -> SafetySummary {
    let at = |ns: u64| (ns as f64 - start_ns as f64) * 1e-9;
    let t = |r: &PlantRecord| r.seq as f64 * config.mpc.dt_s;
    let u_max_n = config.mpc.u_max_n;
    let max_abs = records.iter().map(|r| r.force_n.abs()).filter(|f| f.is_finite()).fold(0.0, f64::max);
    let non_finite_applied = records.iter().filter(|r| !r.force_n.is_finite()).count() as u64;
    let torques = || bridge.iter().filter(|b| b.kind == BridgeRecord::TORQUE && b.seq != u64::MAX);
    let flagged = |flag: u32| {
        records.iter().filter(|r| r.force_flags & flag != 0).count() as u64
            + torques().filter(|b| b.force_flags & flag != 0).count() as u64
    };
    let first = |flag: u32| records.iter().find(|r| r.force_flags & flag != 0).map(t);
    let bridge_timeout = bridge.iter().find(|b| b.kind == BridgeRecord::EVENT_FORCE_TIMEOUT).map(|b| at(b.from_ns));
    let zero_from = records
        .iter()
        .rposition(|r| r.force_n != 0.0)
        .map_or(records.first().map(t), |last| records.get(last + 1).map(t));
    SafetySummary {
        u_max_n,
        max_abs_force_applied_n: max_abs,
        non_finite_applied,
        forces_clamped: flagged(safety::CLAMPED),
        non_finite_refused: flagged(safety::NON_FINITE),
        force_timeout_at_s: first(safety::TIMED_OUT).or(bridge_timeout),
        safe_state_at_s: first(safety::SAFE_STATE),
        zero_force_from_s: zero_from,
        holds: max_abs <= u_max_n && non_finite_applied == 0,
    }
}

/// What each fault did.
pub fn reports(
    faults: &[Fault],
    actions: &[Action],
    config: &Config,
    records: &[PlantRecord],
    bridge: &[BridgeRecord],
    safety: &SafetySummary,
    start_ns: u64,
) -> Vec<FaultReport> {
    let bus = bridge
        .iter()
        .rev()
        .find(|b| b.kind == BridgeRecord::EVENT_EXIT || b.kind == BridgeRecord::STATE)
        .map(|b| b.counters);
    let dt_s = config.mpc.dt_s;
    let end_s = config.samples() as f64 * dt_s;
    let at = |ns: u64| (ns as f64 - start_ns as f64) * 1e-9;
    let when = |s: Option<f64>| s.map_or("never".to_string(), |s| format!("at {s:.3} s"));
    faults
        .iter()
        .enumerate()
        .map(|(i, fault)| {
            let signals: Vec<(f64, String)> = actions
                .iter()
                .filter(|a| a.fault == i && a.sent_ns != 0)
                .map(|a| (at(a.sent_ns), signal_name(a.signal).to_string()))
                .collect();
            let window_s = match *fault {
                Fault::Kill { at_s, .. } => (at_s, end_s),
                Fault::Stall { at_s, for_s, .. } => (at_s, at_s + for_s),
                Fault::Delay { from_s, to_s, .. } | Fault::Force { from_s, to_s, .. } => (from_s, to_s.min(end_s)),
                Fault::CanDrop { .. } | Fault::CanCorrupt { .. } => (0.0, end_s),
            };
            // A sample is in the window by its time; a one-sample window is never empty.
            let in_window = |seq: u64| {
                let t = seq as f64 * dt_s;
                t >= window_s.0 && t < window_s.1.max(window_s.0 + 1e-9)
            };
            let inside: Vec<&PlantRecord> = records.iter().filter(|r| in_window(r.seq)).collect();
            let misses = inside.iter().filter(|r| r.missed != 0).count() as u64;
            // What the actuator's guard (the plant's, or can-bridge's before the bus) did in the window.
            let guarded = |flag: u32| {
                inside.iter().filter(|r| r.force_flags & flag != 0).count()
                    + bridge
                        .iter()
                        .filter(|b| b.kind == BridgeRecord::TORQUE && in_window(b.seq) && b.force_flags & flag != 0)
                        .count()
            };
            let guard = if bridge.is_empty() { "plant" } else { "bridge" };
            let safety_words = format!(
                "force timeout {}, safe state {}, zero force from {}",
                when(safety.force_timeout_at_s),
                when(safety.safe_state_at_s),
                when(safety.zero_force_from_s)
            );
            let effect = match *fault {
                Fault::Kill { target, .. } => format!(
                    "{} killed {}; {safety_words}",
                    target.process(),
                    signals.first().map_or("never (the run ended first)".into(), |(s, _)| format!("at {s:.3} s"))
                ),
                Fault::Stall { target, .. } => format!(
                    "{} stopped {}, continued {}; {misses} of {} samples missed; {safety_words}",
                    target.process(),
                    signals.first().map_or("never".into(), |(s, _)| format!("at {s:.3} s")),
                    signals.get(1).map_or("never".into(), |(s, _)| format!("at {s:.3} s")),
                    inside.len()
                ),
                Fault::Delay { by_s, .. } => format!(
                    "answers held {:.0} µs: {misses} of {} samples missed the {:.0} µs deadline; {safety_words}",
                    by_s * 1e6,
                    inside.len(),
                    config.run.deadline_us
                ),
                Fault::Force { force_n, .. } => format!(
                    "the controller answered {force_n} N for {} samples: {} clamped to ±{} N, {} non-finite made zero \
                     (by the {}); largest force applied in the run {:.3} N",
                    inside.len(),
                    guarded(safety::CLAMPED),
                    config.mpc.u_max_n,
                    guarded(safety::NON_FINITE),
                    guard,
                    safety.max_abs_force_applied_n
                ),
                Fault::CanDrop { .. } | Fault::CanCorrupt { .. } => {
                    let c = bus.unwrap_or_default();
                    format!(
                        "can-bridge lost {} frames read and {} written, corrupted {} read; it refused {} (non-finite {}, \
                         wrong length {}, unknown id {}); {misses} of {} samples missed; {safety_words}",
                        c.injected_dropped_rx,
                        c.injected_dropped_tx,
                        c.injected_corrupted,
                        c.non_finite + c.wrong_length + c.unknown_id + c.wrong_format,
                        c.non_finite,
                        c.wrong_length,
                        c.unknown_id,
                        inside.len()
                    )
                }
            };
            FaultReport { spec: fault.to_string(), signals, window_s, samples: inside.len() as u64, misses, effect }
        })
        .collect()
}

fn signal_name(signal: i32) -> &'static str {
    match signal {
        libc::SIGKILL => "SIGKILL",
        libc::SIGSTOP => "SIGSTOP",
        libc::SIGCONT => "SIGCONT",
        _ => "signal",
    }
}
