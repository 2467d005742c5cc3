//! `hil-bench test`: a plan of cases (TOML), each checked before the first runs, each run as its
//! own `hil-bench sim|run|soak` into its folder, then judged by its expectations; a summary in
//! Markdown and JSON, and JUnit XML.

use crate::cli::{self, UsageError};
use crate::expect::{Checked, Expectation};
use anyhow::{Context, Result};
use clap::Parser;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// A plan's keys for one case; `[defaults]` has the same keys but `name`.
#[derive(Deserialize, Debug, Default, Clone)]
#[serde(deny_unknown_fields)]
struct CaseKeys {
    name: Option<String>,
    /// `sim`, `run` or `soak`.
    command: Option<String>,
    /// A configuration file (as `--config`).
    config: Option<PathBuf>,
    /// `--set` arguments, after the defaults' own.
    set: Option<Vec<String>>,
    /// Initial state [y m, y_dot m/s, theta rad, theta_dot rad/s].
    x0: Option<[f64; 4]>,
    /// Duration, s (a soak's `--duration`).
    duration_s: Option<f64>,
    /// `sil` or `can`.
    mode: Option<String>,
    lockstep: Option<bool>,
    /// `--fault` specs, after the defaults' own.
    fault: Option<Vec<String>>,
    /// `mpc`, `lqr` or `none`.
    controller: Option<String>,
    /// The user's controller (as `--controller-cmd`).
    controller_cmd: Option<String>,
    /// Expectations on the report, after the defaults' own.
    expect: Option<Vec<String>>,
    /// `"can"`: skipped, with the reason, when the CAN interface is missing.
    requires: Option<String>,
    /// The case is stopped (and failed) after this long, s.
    timeout_s: Option<f64>,
    /// The exit status the command must end with [default: 0].
    exit_code: Option<i32>,
}

/// One case, checked and ready to run.
#[derive(Debug, Clone)]
pub struct Case {
    pub name: String,
    /// Its folder's name under DIR.
    pub slug: String,
    /// The hil-bench arguments without the outputs (`--report`, `--csv`).
    pub args: Vec<String>,
    pub expect: Vec<Expectation>,
    /// The CAN interface the case needs, when it requires one.
    pub requires_can: Option<String>,
    pub timeout_s: f64,
    pub exit_code: i32,
}

/// A checked plan.
#[derive(Debug)]
pub struct Plan {
    pub path: PathBuf,
    pub cases: Vec<Case>,
}

/// How a case ended.
#[derive(Serialize, Debug, Clone, PartialEq)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    Passed,
    Failed,
    Skipped,
}

/// A case's result, as summary.json holds it.
#[derive(Serialize, Debug, Clone)]
pub struct CaseResult {
    pub name: String,
    pub slug: String,
    pub verdict: Verdict,
    /// Why it failed or was skipped (empty when it passed).
    pub reasons: Vec<String>,
    /// Each expectation with what was measured.
    pub checks: Vec<CheckResult>,
    /// The command's exit status (null: skipped, or ended by a signal).
    pub exit_code: Option<i32>,
    /// Wall time of the case, s.
    pub time_s: f64,
    /// The command as run.
    pub command: String,
}

/// One expectation's outcome.
#[derive(Serialize, Debug, Clone)]
pub struct CheckResult {
    pub expect: String,
    pub holds: bool,
    pub measured: String,
    pub bound: String,
}

impl From<Checked> for CheckResult {
    fn from(c: Checked) -> CheckResult {
        CheckResult { expect: c.text, holds: c.holds, measured: c.measured, bound: c.bound }
    }
}

/// The whole plan's results (summary.json).
#[derive(Serialize, Debug)]
pub struct PlanResult {
    pub plan: String,
    pub passed: usize,
    pub failed: usize,
    pub skipped: usize,
    /// Ctrl-C stopped the plan; the cases after it were not run.
    pub interrupted: bool,
    pub time_s: f64,
    pub cases: Vec<CaseResult>,
}

