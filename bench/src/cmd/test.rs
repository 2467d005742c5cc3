//! `hil-bench test`: runs a plan of cases (crate::plan), prints a line per case and the total.

use crate::plan::CheckArgs;
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct TestArgs {
    /// The plan (TOML; see plans/acceptance.toml).
    #[arg(value_name = "PLAN.toml")]
    pub plan: PathBuf,
    /// Folder for the results (replaced as a whole when the plan ends: a path that is not a folder,
    /// a folder that holds files but no summary.json, `.`, a folder above it and a folder holding
    /// the plan or a file it reads are refused before anything runs; DIR.lock, beside it, keeps a
    /// second plan out of it while this one runs).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Also write a JUnit XML file (one testcase per case).
    #[arg(long, value_name = "FILE.xml")]
    pub junit: Option<PathBuf>,
    /// Run only this case (its name or its folder's name; repeatable).
    #[arg(long, value_name = "NAME")]
    pub only: Vec<String>,
}

/// What `test` checks before the first case runs: the plan, every case as its command would, and
/// that `--out` holds nothing the plan reads.
pub fn prepare(args: &TestArgs, check: CheckArgs) -> Result<crate::plan::Plan, crate::exit::UsageError> {
    super::shared::check_outputs(&[("--junit", args.junit.as_deref())])?;
    let plan = crate::plan::load(&args.plan, &args.only, check)?;
    let mut reads = vec![args.plan.clone()];
    reads.extend(plan.cases.iter().flat_map(files_read));
    let reads: Vec<&std::path::Path> = reads.iter().map(PathBuf::as_path).collect();
    crate::output::check_out_dir("--out", &args.out, "summary.json", &reads)?;
    Ok(plan)
}

/// The files a case reads that `--out` must not hold: its `--config`, and the words of its
/// `--controller-cmd` that name files (a script, the interpreter's own).
fn files_read(case: &crate::plan::Case) -> Vec<PathBuf> {
    let mut files = Vec::new();
    for pair in case.args.windows(2) {
        match pair[0].as_str() {
            "--config" => files.push(PathBuf::from(&pair[1])),
            "--controller-cmd" => {
                files.extend(pair[1].split_whitespace().map(PathBuf::from).filter(|p| p.is_file() || p.is_dir()))
            }
            _ => {}
        }
    }
    files
}

/// Runs the plan; `check` checks each case's arguments as the command line would ([`crate::cli::check`]).
pub fn run(args: &TestArgs, check: CheckArgs) -> anyhow::Result<()> {
    let plan = prepare(args, check)?;
    // One plan at a time into a folder: a second `test` into it is refused while the first runs.
    let _lock = crate::output::OutLock::take("--out", &args.out)?;
    let progress = super::shared::progress_bar(plan.cases.len() as u64, "cases");
    let result = crate::plan::run(&plan, &args.out, args.junit.as_deref(), &progress)?;
    progress.finish_and_clear();
    // The same counts as summary.md and the JUnit XML: every case of the plan, those not run apart.
    let not_run = plan.cases.len() - result.cases.len();
    crate::output::print(&format!(
        "{} cases: {} passed, {} failed, {} skipped{} in {:.1} s; wrote {}{}\n",
        plan.cases.len(),
        result.passed,
        result.failed,
        result.skipped,
        if result.interrupted { format!("; interrupted, {not_run} not run") } else { String::new() },
        result.time_s,
        args.out.join("summary.md").display(),
        args.junit.as_ref().map_or_else(String::new, |j| format!(" and {}", j.display()))
    ));
    if result.exit_code() != 0 {
        return Err(crate::plan::PlanFailed { failed: result.failed, not_run, interrupted: result.interrupted }.into());
    }
    Ok(())
}
