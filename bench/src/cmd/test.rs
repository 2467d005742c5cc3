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
    /// a folder that holds files but no summary.json, `.`, a folder above it and the plan's own
    /// folder are refused before anything runs).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Also write a JUnit XML file (one testcase per case).
    #[arg(long, value_name = "FILE.xml")]
    pub junit: Option<PathBuf>,
    /// Run only this case (its name or its folder's name; repeatable).
    #[arg(long, value_name = "NAME")]
    pub only: Vec<String>,
}

/// What `test` checks before the first case runs: the plan, every case as its command would.
pub fn prepare(args: &TestArgs, check: CheckArgs) -> Result<crate::plan::Plan, crate::exit::UsageError> {
    let plan_folder = args.plan.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(std::path::Path::new("."));
    crate::output::check_out_dir("--out", &args.out, "summary.json", &[plan_folder])?;
    super::shared::check_outputs(&[("--junit", args.junit.as_deref())])?;
    crate::plan::load(&args.plan, &args.only, check)
}

/// Runs the plan; `check` checks each case's arguments as the command line would ([`crate::cli::check`]).
pub fn run(args: &TestArgs, check: CheckArgs) -> anyhow::Result<()> {
    let plan = prepare(args, check)?;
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
