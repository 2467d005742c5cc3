//! The plant on a CAN bus, as the two ODrive nodes a real rig has: the cart's drive (takes
//! Set_Input_Torque and Set_Axis_State, sends encoder estimates and heartbeats) and the
//! pendulum's encoder (sends encoder estimates and heartbeats, from the moment it is started:
//! a board may wait for them). Like a real drive it applies a torque the moment the frame
//! arrives, late or not, clamped to its torque limit; the record says which answers missed.
//! When the controller is on the bus itself (`controller.kind = "bus"`), the drive's frame
//! counters are the run's bus counters: it sends them as the run's bridge record at its end.

use crate::Plant;
use crate::drive::Drive;
use crate::process::Pacing;
use anyhow::Result;
use can_bridge::bus::{Arrival, Bus};
use can_bridge::codec::{self, AXIS_STATE_IDLE, Message};
use can_bridge::mapping::Mapping;
use hil_core::fault::Fault;
use hil_core::ipc::{Access, Commands, RunServices, parent_is_gone};
use hil_core::messages::{BridgeRecord, BusCounters, Command, PlantRecord};
use hil_core::rt::{now_ns, sleep_until_ns};
use hil_core::{Config, ControllerKind};

/// The first torque frame after a sample's encoder pair.
#[derive(Clone, Copy, Default)]
struct Answer {
    frame_index: u64,
    rx_ns: u64,
    applied_ns: u64,
    /// What the drive did to it ([`hil_core::safety`] flags: CLAMPED).
    flags: u32,
}

/// The plant with its drive and its place on the bus.
struct Rig<'a> {
    plant: Plant,
    drive: Drive,
    mapping: Mapping,
    bus: &'a Bus,
    cart: u8,
    pendulum: u8,
    /// Simulated time reached, ns (real time: CLOCK_MONOTONIC).
    plant_time_ns: u64,
    pacing: Pacing,
    /// Standalone: the pendulum is held upright by hand (the plant does not move) until the
    /// drive first enters closed-loop control, as on a real rig.
    held: bool,
    /// The frames the drive took off the bus: used and refused by reason.
    counters: BusCounters,
}

impl Rig<'_> {
    fn force_n(&self) -> f64 {
        self.mapping.force_n(self.drive.torque_nm())
    }

    /// Integrates with the present force up to `t_ns` (real time only).
    fn advance_to(&mut self, t_ns: u64) {
        self.held &= self.drive.axis_state != codec::AXIS_STATE_CLOSED_LOOP;
        if self.pacing == Pacing::RealTime && t_ns > self.plant_time_ns {
            if !self.held {
                let force = self.force_n();
                self.plant.step(force, (t_ns - self.plant_time_ns) as f64 * 1e-9);
            }
            self.plant_time_ns = t_ns;
        }
    }

    /// Sends both encoders' estimates of the present state; returns when the second was written.
    fn send_estimates(&self) -> Result<u64> {
        let [y, y_dot, theta, theta_dot] = self.plant.state();
        let (cart_pos, cart_vel) = self.mapping.cart_rev(y, y_dot);
        let (pend_pos, pend_vel) = self.mapping.pendulum_rev(theta, theta_dot);
        let estimates = |pos: f64, vel: f64| Message::EncoderEstimates { pos_rev: pos as f32, vel_rev_s: vel as f32 };
        self.bus.send(&codec::encode(self.cart, &estimates(cart_pos, cart_vel)))?;
        self.bus.send(&codec::encode(self.pendulum, &estimates(pend_pos, pend_vel)))
    }

    fn send_heartbeats(&self) -> Result<()> {
        let cart = Message::Heartbeat { axis_error: self.drive.axis_error, axis_state: self.drive.axis_state as u8 };
        self.bus.send(&codec::encode(self.cart, &cart))?;
        let encoder = Message::Heartbeat { axis_error: 0, axis_state: AXIS_STATE_IDLE as u8 };
        self.bus.send(&codec::encode(self.pendulum, &encoder))?;
        Ok(())
    }

    /// Acts on one frame (counting it); returns the torque command's (frame index, rx) if it
    /// was one. A non-finite torque for this drive is refused (the old torque stays) but is an
    /// answer all the same: (0, rx), so that the sample reads "answered, refused", not "never
    /// answered" (and lockstep does not wait on after it).
    fn on_arrival(&mut self, arrival: &Arrival) -> Option<(u64, u64)> {
        let c = &mut self.counters;
        let (id, extended, payload) = arrival.frame.data_or_count(c)?;
        let message = match codec::decode(id, extended, false, payload) {
            Ok((node, m @ (Message::SetInputTorque { .. } | Message::SetAxisState { .. } | Message::ClearErrors)))
                if node == self.cart =>
            {
                c.used += 1;
                m
            }
            // Other nodes' traffic, and what a drive does not take (heartbeats, estimates).
            Ok(_) | Err(codec::DecodeError::UnknownCommand(_)) => {
                c.unknown_id += 1;
                return None;
            }
            Err(e) => {
                // A command for another node that is malformed is not the drive's business.
                if codec::split_id(id as u16).0 == self.cart {
                    match e {
                        codec::DecodeError::WrongLength { .. } => c.wrong_length += 1,
                        codec::DecodeError::NonFinite(cmd) => {
                            c.non_finite += 1;
                            if cmd == codec::CMD_SET_INPUT_TORQUE {
                                return Some((0, arrival.rx_ns));
                            }
                        }
                        _ => c.wrong_format += 1,
                    }
                } else {
                    c.unknown_id += 1;
                }
                return None;
            }
        };
        // The old torque acts until this frame was read.
        self.advance_to(arrival.read_ns);
        let is_torque = self.drive.on_message(&message, arrival.read_ns);
        is_torque.then_some((self.drive.torque_frames, arrival.rx_ns))
    }
}

