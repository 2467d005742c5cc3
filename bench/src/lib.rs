//! The `hil-bench` command's library: the one-process closed loop, trajectory metrics and the
//! trajectory CSV.

pub mod cli;
pub mod csv;
pub mod metrics;
pub mod report;
pub mod run;
pub mod sim;
