//! The report's files: the JSON, one HdrHistogram interval log per hop, each written whole
//! (through a temporary name) or not at all.

use super::Hop;
use anyhow::{Context, Result};
use hdrhistogram::Histogram;
use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use hdrhistogram::serialization::{Deserializer, V2DeflateSerializer};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Writes `path` whole or not at all (a file through a temporary name and a rename; a FIFO, a
/// device or `-` straight into: crate::output).
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    crate::output::write(path, |out| out.write_all(bytes))
}

/// Puts the finished folder `partial` in `out`'s place, so that `out` is never half written: the
/// old one is moved aside first, and removed once the new one is in.
pub fn replace_dir(partial: &Path, out: &Path) -> Result<()> {
    if out.exists() {
        let old = PathBuf::from(format!("{}.old-{}", out.display(), std::process::id()));
        std::fs::rename(out, &old).with_context(|| format!("moving the old {} aside", out.display()))?;
        std::fs::rename(partial, out).with_context(|| format!("renaming to {}", out.display()))?;
        let _ = std::fs::remove_dir_all(&old);
    } else {
        std::fs::rename(partial, out).with_context(|| format!("renaming to {}", out.display()))?;
    }
    Ok(())
}

/// The JSON report (a run's, or `sim`'s).
pub fn write_json(path: &Path, report: &impl serde::Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(report).context("serializing the report")?;
    write_atomically(path, text.as_bytes())
}

/// One HdrHistogram interval log per hop, `<stem>.<hop>.hlog` beside `report_path`: one
/// interval per run.hlog_interval_s (1 s by default) from sample 0, each stamped with its start
/// and length, so that a log reader shows latency over time; returns the paths written.
pub fn write_hlogs(report_path: &Path, hops: &mut [Hop]) -> Result<Vec<PathBuf>> {
    // Beside the report's file (a link's target); a report to a pipe or stdout has none.
    let Some(stem) = crate::output::target(report_path)?.file().map(|f| f.with_extension("")) else {
        eprintln!("hil-bench: {} is not a file: no .hlog files beside it", report_path.display());
        return Ok(Vec::new());
    };
    let mut written = Vec::new();
    for hop in hops {
        let path = PathBuf::from(format!("{}.{}.hlog", stem.display(), hop.name));
        let mut bytes = Vec::new();
        {
            // Compressed V2: what HdrHistogram's own log readers (Java, Python, Go) expect.
            let mut serializer = V2DeflateSerializer::new();
            let mut writer = IntervalLogWriterBuilder::new()
                .add_comment(&format!("pendulum-hil hop {}: {} (values in ns)", hop.name, hop.description))
                // The log starts at sample 0, on the wall clock (the intervals count from there).
                .with_start_time(
                    std::time::SystemTime::now()
                        - Duration::from_nanos(
                            hil_core::rt::now_ns().saturating_sub(hop.intervals.clock.start_ns.max(1)),
                        ),
                )
                .begin_log_with(&mut bytes, &mut serializer)
                .context("starting an interval log")?;
            let interval_ns = hop.intervals.clock.interval_ns;
            let mut deserializer = Deserializer::new();
            for (index, compressed) in hop.intervals.finish() {
                let histogram: Histogram<u64> = deserializer
                    .deserialize(&mut compressed.as_slice())
                    .map_err(|e| anyhow::anyhow!("reading back an interval: {e:?}"))?;
                writer
                    .write_histogram(
                        &histogram,
                        Duration::from_nanos(index * interval_ns),
                        Duration::from_nanos(interval_ns),
                        Tag::new(hop.name),
                    )
                    .map_err(|e| anyhow::anyhow!("writing the interval log: {e:?}"))?;
            }
        }
        write_atomically(&path, &bytes)?;
        written.push(path);
    }
    Ok(written)
}
