use can_bridge::process::run;
use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;

/// The SocketCAN motor bridge of a hil-bench run (hil-bench starts it): forces to ODrive
/// Set_Input_Torque frames, encoder estimates to states.
#[derive(Parser)]
#[command(version)]
struct Args {
    /// The run's id: its services are hil/<run-id>/...
    #[arg(long)]
    run_id: String,
    /// The run's configuration (TOML, as hil-bench wrote it).
    #[arg(long, value_name = "FILE")]
    config: PathBuf,
    /// The plant waits for each answer: no force timeout.
    #[arg(long)]
    lockstep: bool,
    /// A bus fault to inject (hil-bench passes its `--fault`s on): can-drop:…, can-corrupt:….
    #[arg(long = "fault", value_name = "SPEC")]
    faults: Vec<hil_core::fault::Fault>,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let result = hil_core::rt::start_process("can-bridge", &args.config, |c| c.can.bridge_cpu)
        .map_err(anyhow::Error::from)
        .and_then(|config| run(&config, &args.run_id, args.lockstep, &args.faults));
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("can-bridge: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
