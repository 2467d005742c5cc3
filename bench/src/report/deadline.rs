//! Deadline misses: how many, in which bursts, and the stage each one lost its time in.

use hil_core::messages::{ForceMsg, PlantRecord};
use serde::Serialize;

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
    /// Answers whose `seq` named a sample the plant had not sent yet (or never sends): a
    /// protocol violation of the controller's, which fails the run (docs/protocol.md, answers).
    pub answers_for_unsent_samples: u64,
}

/// Where a missed sample's time went (the stage that used most of the deadline).
#[derive(Serialize, Debug, Clone, Default, PartialEq)]
pub struct MissCauses {
    /// The plant woke late for the sample.
    pub plant_woke_late: u64,
    /// The state took longest to reach the controller (its wake-up or a preemption).
    pub state_to_controller: u64,
    /// The controller's step took longest.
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
        answers_for_unsent_samples: 0,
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
                    (f.step_ns(), &mut c.solve),
                    (f.sent_ns.saturating_sub(f.received_ns + f.step_ns()), &mut c.controller_send),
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
