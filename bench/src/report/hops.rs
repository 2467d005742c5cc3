//! The loop's hops: which two timestamps of a sample each measures, their HdrHistograms, and
//! their percentiles for the report.

use hdrhistogram::Histogram;
use hdrhistogram::serialization::V2DeflateSerializer;
use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use hil_core::messages::{BridgeRecord, LinkRecord, PlantRecord};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// One hop of the loop and the latencies measured on it, ns: over the whole run, and per
/// interval of the clock's `interval_ns` (its .hlog file, written as each interval ends: latency
/// over time).
pub struct Hop {
    /// Short name (JSON key, .hlog tag).
    pub name: &'static str,
    /// What is measured, from which timestamp to which.
    pub description: &'static str,
    pub histogram: Histogram<u64>,
    pub intervals: Intervals,
    /// Spans whose end came before their start (two stamps that disagree): left out of the
    /// histogram, counted here, never read as 0.
    pub not_positive: u64,
}

/// Where intervals are counted from, and how long each is.
#[derive(Clone, Copy, Debug)]
pub struct IntervalClock {
    /// Sample 0's time, ns.
    pub start_ns: u64,
    /// run.hlog_interval_s, ns.
    pub interval_ns: u64,
}

/// A hop's latencies interval by interval: the current interval's histogram, each finished one
/// appended to the hop's interval log (none without a report file: then nothing is kept).
pub struct Intervals {
    pub clock: IntervalClock,
    /// The current interval's index (from sample 0) and its histogram.
    index: u64,
    current: Histogram<u64>,
    log: Option<IntervalLog>,
    /// Intervals written.
    pub written: u64,
}

/// A hop's .hlog file, as it is written: HdrHistogram's interval-log format, each interval
/// compressed (V2 deflate: what HdrHistogram's log readers in Java, Python and Go expect).
struct IntervalLog {
    out: crate::output::Streamed,
    serializer: V2DeflateSerializer,
    path: PathBuf,
    /// The hop's name, each interval's tag.
    tag: &'static str,
    /// The first write that failed (the run goes on; the file is then not committed).
    failed: Option<String>,
}

/// A latency histogram from 1 ns to an hour, 3 significant digits, its memory (264 KiB) touched
/// now: a run's memory is then the same after a minute and after a day, however its tail grows.
fn histogram() -> Histogram<u64> {
    let mut h = Histogram::new_with_bounds(1, 3_600_000_000_000, 3).expect("valid bounds");
    h.reset();
    h
}

impl Intervals {
    fn new(clock: IntervalClock) -> Intervals {
        Intervals { clock, index: 0, current: histogram(), log: None, written: 0 }
    }

    fn record(&mut self, at_ns: u64, value_ns: u64) {
        if self.log.is_none() {
            return;
        }
        self.advance_to(at_ns);
        self.current.saturating_record(value_ns);
    }

    /// Closes the intervals that ended before `at_ns`, those with no sample of this hop included
    /// (every sample of a second missed has no solve): the log's timeline has no hole. Records
    /// come in time order; one out of order stays in the current interval.
    fn advance_to(&mut self, at_ns: u64) {
        let index = at_ns.saturating_sub(self.clock.start_ns) / self.clock.interval_ns.max(1);
        while self.index < index {
            self.close();
            self.index += 1;
        }
    }

    /// Appends the current interval to the log (empty ones only once the hop has had a sample).
    fn close(&mut self) {
        let written = self.written;
        let Some(log) = self.log.as_mut().filter(|_| written > 0 || !self.current.is_empty()) else {
            return;
        };
        let interval_ns = self.clock.interval_ns;
        if log.failed.is_none() {
            let tag = Tag::new(log.tag);
            let written = IntervalLogWriterBuilder::new()
                .begin_log_with(&mut log.out, &mut log.serializer)
                .map_err(|e| e.to_string())
                .and_then(|mut w| {
                    w.write_histogram(
                        &self.current,
                        Duration::from_nanos(self.index * interval_ns),
                        Duration::from_nanos(interval_ns),
                        tag,
                    )
                    .map_err(|e| e.to_string())
                });
            match written {
                Ok(()) => self.written += 1,
                Err(e) => log.failed = Some(e),
            }
        }
        self.current.reset();
    }
}

