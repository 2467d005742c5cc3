//! A controller that never connects: the run fails after run.connect_timeout_s naming its
//! command, and leaves no process and no iceoryx2 file behind. (Alone in its test binary: the
//! namespace is compared before and after, with no other test's run beside it.)

use hil_tests::{hil_bench, namespace_files, processes_with};

#[test]
fn a_controller_that_never_connects_fails_naming_it_and_leaves_nothing_behind() {
    // A run first, so that files iceoryx2 keeps for good (its node-id counter) exist already.
    assert!(hil_bench(&["run", "--lockstep", "--controller", "none", "--duration", "0.1"]).status.success());
    let before = namespace_files();
    // The shell forks `sleep` (it is not the last command): the whole group must go.
    let command = "sleep 613.25; true";
    let started = std::time::Instant::now();
    let dir = hil_tests::scratch("never-connects");
    let (report, csv) = (dir.join("nc.json"), dir.join("nc.csv"));
    let out = hil_bench(&[
        "run",
        "--controller-cmd",
        command,
        "--set",
        "run.connect_timeout_s=1",
        "--report",
        report.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&format!("the controller `{command}`")) && stderr.contains("run.connect_timeout_s = 1 s"),
        "{stderr}"
    );
    assert!(stderr.contains("the controller's state subscriber"), "says what is missing: {stderr}");
    assert!(started.elapsed().as_secs_f64() >= 1.0, "it waited the timeout");
    // A run that never started writes its report and its (empty) CSV all the same, the outcome
    // naming why (there used to be neither).
    let r = hil_tests::json(&report);
    let outcome = r["outcome"].as_str().unwrap();
    assert!(outcome.starts_with("not started: ") && outcome.contains("run.connect_timeout_s = 1 s"), "{outcome}");
    assert_eq!(r["samples_recorded"], 0);
    assert!(hil_tests::csv_rows(&csv).is_empty(), "the CSV has its header and no row");
    let controller = r["processes"].as_array().unwrap().iter().find(|p| p["command"].is_string()).unwrap().clone();
    assert!(controller["ended"].as_str().unwrap().starts_with("killed by signal"), "{controller}");
    assert_eq!(processes_with("613.25"), Vec::<String>::new(), "the controller's processes are gone");
    let after = namespace_files();
    let left: Vec<_> = after.iter().filter(|p| !before.contains(p)).collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}
