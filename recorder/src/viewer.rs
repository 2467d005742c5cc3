//! The recorder proper: one recording stream and one thread per sink, fed through bounded queues.

use crate::trace;
use crate::{
    CartPole, QUEUE_JOBS, RERUN_VERSION, STALL_TIMEOUT, Sample, Sink, SinkSummary, Trace, VIEWER_BUFFER_BYTES,
};
use anyhow::{Context, Result, bail};
use rerun::RecordingStream;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::time::{Duration, Instant};

/// Logs data in hand on a sink's stream.
type BatchLog = Box<dyn FnOnce(&RecordingStream) -> Result<()> + Send>;

/// Work for a sink's thread. A sample travels inline (no heap per sample), hence the size.
#[allow(clippy::large_enum_variant)]
enum Job {
    /// One live sample.
    Sample(Sample, CartPole),
    /// Data already in hand (a trace, the layout, histograms), logged in one go.
    Batch(BatchLog),
}

/// One sink and the thread that feeds it.
struct Lane {
    sink: Sink,
    jobs: SyncSender<Job>,
    queued: AtomicU64,
    dropped: AtomicU64,
    /// Jobs done by the thread (its progress).
    done_jobs: Arc<AtomicU64>,
    logged: Arc<AtomicU64>,
    ended: Receiver<Option<String>>,
    thread: std::thread::JoinHandle<()>,
}

/// One recording, open on its sinks.
pub struct Recorder {
    lanes: Vec<Lane>,
}

impl Recorder {
    /// Opens a recording named `name` (the viewer's recording list) on `sinks`; a viewer that
    /// cannot be reached is an error now, not a hole in the traces later.
    pub fn open(name: &str, sinks: &[Sink]) -> Result<Recorder> {
        let recording_id = format!("{name}-{}-{}", std::process::id(), unix_ns());
        let mut lanes = Vec::with_capacity(sinks.len());
        for sink in sinks {
            let builder = rerun::RecordingStreamBuilder::new("pendulum-hil")
                .recording_id(recording_id.as_str())
                // One recording over several sinks: each sink still gets the recording's name.
                .send_properties(true)
                .recording_name(name);
            // A viewer's stream holds at most VIEWER_BUFFER_BYTES (the SDK's default is 100 MiB).
            let viewer_batching = rerun::log::ChunkBatcherConfig {
                max_bytes_in_flight: VIEWER_BUFFER_BYTES,
                ..rerun::log::ChunkBatcherConfig::LOW_LATENCY
            };
            let builder = if matches!(sink, Sink::Save(_)) { builder } else { builder.batcher_config(viewer_batching) };
            let stream = match sink {
                Sink::Spawn => {
                    if which_rerun().is_none() {
                        bail!(
                            "--rerun spawn needs the Rerun viewer on PATH: pip install rerun-sdk=={RERUN_VERSION} \
                             (or cargo install rerun-cli --version {RERUN_VERSION} --locked)"
                        );
                    }
                    builder.spawn().context("--rerun spawn: starting the Rerun viewer")?
                }
                Sink::Connect(url) => {
                    reachable(url)?;
                    builder.connect_grpc_opts(url.clone()).with_context(|| format!("--rerun connect={url}"))?
                }
                // Written under a temporary name, renamed when whole: FILE.rrd is never half a recording.
                Sink::Save(path) => {
                    builder.save(partial(path)).with_context(|| format!("--rerun save={}", path.display()))?
                }
            };
            lanes.push(Lane::start(sink.clone(), stream)?);
        }
        Ok(Recorder { lanes })
    }

    /// Queues data in hand for every sink (cloned per sink); `log` runs on each sink's thread.
    pub fn batch<F>(&self, log: F)
    where
        F: Fn(&RecordingStream) -> Result<()> + Send + Sync + 'static,
    {
        let log = Arc::new(log);
        for lane in &self.lanes {
            let log = log.clone();
            lane.offer(Job::Batch(Box::new(move |stream| log(stream))));
        }
    }

    /// Queues a whole trajectory under `prefix` ("" or e.g. "fig05/black/").
    pub fn trace(&self, prefix: &str, trace: Trace, geometry: CartPole) {
        let (prefix, trace) = (prefix.to_owned(), Arc::new(trace));
        self.batch(move |stream| trace::log_trace(stream, &prefix, &trace, geometry));
    }

    /// The parts of a live recording that do not change: the rail.
    pub fn geometry(&self, geometry: CartPole) {
        self.batch(move |stream| trace::log_static(stream, "", geometry));
    }

    /// Hands one live sample to every sink: a viewer's full queue drops and counts it (the caller
    /// never waits for a viewer); a file's is waited for (a disk always progresses, and a
    /// recording on disk loses nothing).
    pub fn offer(&self, sample: &Sample, geometry: CartPole) {
        for lane in &self.lanes {
            lane.offer(Job::Sample(*sample, geometry));
        }
    }

    /// Lets every sink take what is queued, waiting for a viewer only while it makes progress.
    pub fn finish(self) -> Vec<SinkSummary> {
        self.lanes.into_iter().map(Lane::finish).collect()
    }
}

