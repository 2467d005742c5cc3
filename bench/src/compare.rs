//! `hil-bench compare`: two reports (or two `hil-bench test` folders, case by case) side by side,
//! each figure's change, and which grew beyond the threshold.

use anyhow::{Context, Result, bail};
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
}

/// Both sides' reports, paired: by case for two `test` folders.
fn pairs(base: &Path, new: &Path) -> Result<Vec<(String, Value, Value)>> {
    match (base.is_dir(), new.is_dir()) {
        (false, false) => Ok(vec![(String::new(), read(base)?, read(new)?)]),
        (true, true) => {
            let cases = |dir: &Path| -> Result<Vec<String>> {
                let mut names: Vec<String> = std::fs::read_dir(dir)
                    .with_context(|| format!("reading {}", dir.display()))?
                    .filter_map(|e| e.ok())
                    .filter(|e| e.path().join("report.json").is_file())
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .collect();
                names.sort();
                Ok(names)
            };
            let (in_base, in_new) = (cases(base)?, cases(new)?);
            if in_base.is_empty() {
                bail!("{}: no case folder with a report.json (is it a `hil-bench test` output?)", base.display());
            }
            let mut out = Vec::new();
            for case in &in_base {
                if in_new.contains(case) {
                    let (b, n) =
                        (read(&base.join(case).join("report.json"))?, read(&new.join(case).join("report.json"))?);
                    out.push((case.clone(), b, n));
                } else {
                    eprintln!("hil-bench compare: case {case} is only in {}", base.display());
                }
            }
            for case in in_new.iter().filter(|c| !in_base.contains(c)) {
                eprintln!("hil-bench compare: case {case} is only in {}", new.display());
            }
            Ok(out)
        }
        _ => bail!("compare takes two report files or two `hil-bench test` folders, not one of each"),
    }
}

fn read(path: &Path) -> Result<Value> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{} is not a JSON report", path.display()))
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
    out.push(("deadline.misses".into(), Unit::Count));
    out.push(("deadline.rate".into(), Unit::Ratio));
    for process in named("processes") {
        out.push((format!("processes.{process}.cpu_percent"), Unit::CpuPercent));
    }
    let dt_s = report["config"]["mpc"]["dt_s"].as_f64().unwrap_or(0.0);
    for (metric, unit) in [
        ("settling_s", Unit::Floor(dt_s)),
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
    out.retain(|(path, _)| crate::expect::lookup_dotted(report, path).is_some());
    out
}

fn number(value: Option<&Value>) -> Option<f64> {
    match value? {
        Value::Bool(b) => Some(f64::from(u8::from(*b))),
        v => v.as_f64(),
    }
}

/// Whether `new` is worse (or better) than `base` beyond `threshold` (a fraction) and the unit's
/// floor. A missing value (never settled) is the worst.
fn judge(base: Option<f64>, new: Option<f64>, unit: Unit, threshold: f64) -> (bool, bool) {
    let (b, n) = match (base, new) {
        (Some(b), Some(n)) => (b, n),
        (Some(_), None) => return (true, false),
        (None, Some(_)) => return (false, true),
        (None, None) => return (false, false),
    };
    let floor = match unit {
        Unit::Micros => 1.0,
        Unit::Count => 1.0,
        Unit::CpuPercent => 1.0,
        Unit::Ratio => 0.0,
        Unit::Floor(f) => f,
        Unit::Flag => return (n > b, n < b),
    };
    let beyond = |from: f64, to: f64| to - from > threshold * from.abs() && to - from >= floor && to > from;
    (beyond(b, n), beyond(n, b))
}

/// Every row of the comparison.
pub fn compare(base: &Path, new: &Path, threshold_percent: f64) -> Result<Vec<Row>> {
    let threshold = threshold_percent / 100.0;
    let mut rows = Vec::new();
    for (case, b, n) in pairs(base, new)? {
        let mut paths = figures(&b);
        for extra in figures(&n) {
            if !paths.iter().any(|(p, _)| p == &extra.0) {
                paths.push(extra);
            }
        }
        for (path, unit) in paths {
            let (base, new) =
                (number(crate::expect::lookup_dotted(&b, &path)), number(crate::expect::lookup_dotted(&n, &path)));
            let (worse, better) = judge(base, new, unit, threshold);
            let change = base.zip(new).map(|(b, n)| n - b);
            let change_percent = base.zip(new).filter(|(b, _)| *b != 0.0).map(|(b, n)| 100.0 * (n - b) / b.abs());
            rows.push(Row { case: case.clone(), path, base, new, change, change_percent, worse, better });
        }
    }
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
        let mark = if r.worse {
            "**WORSE**"
        } else if r.better {
            "better"
        } else {
            ""
        };
        s.push_str(&format!(
            "| {} | {} | {} | {} | {change} | {mark} |\n",
            r.case,
            r.path,
            value(r.base),
            value(r.new)
        ));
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
        assert_eq!(judge(Some(2.0), None, Unit::Floor(0.05), t), (true, false));
        assert_eq!(judge(None, Some(2.0), Unit::Floor(0.05), t), (false, true));
        assert_eq!(judge(Some(0.0), Some(1.0), Unit::Flag, t), (true, false));
    }
}
