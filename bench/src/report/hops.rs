//! The loop's hops: which two timestamps of a sample each measures, their HdrHistograms, and
//! their percentiles for the report.

use hdrhistogram::Histogram;
use hil_core::messages::{BridgeRecord, PlantRecord};
use serde::Serialize;

/// One hop of the loop and the latencies measured on it, ns: over the whole run, and per
/// interval of [`Intervals::interval_ns`] (for the .hlog files: latency over time).
pub struct Hop {
    /// Short name (JSON key, .hlog tag).
    pub name: &'static str,
    /// What is measured, from which timestamp to which.
    pub description: &'static str,
    pub histogram: Histogram<u64>,
    pub intervals: Intervals,
}

/// Where intervals are counted from, and how long each is.
#[derive(Clone, Copy, Debug)]
pub struct IntervalClock {
    /// Sample 0's time, ns.
    pub start_ns: u64,
    /// run.hlog_interval_s, ns.
    pub interval_ns: u64,
}

/// A hop's latencies interval by interval: the current interval's histogram, and each finished
/// one compressed (V2 deflate: what HdrHistogram's log readers expect), a few hundred bytes.
pub struct Intervals {
    pub clock: IntervalClock,
    /// The current interval's index (from sample 0) and its histogram.
    index: u64,
    current: Histogram<u64>,
    /// Finished intervals: index, compressed histogram.
    pub finished: Vec<(u64, Vec<u8>)>,
}

/// A latency histogram from 1 ns to an hour, 3 significant digits.
fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 3_600_000_000_000, 3).expect("valid bounds")
}

impl Intervals {
    fn new(clock: IntervalClock) -> Intervals {
        Intervals { clock, index: 0, current: histogram(), finished: Vec::new() }
    }

    fn record(&mut self, at_ns: u64, value_ns: u64) {
        // Records come in time order; one out of order stays in the current interval.
        let index = at_ns.saturating_sub(self.clock.start_ns) / self.clock.interval_ns.max(1);
        if index > self.index {
            self.close();
            self.index = index;
        }
        self.current.saturating_record(value_ns);
    }

    /// Compresses the current interval into `finished` (an empty one is left out).
    fn close(&mut self) {
        if self.current.is_empty() {
            return;
        }
        let mut bytes = Vec::new();
        let mut serializer = hdrhistogram::serialization::V2DeflateSerializer::new();
        if hdrhistogram::serialization::Serializer::serialize(&mut serializer, &self.current, &mut bytes).is_ok() {
            self.finished.push((self.index, bytes));
        }
        self.current.reset();
    }

    /// Every interval, the current one closed.
    pub fn finish(&mut self) -> &[(u64, Vec<u8>)] {
        self.close();
        &self.finished
    }
}

impl Hop {
    pub(crate) fn new(name: &'static str, description: &'static str, clock: IntervalClock) -> Hop {
        Hop { name, description, histogram: histogram(), intervals: Intervals::new(clock) }
    }

    /// The latency from `from_ns` to `to_ns` of the sample at `at_ns`.
    pub(crate) fn record(&mut self, at_ns: u64, from_ns: u64, to_ns: u64) {
        if from_ns != 0 && to_ns >= from_ns {
            let value_ns = (to_ns - from_ns).max(1);
            self.histogram.saturating_record(value_ns);
            self.intervals.record(at_ns, value_ns);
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
pub fn hops_from_records(records: &[PlantRecord], can: bool, clock: IntervalClock) -> Vec<Hop> {
    let mut hops: Vec<Hop> = SPANS
        .iter()
        .map(|&(name, description)| {
            let description = if can && name == "state_publish" {
                "encoder frame received (bridge, kernel stamp) -> state published by can-bridge"
            } else {
                description
            };
            Hop::new(name, description, clock)
        })
        .collect();
    for r in records {
        for (hop, (from_ns, to_ns)) in hops.iter_mut().zip(spans(r)) {
            hop.record(r.scheduled_ns, from_ns, to_ns);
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
pub fn can_hops(records: &[PlantRecord], torques: &[BridgeRecord], clock: IntervalClock) -> Vec<Hop> {
    let mut to_bridge = Hop::new(
        "can_encoder_to_bridge",
        "plant sampled -> its first encoder frame received by can-bridge (kernel stamp)",
        clock,
    );
    let mut force_to_frame =
        Hop::new("can_force_to_frame", "force received by can-bridge -> its Set_Input_Torque frame written", clock);
    let mut frame_to_drive =
        Hop::new("can_frame_to_drive", "torque frame written (bridge) -> received by the drive (kernel stamp)", clock);
    let mut drive_read =
        Hop::new("can_drive_read", "torque frame received (kernel stamp) -> read and applied by the drive", clock);
    for t in torques.iter().filter(|t| t.kind == BridgeRecord::TORQUE) {
        force_to_frame.record(t.from_ns, t.from_ns, t.to_ns);
    }
    for r in records.iter().filter(|r| r.missed == 0 && r.torque_frame_index > 0) {
        to_bridge.record(r.scheduled_ns, r.woke_ns, r.force.sampled_ns);
        if let Some(t) =
            torques.iter().find(|t| t.kind == BridgeRecord::TORQUE && t.torque_frame_index == r.torque_frame_index)
        {
            frame_to_drive.record(r.scheduled_ns, t.to_ns, r.torque_frame_rx_ns);
        }
        drive_read.record(r.scheduled_ns, r.torque_frame_rx_ns, r.applied_ns);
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
