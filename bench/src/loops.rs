//! What every part of a run agrees on: how the plant is paced, which loop runs, and the records
//! hil-bench collected from the run's channels.

use hil_core::messages::{BridgeRecord, ForceMsg, PlantRecord};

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
    pub fn on_can(self) -> bool {
        self != LoopKind::Sil
    }
}

/// What hil-bench's taps took off the run's channels.
pub struct Records {
    /// When sample 0 was due, ns (CLOCK_MONOTONIC).
    pub start_ns: u64,
    /// The plant's record of each sample (in the CAN loop, with the controller's force filled
    /// in; with a real drive, made from the bridge's states).
    pub plant: Vec<PlantRecord>,
    /// can-bridge's records (CAN loop only).
    pub bridge: Vec<BridgeRecord>,
    /// The controller's answers, by sample number, as the force tap saw them.
    pub answers: Vec<Option<ForceMsg>>,
}
