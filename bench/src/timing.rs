//! The timing records of a run, beside its trajectory CSV: per sample when the plant was due and
//! woke, when the answer was sent and applied, whether the sample missed, the force applied and
//! the flags of the guard, so that a run can be checked (and replayed) from its files alone.
//!
//! `run --csv run.csv` writes `run.timing.csv`:
//! `seq,scheduled_ns,woke_ns,answer_sent_ns,applied_ns,missed,force_n,answer_force_n,force_flags,safe`,
//! times in ns from sample 0's scheduled time (empty: none), forces in N with Rust's shortest
//! round-trip formatting (read back, the same bits).

use crate::csv::Line;
use hil_core::messages::{ForceMsg, PlantRecord};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

pub const HEADER: &str =
    "seq,scheduled_ns,woke_ns,answer_sent_ns,applied_ns,missed,force_n,answer_force_n,force_flags,safe";

/// One sample's timing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimingRow {
    pub seq: u64,
    /// When the sample was due, ns from sample 0's time.
    pub scheduled_ns: i64,
    /// When the plant woke for it, ns from sample 0's time.
    pub woke_ns: i64,
    /// When its answer was sent by the controller (every answer that came, late ones included),
    /// ns from sample 0's time; None: never answered (or a board, which sends no force message).
    pub answer_sent_ns: Option<i64>,
    /// When the plant (or the drive) applied it, ns from sample 0's time; None: not applied.
    pub applied_ns: Option<i64>,
    /// The sample missed its deadline: the previous force stayed (or the actuator was off).
    pub missed: bool,
    /// The force acting from the sample on (from `applied_ns` in real time), N.
    pub force_n: f64,
    /// The force the answer asked for, N; None: no answer came.
    pub answer_force_n: Option<f64>,
    /// The guard's flags ([`hil_core::safety`]: clamped, non-finite, timed out, safe state).
    pub force_flags: u32,
    /// The plant was in the safe state.
    pub safe: bool,
}

impl TimingRow {
    /// The row of a counted record, with the answer hil-bench's tap saw for it.
    pub fn of(r: &PlantRecord, answer: Option<&ForceMsg>, start_ns: u64) -> TimingRow {
        let at = |ns: u64| (ns != 0).then(|| ns as i64 - start_ns as i64);
        let answer = answer.or((r.force.sent_ns != 0).then_some(&r.force));
        TimingRow {
            seq: r.seq,
            scheduled_ns: r.scheduled_ns as i64 - start_ns as i64,
            woke_ns: r.woke_ns as i64 - start_ns as i64,
            answer_sent_ns: answer.and_then(|f| at(f.sent_ns)),
            applied_ns: at(r.applied_ns),
            missed: r.missed != 0,
            force_n: r.force_n,
            answer_force_n: answer.map(|f| f.force_n),
            force_flags: r.force_flags,
            safe: r.safe != 0,
        }
    }
}

impl Line for TimingRow {
    const HEADER: &'static str = HEADER;
    const FILLER: TimingRow = TimingRow {
        seq: 0,
        scheduled_ns: 0,
        woke_ns: 0,
        answer_sent_ns: None,
        applied_ns: None,
        missed: false,
        force_n: f64::NAN,
        answer_force_n: None,
        force_flags: 0,
        safe: false,
    };
    fn write(&self, out: &mut (impl Write + ?Sized)) -> io::Result<()> {
        // Field by field, no String per row: the writer thread allocates nothing per sample.
        write!(out, "{},{},{},", self.seq, self.scheduled_ns, self.woke_ns)?;
        if let Some(v) = self.answer_sent_ns {
            write!(out, "{v}")?;
        }
        write!(out, ",")?;
        if let Some(v) = self.applied_ns {
            write!(out, "{v}")?;
        }
        write!(out, ",{},{},", u8::from(self.missed), self.force_n)?;
        if let Some(v) = self.answer_force_n {
            write!(out, "{v}")?;
        }
        writeln!(out, ",{},{}", self.force_flags, u8::from(self.safe))
    }
}

/// The timing file beside a trajectory CSV: `run.csv` -> `run.timing.csv` (`x` -> `x.timing.csv`);
/// none for a CSV on stdout (`-`), a device or a FIFO (written into as a stream, nothing beside).
pub fn beside(csv: &Path) -> Option<PathBuf> {
    let streamed = std::fs::metadata(csv).is_ok_and(|m| !m.is_file() && !m.is_dir());
    if csv == Path::new("-") || streamed {
        return None;
    }
    let name = csv.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
    let stem = name.strip_suffix(".csv").unwrap_or(&name);
    Some(csv.with_file_name(format!("{stem}.timing.csv")))
}