impl Hop {
    pub(crate) fn new(name: &'static str, description: &'static str, clock: IntervalClock) -> Hop {
        Hop { name, description, histogram: histogram(), intervals: Intervals::new(clock), not_positive: 0 }
    }

    /// The latency from `from_ns` to `to_ns` of the sample at `at_ns`.
    pub(crate) fn record(&mut self, at_ns: u64, from_ns: u64, to_ns: u64) {
        if from_ns != 0 && to_ns >= from_ns {
            let value_ns = (to_ns - from_ns).max(1);
            self.histogram.saturating_record(value_ns);
            self.intervals.record(at_ns, value_ns);
        } else if from_ns != 0 && to_ns != 0 {
            self.not_positive += 1;
        }
    }

    /// Starts this hop's interval log at `path` (`<stem>.<hop>.hlog`), its header written now.
    fn open_log(&mut self, path: PathBuf) -> anyhow::Result<()> {
        use anyhow::Context;
        // An interval is a few hundred bytes: a 4 KiB buffer is in use from the first seconds.
        let mut out = crate::output::Streamed::with_buffer(&path, 4096)?;
        let mut serializer = V2DeflateSerializer::new();
        let clock = self.intervals.clock;
        IntervalLogWriterBuilder::new()
            .add_comment(&format!("pendulum-hil hop {}: {} (values in ns)", self.name, self.description))
            // The log starts at sample 0, on the wall clock (the intervals count from there).
            .with_start_time(
                std::time::SystemTime::now()
                    - Duration::from_nanos(hil_core::rt::now_ns().saturating_sub(clock.start_ns.max(1))),
            )
            .begin_log_with(&mut out, &mut serializer)
            .with_context(|| format!("starting the interval log {}", path.display()))?;
        // Each interval is compressed with a fresh zlib state of about 300 KiB, which glibc first
        // maps and frees, then (its threshold raised) keeps on the heap: settle that now, not at
        // some second of the run, so that a run's peak memory is the same after a minute and a day.
        for _ in 0..2 {
            let mut scratch = Vec::new();
            let _ = hdrhistogram::serialization::Serializer::serialize(
                &mut serializer,
                &self.intervals.current,
                &mut scratch,
            );
        }
        self.intervals.log = Some(IntervalLog { out, serializer, path, tag: self.name, failed: None });
        Ok(())
    }

    /// Closes the intervals up to the run's end at `end_ns` (a hop with no sample in the run's
    /// last seconds, after a latched force timeout say, still has them) and puts the log under
    /// its name; returns its path.
    fn finish_log(&mut self, end_ns: u64) -> anyhow::Result<Option<PathBuf>> {
        if self.intervals.log.is_some() {
            self.intervals.advance_to(end_ns.saturating_sub(1));
        }
        self.intervals.close();
        let Some(log) = self.intervals.log.take() else {
            return Ok(None);
        };
        if let Some(why) = log.failed {
            anyhow::bail!("writing {}: {why}", log.path.display());
        }
        log.out.commit()?;
        Ok(Some(log.path))
    }
}

/// The hops of a loop, fed sample by sample: the shared-memory loop's ([`SPANS`]), and on CAN the
/// bus's own.
pub struct HopSet {
    pub hops: Vec<Hop>,
    can: bool,
    /// Lockstep keeps no schedule: the plant's wake-up after its sample's time means nothing.
    unpaced: bool,
}

/// The CAN loop's own hops: name and what is measured.
const CAN_SPANS: [(&str, &str); 4] = [
    ("can_encoder_to_bridge", "plant sampled -> its first encoder frame received by can-bridge (kernel stamp)"),
    ("can_force_to_frame", "force received by can-bridge -> its Set_Input_Torque frame written"),
    ("can_frame_to_drive", "torque frame written (bridge) -> received by the drive (kernel stamp)"),
    ("can_drive_read", "torque frame received (kernel stamp) -> read and applied by the drive"),
];

