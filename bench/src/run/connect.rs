//! Before START: every port of the loop open (iceoryx2 drops what is sent before a subscriber
//! exists), or a message naming who did not connect, the remote target included; then START.

use super::process::Proc;
use super::supervise::Run;
use crate::loops::LoopKind;
use anyhow::{Result, bail};
use hil_core::messages::Command;
use hil_core::rt::now_ns;
use std::time::{Duration, Instant};

/// Waits until every subscriber is connected: iceoryx2 drops what is sent before. False when
/// a signal came first.
pub fn wait_until_connected(run: &Run, procs: &mut [Proc]) -> Result<bool> {
    let missing = || match run.kind {
        LoopKind::Sil => run.services.missing_ports(2, 1, true, false),
        LoopKind::Can => run.services.missing_ports(3, 1, true, true),
        LoopKind::CanExternal => run.services.missing_ports(2, 1, false, true),
        // The drive emulator alone: its commands, its records, its counters at the end.
        LoopKind::CanBoard => run.services.missing_drive_ports(),
    };
    // Generous by default (30 s): an emulated CPU, as in the CAN test bed, takes seconds.
    let timeout = Duration::from_secs_f64(run.config.run.connect_timeout_s);
    let waiting_since = Instant::now();
    while !missing().is_empty() {
        if crate::interrupt::requested() {
            return Ok(false);
        }
        super::process::fail_if_one_ended(procs, "before connecting")?;
        if waiting_since.elapsed() > timeout {
            // The controller's own ports missing: it is the one at fault, not the others.
            let missing_now = missing();
            let controller_at_fault = missing_now.iter().any(|m| m.starts_with("the controller's"));
            let remote = run.config.controller.kind == hil_core::ControllerKind::Remote;
            if remote && controller_at_fault {
                // remote-link opens the force publisher when a target has joined.
                bail!(
                    "no target joined on {} within run.connect_timeout_s = {} s (on the target: hil-bench join {} \
                     --token TOKEN; is the port open in the bench's firewall?)",
                    run.config.remote.listen,
                    run.config.run.connect_timeout_s,
                    run.config.remote.listen
                );
            }
            let names: Vec<String> = procs
                .iter()
                .filter(|p| !controller_at_fault || matches!(p.name, "controller-proc" | "remote-link"))
                .map(Proc::label)
                .collect();
            bail!(
                "{} did not connect within run.connect_timeout_s = {} s (missing: {})",
                names.join(", "),
                run.config.run.connect_timeout_s,
                missing_now.join(", ")
            );
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    Ok(true)
}

/// Sends START for sample 0 in 100 ms; returns its time.
pub fn send_start(run: &Run, procs: &[Proc]) -> Result<u64> {
    let start_ns = now_ns() + 100_000_000;
    let mut names: Vec<String> = procs.iter().map(Proc::label).collect();
    if run.kind == LoopKind::CanBoard && !names.iter().any(|n| n == run.controller) {
        names.push(run.controller.to_string());
    }
    eprintln!("hil-bench: run {}: {} connected; sample 0 in 100 ms", run.run_id, names.join(", "));
    run.commands
        .send_copy(Command { kind: Command::START, start_ns })
        .map_err(|e| anyhow::anyhow!("sending START: {e:?}"))?;
    Ok(start_ns)
}
