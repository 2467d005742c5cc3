//! The bench's end of the link, in controller-proc's place: the run's states and commands out
//! to Zenoh, the target's forces back in, each answer recorded with the bench's stamps t1 (state
//! put) and t4 (force taken) and the target's own turn (t3 - t2) as a duration.

use crate::sample::subscribe;
use crate::session::{self, End, JOIN_KEY};
use crate::wire::{JOIN_TYPE_NAME, Wire, WireCommand, WireForce, WireState, encode};
use anyhow::{Context, Result};
use hil_core::Config;
use hil_core::fault::Fault;
use hil_core::inbox::{Inbox, Outbox};
use hil_core::ipc::{self, Access, Commands, RunServices, parent_is_gone, service_name};
use hil_core::messages::{Command, ForceMsg, LinkRecord, StateMsg};
use hil_core::rt::now_ns;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::SignalHandlingMode;
use iceoryx2::service::ipc_threadsafe::Service as Shared;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use zenoh::Wait;
use zenoh::pubsub::Publisher as ZenohPublisher;
use zenoh::sample::SampleKind;

/// States remembered for the answers still to come (a power of two: the slot is seq's low bits).
const REMEMBERED: usize = 64;

/// What the link knows of one state it put on the network.
#[derive(Clone, Copy, Default)]
struct Stamps {
    seq: u64,
    sampled_ns: u64,
    plant_sent_ns: u64,
    /// When the link took it off shared memory, ns.
    taken_ns: u64,
    /// t1: when the link put it on the network, ns.
    put_ns: u64,
    valid: bool,
}

/// A state held back by `delay:link`, due out at `due_ns`.
#[derive(Clone, Copy)]
struct Held {
    due_ns: u64,
    taken_ns: u64,
    state: StateMsg,
}

/// States a `delay:link` may hold at once (a 60 ms delay at 1 kHz holds 60).
const HELD: usize = 256;

/// Puts `state` (taken off shared memory at `taken_ns`) on the network, remembering its stamps.
fn put_state(link: &Link, state_out: &ZenohPublisher<'static>, state: &StateMsg, taken_ns: u64) -> Result<()> {
    let put_ns = now_ns();
    if let Ok(mut stamps) = link.stamps.lock() {
        stamps[state.seq as usize % REMEMBERED] = Stamps {
            seq: state.seq,
            sampled_ns: state.sampled_ns,
            plant_sent_ns: state.sent_ns,
            taken_ns,
            put_ns,
            valid: true,
        };
    }
    let wire = WireState { seq: state.seq, sampled_ns: state.sampled_ns, sent_ns: put_ns, state: state.state };
    let bytes: [u8; WireState::SIZE] = encode(&wire);
    state_out.put(bytes).wait().map_err(|e| anyhow::anyhow!("putting a state: {e}"))?;
    link.states_put.fetch_add(1, Ordering::Relaxed);
    Ok(())
}

/// What the Zenoh callbacks and the link's thread share.
struct Link {
    stamps: Mutex<[Stamps; REMEMBERED]>,
    /// The force publisher to the plant, made once a target joined.
    forces: Mutex<Option<Outbox<ForceMsg, Shared>>>,
    records: Mutex<Publisher<Shared, LinkRecord, ()>>,
    joined: AtomicBool,
    target_left: AtomicBool,
    stopping: AtomicBool,
    states_put: AtomicU64,
    forces_taken: AtomicU64,
    forces_unmatched: AtomicU64,
    refused: AtomicU64,
    wrong_tokens: AtomicU64,
    joins_already_joined: AtomicU64,
    joins_another_joining: AtomicU64,
    dropped_by_fault: AtomicU64,
    delayed_by_fault: AtomicU64,
    /// Whether a force could not be sent to the plant (said once: the callback runs per sample).
    force_send_failed: AtomicBool,
    /// The first refusal's text, reported once.
    first_refusal: Mutex<Option<String>>,
    /// The target the join was answered for (its id, and when): one at a time.
    claim: Mutex<Option<(String, u64)>>,
}

/// How long an answered join holds the run for its target before its liveliness token comes:
/// twice the longest a target waits for an answer (5 s), so that a target that gave up on a lost
/// answer never acts on it after another was let in.
const CLAIM_NS: u64 = 10_000_000_000;

