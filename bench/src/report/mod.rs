//! The run report: a latency histogram per hop, deadline misses, how each process ended, what
//! the actuator was given and what each fault did, the configuration; printed, and written as
//! JSON and as HdrHistogram interval logs.

mod can;
mod deadline;
mod files;
mod hops;
mod render;
mod safety;

pub use can::CanSummary;
pub use deadline::{DeadlineSummary, MissCauses, deadline_summary};
pub use files::{write_atomically, write_hlogs, write_json};
pub use hops::{Hop, HopSummary, can_hops, hops_from_records, sample_latencies_us, summarize};
pub use render::render;
pub use safety::{FaultReport, RunFacts, SafetySummary, fault_reports, safety_summary};

use hil_core::Config;
use serde::Serialize;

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
    /// CPU time it used over its life (start-up included), user + system, s.
    pub cpu_s: Option<f64>,
    /// Its life: from its start to hil-bench seeing its end, s.
    pub life_s: Option<f64>,
    /// cpu_s as a share of life_s, % of one CPU: at most 100 for a single thread (the spinner of
    /// run.keep_cpu_awake is a second thread and adds up to 100).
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
    /// Whether the loop held the pendulum (the bench's own health is `outcome`).
    pub control: crate::verdict::ControlVerdict,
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
    pub faults: Vec<FaultReport>,
    /// What the actuator was given: the force limit and the zero-force guarantees.
    pub safety: SafetySummary,
    /// The load a soak ran under (absent for `run`).
    pub soak: Option<crate::soak::SoakSummary>,
    pub config: Config,
}
