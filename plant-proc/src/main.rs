use clap::Parser;
use hil_core::Config;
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
    let result = Config::load(Some(&args.config), &[]).map_err(anyhow::Error::from).and_then(|config| {
        let request = hil_core::rt::RtRequest::from_run(&config.run, config.run.plant_cpu);
        for refused in hil_core::rt::apply(&request) {
            eprintln!("plant-proc: the system refused {refused}; going on without it");
        }
        run(&config, &args.run_id, if args.lockstep { Pacing::Lockstep } else { Pacing::RealTime })
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("plant-proc: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
