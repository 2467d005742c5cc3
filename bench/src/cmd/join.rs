//! `hil-bench join`: on the target computer, a controller for the bench's run over Zenoh
//! (crate::remote).

use super::shared::duration_flag;
use crate::exit::UsageError;
use clap::{Args, ValueEnum};
use hil_core::{ControllerKind, RemoteConfig};

#[derive(Args, Debug)]
pub struct JoinArgs {
    /// The bench's endpoint, as `hil-bench run --controller remote --listen` has it, e.g.
    /// tcp/192.168.1.10:7447.
    pub endpoint: String,
    /// The run's token, as `hil-bench run` printed it (or its --token).
    #[arg(long)]
    pub token: String,
    /// The controller to run here, with the bench's [mpc] and [controller] settings.
    #[arg(long, value_enum, default_value_t = JoinController::Mpc)]
    pub controller: JoinController,
    /// Your controller instead, as `run --controller-cmd` takes it: CMD runs through `/bin/sh -c`
    /// and finds the local run in its environment (HIL_RUN_ID, HIL_CONFIG, ...).
    #[arg(long, value_name = "CMD", conflicts_with = "controller")]
    pub controller_cmd: Option<String>,
    /// With a tls/ endpoint: the PEM certificate of the authority that signed the bench's
    /// (remote.tls_certificate there); unset, the public authorities' roots.
    #[arg(long, value_name = "FILE")]
    pub tls_root_ca: Option<String>,
    /// How long to keep asking the bench to join, e.g. 20s.
    #[arg(long, value_name = "TIME", default_value = "20s")]
    pub timeout: String,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum JoinController {
    Mpc,
    Lqr,
    None,
}

pub fn prepare(args: &JoinArgs) -> Result<std::time::Duration, UsageError> {
    if let Some(allowed) = RemoteConfig::endpoint_problem(&args.endpoint) {
        return Err(UsageError::Message(format!("hil-bench join {:?}: the endpoint must be {allowed}", args.endpoint)));
    }
    if args.token.is_empty() || RemoteConfig::token_problem(&args.token).is_some() {
        return Err(UsageError::Message(format!(
            "--token {:?}: {}",
            args.token,
            RemoteConfig::token_problem(&args.token).unwrap_or("the token hil-bench run printed (not empty)")
        )));
    }
    if let Some(path) = &args.tls_root_ca {
        if !args.endpoint.starts_with("tls/") {
            return Err(UsageError::Message(format!(
                "--tls-root-ca {path:?}: only for a tls/ endpoint, and {:?} is not one (it would not be encrypted)",
                args.endpoint
            )));
        }
        if let Err(e) = std::fs::File::open(path) {
            return Err(UsageError::Message(format!("--tls-root-ca {path:?}: {e}")));
        }
    }
    let timeout_s = duration_flag("--timeout", &args.timeout, "20s, 1m")?;
    if !(0.1..=86_400.0).contains(&timeout_s) {
        return Err(UsageError::Message(format!("--timeout {}: from 100ms to 24h", args.timeout)));
    }
    Ok(std::time::Duration::from_secs_f64(timeout_s))
}

pub fn run(args: &JoinArgs) -> anyhow::Result<()> {
    let timeout = prepare(args)?;
    let controller = match args.controller {
        JoinController::Mpc => ControllerKind::Mpc,
        JoinController::Lqr => ControllerKind::Lqr,
        JoinController::None => ControllerKind::None,
    };
    crate::remote::join(&crate::remote::Join {
        endpoint: &args.endpoint,
        token: &args.token,
        controller,
        controller_cmd: args.controller_cmd.as_deref(),
        tls_root_ca: args.tls_root_ca.as_deref().unwrap_or(""),
        timeout,
    })
}
