//! The target's end of the link (started by `hil-bench join`): joins the bench's run, makes a
//! local run of its own whose controller (controller-proc, or the user's program) answers the
//! bench's states; stamps t2 (state taken) and t3 (force put) on this host's clock.

use crate::sample::subscribe;
use crate::session::{self, End, JOIN_KEY};
use crate::wire::{JOIN_TYPE_NAME, Wire, WireCommand, WireForce, WireState, encode};
use anyhow::{Context, Result, bail};
use hil_core::Config;
use hil_core::inbox::{Inbox, Outbox};
use hil_core::ipc::{self, Access, RunServices, parent_is_gone, service_name};
use hil_core::messages::{Command, ForceMsg, StateMsg};
use hil_core::rt::now_ns;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::SignalHandlingMode;
use iceoryx2::service::ipc_threadsafe::Service as Shared;
use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh::sample::SampleKind;

/// t2 of the states still to be answered (a power of two: the slot is seq's low bits).
const REMEMBERED: usize = 64;

/// The run the bench described when this target joined.
#[derive(Debug, Clone, PartialEq)]
pub struct Joined {
    pub run_id: String,
    pub lockstep: bool,
    pub config_toml: String,
}

/// The join reply's text as the bench wrote it.
pub fn parse_join(text: &str) -> Result<Joined> {
    let mut lines = text.splitn(4, '\n');
    let type_name = lines.next().unwrap_or("");
    anyhow::ensure!(
        type_name == JOIN_TYPE_NAME,
        "the bench answered the join with {type_name:?}, not {JOIN_TYPE_NAME}: the two hosts run different builds of pendulum-hil"
    );
    let (Some(run_id), Some(mode), Some(config_toml)) = (lines.next(), lines.next(), lines.next()) else {
        bail!("the bench's join reply is cut short");
    };
    let lockstep = match mode {
        "lockstep" => true,
        "realtime" => false,
        other => bail!("the bench's join reply names the mode {other:?} (lockstep or realtime)"),
    };
    Ok(Joined { run_id: run_id.into(), lockstep, config_toml: config_toml.into() })
}

