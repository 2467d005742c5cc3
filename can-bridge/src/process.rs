//! can-bridge as a process: two loops over one CAN socket. The receive loop turns encoder
//! frames into states and publishes them; the send loop turns each force into a
//! Set_Input_Torque frame (clamped to u_max_n) and keeps the drive safe. The drive is put in
//! closed loop at the controller's first force (idle until then, as a drive waiting for a
//! controller that is still starting should be); from there on: zero torque, then idle, on STOP,
//! SAFE, a drive fault, or no force for `can.force_timeout_s`.

use crate::assembler::Assembler;
use crate::bus::{Arrival, Bus};
use crate::codec::{self, Message};
use crate::mapping::Mapping;
use anyhow::{Context, Result};
use hil_core::Config;
use hil_core::fault::Fault;
use hil_core::inbox::{Inbox, Outbox};
use hil_core::ipc::{Access, Commands, RunServices, parent_is_gone};
use hil_core::messages::{BridgeRecord, Command, ForceMsg, StateMsg};
use hil_core::rt::now_ns;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};

/// What the two loops share (lock-free).
#[derive(Default)]
struct Shared {
    /// Sample 0's time from START, ns (0: not started yet).
    start_ns: AtomicU64,
    stop: AtomicBool,
    /// When the drive was put in closed loop (at the first force), ns (0: not yet).
    engaged_ns: AtomicU64,
    /// Cart drive's last heartbeat, and 1 once it reported an error or the bus went off.
    axis_state: AtomicU32,
    axis_error: AtomicU32,
    /// Heartbeats of the cart drive seen.
    heartbeats: AtomicU64,
    fault: AtomicBool,
    /// REHEARSE came: the receive loop publishes one rehearsal state (before START).
    rehearse: AtomicBool,
}

/// Runs the bridge until STOP. `lockstep`: the force timeout is off (answers may take any time).
/// `faults`: the bus faults to inject (can-drop, can-corrupt; others are not the bridge's).
pub fn run(config: &Config, run_id: &str, lockstep: bool, faults: &[Fault]) -> Result<()> {
    let bus = Arc::new(Bus::open(&config.can.interface)?.with_fault_specs(faults, 0x5eed));
    let shared = Arc::new(Shared::default());
    let receiver = {
        let (bus, shared, config, run_id) = (bus.clone(), shared.clone(), config.clone(), run_id.to_string());
        std::thread::Builder::new()
            .name("bus-to-state".into())
            .spawn(move || receive_loop(&config, &run_id, &bus, &shared))
            .context("starting the receive loop")?
    };
    let sent = send_loop(config, run_id, &bus, &shared, lockstep);
    shared.stop.store(true, Ordering::Relaxed);
    let received = receiver.join().map_err(|_| anyhow::anyhow!("the receive loop panicked"))?;
    sent.and(received)
}

/// Frames kept while waiting for START: more than arrive before a late START is seen (heartbeats
/// at 10 Hz and a pair per sample), few enough to sit on the stack.
const HELD_FRAMES: usize = 256;

