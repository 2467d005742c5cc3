//! `hil-bench host-check`: every combination of knobs measured, the best marked, and a
//! configuration written that validates and runs. About two minutes: tests/long/run runs it
//! once, beside the other long tests, not in the under-load round.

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
    // (A loaded machine's stall that latches the force timeout is not the configuration's fault.)
    let config = config.to_str().unwrap();
    let run = hil_bench(&["run", "--config", config, "--duration", "1", "--set", "run.force_timeout_fails=false"]);
    assert!(run.status.success());
}

/// `host-check` with `args`, SIGINT after `after`: its exit status and what it printed.
fn interrupted_host_check(args: &[&str], after: std::time::Duration) -> (Option<i32>, String) {
    let child = std::process::Command::new(hil_tests::bin("hil-bench"))
        .arg("host-check")
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(after);
    // SAFETY: signalling our own child (nothing between spawn and wait can panic).
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let out = child.wait_with_output().unwrap();
    (out.status.code(), format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr)))
}

#[test]
#[ignore = "seconds of real-time loops: .ci/run runs it once with --ignored"]
fn an_interrupted_host_check_gives_no_verdict_and_writes_no_configuration_unless_asked() {
    let dir = scratch("host-check-int");
    let config = dir.join("best.toml");
    let path = config.to_str().unwrap();
    let (code, text) =
        interrupted_host_check(&["--duration", "1s", "--write-config", path], std::time::Duration::from_secs(3));
    assert_eq!(code, Some(130), "{text}");
    assert!(text.contains("no verdict on this host"), "{text}");
    assert!(!text.contains("This host kept every") && !text.contains("This host cannot keep"), "{text}");
    assert!(text.lines().any(|l| l.starts_with("| awake") && l.ends_with("| interrupted |")), "the row marked: {text}");
    assert!(!config.exists(), "an interrupted sweep writes no configuration: {text}");
    // Asked for the best of the completed rows: written when a row completed, and it validates.
    let (code, text) = interrupted_host_check(
        &["--duration", "1s", "--write-config", path, "--best-of-completed"],
        std::time::Duration::from_secs(8),
    );
    assert_eq!(code, Some(130), "{text}");
    let completed: usize = text
        .split("Interrupted by SIGINT: ")
        .nth(1)
        .and_then(|rest| rest.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no count of completed rows: {text}"));
    assert_eq!(config.exists(), completed > 0, "{completed} rows completed: {text}");
    if completed > 0 {
        assert!(hil_bench(&["config", "--config", path]).status.success(), "the configuration validates");
    }
}
