//! Memory that does not grow with a run's length: a 1 kHz run of 20 s and one of 100 s (run side
//! by side, to take 100 s, not 120) report the same peak memory (VmHWM) for hil-bench and for each
//! of its processes, within 500 KiB (hil-bench: plus its taps' shared buffers, 1.7 MiB, which a
//! loaded machine touches further into); the longer one's .hlog files hold an interval per second.
//! A leak of the old kind (316 bytes a sample) would add 25 MB.
//! Ignored by a plain `cargo test` (it takes 100 s): tests/long/run runs it.

use hil_tests::{bin, json, scratch, workspace};
use std::process::{Command, Stdio};

#[test]
#[ignore = "100 s: tests/long/run runs it"]
fn a_100_s_run_needs_the_memory_of_a_20_s_one() {
    let dir = scratch("memory");
    let config = workspace().join("configs/1khz.toml");
    let runs: Vec<_> = [20, 100]
        .iter()
        .map(|duration_s| {
            let report = dir.join(format!("r{duration_s}.json"));
            let csv = dir.join(format!("r{duration_s}.csv"));
            let args = [
                "run".to_string(),
                "--config".into(),
                config.display().to_string(),
                "--duration".into(),
                duration_s.to_string(),
                "--report".into(),
                report.display().to_string(),
                "--csv".into(),
                csv.display().to_string(),
                // Memory is this test's subject, not timing: a loaded machine's 200 ms stall
                // latches the force timeout, and the run must still reach its end (CI, 07a0cd7:
                // the 100 s run ended "actuator off" beside the fuzz build).
                "--set".into(),
                "run.force_timeout_fails=false".into(),
            ];
            eprintln!("hil-bench {}", args.join(" "));
            let child = Command::new(bin("hil-bench")).args(&args).stdout(Stdio::null()).stderr(Stdio::piped()).spawn();
            (report, child.unwrap())
        })
        .collect();
    let mut reports = Vec::new();
    for (report, child) in runs {
        let out = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{report:?}: {:?}\n{stderr}", out.status);
        reports.push(json(&report));
    }
    let (short, long) = (&reports[0], &reports[1]);
    assert_eq!((short["samples_recorded"].as_u64(), long["samples_recorded"].as_u64()), (Some(20_000), Some(100_000)));
    let kib = |r: &serde_json::Value, name: &str| -> u64 {
        if name == "hil-bench" {
            return r["bench_max_rss_kib"].as_u64().unwrap();
        }
        let p = r["processes"].as_array().unwrap().iter().find(|p| p["name"] == name).unwrap();
        p["max_rss_kib"].as_u64().unwrap_or_else(|| panic!("{name}'s memory was read: {p}"))
    };
    // Besides 500 KiB, the shared memory of hil-bench's taps: a loaded machine's supervisor falls
    // further behind now and then, and reads samples in chunks it had not touched before (seen:
    // RssShmem 304 -> 876 KiB, RssAnon flat). Bounded by the taps' buffers, whatever the duration.
    use hil_core::messages::{BridgeRecord, ForceMsg, PlantRecord};
    let tap_kib = (hil_core::ipc::TAP_BUFFER
        * (size_of::<PlantRecord>() + size_of::<ForceMsg>() + size_of::<BridgeRecord>())
        / 1024) as u64;
    for name in ["hil-bench", "plant-proc", "controller-proc"] {
        let (a, b) = (kib(short, name), kib(long, name));
        eprintln!("{name}: {a} KiB after 20 s, {b} KiB after 100 s");
        assert!(a > 1000 && b > 1000, "{name}: a peak was read ({a}, {b} KiB)");
        let bound = 500 + if name == "hil-bench" { tap_kib } else { 0 };
        let grew = b as i64 - a as i64;
        assert!(
            grew < bound as i64,
            "{name} grew {grew} KiB from a 20 s run to a 100 s one ({a} -> {b} KiB; bound {bound})"
        );
    }
    // One interval per second of the 100 s run (the last, partial one included).
    let hlog = std::fs::read_to_string(dir.join("r100.solve.hlog")).unwrap();
    let intervals = hlog.lines().filter(|l| l.starts_with("Tag=solve,")).count();
    assert!((99..=101).contains(&intervals), "{intervals} intervals in 100 s");
    assert_eq!(hil_tests::csv_rows(&dir.join("r100.csv")).len(), 100_000);
}
