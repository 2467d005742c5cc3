//! The messages the processes exchange over iceoryx2: fixed size, `#[repr(C)]`, no heap, each
//! with an explicit type name so that a process built with another layout is refused.
//!
//! Timestamps are CLOCK_MONOTONIC nanoseconds of this host (see [`crate::rt::now_ns`]): a hop's
//! latency is the difference of two of them, which is only meaningful on one host.

use iceoryx2::prelude::ZeroCopySend;

/// The plant's state at one control sample (plant-proc -> controller-proc).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("pendulum_hil::StateMsg/v1")]
pub struct StateMsg {
    /// Control sample k ([`StateMsg::REHEARSAL_SEQ`]: the rehearsal state, before START).
    pub seq: u64,
    /// When the state was sampled, ns.
    pub sampled_ns: u64,
    /// When the message was sent, ns.
    pub sent_ns: u64,
    /// [y m, y_dot m/s, theta rad, theta_dot rad/s].
    pub state: [f64; 4],
}

/// The controller's answer to one state (controller-proc -> plant-proc).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("pendulum_hil::ForceMsg/v2")]
pub struct ForceMsg {
    /// The sample k this force answers.
    pub seq: u64,
    /// The state's sampling time, copied, ns.
    pub sampled_ns: u64,
    /// When the plant sent the state, copied, ns.
    pub state_sent_ns: u64,
    /// When the controller received the state, ns.
    pub received_ns: u64,
    /// When the controller sent this force, ns.
    pub sent_ns: u64,
    /// Force to apply, N.
    pub force_n: f64,
    /// The controller's step, ns (0: the bench counts from received_ns to sent_ns).
    pub solve_ns: u64,
    /// How the force was computed: a `ForceMsg::PATH_*` code (5 external; 100 and up a user's own).
    pub path: u32,
    /// Solver iterations of this step (0 where nothing iterates).
    pub iterations: u32,
}

/// What the plant did in one control period (plant-proc -> hil-bench).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("pendulum_hil::PlantRecord/v6")]
pub struct PlantRecord {
    /// Control sample k.
    pub seq: u64,
    /// Scheduled time of the sample, ns.
    pub scheduled_ns: u64,
    /// When the plant woke up for it (lateness = woke - scheduled), ns.
    pub woke_ns: u64,
    /// The state sampled at k.
    pub state: [f64; 4],
    /// The force that answered sample k, or the held one after a miss, N.
    pub force_n: f64,
    /// The answer as the controller sent it (the bench relates it to the force message).
    pub force: ForceMsg,
    /// When the plant applied the answer, ns (0 when it missed its deadline).
    pub applied_ns: u64,
    /// 1 when the answer missed its deadline (or never came): the previous force was kept.
    pub missed: u32,
    /// 1 when the force was zeroed by the safe state.
    pub safe: u32,
    /// What the actuator did to the answer ([`crate::safety`] flags: clamped, non-finite made
    /// zero, zeroed after the force timeout or by the safe state); 0 when applied as sent.
    pub force_flags: u32,
    /// [`PlantRecord::SAMPLE`], or how the plant's loop ended (its last record, `seq` the number
    /// of sample records it sent): [`PlantRecord::EXIT_COMPLETED`] and the others.
    pub kind: u32,
    /// Friction at the sample: Coulomb, viscous, normal, N.
    pub friction_n: [f64; 3],
    /// CAN loop: the number of the torque frame that answered (counting from 1 every
    /// Set_Input_Torque the drive received); 0 in the shared-memory loop or after a miss.
    pub torque_frame_index: u64,
    /// CAN loop: the kernel's receive timestamp of that frame, ns (0 otherwise).
    pub torque_frame_rx_ns: u64,
    /// CAN loop: the emulated drive's axis state and axis error at the end of the period.
    pub axis_state: u32,
    pub axis_error: u32,
    /// CAN loop: when the sample's second encoder frame (the pendulum's) was written, ns: from
    /// here a controller on the bus has all of the sample (0 otherwise).
    pub estimates_sent_ns: u64,
}