impl Link {
    fn counters(&self, kind: u32, at_ns: u64) -> LinkRecord {
        LinkRecord {
            kind,
            state_put_ns: at_ns,
            states_put: self.states_put.load(Ordering::Relaxed),
            forces_taken: self.forces_taken.load(Ordering::Relaxed),
            forces_unmatched: self.forces_unmatched.load(Ordering::Relaxed),
            refused: self.refused.load(Ordering::Relaxed),
            wrong_tokens: self.wrong_tokens.load(Ordering::Relaxed),
            joins_already_joined: self.joins_already_joined.load(Ordering::Relaxed),
            joins_another_joining: self.joins_another_joining.load(Ordering::Relaxed),
            dropped_by_fault: self.dropped_by_fault.load(Ordering::Relaxed),
            delayed_by_fault: self.delayed_by_fault.load(Ordering::Relaxed),
            ..LinkRecord::default()
        }
    }

    fn record(&self, record: LinkRecord) {
        if let Ok(records) = self.records.lock() {
            let _ = records.send_copy(record);
        }
    }

    /// Whether the target `id` may join: the first to ask, or the same one asking again (its
    /// answer lost); another while one is joined, or joining, is refused with the reason.
    /// A refusal is counted by its cause.
    fn claim(&self, id: &str) -> Result<(), &'static str> {
        let mut claim = self.claim.lock().map_err(|_| "the bench's join lock failed")?;
        let now = now_ns();
        match claim.as_ref() {
            Some((claimed, _)) if claimed == id => return Ok(()),
            Some(_) if self.joined.load(Ordering::Relaxed) => {
                self.joins_already_joined.fetch_add(1, Ordering::Relaxed);
                return Err("a target has already joined this run");
            }
            Some((_, at)) if now.saturating_sub(*at) < CLAIM_NS => {
                self.joins_another_joining.fetch_add(1, Ordering::Relaxed);
                return Err("another target is joining this run");
            }
            _ => {}
        }
        *claim = Some((id.to_string(), now));
        Ok(())
    }

    fn refuse(&self, what: String) {
        self.refused.fetch_add(1, Ordering::Relaxed);
        if let Ok(mut first) = self.first_refusal.lock()
            && first.is_none()
        {
            eprintln!("remote-link: refused {what}");
            *first = Some(what);
        }
    }

    /// A force from the target: matched to its state, sent to the plant, recorded.
    fn answer(&self, force: WireForce) {
        let taken_ns = now_ns();
        self.forces_taken.fetch_add(1, Ordering::Relaxed);
        let stamps = self.stamps.lock().ok().map(|s| s[force.seq as usize % REMEMBERED]);
        let Some(stamps) = stamps.filter(|s| s.valid && s.seq == force.seq) else {
            self.forces_unmatched.fetch_add(1, Ordering::Relaxed);
            return;
        };
        let message = ForceMsg {
            seq: force.seq,
            sampled_ns: stamps.sampled_ns,
            state_sent_ns: stamps.plant_sent_ns,
            // The bench's clock only: the controller "received" the state when the link took it,
            // and "sent" the force when the link had it back; its own step is a duration.
            received_ns: stamps.taken_ns,
            sent_ns: 0,
            force_n: force.force_n,
            solve_ns: force.step_ns.max(1),
            path: force.path,
            iterations: force.iterations,
        };
        if let Ok(mut forces) = self.forces.lock()
            && let Some(forces) = forces.as_mut()
        {
            let sent = forces.send(|| ForceMsg { sent_ns: now_ns(), ..message }).and_then(|()| forces.prepare());
            if let Err(e) = sent
                && !self.force_send_failed.swap(true, Ordering::Relaxed)
            {
                eprintln!("remote-link: sending the force for sample {} to the plant failed: {e:#}", force.seq);
            }
        }
        let mut record = self.counters(LinkRecord::ANSWER, stamps.put_ns);
        record.seq = force.seq;
        record.force_taken_ns = taken_ns;
        record.target_turn_ns = force.target_sent_ns.saturating_sub(force.target_received_ns);
        record.step_ns = force.step_ns;
        self.record(record);
    }
}

