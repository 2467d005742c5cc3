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
    write_batch(out, rows)
}

/// Writes the CSV to `path` through a temporary file and a rename, so no half-written file is
/// ever left under the final name.
pub fn write_file(path: &Path, rows: &[Row]) -> anyhow::Result<()> {
    write_lines(path, rows)
}

/// Writes a file of `L`'s lines (its header first) as [`write_file`] does.
pub fn write_lines<L: Line>(path: &Path, lines: &[L]) -> anyhow::Result<()> {
    crate::output::write(path, |out| {
        writeln!(out, "{}", L::HEADER)?;
        lines.iter().try_for_each(|line| line.write(out))
    })
}

/// A line of a CSV written by [`Stream`]: its header, and how one is written.
pub trait Line: Copy + Send + 'static {
    const HEADER: &'static str;
    /// A value to fill the batches with when they are made (their memory touched at the open).
    const FILLER: Self;
    fn write(&self, out: &mut (impl Write + ?Sized)) -> io::Result<()>;
}

impl Line for Row {
    const HEADER: &'static str = HEADER;
    const FILLER: Row = Row { t_s: f64::NAN, state: [f64::NAN; 4], force_n: f64::NAN };
    fn write(&self, out: &mut (impl Write + ?Sized)) -> io::Result<()> {
        let [y, y_dot, theta, theta_dot] = self.state;
        writeln!(out, "{},{y},{y_dot},{theta},{theta_dot},{}", self.t_s, self.force_n)
    }
}

/// A CSV written as its rows come, by a thread of its own (a disk that stalls never holds up
/// whoever pushes the rows), in batches; under its final name only once finished
/// (crate::output::Streamed). Its memory is a few batches, whatever the run's length.
pub struct Stream<L: Line = Row> {
    batch: Vec<L>,
    to_writer: Option<std::sync::mpsc::SyncSender<Vec<L>>>,
    /// Batches the writer has emptied, for reuse.
    spare: std::sync::mpsc::Receiver<Vec<L>>,
    writer: Option<std::thread::JoinHandle<anyhow::Result<()>>>,
}

/// Rows per batch, and batches queued before [`Stream::push`] waits for the writer. Every batch
/// is made, and its memory touched, when the stream opens: however far the writer falls behind,
/// its memory is the same (about 300 KiB).
const BATCH_ROWS: usize = 1024;
const BATCHES_QUEUED: usize = 4;

impl<L: Line> Stream<L> {
    /// Opens `path` (an error now, not at the end) and writes the header.
    pub fn open(path: &Path) -> anyhow::Result<Stream<L>> {
        use anyhow::Context;
        let mut out = crate::output::Streamed::open(path)?;
        writeln!(out, "{}", L::HEADER).with_context(|| format!("writing {}", out.destination().display()))?;
        let (to_writer, batches) = std::sync::mpsc::sync_channel::<Vec<L>>(BATCHES_QUEUED);
        let (give_back, spare) = std::sync::mpsc::sync_channel(BATCHES_QUEUED + 2);
        // The batches, made and touched now: one being filled, the others spare.
        let touched = || {
            let mut batch = vec![L::FILLER; BATCH_ROWS];
            batch.clear();
            batch
        };
        for _ in 0..BATCHES_QUEUED + 1 {
            let _ = give_back.send(touched());
        }
        let writer = std::thread::Builder::new()
            .name("csv writer".into())
            .spawn(move || {
                let mut failed = None;
                for mut batch in batches {
                    // After an error the rows are still taken (whoever pushes never waits on a
                    // broken disk), and the error is the result.
                    if failed.is_none()
                        && let Err(e) = write_batch(&mut out, &batch)
                    {
                        failed = Some(e);
                    }
                    batch.clear();
                    let _ = give_back.send(batch);
                }
                match failed {
                    Some(e) => Err(e).with_context(|| format!("writing {}", out.destination().display())),
                    None => out.commit(),
                }
            })
            .context("starting the CSV writer")?;
        Ok(Stream { batch: touched(), to_writer: Some(to_writer), spare, writer: Some(writer) })
    }

    pub fn push(&mut self, row: L) {
        self.batch.push(row);
        if self.batch.len() >= BATCH_ROWS {
            self.send();
        }
    }

    fn send(&mut self) {
        // A spare batch comes back once the writer has written it; none is made after the open.
        let next = self.spare.recv().unwrap_or_default();
        let full = std::mem::replace(&mut self.batch, next);
        if let Some(to_writer) = &self.to_writer {
            let _ = to_writer.send(full);
        }
    }

    /// Writes what is left and puts the file under its name.
    pub fn finish(mut self) -> anyhow::Result<()> {
        self.send();
        self.to_writer = None;
        match self.writer.take().map(std::thread::JoinHandle::join) {
            Some(Ok(result)) => result,
            Some(Err(_)) => anyhow::bail!("the CSV writer panicked"),
            None => Ok(()),
        }
    }
}

fn write_batch<L: Line>(out: &mut (impl Write + ?Sized), rows: &[L]) -> io::Result<()> {
    for r in rows {
        r.write(out)?;
    }
    Ok(())
}

/// The lines after `header` (which must come first), each with its line number (from 2).
pub fn body_lines<'a>(text: &'a str, header: &str) -> Result<impl Iterator<Item = (usize, &'a str)>, String> {
    let mut lines = text.lines();
    match lines.next() {
        Some(h) if h.trim() == header => Ok(lines.enumerate().map(|(i, line)| (i + 2, line))),
        other => Err(format!("expected header {header:?}, found {other:?}")),
    }
}

/// Reads a trajectory CSV written by [`write_rows`].
pub fn read_rows(text: &str) -> Result<Vec<Row>, String> {
    body_lines(text, HEADER)?
        .map(|(n, line)| {
            let v: Vec<f64> = line
                .split(',')
                .map(|f| f.trim().parse::<f64>().map_err(|e| format!("line {n}: {e}")))
                .collect::<Result<_, _>>()?;
            if v.len() != 6 {
                return Err(format!("line {n}: expected 6 fields, found {}", v.len()));
            }
            Ok(Row { t_s: v[0], state: [v[1], v[2], v[3], v[4]], force_n: v[5] })
        })
        .collect()
}
