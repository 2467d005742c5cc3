//! The replay's pass over a run's files: the timing records streamed line by line through the
//! plant (with the recorded forces or a controller), each row compared with the recorded
//! trajectory's byte for byte, added to the figures and written out, in bounded memory.

use super::{DEPARTS_RAD, Departure, Divergence, Pacing, Replayer};
use anyhow::Context;
use hil_core::Config;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

/// A run ready to replay: its configuration, how its plant was paced, its records.
#[derive(Debug)]
pub struct Prepared {
    /// The run's configuration, with --controller and --set over it.
    pub config: Config,
    /// Replay with the controller (--controller, --set), not the recorded forces.
    pub with_controller: bool,
    /// The run's injected faults (their answers replace a controller's in their windows).
    pub faults: Vec<hil_core::fault::Fault>,
    /// The what-if on the recorded timing.
    pub what_if: crate::replay::WhatIf,
    pub pacing: Pacing,
    pub timing_file: PathBuf,
    /// The run's trajectory to compare with (None: the run wrote none).
    pub recorded: Option<PathBuf>,
    pub samples_recorded: u64,
    /// The run's own controller and configuration re-run (no what-if): anything but the run
    /// again is a defect of the records.
    pub own_controller: bool,
    /// What the run's report says of its samples, to hold against its records: the misses and
    /// the largest |theta| (null when it measured none).
    pub report_misses: Option<u64>,
    pub report_max_theta_rad: Option<f64>,
}

/// What a replay found.
#[derive(Debug, Default)]
pub struct Replayed {
    pub samples: u64,
    /// The first row that differs, and how many do.
    pub first: Option<Divergence>,
    pub differing: u64,
    /// Rows of the recorded trajectory (beyond the records too).
    pub recorded_rows: u64,
    /// With a controller: the first sample whose theta is more than 1 mrad from the run's.
    pub departs: Option<Departure>,
    /// The samples without an answer applied (the records' misses, or a what-if's), the first
    /// 1 000 of them.
    pub misses: u64,
    pub missed_seqs: Vec<u64>,
    /// Where a what-if's force timeout latched, s.
    pub timed_out_at_s: Option<f64>,
    /// The samples the records say missed, and the largest |theta| of the recorded trajectory:
    /// what the run's report must say too.
    pub recorded_misses: u64,
    pub recorded_max_theta_rad: f64,
}

/// Streams the records through the plant, line by line (bounded memory for a run of any length),
/// comparing each row with the recorded trajectory's, adding it to `stats` and writing it to `out`.
pub fn replay(
    prepared: &Prepared,
    mut out: Option<&mut dyn Write>,
    stats: &mut crate::trajectory::TrajectoryStats,
) -> anyhow::Result<Replayed> {
    let open = |path: &Path| -> anyhow::Result<std::io::BufReader<std::fs::File>> {
        let file = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
        Ok(std::io::BufReader::with_capacity(1 << 16, file))
    };
    // Lines as bytes, the newline left out and nothing else (a CR is part of the line: the
    // comparison is byte for byte).
    fn next_line(reader: &mut impl BufRead, line: &mut Vec<u8>, path: &Path) -> anyhow::Result<bool> {
        line.clear();
        let read = reader.read_until(b'\n', line).with_context(|| format!("reading {}", path.display()))?;
        if line.last() == Some(&b'\n') {
            line.pop();
        }
        Ok(read > 0)
    }
    let (mut timing, mut text) = (open(&prepared.timing_file)?, Vec::with_capacity(200));
    next_line(&mut timing, &mut text, &prepared.timing_file)?;
    anyhow::ensure!(
        text == crate::timing::HEADER.as_bytes(),
        "{}: not timing records (its first line is {:?})",
        prepared.timing_file.display(),
        String::from_utf8_lossy(&text)
    );
    let mut recorded = prepared.recorded.as_deref().map(|p| open(p).map(|r| (r, p))).transpose()?;
    let mut theirs = Vec::with_capacity(200);
    if let Some((reader, path)) = &mut recorded {
        next_line(reader, &mut theirs, path)?;
        anyhow::ensure!(
            theirs == crate::csv::HEADER.as_bytes(),
            "{}: not a trajectory CSV (its first line is {:?})",
            path.display(),
            String::from_utf8_lossy(&theirs)
        );
    }
    if let Some(out) = &mut out {
        writeln!(out, "{}", crate::csv::HEADER)?;
    }
    let mut replayer = Replayer::new(&prepared.config, prepared.pacing);
    let mut controller = prepared
        .with_controller
        .then(|| crate::replay::Counterfactual::new(&prepared.config, prepared.faults.clone(), prepared.what_if))
        .transpose()?;
    let mut found = Replayed::default();
    let mut line = Vec::with_capacity(160);
    let in_records = |e: String| anyhow::anyhow!("{}: {e}", prepared.timing_file.display());
    let mut n = 1;
    while next_line(&mut timing, &mut text, &prepared.timing_file)? {
        n += 1;
        let text = std::str::from_utf8(&text).map_err(|e| in_records(format!("line {n}: {e}")))?;
        let record = crate::timing::parse_line(n, text).map_err(in_records)?;
        let row = match &mut controller {
            Some(controller) => controller.sample(&mut replayer, &record),
            None => replayer.sample(&record),
        }
        .map_err(|e| in_records(format!("line {n}: {e}")))?;
        found.samples += 1;
        found.recorded_misses += u64::from(record.applied_ns.is_none());
        let missed = controller.as_ref().map_or(record.applied_ns.is_none(), |c| !c.applied);
        if missed {
            found.misses += 1;
            if found.missed_seqs.len() < 1000 {
                found.missed_seqs.push(record.seq);
            }
        }
        stats.push(&row);
        crate::replay::format_row(&row, &mut line);
        if let Some((reader, path)) = &mut recorded
            && next_line(reader, &mut theirs, path)?
        {
            found.recorded_rows += 1;
            let theirs = String::from_utf8_lossy(&theirs);
            let theta: f64 = theirs.split(',').nth(3).and_then(|v| v.parse().ok()).unwrap_or(f64::NAN);
            found.recorded_max_theta_rad = found.recorded_max_theta_rad.max(theta.abs());
            if theirs.as_bytes() != line.as_slice() {
                found.differing += 1;
                found.first.get_or_insert_with(|| Divergence::of(record.seq, &theirs, &row));
                let dtheta_rad = (row.state[2] - theta).abs();
                // (A NaN difference, a recorded value that is not a number, departs too.)
                if found.departs.is_none()
                    && dtheta_rad.partial_cmp(&DEPARTS_RAD) != Some(std::cmp::Ordering::Less)
                    && dtheta_rad != DEPARTS_RAD
                {
                    found.departs = Some(Departure { seq: record.seq, t_s: row.t_s, dtheta_rad });
                }
            }
        }
        if let Some(out) = &mut out {
            out.write_all(&line)?;
            out.write_all(b"\n")?;
        }
    }
    if let Some((reader, path)) = &mut recorded {
        while next_line(reader, &mut theirs, path)? {
            found.recorded_rows += 1;
        }
    }
    found.timed_out_at_s = controller.and_then(|c| c.timed_out_at_s);
    Ok(found)
}
