//! `hil-bench compare`: two reports or two test folders side by side (crate::compare). Exit
//! status 0 when nothing got worse, 1 when something did, 2 when they could not be compared.

use crate::exit::UsageError;
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// The reference: a report JSON or a `hil-bench test` folder.
    #[arg(value_name = "BASE")]
    pub base: PathBuf,
    /// The one to judge, of the same kind.
    #[arg(value_name = "NEW")]
    pub new: PathBuf,
    /// A figure is worse when it grew by more than this, % (times also by at least 1 µs).
    #[arg(long, value_name = "PCT", default_value_t = 10.0)]
    pub threshold: f64,
    /// Print the rows as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Compare reports of different modes or configurations all the same (refused by default,
    /// exit 2); the differences are the first rows.
    #[arg(long)]
    pub anyway: bool,
}

/// What `compare` checks before it reads anything: the threshold.
pub fn prepare(args: &CompareArgs) -> Result<(), UsageError> {
    if !(args.threshold.is_finite() && args.threshold >= 0.0) {
        return Err(UsageError::Message(format!("--threshold {}: a percentage >= 0", args.threshold)));
    }
    Ok(())
}

pub fn run(args: &CompareArgs) -> anyhow::Result<()> {
    prepare(args)?;
    let rows = crate::compare::compare(&args.base, &args.new, args.threshold, args.anyway)?;
    if args.json {
        crate::output::print(&format!("{}\n", serde_json::to_string_pretty(&rows)?));
    } else {
        crate::output::print(&crate::compare::render(&rows, args.threshold));
    }
    let worse = rows.iter().filter(|r| r.worse).count();
    if worse > 0 {
        return Err(Worse(worse).into());
    }
    Ok(())
}

/// Figures that got worse: exit status 1.
#[derive(Debug, thiserror::Error)]
#[error("{0} figures got worse")]
pub struct Worse(pub usize);
