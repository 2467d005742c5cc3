//! Expectations on a report (`--expect`, a plan's `expect`): `PATH OP VALUE`, checked against the
//! report's JSON; refused before a run when the path is not in that kind of report.

use serde_json::Value;
use std::fmt;

/// One expectation, as given and as parsed.
#[derive(Clone, Debug, PartialEq)]
pub struct Expectation {
    /// The expression as given, e.g. `deadline.rate <= 1e-4`.
    pub text: String,
    path: Vec<String>,
    op: Op,
    bound: Bound,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Op {
    Le,
    Lt,
    Ge,
    Gt,
    Eq,
    Ne,
}

impl Op {
    const ALL: [(&'static str, Op); 6] =
        [("<=", Op::Le), (">=", Op::Ge), ("==", Op::Eq), ("!=", Op::Ne), ("<", Op::Lt), (">", Op::Gt)];

    fn ordering(self) -> bool {
        !matches!(self, Op::Eq | Op::Ne)
    }
}

/// The right-hand side.
#[derive(Clone, Debug, PartialEq)]
enum Bound {
    Number(f64),
    Bool(bool),
    Null,
    Text(String),
}

impl fmt::Display for Bound {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Bound::Number(x) => write!(f, "{x}"),
            Bound::Bool(b) => write!(f, "{b}"),
            Bound::Null => write!(f, "null"),
            Bound::Text(s) => write!(f, "{s:?}"),
        }
    }
}

/// What checking an expectation against a report found.
#[derive(Clone, Debug, PartialEq)]
pub struct Checked {
    pub text: String,
    pub holds: bool,
    /// The measured value as JSON text (`null` when the report has none there).
    pub measured: String,
    /// The bound as written in the expression.
    pub bound: String,
}

impl fmt::Display for Checked {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let verdict = if self.holds { "holds" } else { "VIOLATED" };
        // A null figure is one with nothing behind it (a hop with no sample, a rate with no
        // denominator) or a "never" (settling): it passes no bound, and says so.
        let why = if self.measured == "null" && !self.holds { ": nothing measured (or never)" } else { "" };
        write!(f, "{}: {verdict} (measured {}{why}, bound {})", self.text, self.measured, self.bound)
    }
}

impl std::str::FromStr for Expectation {
    type Err = String;

    /// `PATH OP VALUE`: OP one of `<= < >= > == !=`; VALUE a number, `true`, `false`, `null` or a
    /// "quoted string" (strings and booleans with `==`/`!=` only).
    fn from_str(text: &str) -> Result<Expectation, String> {
        let text = text.trim();
        let malformed = |why: &str| {
            format!(
                "--expect '{text}': {why} (the form is PATH OP VALUE, OP one of <= < >= > == !=, e.g. 'deadline.rate <= 1e-4')"
            )
        };
        let (at, symbol, op) = Op::ALL
            .iter()
            .filter_map(|&(symbol, op)| text.find(symbol).map(|at| (at, symbol, op)))
            .min_by_key(|&(at, symbol, _)| (at, std::cmp::Reverse(symbol.len())))
            .ok_or_else(|| malformed("no comparison operator"))?;
        let (path_text, value_text) = (text[..at].trim(), text[at + symbol.len()..].trim());
        if path_text.is_empty() {
            return Err(malformed("no path before the operator"));
        }
        if value_text.is_empty() {
            return Err(malformed("no value after the operator"));
        }
        if let Some(before) = path_text.chars().last().filter(|c| "=<>!".contains(*c)) {
            return Err(malformed(&format!("'{before}{symbol}' is not an operator")));
        }
        if value_text.starts_with(['=', '<', '>', '!']) {
            return Err(malformed(&format!("'{symbol}{}' is not an operator", &value_text[..1])));
        }
        let bound = match value_text {
            "true" => Bound::Bool(true),
            "false" => Bound::Bool(false),
            "null" => Bound::Null,
            quoted if quoted.len() >= 2 && quoted.starts_with('"') && quoted.ends_with('"') => {
                Bound::Text(quoted[1..quoted.len() - 1].to_string())
            }
            number => match number.parse::<f64>() {
                Ok(x) if x.is_finite() => Bound::Number(x),
                _ => return Err(malformed(&format!("'{number}' is not a number, true, false, null or a \"string\""))),
            },
        };
        if op.ordering() && !matches!(bound, Bound::Number(_)) {
            return Err(malformed(&format!("'{symbol}' compares numbers, and {bound} is not one")));
        }
        let path = split_path(path_text).map_err(|why| malformed(&why))?;
        Ok(Expectation { text: format!("{} {symbol} {bound}", path_text), path, op, bound })
    }
}

