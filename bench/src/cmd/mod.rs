//! One module per `hil-bench` command, each with its clap arguments, the checks it makes before
//! anything runs (`prepare`, where the command has any) and its handler (`run`); what several
//! share is in [`shared`].

pub mod compare;
pub mod config;
pub mod host_check;
pub mod join;
pub mod replay;
pub mod reproduce;
pub mod run;
pub mod shared;
pub mod sim;
pub mod soak;
pub mod test;
