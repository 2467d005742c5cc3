//! Built without the `viewer` feature (no Rerun SDK): the same API, and opening a recording says
//! how to build hil-bench with Rerun. A `Recorder` cannot exist, so its methods never run.

use crate::{CartPole, Quantiles, Sample, Sink, SinkSummary, Trace};
use anyhow::{Result, bail};

/// One recording, open on its sinks (never, in this build).
pub struct Recorder {
    never: std::convert::Infallible,
}

impl Recorder {
    /// Refuses: this build has no Rerun SDK.
    pub fn open(_name: &str, sinks: &[Sink]) -> Result<Recorder> {
        let sink = sinks.first().map_or_else(String::new, |s| format!(" {s}"));
        bail!(
            "--rerun{sink}: this hil-bench was built without Rerun; build it with \
             `cargo build --release -p bench --features rerun` (about 10 minutes the first time)"
        )
    }

    pub fn layout(&self, _prefix: &str, _settled_s: (f64, f64), _live: bool) {
        match self.never {}
    }

    pub fn trace(&self, _prefix: &str, _trace: Trace, _geometry: CartPole) {
        match self.never {}
    }

    pub fn geometry(&self, _geometry: CartPole) {
        match self.never {}
    }

    pub fn offer(&self, _sample: &Sample, _geometry: CartPole) {
        match self.never {}
    }

    pub fn histograms(&self, _curves: Vec<Quantiles>) {
        match self.never {}
    }

    pub fn finish(self) -> Vec<SinkSummary> {
        match self.never {}
    }
}