/// `a.b."c.d".e` into its segments.
fn split_path(text: &str) -> Result<Vec<String>, String> {
    let mut segments = Vec::new();
    let mut current = String::new();
    let mut quoted = false;
    for c in text.chars() {
        match c {
            '"' => quoted = !quoted,
            '.' if !quoted => segments.push(std::mem::take(&mut current)),
            c if c.is_whitespace() && !quoted => return Err(format!("the path '{text}' has a space in it")),
            c => current.push(c),
        }
    }
    if quoted {
        return Err(format!("the path '{text}' has an unclosed quote"));
    }
    segments.push(current);
    if segments.iter().any(String::is_empty) {
        return Err(format!("the path '{text}' has an empty part"));
    }
    Ok(segments)
}

/// The value at `path`: objects by key; arrays by index, or by the `name` (else `spec`) of
/// their objects.
fn lookup<'a>(mut value: &'a Value, path: &[String]) -> Option<&'a Value> {
    for segment in path {
        value = match value {
            Value::Object(map) => map.get(segment)?,
            Value::Array(items) => match segment.parse::<usize>() {
                Ok(index) => items.get(index)?,
                Err(_) => items
                    .iter()
                    .find(|item| item_name(item) == Some(segment.as_str()))
                    .or_else(|| items.iter().find(|item| same_fault(item, segment)))?,
            },
            _ => return None,
        };
    }
    Some(value)
}

/// The value at a dotted path as `--expect` spells it (see [`lookup`]); None when it is not there
/// or the path is malformed.
pub(crate) fn lookup_dotted<'a>(value: &'a Value, path: &str) -> Option<&'a Value> {
    lookup(value, &split_path(path).ok()?)
}

/// A fault found as the user typed it: `delay:controller=2ms@1s..3s` is the report's
/// `delay:controller=0.002s@1s..3s`, `force:controller=NaN@2s` its `nan:controller@2s..`: both
/// parse to the same fault (compared in canonical form, where NaN equals NaN).
fn same_fault(item: &Value, segment: &str) -> bool {
    let canonical = |text: &str| text.parse::<hil_core::fault::Fault>().ok().map(|f| f.to_string());
    match (item.get("spec").and_then(Value::as_str).and_then(canonical), canonical(segment)) {
        (Some(a), Some(b)) => a == b,
        _ => false,
    }
}

fn item_name(item: &Value) -> Option<&str> {
    item.get("name").or_else(|| item.get("spec")).and_then(Value::as_str)
}

/// Every path to a scalar in `value`, as an expectation would spell it.
pub fn leaf_paths(value: &Value) -> Vec<String> {
    fn walk(value: &Value, prefix: &str, out: &mut Vec<String>) {
        let join = |segment: &str| {
            let segment =
                if segment.contains(['.', ' ', '"']) { format!("\"{segment}\"") } else { segment.to_string() };
            if prefix.is_empty() { segment } else { format!("{prefix}.{segment}") }
        };
        match value {
            Value::Object(map) => map.iter().for_each(|(key, v)| walk(v, &join(key), out)),
            Value::Array(items) => {
                for (index, item) in items.iter().enumerate() {
                    let segment = item_name(item).map_or_else(|| index.to_string(), str::to_string);
                    walk(item, &join(&segment), out);
                }
            }
            _ => out.push(prefix.to_string()),
        }
    }
    let mut out = Vec::new();
    walk(value, "", &mut out);
    out
}