impl Lane {
    fn start(sink: Sink, stream: RecordingStream) -> Result<Lane> {
        let (jobs, queue) = std::sync::mpsc::sync_channel::<Job>(QUEUE_JOBS);
        let (ended_tx, ended) = std::sync::mpsc::sync_channel(1);
        let (done_jobs, logged) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
        let (progress, samples) = (done_jobs.clone(), logged.clone());
        let is_file = matches!(sink, Sink::Save(_));
        let thread = std::thread::Builder::new().name("rerun-sink".into()).spawn(move || {
            let mut error = None;
            for job in queue {
                let result = match job {
                    Job::Sample(sample, geometry) => {
                        let r = trace::log_sample(&stream, &sample, geometry);
                        samples.fetch_add(u64::from(r.is_ok()), Ordering::Relaxed);
                        r
                    }
                    Job::Batch(log) => log(&stream),
                };
                if let Err(e) = result {
                    error.get_or_insert(format!("{e:#}"));
                }
                progress.fetch_add(1, Ordering::Relaxed);
            }
            let flushed = if is_file { stream.flush_blocking() } else { stream.flush_with_timeout(STALL_TIMEOUT) };
            let stalled = flushed.is_err() && !is_file;
            if let Err(e) = flushed {
                error.get_or_insert(format!("flushing: {e}"));
            }
            if stalled {
                // Dropping the stream waits for its sink; with a viewer that takes nothing, that
                // is never: leave it to the end of the process.
                let _ = ended_tx.send(error);
                std::mem::forget(stream);
            } else {
                // Flushed: closing the connection is quick, and the viewer sees a clean end.
                drop(stream);
                let _ = ended_tx.send(error);
            }
        })?;
        Ok(Lane { sink, jobs, queued: AtomicU64::new(0), dropped: AtomicU64::new(0), done_jobs, logged, ended, thread })
    }

    fn offer(&self, job: Job) {
        let sent = if matches!(self.sink, Sink::Save(_)) {
            self.jobs.send(job).map_err(|e| TrySendError::Disconnected(e.0))
        } else {
            self.jobs.try_send(job)
        };
        match sent {
            Ok(()) => {
                self.queued.fetch_add(1, Ordering::Relaxed);
            }
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    fn finish(self) -> SinkSummary {
        let Lane { sink, jobs, queued, dropped, done_jobs, logged, ended, thread } = self;
        drop(jobs);
        let queued = queued.into_inner();
        // A file always progresses; a viewer is waited for while it takes data.
        let patience = if matches!(sink, Sink::Save(_)) { Duration::MAX } else { 2 * STALL_TIMEOUT };
        let (mut last_done, mut last_progress) = (done_jobs.load(Ordering::Relaxed), Instant::now());
        let outcome = loop {
            match ended.recv_timeout(Duration::from_millis(50)) {
                Ok(error) => break Some(error),
                Err(RecvTimeoutError::Disconnected) => break Some(Some("the sink's thread panicked".into())),
                Err(RecvTimeoutError::Timeout) => {
                    let done = done_jobs.load(Ordering::Relaxed);
                    if done != last_done {
                        (last_done, last_progress) = (done, Instant::now());
                    } else if last_progress.elapsed() > patience {
                        break None;
                    }
                }
            }
        };
        let unsent = queued - done_jobs.load(Ordering::Relaxed).min(queued);
        let mut complete = matches!(outcome, Some(None));
        let mut outcome = outcome;
        if let (Sink::Save(path), true) = (&sink, complete)
            && let Err(e) = std::fs::rename(partial(path), path)
        {
            complete = false;
            outcome = Some(Some(format!("renaming {} to {}: {e}", partial(path).display(), path.display())));
        }
        let error = match outcome {
            Some(error) => {
                let _ = thread.join();
                error
            }
            // The thread stays blocked on the viewer; it ends with the process.
            None => Some(format!("the viewer took nothing for {:.0} s; gave up on it", patience.as_secs_f64())),
        };
        SinkSummary {
            sink: sink.to_string(),
            logged: logged.load(Ordering::Relaxed),
            dropped: dropped.load(Ordering::Relaxed),
            unsent,
            complete,
            error,
        }
    }
}

/// Where a recording is written until it is whole.
fn partial(path: &std::path::Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(".partial");
    PathBuf::from(name)
}

/// Refuses a viewer address nobody listens on, naming it.
fn reachable(url: &str) -> Result<()> {
    let authority = url.split_once("://").map_or(url, |(_, rest)| rest).split('/').next().unwrap_or_default();
    let addresses: Vec<_> = std::net::ToSocketAddrs::to_socket_addrs(authority)
        .with_context(|| format!("--rerun connect={url}: cannot resolve {authority:?}"))?
        .collect();
    if addresses.iter().any(|a| std::net::TcpStream::connect_timeout(a, Duration::from_secs(1)).is_ok()) {
        Ok(())
    } else {
        bail!(
            "--rerun connect={url}: no Rerun viewer listens at {authority} (start one with `rerun`, or use --rerun spawn)"
        )
    }
}

fn unix_ns() -> u128 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos())
}

fn which_rerun() -> Option<PathBuf> {
    std::env::var_os("PATH")?
        .to_string_lossy()
        .split(':')
        .map(|dir| PathBuf::from(dir).join("rerun"))
        .find(|p| p.is_file())
}
