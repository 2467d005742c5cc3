//! The run report: a latency histogram per hop, deadline misses, how each process ended, what
//! the actuator was given and what each fault did, the configuration; printed, and written as
//! JSON and as HdrHistogram interval logs.

mod can;
mod deadline;
mod files;
mod hops;
mod remote;
mod render;
mod safety;

pub use can::{CanStats, CanSummary};
pub use deadline::{DeadlineStats, DeadlineSummary, LateSample, MissCauses, deadline_summary};
pub use files::{hlog_stem, replace_dir, write_atomically, write_json};
pub use hops::{Hop, HopSet, HopSummary, IntervalClock, Intervals, hops_from_records, sample_latencies_us, summarize};
pub use remote::{RemoteStats, RemoteSummary};
pub use render::render;
pub use safety::{FaultReport, FaultStats, RunFacts, SafetyStats, SafetySummary};

use hil_core::Config;
use serde::Serialize;

/// How a process of the run ended.
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct ProcessSummary {
    pub name: String,
    /// An external controller's command (`--controller-cmd`).
    pub command: Option<String>,
    pub pid: u32,
    /// "exited 0", "killed by signal 9", ...
    pub ended: String,
    /// Its exit status when it exited (null: killed by a signal, or still running).
    pub exit_code: Option<i32>,
    /// The signal that ended it (null: it exited).
    pub signal: Option<i32>,
    /// Seconds after the start of sample 0 when hil-bench saw it end (negative: before).
    pub ended_at_s: Option<f64>,
    /// True when it ended before the run was over.
    pub died: bool,
    /// True when it did not exit within the time it had after STOP (run::EXIT_TIMEOUT) and was
    /// killed: `ended` is then "killed by signal 9".
    pub killed_at_stop: bool,
    /// CPU time it used over its life (start-up included), user + system, s.
    pub cpu_s: Option<f64>,
    /// Its life: from its start to hil-bench seeing its end, s.
    pub life_s: Option<f64>,
    /// cpu_s as a share of life_s, % of one CPU: at most 100 for a single thread (the spinner of
    /// run.keep_cpu_awake is a second thread and adds up to 100).
    pub cpu_percent: Option<f64>,
    /// Its peak resident memory while hil-bench watched it (VmHWM, read every second and at
    /// the end of the run), KiB; null when never read.
    pub max_rss_kib: Option<u64>,
}

/// The controller of a run.
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct ControllerSummary {
    /// "mpc", "lqr", "none" (controller-proc's `controller.kind`) or "external".
    pub kind: String,
    /// The external controller's command (`--controller-cmd`), as given.
    pub command: Option<String>,
    /// Answers applied in time by the path that computed them (`ForceMsg::path_name`). A built-in
    /// controller's own paths are always present: fast, active-set, clarabel and failed for the MPC, lqr,
    /// none; an external controller's `external` too, and any other it stamped (user, ...).
    pub paths: std::collections::BTreeMap<String, u64>,
}

impl ControllerSummary {
    /// The controller of a run of `config` (`command`: an external one's), with the paths of
    /// the answers it counts.
    pub fn new(config: &Config, command: Option<&str>, paths: impl Iterator<Item = u32>) -> ControllerSummary {
        let mut counts = PathCounter::default();
        paths.for_each(|path| counts.count(path));
        ControllerSummary::of(config, command, &counts)
    }

