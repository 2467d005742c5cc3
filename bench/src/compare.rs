//! `hil-bench compare`: two reports (or two `hil-bench test` folders, case by case) side by side,
//! each figure's change, and which grew beyond the threshold.

use crate::expect::lookup_dotted;
use anyhow::Result;
use serde::Serialize;
use serde_json::Value;
use std::path::Path;

/// What a row measures, which sets what "worse" needs besides the relative threshold.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Unit {
    /// µs: worse only when it grew by at least 1 µs too.
    Micros,
    /// A count: by at least one.
    Count,
    /// A rate or share: any growth beyond the threshold.
    Ratio,
    /// % of one CPU: by at least one point.
    CpuPercent,
    /// A metric in m, rad or N: by at least its floor.
    Floor(f64),
    /// A flag where `true` is worse (fell).
    Flag,
    /// A flag where `true` is good (held, safety holds): false is worse.
    GoodFlag,
    /// The settling time: null means never, the worst of all.
    Settling(f64),
    /// How the run ended, ranked ([`outcome_rank`]): any step down is worse, whatever the threshold.
    Outcome,
}

/// One figure of both reports.
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct Row {
    /// The case (a `test` folder's case slug; empty for two reports).
    pub case: String,
    /// The report path, as `--expect` spells it.
    pub path: String,
    pub base: Option<f64>,
    pub new: Option<f64>,
    /// new - base.
    pub change: Option<f64>,
    /// (new - base) / base, % (null when base is 0 or either is missing).
    pub change_percent: Option<f64>,
    pub worse: bool,
    pub better: bool,
    /// The figure in words where it is a word or a flag (an outcome, `held`), as the reports say
    /// it: `base` and `new` are then only its rank (null where there is none).
    pub base_word: Option<String>,
    pub new_word: Option<String>,
    /// What the numbers do not say: the outcomes compared, a figure or a case that appeared or
    /// disappeared (neither better nor worse, except a case missing in NEW, which is worse).
    pub note: Option<String>,
}

pub use crate::exit::CannotCompare;

/// How bad an outcome is: completed 0; stopped at a fall (run.stop_on_fall) 1; incomplete or
/// interrupted 2; failed (a protocol violation, a tap), or a process that died 3.
pub fn outcome_rank(outcome: &str) -> u8 {
    if outcome == "completed" {
        0
    } else if outcome.starts_with("stopped") {
        1
    } else if outcome == "incomplete" || outcome == "interrupted" {
        2
    } else {
        3
    }
}

/// Both sides' reports, paired: by case for two `test` folders; the cases only in BASE (worse:
/// a case that no longer runs) and only in NEW.
struct Pairs {
    both: Vec<(String, Value, Value)>,
    only_in_base: Vec<String>,
    only_in_new: Vec<String>,
}

fn pairs(base: &Path, new: &Path) -> Result<Pairs> {
    for (name, path) in [("BASE", base), ("NEW", new)] {
        if !path.exists() {
            return Err(CannotCompare(format!("{name} {} does not exist", path.display())).into());
        }
    }
    match (base.is_dir(), new.is_dir()) {
        (false, false) => Ok(Pairs {
            both: vec![(String::new(), read(base)?, read(new)?)],
            only_in_base: vec![],
            only_in_new: vec![],
        }),
        (true, true) => {
            let cases = |dir: &Path| -> Result<Vec<String>> {
                let mut names: Vec<String> = std::fs::read_dir(dir)
                    .map_err(|e| CannotCompare(format!("reading {}: {e}", dir.display())))?
                    .filter_map(|e| e.ok())
                    .filter(|e| e.path().join("report.json").is_file())
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .collect();
                names.sort();
                Ok(names)
            };
            let (in_base, in_new) = (cases(base)?, cases(new)?);
            if in_base.is_empty() {
                let why =
                    format!("{}: no case folder with a report.json (is it a `hil-bench test` output?)", base.display());
                return Err(CannotCompare(why).into());
            }
            let mut both = Vec::new();
            for case in in_base.iter().filter(|c| in_new.contains(c)) {
                both.push((
                    case.clone(),
                    read(&base.join(case).join("report.json"))?,
                    read(&new.join(case).join("report.json"))?,
                ));
            }
            if both.is_empty() {
                let why = format!("{} and {} have no case in common", base.display(), new.display());
                return Err(CannotCompare(why).into());
            }
            let only_in_base = in_base.iter().filter(|c| !in_new.contains(c)).cloned().collect();
            let only_in_new = in_new.iter().filter(|c| !in_base.contains(c)).cloned().collect();
            Ok(Pairs { both, only_in_base, only_in_new })
        }
        _ => {
            Err(CannotCompare("compare takes two report files or two `hil-bench test` folders, not one of each".into())
                .into())
        }
    }
}