impl Expectation {
    /// Refuses an expectation whose path is not a scalar of `skeleton` (a report of the same kind
    /// as the one it will be checked against, its figures zero), or whose value cannot be compared
    /// with what is there; the error lists the nearest paths that are.
    pub fn validate(&self, skeleton: &Value, what: &str) -> Result<(), String> {
        let path = self.path.join(".");
        match lookup(skeleton, &self.path) {
            None => {
                Err(format!("--expect '{}': {what} has no {path}; nearest: {}", self.text, nearest(skeleton, &path)))
            }
            Some(Value::Object(_) | Value::Array(_)) => Err(format!(
                "--expect '{}': {path} is a table, not a value; inside it: {}",
                self.text,
                nearest(skeleton, &format!("{path}."))
            )),
            Some(Value::Null) => Ok(()),
            Some(found) => match (&self.bound, found) {
                (Bound::Null, _)
                | (Bound::Number(_), Value::Number(_))
                | (Bound::Bool(_), Value::Bool(_))
                | (Bound::Text(_), Value::String(_)) => Ok(()),
                (bound, found) => {
                    Err(format!("--expect '{}': {path} is {}, and {bound} is not", self.text, kind_of(found)))
                }
            },
        }
    }

    /// Checks the expectation against a finished report.
    pub fn check(&self, report: &Value) -> Checked {
        let found = lookup(report, &self.path);
        let measured = found.map_or_else(|| "absent".to_string(), Value::to_string);
        let holds = found.is_some_and(|v| self.holds_for(v));
        Checked { text: self.text.clone(), holds, measured, bound: self.bound.to_string() }
    }

    fn holds_for(&self, value: &Value) -> bool {
        let equal = match (&self.bound, value) {
            (Bound::Null, v) => v.is_null(),
            (Bound::Bool(b), Value::Bool(v)) => b == v,
            (Bound::Text(s), Value::String(v)) => s == v,
            (Bound::Number(x), Value::Number(v)) => {
                let v = v.as_f64().unwrap_or(f64::NAN);
                return match self.op {
                    Op::Le => v <= *x,
                    Op::Lt => v < *x,
                    Op::Ge => v >= *x,
                    Op::Gt => v > *x,
                    Op::Eq => v == *x,
                    Op::Ne => v != *x,
                };
            }
            // A null (never settled, never timed out) satisfies no ordering; different kinds
            // are unequal.
            _ => false,
        };
        match self.op {
            Op::Eq => equal,
            Op::Ne => !equal,
            _ => false,
        }
    }
}

fn kind_of(value: &Value) -> &'static str {
    match value {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "a list",
        Value::Object(_) => "a table",
    }
}

/// The five paths of `skeleton` nearest to `path` (those under the longest prefix it shares with
/// them first, then by edit distance).
fn nearest(skeleton: &Value, path: &str) -> String {
    let mut paths = leaf_paths(skeleton);
    let shared = |p: &str| p.chars().zip(path.chars()).take_while(|(a, b)| a == b).count();
    paths.sort_by_key(|p| {
        (std::cmp::Reverse(shared(p).min(path.rfind('.').map_or(0, |i| i + 1))), edit_distance(p, path))
    });
    paths.truncate(5);
    paths.join(", ")
}

/// Levenshtein distance in characters.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let substitute = diagonal + usize::from(ca != *cb);
            diagonal = row[j + 1];
            row[j + 1] = substitute.min(row[j] + 1).min(row[j + 1] + 1);
        }
    }
    row[b.len()]
}

