//! A real-time run re-integrated from its timing records: the plant from the recorded start, the
//! force of each sample held from the recorded moments on (its wake-up, the answer's arrival, the
//! next sample), through the same integrator calls as the run's plant ([`plant_proc::WallTime`]);
//! and the replayed trajectory compared with the recorded one, bit for bit.

use crate::csv::{Line, Row};
use crate::timing::TimingRow;
use hil_core::Config;
use plant_proc::{Plant, WallTime};

mod stream;
pub use stream::{Prepared, Replayed, replay};

/// How the recorded run's plant was paced.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pacing {
    /// By the wall clock: the recorded times are integrated.
    RealTime,
    /// Each answer awaited: a whole period per sample, as `sim`.
    Lockstep,
}

/// The plant of a recorded run, stepped sample by sample from its timing records.
pub struct Replayer {
    wall: WallTime,
    pacing: Pacing,
    period_ns: u64,
    dt_s: f64,
    /// The seq the next record must have.
    next_seq: u64,
}

impl Replayer {
    /// The plant of `config` at its x0, at sample 0's time.
    pub fn new(config: &Config, pacing: Pacing) -> Replayer {
        Replayer {
            wall: WallTime::new(Plant::new(&config.plant), 0),
            pacing,
            // As the plant computes them (plant-proc's process).
            period_ns: (config.mpc.dt_s * 1e9).round() as u64,
            dt_s: config.mpc.dt_s,
            next_seq: 0,
        }
    }

    /// The trajectory's row of the sample `r` records (the state the plant sampled, the force it
    /// applied from then on), the plant then stepped to the next sample as the run's was; an
    /// error for records that are not the next sample's or whose times cannot be the plant's.
    pub fn sample(&mut self, r: &TimingRow) -> Result<Row, String> {
        let state = self.sample_state(r)?;
        self.act(r, r.applied_ns, r.force_n)?;
        Ok(Row { t_s: r.seq as f64 * self.dt_s, state, force_n: r.force_n })
    }

    /// The state the plant sampled for `r` (in real time the plant is stepped to its wake-up).
    pub fn sample_state(&mut self, r: &TimingRow) -> Result<plant_proc::State, String> {
        if r.seq != self.next_seq {
            return Err(format!(
                "sample {} where sample {} was expected (a record repeated, out of order or missing)",
                r.seq, self.next_seq
            ));
        }
        let scheduled_ns = r.seq * self.period_ns;
        if r.scheduled_ns != scheduled_ns as i64 {
            return Err(format!(
                "sample {}: scheduled at {} ns, not {} ns (seq times the period of {} ns): records of another \
                 configuration?",
                r.seq, r.scheduled_ns, scheduled_ns, self.period_ns
            ));
        }
        // What the plant writes, and nothing else: a finite force, missed exactly when no answer
        // was applied.
        if !r.force_n.is_finite() {
            return Err(format!("sample {}: force_n {}: the plant applies only finite forces", r.seq, r.force_n));
        }
        if r.missed != r.applied_ns.is_none() {
            return Err(format!(
                "sample {}: missed {} with applied_ns {:?}: a sample misses exactly when no answer was applied",
                r.seq,
                u8::from(r.missed),
                r.applied_ns
            ));
        }
        if self.pacing == Pacing::RealTime {
            self.wall.advance_to(at(r, "woke", r.woke_ns)?);
        }
        Ok(self.wall.state())
    }

    /// The force acting from sample `r` on: applied at `applied_ns` (the old force acts until
    /// then; the record's own moment in an exact replay), or at once for a miss (the held force,
    /// or zero with the actuator off); the plant then stepped to the next sample.
    pub fn act(&mut self, r: &TimingRow, applied_ns: Option<i64>, force_n: f64) -> Result<(), String> {
        self.next_seq = r.seq + 1;
        match self.pacing {
            Pacing::RealTime => {
                if let Some(applied_ns) = applied_ns {
                    self.wall.advance_to(at(r, "applied", applied_ns)?);
                }
                self.wall.set_force(force_n);
                self.wall.advance_to(r.seq * self.period_ns + self.period_ns);
            }
            Pacing::Lockstep => self.wall.step_period(force_n, self.dt_s),
        }
        Ok(())
    }