/// Asks the bench on `session` to join, presenting `token`, until it answers or `timeout` passes.
fn join(session: &zenoh::Session, endpoint: &str, token: &str, timeout: Duration) -> Result<Joined> {
    let until = Instant::now() + timeout;
    // Who asks, the same in every try: the bench answers one target, and it again if an answer
    // was lost (this host's pid and clock, unique among the targets of one run).
    let id = format!("{}-{}", std::process::id(), hil_core::rt::now_ns());
    loop {
        // Each query waits up to 5 s for the bench's answer (a slow machine's queryable may take
        // seconds): Zenoh answers a query that timed out with an error reply "Timeout".
        let wait =
            until.saturating_duration_since(Instant::now()).clamp(Duration::from_millis(200), Duration::from_secs(5));
        let replies = session
            .get(format!("{JOIN_KEY}?token={token};id={id}"))
            .timeout(wait)
            .wait()
            .map_err(|e| anyhow::anyhow!("asking to join on {endpoint}: {e}"))?;
        // The first reply decides (one bench listens on an endpoint); none: not there yet.
        if let Ok(reply) = replies.recv() {
            match reply.result() {
                Ok(sample) => return parse_join(&String::from_utf8_lossy(&sample.payload().to_bytes())),
                Err(e) if e.payload().to_bytes().as_ref() == b"Timeout" => {}
                Err(refusal) => bail!(
                    "the bench on {endpoint} refused to let this target join: {}",
                    String::from_utf8_lossy(&refusal.payload().to_bytes())
                ),
            }
        }
        if Instant::now() >= until {
            // A failed TLS handshake looks the same from here: no session, no answer.
            let tls = if endpoint.starts_with("tls/") {
                "; over tls/, is --tls-root-ca the authority that signed the bench's certificate, and does that \
                 certificate name the address you connect to?"
            } else {
                ""
            };
            bail!(
                "no bench answered on {endpoint} within {} s (is `hil-bench run --controller remote --listen {endpoint}` running, and the port open{tls})",
                timeout.as_secs_f64()
            );
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// What the Zenoh callbacks and the link's thread share.
struct Link {
    /// t2 by seq's low bits: (seq, t2).
    taken: Mutex<[(u64, u64); REMEMBERED]>,
    states: Mutex<Outbox<StateMsg, Shared>>,
    commands: Mutex<Publisher<Shared, Command, ()>>,
    last_command: AtomicU64,
    stopped: AtomicBool,
    bench_gone: AtomicBool,
    refused: AtomicU64,
}

impl Link {
    fn state(&self, state: WireState) {
        let taken_ns = now_ns();
        if let Ok(mut taken) = self.taken.lock() {
            taken[state.seq as usize % REMEMBERED] = (state.seq, taken_ns);
        }
        if let Ok(mut states) = self.states.lock() {
            // On this host's clock: "sampled" and "sent" when it arrived here.
            let _ = states.send(|| StateMsg {
                seq: state.seq,
                sampled_ns: taken_ns,
                sent_ns: now_ns(),
                state: state.state,
            });
            let _ = states.prepare();
        }
    }

    /// A sample of the wrong type or size from the bench: counted, the first said.
    fn refuse(&self, what: &str, refused: crate::wire::Refused) {
        if self.refused.fetch_add(1, Ordering::Relaxed) == 0 {
            eprintln!("remote-link: refused {what} from the bench: {refused}");
        }
    }

    fn command(&self, command: WireCommand) {
        // The bench may repeat a command (START until it is recorded): each number acts once.
        if self.last_command.fetch_max(command.number, Ordering::Relaxed) >= command.number {
            return;
        }
        match command.kind {
            Command::START | Command::SAFE | Command::STOP | Command::REHEARSE => {
                // START: sample 0 as far ahead on this clock as the bench said on its own.
                let start_ns =
                    if command.kind == Command::START { now_ns().saturating_add_signed(command.after_ns) } else { 0 };
                if let Ok(commands) = self.commands.lock() {
                    let _ = commands.send_copy(Command { kind: command.kind, start_ns });
                }
                if command.kind == Command::STOP {
                    self.stopped.store(true, Ordering::Relaxed);
                    // hil-bench join: the controller's exit from here on is the run's end, and
                    // how the bench's run ended (0 completed) its exit status.
                    say(&format!("stopped {}", command.after_ns));
                }
            }
            // hil-bench join acts on its controller's process: told on our standard output.
            WireCommand::SIGNAL => say(&format!("signal {}", command.after_ns)),
            _ => {
                self.refused.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

/// A line to hil-bench join (our standard output is its pipe).
fn say(line: &str) {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{line}");
    let _ = out.flush();
}

/// Joins the bench on `endpoint` with `token`; writes its configuration to `run_dir/config.toml`,
/// creates the local run `local_run_id`, says `joined <bench-run-id> lockstep|realtime` on
/// standard output, then carries the loop until the bench's STOP (Ok) or its leaving (an error).
/// `tls_root_ca`: for a tls/ endpoint, the authority that signed the bench's certificate.
pub fn run(
    endpoint: &str,
    token: &str,
    tls_root_ca: &str,
    local_run_id: &str,
    run_dir: &Path,
    timeout: Duration,
) -> Result<()> {
    // Set-up: the bench's run, then a local one like it.
    let tls = session::Tls { root_ca: tls_root_ca, ..session::Tls::default() };
    let session = session::open(End::Connect(endpoint), &tls)?;
    let joined = join(&session, endpoint, token, timeout)?;
    let config_path = run_dir.join("config.toml");
    std::fs::write(&config_path, &joined.config_toml).with_context(|| format!("writing {}", config_path.display()))?;
    let config = Config::load(Some(&config_path), &[]).context("the bench's configuration, on this host")?;
    // Pinned, with Zenoh's thread, to the CPU a plant would have on the bench (none runs here:
    // the controller keeps its own), at the default policy: SCHED_FIFO for all of them, Zenoh's
    // included, hung the 1 kHz preset's run with bench and target on one 2-vCPU host.
    if config.run.pin_cpus
        && let Err(e) = hil_core::rt::pin_all_threads(config.run.plant_cpu)
    {
        eprintln!("remote-link: the system refused CPU affinity {}: {e}; going on without it", config.run.plant_cpu);
    }
    let node = ipc::process_node(&format!("target-{local_run_id}"))?;
    let services = RunServices::new(&node, local_run_id, Access::Create)?;
    let forces = Inbox::<ForceMsg>::new(&services.force, &services.force_wakeup, &config.run)?;
    let shared_node = ipc::node_of::<Shared>(&format!("target-cb-{local_run_id}"), SignalHandlingMode::Disabled)?;
    let state_channel =
        ipc::channel::<Shared, StateMsg>(&shared_node, &service_name(local_run_id, "plant", "state"), Access::Open, 1)?;
    let state_wakeup =
        ipc::wakeup::<Shared>(&shared_node, &service_name(local_run_id, "plant", "state-wakeup"), Access::Open)?;
    let mut states = Outbox::<StateMsg, Shared>::new(&state_channel, &state_wakeup)?;
    states.prepare()?;
    let commands = ipc::channel::<Shared, Command>(
        &shared_node,
        &service_name(local_run_id, "bench", "command"),
        Access::Open,
        8,
    )?
    .publisher_builder()
    .create()
    .map_err(|e| anyhow::anyhow!("creating the local command publisher: {e:?}"))?;
    let link = Arc::new(Link {
        taken: Mutex::new([(u64::MAX, 0); REMEMBERED]),
        states: Mutex::new(states),
        commands: Mutex::new(commands),
        last_command: AtomicU64::new(0),
        stopped: AtomicBool::new(false),
        bench_gone: AtomicBool::new(false),
        refused: AtomicU64::new(0),
    });

    let run_id = joined.run_id.as_str();
    let force_out =
        session::loop_publisher(&session, &session::key(run_id, "controller", "force"), WireForce::TYPE_NAME)?;
    let (on_state, on_refused) = (Arc::clone(&link), Arc::clone(&link));
    let _states_in = subscribe::<WireState>(
        &session,
        session::key(run_id, "plant", "state"),
        move |state| on_state.state(state),
        move |refused| on_refused.refuse("a state", refused),
    )?;
    let (on_command, on_refused) = (Arc::clone(&link), Arc::clone(&link));
    let _commands_in = subscribe::<WireCommand>(
        &session,
        session::key(run_id, "bench", "command"),
        move |command| on_command.command(command),
        move |refused| on_refused.refuse("a command", refused),
    )?;
    let on_bench = Arc::clone(&link);
    let _bench = session
        .liveliness()
        .declare_subscriber(session::key(run_id, "bench", "alive"))
        .callback(move |sample| {
            if sample.kind() == SampleKind::Delete {
                on_bench.bench_gone.store(true, Ordering::Relaxed);
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring the bench's liveliness subscriber: {e}"))?;
    let _alive = session
        .liveliness()
        .declare_token(session::key(run_id, "target", "alive"))
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring the target's liveliness token: {e}"))?;
    say(&format!("joined {run_id} {}", if joined.lockstep { "lockstep" } else { "realtime" }));

    // Per cycle: each answer of the local controller out as soon as it is there.
    let mut connect_at_ns = 0;
    let mut stopped_at: Option<Instant> = None;
    let result = loop {
        if now_ns() >= connect_at_ns {
            // The controller comes after us: connect to its ports as they appear.
            connect_at_ns = now_ns() + 10_000_000;
            forces.connect()?;
            if let Ok(states) = link.states.lock() {
                states.connect()?;
            }
            if let Ok(commands) = link.commands.lock() {
                use iceoryx2::port::update_connections::UpdateConnections;
                let _ = commands.update_connections();
            }
        }
        if let Some(force) = forces.wait(None, now_ns() + 2_000_000, |_| true)? {
            let t2 =
                link.taken.lock().ok().map(|t| t[force.seq as usize % REMEMBERED]).filter(|&(seq, _)| seq == force.seq);
            if let Some((_, taken_ns)) = t2 {
                let sent_ns = now_ns();
                let wire = WireForce {
                    seq: force.seq,
                    force_n: force.force_n,
                    step_ns: force.step_ns(),
                    path: force.path,
                    iterations: force.iterations,
                    target_received_ns: taken_ns,
                    target_sent_ns: sent_ns,
                };
                let bytes: [u8; WireForce::SIZE] = encode(&wire);
                force_out.put(bytes).wait().map_err(|e| anyhow::anyhow!("putting a force: {e}"))?;
            }
        }
        if link.stopped.load(Ordering::Relaxed) {
            // The controller's last answer may still come; then go.
            let at = *stopped_at.get_or_insert_with(Instant::now);
            if at.elapsed() > Duration::from_millis(200) {
                break Ok(());
            }
        }
        // The bench closes its session after its STOP: gone then is the run's end, not a failure.
        if link.bench_gone.load(Ordering::Relaxed) && !link.stopped.load(Ordering::Relaxed) {
            if let Ok(commands) = link.commands.lock() {
                let _ = commands.send_copy(Command { kind: Command::STOP, start_ns: 0 });
            }
            break Err(anyhow::anyhow!(
                "the bench on {endpoint} went away before its STOP (it exited, or the network failed)"
            ));
        }
        if parent_is_gone() {
            break Err(anyhow::anyhow!("hil-bench join went away"));
        }
    };
    session.close().wait().map_err(|e| anyhow::anyhow!("closing the Zenoh session: {e}"))?;
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_join_reply_reads_back_and_another_build_is_refused_by_name() {
        let text = format!("{JOIN_TYPE_NAME}\nrun-7\nlockstep\n[plant]\nm = 1\n");
        let joined = parse_join(&text).unwrap();
        assert_eq!(joined, Joined { run_id: "run-7".into(), lockstep: true, config_toml: "[plant]\nm = 1\n".into() });
        let other = parse_join("pendulum_hil::Join/v2\nrun-7\nlockstep\n").unwrap_err().to_string();
        assert!(other.contains("pendulum_hil::Join/v2") && other.contains(JOIN_TYPE_NAME), "{other}");
        assert!(parse_join(&format!("{JOIN_TYPE_NAME}\nrun-7\nfast\nx")).is_err());
        assert!(parse_join(&format!("{JOIN_TYPE_NAME}\nrun-7")).is_err());
    }
}
