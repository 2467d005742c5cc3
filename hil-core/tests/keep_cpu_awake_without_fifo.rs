//! `run.keep_cpu_awake` where SCHED_FIFO is refused: no spinner, said once. Beside a loop at the
//! normal scheduler a SCHED_IDLE spinner made the 1 kHz preset far worse on a loaded machine
//! (1 142 of 2 000 missed, 43 without it). A test binary of its own: a spinner, had one started,
//! would live as long as the process.

use hil_core::rt::{RtRequest, SPINNER_WITHOUT_FIFO, apply};

fn thread_names() -> Vec<String> {
    std::fs::read_dir("/proc/self/task")
        .unwrap()
        .map(|t| std::fs::read_to_string(t.unwrap().path().join("comm")).unwrap().trim().to_string())
        .collect()
}

#[test]
fn no_spinner_starts_when_sched_fifo_is_refused() {
    // Priority 100 is refused to everyone, root included (1-99): the refusal a user without
    // CAP_SYS_NICE gets for 50.
    let request =
        RtRequest { keep_cpu_awake: true, fifo_priority: Some(100), timer_slack_ns: 1, ..RtRequest::default() };
    let refused = apply(&request);
    assert!(refused.iter().any(|r| r.starts_with("SCHED_FIFO priority 100")), "{refused:?}");
    assert!(refused.iter().any(|r| r == SPINNER_WITHOUT_FIFO), "said: {refused:?}");
    std::thread::sleep(std::time::Duration::from_millis(100));
    assert!(!thread_names().iter().any(|n| n == "keep-cpu-awake"), "no spinner: {:?}", thread_names());
}