/// Carries the run `run_id` to the target that joins on `config.remote.listen` with
/// `config.remote.token`, until STOP (Ok) or until the target leaves (an error naming it);
/// `faults`: the link's own (`delay:link`, `drop:link`), on the states in their windows.
pub fn run(config: &Config, run_id: &str, lockstep: bool, faults: &[Fault]) -> Result<()> {
    let listen = config.remote.listen.as_str();
    anyhow::ensure!(
        !listen.is_empty(),
        "remote.listen is not set: the endpoint a target joins on, e.g. tcp/192.168.1.10:7447"
    );
    anyhow::ensure!(!config.remote.token.is_empty(), "remote.token is not set (hil-bench makes one for each run)");

    // Set-up: the run's services, then the network.
    let node = ipc::process_node(&format!("link-{run_id}"))?;
    let services = RunServices::new(&node, run_id, Access::Open)?;
    let states = Inbox::<StateMsg>::new(&services.state, &services.state_wakeup, &config.run)?;
    let commands = Commands::new(&services)?;
    let shared_node = ipc::node_of::<Shared>(&format!("link-cb-{run_id}"), SignalHandlingMode::Disabled)?;
    let records = ipc::channel::<Shared, LinkRecord>(
        &shared_node,
        &service_name(run_id, "link", "record"),
        Access::Open,
        ipc::TAP_BUFFER,
    )?
    .publisher_builder()
    .create()
    .map_err(|e| anyhow::anyhow!("creating the link record publisher: {e:?}"))?;
    let link = Arc::new(Link {
        stamps: Mutex::new([Stamps::default(); REMEMBERED]),
        forces: Mutex::new(None),
        records: Mutex::new(records),
        joined: AtomicBool::new(false),
        target_left: AtomicBool::new(false),
        stopping: AtomicBool::new(false),
        states_put: AtomicU64::new(0),
        forces_taken: AtomicU64::new(0),
        forces_unmatched: AtomicU64::new(0),
        refused: AtomicU64::new(0),
        wrong_tokens: AtomicU64::new(0),
        joins_already_joined: AtomicU64::new(0),
        joins_another_joining: AtomicU64::new(0),
        dropped_by_fault: AtomicU64::new(0),
        delayed_by_fault: AtomicU64::new(0),
        force_send_failed: AtomicBool::new(false),
        first_refusal: Mutex::new(None),
        claim: Mutex::new(None),
    });

    let tls = session::Tls {
        certificate: &config.remote.tls_certificate,
        private_key: &config.remote.tls_private_key,
        root_ca: "",
    };
    let session = session::open(End::Listen(listen), &tls)?;
    let state_key = session::key(run_id, "plant", "state");
    let command_key = session::key(run_id, "bench", "command");
    let state_out = session::loop_publisher(&session, &state_key, WireState::TYPE_NAME)?;
    let command_out = session::loop_publisher(&session, &command_key, WireCommand::TYPE_NAME)?;
    let _alive = session
        .liveliness()
        .declare_token(session::key(run_id, "bench", "alive"))
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring the bench's liveliness token: {e}"))?;
    // The target's forces, handled in Zenoh's thread as they come: no hand-off to ours.
    let (on_force, on_refused) = (Arc::clone(&link), Arc::clone(&link));
    let _forces_in = subscribe::<WireForce>(
        &session,
        session::key(run_id, "controller", "force"),
        move |force| on_force.answer(force),
        move |refused| on_refused.refuse(format!("a force from the target: {refused}")),
    )?;
    // The target's presence: it has joined when its token comes (after the join's answer reached
    // it: an answer lost to a query's timeout joins no one), and left when the token goes with its
    // session (an exit, or a network that failed).
    let on_presence = Arc::clone(&link);
    let _presence = session
        .liveliness()
        .declare_subscriber(session::key(run_id, "target", "alive"))
        .callback(move |sample| match sample.kind() {
            SampleKind::Put => on_presence.joined.store(true, Ordering::Relaxed),
            SampleKind::Delete if on_presence.joined.load(Ordering::Relaxed) => {
                on_presence.target_left.store(true, Ordering::Relaxed);
            }
            SampleKind::Delete => {}
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring the target's liveliness subscriber: {e}"))?;
    let join_reply = join_reply(config, run_id, lockstep);
    let on_join = Arc::clone(&link);
    let token = config.remote.token.clone();
    let _join = session
        .declare_queryable(JOIN_KEY)
        .callback(move |query| {
            let presented = query.parameters().get("token").unwrap_or("");
            let answer = if presented != token {
                on_join.wrong_tokens.fetch_add(1, Ordering::Relaxed);
                on_join.record(on_join.counters(LinkRecord::EVENT_WRONG_TOKEN, now_ns()));
                eprintln!("remote-link: refused a target that presented a wrong token");
                query.reply_err("wrong token: the bench's is printed by hil-bench run (or set with --token)").wait()
            } else if let Err(why) = on_join.claim(query.parameters().get("id").unwrap_or("")) {
                on_join.record(on_join.counters(LinkRecord::EVENT_JOIN_REFUSED, now_ns()));
                eprintln!("remote-link: refused a target: {why}");
                query.reply_err(why).wait()
            } else {
                query.reply(JOIN_KEY, join_reply.as_str()).encoding(session::encoding(JOIN_TYPE_NAME)).wait()
            };
            if let Err(e) = answer {
                eprintln!("remote-link: answering a join: {e}");
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring the join queryable on {JOIN_KEY}: {e}"))?;
    eprintln!("remote-link: listening on {listen} for a target (hil-bench join {listen} --token ...)");

    // Until a target joins, no force publisher: hil-bench waits for it as for a local controller.
    while !link.joined.load(Ordering::Relaxed) {
        if let Some(c) = commands.poll()?
            && c.kind == Command::STOP
        {
            return Ok(());
        }
        anyhow::ensure!(!parent_is_gone(), "hil-bench went away before a target joined");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let force_channel = ipc::channel::<Shared, ForceMsg>(
        &shared_node,
        &service_name(run_id, "controller", "force"),
        Access::Open,
        ipc::TAP_BUFFER,
    )?;
    let force_wakeup =
        ipc::wakeup::<Shared>(&shared_node, &service_name(run_id, "controller", "force-wakeup"), Access::Open)?;
    let mut forces = Outbox::<ForceMsg, Shared>::new(&force_channel, &force_wakeup)?;
    forces.prepare()?;
    *link.forces.lock().map_err(|_| anyhow::anyhow!("the force publisher's lock"))? = Some(forces);
    link.record(link.counters(LinkRecord::EVENT_JOINED, now_ns()));
    eprintln!("remote-link: a target joined");

    // Per cycle: a state out as soon as it is there; the commands out as they come.
    let mut command_number = 0u64;
    let mut held = [None::<Held>; HELD];
    let mut connect_at_ns = 0;
    let mut last_taken_seq: Option<u64> = None;
    let drops_link = faults.iter().any(|f| matches!(f, Fault::LinkDrop { .. }));
    let result = loop {
        if now_ns() >= connect_at_ns {
            // The plant may come after us; the connections are made before sample 0 matters.
            connect_at_ns = now_ns() + 10_000_000;
            states.connect()?;
            if let Ok(forces) = link.forces.lock()
                && let Some(forces) = forces.as_ref()
            {
                forces.connect()?;
            }
        }
        // A held state (delay:link) goes out when due; the wait for the next ends then at the latest.
        let next_due_ns = held.iter().flatten().map(|h| h.due_ns).min();
        let wait_until = next_due_ns.map_or(now_ns() + 2_000_000, |due| due.min(now_ns() + 2_000_000));
        if let Some(state) = states.wait(None, wait_until, |_| true)? {
            let taken_ns = now_ns();
            let t_s = state.seq as f64 * config.mpc.dt_s;
            let rehearsal = state.seq == StateMsg::REHEARSAL_SEQ;
            // States a newer one superseded before this thread took them (the inbox keeps the
            // newest) did not go out either: in a drop:link window they count as dropped, so the
            // window's count is its samples whatever this machine's load.
            if !rehearsal {
                if let Some(last) = last_taken_seq.filter(|_| drops_link) {
                    let superseded_in_window = (last + 1..state.seq)
                        .filter(|q| {
                            let t_q = *q as f64 * config.mpc.dt_s;
                            faults.iter().any(|f| matches!(f, Fault::LinkDrop { .. }) && f.covers(t_q))
                        })
                        .count();
                    link.dropped_by_fault.fetch_add(superseded_in_window as u64, Ordering::Relaxed);
                }
                last_taken_seq = Some(state.seq);
            }
            let mut dropped = false;
            let mut delay_ns = 0;
            for fault in faults.iter().filter(|f| !rehearsal && f.covers(t_s)) {
                match *fault {
                    Fault::LinkDrop { .. } => dropped = true,
                    Fault::LinkDelay { by_s, .. } => delay_ns += (by_s * 1e9) as u64,
                    _ => {}
                }
            }
            if dropped {
                link.dropped_by_fault.fetch_add(1, Ordering::Relaxed);
            } else if delay_ns > 0 {
                // Held as a slow network would: each state as late, in order, none lost (a
                // queue of HELD; a state beyond it is dropped and counted as such).
                link.delayed_by_fault.fetch_add(1, Ordering::Relaxed);
                match held.iter_mut().find(|h| h.is_none()) {
                    Some(slot) => *slot = Some(Held { due_ns: taken_ns + delay_ns, taken_ns, state }),
                    None => {
                        link.dropped_by_fault.fetch_add(1, Ordering::Relaxed);
                    }
                }
            } else {
                put_state(&link, &state_out, &state, taken_ns)?;
            }
        }
        let now = now_ns();
        // Oldest first: in the order they came.
        while let Some(slot) =
            held.iter_mut().filter(|h| h.is_some_and(|h| h.due_ns <= now)).min_by_key(|h| h.map(|h| h.due_ns))
        {
            let h = slot.take().expect("filtered on Some");
            put_state(&link, &state_out, &h.state, h.taken_ns)?;
        }
        while let Some(c) = commands.poll()? {
            command_number += 1;
            let (kind, after_ns) = match c.kind {
                Command::START => (c.kind, c.start_ns as i64 - now_ns() as i64),
                Command::SIGNAL_TARGET => (WireCommand::SIGNAL, c.start_ns as i64),
                // How the run ended at the bench: the target's `join` exits by it.
                Command::STOP => (c.kind, c.start_ns as i64),
                kind => (kind, 0),
            };
            let wire = WireCommand { kind, after_ns, number: command_number };
            let bytes: [u8; WireCommand::SIZE] = encode(&wire);
            command_out.put(bytes).wait().map_err(|e| anyhow::anyhow!("putting a command: {e}"))?;
            if c.kind == Command::STOP {
                link.stopping.store(true, Ordering::Relaxed);
            }
        }
        if link.stopping.load(Ordering::Relaxed) {
            break Ok(());
        }
        if link.target_left.load(Ordering::Relaxed) {
            link.record(link.counters(LinkRecord::EVENT_TARGET_LEFT, now_ns()));
            break Err(anyhow::anyhow!(
                "the target left the run (its liveliness token on {listen} is gone: it exited, or the network failed)"
            ));
        }
        if parent_is_gone() {
            break Err(anyhow::anyhow!("hil-bench went away"));
        }
    };

    // After the run: the final counters, then the session closes (the target sees the bench go).
    link.record(link.counters(LinkRecord::EVENT_EXIT, now_ns()));
    // Let STOP reach the target before the session goes.
    std::thread::sleep(std::time::Duration::from_millis(50));
    session.close().wait().map_err(|e| anyhow::anyhow!("closing the Zenoh session: {e}")).context("after the run")?;
    result
}

/// What a target is told when it joins: the type name, the run id, the mode, the configuration
/// (its token left out).
fn join_reply(config: &Config, run_id: &str, lockstep: bool) -> String {
    let mut shown = config.clone();
    shown.remote.token.clear();
    format!(
        "{JOIN_TYPE_NAME}\n{run_id}\n{}\n{}",
        if lockstep { "lockstep" } else { "realtime" },
        shown.to_toml_string()
    )
}
