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
    /// How the plant talks to the controller: iceoryx2 shared memory, or a CAN bus as the two
    /// ODrive nodes of `[can]` (through can-bridge).
    #[arg(long, value_enum, default_value = "shm")]
    io: Io,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum Io {
    Shm,
    Can,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let result = hil_core::rt::start_process("plant-proc", &args.config, |c| c.run.plant_cpu)
        .map_err(anyhow::Error::from)
        .and_then(|config| {
            let pacing = if args.lockstep { Pacing::Lockstep } else { Pacing::RealTime };
            match args.io {
                Io::Shm => run(&config, &args.run_id, pacing),
                Io::Can => plant_proc::emulator::run(&config, &args.run_id, pacing),
            }
        });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("plant-proc: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