/// Bus -> state.
fn receive_loop(config: &Config, run_id: &str, bus: &Bus, shared: &Shared) -> Result<()> {
    // Set-up.
    let node = hil_core::ipc::process_node(&format!("bridge-rx-{run_id}"))?;
    let services = RunServices::new(&node, run_id, Access::Open)?;
    let mut states = Outbox::<StateMsg>::new(&services.state, &services.state_wakeup)?;
    let records = services.bridge_record.publisher_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let can = &config.can;
    let mut assembler = Assembler::new(
        Mapping::new(can),
        can.cart_node_id as u8,
        can.pendulum_node_id as u8,
        can.pairs_per_sample(config.mpc.dt_s),
    );
    let mut seq = 0u64;
    let error_grace_ns = (2.0 * can.heartbeat_period_s * 1e9) as u64;

    // Until START says when sample 0 is, the socket is drained into a ring of the newest frames:
    // left in the socket, a long wait (a remote target joining for tens of seconds on a slow
    // machine) filled its receive buffer with heartbeats, and the kernel dropped sample 0's
    // estimates (seen: 276 stale frames held, the pendulum's first estimates lost, lockstep stalled).
    let mut held = [None::<Arrival>; HELD_FRAMES];
    let mut held_count = 0usize;
    let mut start_ns = 0;
    while start_ns == 0 && !shared.stop.load(Ordering::Relaxed) {
        if let Some(arrival) = bus.receive_until(now_ns() + 100_000)? {
            held[held_count % HELD_FRAMES] = Some(arrival);
            held_count += 1;
        }
        start_ns = shared.start_ns.load(Ordering::Acquire);
        // The rehearsal state: the configured start (no frame before START counts).
        if shared.rehearse.swap(false, Ordering::AcqRel) {
            states.connect()?;
            let state = config.plant.x0;
            states.send(|| {
                let now = now_ns();
                StateMsg { seq: StateMsg::REHEARSAL_SEQ, sampled_ns: now, sent_ns: now, state }
            })?;
        }
    }
    // START means every process is connected: make the connections now, not on sample 0.
    states.connect()?;

    // Per frame (a frame stamped before START, with 1 ms of slack for the kernel's CLOCK_REALTIME
    // stamps converted once at open, is stale).
    let mut on_arrival = |arrival: &Arrival, states: &mut Outbox<StateMsg>| -> Result<()> {
        if arrival.rx_ns + 1_000_000 < start_ns {
            return Ok(());
        }
        let assembled = assembler.on_arrival(arrival);
        let drive = assembler.drive;
        shared.axis_state.store(u32::from(drive.axis_state), Ordering::Relaxed);
        shared.axis_error.store(drive.axis_error, Ordering::Relaxed);
        shared.heartbeats.store(drive.heartbeats, Ordering::Release);
        // An error the drive reported before it was engaged (a real drive's watchdog of an
        // earlier run, say) is what the engagement clears: it counts once the heartbeats after
        // the ClearErrors had time to come.
        let engaged_ns = shared.engaged_ns.load(Ordering::Acquire);
        let errors_count = engaged_ns != 0 && arrival.rx_ns > engaged_ns + error_grace_ns;
        if (drive.axis_error != 0 && errors_count) || assembler.counters.bus_off > 0 {
            shared.fault.store(true, Ordering::Relaxed);
        }
        let Some(assembled) = assembled else { return Ok(()) };
        let mut sent_ns = 0;
        states.send(|| {
            sent_ns = now_ns();
            StateMsg { seq, sampled_ns: assembled.first_rx_ns, sent_ns, state: assembled.state }
        })?;
        let record = BridgeRecord {
            kind: BridgeRecord::STATE,
            seq,
            state: assembled.state,
            from_ns: assembled.first_rx_ns,
            to_ns: sent_ns,
            axis_state: u32::from(drive.axis_state),
            axis_error: drive.axis_error,
            counters: with_injected(assembler.counters, bus),
            ..BridgeRecord::default()
        };
        records.send_copy(record).map_err(|e| anyhow::anyhow!("sending a bridge record: {e:?}"))?;
        seq += 1;
        Ok(())
    };
    for arrival in (held_count.saturating_sub(HELD_FRAMES)..held_count).filter_map(|i| held[i % HELD_FRAMES]) {
        on_arrival(&arrival, &mut states)?;
    }
    while !shared.stop.load(Ordering::Relaxed) {
        states.prepare()?;
        let Some(arrival) = bus.receive_until(now_ns() + 5_000_000)? else { continue };
        on_arrival(&arrival, &mut states)?;
    }

    // After the run: the final counters.
    let record = BridgeRecord {
        kind: BridgeRecord::EVENT_EXIT,
        seq,
        from_ns: now_ns(),
        counters: with_injected(assembler.counters, bus),
        axis_state: u32::from(assembler.drive.axis_state),
        axis_error: assembler.drive.axis_error,
        ..BridgeRecord::default()
    };
    records.send_copy(record).map_err(|e| anyhow::anyhow!("sending the final bridge record: {e:?}"))?;
    Ok(())
}

/// The frame counters with what the injected bus faults did.
fn with_injected(mut counters: hil_core::messages::BusCounters, bus: &Bus) -> hil_core::messages::BusCounters {
    let injected = bus.injected();
    counters.injected_dropped_rx = injected.dropped_rx;
    counters.injected_dropped_tx = injected.dropped_tx;
    counters.injected_corrupted = injected.corrupted;
    counters
}

