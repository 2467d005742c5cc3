//! `hil-bench run --fault`: which faults a loop can take, and the signals hil-bench sends on
//! schedule (the faults the processes inject themselves they are handed at their start).

use crate::loops::{LoopKind, Mode};
use hil_core::Config;
use hil_core::fault::{Fault, Target};

/// Refuses a fault the loop cannot take, naming it and why. Kill and stall are signals sent on
/// the wall clock: in lockstep, whose samples come as fast as the processes answer (1 s of plant
/// time can pass in 5 ms), they could never land on the sample they name, so they are refused.
/// Delay and the force faults act on each sample's answer, in both modes.
pub fn check(faults: &[Fault], kind: LoopKind, mode: Mode, config: &Config) -> Result<(), String> {
    let duration_s = config.run.duration_s;
    for fault in faults {
        if mode == Mode::Lockstep && matches!(fault, Fault::Kill { .. } | Fault::Stall { .. }) {
            return Err(format!(
                "--fault {fault}: a signal on the wall clock, and --lockstep has no wall-clock schedule (its samples come \
                 as fast as the processes answer): run it without --lockstep"
            ));
        }
        let bus_fault = matches!(fault, Fault::CanDrop { .. } | Fault::CanCorrupt { .. });
        let present = match fault.target() {
            // The board is not ours: hil-bench can neither signal it nor alter its answers.
            Target::Controller => kind != LoopKind::CanBoard,
            Target::Plant => kind != LoopKind::CanExternal,
            // With a board the drive emulator's socket takes the bus faults.
            Target::Bridge => kind != LoopKind::Sil && (kind != LoopKind::CanBoard || bus_fault),
            Target::Link => config.controller.kind == hil_core::ControllerKind::Remote,
        };
        if !present {
            let why = match (fault.target(), kind) {
                (Target::Bridge, LoopKind::Sil) => "there is no can-bridge in the shared-memory loop (use --mode can)",
                (Target::Bridge, _) => {
                    "there is no can-bridge with --controller bus (can-drop and can-corrupt act on the bus)"
                }
                (Target::Controller, _) => {
                    "the controller is on the CAN bus (--controller bus): hil-bench cannot signal it or alter its answers \
                     (can-drop and can-corrupt act on the bus)"
                }
                (Target::Link, _) => {
                    "there is no remote link: the link's faults need a controller on another computer (--controller remote)"
                }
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

/// Refuses the faults controller-proc injects itself (delay, nan, force) when an external
/// controller stands in its place: nothing would inject them. Kill and stall are signals, sent to
/// the external controller's process group.
pub fn check_external(faults: &[Fault], command: &str) -> Result<(), String> {
    match faults.iter().find(|f| f.target() == Target::Controller && f.injected_by_target()) {
        Some(fault) => Err(format!(
            "--fault {fault}: controller-proc injects this fault into its own answers, and the controller is `{command}` (--controller-cmd); kill:controller and stall:controller act on it"
        )),
        None => Ok(()),
    }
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
