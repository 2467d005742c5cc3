//! The CAN loop's part of the report: can-bridge's frame counters and safety actions.

use hil_core::messages::{BridgeRecord, BusCounters, PlantRecord};
use serde::Serialize;

/// What can-bridge saw and did (CAN loop).
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct CanSummary {
    pub interface: String,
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
    /// States can-bridge published, torque frames it sent, forces it clamped to u_max_n.
    pub states_published: u64,
    pub torque_frames: u64,
    pub forces_clamped: u64,
    /// Safety actions of the bridge: (seconds after sample 0, what).
    pub events: Vec<(f64, String)>,
    /// The emulated drive's watchdog expired at this time (seconds after sample 0).
    pub drive_watchdog_at_s: Option<f64>,
}

impl CanSummary {
    pub fn new(interface: &str, bridge: &[BridgeRecord], plant: &[PlantRecord], start_ns: u64) -> CanSummary {
        let at = |ns: u64| (ns as f64 - start_ns as f64) * 1e-9;
        let counters = bridge
            .iter()
            .rev()
            .find(|b| b.kind == BridgeRecord::EVENT_EXIT || b.kind == BridgeRecord::STATE)
            .map_or(BusCounters::default(), |b| b.counters);
        let events = bridge
            .iter()
            .filter_map(|b| {
                let what = match b.kind {
                    BridgeRecord::EVENT_FORCE_TIMEOUT => "no force within can.force_timeout_s: zero torque, drive idle",
                    BridgeRecord::EVENT_DRIVE_FAULT => "drive fault or bus off: zero torque, drive idle",
                    BridgeRecord::EVENT_STOPPED => "stopped: zero torque, drive idle",
                    _ => return None,
                };
                Some((at(b.from_ns), what.to_string()))
            })
            .collect();
        let watchdog = plant.iter().find(|r| r.axis_error & 0x800 != 0).map(|r| at(r.scheduled_ns));
        CanSummary {
            interface: interface.into(),
            frames_used: counters.used,
            frames_unknown_id: counters.unknown_id,
            frames_wrong_length: counters.wrong_length,
            frames_non_finite: counters.non_finite,
            injected_dropped_rx: counters.injected_dropped_rx,
            injected_dropped_tx: counters.injected_dropped_tx,
            injected_corrupted: counters.injected_corrupted,
            frames_wrong_format: counters.wrong_format,
            error_frames: counters.error_frames,
            bus_off: counters.bus_off,
            states_published: bridge.iter().filter(|b| b.kind == BridgeRecord::STATE).count() as u64,
            torque_frames: bridge.iter().filter(|b| b.kind == BridgeRecord::TORQUE).count() as u64,
            forces_clamped: bridge
                .iter()
                .filter(|b| b.kind == BridgeRecord::TORQUE && b.force_flags & hil_core::safety::CLAMPED != 0)
                .count() as u64,
            events,
            drive_watchdog_at_s: watchdog,
        }
    }
}