fn read(path: &Path) -> Result<Value> {
    let text = std::fs::read_to_string(path).map_err(|e| CannotCompare(format!("reading {}: {e}", path.display())))?;
    serde_json::from_str(&text)
        .map_err(|e| CannotCompare(format!("{} is not a JSON report: {e}", path.display())).into())
}

/// `sim`'s reports and a run's are different things: their figures do not compare.
fn kind(report: &Value) -> &'static str {
    if report["mode"] == "sim" { "a sim report" } else { "a run report" }
}

/// The figures compared, as (path, unit): per hop its p50, p99, p99.9 and max; the misses and
/// their rate; each process's CPU share; each path's solve times (sim); the trajectory metrics.
fn figures(report: &Value) -> Vec<(String, Unit)> {
    let mut out = Vec::new();
    let named = |key: &str| -> Vec<String> {
        report[key].as_array().into_iter().flatten().filter_map(|i| i["name"].as_str().map(str::to_string)).collect()
    };
    for hop in named("hops") {
        for q in ["p50_us", "p99_us", "p999_us", "max_us"] {
            out.push((format!("hops.{hop}.{q}"), Unit::Micros));
        }
    }
    for solve in named("solve") {
        for q in ["p50_us", "p99_us", "max_us"] {
            out.push((format!("solve.{solve}.{q}"), Unit::Micros));
        }
    }
    out.push(("outcome".into(), Unit::Outcome));
    out.push(("control.held".into(), Unit::GoodFlag));
    out.push(("deadline.misses".into(), Unit::Count));
    out.push(("deadline.rate".into(), Unit::Ratio));
    for count in ["never_answered", "longest_burst", "answers_for_unsent_samples"] {
        out.push((format!("deadline.{count}"), Unit::Count));
    }
    out.push(("safety.holds".into(), Unit::GoodFlag));
    for count in ["non_finite_applied", "forces_clamped", "non_finite_refused"] {
        out.push((format!("safety.{count}"), Unit::Count));
    }
    out.push(("safety.max_abs_force_applied_n".into(), Unit::Floor(1e-2)));
    // Faults by their spec (canonical: the same fault however it was typed).
    for spec in report["faults"].as_array().into_iter().flatten().filter_map(|f| f["spec"].as_str()) {
        for count in ["misses", "clamped", "made_zero"] {
            out.push((format!("faults.\"{spec}\".{count}"), Unit::Count));
        }
    }
    // The bus's errors (the injected faults are inputs, not figures).
    for count in [
        "frames_unknown_id",
        "frames_wrong_length",
        "frames_non_finite",
        "frames_wrong_format",
        "error_frames",
        "bus_off",
    ] {
        out.push((format!("can.{count}"), Unit::Count));
    }
    for process in named("processes") {
        out.push((format!("processes.{process}.cpu_percent"), Unit::CpuPercent));
    }
    let dt_s = report["config"]["mpc"]["dt_s"].as_f64().unwrap_or(0.0);
    for (metric, unit) in [
        ("settling_s", Unit::Settling(dt_s)),
        ("max_abs_y_m", Unit::Floor(1e-4)),
        ("max_abs_theta_rad", Unit::Floor(1e-4)),
        ("max_abs_u_n", Unit::Floor(1e-2)),
        ("ptp_y_m", Unit::Floor(1e-4)),
        ("ptp_theta_rad", Unit::Floor(1e-4)),
        ("ptp_u_n", Unit::Floor(1e-2)),
        ("fell", Unit::Flag),
    ] {
        out.push((format!("metrics.{metric}"), unit));
    }
    out.retain(|(path, _)| lookup_dotted(report, path).is_some());
    out
}

fn number(value: Option<&Value>, unit: Unit) -> Option<f64> {
    match value? {
        Value::Bool(b) => Some(f64::from(u8::from(*b))),
        Value::String(outcome) if unit == Unit::Outcome => Some(f64::from(outcome_rank(outcome))),
        v => v.as_f64(),
    }
}

/// Whether `new` is worse (or better) than `base` beyond `threshold` (a fraction) and the unit's
/// floor. A settling time that became null (never settles) is worse; any other figure that
/// appeared or disappeared is neither (the row's note says so).
fn judge(base: Option<f64>, new: Option<f64>, unit: Unit, threshold: f64) -> (bool, bool) {
    let (b, n) = match (base, new) {
        (Some(b), Some(n)) => (b, n),
        (Some(_), None) => return (matches!(unit, Unit::Settling(_)), false),
        (None, Some(_)) => return (false, matches!(unit, Unit::Settling(_))),
        (None, None) => return (false, false),
    };
    let floor = match unit {
        Unit::Micros => 1.0,
        Unit::Count => 1.0,
        Unit::CpuPercent => 1.0,
        Unit::Ratio => 0.0,
        Unit::Floor(f) | Unit::Settling(f) => f,
        Unit::Flag | Unit::Outcome => return (n > b, n < b),
        Unit::GoodFlag => return (n < b, n > b),
    };
    let beyond = |from: f64, to: f64| to - from > threshold * from.abs() && to - from >= floor && to > from;
    (beyond(b, n), beyond(n, b))
}

