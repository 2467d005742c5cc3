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

/// The safety figures of a run, fed sample by sample (the plant's records, and can-bridge's on
/// CAN), in constant memory.
pub struct SafetyStats {
    dt_s: f64,
    start_ns: u64,
    u_max_n: f64,
    max_abs_n: f64,
    non_finite_applied: u64,
    clamped: u64,
    non_finite_refused: u64,
    timed_out_at_s: Option<f64>,
    bridge_timeout_at_s: Option<f64>,
    safe_state_at_s: Option<f64>,
    /// The first sample of the current run of zero force, s.
    zero_from_s: Option<f64>,
}

impl SafetyStats {
    pub fn new(config: &Config, start_ns: u64) -> SafetyStats {
        SafetyStats {
            dt_s: config.mpc.dt_s,
            start_ns,
            u_max_n: config.mpc.u_max_n,
            max_abs_n: 0.0,
            non_finite_applied: 0,
            clamped: 0,
            non_finite_refused: 0,
            timed_out_at_s: None,
            bridge_timeout_at_s: None,
            safe_state_at_s: None,
            zero_from_s: None,
        }
    }

    /// One sample's record.
    pub fn record(&mut self, r: &PlantRecord) {
        let t = r.seq as f64 * self.dt_s;
        if r.force_n.is_finite() {
            self.max_abs_n = self.max_abs_n.max(r.force_n.abs());
        } else {
            self.non_finite_applied += 1;
        }
        self.flags(r.force_flags);
        if r.force_flags & safety::TIMED_OUT != 0 {
            self.timed_out_at_s.get_or_insert(t);
        }
        if r.force_flags & safety::SAFE_STATE != 0 {
            self.safe_state_at_s.get_or_insert(t);
        }
        // NaN is not zero either.
        self.zero_from_s = if r.force_n == 0.0 { self.zero_from_s.or(Some(t)) } else { None };
    }

    fn flags(&mut self, flags: u32) {
        self.clamped += u64::from(flags & safety::CLAMPED != 0);
        self.non_finite_refused += u64::from(flags & safety::NON_FINITE != 0);
    }

    /// One of can-bridge's records: its guard's torque frames, its force timeout.
    pub fn bridge(&mut self, b: &BridgeRecord) {
        if b.kind == BridgeRecord::TORQUE && b.seq != u64::MAX {
            self.flags(b.force_flags);
        }
        if b.kind == BridgeRecord::EVENT_FORCE_TIMEOUT && self.bridge_timeout_at_s.is_none() {
            self.bridge_timeout_at_s = Some((b.from_ns as f64 - self.start_ns as f64) * 1e-9);
        }
    }

    pub fn finish(&self) -> SafetySummary {
        SafetySummary {
            u_max_n: self.u_max_n,
            max_abs_force_applied_n: self.max_abs_n,
            non_finite_applied: self.non_finite_applied,
            forces_clamped: self.clamped,
            non_finite_refused: self.non_finite_refused,
            force_timeout_at_s: self.timed_out_at_s.or(self.bridge_timeout_at_s),
            safe_state_at_s: self.safe_state_at_s,
            zero_force_from_s: self.zero_from_s,
            holds: self.max_abs_n <= self.u_max_n && self.non_finite_applied == 0,
        }
    }
}

/// What each fault's window saw, fed sample by sample.
pub struct FaultStats {
    dt_s: f64,
    /// The guard is can-bridge's (CAN loop), not the plant's.
    bridge_guards: bool,
    windows: Vec<FaultWindow>,
}

/// One fault's samples and what the guard did in them.
#[derive(Clone, Debug, Default)]
struct FaultWindow {
    window_s: (f64, f64),
    samples: u64,
    misses: u64,
    /// (answers guarded, clamped, made zero) by the plant, and by can-bridge.
    plant: [u64; 3],
    bridge: [u64; 3],
    least_answer_us: Option<f64>,
}

impl FaultStats {
    pub fn new(config: &Config, faults: &[Fault], bridge_guards: bool) -> FaultStats {
        let end_s = config.samples() as f64 * config.mpc.dt_s;
        let windows = faults.iter().map(|f| FaultWindow { window_s: window_s(f, end_s), ..Default::default() });
        FaultStats { dt_s: config.mpc.dt_s, bridge_guards, windows: windows.collect() }
    }

    /// One counted sample, with the answer hil-bench's tap saw for it (late ones included).
    pub fn record(&mut self, r: &PlantRecord, answer: Option<&hil_core::messages::ForceMsg>) {
        let force = answer.unwrap_or(&r.force);
        for w in self.windows.iter_mut().filter(|w| in_window(w.window_s, r.seq, self.dt_s)) {
            w.samples += 1;
            w.misses += u64::from(r.missed != 0);
            if r.missed == 0 {
                count_guarded(&mut w.plant, r.force_flags);
            }
            // Every answer that came, in time or late: the controller's turn, or a board's (its
            // torque frame after the drive's estimates: it sends no force message).
            let answer_ns = if force.received_ns != 0 && force.sent_ns >= force.received_ns {
                Some(force.sent_ns - force.received_ns)
            } else if r.torque_frame_index != 0 && r.estimates_sent_ns != 0 {
                r.torque_frame_rx_ns.checked_sub(r.estimates_sent_ns)
            } else {
                None
            };
            if let Some(ns) = answer_ns {
                let us = ns as f64 / 1e3;
                w.least_answer_us = Some(w.least_answer_us.map_or(us, |least| least.min(us)));
            }
        }
    }

    /// One of can-bridge's torque records (its guard's).
    pub fn torque(&mut self, b: &BridgeRecord) {
        if b.kind != BridgeRecord::TORQUE || b.seq == u64::MAX {
            return;
        }
        for w in self.windows.iter_mut().filter(|w| in_window(w.window_s, b.seq, self.dt_s)) {
            count_guarded(&mut w.bridge, b.force_flags);
        }
    }

