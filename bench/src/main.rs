use bench::cli::Cli;
use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    // Before anything else: Ctrl-C and SIGTERM end every phase in order from here on.
    bench::interrupt::install();
    let cli = Cli::parse();
    let result = bench::cli::run(cli);
    if let Err(e) = &result {
        eprintln!("hil-bench: error: {e:#}");
    }
    ExitCode::from(bench::exit::code(&result))
}
