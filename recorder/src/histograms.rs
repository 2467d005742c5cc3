//! End-of-run latency distributions: each hop's percentile curve (value at each quantile),
//! sent with `send_columns` on a timeline of its own, as HdrHistogram's percentile plots show it.

#[cfg(feature = "viewer")]
use crate::Recorder;
#[cfg(feature = "viewer")]
use anyhow::Result;
#[cfg(feature = "viewer")]
use rerun::{RecordingStream, TimeColumn};

/// Timeline of the percentile curves: the quantile in parts per million (999 000 = p99.9).
pub const QUANTILE_TIME: &str = "quantile_ppm";

/// One hop's distribution: the latency at each quantile.
#[derive(Clone, Debug, Default)]
pub struct Quantiles {
    /// The hop's name, as in the report.
    pub hop: String,
    /// Quantiles, ppm (0 = min, 1 000 000 = max), increasing.
    pub quantile_ppm: Vec<i64>,
    /// Latency at each quantile, µs.
    pub value_us: Vec<f64>,
}

/// The quantiles a percentile curve is drawn at: dense where the tail is.
pub fn curve_ppm() -> Vec<i64> {
    let mut ppm: Vec<i64> = (0..90).map(|i| i * 10_000).collect();
    ppm.extend((0..90).map(|i| 900_000 + i * 1_000));
    ppm.extend((0..90).map(|i| 990_000 + i * 100));
    ppm.extend((0..10).map(|i| 999_000 + i * 100));
    ppm.push(1_000_000);
    ppm
}

#[cfg(feature = "viewer")]
impl Recorder {
    /// Queues the percentile curves under `histograms/<hop>_us`.
    pub fn histograms(&self, curves: Vec<Quantiles>) {
        self.batch(move |stream| curves.iter().try_for_each(|curve| log_curve(stream, curve)));
    }
}

#[cfg(feature = "viewer")]
fn log_curve(stream: &RecordingStream, curve: &Quantiles) -> Result<()> {
    if curve.value_us.is_empty() {
        return Ok(());
    }
    let time = TimeColumn::new_sequence(QUANTILE_TIME, curve.quantile_ppm.iter().copied());
    stream.send_columns(
        format!("histograms/{}_us", curve.hop),
        [time],
        rerun::Scalars::new(curve.value_us.iter().copied()).columns_of_unit_batches()?,
    )?;
    Ok(())
}
