//! The errors that choose hil-bench's exit status: a usage error is 2 (as a bad flag is for
//! clap), every other failure 1.

/// A configuration or a combination of flags that cannot be used: exit status 2, as for bad flags.
#[derive(Debug, thiserror::Error)]
pub enum UsageError {
    #[error(transparent)]
    Config(#[from] hil_core::ConfigError),
    #[error("{0}")]
    Message(String),
}

/// The exit status for an error a command returned: 2 for a [`UsageError`], 1 otherwise.
pub fn code(error: &anyhow::Error) -> u8 {
    if error.downcast_ref::<UsageError>().is_some() { 2 } else { 1 }
}
