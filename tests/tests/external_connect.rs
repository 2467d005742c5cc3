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
    let out = hil_bench(&["run", "--controller-cmd", command, "--set", "run.connect_timeout_s=1"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&format!("the controller `{command}`")) && stderr.contains("run.connect_timeout_s = 1 s"),
        "{stderr}"
    );
    assert!(stderr.contains("the controller's state subscriber"), "says what is missing: {stderr}");
    assert!(started.elapsed().as_secs_f64() >= 1.0, "it waited the timeout");
    assert_eq!(processes_with("613.25"), Vec::<String>::new(), "the controller's processes are gone");
    let after = namespace_files();
    let left: Vec<_> = after.iter().filter(|p| !before.contains(p)).collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}
