//! The loop's hops: which two timestamps of a sample each measures, their HdrHistograms, and
//! their percentiles for the report.

use hdrhistogram::Histogram;
use hil_core::messages::{BridgeRecord, PlantRecord};
use serde::Serialize;

/// One hop of the loop and the latencies measured on it, ns.
pub struct Hop {
    /// Short name (JSON key, .hlog tag).
    pub name: &'static str,
    /// What is measured, from which timestamp to which.
    pub description: &'static str,
    pub histogram: Histogram<u64>,
}

impl Hop {
    pub(crate) fn new(name: &'static str, description: &'static str) -> Hop {
        Hop { name, description, histogram: Histogram::new_with_bounds(1, 3_600_000_000_000, 3).expect("valid bounds") }
    }

    pub(crate) fn record(&mut self, from_ns: u64, to_ns: u64) {
        if from_ns != 0 && to_ns >= from_ns {
            self.histogram.saturating_record((to_ns - from_ns).max(1));
        }
    }
}

/// Summary of one hop, µs.
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct HopSummary {
    pub name: String,
    pub description: String,
    pub count: u64,
    pub min_us: f64,
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
}

/// The hops of the loop, filled from the plant's records (with `force` filled in by hil-bench
/// for the CAN loop). In the CAN loop the state is "sampled" where can-bridge received the
/// pair's first encoder frame, and sent where the bridge published it.
pub fn hops_from_records(records: &[PlantRecord], can: bool) -> Vec<Hop> {
    let mut hops: Vec<Hop> = SPANS
        .iter()
        .map(|&(name, description)| {
            let description = if can && name == "state_publish" {
                "encoder frame received (bridge, kernel stamp) -> state published by can-bridge"
            } else {
                description
            };
            Hop::new(name, description)
        })
        .collect();
    for r in records {
        for (hop, (from_ns, to_ns)) in hops.iter_mut().zip(spans(r)) {
            hop.record(from_ns, to_ns);
        }
    }
    hops
}

/// The shared-memory loop's hops: name and what is measured.
const SPANS: [(&str, &str); 8] = [
    ("state_to_controller", "state sampled (plant) -> received by the controller"),
    ("state_publish", "state sampled -> sent: the plant catching up to the sample and loaning"),
    ("state_transport", "state sent (plant) -> received by the controller: iceoryx2 and the wait"),
    ("solve", "the controller's step, as it stamps it (received -> sent when it stamps none)"),
    ("force_to_applied", "force sent (controller) -> applied by the plant"),
    ("loop_sample_to_applied", "state sampled -> its force applied: the whole loop"),
    ("loop_overhead_beyond_solve", "the whole loop minus the controller's step: what transport and waiting cost"),
    ("plant_wakeup_lateness", "plant's scheduled sample time -> its wake-up (cyclictest)"),
];

/// (from, to) ns of each hop of [`SPANS`] for one record; (0, 0) where it was not measured
/// (an answer that missed its deadline measures only the wake-up).
fn spans(r: &PlantRecord) -> [(u64, u64); 8] {
    let f = &r.force;
    let lateness = (r.scheduled_ns, r.woke_ns);
    if r.missed != 0 {
        return [(0, 0), (0, 0), (0, 0), (0, 0), (0, 0), (0, 0), (0, 0), lateness];
    }
    let solve_ns = f.step_ns();
    [
        (f.sampled_ns, f.received_ns),
        (f.sampled_ns, f.state_sent_ns),
        (f.state_sent_ns, f.received_ns),
        // Solve time is a duration: counted from 1 so that a 0 ns step still counts.
        (1, 1 + solve_ns),
        (f.sent_ns, r.applied_ns),
        (r.woke_ns, r.applied_ns),
        (r.woke_ns + solve_ns, r.applied_ns),
        lateness,
    ]
}

/// Each hop of one sample, µs, for live traces.
pub fn sample_latencies_us(r: &PlantRecord) -> recorder::Latencies {
    let mut latencies = recorder::Latencies::default();
    for ((name, _), (from, to)) in SPANS.iter().zip(spans(r)) {
        if from != 0 && to >= from {
            latencies.push(name, (to - from) as f64 / 1e3);
        }
    }
    latencies
}

/// The CAN loop's own hops: `records` with `force` filled in, and can-bridge's torque records.
pub fn can_hops(records: &[PlantRecord], torques: &[BridgeRecord]) -> Vec<Hop> {
    let mut to_bridge = Hop::new(
        "can_encoder_to_bridge",
        "plant sampled -> its first encoder frame received by can-bridge (kernel stamp)",
    );
    let mut force_to_frame =
        Hop::new("can_force_to_frame", "force received by can-bridge -> its Set_Input_Torque frame written");
    let mut frame_to_drive =
        Hop::new("can_frame_to_drive", "torque frame written (bridge) -> received by the drive (kernel stamp)");
    let mut drive_read =
        Hop::new("can_drive_read", "torque frame received (kernel stamp) -> read and applied by the drive");
    for t in torques.iter().filter(|t| t.kind == BridgeRecord::TORQUE) {
        force_to_frame.record(t.from_ns, t.to_ns);
    }
    for r in records.iter().filter(|r| r.missed == 0 && r.torque_frame_index > 0) {
        to_bridge.record(r.woke_ns, r.force.sampled_ns);
        if let Some(t) =
            torques.iter().find(|t| t.kind == BridgeRecord::TORQUE && t.torque_frame_index == r.torque_frame_index)
        {
            frame_to_drive.record(t.to_ns, r.torque_frame_rx_ns);
        }
        drive_read.record(r.torque_frame_rx_ns, r.applied_ns);
    }
    vec![to_bridge, force_to_frame, frame_to_drive, drive_read]
}

pub fn summarize(hop: &Hop) -> HopSummary {
    let h = &hop.histogram;
    let us = |ns: u64| ns as f64 / 1e3;
    let empty = h.is_empty();
    HopSummary {
        name: hop.name.into(),
        description: hop.description.into(),
        count: h.len(),
        min_us: if empty { 0.0 } else { us(h.min()) },
        p50_us: us(h.value_at_quantile(0.5)),
        p90_us: us(h.value_at_quantile(0.9)),
        p99_us: us(h.value_at_quantile(0.99)),
        p999_us: us(h.value_at_quantile(0.999)),
        max_us: if empty { 0.0 } else { us(h.max()) },
    }
}
