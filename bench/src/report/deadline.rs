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
    /// misses / samples (null: no sample recorded).
    pub rate: Option<f64>,
    /// The misses before the first sample answered in time, counted in `misses` too: the loop's
    /// start (a controller still starting; on CAN the drive idle until its first force). All of
    /// them when no sample was answered in time.
    pub start_up_misses: u64,
    /// The rate after the start-up: (misses - start_up_misses) / (samples - start_up_misses);
    /// null when no sample was answered in time (there is no "after the start-up").
    pub rate_after_start_up: Option<f64>,
    /// Latest answer beyond its deadline (as sent by the controller), µs; 0 without misses.
    pub worst_lateness_us: Option<f64>,
    /// Misses whose answer never reached the plant at all.
    pub never_answered: u64,
    /// The first missed sample numbers (at most 1000).
    pub first_missed_seqs: Vec<u64>,
    /// The misses whose answers came latest (at most 100), the latest first.
    pub worst_misses: Vec<LateSample>,
    /// Runs of consecutive missed samples, and the longest: one long stall of the host makes a
    /// long run, scattered misses many short ones.
    pub bursts: u64,
    pub longest_burst: u64,
    /// Each miss counted once, under the stage that took most of its budget.
    pub causes: MissCauses,
    /// Answers whose `seq` named a sample the plant had not sent yet (or never sends): a
    /// protocol violation of the controller's, which fails the run (docs/protocol.md, answers).
    pub answers_for_unsent_samples: u64,
    /// Answers to a seq already answered: ignored (the plant applies the first, whatever the
    /// timing; docs/protocol.md, answers).
    pub duplicate_answers: u64,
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
    /// Answered, but the actuator was off (the latched force timeout, the safe state): the
    /// answer was not applied, whenever it came.
    pub actuator_off: u64,
    /// On CAN: answered with a torque the drive refused (non-finite): the old torque stayed.
    pub refused: u64,
}

/// A missed sample whose answer came late, and by how much (the report's worst ones).
#[derive(Serialize, Debug, Clone, Copy, PartialEq)]
pub struct LateSample {
    pub seq: u64,
    /// Its answer's lateness beyond the deadline (sent, or on CAN applied), µs.
    pub lateness_us: f64,
}

/// The first missed samples the report lists, and the worst.
pub const FIRST_MISSES_KEPT: usize = 1000;
pub const WORST_MISSES_KEPT: usize = 100;

/// Deadline misses counted sample by sample, in constant memory: counters, bursts, the first
/// [`FIRST_MISSES_KEPT`] missed samples and the [`WORST_MISSES_KEPT`] latest answers.
pub struct DeadlineStats {
    deadline_ns: u64,
    summary: DeadlineSummary,
    samples: u64,
    burst: u64,
    previous_missed_seq: Option<u64>,
    /// A sample has been answered in time: the start-up is over.
    started: bool,
    /// The latest answers so far, as (lateness ns, seq), the least late first out.
    worst: std::collections::BinaryHeap<std::cmp::Reverse<(u64, u64)>>,
}

impl DeadlineStats {
    pub fn new(deadline_us: f64) -> DeadlineStats {
        DeadlineStats {
            deadline_ns: (deadline_us * 1e3) as u64,
            summary: DeadlineSummary {
                deadline_us,
                misses: 0,
                rate: None,
                start_up_misses: 0,
                rate_after_start_up: None,
                worst_lateness_us: None,
                never_answered: 0,
                first_missed_seqs: Vec::new(),
                worst_misses: Vec::new(),
                bursts: 0,
                longest_burst: 0,
                causes: MissCauses::default(),
                answers_for_unsent_samples: 0,
                duplicate_answers: 0,
            },
            samples: 0,
            burst: 0,
            previous_missed_seq: None,
            started: false,
            worst: std::collections::BinaryHeap::with_capacity(WORST_MISSES_KEPT + 1),
        }
    }

