//! The `hil-bench` command line: the commands (one module each under [`crate::cmd`]) and the
//! dispatch to them.

use crate::cmd::{self, compare::CompareArgs, host_check::HostCheckArgs, reproduce::ReproduceArgs, run::RunArgs};
use crate::cmd::{
    join::JoinArgs, replay::ReplayArgs, shared::ConfigArgs, sim::SimArgs, soak::SoakArgs, test::TestArgs,
};
use clap::{Parser, Subcommand};
use hil_core::Config;

#[derive(Parser, Debug)]
#[command(
    name = "hil-bench",
    version,
    about = "Hardware-in-the-loop bench for an MPC-controlled inverted pendulum on a cart",
    long_about = "Hardware-in-the-loop bench for an MPC-controlled inverted pendulum on a cart.\n\n\
        The plant is the nonlinear cart-pole with Coulomb friction of the paper's two-step model; \
        the controller is their linear MPC, its QP solved by an active-set method (or Clarabel: \
        mpc.qp_solver). The embedded default \
        configuration is the paper's Tables 1 and 2 (see `hil-bench config`)."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Closed loop in one process, as fast as it runs, deterministic; prints a summary.
    Sim(SimArgs),
    /// Plant and controller as separate processes over iceoryx2 shared memory, paced by the wall
    /// clock (or in lockstep); reports per-hop latency histograms and deadline misses.
    Run(RunArgs),
    /// Every experiment of the paper's Section 4 (Figs. 5-13, Table 3) and the region of
    /// attraction: CSVs, PNGs and report.md with a verdict on each of the paper's conclusions.
    Reproduce(ReproduceArgs),
    /// A real-time run re-integrated from its records (`run --report`'s RUN.json names them) and
    /// compared with its trajectory bit for bit: exit 1 where they differ.
    Replay(ReplayArgs),
    /// A long real-time run of the 1 kHz loop (configs/1khz.toml) under a CPU load of its own:
    /// misses and latency tails, with and without load (`--load 0`).
    Soak(SoakArgs),
    /// Prints the effective configuration (embedded default, --config, --set) as TOML.
    Config(ConfigArgs),
    /// Runs a test plan (TOML: cases of sim, run or soak with their expectations): one folder per
    /// case, summary.md and summary.json, JUnit XML; exit 1 when a case failed, 2 for a bad plan.
    Test(TestArgs),
    /// Every combination of the real-time knobs (keep_cpu_awake, SCHED_FIFO where permitted,
    /// pinning, the wait strategy), each as a bare timer-thread pair and as the real loop: a table
    /// with the best marked, whether this host can keep the deadline, and a configuration.
    HostCheck(HostCheckArgs),
    /// Two reports (or two `test` folders, case by case) side by side: per hop p50/p99/p99.9/max,
    /// misses, CPU per process, metrics; exit 1 when a figure got worse beyond the threshold.
    Compare(CompareArgs),
    /// On another computer: join a bench's run (`run --controller remote --listen ENDPOINT`)
    /// over Zenoh and answer it with a controller here (the MPC, the LQR, or --controller-cmd).
    Join(JoinArgs),
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Sim(args) => cmd::sim::run(&args),
        Command::Run(args) => cmd::run::run(&args),
        Command::Reproduce(args) => cmd::reproduce::run(&args),
        Command::Replay(args) => cmd::replay::run(&args),
        Command::Soak(args) => cmd::soak::run(&args),
        Command::Config(args) => cmd::config::run(&args),
        Command::Test(args) => cmd::test::run(&args, &check),
        Command::HostCheck(args) => cmd::host_check::run(&args),
        Command::Compare(args) => cmd::compare::run(&args),
        Command::Join(args) => cmd::join::run(&args),
    }
}

/// Parses `args` (without the program's name) as the command line would, then makes the checks
/// its command makes before it runs anything (each command's `prepare`: for `sim`, `run` and
/// `soak` the configuration, the controller, the faults, the expectations against their kind of
/// report; for `test` the plan and every case in it), without running it: the effective
/// configuration of a command that has one. A test plan checks its cases with it, and a test
/// the command lines of the docs.
pub fn check(args: &[String]) -> Result<Option<Config>, String> {
    let cli = Cli::try_parse_from(std::iter::once("hil-bench").chain(args.iter().map(String::as_str)))
        .map_err(|e| e.render().to_string().lines().next().unwrap_or("bad arguments").to_string())?;
    let checked = match &cli.command {
        Command::Sim(args) => cmd::sim::prepare(args).map(Some),
        Command::Run(args) => cmd::run::prepare(args).map(|prepared| Some(prepared.config)),
        Command::Soak(args) => cmd::soak::prepare(args).map(|(config, _)| Some(config)),
        Command::Reproduce(args) => cmd::reproduce::prepare(args).map(Some),
        Command::Replay(args) => cmd::replay::prepare(args).map(|prepared| Some(prepared.config)),
        Command::Config(args) => cmd::config::prepare(args).map(|(config, _)| Some(config)),
        Command::HostCheck(args) => cmd::host_check::prepare(args).map(|(config, ..)| Some(config)),
        Command::Test(args) => cmd::test::prepare(args, &check).map(|_| None),
        Command::Compare(args) => cmd::compare::prepare(args).map(|()| None),
        Command::Join(args) => cmd::join::prepare(args).map(|_| None),
    };
    checked.map_err(|e| e.to_string())
}
