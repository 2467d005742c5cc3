use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// The link between a run's bench and a controller on another computer, over Zenoh (hil-bench
/// starts it: `run --controller remote` the bench's end, `join` the target's).
#[derive(Parser)]
#[command(version)]
struct Args {
    /// The bench's end: the run's id (its services are hil/<run-id>/...).
    #[arg(long)]
    run_id: Option<String>,
    /// The bench's end: the run's configuration (TOML, as hil-bench wrote it; `[remote]`).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// The bench's end: the plant waits for each answer.
    #[arg(long)]
    lockstep: bool,
    /// The bench's end: a fault of the link's (hil-bench passes its `--fault`s on): delay:link=…,
    /// drop:link@….
    #[arg(long = "fault", value_name = "SPEC")]
    faults: Vec<hil_core::fault::Fault>,
    #[command(subcommand)]
    target: Option<Target>,
}

#[derive(Subcommand)]
enum Target {
    /// The target's end: join the bench on ENDPOINT and make a local run for its controller.
    Target {
        /// The bench's endpoint, e.g. tcp/192.168.1.10:7447.
        endpoint: String,
        /// The run's token, as hil-bench run printed it.
        #[arg(long)]
        token: String,
        /// The id of the local run (its services hil/<local-run-id>/...).
        #[arg(long)]
        local_run_id: String,
        /// Where the bench's configuration is written (config.toml).
        #[arg(long, value_name = "DIR")]
        run_dir: PathBuf,
        /// For a tls/ endpoint: the PEM certificate of the authority that signed the bench's
        /// (unset: the public authorities' roots).
        #[arg(long, value_name = "FILE", default_value = "")]
        tls_root_ca: String,
        /// How long to keep asking the bench, s.
        #[arg(long, default_value_t = 20.0)]
        timeout_s: f64,
    },
}

fn main() -> ExitCode {
    remote_link::session::set_runtime_default();
    let args = Args::parse();
    let result = match (&args.target, &args.run_id, &args.config) {
        (Some(Target::Target { endpoint, token, tls_root_ca, local_run_id, run_dir, timeout_s }), _, _) => {
            remote_link::target_side::run(
                endpoint,
                token,
                tls_root_ca,
                local_run_id,
                run_dir,
                Duration::from_secs_f64(*timeout_s),
            )
        }
        (None, Some(run_id), Some(config)) => hil_core::rt::start_process("remote-link", config, |c| c.remote.link_cpu)
            .map_err(anyhow::Error::from)
            .and_then(|config| remote_link::bench_side::run(&config, run_id, args.lockstep, &args.faults)),
        _ => Err(anyhow::anyhow!("give --run-id and --config (the bench's end), or `target ENDPOINT ...`")),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("remote-link: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
