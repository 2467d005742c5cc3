//! The controller as a process: wait for a state, run the built-in controller, publish the force.

use crate::{BuiltIn, Controller};
use anyhow::Result;
use hil_core::Config;
use hil_core::fault::Fault;
use hil_core::inbox::{Inbox, Outbox};
use hil_core::ipc::{Access, Commands, RunServices, parent_is_gone};
use hil_core::messages::{Command, ForceMsg, StateMsg};
use hil_core::rt::{now_ns, sleep_until_ns};

/// Answers states until told to stop. `lockstep`: states come as fast as the plant can send
/// them, so there is no due time to sleep towards. `faults`: the injected misbehaviour (answers
/// held back, or replaced by another force) for the samples in their windows.
pub fn run(config: &Config, run_id: &str, lockstep: bool, faults: &[Fault]) -> Result<()> {
    // Set-up: every allocation happens here.
    let node = hil_core::ipc::process_node(&format!("controller-{run_id}"))?;
    let services = RunServices::new(&node, run_id, Access::Open)?;
    let states = Inbox::<StateMsg>::new(&services.state, &services.state_wakeup, &config.run)?;
    let mut forces = Outbox::<ForceMsg>::new(&services.force, &services.force_wakeup)?;
    let commands = Commands::new(&services)?;
    let mut controller = BuiltIn::new(config, config.controller.kind)?;
    let period_ns = (config.mpc.dt_s * 1e9).round() as u64;
    warm_up(config, &mut forces)?;
    // Until START, a rehearsal state is answered whenever one is there (looked for between the
    // command polls, never waited for: a wait here would swallow the first states of a run whose
    // START came meanwhile, as in the 1-vCPU CAN guest, where hil-bench sends REHEARSE again
    // before the first rehearsal's answer).
    // (Connections made every 10 ms meanwhile: the plant or the bridge may come after us.)
    let mut connect_at_ns = 0;
    let rehearsing = || {
        if now_ns() >= connect_at_ns {
            connect_at_ns = now_ns() + 10_000_000;
            states.connect()?;
            forces.connect()?;
        }
        rehearse(config, &states, &mut forces)
    };
    let Some(start_ns) = commands.wait_for_start_while(rehearsing)? else {
        return Ok(());
    };
    // START means every process is connected: make the connections now, not on sample 0.
    states.connect()?;
    forces.connect()?;

    // Per cycle.
    let mut next_seq = 0u64;
    let mut last_force_n = 0.0;
    loop {
        let due_ns = (!lockstep).then(|| start_ns + next_seq * period_ns);
        forces.prepare()?;
        let wait_until = due_ns.map_or(now_ns(), |d| d.max(now_ns())) + 20_000_000;
        let accept = |s: &StateMsg| s.seq >= next_seq && s.seq != StateMsg::REHEARSAL_SEQ;
        if let Some(state) = states.wait(due_ns, wait_until, accept)? {
            let received_ns = now_ns();
            let (force_n, path, iterations) = match controller.answer(&state.state) {
                Ok(a) => (a.force_n, a.path, a.iterations),
                // A non-finite measurement: hold the force (the plant checks again).
                Err(_) => (last_force_n, ForceMsg::PATH_FAILED, 0),
            };
            let solve_ns = now_ns() - received_ns;
            last_force_n = force_n;
            let t_s = state.seq as f64 * config.mpc.dt_s;
            let mut force_n = force_n;
            for fault in faults.iter().filter(|f| f.covers(t_s)) {
                match *fault {
                    Fault::Force { force_n: injected_n, .. } => force_n = injected_n,
                    Fault::Delay { by_s, .. } => sleep_until_ns(now_ns() + (by_s * 1e9) as u64),
                    _ => {}
                }
            }
            forces.send(|| force_msg(&state, received_ns, force_n, solve_ns, path, iterations))?;
            next_seq = state.seq + 1;
        }
        while let Some(c) = commands.poll()? {
            if c.kind == Command::STOP {
                return Ok(());
            }
        }
        if parent_is_gone() {
            anyhow::bail!("hil-bench went away");
        }
    }
}

/// Answers the rehearsal state (sent on REHEARSE, before START) if one is waiting, on a controller
/// of its own, as [`warm_up`] does: the run's controller keeps no trace of it, so lockstep still
/// equals sim.
fn rehearse(config: &Config, states: &Inbox<StateMsg>, forces: &mut Outbox<ForceMsg>) -> Result<()> {
    let Some(state) = states.newest(&|s: &StateMsg| s.seq == StateMsg::REHEARSAL_SEQ)? else { return Ok(()) };
    let received_ns = now_ns();
    let mut controller = BuiltIn::new(config, config.controller.kind)?;
    let answer = controller.answer(&state.state);
    let solve_ns = now_ns() - received_ns;
    let (force_n, path, iterations) =
        answer.map_or((0.0, ForceMsg::PATH_FAILED, 0), |a| (a.force_n, a.path, a.iterations));
    forces.send(|| force_msg(&state, received_ns, force_n, solve_ns, path, iterations))?;
    forces.prepare()
}

/// The answer to `state` (its seq and stamps copied), stamped as sent now.
fn force_msg(state: &StateMsg, received_ns: u64, force_n: f64, solve_ns: u64, path: u32, iterations: u32) -> ForceMsg {
    ForceMsg {
        seq: state.seq,
        sampled_ns: state.sampled_ns,
        state_sent_ns: state.sent_ns,
        received_ns,
        sent_ns: now_ns(),
        force_n,
        solve_ns,
        path,
        iterations,
    }
}

/// Runs the step's code before START, on a controller of its own (so the run's keeps no trace
/// of it), and loans the first force sample: the first answer is then not a cold one. On an
/// emulated CPU the first pass through the MPC's code costs hundreds of ms (its code is
/// translated as it first runs); can-bridge, which idles the drive after can.force_timeout_s
/// without a force, timed out on it.
fn warm_up(config: &Config, forces: &mut Outbox<ForceMsg>) -> Result<()> {
    let mut controller = BuiltIn::new(config, config.controller.kind)?;
    let _ = controller.answer(&config.plant.x0);
    let _ = controller.answer(&config.plant.x0);
    forces.prepare()
}
