use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;

/// The MPC as a process of a hil-bench run (hil-bench starts it).
#[derive(Parser)]
#[command(version)]
struct Args {
    /// The run's id: its services are hil/<run-id>/...
    #[arg(long)]
    run_id: String,
    /// The run's configuration (TOML, as hil-bench wrote it).
    #[arg(long, value_name = "FILE")]
    config: PathBuf,
    /// The plant waits for each answer: states come as fast as they are answered.
    #[arg(long)]
    lockstep: bool,
    /// A fault to inject (hil-bench passes its `--fault`s on): delay:… and force:…/nan:….
    #[arg(long = "fault", value_name = "SPEC")]
    faults: Vec<hil_core::fault::Fault>,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let result = hil_core::rt::start_process("controller-proc", &args.config, |c| c.run.controller_cpu)
        .map_err(anyhow::Error::from)
        .and_then(|config| controller_proc::process::run(&config, &args.run_id, args.lockstep, &args.faults));
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("controller-proc: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
