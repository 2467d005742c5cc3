//! `hil-bench host-check`: every combination of knobs measured, the best marked, and a
//! configuration written that validates and runs. About two minutes: `.ci/run` runs it once
//! (`cargo test --test host_check -- --ignored`), not in the under-load round.

use hil_tests::{hil_bench, scratch};

#[test]
#[ignore = "two minutes of real-time loops: .ci/run runs it once with --ignored"]
fn host_check_measures_every_combination_and_writes_a_configuration_that_runs() {
    let dir = scratch("host-check");
    let config = dir.join("best.toml");
    let out = hil_bench(&["host-check", "--duration", "2s", "--write-config", config.to_str().unwrap()]);
    assert!(out.status.success());
    let table = String::from_utf8_lossy(&out.stdout);
    let rows: Vec<&str> = table.lines().filter(|l| l.starts_with("| awake")).collect();
    let fifo = unsafe { libc::geteuid() } == 0;
    assert_eq!(rows.len(), if fifo { 24 } else { 12 }, "{table}");
    for awake in ["on", "off"] {
        for pinned in ["yes", "no"] {
            for wait in ["block", "spin", "predictive"] {
                let knobs = format!("| awake {awake}, FIFO off, pinned {pinned}, wait {wait} |");
                assert!(rows.iter().any(|r| r.starts_with(&knobs)), "no row {knobs}");
            }
        }
    }
    assert_eq!(rows.iter().filter(|r| r.ends_with("**best** |")).count(), 1, "{table}");
    assert!(table.contains("This host kept every") || table.contains("This host cannot keep"), "{table}");
    // The configuration validates (hil-bench config loads it) and runs.
    let shown = hil_bench(&["config", "--config", config.to_str().unwrap()]);
    assert!(shown.status.success());
    let run = hil_bench(&["run", "--config", config.to_str().unwrap(), "--duration", "1"]);
    assert!(run.status.success());
}