impl PlantRecord {
    /// One sample's record.
    pub const SAMPLE: u32 = 0;
    /// The plant's last record: its loop ran every planned sample (it then waits for STOP, so
    /// that its records outlive a hil-bench that has not taken them yet).
    pub const EXIT_COMPLETED: u32 = 1;
    /// The plant's last record: STOP came before its last sample.
    pub const EXIT_STOPPED: u32 = 2;
    /// The plant's last record: hil-bench went away.
    pub const EXIT_BENCH_GONE: u32 = 3;
    /// The plant's last record: its loop failed (what failed is on its stderr).
    pub const EXIT_FAILED: u32 = 4;
    /// The plant's last record: its force timeout latched zero force and `run.force_timeout_fails`
    /// ended the loop at that sample (it then waits for STOP, as after its last sample).
    pub const EXIT_ACTUATOR_OFF: u32 = 5;
    /// The plant's last record: in lockstep, SAFE (a stalled or dead controller, Ctrl-C) ended
    /// the loop at the sample it came in (lockstep has no time to go on in; it then waits for
    /// STOP, so that hil-bench takes every record).
    pub const EXIT_SAFE: u32 = 6;

    /// The last record of a plant that sent `sent` sample records and ended as `kind`.
    pub fn exit(kind: u32, sent: u64, now_ns: u64) -> PlantRecord {
        PlantRecord { kind, seq: sent, scheduled_ns: now_ns, woke_ns: now_ns, ..PlantRecord::default() }
    }

    /// Whether this is the plant's last record rather than a sample's.
    pub fn is_exit(&self) -> bool {
        self.kind != Self::SAMPLE
    }

    /// Whether this last record ends a loop that will send nothing more and waits for STOP
    /// (every sample run, the force timeout with `run.force_timeout_fails`, a lockstep loop ended
    /// by SAFE); the others answer STOP, a lost hil-bench or a failure, and the process exits.
    pub fn waits_for_stop(&self) -> bool {
        self.is_exit() && matches!(self.kind, Self::EXIT_COMPLETED | Self::EXIT_ACTUATOR_OFF | Self::EXIT_SAFE)
    }

    /// How a plant's loop ended, in words.
    pub fn exit_name(kind: u32) -> &'static str {
        match kind {
            Self::EXIT_COMPLETED => "ran every sample",
            Self::EXIT_STOPPED => "stopped by STOP",
            Self::EXIT_BENCH_GONE => "hil-bench went away",
            Self::EXIT_FAILED => "its loop failed",
            Self::EXIT_ACTUATOR_OFF => "its force timeout latched zero force",
            Self::EXIT_SAFE => "the safe state ended its lockstep loop",
            _ => "unknown",
        }
    }
}

/// Frames can-bridge took off the bus, used and refused by reason (counts since its start).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("pendulum_hil::BusCounters/v2")]
pub struct BusCounters {
    /// Encoder estimates and heartbeats of our nodes, used.
    pub used: u64,
    /// Frames of other nodes or of commands the bridge does not read (including its own kind
    /// sent by someone else).
    pub unknown_id: u64,
    /// Frames of ours with the wrong payload length.
    pub wrong_length: u64,
    /// Frames of ours carrying NaN or infinite values.
    pub non_finite: u64,
    /// Extended-id and remote-request frames.
    pub wrong_format: u64,
    /// Error frames from the CAN controller.
    pub error_frames: u64,
    /// Bus-off error frames among them.
    pub bus_off: u64,
    /// Injected faults (`--fault can-drop:…`, `can-corrupt:…`): frames read and thrown away,
    /// frames not written, frames read with a payload bit flipped.
    pub injected_dropped_rx: u64,
    pub injected_dropped_tx: u64,
    pub injected_corrupted: u64,
}

/// What can-bridge did: one record per state published, per torque frame sent, and per event
/// (can-bridge -> hil-bench).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("pendulum_hil::BridgeRecord/v3")]
pub struct BridgeRecord {
    /// [`BridgeRecord::STATE`], [`BridgeRecord::TORQUE`] or one of the events.
    pub kind: u32,
    /// State: its sample number. Torque: the force's sample number, or u64::MAX for a zero
    /// torque the bridge sent on its own (start, stop, timeout, fault).
    pub seq: u64,
    /// Torque: torque frames sent so far, this one included.
    pub torque_frame_index: u64,
    /// State: the kernel receive time of the pair's first encoder frame. Torque: when the
    /// force was received. Events: when it happened. ns.
    pub from_ns: u64,
    /// State: when it was published. Torque: when the frame was written. ns.
    pub to_ns: u64,
    /// Torque: the torque sent, N m.
    pub torque_nm: f64,
    /// State: the state published [y m, y_dot m/s, theta rad, theta_dot rad/s].
    pub state: [f64; 4],
    /// Torque: what the bridge did to the controller's force ([`crate::safety`] flags: clamped
    /// to u_max_n, non-finite made zero); 0 when it passed unchanged.
    pub force_flags: u32,
    /// The cart drive's last heartbeat: axis state and axis error.
    pub axis_state: u32,
    pub axis_error: u32,
    /// The bus so far.
    pub counters: BusCounters,
}

