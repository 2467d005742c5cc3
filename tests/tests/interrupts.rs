//! Ctrl-C (SIGINT) and SIGTERM in every phase of a command: each stops within seconds, exits
//! 128 + the signal's number, leaves no process behind and writes a report whose outcome is
//! "interrupted" and whose `interruption` names the phase; an interrupted real-time run records
//! the safe state. And lockstep cannot hang: a controller that answers the wrong seq, or stops
//! answering, fails the run within run.lockstep_timeout_s, naming the sample. No timing is
//! asserted beyond "within seconds".

use hil_tests::{Reaped, bin, json, processes_with, python, scratch, wait_for_start, workspace};
use std::io::BufRead;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Signals `child`, then waits for it (at most 30 s); its exit code and how long it took.
fn signal_and_wait(child: &mut std::process::Child, signal: i32) -> (Option<i32>, Duration) {
    // SAFETY: signalling our own child.
    assert_eq!(unsafe { libc::kill(child.id() as i32, signal) }, 0);
    let sent = Instant::now();
    while sent.elapsed() < Duration::from_secs(30) {
        if let Some(status) = child.try_wait().unwrap() {
            return (status.code(), sent.elapsed());
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    panic!("still running 30 s after the signal");
}

/// Reads `child`'s stderr until a line holds `what`; the rest is drained in a thread.
fn wait_for_line(child: &mut std::process::Child, what: &str) -> std::thread::JoinHandle<String> {
    let mut lines = std::io::BufReader::new(child.stderr.take().unwrap()).lines();
    let mut seen = String::new();
    for line in lines.by_ref() {
        let line = line.unwrap();
        seen.push_str(&line);
        seen.push('\n');
        if line.contains(what) {
            break;
        }
    }
    assert!(seen.contains(what), "never said {what:?}:\n{seen}");
    std::thread::spawn(move || {
        for line in lines.map_while(Result::ok) {
            seen.push_str(&line);
            seen.push('\n');
        }
        seen
    })
}

fn spawn(args: &[&str]) -> Reaped {
    Reaped(Command::new(bin("hil-bench")).args(args).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap())
}

#[test]
fn ctrl_c_while_an_external_controller_connects_kills_it_and_reports() {
    let dir = scratch("int-connect");
    let report = dir.join("r.json");
    let marker = "sleep 613.75";
    let mut bench = spawn(&["run", "--controller-cmd", marker, "--report", report.to_str().unwrap()]);
    let until = Instant::now() + Duration::from_secs(30);
    while processes_with(marker).len() < 2 && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    let (code, took) = signal_and_wait(&mut bench.0, libc::SIGINT);
    assert_eq!(code, Some(130), "128 + SIGINT");
    assert!(took < Duration::from_secs(5), "stopped {took:?} after the signal");
    let r = json(&report);
    assert_eq!(r["outcome"], "interrupted");
    assert_eq!(r["interruption"]["signal"], "SIGINT");
    assert!(r["interruption"]["phase"].as_str().unwrap().contains("connect"), "{}", r["interruption"]);
    assert_eq!(r["samples_recorded"], 0);
    assert_eq!(processes_with(marker), Vec::<String>::new(), "the controller's shell and its sleep are gone");
}

#[test]
fn sigterm_while_the_floor_is_measured_reports_the_floor_so_far() {
    let dir = scratch("int-floor");
    let report = dir.join("r.json");
    let mut bench = spawn(&["run", "--baseline", "60s", "--report", report.to_str().unwrap()]);
    let rest = wait_for_line(&mut bench.0, "measuring the host's floor");
    std::thread::sleep(Duration::from_millis(500));
    let (code, took) = signal_and_wait(&mut bench.0, libc::SIGTERM);
    let stderr = rest.join().unwrap();
    assert_eq!(code, Some(143), "128 + SIGTERM: {stderr}");
    assert!(took < Duration::from_secs(5), "stopped {took:?} after the signal");
    let r = json(&report);
    assert_eq!(r["outcome"], "interrupted");
    assert!(r["interruption"]["phase"].as_str().unwrap().contains("floor"), "{}", r["interruption"]);
    let wakeups = r["host_floor"]["cpus"][0]["wakeups"].as_u64().unwrap();
    assert!((1..1200).contains(&wakeups), "the floor so far: {wakeups} of 1200 wake-ups");
    assert!(r["processes"].as_array().unwrap().is_empty(), "no process was started");
}

#[test]
fn an_interrupted_real_time_run_commands_and_records_the_safe_state() {
    let dir = scratch("int-safe");
    let (report, csv) = (dir.join("r.json"), dir.join("r.csv"));
    let mut bench = spawn(&[
        "run",
        "--x0",
        "0,0,0.3,0",
        "--duration",
        "30",
        "--report",
        report.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
    ]);
    let rest = wait_for_start(&mut bench.0);
    std::thread::sleep(Duration::from_millis(1000));
    let (code, _) = signal_and_wait(&mut bench.0, libc::SIGINT);
    let stderr = rest.join().unwrap();
    assert_eq!(code, Some(130), "{stderr}");
    let r = json(&report);
    assert_eq!(r["outcome"], "interrupted");
    assert_eq!(r["interruption"]["phase"], "during the run");
    let safe_at = r["safety"]["safe_state_at_s"].as_f64().expect("the safe state is recorded");
    let zero_from = r["safety"]["zero_force_from_s"].as_f64().expect("zero force from then on");
    assert!(zero_from <= safe_at + 1e-9, "zero force from {zero_from} s, safe state at {safe_at} s");
    let rows = hil_tests::csv_rows(&csv);
    assert_eq!(rows.last().unwrap().force_n, 0.0, "the CSV ends at zero force");
    assert!(r["processes"].as_array().unwrap().iter().all(|p| p["ended"] == "exited 0"), "{}", r["processes"]);
}

#[test]
fn a_long_sim_stops_at_ctrl_c_with_what_it_simulated() {
    let dir = scratch("int-sim");
    let (report, csv) = (dir.join("r.json"), dir.join("r.csv"));
    // 2e7 samples at 20 Hz: a sim that once asked for all its rows' memory up front.
    let mut bench =
        spawn(&["sim", "--duration", "1e6", "--report", report.to_str().unwrap(), "--csv", csv.to_str().unwrap()]);
    std::thread::sleep(Duration::from_millis(1500));
    let (code, took) = signal_and_wait(&mut bench.0, libc::SIGINT);
    assert_eq!(code, Some(130));
    assert!(took < Duration::from_secs(10), "stopped {took:?} after the signal");
    let r = json(&report);
    assert_eq!(r["outcome"], "interrupted");
    assert_eq!(r["interruption"]["phase"], "during the simulation");
    let recorded = r["samples_recorded"].as_u64().unwrap();
    assert!(recorded > 0 && recorded < r["samples_planned"].as_u64().unwrap(), "{recorded} samples");
    assert_eq!(hil_tests::csv_rows(&csv).len() as u64, recorded);
}

/// A run of a million seconds at 1 kHz (a billion samples) starts with the memory of any other
/// and, interrupted, writes what it measured and leaves no process, run folder or .tmp file.
#[test]
fn a_million_second_run_at_1khz_interrupted_writes_its_report_and_leaves_nothing_behind() {
    let dir = scratch("int-long");
    let (report, csv) = (dir.join("r.json"), dir.join("r.csv"));
    let config = workspace().join("configs/1khz.toml");
    let mut bench = spawn(&[
        "run",
        "--config",
        config.to_str().unwrap(),
        "--duration",
        "1e6",
        "--report",
        report.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
        // The signal is this test's subject: a loaded machine's stall that latches the force
        // timeout must not end the run before it.
        "--set",
        "run.force_timeout_fails=false",
    ]);
    let rest = wait_for_start(&mut bench.0);
    std::thread::sleep(Duration::from_millis(2500));
    let (code, took) = signal_and_wait(&mut bench.0, libc::SIGINT);
    let stderr = rest.join().unwrap();
    assert_eq!(code, Some(130), "{stderr}");
    assert!(took < Duration::from_secs(10), "stopped {took:?} after the signal");
    let r = json(&report);
    assert_eq!(r["outcome"], "interrupted", "{stderr}");
    assert_eq!(r["samples_planned"], 1_000_000_000u64);
    let recorded = r["samples_recorded"].as_u64().unwrap();
    assert!(recorded > 100, "{recorded} samples in 2.5 s at 1 kHz");
    assert_eq!(hil_tests::csv_rows(&csv).len() as u64, recorded, "the CSV holds every sample recorded");
    // Its records replay it up to where it stopped, bit for bit.
    hil_tests::replays_bit_for_bit(&report);
    assert!(r["safety"]["safe_state_at_s"].as_f64().is_some(), "the safe state recorded: {}", r["safety"]);
    let hlog = std::fs::read_to_string(dir.join("r.solve.hlog")).unwrap();
    assert!(hlog.lines().filter(|l| l.starts_with("Tag=solve,")).count() >= 2, "intervals so far:\n{hlog}");
    for p in r["processes"].as_array().unwrap() {
        let pid = p["pid"].as_i64().unwrap() as i32;
        // SAFETY: signal 0 only asks whether the process exists.
        assert_ne!(unsafe { libc::kill(pid, 0) }, 0, "{} (pid {pid}) is still there", p["name"]);
    }
    // "hil-bench: run <id>: plant-proc (pid ..), ... connected; sample 0 in 100 ms"
    let started = stderr.lines().find(|l| l.contains("connected; sample 0")).unwrap();
    let id = started.split("run ").nth(1).and_then(|rest| rest.split(':').next()).unwrap();
    assert!(id.contains('-'), "a run id: {started}");
    assert!(!std::env::temp_dir().join(format!("hil-bench-{id}")).exists(), "the run folder of {id} is gone");
    let left: Vec<_> = std::fs::read_dir(&*dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|name| name.contains(".tmp"))
        .collect();
    assert!(left.is_empty(), "temporary files left: {left:?}");
}

#[test]
fn a_soak_started_with_sigint_ignored_still_stops_at_sigint() {
    let dir = scratch("int-ignored");
    let report = dir.join("r.json");
    let mut command = Command::new(bin("hil-bench"));
    command.args(["soak", "--duration", "30s", "--load", "0", "--report", report.to_str().unwrap()]);
    // As a background job of a script: SIGINT arrives ignored.
    // SAFETY: signal() is async-signal-safe; the closure runs between fork and exec.
    unsafe {
        use std::os::unix::process::CommandExt;
        command.pre_exec(|| {
            libc::signal(libc::SIGINT, libc::SIG_IGN);
            Ok(())
        });
    }
    let mut bench = Reaped(command.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap());
    let rest = wait_for_line(&mut bench.0, "hil-bench soak:");
    std::thread::sleep(Duration::from_millis(500));
    let (code, took) = signal_and_wait(&mut bench.0, libc::SIGINT);
    let stderr = rest.join().unwrap();
    assert_eq!(code, Some(130), "{stderr}");
    assert!(took < Duration::from_secs(10), "stopped {took:?} after the signal");
    assert_eq!(json(&report)["outcome"], "interrupted");
}

fn run_wrong_seq(dir: &std::path::Path, name: &str, lockstep: bool, stop_at: Option<u32>) -> (Option<i32>, String) {
    let report = dir.join(format!("{name}.json"));
    let controller = format!("{} {}", python().display(), workspace().join("tests/controllers/wrong_seq.py").display());
    let mut command = Command::new(bin("hil-bench"));
    command.args(["run", "--duration", "3", "--set", "run.lockstep_timeout_s=1", "--controller-cmd", &controller]);
    command.args(["--report", report.to_str().unwrap(), "--csv", dir.join(format!("{name}.csv")).to_str().unwrap()]);
    if lockstep {
        command.arg("--lockstep");
    }
    if let Some(n) = stop_at {
        command.env("HIL_STOP_ANSWERING_AT", n.to_string());
    }
    let out = command.output().unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    let r = json(&report);
    // A run that failed replays up to where it failed.
    hil_tests::replays_bit_for_bit(&report);
    (out.status.code(), format!("{r}\n{stdout}\n{stderr}"))
}

#[test]
fn lockstep_with_a_controller_that_answers_the_wrong_seq_fails_naming_it() {
    let dir = scratch("wrong-seq");
    let started = Instant::now();
    let (code, text) = run_wrong_seq(&dir, "plus1000", true, None);
    assert_eq!(code, Some(1), "{text}");
    assert!(started.elapsed() < Duration::from_secs(60), "ended within the timeout and seconds");
    assert!(text.contains("has not answered sample 0 within run.lockstep_timeout_s = 1 s"), "{text}");
    assert!(text.contains("its last answer was for seq 1000"), "{text}");
    assert!(text.contains("\"answers_for_unsent_samples\":1"), "counted: {text}");
}

#[test]
fn lockstep_with_a_controller_that_falls_silent_fails_naming_the_sample_in_the_safe_state() {
    let dir = scratch("silent");
    let (code, text) = run_wrong_seq(&dir, "silent", true, Some(5));
    assert_eq!(code, Some(1), "{text}");
    assert!(text.contains("has not answered sample 5 within run.lockstep_timeout_s"), "{text}");
    let r = json(&dir.join("silent.json"));
    assert!(r["safety"]["safe_state_at_s"].as_f64().is_some(), "the safe state is recorded: {}", r["safety"]);
    assert_eq!(r["deadline"]["answers_for_unsent_samples"], 0);
    // The failure ends the run where it happened: sample 5 (the one never answered, in the
    // safe state) is the last one stepped and counted, whatever the timing of STOP.
    let rows = hil_tests::csv_rows(&dir.join("silent.csv"));
    assert_eq!(rows.len(), 6, "samples 0-5 and nothing after: {text}");
    assert_eq!(r["samples_recorded"], 6, "{text}");
    assert_eq!(r["plant_records_sent"], 6, "{text}");
    let d = &r["deadline"];
    assert_eq!((d["misses"].as_u64(), d["never_answered"].as_u64()), (Some(1), Some(1)), "{d}");
    // The text says what went unanswered, with no deadline (lockstep waits: nothing is late).
    let said = "lockstep (the plant waits for each answer: no deadline): 1 of 6 samples without an answer applied, 1 never answered, first [5]";
    assert!(text.contains(said), "{text}");
    assert!(!text.contains("  deadline ") && !text.contains(" bursts (longest"), "{text}");
    let hop = |name: &str| r["hops"].as_array().unwrap().iter().find(|h| h["name"] == name).unwrap()["count"].clone();
    assert_eq!(hop("loop_sample_to_applied"), 5, "{text}");
    assert_eq!(hop("loop_sample_to_answer"), 5, "{text}");
    // Lockstep keeps no schedule: no wake-up lateness, and no span read as clocks disagreeing.
    assert_eq!(hop("plant_wakeup_lateness"), 0, "{text}");
    assert!(r["hops"].as_array().unwrap().iter().all(|h| h["not_positive"] == 0), "{text}");
    // No answer came late: nothing to be the worst lateness.
    assert!(d["worst_lateness_us"].is_null(), "{d}");
    // Ended by the safe state, which it was told, not a death.
    let plant = r["processes"].as_array().unwrap().iter().find(|p| p["name"] == "plant-proc").unwrap().clone();
    assert_eq!((plant["died"].as_bool(), plant["exit_code"].as_i64()), (Some(false), Some(0)), "{plant}");
}

#[test]
fn real_time_with_a_controller_that_answers_an_unsent_seq_counts_it_and_fails() {
    let dir = scratch("unsent-rt");
    let (code, text) = run_wrong_seq(&dir, "rt", false, None);
    assert_eq!(code, Some(1), "{text}");
    let r = json(&dir.join("rt.json"));
    assert!(r["deadline"]["answers_for_unsent_samples"].as_u64().unwrap() >= 1, "{text}");
    assert!(r["outcome"].as_str().unwrap().contains("answered seq 1000 at sample 0, a sample never sent"), "{text}");
}

/// `hil-bench join` asking a bench that is not there (yet): Ctrl-C ends it and its link at once.
#[test]
fn ctrl_c_while_joining_ends_join_and_its_link() {
    let marker = "ctrl-c-join-613";
    let mut join = spawn(&["join", "tcp/127.0.0.1:7613", "--token", marker, "--timeout", "60s"]);
    let until = Instant::now() + Duration::from_secs(30);
    while processes_with(marker).len() < 2 && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(processes_with(marker).len(), 2, "hil-bench join and its remote-link");
    std::thread::sleep(Duration::from_millis(300));
    let (code, took) = signal_and_wait(&mut join.0, libc::SIGINT);
    assert_eq!(code, Some(130), "128 + SIGINT");
    assert!(took < Duration::from_secs(5), "stopped {took:?} after the signal");
    let mut said = String::new();
    std::io::Read::read_to_string(&mut join.0.stderr.take().unwrap(), &mut said).unwrap();
    assert!(said.contains("interrupted by SIGINT while joining"), "{said}");
    assert_eq!(processes_with(marker), Vec::<String>::new(), "the link is gone with it");
}

/// A bench waiting for a remote target: Ctrl-C ends the run and its link, with a report.
#[test]
fn ctrl_c_while_the_bench_waits_for_a_target_reports_and_leaves_nothing() {
    let dir = scratch("int-remote-wait");
    let report = dir.join("r.json");
    let marker = "ctrl-c-wait-613";
    let mut bench = spawn(&[
        "run",
        "--controller",
        "remote",
        "--listen",
        "tcp/127.0.0.1:7614",
        "--token",
        marker,
        "--report",
        report.to_str().unwrap(),
    ]);
    let stderr = wait_for_line(&mut bench.0, "waiting for a target");
    std::thread::sleep(Duration::from_millis(300));
    let children = children_of(bench.0.id());
    assert!(!children.is_empty(), "hil-bench started its processes");
    let (code, took) = signal_and_wait(&mut bench.0, libc::SIGINT);
    assert_eq!(code, Some(130), "128 + SIGINT");
    assert!(took < Duration::from_secs(5), "stopped {took:?} after the signal");
    let said = stderr.join().unwrap();
    let r = json(&report);
    assert_eq!(r["outcome"], "interrupted", "{said}");
    assert_eq!(r["interruption"]["signal"], "SIGINT");
    assert_eq!(r["samples_recorded"], 0);
    let left: Vec<u32> =
        children.into_iter().filter(|pid| std::path::Path::new(&format!("/proc/{pid}")).exists()).collect();
    assert!(left.is_empty(), "the plant and the link are gone: {left:?} are not\n{said}");
}

/// The processes whose parent is `pid`.
fn children_of(pid: u32) -> Vec<u32> {
    std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .filter(|child| {
            let stat = std::fs::read_to_string(format!("/proc/{child}/stat")).unwrap_or_default();
            // pid (comm) state ppid ...: the comm may hold spaces, so read after its ')'.
            stat.rsplit_once(')').and_then(|(_, rest)| rest.split_whitespace().nth(1)?.parse::<u32>().ok()) == Some(pid)
        })
        .collect()
}
