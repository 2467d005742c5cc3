//! The rehearsal before START: the plant (on CAN, can-bridge) publishes one state marked
//! [`StateMsg::REHEARSAL_SEQ`], the controller answers it as any other, and hil-bench waits for
//! that answer before it starts the clock: a controller's first pass through its own code (an
//! interpreter, a first allocation, numpy's first product) is then untimed, not sample 0's. The
//! answer is never applied and never counted.

use super::process::Proc;
use super::supervise::Run;
use anyhow::{Result, bail};
use hil_core::messages::{Command, StateMsg};
use std::time::{Duration, Instant};

/// REHEARSE, then the controller's answer to the rehearsal state; false when a signal came first.
/// A controller that answers it with another seq, dies, or does not answer within
/// run.connect_timeout_s fails the run, named.
pub fn rehearse(run: &Run, procs: &mut [Proc]) -> Result<bool> {
    let timeout = Duration::from_secs_f64(run.config.run.connect_timeout_s);
    let since = Instant::now();
    let mut sent_at: Option<Instant> = None;
    loop {
        // Again every half second: on a slow machine a subscriber counted as connected can still
        // miss a message sent at that moment (as START, crate::run::supervise).
        if sent_at.is_none_or(|at| at.elapsed() > Duration::from_millis(500)) {
            let _ = run.commands.send_copy(Command { kind: Command::REHEARSE, start_ns: 0 });
            sent_at = Some(Instant::now());
        }
        // The first answer decides: the rehearsal's, or a wrong one.
        match run.taps.forces.receive() {
            Ok(Some(f)) if f.seq == StateMsg::REHEARSAL_SEQ => return Ok(true),
            Ok(Some(f)) => bail!(
                "{} answered the rehearsal state (seq {}, sent before START) with seq {}: an answer carries its \
                 state's seq (docs/protocol.md, the rehearsal)",
                run.controller,
                StateMsg::REHEARSAL_SEQ,
                f.seq
            ),
            Ok(None) => {}
            Err(e) => bail!("receiving from the force service failed: {e:?}"),
        }
        if crate::interrupt::requested() {
            return Ok(false);
        }
        super::process::fail_if_one_ended(procs, "before the run started")?;
        if since.elapsed() > timeout {
            bail!(
                "{} did not answer the rehearsal state (seq {}, sent before START) within run.connect_timeout_s = {} s \
                 (docs/protocol.md, the rehearsal)",
                run.controller,
                StateMsg::REHEARSAL_SEQ,
                run.config.run.connect_timeout_s
            );
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}
