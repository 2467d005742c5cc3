//! Running a plan: each case as its own hil-bench process in its own process group, in a
//! temporary folder that replaces the output folder when the plan ends; Ctrl-C once stops the
//! plan after the current case, twice the case too (the signals hil-bench catches, crate::interrupt).

use super::{Case, CaseResult, Plan, PlanResult, Verdict};
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Runs the plan's cases in order into `out` (through a temporary folder that replaces `out` at
/// the end, an interrupted plan's included), with summary.md, summary.json and, when asked, the
/// JUnit XML.
pub fn run(plan: &Plan, out: &Path, junit: Option<&Path>, progress: &indicatif::ProgressBar) -> Result<PlanResult> {
    let partial = PathBuf::from(format!("{}.partial-{}", out.display(), std::process::id()));
    let _ = std::fs::remove_dir_all(&partial);
    std::fs::create_dir_all(&partial).with_context(|| format!("creating {}", partial.display()))?;
    let exe = std::env::current_exe().context("locating hil-bench")?;
    let started = Instant::now();
    let mut results = Vec::new();
    for case in &plan.cases {
        if crate::interrupt::count() > 0 {
            break;
        }
        progress.set_message(case.name.clone());
        let result = run_case(&exe, case, &partial.join(&case.slug), &out.join(&case.slug))?;
        progress.suspend(|| crate::output::print(&format!("{}\n", case_line(&result))));
        progress.inc(1);
        results.push(result);
    }
    let count = |v: Verdict| results.iter().filter(|r| r.verdict == v).count();
    let result = PlanResult {
        plan: plan.path.display().to_string(),
        passed: count(Verdict::Passed),
        failed: count(Verdict::Failed),
        skipped: count(Verdict::Skipped),
        interrupted: results.len() < plan.cases.len(),
        time_s: started.elapsed().as_secs_f64(),
        cases: results,
    };
    let json = serde_json::to_string_pretty(&result).context("serializing the summary")?;
    crate::report::write_atomically(&partial.join("summary.json"), json.as_bytes())?;
    crate::report::write_atomically(&partial.join("summary.md"), super::summary_markdown(&result, plan).as_bytes())?;
    crate::report::replace_dir(&partial, out)?;
    if let Some(path) = junit {
        crate::report::write_atomically(path, super::junit_xml(&result, plan).as_bytes())?;
    }
    Ok(result)
}

/// How long a case stopped by SIGINT gets to write its report before its process group is killed.
const STOP_GRACE: Duration = Duration::from_secs(15);

/// The outputs a case's command writes into its folder.
fn output_args(dir: &Path) -> Vec<String> {
    vec![
        "--report".into(),
        dir.join("report.json").display().to_string(),
        "--csv".into(),
        dir.join("trajectory.csv").display().to_string(),
    ]
}

