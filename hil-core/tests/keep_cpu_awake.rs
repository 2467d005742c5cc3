//! `run.keep_cpu_awake`: the process gets one more thread, at SCHED_IDLE, on the process's CPU,
//! never sleeping (a test binary of its own, since the spinner lives as long as the process).

use hil_core::rt::{RtRequest, apply};

/// (name, scheduling policy, CPU last run on, state) of every thread of this process, from
/// /proc (stat fields 41, 39 and 3).
fn threads() -> Vec<(String, u32, usize, String)> {
    let mut out = Vec::new();
    for task in std::fs::read_dir("/proc/self/task").unwrap() {
        let dir = task.unwrap().path();
        let name = std::fs::read_to_string(dir.join("comm")).unwrap().trim().to_string();
        let stat = std::fs::read_to_string(dir.join("stat")).unwrap();
        // The fields after the parenthesised name, which may hold spaces, start at field 3.
        let fields: Vec<&str> = stat[stat.rfind(')').unwrap() + 2..].split(' ').collect();
        let field = |n: usize| fields[n - 3];
        out.push((name, field(41).parse().unwrap(), field(39).parse().unwrap(), field(3).to_string()));
    }
    out
}

#[test]
fn a_spinner_at_idle_priority_runs_on_the_process_cpu() {
    let before = threads().len();
    let refused = apply(&RtRequest { cpu: Some(0), keep_cpu_awake: true, timer_slack_ns: 1, ..RtRequest::default() });
    assert!(refused.is_empty(), "{refused:?}");
    std::thread::sleep(std::time::Duration::from_millis(300));
    let now = threads();
    assert_eq!(now.len(), before + 1, "{now:?}");
    let spinner = now.iter().find(|t| t.0 == "keep-cpu-awake").expect("a keep-cpu-awake thread");
    assert_eq!(spinner.1, libc::SCHED_IDLE as u32, "its policy: {spinner:?}");
    assert_eq!(spinner.2, 0, "it runs on the process's CPU: {spinner:?}");
    // A spinner never sleeps: running, or waiting for the CPU (R), never S.
    assert_eq!(spinner.3, "R", "its state: {spinner:?}");
}
