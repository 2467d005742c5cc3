//! After a run's loop: STOP, then each process's last records until its exit record (the
//! bridge's final counters, the link's record of the last answer, the plant's last record that
//! says how many it sent), each wait bounded.

use super::collect::Collector;
use super::process::Proc;
use super::supervise::{Run, Supervised};
use super::taps::drain;
use crate::loops::LoopKind;
use hil_core::messages::Command;
use std::time::{Duration, Instant};

/// The processes' last records after the loop; the first tap that failed, in words.
/// The first STOP says how the run ended (a remote target's `join` exits by it), from `ended`:
/// (interrupted, a process died or a tap failed, answers for samples never sent).
pub fn take(run: &Run, procs: &[Proc], records: &mut Collector, ended: (bool, bool, u64)) -> Result<(), String> {
    let end_code = end_code(ended.0, ended.1, records, ended.2);
    let mut failed = None;
    if run.kind.on_can()
        && let Err(why) = wait_for_exit_record(run, records, end_code, Collector::bridge_exited, |r| {
            drain(&run.taps.bridge, "bridge record", |b| r.bridge(b))
        })
    {
        failed.get_or_insert(why);
    }
    let link_alive = procs.iter().any(|p| p.name == "remote-link" && p.ended.is_none());
    if link_alive
        && let Err(why) = wait_for_exit_record(run, records, end_code, Collector::link_exited, |r| {
            drain(&run.taps.link, "link record", |l| r.link(l))
        })
    {
        failed.get_or_insert(why);
    }
    // The plant's records after the loop, only tallied, until its last record: it says how many
    // it sent, so that none is lost unsaid.
    if run.kind != LoopKind::CanExternal && records.plant_exit().is_none() {
        let plant_alive = procs.iter().any(|p| p.name == "plant-proc" && p.ended.is_none());
        let exited: fn(&Collector) -> bool = if plant_alive { |r| r.plant_exit().is_some() } else { |_| true };
        let take = |r: &mut Collector| drain(&run.taps.records, "plant record", |p| r.plant_after_loop(p));
        if let Err(why) = take(records).and_then(|()| wait_for_exit_record(run, records, end_code, exited, take)) {
            failed.get_or_insert(why);
        }
    }
    failed.map_or(Ok(()), Err)
}

/// STOP, then a process's last records until its exit record (the bridge's final counters, the
/// remote link's record of the last sample's answer, may still be on their way to the tap): at
/// most 500 ms.
fn wait_for_exit_record<'c>(
    run: &Run,
    records: &mut Collector<'c>,
    end_code: u64,
    exited: fn(&Collector<'c>) -> bool,
    mut take: impl FnMut(&mut Collector<'c>) -> Result<(), String>,
) -> Result<(), String> {
    let _ = run.commands.send_copy(Command { kind: Command::STOP, start_ns: end_code });
    let until = Instant::now() + Duration::from_millis(500);
    while !exited(records) && Instant::now() < until {
        take(records)?;
        std::thread::sleep(Duration::from_millis(2));
    }
    Ok(())
}

impl Supervised<'_> {
    /// How the run ended, as STOP's code says it to the processes (Command::END_...): what the
    /// remote target's `hil-bench join` exits by.
    pub fn end_code(&self) -> u64 {
        let failed = self.died.is_some() || self.broken.is_some() || self.not_started.is_some();
        end_code(self.interrupted.is_some(), failed, &self.collector, self.unsent_answers.0)
    }
}

/// STOP's code (Command::END_...) for a run interrupted or not, failed or not, with `records`.
pub fn end_code(interrupted: bool, failed: bool, records: &Collector, unsent_answers: u64) -> u64 {
    let short = records.recorded() < records.samples
        || records.plant_records_lost().is_some_and(|n| n > 0)
        || unsent_answers > 0;
    match () {
        _ if interrupted => Command::END_INTERRUPTED,
        _ if failed => Command::END_FAILED,
        _ if records.fell_seq.is_some() => Command::END_FELL,
        _ if short => Command::END_SHORT,
        _ => Command::END_COMPLETED,
    }
}
