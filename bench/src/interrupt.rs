//! Ctrl-C (SIGINT) and SIGTERM, caught from the first thing hil-bench does, in every phase of
//! every command: each phase polls [`requested`] and ends in order (the safe state, the processes
//! stopped and reaped, what was measured written) instead of dying by the signal's default action.
//!
//! iceoryx2 installs a handler of its own for these signals the first time it needs one (its
//! `SignalHandler` singleton, created lazily by `Node::wait` or a shared-memory set-up), which
//! would replace ours mid-run; so [`install`] has it created first and puts ours over it. A signal
//! that was ignored when hil-bench started (a background job of a script) is caught too: whoever
//! sends it means it.

use std::sync::atomic::{AtomicI32, AtomicUsize, Ordering};

/// Signals received so far (a plan stops its current case at the second).
static RECEIVED: AtomicUsize = AtomicUsize::new(0);
/// The first one's number.
static FIRST: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_signal(signal: libc::c_int) {
    // Async-signal-safe: atomics only.
    let _ = FIRST.compare_exchange(0, signal, Ordering::SeqCst, Ordering::SeqCst);
    RECEIVED.fetch_add(1, Ordering::SeqCst);
}

/// Catches SIGINT and SIGTERM from now on (idempotent).
pub fn install() {
    // iceoryx2's singleton first: created later, it would take the signals from us.
    let _ = iceoryx2_bb_posix::signal::SignalHandler::last_signal();
    // SAFETY: the handler only touches atomics; no SA_RESTART, so that a blocking call returns
    // EINTR and its loop looks at `requested` at once.
    unsafe {
        let mut action: libc::sigaction = std::mem::zeroed();
        action.sa_sigaction = on_signal as *const () as usize;
        libc::sigemptyset(&mut action.sa_mask);
        libc::sigaction(libc::SIGINT, &action, std::ptr::null_mut());
        libc::sigaction(libc::SIGTERM, &action, std::ptr::null_mut());
    }
}

/// True once SIGINT or SIGTERM arrived.
pub fn requested() -> bool {
    RECEIVED.load(Ordering::SeqCst) > 0
}

/// How many arrived.
pub fn count() -> usize {
    RECEIVED.load(Ordering::SeqCst)
}

/// The first signal's name, "SIGINT" or "SIGTERM" (None before any).
pub fn signal_name() -> Option<&'static str> {
    match FIRST.load(Ordering::SeqCst) {
        0 => None,
        libc::SIGTERM => Some("SIGTERM"),
        _ => Some("SIGINT"),
    }
}

/// The exit status of a command a signal stopped: 128 + its number (130 for SIGINT, 143 for
/// SIGTERM), as a shell reports a process the signal killed.
pub fn exit_code() -> u8 {
    128 + FIRST.load(Ordering::SeqCst).clamp(0, 127) as u8
}

/// The command was stopped by a signal: what it measured is written; the exit status is
/// [`exit_code`].
#[derive(Debug, thiserror::Error)]
#[error("interrupted by {} {phase}", signal_name().unwrap_or("a signal"))]
pub struct Interrupted {
    /// "while measuring the host's floor", "during the run", ...
    pub phase: String,
}
