//! What every part of a run agrees on: how the plant is paced and which loop runs.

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
    /// plant-proc's drive emulator <-> CAN bus <-> the controller under test on the bus (a
    /// board, or a program standing in for one: `controller.kind = "bus"`).
    CanBoard,
}

impl LoopKind {
    pub fn on_can(self) -> bool {
        self != LoopKind::Sil
    }
}