    /// The force acting until the sample being replayed, N.
    pub fn force_n(&self) -> f64 {
        self.wall.force_n()
    }

    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }
}

/// A recorded time as the plant's clock from sample 0.
fn at(r: &TimingRow, what: &str, ns: i64) -> Result<u64, String> {
    u64::try_from(ns).map_err(|_| format!("sample {}: {what} at {ns} ns, before sample 0", r.seq))
}

/// Another controller (or the same, or the same with other keys) under a run's recorded timing:
/// it answers the samples the run's controller answered, its answer acts where the recorded one
/// did (a recorded miss stays a miss: the previous force held; the actuator off stays off), and
/// the run's injected answers (`force:controller`, `nan:controller`) replace its own in their
/// windows.
pub struct Counterfactual {
    controller: controller_proc::BuiltIn,
    faults: Vec<hil_core::fault::Fault>,
    u_max_n: f64,
    /// Its last answer, held when it cannot answer (a non-finite state), as controller-proc does.
    last_answer_n: f64,
    timing: WhatIf,
    deadline_ns: i64,
    force_timeout_ns: i64,
    /// The last answer applied (or sample 0's time), ns, for the force timeout of a what-if.
    last_applied_ns: i64,
    /// The delay after the wake-up of the last answer applied, ns (a dropped miss takes it).
    last_delay_ns: i64,
    /// Where a what-if's force timeout latched, s from sample 0.
    pub timed_out_at_s: Option<f64>,
    /// The last sample replayed had an answer applied.
    pub applied: bool,
}

/// What-if on the recorded timing: each applied answer's delay after the plant's wake-up scaled,
/// then shifted; or the recorded misses dropped.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WhatIf {
    pub delay_scale: f64,
    pub extra_delay_ns: i64,
    /// Every sample answered and applied (a recorded miss at the delay of the answer before it).
    pub no_misses: bool,
}

impl WhatIf {
    /// The recorded timing as it was.
    pub const RECORDED: WhatIf = WhatIf { delay_scale: 1.0, extra_delay_ns: 0, no_misses: false };
}

impl Counterfactual {
    pub fn new(config: &Config, faults: Vec<hil_core::fault::Fault>, timing: WhatIf) -> anyhow::Result<Counterfactual> {
        let controller = controller_proc::BuiltIn::new(config, config.controller.kind)?;
        Ok(Counterfactual {
            controller,
            faults,
            u_max_n: config.mpc.u_max_n,
            last_answer_n: 0.0,
            timing,
            deadline_ns: (config.run.deadline_us * 1e3).round() as i64,
            force_timeout_ns: (config.run.force_timeout_s * 1e9).round() as i64,
            last_applied_ns: 0,
            last_delay_ns: 0,
            timed_out_at_s: None,
            applied: false,
        })
    }

    /// When this controller's answer to `r` is applied under the what-if, and whether the
    /// actuator is off (the recorded one's state, or a what-if's own force timeout).
    fn timing_of(&mut self, r: &TimingRow, lockstep: bool) -> (bool, Option<i64>, bool) {
        let recorded_off = r.safe || r.force_flags & (hil_core::safety::TIMED_OUT | hil_core::safety::SAFE_STATE) != 0;
        if self.timing == WhatIf::RECORDED || lockstep {
            if self.timed_out_at_s.is_none() && r.force_flags & hil_core::safety::TIMED_OUT != 0 {
                self.timed_out_at_s = Some(r.scheduled_ns as f64 * 1e-9);
            }
            return (r.answer_sent_ns.is_some(), r.applied_ns, recorded_off);
        }
        let recorded_delay = r.applied_ns.map(|a| a - r.woke_ns);
        let (answered, delay_ns) = if self.timing.no_misses && !r.safe {
            (true, Some(recorded_delay.unwrap_or(self.last_delay_ns)))
        } else {
            (r.answer_sent_ns.is_some(), recorded_delay)
        };
        // A recorded miss dropped (--no-misses) is applied whatever the deadline (the plant may
        // have woken past it); every other answer past the deadline is a miss, as the plant has it.
        let dropped_miss = self.timing.no_misses && r.applied_ns.is_none();
        let applied_ns = delay_ns
            .map(|d| r.woke_ns + (d as f64 * self.timing.delay_scale).round() as i64 + self.timing.extra_delay_ns)
            .filter(|&a| dropped_miss || a <= r.scheduled_ns + self.deadline_ns);
        if let Some(a) = applied_ns {
            self.last_delay_ns = a - r.woke_ns;
            self.last_applied_ns = a.max(r.scheduled_ns);
        } else if self.timed_out_at_s.is_none()
            && !r.safe
            && r.woke_ns.max(r.scheduled_ns + self.deadline_ns) - self.last_applied_ns >= self.force_timeout_ns
        {
            self.timed_out_at_s = Some(r.scheduled_ns as f64 * 1e-9);
        }
        (answered, applied_ns, r.safe || self.timed_out_at_s.is_some())
    }

