//! The run report: a latency histogram per hop, deadline misses, how each process ended, the
//! configuration; printed in the manner of cyclictest and wrk, written as JSON and as
//! HdrHistogram interval logs.

use anyhow::{Context, Result};
use hdrhistogram::Histogram;
use hdrhistogram::serialization::V2DeflateSerializer;
use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use hil_core::Config;
use hil_core::messages::{BridgeRecord, BusCounters, ForceMsg, PlantRecord};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One hop of the loop and the latencies measured on it, ns.
pub struct Hop {
    /// Short name (JSON key, .hlog tag).
    pub name: &'static str,
    /// What is measured, from which timestamp to which.
    pub description: &'static str,
    pub histogram: Histogram<u64>,
}

impl Hop {
    fn new(name: &'static str, description: &'static str) -> Hop {
        Hop { name, description, histogram: Histogram::new_with_bounds(1, 3_600_000_000_000, 3).expect("valid bounds") }
    }

    fn record(&mut self, from_ns: u64, to_ns: u64) {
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

/// Deadline misses.
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct DeadlineSummary {
    /// The deadline after the sample, µs.
    pub deadline_us: f64,
    /// Samples whose answer came late or never.
    pub misses: u64,
    /// misses / samples.
    pub rate: f64,
    /// Latest answer beyond its deadline (as sent by the controller), µs; 0 without misses.
    pub worst_lateness_us: f64,
    /// Misses whose answer never reached the plant at all.
    pub never_answered: u64,
    /// The first missed sample numbers.
    pub first_missed_seqs: Vec<u64>,
    /// Runs of consecutive missed samples, and the longest: one long stall of the host makes a
    /// long run, scattered misses many short ones.
    pub bursts: u64,
    pub longest_burst: u64,
    /// Each miss counted once, under the stage that took most of its budget.
    pub causes: MissCauses,
}

/// Where a missed sample's time went (the stage that used most of the deadline).
#[derive(Serialize, Debug, Clone, Default, PartialEq)]
pub struct MissCauses {
    /// The plant woke late for the sample.
    pub plant_woke_late: u64,
    /// The state took longest to reach the controller (its wake-up or a preemption).
    pub state_to_controller: u64,
    /// The MPC step took longest.
    pub solve: u64,
    /// The controller took longest between the solve and sending the force.
    pub controller_send: u64,
    /// The answer was sent in time but found after the deadline: the plant's wait woke late.
    pub answer_found_late: u64,
    /// The controller never answered this sample (it was stalled, or answered a newer one).
    pub never_answered: u64,
    /// On CAN: applied by the drive after the deadline.
    pub applied_late: u64,
}

/// How a process of the run ended.
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct ProcessSummary {
    pub name: String,
    pub pid: u32,
    /// "exited 0", "killed by signal 9", ...
    pub ended: String,
    /// Seconds after the start of sample 0 when hil-bench saw it end (negative: before).
    pub ended_at_s: Option<f64>,
    /// True when it ended before the run was over.
    pub died: bool,
    /// CPU time it used, user + system, s.
    pub cpu_s: Option<f64>,
    /// That CPU time as a share of the run's wall time, % of one CPU.
    pub cpu_percent: Option<f64>,
}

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

/// The whole report.
#[derive(Serialize, Debug, Clone)]
pub struct RunReport {
    pub mode: String,
    pub samples_planned: u64,
    pub samples_recorded: u64,
    /// Why the run ended: "completed", "interrupted", or the process that died.
    pub outcome: String,
    pub hops: Vec<HopSummary>,
    pub deadline: DeadlineSummary,
    pub processes: Vec<ProcessSummary>,
    /// MPC steps by path: fast, clarabel, failed.
    pub mpc_paths: [u64; 3],
    /// The CAN loop's bus and safety figures (absent in the shared-memory loop).
    pub can: Option<CanSummary>,
    /// What each Rerun sink received (empty without `--rerun`).
    pub rerun: Vec<recorder::SinkSummary>,
    /// What each injected fault (`--fault`) did.
    pub faults: Vec<crate::faults::FaultReport>,
    /// What the actuator was given: the force limit and the zero-force guarantees.
    pub safety: crate::faults::SafetySummary,
    /// The load a soak ran under (absent for `run`).
    pub soak: Option<crate::soak::SoakSummary>,
    pub config: Config,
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
    ("solve", "MPC step in the controller"),
    ("force_to_applied", "force sent (controller) -> applied by the plant"),
    ("loop_sample_to_applied", "state sampled -> its force applied: the whole loop"),
    ("loop_overhead_beyond_solve", "the whole loop minus the MPC step: what transport and waiting cost"),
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
    [
        (f.sampled_ns, f.received_ns),
        (f.sampled_ns, f.state_sent_ns),
        (f.state_sent_ns, f.received_ns),
        // Solve time is a duration: counted from 1 so that a 0 ns step still counts.
        (1, 1 + f.solve_ns),
        (f.sent_ns, r.applied_ns),
        (r.woke_ns, r.applied_ns),
        (r.woke_ns + f.solve_ns, r.applied_ns),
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

/// Deadline misses from the records; `late` holds answers seen by hil-bench's tap, by seq.
pub fn deadline_summary(records: &[PlantRecord], late: &[Option<ForceMsg>], deadline_us: f64) -> DeadlineSummary {
    let deadline_ns = (deadline_us * 1e3) as u64;
    let mut summary = DeadlineSummary {
        deadline_us,
        misses: 0,
        rate: 0.0,
        worst_lateness_us: 0.0,
        never_answered: 0,
        first_missed_seqs: Vec::new(),
        bursts: 0,
        longest_burst: 0,
        causes: MissCauses::default(),
    };
    let mut burst = 0u64;
    let mut previous_missed_seq = None;
    for r in records.iter().filter(|r| r.missed != 0) {
        summary.misses += 1;
        if summary.first_missed_seqs.len() < 10 {
            summary.first_missed_seqs.push(r.seq);
        }
        burst = if previous_missed_seq.is_some_and(|p: u64| p + 1 == r.seq) { burst + 1 } else { 1 };
        summary.bursts += u64::from(burst == 1);
        summary.longest_burst = summary.longest_burst.max(burst);
        previous_missed_seq = Some(r.seq);
        let c = &mut summary.causes;
        // A drive applies a late torque when it comes (CAN loop): its lateness is known exactly.
        if r.applied_ns != 0 {
            let lateness_ns = r.applied_ns.saturating_sub(r.scheduled_ns + deadline_ns);
            summary.worst_lateness_us = summary.worst_lateness_us.max(lateness_ns as f64 / 1e3);
            c.applied_late += 1;
            continue;
        }
        match late.get(r.seq as usize).copied().flatten() {
            Some(f) => {
                let lateness_ns = f.sent_ns.saturating_sub(r.scheduled_ns + deadline_ns);
                summary.worst_lateness_us = summary.worst_lateness_us.max(lateness_ns as f64 / 1e3);
                if lateness_ns == 0 {
                    c.answer_found_late += 1;
                    continue;
                }
                let stages = [
                    (r.woke_ns.saturating_sub(r.scheduled_ns), &mut c.plant_woke_late),
                    (f.received_ns.saturating_sub(f.sampled_ns), &mut c.state_to_controller),
                    (f.solve_ns, &mut c.solve),
                    (f.sent_ns.saturating_sub(f.received_ns + f.solve_ns), &mut c.controller_send),
                ];
                if let Some((_, count)) = stages.into_iter().max_by_key(|(ns, _)| *ns) {
                    *count += 1;
                }
            }
            None => c.never_answered += 1,
        }
    }
    summary.never_answered = summary.causes.never_answered;
    summary.rate = if records.is_empty() { 0.0 } else { summary.misses as f64 / records.len() as f64 };
    summary
}

/// The report as text: one line per hop, then misses and processes.
pub fn render(report: &RunReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "run ({}): {} of {} samples, {}",
        report.mode, report.samples_recorded, report.samples_planned, report.outcome
    );
    let _ = writeln!(
        s,
        "  {:<27} {:>7} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}   (µs)",
        "hop", "count", "min", "p50", "p90", "p99", "p99.9", "max"
    );
    for h in &report.hops {
        let _ = writeln!(
            s,
            "  {:<27} {:>7} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1}",
            h.name, h.count, h.min_us, h.p50_us, h.p90_us, h.p99_us, h.p999_us, h.max_us
        );
    }
    let d = &report.deadline;
    let _ = writeln!(
        s,
        "  deadline {} µs: {} misses (rate {:.2e}), worst lateness {:.1} µs, {} never answered, first {:?}",
        d.deadline_us, d.misses, d.rate, d.worst_lateness_us, d.never_answered, d.first_missed_seqs
    );
    if d.misses > 0 {
        let c = &d.causes;
        let _ = writeln!(
            s,
            "    in {} bursts (longest {}); most time in: plant wake-up {}, state to controller {}, solve {}, controller send {}, answer found late {}, never answered {}{}",
            d.bursts,
            d.longest_burst,
            c.plant_woke_late,
            c.state_to_controller,
            c.solve,
            c.controller_send,
            c.answer_found_late,
            c.never_answered,
            if c.applied_late > 0 { format!(", applied late {}", c.applied_late) } else { String::new() },
        );
    }
    let [fast, clarabel, failed] = report.mpc_paths;
    let _ = writeln!(s, "  MPC steps: fast {fast}, clarabel {clarabel}, failed {failed}");
    let g = &report.safety;
    let at = |t: Option<f64>| t.map_or("-".to_string(), |t| format!("{t:.3} s"));
    let _ = writeln!(
        s,
        "  safety {}: max |force applied| {:.3} N of {} N, {} non-finite applied; clamped {}, non-finite made zero {}; force timeout {}, safe state {}, zero force from {}",
        if g.holds { "held" } else { "VIOLATED" },
        g.max_abs_force_applied_n,
        g.u_max_n,
        g.non_finite_applied,
        g.forces_clamped,
        g.non_finite_refused,
        at(g.force_timeout_at_s),
        at(g.safe_state_at_s),
        at(g.zero_force_from_s)
    );
    for f in &report.faults {
        let _ = writeln!(s, "  fault {}: {}", f.spec, f.effect);
    }
    if let Some(c) = &report.can {
        let _ = writeln!(
            s,
            "  CAN {}: {} states published, {} torque frames ({} clamped); frames used {}, refused: unknown id {}, wrong length {}, non-finite {}, wrong format {}, error frames {} (bus off {})",
            c.interface,
            c.states_published,
            c.torque_frames,
            c.forces_clamped,
            c.frames_used,
            c.frames_unknown_id,
            c.frames_wrong_length,
            c.frames_non_finite,
            c.frames_wrong_format,
            c.error_frames,
            c.bus_off
        );
        for (t, what) in &c.events {
            let _ = writeln!(s, "  can-bridge at {t:.3} s: {what}");
        }
        if let Some(t) = c.drive_watchdog_at_s {
            let _ = writeln!(s, "  drive watchdog expired by {t:.3} s: zero torque, axis idle");
        }
    }
    for r in &report.rerun {
        let _ = writeln!(
            s,
            "  rerun {}: {} samples logged, {} dropped (viewer behind), {} unsent{}",
            r.sink,
            r.logged,
            r.dropped,
            r.unsent,
            r.error.as_deref().map(|e| format!(" ({e})")).unwrap_or_default()
        );
    }
    for p in &report.processes {
        let when = p.ended_at_s.map(|t| format!(" at {t:.3} s")).unwrap_or_default();
        let died = if p.died { " (died during the run)" } else { "" };
        let cpu = match (p.cpu_s, p.cpu_percent) {
            (Some(c), Some(pc)) => format!(", CPU {c:.3} s ({pc:.1} % of one CPU)"),
            _ => String::new(),
        };
        let _ = writeln!(s, "  {} pid {}: {}{when}{died}{cpu}", p.name, p.pid, p.ended);
    }
    s
}

/// Writes `path` through a temporary name and a rename.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = PathBuf::from(format!("{}.tmp", path.display()));
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming to {}", path.display()))
}

/// The JSON report.
pub fn write_json(path: &Path, report: &RunReport) -> Result<()> {
    let text = serde_json::to_string_pretty(report).context("serializing the report")?;
    write_atomically(path, text.as_bytes())
}

/// One HdrHistogram interval log per hop, `<stem>.<hop>.hlog` beside `report_path`; returns
/// the paths written.
pub fn write_hlogs(report_path: &Path, hops: &[Hop], run_s: f64) -> Result<Vec<PathBuf>> {
    let stem = report_path.with_extension("");
    let mut written = Vec::new();
    for hop in hops {
        let path = PathBuf::from(format!("{}.{}.hlog", stem.display(), hop.name));
        let mut bytes = Vec::new();
        {
            // Compressed V2: what HdrHistogram's own log readers (Java, Python, Go) expect.
            let mut serializer = V2DeflateSerializer::new();
            let mut writer = IntervalLogWriterBuilder::new()
                .add_comment(&format!("pendulum-hil hop {}: {} (values in ns)", hop.name, hop.description))
                .with_start_time(std::time::SystemTime::now())
                .begin_log_with(&mut bytes, &mut serializer)
                .context("starting an interval log")?;
            writer
                .write_histogram(
                    &hop.histogram,
                    std::time::Duration::ZERO,
                    std::time::Duration::from_secs_f64(run_s.max(0.0)),
                    Tag::new(hop.name),
                )
                .map_err(|e| anyhow::anyhow!("writing the interval log: {e:?}"))?;
        }
        write_atomically(&path, &bytes)?;
        written.push(path);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sample `seq` taken at seq ms, woken `wake_us` late; its answer (if any) received `to_us`
    /// after the sample, solved in `solve_us`, sent `send_us` after the solve.
    fn sample(
        seq: u64,
        missed: bool,
        wake_us: u64,
        answer: Option<(u64, u64, u64)>,
    ) -> (PlantRecord, Option<ForceMsg>) {
        let scheduled_ns = seq * 1_000_000;
        let woke_ns = scheduled_ns + wake_us * 1000;
        let record = PlantRecord { seq, scheduled_ns, woke_ns, missed: u32::from(missed), ..PlantRecord::default() };
        let force = answer.map(|(to_us, solve_us, send_us)| {
            let received_ns = woke_ns + to_us * 1000;
            ForceMsg {
                seq,
                sampled_ns: woke_ns,
                received_ns,
                solve_ns: solve_us * 1000,
                sent_ns: received_ns + (solve_us + send_us) * 1000,
                ..ForceMsg::default()
            }
        });
        (record, force)
    }

    #[test]
    fn each_miss_is_blamed_on_the_stage_that_used_most_of_its_deadline() {
        let samples = [
            sample(0, false, 5, Some((5, 1, 1))),
            sample(1, true, 450, Some((20, 1, 40))), // woke 450 µs late
            sample(2, true, 10, Some((600, 1, 1))),  // the state reached the controller 600 µs on
            sample(3, false, 5, Some((5, 1, 1))),
            sample(4, true, 5, Some((5, 700, 1))), // a 700 µs solve
            sample(5, true, 5, Some((5, 1, 900))), // sent 900 µs after its solve
            sample(6, true, 5, Some((5, 1, 1))),   // sent in time, found late
            sample(7, true, 5, None),              // never answered
        ];
        let records: Vec<PlantRecord> = samples.iter().map(|s| s.0).collect();
        let answers: Vec<Option<ForceMsg>> = samples.iter().map(|s| s.1).collect();
        let d = deadline_summary(&records, &answers, 500.0);
        assert_eq!(d.misses, 6);
        assert_eq!(d.first_missed_seqs, [1, 2, 4, 5, 6, 7]);
        assert_eq!((d.bursts, d.longest_burst), (2, 4), "runs 1-2 and 4-7");
        let expected = MissCauses {
            plant_woke_late: 1,
            state_to_controller: 1,
            solve: 1,
            controller_send: 1,
            answer_found_late: 1,
            never_answered: 1,
            applied_late: 0,
        };
        assert_eq!(d.causes, expected);
        assert_eq!(d.never_answered, 1);
        // Sample 5 was sent 5 + 5 + 1 + 900 µs after it was due: 411 µs past the 500 µs deadline.
        assert!((d.worst_lateness_us - 411.0).abs() < 1e-9, "{}", d.worst_lateness_us);
    }
}
