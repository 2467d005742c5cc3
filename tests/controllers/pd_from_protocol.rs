//! A controller written from docs/protocol.md alone, against stock iceoryx2 (no pendulum-hil
//! crate): the messages as its tables give them, the services as "Joining a run" names them, the
//! run as "A run" tells it (the rehearsal, START, one answer per state, STOP). Its law is
//! python/examples/pd.py's, so that in lockstep both give the same trajectory.
//!
//!     hil-bench run --controller-cmd target/debug/pd-from-protocol --x0 0,0,0.2,0

use iceoryx2::prelude::*;
use std::time::Duration;

/// `StateMsg`: `pendulum_hil::StateMsg/v1`, 56 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, ZeroCopySend)]
#[type_name("pendulum_hil::StateMsg/v1")]
struct StateMsg {
    seq: u64,
    sampled_ns: u64,
    sent_ns: u64,
    state: [f64; 4],
}

/// `ForceMsg`: `pendulum_hil::ForceMsg/v2`, 64 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, ZeroCopySend)]
#[type_name("pendulum_hil::ForceMsg/v2")]
struct ForceMsg {
    seq: u64,
    sampled_ns: u64,
    state_sent_ns: u64,
    received_ns: u64,
    sent_ns: u64,
    force_n: f64,
    solve_ns: u64,
    path: u32,
    iterations: u32,
}

/// `Command`: `pendulum_hil::Command/v1`, 16 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, ZeroCopySend)]
#[type_name("pendulum_hil::Command/v1")]
struct Command {
    kind: u32,
    start_ns: u64,
}

const STOP: u32 = 3;
const REHEARSAL_SEQ: u64 = u64::MAX;
/// "5 external".
const PATH_EXTERNAL: u32 = 5;
/// pd.py's gains.
const GAINS: [f64; 4] = [-15.0, -40.0, -110.0, -16.0];

/// CLOCK_MONOTONIC, ns: "All timestamps are CLOCK_MONOTONIC nanoseconds of this host."
fn now_ns() -> u64 {
    let mut t = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: a valid timespec to write.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut t) };
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}

fn env(name: &str) -> String {
    std::env::var(name).unwrap_or_else(|_| panic!("{name} is not set: run me with hil-bench --controller-cmd"))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // Joining: the run's iceoryx2 configuration, its id, its configuration file.
    let iox2_config = iceoryx2::config::Config::from_file(&FilePath::new(env("HIL_IOX2_CONFIG").as_bytes())?)?;
    let run_id = env("HIL_RUN_ID");
    let config: toml::Table = std::fs::read_to_string(env("HIL_CONFIG"))?.parse()?;
    let u_max_n = config["mpc"]["u_max_n"].as_float().ok_or("mpc.u_max_n")?;
    let bench_pid: i32 = env("HIL_BENCH_PID").parse()?;
    let node = NodeBuilder::new().config(&iox2_config).create::<ipc::Service>()?;
    let name = |what: &str| -> Result<ServiceName, Box<dyn std::error::Error>> {
        Ok(format!("hil/{run_id}/{what}").as_str().try_into()?)
    };
    let states = node
        .service_builder(&name("plant/state")?)
        .publish_subscribe::<StateMsg>()
        .open()?
        .subscriber_builder()
        .buffer_size(1)
        .create()?;
    let forces = node
        .service_builder(&name("controller/force")?)
        .publish_subscribe::<ForceMsg>()
        .open()?
        .publisher_builder()
        .create()?;
    let commands = node
        .service_builder(&name("bench/command")?)
        .publish_subscribe::<Command>()
        .open()?
        .subscriber_builder()
        .buffer_size(8)
        .create()?;
    let state_wakeup =
        node.service_builder(&name("plant/state-wakeup")?).event().open()?.listener_builder().create()?;
    let force_wakeup =
        node.service_builder(&name("controller/force-wakeup")?).event().open()?.notifier_builder().create()?;

    // The run: answer every state (the rehearsal's too) until STOP; exit if hil-bench is gone.
    let mut next_seq = 0u64;
    loop {
        while let Some(c) = commands.receive()? {
            if c.kind == STOP {
                return Ok(());
            }
        }
        // The newest state not answered yet.
        let mut newest = None;
        while let Some(s) = states.receive()? {
            if s.seq == REHEARSAL_SEQ || s.seq >= next_seq {
                newest = Some((*s, now_ns()));
            }
        }
        match newest {
            Some((s, received_ns)) => {
                let [y, y_dot, theta, theta_dot] = s.state;
                let u = -(GAINS[0] * y + GAINS[1] * y_dot + GAINS[2] * theta + GAINS[3] * theta_dot);
                let force_n = u.clamp(-u_max_n, u_max_n);
                forces.send_copy(ForceMsg {
                    seq: s.seq,
                    sampled_ns: s.sampled_ns,
                    state_sent_ns: s.sent_ns,
                    received_ns,
                    sent_ns: now_ns(),
                    force_n,
                    solve_ns: 0,
                    path: PATH_EXTERNAL,
                    iterations: 0,
                })?;
                force_wakeup.notify()?;
                if s.seq != REHEARSAL_SEQ {
                    next_seq = s.seq + 1;
                }
            }
            None => {
                // "Block with a timeout and look at the command subscriber each time it returns."
                state_wakeup.timed_wait(|_| {}, Duration::from_millis(10))?;
            }
        }
        // SAFETY: signal 0 only asks whether the process exists.
        if unsafe { libc::kill(bench_pid, 0) } != 0 {
            return Err("hil-bench is gone".into());
        }
    }
}