/// Every row of the comparison.
/// What makes two reports runs of different things: the mode, the configuration key by key (x0,
/// the duration, the controller's settings are keys), the controller's kind and command; each as
/// "path: BASE -> NEW".
pub fn differences(base: &Value, new: &Value) -> Vec<String> {
    let mut out = Vec::new();
    let shown = |v: Option<&Value>| v.map_or_else(|| "absent".to_string(), Value::to_string);
    for path in ["mode", "controller.kind", "controller.command"] {
        let (b, n) = (lookup_dotted(base, path), lookup_dotted(new, path));
        if b != n {
            out.push(format!("{path}: {} -> {}", shown(b), shown(n)));
        }
    }
    let leaves = |v: &Value| {
        let mut leaves = std::collections::BTreeMap::new();
        flatten(&v["config"], "config", &mut leaves);
        leaves
    };
    let (b, n) = (leaves(base), leaves(new));
    let keys: std::collections::BTreeSet<&String> = b.keys().chain(n.keys()).collect();
    // The join token is made anew for each remote run: a credential, not what ran.
    for key in keys.into_iter().filter(|k| *k != "config.remote.token") {
        if b.get(key) != n.get(key) {
            out.push(format!("{key}: {} -> {}", shown(b.get(key)), shown(n.get(key))));
        }
    }
    out
}

fn flatten(value: &Value, at: &str, out: &mut std::collections::BTreeMap<String, Value>) {
    match value {
        Value::Object(map) => map.iter().for_each(|(k, v)| flatten(v, &format!("{at}.{k}"), out)),
        Value::Null => {}
        v => {
            out.insert(at.to_string(), v.clone());
        }
    }
}

pub fn compare(base: &Path, new: &Path, threshold_percent: f64, anyway: bool) -> Result<Vec<Row>> {
    let threshold = threshold_percent / 100.0;
    let mut rows = Vec::new();
    let Pairs { both, only_in_base, only_in_new } = pairs(base, new)?;
    for (case, b, n) in both {
        if kind(&b) != kind(&n) {
            let what = if case.is_empty() { String::new() } else { format!("case {case}: ") };
            return Err(CannotCompare(format!(
                "{what}{} against {}: their figures do not compare",
                kind(&b),
                kind(&n)
            ))
            .into());
        }
        let differ = differences(&b, &n);
        let what = if case.is_empty() { String::new() } else { format!("case {case}: ") };
        if !differ.is_empty() && !anyway {
            return Err(CannotCompare(format!(
                "{what}BASE and NEW are runs of different things ({}); their figures do not compare as a \
                 change (--anyway compares them all the same, the differences listed first)",
                differ.join("; ")
            ))
            .into());
        }
        for difference in differ {
            let (path, change) = difference.split_once(": ").unwrap_or((&difference, ""));
            let (was, is) = change.split_once(" -> ").unwrap_or((change, ""));
            rows.push(Row {
                case: case.clone(),
                path: path.to_string(),
                base: None,
                new: None,
                change: None,
                change_percent: None,
                worse: false,
                better: false,
                base_word: Some(was.to_string()),
                new_word: Some(is.to_string()),
                note: Some("differs".into()),
            });
        }
        let mut paths = figures(&b);
        for extra in figures(&n) {
            if !paths.iter().any(|(p, _)| p == &extra.0) {
                paths.push(extra);
            }
        }
        for (path, unit) in paths {
            let (base_value, new_value) = (lookup_dotted(&b, &path), lookup_dotted(&n, &path));
            let (base, new) = (number(base_value, unit), number(new_value, unit));
            let (worse, better) = judge(base, new, unit, threshold);
            // A word or a flag has no arithmetic change.
            let words = matches!(unit, Unit::Outcome | Unit::Flag | Unit::GoodFlag);
            let change = base.zip(new).map(|(b, n)| n - b).filter(|_| !words);
            let change_percent = change.zip(base).filter(|(_, b)| *b != 0.0).map(|(c, b)| 100.0 * c / b.abs());
            let text = |v: Option<&Value>| v.and_then(Value::as_str).unwrap_or("none").to_string();
            let note = match (unit, base, new) {
                (Unit::Outcome, _, _) if base != new => Some(format!("{} -> {}", text(base_value), text(new_value))),
                (Unit::Settling(_), _, _) => None,
                (_, Some(_), None) => Some("disappeared".into()),
                (_, None, Some(_)) => Some("appeared".into()),
                _ => None,
            };
            let word = |v: Option<&Value>| match (unit, v) {
                (Unit::Outcome, Some(Value::String(s))) => Some(s.clone()),
                (Unit::Flag | Unit::GoodFlag, Some(Value::Bool(b))) => Some(b.to_string()),
                (Unit::Flag | Unit::GoodFlag, Some(Value::Null)) => Some("null".to_string()),
                _ => None,
            };
            let (base_word, new_word) = (word(base_value), word(new_value));
            rows.push(Row {
                case: case.clone(),
                path,
                base,
                new,
                change,
                change_percent,
                worse,
                better,
                base_word,
                new_word,
                note,
            });
        }
    }
    let case_row = |case: &String, worse: bool, note: &str| Row {
        case: case.clone(),
        path: "(case)".into(),
        base: None,
        new: None,
        change: None,
        change_percent: None,
        worse,
        better: false,
        base_word: None,
        new_word: None,
        note: Some(note.into()),
    };
    rows.extend(only_in_base.iter().map(|case| case_row(case, true, "only in BASE: it did not run in NEW")));
    rows.extend(only_in_new.iter().map(|case| case_row(case, false, "only in NEW")));
    Ok(rows)
}