/// The hops a real drive's loop does not observe: the drive's side of the bus.
const NOT_SEEN_WITH_A_REAL_DRIVE: [&str; 4] =
    ["plant_wakeup_lateness", "can_encoder_to_bridge", "can_frame_to_drive", "can_drive_read"];

/// The hops of a loop whose controller is on the bus itself (no bridge, no process of ours
/// between the frames): the whole loop, the plant's wake-up, the board's answer, the drive's read.
const SEEN_WITH_A_BOARD: [&str; 4] =
    ["loop_sample_to_applied", "plant_wakeup_lateness", "can_board_answer", "can_drive_read"];

/// A controller on another computer: the hops of the link, never a target stamp minus a bench one.
const REMOTE_SPANS: [(&str, &str); 3] = [
    (
        "remote_round_trip",
        "state put on the network by the bench's link (t1) -> its force taken off the network there (t4): bench clock",
    ),
    (
        "remote_target",
        "the target's turn: state taken off the network (t2) -> force put on it (t3), a duration on the target's clock",
    ),
    ("network", "the round trip minus the target's turn: both ways over the network and both links' Zenoh stacks"),
];

/// Every answer that came, in time or late: a late answer is in no hop of [`SPANS`] (its force was
/// never applied at its sample), so without this one a controller late on every sample reads
/// "count 0" beside its misses.
const ANSWER_SPAN: (&str, &str) = (
    "loop_sample_to_answer",
    "state sampled -> its answer sent by the controller: every answer that came, late ones included",
);

/// The board's answer: its solve and the bus's transport, which the bus's stamps cannot tell apart.
const BOARD_ANSWER: (&str, &str) = (
    "can_board_answer",
    "encoder estimates written (drive emulator) -> the board's Set_Input_Torque received (kernel stamp): its solve and the bus, not told apart",
);

impl HopSet {
    /// The hops of the shared-memory loop (`can` false) or of the CAN loop (`real_drive`: only
    /// what this host sees of it; `board`: the controller on the bus itself).
    pub fn new(can: bool, real_drive: bool, board: bool, remote: bool, clock: IntervalClock) -> HopSet {
        let mut hops: Vec<Hop> = SPANS
            .iter()
            .map(|&(name, description)| {
                // In the CAN loop the state is "sampled" where can-bridge received the pair's
                // first encoder frame, and sent where the bridge published it.
                let description = match name {
                    "state_publish" if can => {
                        "encoder frame received (bridge, kernel stamp) -> state published by can-bridge"
                    }
                    "loop_sample_to_applied" if board => {
                        "encoder estimates sampled (drive emulator) -> the board's torque applied: the whole loop"
                    }
                    _ => description,
                };
                Hop::new(name, description, clock)
            })
            .collect();
        if can {
            hops.extend(CAN_SPANS.iter().map(|&(name, description)| Hop::new(name, description, clock)));
        }
        if real_drive {
            hops.retain(|h| !NOT_SEEN_WITH_A_REAL_DRIVE.contains(&h.name));
        }
        // A board on the bus sends no force message: it has no answer's time of its own.
        if !board {
            hops.push(Hop::new(ANSWER_SPAN.0, ANSWER_SPAN.1, clock));
        }
        if remote {
            hops.extend(REMOTE_SPANS.iter().map(|&(name, description)| Hop::new(name, description, clock)));
        }
        if board {
            hops.push(Hop::new(BOARD_ANSWER.0, BOARD_ANSWER.1, clock));
            hops.retain(|h| SEEN_WITH_A_BOARD.contains(&h.name));
        }
        HopSet { hops, can, unpaced: false }
    }

    /// A lockstep run: no wake-up lateness is recorded (the hop reads null, count 0).
    pub fn unpaced(&mut self) {
        self.unpaced = true;
    }

    /// Writes each hop's intervals to `<stem>.<hop>.hlog` as they end.
    pub fn open_logs(&mut self, stem: &Path) -> anyhow::Result<()> {
        for hop in &mut self.hops {
            hop.open_log(PathBuf::from(format!("{}.{}.hlog", stem.display(), hop.name)))?;
        }
        Ok(())
    }