    /// One sample's record, with the answer hil-bench's tap saw for it (if any).
    pub fn push(&mut self, r: &PlantRecord, answer: Option<&ForceMsg>) {
        self.samples += 1;
        if r.missed == 0 {
            self.started = true;
            return;
        }
        let summary = &mut self.summary;
        summary.misses += 1;
        summary.start_up_misses += u64::from(!self.started);
        if summary.first_missed_seqs.len() < FIRST_MISSES_KEPT {
            summary.first_missed_seqs.push(r.seq);
        }
        self.burst = if self.previous_missed_seq.is_some_and(|p| p + 1 == r.seq) { self.burst + 1 } else { 1 };
        summary.bursts += u64::from(self.burst == 1);
        summary.longest_burst = summary.longest_burst.max(self.burst);
        self.previous_missed_seq = Some(r.seq);
        let c = &mut summary.causes;
        // An answer the actuator did not take, being off: not a question of time.
        let actuator_off = r.force_flags & (hil_core::safety::TIMED_OUT | hil_core::safety::SAFE_STATE) != 0;
        if actuator_off && (r.force.sent_ns != 0 || answer.is_some()) {
            c.actuator_off += 1;
            return;
        }
        // A torque frame the drive refused (non-finite): answered, nothing applied.
        if r.applied_ns == 0 && r.force_flags & hil_core::safety::NON_FINITE != 0 && r.torque_frame_rx_ns != 0 {
            c.refused += 1;
            return;
        }
        // A drive applies a late torque when it comes (CAN loop): its lateness is known exactly.
        if r.applied_ns != 0 {
            c.applied_late += 1;
            self.late(r.seq, r.applied_ns.saturating_sub(r.scheduled_ns + self.deadline_ns));
            return;
        }
        match answer {
            Some(f) => {
                let lateness_ns = f.sent_ns.saturating_sub(r.scheduled_ns + self.deadline_ns);
                if lateness_ns == 0 {
                    c.answer_found_late += 1;
                } else {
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
                self.late(r.seq, lateness_ns);
            }
            None => c.never_answered += 1,
        }
    }

    fn late(&mut self, seq: u64, lateness_ns: u64) {
        let us = lateness_ns as f64 / 1e3;
        self.summary.worst_lateness_us = Some(self.summary.worst_lateness_us.map_or(us, |w| w.max(us)));
        self.worst.push(std::cmp::Reverse((lateness_ns, seq)));
        if self.worst.len() > WORST_MISSES_KEPT {
            self.worst.pop();
        }
    }

    pub fn finish(self) -> DeadlineSummary {
        let mut summary = self.summary;
        summary.never_answered = summary.causes.never_answered;
        summary.rate = (self.samples > 0).then(|| summary.misses as f64 / self.samples as f64);
        let after = self.samples - summary.start_up_misses;
        summary.rate_after_start_up =
            (after > 0).then(|| (summary.misses - summary.start_up_misses) as f64 / after as f64);
        let mut worst: Vec<(u64, u64)> = self.worst.into_iter().map(|std::cmp::Reverse(w)| w).collect();
        worst.sort_by(|a, b| b.cmp(a));
        summary.worst_misses =
            worst.into_iter().map(|(ns, seq)| LateSample { seq, lateness_us: ns as f64 / 1e3 }).collect();
        summary
    }
}

/// Deadline misses from records in hand; `late` holds answers seen by hil-bench's tap, by seq.
pub fn deadline_summary(records: &[PlantRecord], late: &[Option<ForceMsg>], deadline_us: f64) -> DeadlineSummary {
    let mut stats = DeadlineStats::new(deadline_us);
    for r in records {
        stats.push(r, late.get(r.seq as usize).and_then(Option::as_ref));
    }
    stats.finish()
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
            sample(8, true, 5, Some((5, 1, 1))),   // in time, the actuator off (below)
            sample(9, true, 5, None),              // never answered, the actuator off
        ];
        let mut records: Vec<PlantRecord> = samples.iter().map(|s| s.0).collect();
        // The force timeout latched at sample 8: its answer, in time, was not applied.
        for r in &mut records[8..] {
            r.force_flags = hil_core::safety::TIMED_OUT;
        }
        records[8].force = samples[8].1.unwrap();
        let answers: Vec<Option<ForceMsg>> = samples.iter().map(|s| s.1).collect();
        let d = deadline_summary(&records, &answers, 500.0);
        assert_eq!(d.misses, 8);
        assert_eq!((d.start_up_misses, d.rate_after_start_up), (0, Some(0.8)), "sample 0 in time");
        assert_eq!(d.first_missed_seqs, [1, 2, 4, 5, 6, 7, 8, 9]);
        assert_eq!((d.bursts, d.longest_burst), (2, 6), "runs 1-2 and 4-9");
        let expected = MissCauses {
            plant_woke_late: 1,
            state_to_controller: 1,
            solve: 1,
            controller_send: 1,
            answer_found_late: 1,
            never_answered: 2,
            applied_late: 0,
            actuator_off: 1,
            refused: 0,
        };
        assert_eq!(d.causes, expected);
        assert_eq!(d.never_answered, 2);
        // Sample 5 was sent 5 + 5 + 1 + 900 µs after it was due: 411 µs past the 500 µs deadline.
        assert!((d.worst_lateness_us.unwrap() - 411.0).abs() < 1e-9, "{:?}", d.worst_lateness_us);
        assert_eq!(d.worst_misses.first().map(|w| w.seq), Some(5), "the latest answer first");
        let seqs: Vec<u64> = d.worst_misses.iter().map(|w| w.seq).collect();
        assert_eq!(seqs.len(), 5, "every miss with an answer, {seqs:?}");
    }

    /// The misses before the first answer in time are the start-up's, said apart; later ones are
    /// not, however long their burst.
    #[test]
    fn the_misses_before_the_first_answer_in_time_are_the_start_ups() {
        let missed = [true, true, true, false, true, true, false, false];
        let records: Vec<PlantRecord> =
            missed.iter().enumerate().map(|(k, &m)| sample(k as u64, m, 5, None).0).collect();
        let d = deadline_summary(&records, &[], 500.0);
        assert_eq!((d.misses, d.start_up_misses), (5, 3));
        let after = d.rate_after_start_up.unwrap();
        assert!((after - 2.0 / 5.0).abs() < 1e-15, "{after}");
        // Never answered in time: every miss is the start-up's, and no rate after it.
        let d = deadline_summary(&records[..3], &[], 500.0);
        assert_eq!((d.misses, d.start_up_misses, d.rate_after_start_up), (3, 3, None));
    }

    /// The first 1000 and the worst 100 of many misses, whatever their number.
    #[test]
    fn the_lists_of_misses_stay_bounded_and_keep_the_worst() {
        let mut stats = DeadlineStats::new(500.0);
        for seq in 0..100_000u64 {
            let (record, answer) = sample(seq, seq % 3 == 0, 5, Some((5, 1, 1 + (seq * 7919) % 10_000)));
            stats.push(&record, answer.as_ref());
        }
        let d = stats.finish();
        assert_eq!(d.misses, 33_334);
        assert_eq!(d.first_missed_seqs.len(), FIRST_MISSES_KEPT);
        assert_eq!(d.first_missed_seqs[..3], [0, 3, 6]);
        assert_eq!(d.worst_misses.len(), WORST_MISSES_KEPT);
        // Brute force: the 100 latest of all the misses' answers.
        let mut all: Vec<f64> = (0..100_000u64)
            .filter(|s| s % 3 == 0)
            .map(|s| ((5 + 5 + 1 + 1 + (s * 7919) % 10_000) as f64 - 500.0).max(0.0))
            .collect();
        all.sort_by(|a, b| b.total_cmp(a));
        let kept: Vec<f64> = d.worst_misses.iter().map(|w| w.lateness_us).collect();
        assert_eq!(kept, all[..WORST_MISSES_KEPT]);
    }
}
