//! What the actuator was given over the run (the guarantees the bench makes), and what each
//! injected fault did and what the safety logic did about it.

use crate::faults::Action;
use hil_core::Config;
use hil_core::fault::Fault;
use hil_core::messages::{BridgeRecord, PlantRecord};
use hil_core::safety;
use serde::Serialize;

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
    /// Answers in the window that reached the actuator's guard (the plant's; on CAN can-bridge's,
    /// before the bus), and how many of them it clamped to ±u_max_n or, non-finite, made zero.
    pub guarded: u64,
    pub clamped: u64,
    pub made_zero: u64,
    /// The shortest time from a state's arrival at the controller to its answer's send, over the
    /// window's answered samples, µs (a delay fault holds every one at least its delay).
    pub least_answer_us: Option<f64>,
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
pub fn fault_reports(faults: &[Fault], actions: &[Action], run: &RunFacts) -> Vec<FaultReport> {
    faults.iter().enumerate().map(|(i, fault)| run.fault_report(i, fault, actions)).collect()
}

/// What a run recorded, for judging its faults.
pub struct RunFacts<'a> {
    pub config: &'a Config,
    pub lockstep: bool,
    pub records: &'a [PlantRecord],
    pub bridge: &'a [BridgeRecord],
    pub safety: &'a SafetySummary,
    /// When sample 0 was due, ns.
    pub start_ns: u64,
}

impl RunFacts<'_> {
    fn fault_report(&self, i: usize, fault: &Fault, actions: &[Action]) -> FaultReport {
        let at = |ns: u64| (ns as f64 - self.start_ns as f64) * 1e-9;
        let signals: Vec<(f64, String)> = actions
            .iter()
            .filter(|a| a.fault == i && a.sent_ns != 0)
            .map(|a| (at(a.sent_ns), signal_name(a.signal).to_string()))
            .collect();
        let window_s = self.window_s(fault);
        let inside: Vec<&PlantRecord> =
            self.records.iter().filter(|r| in_window(window_s, r.seq, self.dt_s())).collect();
        let misses = inside.iter().filter(|r| r.missed != 0).count() as u64;
        let effect = self.effect(fault, window_s, &inside, misses, &signals);
        FaultReport {
            spec: fault.to_string(),
            signals,
            window_s,
            samples: inside.len() as u64,
            misses,
            guarded: self.guarded(window_s, &inside, None) as u64,
            clamped: self.guarded(window_s, &inside, Some(safety::CLAMPED)) as u64,
            made_zero: self.guarded(window_s, &inside, Some(safety::NON_FINITE)) as u64,
            least_answer_us: least_answer_us(&inside),
            effect,
        }
    }

    fn dt_s(&self) -> f64 {
        self.config.mpc.dt_s
    }

    /// The samples the fault covers, s from sample 0 (a kill: from then to the end).
    fn window_s(&self, fault: &Fault) -> (f64, f64) {
        let end_s = self.config.samples() as f64 * self.dt_s();
        match *fault {
            Fault::Kill { at_s, .. } => (at_s, end_s),
            Fault::Stall { at_s, for_s, .. } => (at_s, at_s + for_s),
            Fault::Delay { from_s, to_s, .. } | Fault::Force { from_s, to_s, .. } => (from_s, to_s.min(end_s)),
            Fault::CanDrop { .. } | Fault::CanCorrupt { .. } => (0.0, end_s),
        }
    }

    /// What happened, in words (with times).
    fn effect(
        &self,
        fault: &Fault,
        window_s: (f64, f64),
        inside: &[&PlantRecord],
        misses: u64,
        signals: &[(f64, String)],
    ) -> String {
        let (config, safety) = (self.config, self.safety);
        let when = |s: Option<f64>| s.map_or("never".to_string(), |s| format!("at {s:.3} s"));
        let safety_words = format!(
            "force timeout {}, safe state {}, zero force {}",
            when(safety.force_timeout_at_s),
            when(safety.safe_state_at_s),
            when(safety.zero_force_from_s)
        );
        match *fault {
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
            Fault::Delay { by_s, .. } if self.lockstep => format!(
                "answers held {:.0} µs for {} samples (lockstep: the plant waited for each, no deadline applies); \
                 {safety_words}",
                by_s * 1e6,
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
                self.guarded(window_s, inside, Some(safety::CLAMPED)),
                config.mpc.u_max_n,
                self.guarded(window_s, inside, Some(safety::NON_FINITE)),
                if self.bridge.is_empty() { "plant" } else { "bridge" },
                safety.max_abs_force_applied_n
            ),
            Fault::CanDrop { .. } | Fault::CanCorrupt { .. } => {
                let c = self.bus_counters();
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
        }
    }

    /// Answers in the window that reached the actuator's guard (the plant's, or can-bridge's
    /// before the bus), or only those it flagged with `flag`. On CAN the bridge's torque records
    /// are the guard's, the drive's are not counted again.
    fn guarded(&self, window_s: (f64, f64), inside: &[&PlantRecord], flag: Option<u32>) -> usize {
        let flagged = |flags: u32| flag.is_none_or(|f| flags & f != 0);
        if self.bridge.is_empty() {
            inside.iter().filter(|r| r.missed == 0 && flagged(r.force_flags)).count()
        } else {
            self.bridge
                .iter()
                .filter(|b| {
                    b.kind == BridgeRecord::TORQUE
                        && b.seq != u64::MAX
                        && in_window(window_s, b.seq, self.dt_s())
                        && flagged(b.force_flags)
                })
                .count()
        }
    }

    /// can-bridge's last counters (default without a bridge).
    fn bus_counters(&self) -> hil_core::messages::BusCounters {
        self.bridge
            .iter()
            .rev()
            .find(|b| b.kind == BridgeRecord::EVENT_EXIT || b.kind == BridgeRecord::STATE)
            .map(|b| b.counters)
            .unwrap_or_default()
    }
}

/// The shortest received-to-sent time of the answers applied in `inside`, µs.
fn least_answer_us(inside: &[&PlantRecord]) -> Option<f64> {
    inside
        .iter()
        .filter(|r| r.missed == 0 && r.force.received_ns != 0)
        .map(|r| r.force.sent_ns.saturating_sub(r.force.received_ns) as f64 / 1e3)
        .reduce(f64::min)
}

/// A sample is in the window by its time; a one-sample window is never empty.
fn in_window(window_s: (f64, f64), seq: u64, dt_s: f64) -> bool {
    let t = seq as f64 * dt_s;
    t >= window_s.0 && t < window_s.1.max(window_s.0 + 1e-9)
}

fn signal_name(signal: i32) -> &'static str {
    match signal {
        libc::SIGKILL => "SIGKILL",
        libc::SIGSTOP => "SIGSTOP",
        libc::SIGCONT => "SIGCONT",
        _ => "signal",
    }
}