    /// The controller of a run of `config` (`command`: an external one's), with its answers'
    /// paths counted.
    pub fn of(config: &Config, command: Option<&str>, counted: &PathCounter) -> ControllerSummary {
        use hil_core::ControllerKind;
        use hil_core::messages::ForceMsg;
        let own: &[u32] = match (command, config.controller.kind) {
            // A board on the bus sends no force message, hence no path.
            (Some(_), ControllerKind::Bus) => &[],
            // An external program's answers are "external" unless it stamps a path of its own:
            // always present, so that `controller.paths.external` can be gated on before the run.
            (Some(_), _) => &[ForceMsg::PATH_EXTERNAL],
            (None, ControllerKind::Mpc) => {
                &[ForceMsg::PATH_FAST, ForceMsg::PATH_ACTIVE_SET, ForceMsg::PATH_CLARABEL, ForceMsg::PATH_FAILED]
            }
            (None, ControllerKind::Lqr) => &[ForceMsg::PATH_LQR],
            (None, ControllerKind::None) => &[ForceMsg::PATH_NONE],
            (None, ControllerKind::Bus | ControllerKind::Remote) => &[],
        };
        let mut counts: std::collections::BTreeMap<String, u64> =
            own.iter().map(|&code| (ForceMsg::path_name(code).to_string(), 0)).collect();
        for (name, count) in &counted.0 {
            *counts.entry(name.to_string()).or_insert(0) += count;
        }
        let kind = match command {
            Some(_) if config.controller.kind == ControllerKind::Bus => "bus",
            Some(_) => "external",
            None => match config.controller.kind {
                ControllerKind::Mpc => "mpc",
                ControllerKind::Lqr => "lqr",
                ControllerKind::None => "none",
                ControllerKind::Bus => "bus",
                ControllerKind::Remote => "remote",
            },
        };
        ControllerSummary { kind: kind.into(), command: command.map(str::to_string), paths: counts }
    }
}