impl BridgeRecord {
    pub const STATE: u32 = 1;
    pub const TORQUE: u32 = 2;
    /// No force answered a state within `can.force_timeout_s`: zero torque, drive idle.
    pub const EVENT_FORCE_TIMEOUT: u32 = 10;
    /// The drive reported an axis error, or the bus went off: zero torque, drive idle.
    pub const EVENT_DRIVE_FAULT: u32 = 11;
    /// The bridge stopped (STOP or SAFE): zero torque, drive idle.
    pub const EVENT_STOPPED: u32 = 12;
    /// Sent at exit with the final counters.
    pub const EVENT_EXIT: u32 = 13;
    /// The drive emulator's final counters, when the controller is on the bus itself (there is
    /// no bridge): `counters` the frames it took off the bus, `torque_frame_index` the
    /// Set_Input_Torque frames it received, `seq` those it clamped to its torque limit.
    pub const DRIVE_EXIT: u32 = 14;
}

/// What the bench's remote-link did: one record per answer it carried back from the target, and
/// one per event (remote-link -> hil-bench). Stamps of two clocks are never mixed: `state_put_ns`
/// and `force_taken_ns` are the bench's, `target_turn_ns` a duration the target measured on its own.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("pendulum_hil::LinkRecord/v2")]
pub struct LinkRecord {
    /// [`LinkRecord::ANSWER`] or one of the events.
    pub kind: u32,
    /// Answer: the sample it answers.
    pub seq: u64,
    /// Answer: when the link put the state on the network (t1), ns, bench clock. Events: when
    /// it happened.
    pub state_put_ns: u64,
    /// Answer: when the link took the force off the network (t4), ns, bench clock.
    pub force_taken_ns: u64,
    /// Answer: the target's whole turn, state taken off the network to force put on it
    /// (t3 - t2), ns, target clock.
    pub target_turn_ns: u64,
    /// Answer: the controller's own step within that turn, ns.
    pub step_ns: u64,
    /// States put on the network so far.
    pub states_put: u64,
    /// Forces taken off the network so far (those carried to the plant and the others).
    pub forces_taken: u64,
    /// Forces that answered no state the link still remembered (too late, or unknown), dropped.
    pub forces_unmatched: u64,
    /// Samples of another type or length, refused.
    pub refused: u64,
    /// Injected faults: states withheld (`drop:link`), states held back (`delay:link`).
    pub dropped_by_fault: u64,
    pub delayed_by_fault: u64,
    /// Join queries with a wrong token, refused.
    pub wrong_tokens: u64,
    /// Join queries with the right token refused because a target had already joined.
    pub joins_already_joined: u64,
    /// Join queries with the right token refused because another target was joining.
    pub joins_another_joining: u64,
}

impl LinkRecord {
    pub const ANSWER: u32 = 1;
    /// A target joined.
    pub const EVENT_JOINED: u32 = 10;
    /// A join with a wrong token was refused.
    pub const EVENT_WRONG_TOKEN: u32 = 11;
    /// The target left (its liveliness token is gone: it exited, or the network failed).
    pub const EVENT_TARGET_LEFT: u32 = 12;
    /// Sent at exit with the final counters.
    pub const EVENT_EXIT: u32 = 13;
    /// A join with the right token was refused: a target had joined, or another was joining.
    pub const EVENT_JOIN_REFUSED: u32 = 14;
}

/// Commands from hil-bench to the processes.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("pendulum_hil::Command/v1")]
pub struct Command {
    /// 1 START, 2 SAFE, 3 STOP or 4 REHEARSE ([`Command::START`], [`Command::SAFE`],
    /// [`Command::STOP`], [`Command::REHEARSE`]).
    pub kind: u32,
    /// For START: the time of sample 0, ns. For STOP: how the run ended at the bench, one of the
    /// `END_` codes (the processes ignore it; remote-link passes it to the target's `join`).
    pub start_ns: u64,
}

