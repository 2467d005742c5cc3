//! The run report: a latency histogram per hop, deadline misses, how each process ended, the
//! configuration; printed in the manner of cyclictest and wrk, written as JSON and as
//! HdrHistogram interval logs.

use anyhow::{Context, Result};
use hdrhistogram::Histogram;
use hdrhistogram::serialization::V2DeflateSerializer;
use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use hil_core::Config;
use hil_core::messages::{ForceMsg, PlantRecord};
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
    pub config: Config,
}

/// The hops of the shared-memory loop, filled from the plant's records.
pub fn hops_from_records(records: &[PlantRecord]) -> Vec<Hop> {
    let mut to_controller = Hop::new("state_to_controller", "state sampled (plant) -> received by the controller");
    let mut publish = Hop::new("state_publish", "state sampled -> sent: the plant catching up to the sample and loaning");
    let mut transport = Hop::new("state_transport", "state sent (plant) -> received by the controller: iceoryx2 and the wait");
    let mut solve = Hop::new("solve", "MPC step in the controller");
    let mut to_applied = Hop::new("force_to_applied", "force sent (controller) -> applied by the plant");
    let mut whole = Hop::new("loop_sample_to_applied", "state sampled -> its force applied: the whole loop");
    let mut overhead =
        Hop::new("loop_overhead_beyond_solve", "the whole loop minus the MPC step: what transport and waiting cost");
    let mut lateness = Hop::new("plant_wakeup_lateness", "plant's scheduled sample time -> its wake-up (cyclictest)");
    for r in records {
        let f = &r.force;
        if r.missed == 0 {
            to_controller.record(f.sampled_ns, f.received_ns);
            publish.record(f.sampled_ns, f.state_sent_ns);
            transport.record(f.state_sent_ns, f.received_ns);
            solve.histogram.saturating_record(f.solve_ns.max(1));
            to_applied.record(f.sent_ns, r.applied_ns);
            whole.record(f.sampled_ns, r.applied_ns);
            overhead.record(f.sampled_ns + f.solve_ns, r.applied_ns);
        }
        lateness.record(r.scheduled_ns, r.woke_ns);
    }
    vec![to_controller, publish, transport, solve, to_applied, whole, overhead, lateness]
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
    };
    for r in records.iter().filter(|r| r.missed != 0) {
        summary.misses += 1;
        if summary.first_missed_seqs.len() < 10 {
            summary.first_missed_seqs.push(r.seq);
        }
        match late.get(r.seq as usize).copied().flatten() {
            Some(f) => {
                let lateness_ns = f.sent_ns.saturating_sub(r.scheduled_ns + deadline_ns);
                summary.worst_lateness_us = summary.worst_lateness_us.max(lateness_ns as f64 / 1e3);
            }
            None => summary.never_answered += 1,
        }
    }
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
    let [fast, clarabel, failed] = report.mpc_paths;
    let _ = writeln!(s, "  MPC steps: fast {fast}, clarabel {clarabel}, failed {failed}");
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
