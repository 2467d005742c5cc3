//! The recorder of a real-time run: a thread of its own that logs the samples hil-bench's taps
//! hand it. It is never in the loop's path: when it (or the viewer behind it) falls behind, the
//! queue fills and new samples are dropped and counted, never waited for.

use crate::trace::{CartPole, Sample, log_sample, log_static};
use crate::Recorder;
use anyhow::Result;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError};

/// Samples waiting for the recorder thread before new ones are dropped.
pub const QUEUE_SAMPLES: usize = 1024;

/// What the recorder did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LiveCounts {
    pub logged: u64,
    pub dropped: u64,
}

/// A recorder thread and its queue.
pub struct LiveRecorder {
    queue: Option<SyncSender<Sample>>,
    dropped: Arc<AtomicU64>,
    thread: std::thread::JoinHandle<Result<(u64, Recorder)>>,
}

impl LiveRecorder {
    /// Starts the thread on an open recording (its static parts logged first).
    pub fn start(recorder: Recorder, geometry: CartPole) -> Result<LiveRecorder> {
        log_static(recorder.stream(), "", geometry)?;
        let (queue, samples) = std::sync::mpsc::sync_channel::<Sample>(QUEUE_SAMPLES);
        let thread = std::thread::Builder::new().name("rerun-recorder".into()).spawn(move || {
            let mut logged = 0;
            for sample in samples {
                log_sample(recorder.stream(), &sample, geometry)?;
                logged += 1;
            }
            Ok((logged, recorder))
        })?;
        Ok(LiveRecorder { queue: Some(queue), dropped: Arc::new(AtomicU64::new(0)), thread })
    }

    /// Hands a sample over without waiting; drops (and counts) it when the queue is full.
    pub fn offer(&self, sample: Sample) {
        if let Some(queue) = &self.queue
            && let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) = queue.try_send(sample)
        {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Samples dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Lets the thread log what is queued, then returns the recording (for end-of-run data).
    pub fn finish(self) -> Result<(LiveCounts, Recorder)> {
        let LiveRecorder { queue, dropped, thread } = self;
        drop(queue);
        let (logged, recorder) = thread.join().map_err(|_| anyhow::anyhow!("the recorder thread panicked"))??;
        Ok((LiveCounts { logged, dropped: dropped.load(Ordering::Relaxed) }, recorder))
    }
}
