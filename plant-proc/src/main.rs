use clap::Parser;
use plant_proc::process::{Pacing, run};
use std::path::PathBuf;
use std::process::ExitCode;

/// The simulated plant as a process of a hil-bench run (hil-bench starts it).
#[derive(Parser)]
#[command(version)]
struct Args {
    /// The run's id: its services are hil/<run-id>/... Without one (only with `--io can`), the
    /// emulated rig runs on its own on the bus, in real time, for `run.duration_s`.
    #[arg(long, required_unless_present = "standalone", conflicts_with = "standalone")]
    run_id: Option<String>,
    /// Run the drive emulator without hil-bench (needs `--io can`).
    #[arg(long, requires = "io", conflicts_with = "lockstep")]
    standalone: bool,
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
    /// A bus fault to inject at the drive's socket (hil-bench passes them on when the controller
    /// is on the bus itself): can-drop:…, can-corrupt:….
    #[arg(long = "fault", value_name = "SPEC", requires = "io")]
    faults: Vec<hil_core::fault::Fault>,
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
            match (args.io, &args.run_id) {
                (Io::Shm, Some(run_id)) => run(&config, run_id, pacing),
                (Io::Shm, None) => anyhow::bail!("--standalone needs --io can"),
                (Io::Can, run_id) => plant_proc::emulator::run(&config, run_id.as_deref(), pacing, &args.faults),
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
