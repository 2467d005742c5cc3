//! A viewer that accepts the connection and never reads: the recorder must not wait for it
//! (offers return at once, `finish` gives up in bounded time), must count what it could not
//! send, and must still write the file beside it whole.

use recorder::{CartPole, Recorder, STALL_TIMEOUT, Sample, Sink};
use std::time::{Duration, Instant};

const GEOMETRY: CartPole = CartPole { pole_length_m: 0.6, rail_half_m: 0.5 };

#[test]
fn a_stalled_viewer_drops_and_counts_and_the_file_beside_it_is_whole() {
    // The kernel accepts connections from the backlog; nobody ever reads them.
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("rerun+http://{}/proxy", listener.local_addr().unwrap());
    let file = std::env::temp_dir().join(format!("stalled-viewer-{}.rrd", std::process::id()));
    let sinks = [Sink::Connect(url), Sink::Save(file.clone())];
    let rec = Recorder::open("stalled viewer test", &sinks).unwrap();

    // 2 kHz for 5 s: a fast loop's worth of samples, paced as a loop would hand them over.
    let samples = 10_000u64;
    let period = Duration::from_micros(500);
    let start = Instant::now();
    let mut longest_offer = Duration::ZERO;
    for seq in 0..samples {
        let mut sample = Sample { seq, t_s: seq as f64 * 5e-4, wall_ns: seq as i64 * 500_000, ..Sample::default() };
        sample.state[2] = 0.1 * (seq as f64 * 1e-3).sin();
        sample.latencies_us.push("loop_sample_to_applied", 12.5);
        let offered = Instant::now();
        rec.offer(&sample, GEOMETRY);
        longest_offer = longest_offer.max(offered.elapsed());
        let next = start + period * (seq as u32 + 1);
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    let finishing = Instant::now();
    let summaries = rec.finish();
    let finish_took = finishing.elapsed();
    eprintln!("longest offer {longest_offer:?}; finish took {finish_took:?}; {summaries:#?}");

    let (viewer, saved) = (&summaries[0], &summaries[1]);
    assert!(!viewer.complete, "a viewer that never reads cannot have received everything");
    assert!(viewer.dropped > 0, "the stalled viewer's queue filled: samples must have been dropped");
    assert_eq!(viewer.logged + viewer.dropped + viewer.unsent, samples, "every sample logged, dropped or unsent");
    // Liveness, not timing: finish gives up on the viewer (after STALL_TIMEOUT-based patience)
    // instead of waiting for it for ever.
    assert!(
        finish_took < Duration::from_secs(60) + 2 * STALL_TIMEOUT,
        "finish waited {finish_took:?} for a dead viewer"
    );

    assert!(saved.complete, "{saved:?}");
    assert_eq!((saved.logged, saved.dropped, saved.unsent), (samples, 0, 0), "the file got every sample");
    let size = std::fs::metadata(&file).unwrap().len();
    assert!(size > 100_000, "the file holds {size} bytes");
    let _ = std::fs::remove_file(&file);
    drop(listener);
}
