//! A run's collector in constant memory: 10^8 synthetic samples (a day at 1 kHz is 0.86 10^8)
//! fed through it, .hlog files written as it goes, with this process's peak memory (VmHWM) no
//! higher after them than after the first million, and the report's counts those of the
//! samples fed. Its own test binary, so that nothing else runs in the process it measures;
//! ignored by a plain `cargo test` (half a minute): tests/long/run runs it.

use bench::loops::{LoopKind, Mode};
use bench::run::{Collector, Outputs, peak_rss_kib};
use hil_core::Config;
use hil_core::messages::{ForceMsg, PlantRecord};

const SAMPLES: u64 = 100_000_000;
const PERIOD_NS: u64 = 1_000_000;

/// Sample `seq` of a synthetic 1 kHz run: woken 5 µs late, answered 20 µs on; every 1000th
/// missed (its answer 700 µs late, past the 500 µs deadline).
fn sample(seq: u64, start_ns: u64) -> (PlantRecord, ForceMsg) {
    let scheduled_ns = start_ns + seq * PERIOD_NS;
    let woke_ns = scheduled_ns + 5_000;
    let missed = seq % 1000 == 999;
    let answer_ns = if missed { 1_200_000 } else { 20_000 };
    let force = ForceMsg {
        seq,
        force_n: 1.0,
        sampled_ns: woke_ns,
        state_sent_ns: woke_ns + 1_000,
        received_ns: woke_ns + 10_000,
        solve_ns: 5_000,
        sent_ns: woke_ns + answer_ns,
        path: ForceMsg::PATH_FAST,
        ..ForceMsg::default()
    };
    let theta = 0.01 * ((seq % 5000) as f64 / 5000.0 - 0.5);
    let record = PlantRecord {
        seq,
        scheduled_ns,
        woke_ns,
        state: [0.0, 0.0, theta, 0.0],
        force_n: if missed { 0.0 } else { 1.0 },
        applied_ns: if missed { 0 } else { woke_ns + answer_ns + 2_000 },
        missed: u32::from(missed),
        force: if missed { ForceMsg::default() } else { force },
        ..PlantRecord::default()
    };
    (record, force)
}

#[test]
#[ignore = "half a minute: tests/long/run runs it"]
fn a_hundred_million_samples_go_through_the_collector_in_constant_memory() {
    let dir = std::env::temp_dir().join(format!("hil-collector-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let sets = ["mpc.dt_s=0.001", "run.duration_s=100000", "run.deadline_us=500", "run.hlog_interval_s=100"];
    let config = Config::load(None, &sets.map(String::from)).unwrap();
    assert_eq!(config.samples() as u64, SAMPLES);
    let start_ns = 1_000_000_000;
    let stem = dir.join("r");
    let outputs = Outputs { csv: None, hlog_stem: Some(&stem), timing: None };
    let mut collector = Collector::new(&config, LoopKind::Sil, &[], start_ns, outputs).unwrap();
    let mut after_warm_up_kib = 0;
    for seq in 0..SAMPLES {
        let (record, answer) = sample(seq, start_ns);
        collector.answer(&answer);
        collector.plant(&record);
        if seq == 1_000_000 {
            after_warm_up_kib = peak_rss_kib("/proc/self/status").unwrap();
        }
    }
    let at_end_kib = peak_rss_kib("/proc/self/status").unwrap();
    let report = bench::run::report_of(&config, Mode::RealTime, LoopKind::Sil, collector, &[], None);
    let grown_kib = at_end_kib.saturating_sub(after_warm_up_kib);
    eprintln!("VmHWM {after_warm_up_kib} KiB after 10^6 samples, {at_end_kib} KiB after 10^8 (+{grown_kib} KiB)");
    assert!(grown_kib < 1024, "grew {grown_kib} KiB from 10^6 to 10^8 samples");

    // The figures are those of the samples fed.
    let misses = SAMPLES / 1000;
    assert_eq!(report.head.samples_recorded, SAMPLES);
    assert_eq!(report.head.outcome, "completed");
    assert_eq!(report.deadline.misses, misses);
    assert_eq!(report.deadline.first_missed_seqs.len(), 1000);
    assert_eq!(report.deadline.first_missed_seqs[..2], [999, 1999]);
    assert_eq!(report.deadline.worst_misses.len(), 100);
    assert!(
        (report.deadline.worst_lateness_us.unwrap() - 705.0).abs() < 1e-9,
        "{:?}",
        report.deadline.worst_lateness_us
    );
    let solve = report.hops.iter().find(|h| h.name == "solve").unwrap();
    assert_eq!(solve.count, SAMPLES - misses, "every answered sample's solve");
    let p50_us = solve.p50_us.expect("measured");
    assert!((p50_us - 5.0).abs() <= 5.0e-3, "{p50_us}");
    assert_eq!(report.head.controller.paths["fast"], SAMPLES - misses);
    assert!((report.head.metrics.max_abs_theta_rad.unwrap() - 0.005).abs() < 1e-12);
    assert_eq!(report.safety.max_abs_force_applied_n, 1.0);
    // One interval per 100 s over 10^5 s, written as they ended.
    let hlog = std::fs::read_to_string(dir.join("r.solve.hlog")).unwrap();
    let intervals = hlog.lines().filter(|l| l.starts_with("Tag=solve,")).count();
    assert_eq!(intervals, 1000, "intervals in the solve hop's log");
    std::fs::remove_dir_all(&dir).unwrap();
}