/// Answers counted by the name of their path (a bounded map: the names are few, whatever codes
/// a controller stamps).
#[derive(Default, Debug, Clone)]
pub struct PathCounter(std::collections::BTreeMap<&'static str, u64>);

impl PathCounter {
    pub fn count(&mut self, path: u32) {
        *self.0.entry(hil_core::messages::ForceMsg::path_name(path)).or_insert(0) += 1;
    }
}

/// What every report opens with, `sim`'s and a run's alike (flattened into both, so that the two
/// cannot drift): the kind of loop, how many samples, how it ended, whether it held the
/// pendulum, the trajectory's figures and the controller.
#[derive(Serialize, Debug, Clone)]
pub struct ReportHead {
    /// "sim", or the run's loop and mode ("real-time", "lockstep", "can real-time", ...).
    pub mode: String,
    pub samples_planned: u64,
    pub samples_recorded: u64,
    /// Sample records the plant says it sent (its last record tells); null where there is no
    /// such record (sim, a real drive, a plant that ended without it).
    pub plant_records_sent: Option<u64>,
    /// Of those, the ones that never reached hil-bench (null when the count sent is unknown).
    pub plant_records_lost: Option<u64>,
    /// Of those, the ones that reached hil-bench after it had ended the run (the plant steps on
    /// in the safe state until STOP comes): not in the figures, nor in the CSV.
    pub plant_records_after_end: Option<u64>,
    /// Why the loop ended: "completed", "interrupted", or the process that died.
    pub outcome: String,
    /// Whether the loop held the pendulum (the bench's own health is `outcome`).
    pub control: crate::verdict::ControlVerdict,
    /// The closed loop's figures from the trajectory, computed the same way for every loop.
    pub metrics: crate::metrics::Metrics,
    /// What closed the loop, and how its answers applied in time were computed.
    pub controller: ControllerSummary,
    /// The signal that stopped the command, and in which phase (null: none did).
    pub interruption: Option<Interruption>,
    /// hil-bench's own peak resident memory when the report was made (VmHWM), KiB.
    pub bench_max_rss_kib: u64,
}

/// A signal (Ctrl-C, SIGTERM) that stopped a command, and where.
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct Interruption {
    /// "SIGINT" or "SIGTERM".
    pub signal: String,
    /// "while measuring the host's floor", "while waiting for the processes to connect",
    /// "during the run", "during the simulation".
    pub phase: String,
}

impl Interruption {
    /// The signal received so far, in `phase`.
    pub fn now(phase: &str) -> Interruption {
        Interruption { signal: crate::interrupt::signal_name().unwrap_or("SIGINT").into(), phase: phase.into() }
    }
}

impl ReportHead {
    /// The head of a report of `config`'s loop whose trajectory's figures are `trajectory`.
    pub fn of(
        mode: String,
        config: &Config,
        trajectory: &crate::trajectory::TrajectoryStats,
        outcome: String,
        controller: ControllerSummary,
    ) -> ReportHead {
        ReportHead {
            mode,
            samples_planned: config.samples() as u64,
            samples_recorded: trajectory.rows(),
            plant_records_sent: None,
            plant_records_lost: None,
            plant_records_after_end: None,
            outcome,
            control: trajectory.verdict(),
            metrics: trajectory.metrics(),
            controller,
            interruption: None,
            bench_max_rss_kib: own_max_rss_kib(),
        }
    }

    /// Upright all run with no answer ever applied (`misses` of every sample): zero force kept
    /// it there (an upright start at rest is an equilibrium), not the controller. The
    /// trajectory's fact stands; the line says whose.
    pub fn say_whose_hold(&mut self, misses: u64) {
        if self.control.held == Some(true) && self.samples_recorded > 0 && misses >= self.samples_recorded {
            self.control.summary = format!(
                "{}, but no answer was ever applied: the plant's zero force kept it up, not the controller",
                self.control.summary
            );
        }
    }
}

/// This process's peak resident memory so far (VmHWM), KiB; 0 when unknown.
pub fn own_max_rss_kib() -> u64 {
    peak_rss_kib("/proc/self/status").unwrap_or(0)
}

/// The whole report of a multi-process run.
#[derive(Serialize, Debug, Clone)]
pub struct RunReport {
    #[serde(flatten)]
    pub head: ReportHead,
    pub hops: Vec<HopSummary>,
    pub deadline: DeadlineSummary,
    pub processes: Vec<ProcessSummary>,
    /// The CAN loop's bus and safety figures (absent in the shared-memory loop).
    pub can: Option<CanSummary>,
    /// A controller on another computer: the link's figures (absent otherwise).
    pub remote: Option<RemoteSummary>,
    /// What each Rerun sink received (empty without `--rerun`).
    pub rerun: Vec<recorder::SinkSummary>,
    /// What each injected fault (`--fault`) did.
    pub faults: Vec<FaultReport>,
    /// What the actuator was given: the force limit and the zero-force guarantees.
    pub safety: SafetySummary,
    /// The load a soak ran under (absent for `run`).
    pub soak: Option<crate::soak::SoakSummary>,
    /// Bare timer threads with the loop's knobs, run just before it (a soak, `run --baseline`):
    /// what the host alone makes miss, and the loop against that.
    pub host_floor: Option<crate::floor::HostFloor>,
    /// The files this run's records went to (`hil-bench replay` reads them from here).
    pub records: Records,
    /// The effective configuration, last in every report (the figures come first for a reader).
    pub config: Config,
}

/// Where a run's records were written, as absolute paths (null: not written: no `--csv`, a
/// stream, no `--report`).
#[derive(Serialize, serde::Deserialize, Debug, Clone, Default, PartialEq)]
pub struct Records {
    /// The trajectory (`--csv`).
    pub csv: Option<String>,
    /// The timing records (crate::timing): beside the CSV, or beside the report without one.
    pub timing: Option<String>,
}

/// Solve times of the answers one path computed, µs (`sim`'s report).
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct SolveSummary {
    /// The path (`ForceMsg::path_name`).
    pub name: String,
    pub count: u64,
    /// Nearest-rank percentiles and the largest, µs (null when the path computed nothing).
    pub p50_us: Option<f64>,
    pub p90_us: Option<f64>,
    pub p99_us: Option<f64>,
    pub max_us: Option<f64>,
}

/// `sim`'s report: the run report's head (no processes, hops or deadline in one process), with
/// the solve times per path.
#[derive(Serialize, Debug, Clone)]
pub struct SimReport {
    /// Its mode is "sim" and its outcome "completed".
    #[serde(flatten)]
    pub head: ReportHead,
    /// One entry per path the controller can take (the MPC: fast, active-set, clarabel, failed).
    pub solve: Vec<SolveSummary>,
    /// Wall time of the whole loop, s.
    pub wall_s: f64,
    /// The effective configuration, last in every report.
    pub config: Config,
}

/// VmHWM of a /proc status file, KiB.
pub fn peak_rss_kib(status_path: &str) -> Option<u64> {
    let text = std::fs::read_to_string(status_path).ok()?;
    let line = text.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}