    fn hop(&mut self, name: &str) -> Option<&mut Hop> {
        self.hops.iter_mut().find(|h| h.name == name)
    }

    /// One sample's record (in the CAN loop with the controller's force filled in, and the
    /// bridge's record of the torque frame the drive applied).
    pub fn record(&mut self, r: &PlantRecord, torque: Option<&BridgeRecord>) {
        let spans = spans(r);
        // The shared hops come first, in SPANS' order (a real drive's loop lacks the lateness,
        // a board's all but two): each found at its place or after it.
        let mut at = 0;
        for (i, (from_ns, to_ns)) in spans.into_iter().enumerate() {
            if self.unpaced && SPANS[i].0 == "plant_wakeup_lateness" {
                continue;
            }
            if let Some(offset) = self.hops[at..].iter().position(|h| h.name == SPANS[i].0) {
                at += offset;
                self.hops[at].record(r.scheduled_ns, from_ns, to_ns);
            }
        }
        // The bus's hops time every torque frame that answered the sample, in time or late: a
        // late application is the drive's read, which the table must show (a board's in-time
        // answer applied late by a drive that woke late was in neither hop).
        if !self.can || r.torque_frame_index == 0 {
            return;
        }
        if let Some(hop) = self.hop("can_encoder_to_bridge") {
            hop.record(r.scheduled_ns, r.woke_ns, r.force.sampled_ns);
        }
        if let (Some(t), Some(hop)) = (torque, self.hop("can_frame_to_drive")) {
            hop.record(r.scheduled_ns, t.to_ns, r.torque_frame_rx_ns);
        }
        if let Some(hop) = self.hop("can_drive_read") {
            hop.record(r.scheduled_ns, r.torque_frame_rx_ns, r.applied_ns);
        }
        if let Some(hop) = self.hop(BOARD_ANSWER.0) {
            hop.record(r.scheduled_ns, r.estimates_sent_ns, r.torque_frame_rx_ns);
        }
    }

    /// The answer hil-bench's tap saw for the sample of `r` (none: it never came), whether the
    /// plant applied it in time or not.
    pub fn answer(&mut self, r: &PlantRecord, answer: Option<&hil_core::messages::ForceMsg>) {
        if let (Some(f), Some(hop)) = (answer, self.hop(ANSWER_SPAN.0)) {
            hop.record(r.scheduled_ns, f.sampled_ns, f.sent_ns);
        }
    }

    /// One answer the bench's remote-link carried back: its round trip, the target's turn and
    /// the network between; Some(whether the network time was positive) when it was timed.
    pub fn link(&mut self, l: &LinkRecord) -> Option<bool> {
        if l.kind != LinkRecord::ANSWER || l.state_put_ns == 0 || l.force_taken_ns < l.state_put_ns {
            return None;
        }
        let round_trip_ns = l.force_taken_ns - l.state_put_ns;
        let network_ns = round_trip_ns.checked_sub(l.target_turn_ns).filter(|&n| n > 0);
        let at = l.state_put_ns;
        if let Some(hop) = self.hop(REMOTE_SPANS[0].0) {
            hop.record(at, l.state_put_ns, l.force_taken_ns);
        }
        // Durations, counted from 1 (as the solve): a 0 ns turn still counts.
        if let Some(hop) = self.hop(REMOTE_SPANS[1].0) {
            hop.record(at, 1, 1 + l.target_turn_ns);
        }
        if let (Some(network_ns), Some(hop)) = (network_ns, self.hop(REMOTE_SPANS[2].0)) {
            hop.record(at, 1, 1 + network_ns);
        }
        Some(network_ns.is_some())
    }

    /// One torque frame can-bridge wrote.
    pub fn torque(&mut self, t: &BridgeRecord) {
        if let Some(hop) = self.hop("can_force_to_frame") {
            hop.record(t.from_ns, t.from_ns, t.to_ns);
        }
    }

