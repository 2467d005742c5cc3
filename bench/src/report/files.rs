//! The report's files: the JSON written whole (through a temporary name) or not at all, and
//! where its .hlog files go (crate::report::HopSet writes them as the run goes).

use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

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

/// Where a report's .hlog files go: `<stem>.<hop>.hlog` beside its file (a link's target); a
/// report to a pipe or stdout has none.
pub fn hlog_stem(report_path: &Path) -> Result<Option<PathBuf>> {
    let stem = crate::output::target(report_path)?.file().map(|f| f.with_extension(""));
    if stem.is_none() {
        eprintln!("hil-bench: {} is not a file: no .hlog files beside it", report_path.display());
    }
    Ok(stem)
}
