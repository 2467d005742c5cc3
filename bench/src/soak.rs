//! `hil-bench soak`: a long real-time run of the 1 kHz loop under a CPU load hil-bench makes
//! itself (busy threads, unpinned, at normal priority), reporting misses and latency tails.

use serde::Serialize;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// The loop a soak runs unless `--config` says otherwise: `configs/1khz.toml`.
pub const PRESET: &str = include_str!("../../configs/1khz.toml");

/// What load the soak ran under.
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct SoakSummary {
    /// Busy threads hil-bench ran beside the loop (0: no load).
    pub load_threads: usize,
    /// Work they did: millions of loop iterations per thread-second (to compare hosts).
    pub load_mips_per_thread: f64,
    pub duration_s: f64,
}

/// Busy threads that compete with the loop for the CPUs until stopped.
pub struct Load {
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<u64>>,
    started: std::time::Instant,
}

impl Load {
    pub fn start(threads: usize) -> std::io::Result<Load> {
        let stop = Arc::new(AtomicBool::new(false));
        let threads = (0..threads)
            .map(|i| {
                let stop = stop.clone();
                std::thread::Builder::new().name(format!("soak-load-{i}")).spawn(move || {
                    let (mut x, mut iterations) = (i as u64 + 1, 0u64);
                    while !stop.load(Ordering::Relaxed) {
                        // black_box each step: the loop must be done, not folded into a formula.
                        for _ in 0..10_000 {
                            x = std::hint::black_box(x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1));
                        }
                        iterations += 10_000;
                    }
                    iterations
                })
            })
            .collect::<std::io::Result<Vec<_>>>()?;
        Ok(Load { stop, threads, started: std::time::Instant::now() })
    }

    /// Stops the threads; million iterations per thread-second.
    pub fn stop(self) -> f64 {
        self.stop.store(true, Ordering::Relaxed);
        let seconds = self.started.elapsed().as_secs_f64();
        let n = self.threads.len();
        let total: u64 = self.threads.into_iter().map(|t| t.join().unwrap_or(0)).sum();
        if n == 0 { 0.0 } else { total as f64 / 1e6 / seconds / n as f64 }
    }
}
