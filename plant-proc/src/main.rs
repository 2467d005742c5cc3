use clap::Parser;
use plant_proc::process::{run, Pacing};
use std::path::PathBuf;
use std::process::ExitCode;

/// The simulated plant as a process of a hil-bench run (hil-bench starts it).
#[derive(Parser)]
#[command(version)]
struct Args {
    /// The run's id: its services are hil/<run-id>/...
    #[arg(long)]
    run_id: String,
    /// The run's configuration (TOML, as hil-bench wrote it).
    #[arg(long, value_name = "FILE")]
    config: PathBuf,
    /// Wait for each answer instead of the clock (deterministic).
    #[arg(long)]
    lockstep: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let result = hil_core::rt::start_process("plant-proc", &args.config, |run| run.plant_cpu)
        .map_err(anyhow::Error::from)
        .and_then(|config| run(&config, &args.run_id, if args.lockstep { Pacing::Lockstep } else { Pacing::RealTime }));
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("plant-proc: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