    /// Closes every interval log at the run's end (the end of its last sample: `samples` of
    /// `dt_s` from the clock's start), and puts it under its name; returns the paths written.
    pub fn finish_logs(&mut self, samples: u64, dt_s: f64) -> anyhow::Result<Vec<PathBuf>> {
        let mut written = Vec::new();
        for hop in &mut self.hops {
            let end_ns = hop.intervals.clock.start_ns + samples * (dt_s * 1e9).round() as u64;
            written.extend(hop.finish_log(end_ns)?);
        }
        Ok(written)
    }
}

/// The hops of the shared-memory loop filled from records in hand.
pub fn hops_from_records(records: &[PlantRecord], can: bool, clock: IntervalClock) -> Vec<Hop> {
    let mut set = HopSet::new(can, false, false, false, clock);
    records.iter().for_each(|r| set.record(r, None));
    set.hops.truncate(SPANS.len());
    set.hops
}

/// Summary of one hop, µs; every figure null when the hop measured nothing (`count` 0): a hop
/// with no sample reads "—", never 0.
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct HopSummary {
    pub name: String,
    pub description: String,
    pub count: u64,
    pub min_us: Option<f64>,
    pub p50_us: Option<f64>,
    pub p90_us: Option<f64>,
    pub p99_us: Option<f64>,
    pub p999_us: Option<f64>,
    pub max_us: Option<f64>,
    /// Spans whose two stamps disagree (the end before the start): not in the figures above.
    pub not_positive: u64,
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
    // Without the controller's message (a board on the bus sends none; a tap that lost it) there
    // is no step to time and none to take off the loop.
    let answered = f.sent_ns != 0;
    [
        (f.sampled_ns, f.received_ns),
        (f.sampled_ns, f.state_sent_ns),
        (f.state_sent_ns, f.received_ns),
        // Solve time is a duration: counted from 1 so that a 0 ns step still counts.
        if answered { (1, 1 + solve_ns) } else { (0, 0) },
        (f.sent_ns, r.applied_ns),
        (r.woke_ns, r.applied_ns),
        if answered { (r.woke_ns + solve_ns, r.applied_ns) } else { (0, 0) },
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
    // The answer's own time where the record carries it (an answer applied in time): a late
    // answer is in the hop's histogram, but its record, which the live trace is fed, has none.
    let f = &r.force;
    if r.missed == 0 && f.sampled_ns != 0 && f.sent_ns >= f.sampled_ns {
        latencies.push(ANSWER_SPAN.0, (f.sent_ns - f.sampled_ns) as f64 / 1e3);
    }
    latencies
}

pub fn summarize(hop: &Hop) -> HopSummary {
    let h = &hop.histogram;
    let measured = !h.is_empty();
    let us = |ns: u64| measured.then_some(ns as f64 / 1e3);
    HopSummary {
        name: hop.name.into(),
        description: hop.description.into(),
        count: h.len(),
        min_us: us(h.min()),
        p50_us: us(h.value_at_quantile(0.5)),
        p90_us: us(h.value_at_quantile(0.9)),
        p99_us: us(h.value_at_quantile(0.99)),
        p999_us: us(h.value_at_quantile(0.999)),
        max_us: us(h.max()),
        not_positive: hop.not_positive,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_span_ending_before_it_started_is_counted_not_positive_and_never_read_as_0() {
        let clock = IntervalClock { start_ns: 0, interval_ns: 1_000_000_000 };
        let mut hop = Hop::new("can_drive_read", "test", clock);
        hop.record(10, 5_000, 4_000); // the end stamped before the start
        hop.record(10, 0, 4_000); // not measured: no start
        hop.record(10, 5_000, 0); // not measured: no end
        let s = summarize(&hop);
        assert_eq!((s.count, s.not_positive), (0, 1));
        assert_eq!((s.min_us, s.max_us), (None, None));
        hop.record(20, 5_000, 7_000);
        let s = summarize(&hop);
        assert_eq!((s.count, s.not_positive, s.min_us, s.max_us), (1, 1, Some(2.0), Some(2.0)));
    }
}
