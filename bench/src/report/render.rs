//! The report as text, in the manner of cyclictest and wrk: one line per hop, then misses,
//! safety, faults, the bus and the processes.

use super::RunReport;
use std::fmt::Write as _;

/// The report as text: one line per hop, then misses and processes.
pub fn render(report: &RunReport) -> String {
    let mut s = String::new();
    hops(&mut s, report);
    deadline(&mut s, report);
    safety_and_faults(&mut s, report);
    if let Some(c) = &report.can {
        can(&mut s, c);
    }
    if let Some(r) = &report.remote {
        let _ = writeln!(
            s,
            "  remote on {}: {}; {} states put, {} forces taken ({} unmatched), {} samples of another type refused; \
             {} joins refused ({} wrong token, {} already joined, {} another joining){}",
            r.endpoint,
            match (r.joined, r.target_left) {
                (false, _) => "no target joined",
                (true, false) => "a target joined",
                (true, true) => "a target joined, then left",
            },
            r.states_put,
            r.forces_taken,
            r.forces_unmatched,
            r.refused,
            r.joins_refused,
            r.wrong_tokens,
            r.joins_already_joined,
            r.joins_another_joining,
            if r.network_not_positive > 0 {
                format!("; {} answers with a network time not positive", r.network_not_positive)
            } else {
                String::new()
            }
        );
    }
    rerun_and_processes(&mut s, report);
    s
}

fn hops(s: &mut String, report: &RunReport) {
    let _ = writeln!(
        s,
        "run ({}): {} of {} samples, {}",
        report.head.mode, report.head.samples_recorded, report.head.samples_planned, report.head.outcome
    );
    if report.head.outcome == "actuator off" {
        let at = report.safety.force_timeout_at_s.map_or("-".to_string(), |t| format!("{t:.3} s"));
        let _ = writeln!(
            s,
            "  the actuator went off at {at}: no answer applied for the force timeout, which latched zero force; the run ended there (run.force_timeout_fails = false goes on)"
        );
    }
    let _ = writeln!(s, "  {}", report.head.control.line());
    let _ = writeln!(
        s,
        "  {:<27} {:>7} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}   (µs)",
        "hop", "count", "min", "p50", "p90", "p99", "p99.9", "max"
    );
    // Nothing measured reads "—", not 0.
    let us = |v: Option<f64>| v.map_or_else(|| "—".to_string(), |v| format!("{v:.1}"));
    for h in &report.hops {
        let _ = writeln!(
            s,
            "  {:<27} {:>7} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
            h.name,
            h.count,
            us(h.min_us),
            us(h.p50_us),
            us(h.p90_us),
            us(h.p99_us),
            us(h.p999_us),
            us(h.max_us)
        );
    }
    let disagreeing: Vec<String> =
        report.hops.iter().filter(|h| h.not_positive > 0).map(|h| format!("{} {}", h.name, h.not_positive)).collect();
    if !disagreeing.is_empty() {
        let _ = writeln!(
            s,
            "  not positive (the end stamped before the start: two clocks disagree; left out of the figures): {}",
            disagreeing.join(", ")
        );
    }
}

fn deadline(s: &mut String, report: &RunReport) {
    let d = &report.deadline;
    if report.head.mode.contains("lockstep") {
        // The plant waited for every answer: no deadline to miss; a sample without an answer
        // applied is a failure of the controller (it ended the run there), not lateness.
        let _ = writeln!(
            s,
            "  lockstep (the plant waits for each answer: no deadline): {} of {} samples without an answer applied, {} never answered{}",
            d.misses,
            report.head.samples_recorded,
            d.never_answered,
            if d.first_missed_seqs.is_empty() {
                String::new()
            } else {
                format!(", first {:?}", &d.first_missed_seqs[..d.first_missed_seqs.len().min(10)])
            }
        );
    } else {
        deadline_line(s, d);
    }
    // The deadline's own lines together, then the host's floor (it was between them).
    deadline_causes(s, report);
    if let Some(floor) = &report.host_floor {
        let _ = writeln!(s, "  {}", floor.line());
    }
}

fn deadline_line(s: &mut String, d: &crate::report::DeadlineSummary) {
    let _ = writeln!(
        s,
        "  deadline {} µs: {} misses (rate {}), worst lateness {} µs, {} never answered, first {:?}{}",
        d.deadline_us,
        d.misses,
        d.rate.map_or_else(|| "—".to_string(), |r| format!("{r:.2e}")),
        d.worst_lateness_us.map_or_else(|| "—".to_string(), |us| format!("{us:.1}")),
        d.never_answered,
        &d.first_missed_seqs[..d.first_missed_seqs.len().min(10)],
        if d.first_missed_seqs.len() > 10 { " ..." } else { "" }
    );
}

