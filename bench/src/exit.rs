//! The errors that choose hil-bench's exit status: a usage error is 2 (as a bad flag is for
//! clap), and so are two reports `compare` cannot compare; a command a signal stopped 128 + the signal's number (130 for Ctrl-C, 143 for SIGTERM),
//! every other failure 1.

/// A configuration or a combination of flags that cannot be used: exit status 2, as for bad flags.
#[derive(Debug, thiserror::Error)]
pub enum UsageError {
    #[error(transparent)]
    Config(#[from] hil_core::ConfigError),
    #[error("{0}")]
    Message(String),
}

/// The exit status of a command that ended with `result`: 0, 2 for a [`UsageError`], 128 + the
/// signal's number when SIGINT or SIGTERM stopped it (whatever it returned: its outputs are
/// written, but it did not do all it was asked), 1 otherwise. A test plan keeps its own: 1 when
/// interrupted, as when a case failed.
pub fn code(result: &anyhow::Result<()>) -> u8 {
    match result {
        Err(e) if e.downcast_ref::<UsageError>().is_some() => 2,
        Err(e) if e.downcast_ref::<CannotCompare>().is_some() => 2,
        Err(e) if e.downcast_ref::<PlanFailed>().is_some() => 1,
        _ if crate::interrupt::requested() => crate::interrupt::exit_code(),
        Ok(()) => 0,
        Err(_) => 1,
    }
}

/// A plan with a failed case, or interrupted: exit status 1.
#[derive(Debug, thiserror::Error)]
#[error(
    "{}",
    if *interrupted { format!("interrupted: {not_run} cases not run, {failed} failed") } else { format!("{failed} cases failed") }
)]
pub struct PlanFailed {
    pub failed: usize,
    /// Cases an interrupt left unrun.
    pub not_run: usize,
    pub interrupted: bool,
}

/// Two reports or folders that cannot be compared (exit status 2): unreadable, of different kinds,
/// or with no case in common.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct CannotCompare(pub String);
