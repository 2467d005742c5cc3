//! `hil-bench test`'s plans: a plan of cases (TOML), each checked before the first runs, each run
//! as its own `hil-bench sim|run|soak` into its folder ([`run`]), then judged by its
//! expectations; a summary in Markdown and JSON, and JUnit XML ([`summary`]).

mod run;
mod summary;

pub use run::run;
pub use summary::{junit_xml, summary_markdown};

pub use crate::exit::PlanFailed;
use crate::exit::UsageError;
use crate::expect::{Checked, Expectation};
use hil_core::Config;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Checks a case's hil-bench arguments (without the program's name) as the command line would,
/// without running them: the effective configuration of a loop command, or why not. The command
/// line provides it (`cli::check`), so that plans depend on nothing above them.
pub type CheckArgs<'a> = &'a dyn Fn(&[String]) -> Result<Option<Config>, String>;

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
pub fn load(path: &Path, only: &[String], check: CheckArgs) -> Result<Plan, UsageError> {
    let bad = |what: String| UsageError::Message(format!("{}: {what}", path.display()));
    let text = hil_core::config::read_limited(path, hil_core::config::MAX_FILE_BYTES)
        .map_err(|e| bad(format!("cannot read it: {e}")))?;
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
    // Every case's keys and name first; then only the cases that run (--only) are checked as their
    // command would check them: another case's missing file does not stop the one asked for.
    let mut named = Vec::new();
    for (index, value) in cases.into_iter().enumerate() {
        let label = match value.get("name").and_then(toml::Value::as_str) {
            Some(name) => format!("case {name:?}"),
            None => format!("case {}", index + 1),
        };
        let keys = keys_of(value).map_err(|e| bad(format!("{label}: {e}")))?;
        let name = keys.name.clone().ok_or_else(|| bad(format!("case {}: no `name`", index + 1)))?;
        named.push((name, keys));
    }
    let names: Vec<&str> = named.iter().map(|(name, _)| name.as_str()).collect();
    let slugs: Vec<String> = names.iter().map(|name| slug(name)).collect();
    for wanted in only {
        if !names.iter().zip(&slugs).any(|(name, slug)| name == wanted || slug == wanted) {
            return Err(bad(format!("--only {wanted:?}: no such case (the cases: {})", names.join(", "))));
        }
    }
    let runs = |name: &str, slug: &str| only.is_empty() || only.iter().any(|w| w == name || w == slug);
    let mut checked: Vec<Case> = Vec::new();
    for ((name, keys), slug) in named.iter().zip(&slugs).filter(|((name, _), slug)| runs(name, slug)) {
        let case = case_of(name, &defaults, keys.clone(), check).map_err(|e| bad(format!("case {name:?}: {e}")))?;
        if let Some(other) = checked.iter().find(|c| &c.slug == slug) {
            return Err(bad(format!("cases {:?} and {:?} would share the folder {}", other.name, name, case.slug)));
        }
        checked.push(case);
    }
    Ok(Plan { path: path.to_path_buf(), cases: checked })
}

fn keys_of(value: toml::Value) -> Result<CaseKeys, String> {
    CaseKeys::deserialize(value).map_err(|e| e.message().trim().to_string())
}

/// The case's keys over the defaults' (lists: the defaults' first), as hil-bench arguments,
/// checked as the command itself checks them.
fn case_of(name: &str, defaults: &CaseKeys, own: CaseKeys, check: CheckArgs) -> Result<Case, String> {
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
    if name.trim().is_empty() {
        return Err(
            "`name` is empty: a case needs a name (its folder and its JUnit testcase are named after it)".into()
        );
    }
    if !(0..=255).contains(&exit_code) {
        return Err(format!("exit_code = {exit_code}: an exit status is 0-255"));
    }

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
    let config = check(&checked_args)?;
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

/// A case's folder name: its name in lower case, runs of anything but letters and digits (of any
/// script: "Café ünïcode" is `café-ünïcode`) as `-`.
pub fn slug(name: &str) -> String {
    let mut slug = String::new();
    for c in name.chars() {
        if c.is_alphanumeric() {
            slug.extend(c.to_lowercase());
        } else if !slug.is_empty() && !slug.ends_with('-') {
            slug.push('-');
        }
    }
    while slug.ends_with('-') {
        slug.pop();
    }
    if slug.is_empty() { "case".into() } else { slug }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slugs_keep_letters_and_digits() {
        assert_eq!(slug("nominal 20 Hz from 0.3 rad"), "nominal-20-hz-from-0-3-rad");
        assert_eq!(slug("  Stall: controller!"), "stall-controller");
        assert_eq!(slug("***"), "case");
        assert_eq!(slug("Café ünïcode ✓"), "café-ünïcode");
    }
}
