//! The plant as a real-time process: every control period, at an absolute time, sample and
//! publish the state, wait for the answer until the deadline, apply it when it arrives (or keep
//! the previous force and record a miss), and report what happened to hil-bench. As an actuator
//! it applies only finite forces within ±u_max_n, and zero force once the controller has been
//! silent for `run.force_timeout_s`.

use crate::Plant;
use anyhow::Result;
use hil_core::Config;
use hil_core::inbox::{Inbox, Outbox};
use hil_core::ipc::{Access, Commands, RunServices, parent_is_gone};
use hil_core::messages::{Command, ForceMsg, PlantRecord, StateMsg};
use hil_core::rt::{now_ns, sleep_until_ns};

/// How the plant is paced.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pacing {
    /// By the wall clock: the measuring mode.
    RealTime,
    /// Each answer awaited before the next sample: deterministic, equal to `sim`.
    Lockstep,
}

/// Runs the plant for the configured duration; returns when done or told to stop.
pub fn run(config: &Config, run_id: &str, pacing: Pacing) -> Result<()> {
    // Set-up: every allocation happens here.
    let node = hil_core::ipc::process_node(&format!("plant-{run_id}"))?;
    let services = RunServices::new(&node, run_id, Access::Open)?;
    let mut states = Outbox::<StateMsg>::new(&services.state, &services.state_wakeup)?;
    let forces = Inbox::<ForceMsg>::for_answers(&services, &config.run)?;
    let records = services.record.publisher_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let commands = Commands::new(&services)?;
    let plant = Plant::new(&config.plant);
    let samples = config.samples() as u64;
    let period_ns = (config.mpc.dt_s * 1e9).round() as u64;
    let deadline_ns = (config.run.deadline_us * 1e3).round() as u64;
    let force_timeout_ns = (config.run.force_timeout_s * 1e9).round() as u64;
    let u_max_n = config.mpc.u_max_n;
    // The rehearsal state (before START, untimed, its answer never applied): the controller's
    // first pass through its own code is then not sample 0's.
    let rehearse = |states: &mut Outbox<StateMsg>| -> Result<()> {
        states.connect()?;
        let state = plant.state();
        states.send(|| {
            let now = now_ns();
            StateMsg { seq: StateMsg::REHEARSAL_SEQ, sampled_ns: now, sent_ns: now, state }
        })
    };
    let Some(start_ns) = commands.wait_for_start_rehearsing(|| rehearse(&mut states))? else { return Ok(()) };
    // START means every process is connected: make the connections now, not on sample 0.
    states.connect()?;
    forces.connect()?;

    // Per cycle. In real time the plant evolves in wall time: the force that acts until the
    // answer arrives is integrated up to that moment, the new one from then on.
    let mut safe = false;
    // SAFE from hil-bench (a death, Ctrl-C, a stalled lockstep controller): in lockstep it also
    // ends the wait for an answer that may never come.
    let mut commanded_safe = false;
    // A STOP taken while lockstep waited for an answer (it ends the loop after this sample).
    let mut stop_seen = false;
    // Latched, as a drive's watchdog: once the controller has been silent too long, zero force.
    let mut timed_out = false;
    let mut last_answer_ns = start_ns;
    let mut wall = crate::WallTime::new(plant, start_ns);
    // Sample records sent, and how the loop ended: said in the last record.
    let mut sent = 0u64;
    let mut run_samples = || -> Result<u32> {
        for k in 0..samples {
            let scheduled_ns = start_ns + k * period_ns;
            states.prepare()?;
            if pacing == Pacing::RealTime || k == 0 {
                sleep_until_ns(scheduled_ns);
            }
            let woke_ns = now_ns();
            if pacing == Pacing::RealTime {
                // Only the wake-up lateness is left to integrate: the rest was done ahead.
                wall.advance_to(woke_ns);
            }
            let state = wall.state();
            states.send(|| StateMsg { seq: k, sampled_ns: woke_ns, sent_ns: now_ns(), state })?;
            // A rig's operator stops at the fall: zero force from this sample on (run.stop_on_fall).
            safe |= config.run.stop_on_fall && state[2].abs() > config.run.fall_angle_rad;

            let answer = match pacing {
                Pacing::RealTime => forces.wait(None, scheduled_ns + deadline_ns, |f| f.seq == k)?,
                Pacing::Lockstep => loop {
                    if let Some(f) = forces.wait(None, now_ns() + 20_000_000, |f| f.seq == k)? {
                        break Some(f);
                    }
                    stop_seen |= stop_requested(&commands, &mut commanded_safe)?;
                    if stop_seen || commanded_safe || parent_is_gone() {
                        break None;
                    }
                },
            };
            let found_ns = now_ns();
            // An answer found after the deadline (the plant woke late from its wait) is a miss too:
            // it could only be applied late. The previous force stays.
            let answer = answer.filter(|_| pacing == Pacing::Lockstep || found_ns <= scheduled_ns + deadline_ns);
            // A SAFE that came while waiting acts on this sample already, not the next.
            let stop = stop_seen || stop_requested(&commands, &mut commanded_safe)?;
            safe |= commanded_safe;
            // (In the safe state the force is zero anyway: no timeout to latch.)
            if answer.is_none()
                && !safe
                && pacing == Pacing::RealTime
                && found_ns.saturating_sub(last_answer_ns) >= force_timeout_ns
            {
                timed_out = true;
            }
            // With the actuator off (the latched timeout, the safe state) an answer in time is not
            // applied: a miss, kept in the record with its times (cause "actuator off").
            let actuator_off = timed_out || safe;
            let applied = answer.filter(|_| !actuator_off);
            let applied_ns = if applied.is_some() { found_ns } else { 0 };
            if pacing == Pacing::RealTime && applied.is_some() {
                // The old force acts until the new one arrives.
                wall.advance_to(applied_ns);
            }
            // Only a finite force within ±u_max_n is applied; silence and the safe state mean zero.
            let mut force_n = wall.force_n();
            let mut force_flags = 0;
            if let Some(f) = applied {
                last_answer_ns = applied_ns.max(scheduled_ns);
                let (allowed_n, flags) = hil_core::safety::safe_force_n(f.force_n, u_max_n);
                force_n = allowed_n;
                force_flags |= flags;
            }
            if timed_out {
                force_n = 0.0;
                force_flags |= hil_core::safety::TIMED_OUT;
            }
            if safe {
                force_n = 0.0;
                force_flags |= hil_core::safety::SAFE_STATE;
            }
            let friction = wall.plant().friction(force_n);
            match pacing {
                // As `sim`: the answer acts from the sample on, for one whole period.
                Pacing::Lockstep => wall.step_period(force_n, config.mpc.dt_s),
                // Integrate ahead to the next sample while idle (no other force comes this period),
                // so that sampling costs only the wake-up lateness.
                Pacing::RealTime => {
                    wall.set_force(force_n);
                    wall.advance_to(scheduled_ns + period_ns);
                }
            }
            let record = PlantRecord {
                seq: k,
                scheduled_ns,
                woke_ns,
                state,
                force_n,
                force: answer.unwrap_or_default(),
                applied_ns,
                missed: u32::from(applied.is_none()),
                safe: u32::from(safe),
                force_flags,
                friction_n: [friction.coulomb_n, friction.viscous_n, friction.normal_n],
                ..PlantRecord::default()
            };
            records.send_copy(record).map_err(|e| anyhow::anyhow!("sending a record: {e:?}"))?;
            sent += 1;
            if timed_out && config.run.force_timeout_fails {
                return Ok(PlantRecord::EXIT_ACTUATOR_OFF);
            }
            // Lockstep has no time to go on in under the safe state: the failure (or Ctrl-C) that
            // brought it ends the loop at this sample, and nothing after it is stepped or counted.
            if pacing == Pacing::Lockstep && commanded_safe {
                return Ok(PlantRecord::EXIT_SAFE);
            }
            if stop || stop_requested(&commands, &mut commanded_safe)? {
                return Ok(PlantRecord::EXIT_STOPPED);
            }
            if parent_is_gone() {
                return Ok(PlantRecord::EXIT_BENCH_GONE);
            }
        }
        Ok(PlantRecord::EXIT_COMPLETED)
    };
    let ended = run_samples();
    finish(&records, &commands, ended, sent)
}

/// After the loop: the last record says how it ended and how many records came before it; a
/// loop that ran every sample then waits for STOP, so that its records stay until hil-bench has
/// taken them (a starved hil-bench saw none of a lockstep run that had ended before it looked).
pub(crate) fn finish(
    records: &hil_core::ipc::Publisher<PlantRecord>,
    commands: &Commands,
    ended: Result<u32>,
    sent: u64,
) -> Result<()> {
    let kind = *ended.as_ref().unwrap_or(&PlantRecord::EXIT_FAILED);
    let last = records.send_copy(PlantRecord::exit(kind, sent, now_ns()));
    let kind = ended?;
    last.map_err(|e| anyhow::anyhow!("sending the last record: {e:?}"))?;
    if PlantRecord::exit(kind, sent, 0).waits_for_stop() {
        commands.wait_for_stop()?;
    }
    Ok(())
}

/// Applies waiting commands; true on STOP. SAFE zeroes the force from now on.
fn stop_requested(commands: &Commands, safe: &mut bool) -> Result<bool> {
    while let Some(c) = commands.poll()? {
        match c.kind {
            Command::STOP => return Ok(true),
            Command::SAFE => *safe = true,
            _ => {}
        }
    }
    Ok(false)
}