impl Command {
    /// Begin the run: sample 0 is at `start_ns`.
    pub const START: u32 = 1;
    /// Go to the safe state: zero force, keep running until STOP.
    pub const SAFE: u32 = 2;
    /// End the run and exit.
    pub const STOP: u32 = 3;
    /// Before START: publish one rehearsal state ([`StateMsg::REHEARSAL_SEQ`]), which the
    /// controller answers as any other, untimed; its answer is never applied.
    pub const REHEARSE: u32 = 4;
    /// To remote-link only (the others ignore it): signal `start_ns` (SIGKILL, SIGSTOP, SIGCONT)
    /// to the controller on the target (a fault's `kill:controller`, `stall:controller`).
    pub const SIGNAL_TARGET: u32 = 20;
    /// STOP's code: the run reached its planned end (0: what a STOP without a code says).
    pub const END_COMPLETED: u64 = 0;
    /// STOP's code: hil-bench was interrupted (Ctrl-C, SIGTERM).
    pub const END_INTERRUPTED: u64 = 1;
    /// STOP's code: a process died or failed, a tap failed, or the loop never started.
    pub const END_FAILED: u64 = 2;
    /// STOP's code: the pendulum fell, and `run.stop_on_fall` ended the run.
    pub const END_FELL: u64 = 3;
    /// STOP's code: the run ended before its planned end otherwise (a force timeout latched zero
    /// force, the plant's records were lost).
    pub const END_SHORT: u64 = 4;

    /// What a STOP's code says, in words ending a sentence "the bench ended the run: ...".
    pub fn end_words(code: u64) -> &'static str {
        match code {
            Command::END_COMPLETED => "completed",
            Command::END_INTERRUPTED => "interrupted at the bench (Ctrl-C or SIGTERM to hil-bench run)",
            Command::END_FAILED => {
                "a process of the bench's failed or died, or the loop never started (the bench's report says which)"
            }
            Command::END_FELL => "the pendulum fell (run.stop_on_fall)",
            Command::END_SHORT => "ended before its planned end (the bench's report says why)",
            _ => "ended early, for a reason this build does not know",
        }
    }
}

impl StateMsg {
    /// The seq of the rehearsal state: sent before START so that a controller's first pass
    /// through its own code (an interpreter warming up, a first allocation) is not sample 0's.
    pub const REHEARSAL_SEQ: u64 = u64::MAX;
}

impl ForceMsg {
    /// MPC: the unconstrained minimizer met every constraint.
    pub const PATH_FAST: u32 = 0;
    /// MPC: Clarabel solved the constrained QP.
    pub const PATH_CLARABEL: u32 = 1;
    /// No answer could be computed (a solver failed, a non-finite state): the force is held.
    pub const PATH_FAILED: u32 = 2;
    /// No controller (`controller.kind = "none"`): zero force, nothing solved.
    pub const PATH_NONE: u32 = 3;
    /// The built-in LQR.
    pub const PATH_LQR: u32 = 4;
    /// An external controller (`--controller-cmd`) that says nothing of how it computed.
    pub const PATH_EXTERNAL: u32 = 5;
    /// MPC: the dense dual active-set method solved the constrained QP.
    pub const PATH_ACTIVE_SET: u32 = 6;
    /// Codes from this one up are an external controller's own (reported as "user").
    pub const PATH_USER: u32 = 100;

    /// The controller's step, ns: as it stamped it in `solve_ns`, or from receipt to send when it
    /// stamped none (an external controller may leave `solve_ns` 0).
    pub fn step_ns(&self) -> u64 {
        if self.solve_ns == 0 && self.received_ns != 0 {
            self.sent_ns.saturating_sub(self.received_ns)
        } else {
            self.solve_ns
        }
    }

    /// The report's name of a path code.
    pub fn path_name(code: u32) -> &'static str {
        match code {
            Self::PATH_FAST => "fast",
            Self::PATH_CLARABEL => "clarabel",
            Self::PATH_ACTIVE_SET => "active-set",
            Self::PATH_FAILED => "failed",
            Self::PATH_NONE => "none",
            Self::PATH_LQR => "lqr",
            Self::PATH_EXTERNAL => "external",
            c if c >= Self::PATH_USER => "user",
            _ => "unknown",
        }
    }
}
