//! Traces of hil-bench's runs in Rerun: a recording stream to a viewer (spawned or connected)
//! and/or an .rrd file, the entities and timelines it logs, and a layout that shows them.
//!
//! The only crate that links Rerun: the plant and the controller never do, and `sim`,
//! `reproduce` and `run` hand it plain columns and samples. Each sink is fed by a thread of its
//! own through a bounded queue, so a viewer that stalls costs the caller nothing: what does not
//! fit is dropped and counted. A file's queue is waited for instead, so the file beside it is
//! written whole however slow the machine.

use std::path::PathBuf;
use std::time::Duration;

#[cfg(feature = "viewer")]
mod blueprint;
mod histograms;
mod trace;
#[cfg(feature = "viewer")]
mod viewer;
#[cfg(not(feature = "viewer"))]
mod without_viewer;

#[cfg(feature = "viewer")]
pub use viewer::Recorder;
#[cfg(not(feature = "viewer"))]
pub use without_viewer::Recorder;

pub use histograms::{QUANTILE_TIME, Quantiles, curve_ppm};
pub use trace::{CartPole, Latencies, SIM_TIME, Sample, Trace, WALL_TIME};

/// The Rerun version this crate is built against (what `pip install rerun-sdk==` must match).
pub const RERUN_VERSION: &str = "0.36.3";

/// Jobs waiting for a sink's thread before new ones are dropped (about 50 s of a 20 Hz run).
pub const QUEUE_JOBS: usize = 1024;

/// Memory the SDK may hold for a viewer that falls behind before our queue fills and drops.
pub const VIEWER_BUFFER_BYTES: u64 = 4 << 20;

/// How long `finish` waits for a viewer that makes no progress before it gives up on it.
pub const STALL_TIMEOUT: Duration = Duration::from_secs(2);

/// Where a recording goes (`--rerun`, repeatable: `save` and `connect` may be combined).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Sink {
    /// Start a viewer (the `rerun` executable on PATH) and stream to it.
    Spawn,
    /// Stream to a running viewer at this gRPC URL (default: the local viewer's).
    Connect(String),
    /// Write an .rrd file.
    Save(PathBuf),
}

/// The local viewer's default address.
pub const DEFAULT_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

impl std::str::FromStr for Sink {
    type Err = String;

    fn from_str(text: &str) -> Result<Sink, String> {
        match text.split_once('=') {
            None if text == "spawn" => Ok(Sink::Spawn),
            None if text == "connect" => Ok(Sink::Connect(DEFAULT_URL.into())),
            Some(("connect", url)) if url.starts_with("rerun") && url.contains("://") => Ok(Sink::Connect(url.into())),
            Some(("save", file)) if !file.is_empty() => Ok(Sink::Save(file.into())),
            _ => Err(format!(
                "{text:?}: expected spawn, connect, connect=URL (rerun+http://HOST:PORT/proxy) or save=FILE.rrd"
            )),
        }
    }
}

impl std::fmt::Display for Sink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Sink::Spawn => write!(f, "spawn"),
            Sink::Connect(url) => write!(f, "connect={url}"),
            Sink::Save(path) => write!(f, "save={}", path.display()),
        }
    }
}

/// What one sink received (the report's `rerun` entries).
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct SinkSummary {
    /// The sink, as given on the command line.
    pub sink: String,
    /// Live samples logged.
    pub logged: u64,
    /// Live samples dropped because the sink's queue was full (the viewer fell behind).
    pub dropped: u64,
    /// Jobs queued but never sent: the viewer stopped taking data and `finish` gave up on it.
    pub unsent: u64,
    /// Everything queued reached the sink.
    pub complete: bool,
    /// The first error the sink met.
    pub error: Option<String>,
}
