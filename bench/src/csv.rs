//! The trajectory CSV of DESIGN.md: `t,y,y_dot,theta,theta_dot,u`, one row per control sample.
//!
//! Numbers are written with Rust's shortest round-trip formatting, so a CSV read back gives the
//! same bits, and two programs that computed the same values write the same bytes.

use std::io::{self, Write};
use std::path::Path;

pub const HEADER: &str = "t,y,y_dot,theta,theta_dot,u";

/// One control sample: t = k dt_s, the state sampled at t, the force applied from t on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Row {
    pub t_s: f64,
    pub state: [f64; 4],
    pub force_n: f64,
}

pub fn write_rows(out: &mut (impl Write + ?Sized), rows: &[Row]) -> io::Result<()> {
    writeln!(out, "{HEADER}")?;
    for r in rows {
        let [y, y_dot, theta, theta_dot] = r.state;
        writeln!(out, "{},{y},{y_dot},{theta},{theta_dot},{}", r.t_s, r.force_n)?;
    }
    Ok(())
}

/// Writes the CSV to `path` through a temporary file and a rename, so no half-written file is
/// ever left under the final name.
pub fn write_file(path: &Path, rows: &[Row]) -> anyhow::Result<()> {
    crate::output::write(path, |out| write_rows(out, rows))
}

/// Reads a trajectory CSV written by [`write_rows`].
pub fn read_rows(text: &str) -> Result<Vec<Row>, String> {
    let mut lines = text.lines();
    match lines.next() {
        Some(h) if h.trim() == HEADER => {}
        other => return Err(format!("expected header {HEADER:?}, found {other:?}")),
    }
    lines
        .enumerate()
        .map(|(i, line)| {
            let v: Vec<f64> = line
                .split(',')
                .map(|f| f.trim().parse::<f64>().map_err(|e| format!("line {}: {e}", i + 2)))
                .collect::<Result<_, _>>()?;
            if v.len() != 6 {
                return Err(format!("line {}: expected 6 fields, found {}", i + 2, v.len()));
            }
            Ok(Row { t_s: v[0], state: [v[1], v[2], v[3], v[4]], force_n: v[5] })
        })
        .collect()
}