/// Runs one case in `dir`, which becomes `final_dir` when the plan ends (the command is shown
/// with the final paths).
fn run_case(exe: &Path, case: &Case, dir: &Path, final_dir: &Path) -> Result<CaseResult> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut args = case.args.clone();
    args.extend(output_args(dir));
    let shown: Vec<String> = case.args.iter().cloned().chain(output_args(final_dir)).map(|a| shell_quote(&a)).collect();
    let command = format!("hil-bench {}", shown.join(" "));
    let mut result = CaseResult {
        name: case.name.clone(),
        slug: case.slug.clone(),
        verdict: Verdict::Passed,
        reasons: Vec::new(),
        checks: Vec::new(),
        exit_code: None,
        time_s: 0.0,
        command: command.clone(),
    };
    if let Some(interface) = &case.requires_can
        && let Err(e) = can_bridge::bus::Bus::open(interface)
    {
        result.verdict = Verdict::Skipped;
        result.reasons.push(format!("needs the CAN interface {interface}: {e:#}"));
        return Ok(result);
    }
    let started = Instant::now();
    let output_path = dir.join("output.txt");
    let mut output =
        std::fs::File::create(&output_path).with_context(|| format!("creating {}", output_path.display()))?;
    use std::io::Write;
    writeln!(output, "$ {command}")?;
    let mut child = {
        use std::os::unix::process::CommandExt;
        std::process::Command::new(exe)
            .args(&args)
            .stdin(std::process::Stdio::null())
            .stdout(output.try_clone()?)
            .stderr(output.try_clone()?)
            // Its own process group: the terminal's Ctrl-C reaches the plan, which lets the case end.
            .process_group(0)
            .spawn()
            .with_context(|| format!("starting {command}"))?
    };
    let timeout = Duration::from_secs_f64(case.timeout_s);
    let (mut interrupted_at, mut timed_out) = (None::<Instant>, false);
    let status = loop {
        if let Some(status) = child.try_wait()? {
            break status;
        }
        let pid = child.id() as libc::pid_t;
        if interrupted_at.is_none() && (crate::interrupt::count() > 1 || started.elapsed() > timeout) {
            timed_out = started.elapsed() > timeout;
            interrupted_at = Some(Instant::now());
            // SAFETY: a signal to our own child, which writes what it measured on SIGINT.
            unsafe { libc::kill(pid, libc::SIGINT) };
        } else if interrupted_at.is_some_and(|at| at.elapsed() > STOP_GRACE) {
            // SAFETY: the child's own process group (it and the loop it started).
            unsafe { libc::killpg(pid, libc::SIGKILL) };
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    result.time_s = started.elapsed().as_secs_f64();
    result.exit_code = status.code();
    if timed_out {
        result.reasons.push(format!("timed out after {} s (timeout_s)", case.timeout_s));
    } else if interrupted_at.is_some() {
        result.reasons.push("interrupted (Ctrl-C twice)".into());
    }
    if status.code() != Some(case.exit_code) {
        result.reasons.push(format!(
            "exit status {} where {} was expected (exit_code); see {}",
            status.code().map_or_else(|| format!("{status}"), |c| c.to_string()),
            case.exit_code,
            final_dir.join("output.txt").display()
        ));
    }
    let report_path = dir.join("report.json");
    match std::fs::read_to_string(&report_path)
        .map_err(anyhow::Error::from)
        .and_then(|text| Ok(serde_json::from_str::<serde_json::Value>(&text)?))
    {
        Ok(report) => {
            // The cause, not only the status (a run that never started says why in its outcome).
            if status.code() != Some(case.exit_code)
                && let Some(outcome) = report.get("outcome").and_then(serde_json::Value::as_str)
            {
                result.reasons.push(format!("outcome: {outcome}"));
            }
            for e in &case.expect {
                let checked = e.check(&report);
                if !checked.holds {
                    result
                        .reasons
                        .push(format!("{} (measured {}, bound {})", checked.text, checked.measured, checked.bound));
                }
                result.checks.push(checked.into());
            }
        }
        Err(e) => result.reasons.push(format!("no report ({e:#}); see {}", final_dir.join("output.txt").display())),
    }
    if !result.reasons.is_empty() {
        result.verdict = Verdict::Failed;
    }
    Ok(result)
}

/// One line per finished case, as the plan runs.
fn case_line(r: &CaseResult) -> String {
    let verdict = match r.verdict {
        Verdict::Passed => "pass",
        Verdict::Failed => "FAIL",
        Verdict::Skipped => "skip",
    };
    let mut line = format!("{verdict}  {}  ({:.1} s)", r.name, r.time_s);
    for reason in &r.reasons {
        line.push_str(&format!("\n      {reason}"));
    }
    line
}

/// `a` as a shell would need it written.
fn shell_quote(a: &str) -> String {
    if !a.is_empty() && a.chars().all(|c| c.is_ascii_alphanumeric() || "-_=.,/:@+%".contains(c)) {
        a.to_string()
    } else {
        format!("'{}'", a.replace('\'', "'\\''"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoting_for_the_shell() {
        assert_eq!(shell_quote("--set"), "--set");
        assert_eq!(shell_quote("run.x0=[0, 0]"), "'run.x0=[0, 0]'");
        assert_eq!(shell_quote("it's"), "'it'\\''s'");
    }
}