impl PlanResult {
    /// 0 when every case passed or was skipped, 1 otherwise (an interrupted plan included).
    pub fn exit_code(&self) -> u8 {
        u8::from(self.failed > 0 || self.interrupted)
    }
}

/// Reads and checks a plan: every key of every case, every `--set`, fault and expectation, as
/// the command would before it runs. `only`: the names (or slugs) of the cases to keep.
pub fn load(path: &Path, only: &[String]) -> Result<Plan, UsageError> {
    let bad = |what: String| UsageError::Message(format!("{}: {what}", path.display()));
    let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read it: {e}")))?;
    let mut table: toml::Table = text.parse().map_err(|e: toml::de::Error| bad(e.message().to_string()))?;
    let defaults = match table.remove("defaults") {
        Some(value) => keys_of(value).map_err(|e| bad(format!("[defaults]: {e}")))?,
        None => CaseKeys::default(),
    };
    if defaults.name.is_some() {
        return Err(bad("[defaults]: `name` is a case's own key".into()));
    }
    let cases = match table.remove("case") {
        Some(toml::Value::Array(cases)) => cases,
        Some(_) => return Err(bad("`case` must be a list of tables: [[case]]".into())),
        None => return Err(bad("no [[case]] in the plan".into())),
    };
    if let Some(key) = table.keys().next() {
        return Err(bad(format!("unknown key `{key}` (a plan has [defaults] and [[case]] tables)")));
    }
    let mut checked: Vec<Case> = Vec::new();
    for (index, value) in cases.into_iter().enumerate() {
        let label = match value.get("name").and_then(toml::Value::as_str) {
            Some(name) => format!("case {name:?}"),
            None => format!("case {}", index + 1),
        };
        let keys = keys_of(value).map_err(|e| bad(format!("{label}: {e}")))?;
        let name = keys.name.clone().ok_or_else(|| bad(format!("case {}: no `name`", index + 1)))?;
        let case = case_of(&name, &defaults, keys).map_err(|e| bad(format!("case {:?}: {e}", name)))?;
        if let Some(other) = checked.iter().find(|c| c.slug == case.slug) {
            return Err(bad(format!("cases {:?} and {:?} would share the folder {}", other.name, name, case.slug)));
        }
        checked.push(case);
    }
    for wanted in only {
        if !checked.iter().any(|c| &c.name == wanted || &c.slug == wanted) {
            let names: Vec<&str> = checked.iter().map(|c| c.name.as_str()).collect();
            return Err(bad(format!("--only {wanted:?}: no such case (the cases: {})", names.join(", "))));
        }
    }
    if !only.is_empty() {
        checked.retain(|c| only.iter().any(|w| w == &c.name || w == &c.slug));
    }
    Ok(Plan { path: path.to_path_buf(), cases: checked })
}

fn keys_of(value: toml::Value) -> Result<CaseKeys, String> {
    CaseKeys::deserialize(value).map_err(|e| e.message().trim().to_string())
}