    /// Replays sample `r` with this controller: its row.
    pub fn sample(&mut self, replayer: &mut Replayer, r: &TimingRow) -> Result<Row, String> {
        use controller_proc::Controller;
        let state = replayer.sample_state(r)?;
        let t_s = r.seq as f64 * replayer.dt_s();
        let (answered, applied_ns, off) = self.timing_of(r, replayer.pacing == Pacing::Lockstep);
        // Only the samples the run's controller answered are answered (its timing is the run's).
        let answer_n = answered.then(|| {
            let mut force_n = match self.controller.answer(&state) {
                Ok(a) => a.force_n,
                Err(_) => self.last_answer_n,
            };
            self.last_answer_n = force_n;
            for fault in self.faults.iter().filter(|f| f.covers(t_s)) {
                if let hil_core::fault::Fault::Force { force_n: injected_n, .. } = *fault {
                    force_n = injected_n;
                }
            }
            force_n
        });
        let force_n = match (off, applied_ns, answer_n) {
            (true, _, _) => 0.0,
            // Applied in the run: this controller's answer, through the actuator's guard.
            (false, Some(_), Some(answer_n)) => hil_core::safety::safe_force_n(answer_n, self.u_max_n).0,
            // A miss (or an answer the run applied that this controller was not asked for).
            _ => replayer.force_n(),
        };
        let applied_ns = applied_ns.filter(|_| !off);
        self.applied = applied_ns.is_some() && answer_n.is_some();
        replayer.act(r, applied_ns, force_n)?;
        Ok(Row { t_s, state, force_n })
    }
}

/// Where a replayed row first differs from the recorded one.
#[derive(Debug, Clone, PartialEq)]
pub struct Divergence {
    pub seq: u64,
    pub t_s: f64,
    /// The column that differs most, its recorded and replayed values (NaN where the recorded
    /// line is not a row of numbers).
    pub column: &'static str,
    pub recorded: f64,
    pub replayed: f64,
}

impl Divergence {
    /// `recorded_line` of the run's CSV against `replayed`, which it does not equal.
    pub fn of(seq: u64, recorded_line: &str, replayed: &Row) -> Divergence {
        const COLUMNS: [&str; 6] = ["t", "y", "y_dot", "theta", "theta_dot", "u"];
        let ours = [
            replayed.t_s,
            replayed.state[0],
            replayed.state[1],
            replayed.state[2],
            replayed.state[3],
            replayed.force_n,
        ];
        let theirs: Vec<f64> = recorded_line.split(',').map(|f| f.trim().parse().unwrap_or(f64::NAN)).collect();
        let differs = |k: usize| theirs.get(k).is_none_or(|&v| v.to_bits() != ours[k].to_bits());
        let gap = |k: usize| theirs.get(k).map_or(f64::INFINITY, |&v| (v - ours[k]).abs());
        if !(0..6).any(differs) {
            // The same numbers written otherwise (5e-2 for 0.05, a CR at the end): the text differs.
            return Divergence {
                seq,
                t_s: replayed.t_s,
                column: "the line's text",
                recorded: f64::NAN,
                replayed: f64::NAN,
            };
        }
        let column = (0..6)
            .filter(|&k| differs(k))
            .max_by(|&a, &b| gap(a).partial_cmp(&gap(b)).unwrap_or(std::cmp::Ordering::Greater))
            .unwrap_or(0);
        Divergence {
            seq,
            t_s: replayed.t_s,
            column: COLUMNS[column],
            recorded: theirs.get(column).copied().unwrap_or(f64::NAN),
            replayed: ours[column],
        }
    }
}