    /// What each fault did, from its window's counts, the signals sent and the run's safety.
    pub fn finish(&self, faults: &[Fault], actions: &[Action], run: &RunFacts) -> Vec<FaultReport> {
        faults
            .iter()
            .zip(&self.windows)
            .enumerate()
            .map(|(i, (fault, w))| self.report(i, fault, w, actions, run))
            .collect()
    }

    fn report(&self, i: usize, fault: &Fault, w: &FaultWindow, actions: &[Action], run: &RunFacts) -> FaultReport {
        let at = |ns: u64| (ns as f64 - run.start_ns as f64) * 1e-9;
        let signals: Vec<(f64, String)> = actions
            .iter()
            .filter(|a| a.fault == i && a.sent_ns != 0)
            .map(|a| (at(a.sent_ns), signal_name(a.signal).to_string()))
            .collect();
        let [guarded, clamped, made_zero] = if self.bridge_guards { w.bridge } else { w.plant };
        let effect = run.effect(fault, w, [clamped, made_zero], self.bridge_guards, &signals);
        FaultReport {
            spec: fault.to_string(),
            signals,
            window_s: w.window_s,
            samples: w.samples,
            misses: w.misses,
            guarded,
            clamped,
            made_zero,
            least_answer_us: w.least_answer_us,
            effect,
        }
    }
}

fn count_guarded(counts: &mut [u64; 3], flags: u32) {
    counts[0] += 1;
    counts[1] += u64::from(flags & safety::CLAMPED != 0);
    counts[2] += u64::from(flags & safety::NON_FINITE != 0);
}

/// The samples a fault covers, s from sample 0 (a kill: from then to the end at `end_s`).
fn window_s(fault: &Fault, end_s: f64) -> (f64, f64) {
    match *fault {
        Fault::Kill { at_s, .. } => (at_s, end_s),
        Fault::Stall { at_s, for_s, .. } => (at_s, at_s + for_s),
        Fault::Delay { from_s, to_s, .. }
        | Fault::Force { from_s, to_s, .. }
        | Fault::LinkDelay { from_s, to_s, .. }
        | Fault::LinkDrop { from_s, to_s } => (from_s, to_s.min(end_s)),
        Fault::CanDrop { .. } | Fault::CanCorrupt { .. } => (0.0, end_s),
    }
}

/// What a run's faults are judged against: its mode, its safety, can-bridge's last counters.
pub struct RunFacts<'a> {
    pub config: &'a Config,
    pub lockstep: bool,
    /// The controller is a board on the bus: no can-bridge, the faults act at the drive's socket.
    pub board: bool,
    pub safety: &'a SafetySummary,
    pub bus: hil_core::messages::BusCounters,
    /// When sample 0 was due, ns.
    pub start_ns: u64,
}

impl RunFacts<'_> {
    /// What happened, in words (with times).
    fn effect(
        &self,
        fault: &Fault,
        w: &FaultWindow,
        [clamped, made_zero]: [u64; 2],
        bridge_guards: bool,
        signals: &[(f64, String)],
    ) -> String {
        let (config, safety, misses, samples) = (self.config, self.safety, w.misses, w.samples);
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
                "{} stopped {}, continued {}; {misses} of {samples} samples missed; {safety_words}",
                target.process(),
                signals.first().map_or("never".into(), |(s, _)| format!("at {s:.3} s")),
                signals.get(1).map_or("never".into(), |(s, _)| format!("at {s:.3} s")),
            ),
            Fault::Delay { by_s, .. } if self.lockstep => format!(
                "answers held {:.0} µs for {samples} samples (lockstep: the plant waited for each, no deadline \
                 applies); {safety_words}",
                by_s * 1e6,
            ),
            Fault::Delay { by_s, .. } => format!(
                "answers held {:.0} µs: {misses} of {samples} samples missed the {:.0} µs deadline; {safety_words}",
                by_s * 1e6,
                config.run.deadline_us
            ),
            Fault::Force { force_n, .. } => format!(
                "the controller answered {force_n} N for {samples} samples: {clamped} clamped to ±{} N, {made_zero} \
                 non-finite made zero (by the {}); largest force applied in the run {:.3} N",
                config.mpc.u_max_n,
                if bridge_guards { "bridge" } else { "plant" },
                safety.max_abs_force_applied_n
            ),
            Fault::LinkDelay { by_s, .. } => format!(
                "the bench's remote-link held each state {:.0} µs: {misses} of {samples} samples missed the {:.0} µs \
                 deadline; {safety_words}",
                by_s * 1e6,
                config.run.deadline_us
            ),
            Fault::LinkDrop { .. } => {
                format!("the bench's remote-link sent none of {samples} states: {misses} missed; {safety_words}")
            }
            Fault::CanDrop { .. } | Fault::CanCorrupt { .. } => {
                let c = &self.bus;
                // A board's loop has no can-bridge: the faults act at the drive's socket.
                let (socket, refuser) =
                    if self.board { ("the drive's socket", "the drive") } else { ("can-bridge", "it") };
                format!(
                    "{socket} lost {} frames read and {} written, corrupted {} read; {refuser} refused {} (non-finite \
                     {}, wrong length {}, unknown id {}); {misses} of {samples} samples missed; {safety_words}",
                    c.injected_dropped_rx,
                    c.injected_dropped_tx,
                    c.injected_corrupted,
                    c.non_finite + c.wrong_length + c.unknown_id + c.wrong_format,
                    c.non_finite,
                    c.wrong_length,
                    c.unknown_id,
                )
            }
        }
    }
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