/// The rows as a Markdown table.
pub fn render(rows: &[Row], threshold_percent: f64) -> String {
    let value = |v: Option<f64>| {
        v.map_or_else(
            || "null".to_string(),
            |v| format!("{v:.6}").trim_end_matches('0').trim_end_matches('.').to_string(),
        )
    };
    let mut s = String::from("| case | figure | base | new | change | |\n| --- | --- | --- | --- | --- | --- |\n");
    for r in rows {
        let change = match (r.change, r.change_percent) {
            (Some(c), Some(p)) => format!("{c:+.3} ({p:+.1} %)"),
            (Some(c), None) => format!("{c:+.3}"),
            _ => String::new(),
        };
        let mark = match (r.worse, r.better, &r.note) {
            (true, _, Some(note)) => format!("**WORSE** ({note})"),
            (true, _, None) => "**WORSE**".into(),
            (_, true, _) => "better".into(),
            (_, _, Some(note)) => note.clone(),
            _ => String::new(),
        };
        let (base, new) = match (&r.base_word, &r.new_word) {
            (None, None) => (value(r.base), value(r.new)),
            (b, n) => (b.clone().unwrap_or_else(|| "none".into()), n.clone().unwrap_or_else(|| "none".into())),
        };
        s.push_str(&format!("| {} | {} | {base} | {new} | {change} | {mark} |\n", r.case, r.path));
    }
    let worse = rows.iter().filter(|r| r.worse).count();
    s.push_str(&format!(
        "\n{} figures, {worse} worse and {} better beyond {threshold_percent} % (and 1 µs for times, one for counts, one point of CPU)\n",
        rows.len(),
        rows.iter().filter(|r| r.better).count()
    ));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn worse_needs_the_threshold_and_the_floor() {
        let t = 0.10;
        assert_eq!(judge(Some(10.0), Some(11.5), Unit::Micros, t), (true, false));
        assert_eq!(judge(Some(10.0), Some(10.9), Unit::Micros, t), (false, false));
        // 50 % more but less than 1 µs: noise.
        assert_eq!(judge(Some(1.0), Some(1.5), Unit::Micros, t), (false, false));
        assert_eq!(judge(Some(20.0), Some(10.0), Unit::Micros, t), (false, true));
        assert_eq!(judge(Some(0.0), Some(1.0), Unit::Count, t), (true, false));
        assert_eq!(judge(Some(0.0), Some(1e-5), Unit::Ratio, t), (true, false));
        assert_eq!(judge(Some(2.0), None, Unit::Settling(0.05), t), (true, false), "never settles: worse");
        assert_eq!(judge(None, Some(2.0), Unit::Settling(0.05), t), (false, true));
        assert_eq!(judge(Some(2.0), None, Unit::Micros, t), (false, false), "a hop gone: neither");
        assert_eq!(judge(None, Some(2.0), Unit::Count, t), (false, false), "a figure that appears: neither");
        assert_eq!(judge(Some(0.0), Some(1.0), Unit::Flag, t), (true, false));
        assert_eq!(judge(Some(1.0), Some(0.0), Unit::GoodFlag, t), (true, false), "safety.holds became false");
        // From completed to a death: worse whatever the threshold.
        let (completed, died) = (f64::from(outcome_rank("completed")), f64::from(outcome_rank("controller-proc died")));
        assert_eq!(judge(Some(completed), Some(died), Unit::Outcome, 1e9), (true, false));
        assert_eq!(judge(Some(died), Some(completed), Unit::Outcome, t), (false, true));
        assert!(outcome_rank("stopped: the pendulum fell at 1.2 s (run.stop_on_fall)") < outcome_rank("interrupted"));
    }
}