/// A row as the run's CSV has it, into `line` (cleared first).
pub fn format_row(row: &Row, line: &mut Vec<u8>) {
    line.clear();
    // Into a Vec: cannot fail.
    let _ = row.write(line);
    if line.last() == Some(&b'\n') {
        line.pop();
    }
}

/// Where a replay with a controller leaves the recorded trajectory.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Departure {
    pub seq: u64,
    pub t_s: f64,
    /// |theta replayed - theta recorded| there, rad.
    pub dtheta_rad: f64,
}

/// How far theta may drift from the run's before the replay is said to depart from it, rad.
pub const DEPARTS_RAD: f64 = 1e-3;

/// The report of a replay with a controller.
#[derive(Debug, serde::Serialize)]
pub struct ReplayReport {
    /// "replay": a replay with a controller under a run's recorded timing.
    pub mode: &'static str,
    /// The run's report.
    pub of: String,
    pub samples: u64,
    /// The what-if on the recorded timing (1, 0, false: the timing as recorded).
    pub delay_scale: f64,
    pub extra_delay_s: f64,
    pub no_misses: bool,
    /// Samples without an answer applied (the previous force held, or zero force): the run's
    /// misses under its recorded timing, and the first 1 000 of them.
    pub misses: u64,
    pub missed_seqs: Vec<u64>,
    /// Where a what-if's force timeout would have latched zero force, s (null: it did not; under
    /// the recorded timing the run's own is in its report).
    pub force_timeout_at_s: Option<f64>,
    /// The replayed trajectory equals the run's bit for bit (null: the run wrote no CSV).
    pub equal_to_run: Option<bool>,
    /// The first sample more than 1 mrad of theta from the run's (null: none, or no CSV).
    pub departs: Option<Departure>,
    pub control: crate::verdict::ControlVerdict,
    pub metrics: crate::metrics::Metrics,
    pub config: Config,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A row that differs in theta names theta, with both values.
    #[test]
    fn a_divergence_names_the_column_that_differs_most() {
        let row = Row { t_s: 0.05, state: [0.0, 0.0, 0.1, 0.0], force_n: 2.0 };
        let d = Divergence::of(1, "0.05,0,0,0.1000001,0,2", &row);
        assert_eq!((d.column, d.recorded, d.replayed), ("theta", 0.1000001, 0.1));
        let mut line = Vec::new();
        format_row(&row, &mut line);
        assert_eq!(line, b"0.05,0,0,0.1,0,2");
    }

    /// Records that skip a sample or come from another period are refused by sample.
    #[test]
    fn records_out_of_sequence_or_schedule_are_refused() {
        let config = Config::load(None, &[]).unwrap();
        let period_ns = (config.mpc.dt_s * 1e9).round() as i64;
        let row = |seq: u64, scheduled_ns: i64| TimingRow {
            seq,
            scheduled_ns,
            woke_ns: scheduled_ns + 10_000,
            answer_sent_ns: None,
            applied_ns: None,
            missed: true,
            force_n: 0.0,
            answer_force_n: None,
            force_flags: 0,
            safe: false,
        };
        let mut replayer = Replayer::new(&config, Pacing::RealTime);
        assert!(replayer.sample(&row(0, 0)).is_ok());
        assert!(replayer.sample(&row(2, 2 * period_ns)).unwrap_err().contains("sample 2 where sample 1 was expected"));
        let mut replayer = Replayer::new(&config, Pacing::RealTime);
        assert!(replayer.sample(&row(0, 0)).is_ok());
        assert!(replayer.sample(&row(1, period_ns / 2)).unwrap_err().contains("records of another configuration"));
    }
}