/// Force -> torque frame, and the drive's safety.
fn send_loop(config: &Config, run_id: &str, bus: &Bus, shared: &Shared, lockstep: bool) -> Result<()> {
    // Set-up.
    let node = hil_core::ipc::process_node(&format!("bridge-tx-{run_id}"))?;
    let services = RunServices::new(&node, run_id, Access::Open)?;
    let forces = Inbox::<ForceMsg>::for_answers(&services, &config.run)?;
    let records = services.bridge_record.publisher_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let commands = Commands::new(&services)?;
    let mapping = Mapping::new(&config.can);
    let cart = config.can.cart_node_id as u8;
    let u_max_n = config.mpc.u_max_n;
    let timeout_ns = (config.can.force_timeout_s * 1e9) as u64;
    let poll_ns = ((config.mpc.dt_s * 1e9) as u64 / 4).clamp(100_000, 5_000_000);
    let rehearse = || {
        shared.rehearse.store(true, Ordering::Release);
        Ok(())
    };
    let Some(start_ns) = commands.wait_for_start_rehearsing(rehearse)? else { return Ok(()) };
    forces.connect()?;
    shared.start_ns.store(start_ns, Ordering::Release);

    // The drive stays idle until the controller's first force: a controller still starting (an
    // emulated CPU translating its code, a Python interpreter importing) must not find a drive
    // that its silence has idled for good. At the first force: clear its errors, closed loop.
    let engage = || -> Result<()> {
        bus.send(&codec::encode(cart, &Message::ClearErrors))?;
        let engaged_ns =
            bus.send(&codec::encode(cart, &Message::SetAxisState { state: codec::AXIS_STATE_CLOSED_LOOP }))?;
        shared.engaged_ns.store(engaged_ns, Ordering::Release);
        Ok(())
    };
    let mut engaged = false;

    // Per force.
    let mut heartbeats_seen = 0u64;
    let mut frames_sent = 0u64;
    let mut next_seq = 0u64;
    let mut last_force_ns = 0u64;
    let mut active = true;
    let send = |torque_nm: f64, seq: u64, from_ns: u64, force_flags: u32, frames_sent: &mut u64| -> Result<()> {
        let frame = codec::encode(cart, &Message::SetInputTorque { torque_nm: torque_nm as f32 });
        let sent_ns = bus.send(&frame)?;
        *frames_sent += 1;
        let record = BridgeRecord {
            kind: BridgeRecord::TORQUE,
            seq,
            torque_frame_index: *frames_sent,
            from_ns,
            to_ns: sent_ns,
            torque_nm,
            force_flags,
            axis_state: shared.axis_state.load(Ordering::Relaxed),
            axis_error: shared.axis_error.load(Ordering::Relaxed),
            ..BridgeRecord::default()
        };
        records.send_copy(record).map_err(|e| anyhow::anyhow!("sending a bridge record: {e:?}"))?;
        Ok(())
    };
    // Zero torque first (the drive stops pushing at once), then idle (it stops trying).
    let make_safe = |why: u32, next_seq: u64, frames_sent: &mut u64| -> Result<()> {
        send(0.0, u64::MAX, now_ns(), hil_core::safety::SAFE_STATE, frames_sent)?;
        bus.send(&codec::encode(cart, &Message::SetAxisState { state: codec::AXIS_STATE_IDLE }))?;
        let record = BridgeRecord {
            kind: why,
            seq: next_seq,
            from_ns: now_ns(),
            axis_state: shared.axis_state.load(Ordering::Relaxed),
            axis_error: shared.axis_error.load(Ordering::Relaxed),
            ..BridgeRecord::default()
        };
        records.send_copy(record).map_err(|e| anyhow::anyhow!("sending a bridge record: {e:?}"))?;
        Ok(())
    };
    loop {
        // The rehearsal's answer is never applied.
        let accept = |f: &ForceMsg| f.seq >= next_seq && f.seq != StateMsg::REHEARSAL_SEQ;
        if let Some(force) = forces.wait(None, now_ns() + poll_ns, accept)? {
            let received_ns = now_ns();
            next_seq = force.seq + 1;
            last_force_ns = received_ns;
            if active {
                if !engaged {
                    engaged = true;
                    engage()?;
                }
                let (force_n, flags) = hil_core::safety::safe_force_n(force.force_n, u_max_n);
                send(mapping.torque_nm(force_n), force.seq, received_ns, flags, &mut frames_sent)?;
            }
        }
        // A drive without errors that reports idle (it came up after our start, say) is asked
        // again for closed-loop control, once per heartbeat.
        let heartbeats = shared.heartbeats.load(Ordering::Acquire);
        if active && engaged && heartbeats > heartbeats_seen {
            heartbeats_seen = heartbeats;
            if shared.axis_error.load(Ordering::Relaxed) == 0
                && shared.axis_state.load(Ordering::Relaxed) != codec::AXIS_STATE_CLOSED_LOOP
            {
                bus.send(&codec::encode(cart, &Message::SetAxisState { state: codec::AXIS_STATE_CLOSED_LOOP }))?;
            }
        }
        if active {
            if shared.fault.load(Ordering::Relaxed) {
                active = false;
                make_safe(BridgeRecord::EVENT_DRIVE_FAULT, next_seq, &mut frames_sent)?;
                eprintln!(
                    "can-bridge: drive fault (axis error {:#x}, or bus off): zero torque, idle",
                    shared.axis_error.load(Ordering::Relaxed)
                );
            } else if !lockstep && engaged && now_ns() > last_force_ns + timeout_ns {
                active = false;
                make_safe(BridgeRecord::EVENT_FORCE_TIMEOUT, next_seq, &mut frames_sent)?;
                eprintln!("can-bridge: no force for {} s: zero torque, idle", config.can.force_timeout_s);
            }
        }
        while let Some(c) = commands.poll()? {
            match c.kind {
                Command::STOP => {
                    if active {
                        make_safe(BridgeRecord::EVENT_STOPPED, next_seq, &mut frames_sent)?;
                    }
                    return Ok(());
                }
                Command::SAFE if active => {
                    active = false;
                    make_safe(BridgeRecord::EVENT_STOPPED, next_seq, &mut frames_sent)?;
                }
                _ => {}
            }
        }
        if parent_is_gone() {
            make_safe(BridgeRecord::EVENT_STOPPED, next_seq, &mut frames_sent)?;
            anyhow::bail!("hil-bench went away");
        }
    }
}
