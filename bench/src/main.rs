use bench::cli::Cli;
use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    // Before anything else: Ctrl-C and SIGTERM end every phase in order from here on.
    bench::interrupt::install();
    let cli = Cli::parse();
    // A summary stdout could not take (`> /dev/full`) fails the command once its outputs are written.
    let result = bench::cli::run(cli).and_then(|()| bench::output::print_failure());
    if let Err(e) = &result {
        eprintln!("hil-bench: error: {e:#}");
    }
    ExitCode::from(bench::exit::code(&result))
}
