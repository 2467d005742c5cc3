//! Traces of hil-bench's runs in Rerun: a recording stream to a viewer (spawned or connected)
//! and/or an .rrd file, the entities and timelines it logs, and a layout that shows them.
//!
//! The only crate that links Rerun: the plant and the controller never do, and `sim`,
//! `reproduce` and `run` hand it plain columns and samples.

use anyhow::{Context, Result, bail};
use rerun::RecordingStream;
use std::path::PathBuf;

pub mod blueprint;
pub mod live;
mod trace;

pub use trace::{CartPole, SIM_TIME, Sample, Trace, WALL_TIME, log_sample, log_static, log_trace};

/// The Rerun version this crate is built against (what `pip install rerun-sdk==` must match).
pub const RERUN_VERSION: &str = "0.36.3";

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
            Some(("connect", url)) if !url.is_empty() => Ok(Sink::Connect(url.into())),
            Some(("save", file)) if !file.is_empty() => Ok(Sink::Save(file.into())),
            _ => Err(format!("{text:?}: expected spawn, connect, connect=URL or save=FILE.rrd")),
        }
    }
}

/// One recording, open on its sinks.
pub struct Recorder {
    stream: RecordingStream,
}

impl Recorder {
    /// Opens a recording named `name` (the viewer's recording list) on `sinks`.
    pub fn open(name: &str, sinks: &[Sink]) -> Result<Recorder> {
        let builder = rerun::RecordingStreamBuilder::new("pendulum-hil").recording_name(name);
        let spawn = sinks.contains(&Sink::Spawn);
        if spawn && which_rerun().is_none() {
            bail!(
                "--rerun spawn needs the Rerun viewer on PATH: pip install rerun-sdk=={RERUN_VERSION} \
                 (or cargo install rerun-cli --version {RERUN_VERSION} --locked)"
            );
        }
        let mut outputs: Vec<Box<dyn rerun::sink::LogSink>> = Vec::new();
        for sink in sinks {
            match sink {
                Sink::Spawn => {
                    rerun::spawn(&rerun::SpawnOptions::default()).context("starting the Rerun viewer")?;
                    outputs.push(Box::new(rerun::sink::GrpcSink::new(DEFAULT_URL.parse().context("the viewer's URL")?)));
                }
                Sink::Connect(url) => {
                    let uri = url.parse().with_context(|| format!("--rerun connect={url}: not a Rerun URL"))?;
                    outputs.push(Box::new(rerun::sink::GrpcSink::new(uri)));
                }
                Sink::Save(path) => {
                    let file = rerun::sink::FileSink::new(path).with_context(|| format!("opening {}", path.display()))?;
                    outputs.push(Box::new(file));
                }
            }
        }
        let stream = builder.set_sinks(outputs).context("opening the recording")?;
        Ok(Recorder { stream })
    }

    pub fn stream(&self) -> &RecordingStream {
        &self.stream
    }

    /// Sends everything buffered (waits for the file to be written).
    pub fn finish(self) -> Result<()> {
        self.stream.flush_blocking().map_err(|e| anyhow::anyhow!("flushing the recording: {e}"))
    }
}

fn which_rerun() -> Option<PathBuf> {
    std::env::var_os("PATH")?
        .to_string_lossy()
        .split(':')
        .map(|dir| PathBuf::from(dir).join("rerun"))
        .find(|p| p.is_file())
}