/// The case's keys over the defaults' (lists: the defaults' first), as hil-bench arguments,
/// checked as the command itself checks them.
fn case_of(name: &str, defaults: &CaseKeys, own: CaseKeys) -> Result<Case, String> {
    let joined = |a: &Option<Vec<String>>, b: &Option<Vec<String>>| -> Vec<String> {
        a.iter().chain(b.iter()).flatten().cloned().collect()
    };
    let sets = joined(&defaults.set, &own.set);
    let faults = joined(&defaults.fault, &own.fault);
    let expect = joined(&defaults.expect, &own.expect);
    let command = own.command.or(defaults.command.clone()).ok_or("no `command` (sim, run or soak)")?;
    let config = own.config.or(defaults.config.clone());
    let x0 = own.x0.or(defaults.x0);
    let duration_s = own.duration_s.or(defaults.duration_s);
    let mode = own.mode.or(defaults.mode.clone());
    let lockstep = own.lockstep.or(defaults.lockstep);
    let controller = own.controller.or(defaults.controller.clone());
    let controller_cmd = own.controller_cmd.or(defaults.controller_cmd.clone());
    let requires = own.requires.or(defaults.requires.clone());
    let timeout_s = own.timeout_s.or(defaults.timeout_s);
    let exit_code = own.exit_code.or(defaults.exit_code).unwrap_or(0);

    let only_for = |key: &str, given: bool, commands: &[&str]| -> Result<(), String> {
        if given && !commands.contains(&command.as_str()) {
            return Err(format!("`{key}` does not apply to `{command}` (only to {})", commands.join(", ")));
        }
        Ok(())
    };
    if !matches!(command.as_str(), "sim" | "run" | "soak") {
        return Err(format!("command = {command:?}: one of sim, run, soak"));
    }
    only_for("mode", mode.is_some(), &["run"])?;
    only_for("lockstep", lockstep.is_some(), &["run"])?;
    only_for("fault", !faults.is_empty(), &["run"])?;
    only_for("controller_cmd", controller_cmd.is_some(), &["run", "soak"])?;
    only_for("controller", controller.is_some(), &["sim", "run"])?;
    only_for("x0", x0.is_some(), &["sim", "run"])?;
    if let Some(requires) = &requires
        && requires != "can"
    {
        return Err(format!("requires = {requires:?}: the one requirement is \"can\""));
    }
    if let Some(t) = timeout_s
        && !(t.is_finite() && t > 0.0)
    {
        return Err(format!("timeout_s = {t}: a positive number of seconds"));
    }

    let mut args = vec![command.clone()];
    if let Some(config) = &config {
        args.extend(["--config".into(), config.display().to_string()]);
    }
    for set in &sets {
        args.extend(["--set".into(), set.clone()]);
    }
    if let Some([y, y_dot, theta, theta_dot]) = x0 {
        args.push(format!("--x0={y:?},{y_dot:?},{theta:?},{theta_dot:?}"));
    }
    if let Some(d) = duration_s {
        if command == "soak" {
            args.extend(["--duration".into(), format!("{d:?}s")]);
        } else {
            args.push(format!("--duration={d:?}"));
        }
    }
    if let Some(mode) = &mode {
        args.extend(["--mode".into(), mode.clone()]);
    }
    if lockstep == Some(true) {
        args.push("--lockstep".into());
    }
    for fault in &faults {
        args.extend(["--fault".into(), fault.clone()]);
    }
    if let Some(controller) = &controller {
        args.extend(["--controller".into(), controller.clone()]);
    }
    if let Some(cmd) = &controller_cmd {
        args.extend(["--controller-cmd".into(), cmd.clone()]);
    }
    // Checked exactly as the command line would be: its flags by clap, then what the command
    // checks before it runs, the expectations against its kind of report among them.
    let mut checked_args = args.clone();
    for e in &expect {
        checked_args.extend(["--expect".into(), e.clone()]);
    }
    let parsed = cli::Cli::try_parse_from(std::iter::once("hil-bench".to_string()).chain(checked_args))
        .map_err(|e| e.render().to_string().lines().next().unwrap_or("bad arguments").to_string())?;
    let config = cli::check(&parsed).map_err(|e| e.to_string())?;
    let expect = expect.iter().map(|e| e.parse()).collect::<Result<Vec<Expectation>, String>>()?;
    let duration = config.as_ref().map_or(10.0, |c| c.run.duration_s);
    Ok(Case {
        name: name.to_string(),
        slug: slug(name),
        args,
        expect,
        requires_can: requires.map(|_| config.map_or_else(|| "can0".into(), |c| c.can.interface)),
        timeout_s: timeout_s.unwrap_or(120.0 + 3.0 * duration),
        exit_code,
    })
}

/// A case's folder name: its name in lower case, runs of anything but letters and digits as `-`.
pub fn slug(name: &str) -> String {
    let mut slug = String::new();
    for c in name.chars() {
        if c.is_ascii_alphanumeric() {
            slug.push(c.to_ascii_lowercase());
        } else if !slug.is_empty() && !slug.ends_with('-') {
            slug.push('-');
        }
    }
    while slug.ends_with('-') {
        slug.pop();
    }
    if slug.is_empty() { "case".into() } else { slug }
}