fn deadline_causes(s: &mut String, report: &RunReport) {
    let d = &report.deadline;
    let lockstep = report.head.mode.contains("lockstep");
    match d.rate_after_start_up {
        _ if lockstep => {}
        _ if d.start_up_misses == 0 => {}
        Some(rate) => {
            let _ = writeln!(
                s,
                "    {} of them before the first answer in time (the start-up); after it the rate is {rate:.2e}",
                d.start_up_misses
            );
        }
        None => {
            let _ = writeln!(s, "    no sample was answered in time: there is no rate after the start-up (null)");
        }
    }
    if d.misses > 0 {
        let c = &d.causes;
        // (Lockstep has no time to miss by: its line above says what went unanswered.)
        if !lockstep {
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
        if c.actuator_off > 0 {
            let _ = writeln!(
                s,
                "    {} answered but not applied: the actuator was off (safety: force timeout, safe state)",
                c.actuator_off
            );
        }
        if c.refused > 0 {
            let _ = writeln!(
                s,
                "    {} answered with a torque the drive refused (non-finite): the old torque stayed",
                c.refused
            );
        }
    }
    if d.duplicate_answers > 0 {
        let _ = writeln!(
            s,
            "    {} duplicate answers (a second answer to a seq already answered): ignored, the first applied",
            d.duplicate_answers
        );
    }
}

fn safety_and_faults(s: &mut String, report: &RunReport) {
    let c = &report.head.controller;
    let paths: Vec<String> = c.paths.iter().map(|(name, n)| format!("{name} {n}")).collect();
    let command = c.command.as_ref().map_or(String::new(), |cmd| format!(" `{cmd}`"));
    if c.kind == "bus" {
        // A board's answers are torque frames: nothing says how it computed them.
        let _ = writeln!(s, "  controller on the bus{command}");
    } else {
        let _ = writeln!(s, "  controller {}{command}: answers in time by path: {}", c.kind, paths.join(", "));
    }
    let g = &report.safety;
    let at = |t: Option<f64>| t.map_or("-".to_string(), |t| format!("{t:.3} s"));
    let _ = writeln!(
        s,
        "  safety {}: max |force applied| {:.3} N of {} N, {} non-finite applied; clamped {}, non-finite {} {}; force timeout {}, safe state {}, zero force from {}",
        if g.holds { "held" } else { "VIOLATED" },
        g.max_abs_force_applied_n,
        g.u_max_n,
        g.non_finite_applied,
        g.forces_clamped,
        // The shared-memory plant and can-bridge apply zero instead; a drive keeps its old torque.
        if c.kind == "bus" { "refused by the drive" } else { "made zero" },
        g.non_finite_refused,
        at(g.force_timeout_at_s),
        at(g.safe_state_at_s),
        at(g.zero_force_from_s)
    );
    for f in &report.faults {
        let _ = writeln!(s, "  fault {}: {}", f.spec, f.effect);
    }
}

fn can(s: &mut String, c: &super::CanSummary) {
    let states = match c.counted_by.as_str() {
        "can-bridge" => format!("{} states published, ", c.states_published),
        _ => "counted by the drive emulator: ".into(),
    };
    let _ = writeln!(
        s,
        "  CAN {}: {states}{} torque frames ({} clamped); frames used {}, refused: unknown id {}, wrong length {}, non-finite {}, wrong format {}, error frames {} (bus off {})",
        c.interface,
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

fn rerun_and_processes(s: &mut String, report: &RunReport) {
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
        let died = match (p.died, p.killed_at_stop) {
            (true, _) => " (died during the run)",
            (false, true) => " (killed: it did not exit after STOP)",
            _ => "",
        };
        let cpu = match (p.cpu_s, p.life_s, p.cpu_percent) {
            (Some(c), Some(l), Some(pc)) => format!(", CPU {c:.3} s in its {l:.3} s ({pc:.1} % of one CPU)"),
            _ => String::new(),
        };
        let name = p.command.as_ref().map_or(p.name.clone(), |command| format!("the controller `{command}`"));
        let _ = writeln!(s, "  {name} pid {}: {}{when}{died}{cpu}", p.pid, p.ended);
    }
}