/// Where a run's timing records go: beside its CSV, or without one beside its report (`r.json`
/// -> `r.timing.csv`); none when neither is a file (stdout, a device, a FIFO).
pub fn path_for(csv: Option<&Path>, report: Option<&Path>) -> Option<PathBuf> {
    match (csv, report) {
        (Some(csv), _) => beside(csv),
        (None, Some(report)) => {
            let streamed = std::fs::metadata(report).is_ok_and(|m| !m.is_file() && !m.is_dir());
            (report != Path::new("-") && !streamed).then(|| report.with_extension("timing.csv"))
        }
        (None, None) => None,
    }
}

/// Reads a timing file written by a run.
pub fn read_rows(text: &str) -> Result<Vec<TimingRow>, String> {
    crate::csv::body_lines(text, HEADER)?.map(|(n, line)| parse_line(n, line)).collect()
}

/// One line of a timing file (`n`: its number, for the messages).
pub fn parse_line(n: usize, line: &str) -> Result<TimingRow, String> {
    let mut fields = [""; 10];
    let mut count = 0;
    for field in line.split(',') {
        if count < fields.len() {
            fields[count] = field;
        }
        count += 1;
    }
    if count != 10 {
        return Err(format!("line {n}: expected 10 fields, found {count}"));
    }
    let v = fields;
    let bad = |k: usize, field: &str, e: &dyn std::fmt::Display| format!("line {n}: {field} = {:?}: {e}", v[k]);
    let int = |k: usize, field: &str| v[k].parse::<i64>().map_err(|e| bad(k, field, &e));
    let opt = |k: usize, field: &str| (!v[k].is_empty()).then(|| int(k, field)).transpose();
    let float = |k: usize, field: &str| v[k].parse::<f64>().map_err(|e| bad(k, field, &e));
    let flag = |k: usize, field: &str| match v[k] {
        "0" => Ok(false),
        "1" => Ok(true),
        _ => Err(bad(k, field, &"0 or 1")),
    };
    Ok(TimingRow {
        seq: v[0].parse().map_err(|e| bad(0, "seq", &e))?,
        scheduled_ns: int(1, "scheduled_ns")?,
        woke_ns: int(2, "woke_ns")?,
        answer_sent_ns: opt(3, "answer_sent_ns")?,
        applied_ns: opt(4, "applied_ns")?,
        missed: flag(5, "missed")?,
        force_n: float(6, "force_n")?,
        answer_force_n: (!v[7].is_empty()).then(|| float(7, "answer_force_n")).transpose()?,
        force_flags: v[8].parse().map_err(|e| bad(8, "force_flags", &e))?,
        safe: flag(9, "safe")?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_row_reads_back_with_the_same_bits_and_the_file_goes_beside_the_csv() {
        let rows = [
            TimingRow {
                seq: 7,
                scheduled_ns: 350_000_000,
                woke_ns: 350_041_234,
                answer_sent_ns: Some(350_101_000),
                applied_ns: Some(350_112_345),
                missed: false,
                force_n: -0.1 - 0.2,
                answer_force_n: Some(1e-300),
                force_flags: 1,
                safe: false,
            },
            TimingRow {
                answer_sent_ns: None,
                applied_ns: None,
                missed: true,
                answer_force_n: None,
                safe: true,
                ..TimingRow::FILLER
            },
        ];
        let mut text = format!("{HEADER}\n").into_bytes();
        rows.iter().for_each(|r| r.write(&mut text).unwrap());
        let back = read_rows(std::str::from_utf8(&text).unwrap()).unwrap();
        assert_eq!(back[0], rows[0]);
        assert!(back[1].force_n.is_nan() && back[1].missed && back[1].safe && back[1].applied_ns.is_none());
        assert_eq!(beside(Path::new("out/run.csv")).unwrap(), Path::new("out/run.timing.csv"));
        assert_eq!(beside(Path::new("trace")).unwrap(), Path::new("trace.timing.csv"));
        assert_eq!(beside(Path::new("-")), None);
        assert_eq!(beside(Path::new("/dev/null")), None, "a device is streamed into: nothing beside it");
    }
}