/// Checks every expectation against a finished report.
pub fn check_all(expectations: &[Expectation], report: &Value) -> Vec<Checked> {
    expectations.iter().map(|e| e.check(report)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn report() -> Value {
        json!({
            "deadline": { "misses": 3, "rate": 1.5e-4 },
            "metrics": { "settling_s": null, "fell": false },
            "hops": [ { "name": "solve", "p99_us": 12.5 }, { "name": "state_publish", "p99_us": 4.0 } ],
            "faults": [ { "spec": "stall:controller@1.5s+300ms", "made_zero": 0 } ],
            "outcome": "completed",
        })
    }

    fn holds(text: &str) -> bool {
        text.parse::<Expectation>().unwrap().check(&report()).holds
    }

    #[test]
    fn each_operator_compares_as_written() {
        assert!(holds("deadline.misses <= 3") && !holds("deadline.misses < 3"));
        assert!(holds("deadline.misses >= 3") && !holds("deadline.misses > 3"));
        assert!(holds("deadline.misses == 3") && !holds("deadline.misses != 3"));
        assert!(holds("deadline.rate<1e-3") && !holds("deadline.rate <= 1e-4"));
        assert!(holds("hops.solve.p99_us < 13") && !holds("hops.state_publish.p99_us > 4"));
        assert!(holds("hops.1.p99_us == 4"));
        assert!(holds("metrics.fell == false") && !holds("metrics.fell != false"));
        assert!(holds("outcome == \"completed\"") && !holds("outcome != \"completed\""));
        assert!(holds("faults.\"stall:controller@1.5s+300ms\".made_zero == 0"));
    }

    #[test]
    fn a_null_satisfies_no_bound_but_equals_null() {
        assert!(!holds("metrics.settling_s <= 5") && !holds("metrics.settling_s > 5"));
        assert!(holds("metrics.settling_s == null") && !holds("metrics.settling_s != null"));
        assert!(holds("deadline.rate != null"));
        let checked = "metrics.settling_s <= 5".parse::<Expectation>().unwrap().check(&report());
        assert_eq!((checked.measured.as_str(), checked.bound.as_str()), ("null", "5"));
    }

    #[test]
    fn malformed_expressions_are_refused_with_the_reason() {
        for (text, why) in [
            ("deadline.rate", "no comparison operator"),
            ("<= 3", "no path"),
            ("deadline.rate <=", "no value"),
            ("deadline.rate =< 3", "'=<' is not an operator"),
            ("deadline.rate <== 3", "'<=='"),
            ("deadline.rate <= fast", "'fast' is not a number"),
            ("metrics.fell < true", "compares numbers"),
            ("deadline..rate < 1", "empty part"),
            ("deadline rate < 1", "space"),
        ] {
            let error = text.parse::<Expectation>().unwrap_err();
            assert!(error.contains(why), "{text}: {error}");
        }
    }

    #[test]
    fn a_path_not_in_the_report_is_refused_naming_the_nearest() {
        let skeleton = report();
        let refuse =
            |text: &str| text.parse::<Expectation>().unwrap().validate(&skeleton, "a run's report").unwrap_err();
        let e = refuse("deadline.rat <= 1");
        assert!(e.contains("has no deadline.rat") && e.contains("nearest: deadline.rate"), "{e}");
        let e = refuse("hops.solve.p999 <= 1");
        assert!(e.contains("nearest: hops.solve.p99_us"), "{e}");
        assert!(refuse("deadline <= 1").contains("is a table"));
        assert!(refuse("outcome <= 1").contains("is a string"));
        assert!(refuse("deadline.misses == true").contains("is a number"));
        for ok in ["metrics.settling_s <= 5", "metrics.settling_s == null", "hops.solve.p99_us < 1", "outcome == \"x\""]
        {
            assert_eq!(ok.parse::<Expectation>().unwrap().validate(&skeleton, "a report"), Ok(()), "{ok}");
        }
    }

    #[test]
    fn leaf_paths_name_list_items_and_quote_dotted_names() {
        let paths = leaf_paths(&report());
        assert!(paths.contains(&"hops.solve.p99_us".to_string()));
        assert!(paths.contains(&"faults.\"stall:controller@1.5s+300ms\".made_zero".to_string()), "{paths:?}");
        for path in &paths {
            let e: Expectation = format!("{path} != null").parse().unwrap();
            assert_eq!(e.validate(&report(), "r"), Ok(()), "{path}");
        }
        assert_eq!(edit_distance("kitten", "sitting"), 3);
    }

    #[test]
    fn a_fault_is_found_as_typed_and_in_the_report_s_form() {
        let report = json!({ "faults": [
            { "spec": "delay:controller=0.002s@1s..3s", "misses": 0 },
            { "spec": "force:controller=NaN@2s..2.5s", "made_zero": 10 },
        ] });
        let check = |text: &str| text.parse::<Expectation>().unwrap().check(&report).holds;
        assert!(check(r#"faults."delay:controller=2ms@1s..3s".misses == 0"#), "as typed");
        assert!(check(r#"faults."delay:controller=0.002s@1s..3s".misses == 0"#), "as the report writes it");
        assert!(check(r#"faults."nan:controller@2s..2.5s".made_zero == 10"#), "nan: is a force of NaN");
        assert!(!check(r#"faults."delay:controller=3ms@1s..3s".misses == 0"#), "another fault is not found");
    }
}
