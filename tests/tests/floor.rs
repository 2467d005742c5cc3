//! The host's floor beside a soak and `run --baseline`: a bare timer thread per loop CPU, the
//! report's `host_floor` and its `bench_over_floor` (no timing asserted: only counts and the
//! arithmetic that joins them).

use hil_tests::{hil_bench, json, scratch};

/// The floor section's figures agree with each other and with the loop's.
fn check_floor(r: &serde_json::Value, wakeups: u64) {
    let floor = &r["host_floor"];
    let cpus = floor["cpus"].as_array().expect("host_floor.cpus");
    let names: Vec<&str> = cpus.iter().map(|c| c["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["plant-proc", "controller-proc"]);
    let mut clean = 1.0;
    for c in cpus {
        assert_eq!(c["wakeups"].as_u64(), Some(wakeups), "{c}");
        let late = c["late"].as_u64().unwrap();
        assert!(late <= wakeups);
        assert!(c["p50_us"].as_f64().unwrap() <= c["p99_us"].as_f64().unwrap());
        assert!(c["p99_us"].as_f64().unwrap() <= c["max_us"].as_f64().unwrap());
        clean *= 1.0 - (late as f64 + 1.0) / (wakeups as f64 + 2.0);
    }
    let expected = floor["expected_miss_rate"].as_f64().unwrap();
    assert!((expected - (1.0 - clean)).abs() < 1e-15, "{floor}");
    let upper = floor["expected_miss_rate_upper_95"].as_f64().unwrap();
    assert!(upper > expected && upper < 1.0, "{floor}");
    let (misses, samples) = (r["deadline"]["misses"].as_f64().unwrap(), r["samples_recorded"].as_f64().unwrap());
    // A floor of n wake-ups tells a rate down to 3 / n: too few for the loop's rate (1e-3 at the
    // least), and there is no ratio, only how long to measure.
    let needed = (3.0 / (misses / samples).max(1e-3)).ceil();
    if (wakeups as f64) < needed {
        assert!(floor["bench_over_floor"].is_null(), "{floor}");
        let why = floor["too_short"].as_str().expect("why there is no ratio");
        assert!(why.starts_with("floor too short") && why.contains(&format!("needs {needed}: measure")), "{why}");
        return;
    }
    assert!(floor["too_short"].is_null(), "{floor}");
    let ratio = floor["bench_over_floor"].as_f64().expect("bench_over_floor");
    assert!(ratio.is_finite() && ratio > 0.0, "{floor}");
    assert!((ratio - (misses + 1.0) / (samples + 2.0) / expected).abs() <= 1e-12 * ratio, "{floor}");
}

/// Runs `hil-bench ARGS --report R` in a scratch folder; its stdout and R's JSON.
fn report_of(scratch_name: &str, args: &[&str]) -> (String, serde_json::Value) {
    let dir = scratch(scratch_name);
    let report = dir.join("report.json");
    let mut args = args.to_vec();
    args.extend(["--report", report.to_str().unwrap()]);
    let out = hil_bench(&args);
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "hil-bench {args:?}: {}\n{stdout}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    (stdout, json(&report))
}

#[test]
fn a_soak_measures_the_floor_first_and_compares_the_loop_with_it() {
    let (stdout, r) = report_of("floor-soak", &["soak", "--duration", "5s", "--load", "0"]);
    assert!(stdout.contains("host floor over 5.0 s: plant-proc (CPU 0)"), "{stdout}");
    check_floor(&r, 5000);
    // The deadline's lines stay together: the floor comes after them (it sat between the
    // deadline line and its "in N bursts").
    let line_of = |needle: &str| stdout.lines().position(|l| l.contains(needle));
    let floor_at = line_of("host floor over").unwrap();
    for deadline_line in [line_of("  deadline "), line_of(" bursts (longest "), line_of("the start-up); after it")] {
        assert!(deadline_line.is_none_or(|at| at < floor_at), "{stdout}");
    }
    // The soak ran the preset: every key configs/1khz.toml sets is in the run's configuration.
    let preset_path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/1khz.toml");
    let preset: toml::Table = std::fs::read_to_string(&preset_path).unwrap().parse().unwrap();
    for (table, keys) in &preset {
        for (key, value) in keys.as_table().unwrap() {
            let ran = &r["config"][table][key];
            let wanted = serde_json::to_value(value).unwrap();
            let same = match (ran.as_f64(), wanted.as_f64()) {
                (Some(a), Some(b)) => a == b,
                _ => *ran == wanted,
            };
            // A soak lasts --duration, not the preset's run.duration_s.
            if (table.as_str(), key.as_str()) != ("run", "duration_s") {
                assert!(same, "{table}.{key}: the soak ran {ran}, the preset says {wanted}");
            }
        }
    }
}

#[test]
fn run_takes_a_baseline_and_lockstep_refuses_it() {
    let (stdout, r) = report_of("floor-run", &["run", "--duration", "1", "--baseline", "2s"]);
    // 2 s at the default 20 Hz: 40 wake-ups, far too few to compare a loop's rate with (a rate
    // of 1e-3 at the least needs 3000): no ratio, and how long to measure instead.
    check_floor(&r, 40);
    assert!(r["host_floor"]["bench_over_floor"].is_null());
    assert!(stdout.contains("bench over floor — (floor too short: 40 wake-ups per CPU"), "{stdout}");
    let refused = hil_bench(&["run", "--lockstep", "--baseline", "1s"]);
    assert_eq!(refused.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--lockstep has no deadline"));
    assert_eq!(hil_bench(&["run", "--baseline", "soon"]).status.code(), Some(2));
}