/// Ctrl-C presses since the plan started: one stops the plan after the current case, two stop
/// the current case too.
static INTERRUPTS: AtomicUsize = AtomicUsize::new(0);

extern "C" fn on_interrupt(_: libc::c_int) {
    INTERRUPTS.fetch_add(1, Ordering::SeqCst);
}

fn catch_interrupts() {
    // SAFETY: the handler only increments an atomic, which is async-signal-safe.
    unsafe {
        let mut action: libc::sigaction = std::mem::zeroed();
        action.sa_sigaction = on_interrupt as *const () as usize;
        action.sa_flags = libc::SA_RESTART;
        libc::sigemptyset(&mut action.sa_mask);
        libc::sigaction(libc::SIGINT, &action, std::ptr::null_mut());
        libc::sigaction(libc::SIGTERM, &action, std::ptr::null_mut());
    }
}

/// Runs the plan's cases in order into `out` (through a temporary folder that replaces `out` at
/// the end, an interrupted plan's included), with summary.md, summary.json and, when asked, the
/// JUnit XML.
pub fn run(plan: &Plan, out: &Path, junit: Option<&Path>, progress: &indicatif::ProgressBar) -> Result<PlanResult> {
    let partial = PathBuf::from(format!("{}.partial-{}", out.display(), std::process::id()));
    let _ = std::fs::remove_dir_all(&partial);
    std::fs::create_dir_all(&partial).with_context(|| format!("creating {}", partial.display()))?;
    catch_interrupts();
    let exe = std::env::current_exe().context("locating hil-bench")?;
    let started = Instant::now();
    let mut results = Vec::new();
    for case in &plan.cases {
        if INTERRUPTS.load(Ordering::SeqCst) > 0 {
            break;
        }
        progress.set_message(case.name.clone());
        let result = run_case(&exe, case, &partial.join(&case.slug), &out.join(&case.slug))?;
        progress.suspend(|| println!("{}", case_line(&result)));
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
    crate::report::write_atomically(&partial.join("summary.md"), summary_markdown(&result, plan).as_bytes())?;
    crate::report::replace_dir(&partial, out)?;
    if let Some(path) = junit {
        crate::report::write_atomically(path, junit_xml(&result, plan).as_bytes())?;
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
        if interrupted_at.is_none() && (INTERRUPTS.load(Ordering::SeqCst) > 1 || started.elapsed() > timeout) {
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
        .and_then(|text| Ok(serde_json::from_str(&text)?))
    {
        Ok(report) => {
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

/// summary.md: one row per case, each expectation with what was measured.
fn summary_markdown(result: &PlanResult, plan: &Plan) -> String {
    let mut s = format!(
        "# hil-bench test {}\n\n{} cases: {} passed, {} failed, {} skipped{}, in {:.1} s.\n\n",
        result.plan,
        result.cases.len(),
        result.passed,
        result.failed,
        result.skipped,
        if result.interrupted {
            format!("; interrupted, {} not run", plan.cases.len() - result.cases.len())
        } else {
            String::new()
        },
        result.time_s
    );
    s.push_str("| case | verdict | expectations (measured) | time |\n| --- | --- | --- | --- |\n");
    for r in &result.cases {
        let mut checks: Vec<String> = r
            .checks
            .iter()
            .map(|c| format!("{} `{}` ({})", if c.holds { "✓" } else { "✗" }, c.expect.replace('|', "\\|"), c.measured))
            .collect();
        checks.extend(
            r.reasons
                .iter()
                .filter(|why| !r.checks.iter().any(|c| why.starts_with(&c.expect)))
                .map(|why| why.replace('|', "\\|")),
        );
        let verdict = match r.verdict {
            Verdict::Passed => "passed",
            Verdict::Failed => "**FAILED**",
            Verdict::Skipped => "skipped",
        };
        s.push_str(&format!("| {} | {verdict} | {} | {:.1} s |\n", r.name, checks.join("<br>"), r.time_s));
    }
    for case in plan.cases.iter().skip(result.cases.len()) {
        s.push_str(&format!("| {} | not run (interrupted) | | |\n", case.name));
    }
    s
}

fn xml_escape(text: &str) -> String {
    let mut s = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => s.push_str("&amp;"),
            '<' => s.push_str("&lt;"),
            '>' => s.push_str("&gt;"),
            '"' => s.push_str("&quot;"),
            '\'' => s.push_str("&apos;"),
            c if (c as u32) < 0x20 && !matches!(c, '\n' | '\t' | '\r') => s.push(' '),
            c => s.push(c),
        }
    }
    s
}

/// JUnit XML: one testsuite for the plan, one testcase per case; a failed case is a `<failure>`
/// whose message names each violated expectation, its value and its bound; a skipped case (or
/// one an interrupt left unrun) is `<skipped>` with the reason.
fn junit_xml(result: &PlanResult, plan: &Plan) -> String {
    let suite = xml_escape(&result.plan);
    let not_run = plan.cases.len() - result.cases.len();
    let mut s = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    s.push_str(&format!(
        "<testsuites name=\"hil-bench test\" tests=\"{}\" failures=\"{}\" errors=\"0\" skipped=\"{}\" time=\"{:.3}\">\n",
        plan.cases.len(),
        result.failed,
        result.skipped + not_run,
        result.time_s
    ));
    s.push_str(&format!(
        "  <testsuite name=\"{suite}\" tests=\"{}\" failures=\"{}\" errors=\"0\" skipped=\"{}\" time=\"{:.3}\">\n",
        plan.cases.len(),
        result.failed,
        result.skipped + not_run,
        result.time_s
    ));
    for r in &result.cases {
        s.push_str(&format!(
            "    <testcase name=\"{}\" classname=\"{suite}\" time=\"{:.3}\">\n",
            xml_escape(&r.name),
            r.time_s
        ));
        let reasons = xml_escape(&r.reasons.join("; "));
        match r.verdict {
            Verdict::Passed => {}
            Verdict::Failed => s.push_str(&format!(
                "      <failure message=\"{reasons}\" type=\"expectation\">{}</failure>\n",
                xml_escape(&r.reasons.join("\n"))
            )),
            Verdict::Skipped => s.push_str(&format!("      <skipped message=\"{reasons}\"/>\n")),
        }
        let checks: Vec<String> = r
            .checks
            .iter()
            .map(|c| format!("{} measured {}: {}", c.expect, c.measured, if c.holds { "holds" } else { "VIOLATED" }))
            .collect();
        s.push_str(&format!(
            "      <system-out>{}</system-out>\n    </testcase>\n",
            xml_escape(&format!("$ {}\n{}", r.command, checks.join("\n")))
        ));
    }
    for case in plan.cases.iter().skip(result.cases.len()) {
        s.push_str(&format!(
            "    <testcase name=\"{}\" classname=\"{suite}\" time=\"0\">\n      <skipped message=\"not run: the plan was interrupted\"/>\n    </testcase>\n",
            xml_escape(&case.name)
        ));
    }
    s.push_str("  </testsuite>\n</testsuites>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slugs_keep_letters_and_digits() {
        assert_eq!(slug("nominal 20 Hz from 0.3 rad"), "nominal-20-hz-from-0-3-rad");
        assert_eq!(slug("  Stall: controller!"), "stall-controller");
        assert_eq!(slug("***"), "case");
    }

    #[test]
    fn xml_is_escaped() {
        assert_eq!(xml_escape("a < b && \"c\"\u{1}"), "a &lt; b &amp;&amp; &quot;c&quot; ");
    }

    #[test]
    fn quoting_for_the_shell() {
        assert_eq!(shell_quote("--set"), "--set");
        assert_eq!(shell_quote("run.x0=[0, 0]"), "'run.x0=[0, 0]'");
        assert_eq!(shell_quote("it's"), "'it'\\''s'");
    }
}