/// Runs the emulated rig for the configured duration; returns when done or told to stop.
/// Without a `run_id` it runs on its own (real time, starting at once, reporting to nobody).
/// `faults`: the bus faults injected at the drive's socket (can-drop, can-corrupt).
pub fn run(config: &Config, run_id: Option<&str>, pacing: Pacing, faults: &[Fault]) -> Result<()> {
    // Set-up: every allocation happens here. The bus first: the bridge's first commands come
    // as soon as the run starts. Standalone (no run id): a rig of its own on the bus, for a
    // bridge that believes it talks to real hardware.
    let bus = Bus::open(&config.can.interface)?.with_fault_specs(faults, 0xd21e);
    let board = config.controller.kind == ControllerKind::Bus;
    let node = run_id.map(|id| hil_core::ipc::process_node(&format!("plant-{id}"))).transpose()?;
    let services = match (&node, run_id) {
        (Some(node), Some(id)) => Some(RunServices::new(node, id, Access::Open)?),
        _ => None,
    };
    let records = match &services {
        Some(s) => Some(s.record.publisher_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?),
        None => None,
    };
    let commands = services.as_ref().map(Commands::new).transpose()?;
    // With the controller on the bus, the drive's counters are the run's (there is no bridge).
    let counters_out = match (&services, board) {
        (Some(s), true) => Some(s.bridge_record.publisher_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?),
        _ => None,
    };
    let can = &config.can;
    let watchdog_ns = if pacing == Pacing::Lockstep { 0 } else { (can.watchdog_timeout_s * 1e9) as u64 };
    let mut rig = Rig {
        plant: Plant::new(&config.plant),
        drive: Drive::new(watchdog_ns, config.mpc.u_max_n * can.pulley_radius_m),
        mapping: Mapping::new(can),
        bus: &bus,
        cart: can.cart_node_id as u8,
        pendulum: can.pendulum_node_id as u8,
        plant_time_ns: 0,
        pacing,
        held: run_id.is_none(),
        counters: BusCounters::default(),
    };
    let samples = config.samples() as u64;
    let pairs = can.pairs_per_sample(config.mpc.dt_s);
    let period_ns = (config.mpc.dt_s * 1e9).round() as u64;
    let tick_ns = period_ns / pairs;
    let deadline_ns = (config.run.deadline_us * 1e3).round() as u64;
    let heartbeat_ns = (can.heartbeat_period_s * 1e9) as u64;
    // Until START the drive and the encoder say they are there (idle); what is sent to them
    // waits in the socket for sample 0.
    let start_ns = match &commands {
        Some(commands) => {
            let mut next_beat_ns = now_ns();
            let beat = || {
                if now_ns() >= next_beat_ns {
                    next_beat_ns = now_ns() + heartbeat_ns;
                    rig.send_heartbeats()?;
                }
                Ok(())
            };
            match commands.wait_for_start_while(beat)? {
                Some(start_ns) => start_ns,
                None => return Ok(()),
            }
        }
        None => now_ns() + 100_000_000,
    };

    // Per sample, in `pairs` ticks: sample, send the estimates, serve the bus until the next tick.
    rig.plant_time_ns = start_ns;
    let mut next_heartbeat_ns = start_ns;
    // Sample records sent, and how the loop ended: said in the last record.
    let mut sent = 0u64;
    // SAFE came from hil-bench.
    let mut safe_seen = false;
    let mut run_samples = || -> Result<u32> {
        for k in 0..samples {
            let mut sampled = (0u64, [0.0; 4], 0u64);
            let mut answer: Option<Answer> = None;
            let scheduled_ns = start_ns + k * period_ns;
            for tick in 0..pairs {
                let tick_start_ns = scheduled_ns + tick * tick_ns;
                if pacing == Pacing::RealTime || k == 0 && tick == 0 {
                    sleep_until_ns(tick_start_ns);
                }
                let woke_ns = now_ns();
                rig.advance_to(woke_ns);
                let estimates_sent_ns = rig.send_estimates()?;
                if tick == 0 {
                    sampled = (woke_ns, rig.plant.state(), estimates_sent_ns);
                }
                if now_ns() >= next_heartbeat_ns {
                    rig.send_heartbeats()?;
                    next_heartbeat_ns += heartbeat_ns;
                }
                let tick_end_ns = tick_start_ns + tick_ns;
                // Lockstep: the sample's answer is awaited; everything else is served until the tick's end.
                let mut await_answer = pacing == Pacing::Lockstep && tick == 0;
                loop {
                    let until = match (pacing, await_answer) {
                        (Pacing::Lockstep, true) => now_ns() + 20_000_000,
                        // Lockstep has no clock to keep: serve what is waiting, then go on.
                        (Pacing::Lockstep, false) => now_ns(),
                        (Pacing::RealTime, _) => tick_end_ns,
                    };
                    match bus.receive_until(until)? {
                        Some(arrival) => {
                            // In real time a torque frame that came before this sample's estimates
                            // went out answers an earlier sample, late: applied, but not this one's
                            // answer. (Lockstep has no late answers, and must not wait on a stamp.)
                            if let Some((frame_index, rx_ns)) = rig.on_arrival(&arrival)
                                && answer.is_none()
                                && (pacing == Pacing::Lockstep || rx_ns >= sampled.2)
                            {
                                answer = Some(if frame_index == 0 {
                                    // Refused: nothing applied.
                                    Answer { frame_index, rx_ns, applied_ns: 0, flags: hil_core::safety::NON_FINITE }
                                } else {
                                    let flags = rig.drive.last_torque_flags;
                                    Answer { frame_index, rx_ns, applied_ns: arrival.read_ns, flags }
                                });
                                await_answer = false;
                            }
                        }
                        None if await_answer => {
                            if stop_requested(commands.as_ref(), board.then_some(&mut rig.drive), &mut safe_seen)? {
                                return Ok(PlantRecord::EXIT_STOPPED);
                            }
                            if parent_is_gone() {
                                return Ok(PlantRecord::EXIT_BENCH_GONE);
                            }
                            // SAFE (a stalled or dead controller, Ctrl-C) ends the wait, and the
                            // loop at this sample; a stopped drive awaits no answer either.
                            await_answer &= !rig.drive.stopped && !safe_seen;
                        }
                        None => break,
                    }
                    rig.drive.check_watchdog(now_ns());
                }
                rig.drive.check_watchdog(now_ns());
                match pacing {
                    Pacing::RealTime => rig.advance_to(tick_end_ns),
                    Pacing::Lockstep => {
                        let force = rig.force_n();
                        rig.plant.step(force, tick_ns as f64 * 1e-9);
                    }
                }
            }
            // A lockstep loop ended by SAFE: this sample is its last, and the safe state's.
            let lockstep_safe = pacing == Pacing::Lockstep && safe_seen;
            let force_n = if lockstep_safe { 0.0 } else { rig.force_n() };
            let friction = rig.plant.friction(force_n);
            let answered = answer.unwrap_or_default();
            let in_time = answer.is_some_and(|a| {
                a.applied_ns != 0 && (a.applied_ns <= scheduled_ns + deadline_ns || pacing == Pacing::Lockstep)
            });
            let record = PlantRecord {
                seq: k,
                scheduled_ns,
                woke_ns: sampled.0,
                state: sampled.1,
                force_n,
                applied_ns: answered.applied_ns,
                missed: u32::from(!in_time),
                safe: u32::from(rig.drive.axis_state != codec::AXIS_STATE_CLOSED_LOOP || lockstep_safe),
                force_flags: answered.flags
                    | if rig.drive.stopped || lockstep_safe { hil_core::safety::SAFE_STATE } else { 0 },
                estimates_sent_ns: sampled.2,
                friction_n: [friction.coulomb_n, friction.viscous_n, friction.normal_n],
                torque_frame_index: answered.frame_index,
                torque_frame_rx_ns: answered.rx_ns,
                axis_state: rig.drive.axis_state,
                axis_error: rig.drive.axis_error,
                ..PlantRecord::default()
            };
            if let Some(records) = &records {
                records.send_copy(record).map_err(|e| anyhow::anyhow!("sending a record: {e:?}"))?;
                sent += 1;
            }
            if stop_requested(commands.as_ref(), board.then_some(&mut rig.drive), &mut safe_seen)? {
                return Ok(PlantRecord::EXIT_STOPPED);
            }
            // Lockstep has no time to go on in under the safe state: nothing after this sample is
            // stepped or counted.
            if pacing == Pacing::Lockstep && safe_seen {
                return Ok(PlantRecord::EXIT_SAFE);
            }
            if records.is_some() && parent_is_gone() {
                return Ok(PlantRecord::EXIT_BENCH_GONE);
            }
        }
        Ok(PlantRecord::EXIT_COMPLETED)
    };
    let ended = run_samples();

    // After the run: the drive's counters, when they are the run's.
    if let Some(out) = &counters_out {
        let injected = bus.injected();
        let counters = BusCounters {
            injected_dropped_rx: injected.dropped_rx,
            injected_dropped_tx: injected.dropped_tx,
            injected_corrupted: injected.corrupted,
            ..rig.counters
        };
        let record = BridgeRecord {
            kind: BridgeRecord::DRIVE_EXIT,
            seq: rig.drive.torque_clamped,
            from_ns: now_ns(),
            counters,
            torque_frame_index: rig.drive.torque_frames,
            axis_state: rig.drive.axis_state,
            axis_error: rig.drive.axis_error,
            ..BridgeRecord::default()
        };
        out.send_copy(record).map_err(|e| anyhow::anyhow!("sending the drive's counters: {e:?}"))?;
    }
    match (&records, &commands) {
        (Some(records), Some(commands)) => crate::process::finish(records, commands, ended, sent),
        _ => ended.map(|_| ()),
    }
}

/// True on STOP. A drive on a bus does not hear hil-bench's SAFE when can-bridge is there (the
/// bridge does, and the drive's own watchdog covers a bridge that is gone); with the controller
/// on the bus itself (`e_stop`) SAFE is the rig's emergency stop: the drive goes idle and stays so.
/// `safe_seen` is set on SAFE.
fn stop_requested(commands: Option<&Commands>, e_stop: Option<&mut Drive>, safe_seen: &mut bool) -> Result<bool> {
    let Some(commands) = commands else { return Ok(false) };
    let mut e_stop = e_stop;
    while let Some(c) = commands.poll()? {
        match c.kind {
            Command::STOP => return Ok(true),
            Command::SAFE => {
                *safe_seen = true;
                if let Some(drive) = e_stop.as_deref_mut() {
                    drive.emergency_stop();
                }
            }
            _ => {}
        }
    }
    Ok(false)
}
