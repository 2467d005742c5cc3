//! What `sim`, `reproduce` and `run` hand the Rerun recorder: their trajectories as columns,
//! their live samples, and the geometry to draw.

use crate::csv::Row;
use crate::sim::{SampleInfo, SimOutcome};
use hil_core::Config;
use hil_core::messages::PlantRecord;
use recorder::{CartPole, Sample, Trace};

/// The cart-pole of `config`, for drawing.
pub fn geometry(config: &Config) -> CartPole {
    CartPole { pole_length_m: 2.0 * config.plant.half_length_m, rail_half_m: (config.mpc.y_max_m * 1.5).max(0.5) }
}

/// A simulation as columns (commanded and applied force are the same in `sim`).
pub fn trace_of_sim(outcome: &SimOutcome) -> Trace {
    let mut trace = Trace::default();
    for (row, info) in outcome.rows.iter().zip(&outcome.samples) {
        push_sample(&mut trace, row, info);
    }
    without_empty_solves(trace)
}

fn push_sample(trace: &mut Trace, row: &Row, info: &SampleInfo) {
    trace.t_s.push(row.t_s);
    trace.state.push(row.state);
    trace.u_n.push(row.force_n);
    trace.u_applied_n.push(row.force_n);
    trace.friction_n.push([info.friction.coulomb_n, info.friction.viscous_n, info.friction.normal_n]);
    if crate::sim::computed(info) {
        trace.solve_us.push(info.solve_ns as f64 / 1e3);
        trace.path.push(f64::from(info.path));
        trace.iterations.push(f64::from(info.iterations));
    }
}

/// Without a controller there are no solve columns at all (not a column of zeros).
fn without_empty_solves(mut trace: Trace) -> Trace {
    if trace.solve_us.len() != trace.t_s.len() {
        trace.solve_us.clear();
        trace.path.clear();
        trace.iterations.clear();
    }
    trace
}

/// A simulation's trace sent as it is computed, a chunk of columns at a time (a simulation of
/// any length in bounded memory; the recorder's queue waits for a file).
pub struct SimTrace {
    recorder: recorder::Recorder,
    geometry: CartPole,
    chunk: Trace,
}

/// Samples per chunk.
const CHUNK_SAMPLES: usize = 10_000;

impl SimTrace {
    pub fn new(recorder: recorder::Recorder, config: &Config) -> SimTrace {
        SimTrace { recorder, geometry: geometry(config), chunk: Trace::default() }
    }

    pub fn push(&mut self, row: &Row, info: &SampleInfo) {
        push_sample(&mut self.chunk, row, info);
        if self.chunk.t_s.len() >= CHUNK_SAMPLES {
            self.send();
        }
    }

    fn send(&mut self) {
        let chunk = without_empty_solves(std::mem::take(&mut self.chunk));
        if !chunk.t_s.is_empty() {
            self.recorder.trace("", chunk, self.geometry);
        }
    }

    /// Sends the last chunk and closes the recording (crate::traces::finish_batch).
    pub fn finish(mut self) -> anyhow::Result<()> {
        self.send();
        finish_batch(self.recorder)
    }
}

/// The settled part of a run to zoom into: the paper's 6-10 s for its 10 s runs, the last 40 %
/// of any other.
pub fn settled_window_s(config: &Config) -> (f64, f64) {
    let duration_s = config.samples() as f64 * config.mpc.dt_s;
    (0.6 * duration_s, duration_s)
}

/// One plant record as a live sample; `epoch_offset_ns` turns CLOCK_MONOTONIC into wall time.
pub fn live_sample(record: &PlantRecord, config: &Config, epoch_offset_ns: i64) -> Sample {
    let answered = record.missed == 0 && record.force.sent_ns != 0;
    let f = &record.force;
    Sample {
        seq: record.seq,
        t_s: record.seq as f64 * config.mpc.dt_s,
        wall_ns: record.woke_ns as i64 + epoch_offset_ns,
        state: record.state,
        u_n: answered.then_some(f.force_n),
        u_applied_n: record.force_n,
        friction_n: record.friction_n,
        solve_us: answered.then_some(f.step_ns() as f64 / 1e3),
        path: answered.then_some(f.path),
        iterations: answered.then_some(f.iterations),
        latencies_us: crate::report::sample_latencies_us(record),
        missed: (record.missed != 0).then(|| {
            let deadline_ns = record.scheduled_ns + (config.run.deadline_us * 1e3) as u64;
            (record.applied_ns != 0).then(|| record.applied_ns.saturating_sub(deadline_ns) as f64 / 1e3)
        }),
        event: None,
    }
}

/// CLOCK_REALTIME - CLOCK_MONOTONIC now, ns.
pub fn epoch_offset_ns() -> i64 {
    let realtime =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as i64);
    realtime - hil_core::rt::now_ns() as i64
}

/// Each hop's percentile curve, for the recording's end-of-run histograms.
pub fn percentile_curves(hops: &[crate::report::Hop]) -> Vec<recorder::Quantiles> {
    let ppm = recorder::curve_ppm();
    hops.iter()
        .filter(|hop| !hop.histogram.is_empty())
        .map(|hop| recorder::Quantiles {
            hop: hop.name.to_owned(),
            quantile_ppm: ppm.clone(),
            value_us: ppm.iter().map(|&q| hop.histogram.value_at_quantile(q as f64 / 1e6) as f64 / 1e3).collect(),
        })
        .collect()
}

/// Closes a recording of data in hand (`sim`, `reproduce`): a file not written whole is an
/// error; a viewer that did not take everything is a warning.
pub fn finish_batch(rec: recorder::Recorder) -> anyhow::Result<()> {
    for sink in rec.finish() {
        if sink.complete {
            continue;
        }
        let why = sink.error.unwrap_or_default();
        if sink.sink.starts_with("save=") {
            anyhow::bail!("--rerun {}: the recording was not written whole: {why}", sink.sink);
        }
        eprintln!("hil-bench: --rerun {}: {} of the recording's parts not sent: {why}", sink.sink, sink.unsent);
    }
    Ok(())
}
