//! The CAN loop's part of the report: can-bridge's frame counters and safety actions (with the
//! controller on the bus itself: the drive emulator's counters).

use hil_core::messages::{BridgeRecord, BusCounters, PlantRecord};
use serde::Serialize;

/// What can-bridge saw and did (CAN loop).
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct CanSummary {
    pub interface: String,
    /// Who counted the frames: "can-bridge", or "the drive emulator" when the controller is on
    /// the bus itself (its frames are the ones counted).
    pub counted_by: String,
    /// Frames taken off the bus, used and refused by reason (can-bridge's final counts).
    pub frames_used: u64,
    pub frames_unknown_id: u64,
    pub frames_wrong_length: u64,
    pub frames_non_finite: u64,
    /// Injected bus faults (`--fault can-drop:…`, `can-corrupt:…`): frames can-bridge read and
    /// threw away, did not write, read with a bit flipped.
    pub injected_dropped_rx: u64,
    pub injected_dropped_tx: u64,
    pub injected_corrupted: u64,
    pub frames_wrong_format: u64,
    pub error_frames: u64,
    pub bus_off: u64,
    /// States can-bridge published, torque frames it sent, forces it clamped to u_max_n (with
    /// the controller on the bus: the torque frames the drive received, and those it clamped to
    /// its limit, u_max_n times the pulley radius).
    pub states_published: u64,
    pub torque_frames: u64,
    pub forces_clamped: u64,
    /// Safety actions of the bridge: (seconds after sample 0, what).
    pub events: Vec<(f64, String)>,
    /// The emulated drive's watchdog expired at this time (seconds after sample 0).
    pub drive_watchdog_at_s: Option<f64>,
}

/// Safety events of the bridge the report lists at most (the rest are counted).
pub const EVENTS_KEPT: usize = 1000;

/// What can-bridge saw and did, fed record by record, in constant memory.
#[derive(Default)]
pub struct CanStats {
    start_ns: u64,
    /// The bridge's last counters (its exit record's, or its latest state's).
    pub counters: BusCounters,
    exited: bool,
    states_published: u64,
    torque_frames: u64,
    forces_clamped: u64,
    events: Vec<(f64, String)>,
    events_not_kept: u64,
    drive_watchdog_at_s: Option<f64>,
    /// The controller is on the bus itself: the drive emulator counts.
    board: bool,
}

impl CanStats {
    /// `board`: the controller is on the bus itself, and the drive emulator counts the frames.
    pub fn new(start_ns: u64, board: bool) -> CanStats {
        CanStats { start_ns, board, ..CanStats::default() }
    }

    fn at(&self, ns: u64) -> f64 {
        (ns as f64 - self.start_ns as f64) * 1e-9
    }

    pub fn bridge(&mut self, b: &BridgeRecord) {
        match b.kind {
            BridgeRecord::EVENT_EXIT => {
                self.counters = b.counters;
                self.exited = true;
            }
            BridgeRecord::DRIVE_EXIT => {
                self.counters = b.counters;
                self.exited = true;
                self.torque_frames = b.torque_frame_index;
                self.forces_clamped = b.seq;
            }
            // After its exit record no state changes its final counts.
            BridgeRecord::STATE => {
                self.states_published += 1;
                if !self.exited {
                    self.counters = b.counters;
                }
            }
            BridgeRecord::TORQUE => {
                self.torque_frames += 1;
                self.forces_clamped += u64::from(b.force_flags & hil_core::safety::CLAMPED != 0);
            }
            _ => {}
        }
        let what = match b.kind {
            BridgeRecord::EVENT_FORCE_TIMEOUT => "no force within can.force_timeout_s: zero torque, drive idle",
            BridgeRecord::EVENT_DRIVE_FAULT => "drive fault or bus off: zero torque, drive idle",
            BridgeRecord::EVENT_STOPPED => "stopped: zero torque, drive idle",
            _ => return,
        };
        if self.events.len() < EVENTS_KEPT {
            self.events.push((self.at(b.from_ns), what.to_string()));
        } else {
            self.events_not_kept += 1;
        }
    }

    /// The bridge's exit record has come (its final counters).
    pub fn exited(&self) -> bool {
        self.exited
    }

    /// One of the drive emulator's records.
    pub fn record(&mut self, r: &PlantRecord) {
        if r.axis_error & 0x800 != 0 && self.drive_watchdog_at_s.is_none() {
            self.drive_watchdog_at_s = Some(self.at(r.scheduled_ns));
        }
    }

    pub fn finish(&self, interface: &str) -> CanSummary {
        let c = &self.counters;
        let mut events = self.events.clone();
        if let (true, Some(&(last_s, _))) = (self.events_not_kept > 0, self.events.last()) {
            events.push((last_s, format!("and {} more events after this one, not listed", self.events_not_kept)));
        }
        CanSummary {
            interface: interface.into(),
            counted_by: if self.board { "the drive emulator" } else { "can-bridge" }.into(),
            frames_used: c.used,
            frames_unknown_id: c.unknown_id,
            frames_wrong_length: c.wrong_length,
            frames_non_finite: c.non_finite,
            injected_dropped_rx: c.injected_dropped_rx,
            injected_dropped_tx: c.injected_dropped_tx,
            injected_corrupted: c.injected_corrupted,
            frames_wrong_format: c.wrong_format,
            error_frames: c.error_frames,
            bus_off: c.bus_off,
            states_published: self.states_published,
            torque_frames: self.torque_frames,
            forces_clamped: self.forces_clamped,
            events,
            drive_watchdog_at_s: self.drive_watchdog_at_s,
        }
    }
}
