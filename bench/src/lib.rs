//! The `hil-bench` command's library: the one-process closed loop, the multi-process run and its
//! report, the reproduction of the paper's experiments, trajectory metrics, CSV and plots, test
//! plans and their expectations, comparisons of reports.

pub mod cli;
pub mod cmd;
pub mod compare;
pub mod csv;
pub mod exit;
pub mod expect;
pub mod faults;
pub mod floor;
pub mod host_check;
pub mod interrupt;
pub mod loops;
pub mod metrics;
pub mod output;
pub mod plan;
pub mod plot;
pub mod progress;
pub mod remote;
pub mod replay;
pub mod report;
pub mod reproduce;
pub mod run;
pub mod sim;
pub mod soak;
pub mod timing;
pub mod traces;
pub mod trajectory;
pub mod verdict;
