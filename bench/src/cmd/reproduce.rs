//! `hil-bench reproduce`: every experiment of the paper's Section 4 (crate::reproduce) into a
//! folder, with a progress bar.

use super::shared::{ConfigArgs, RerunArgs, progress_bar};
use crate::exit::UsageError;
use clap::{Args, ValueEnum};
use hil_core::Config;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct ReproduceArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Folder for the results (replaced as a whole when the run succeeds: a path that is not a
    /// folder, or a folder that holds files but no report.md, is refused before anything runs).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Plant model(s) to run every experiment with.
    #[arg(long, value_enum, default_value_t = ModelArg::Both)]
    pub model: ModelArg,
    /// 3 instead of 20 repetitions for Table 3, 0.1 rad instead of 0.05 rad steps for the
    /// region of attraction.
    #[arg(long)]
    pub quick: bool,
    #[command(flatten)]
    pub rerun: RerunArgs,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModelArg {
    Lagrange,
    Paper,
    Both,
}

/// What `reproduce` checks before it simulates anything: the base configuration.
pub fn prepare(args: &ReproduceArgs) -> Result<Config, UsageError> {
    crate::output::check_out_dir("--out", &args.out, "report.md", &[])?;
    args.config.load(&[])
}

pub fn run(args: &ReproduceArgs) -> anyhow::Result<()> {
    use hil_core::PlantModel;
    let base = prepare(args)?;
    // Each experiment sets its own X0, its duration (the paper's 10 s), the MPC and --model's
    // plant model over the base: those keys have no effect.
    let reads = |table: &str, key: &str| match table {
        "plant" => !matches!(key, "x0" | "model"),
        "mpc" => true,
        _ => (table, key) == ("run", "fall_angle_rad"),
    };
    args.config.warn_unread(
        reads,
        "reproduce's experiments set their own x0, duration (the paper's 10 s), controller (the MPC) and plant \
         model (--model): it reads [plant] but x0 and model, [mpc] and run.fall_angle_rad",
    );
    let models = match args.model {
        ModelArg::Lagrange => vec![PlantModel::Lagrange],
        ModelArg::Paper => vec![PlantModel::Paper],
        ModelArg::Both => vec![PlantModel::Lagrange, PlantModel::Paper],
    };
    let options = crate::reproduce::Options { base, models, quick: args.quick, rerun: args.rerun.sinks.clone() };
    let progress = progress_bar(crate::reproduce::planned_simulations(&options), "simulations");
    progress.set_message("reproducing");
    let report = crate::reproduce::reproduce(&options, &args.out, &progress)?;
    progress.finish_and_clear();
    crate::output::print(&format!("wrote {} (and the CSVs and PNGs beside it)\n", report.display()));
    Ok(())
}
