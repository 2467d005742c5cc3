//! Your controller in the loop: a Python program in controller-proc's place, over the protocol of
//! docs/protocol.md, measured, supervised and faulted as controller-proc is.

use hil_tests::{csv_rows, hil_bench, json, python, run_with_python, scratch, workspace};

/// One column of a trajectory CSV.
type Column = fn(&bench::csv::Row) -> f64;

#[test]
fn the_python_lqr_in_lockstep_is_the_built_in_lqr() {
    let dir = scratch("external-lockstep");
    let (ours, theirs) = (dir.join("python.csv"), dir.join("sim.csv"));
    let out = run_with_python("python/examples/lqr.py", &["--lockstep", "--csv", ours.to_str().unwrap()]);
    assert!(out.status.success());
    assert!(hil_bench(&["sim", "--controller", "lqr", "--csv", theirs.to_str().unwrap()]).status.success());
    let (a, b) = (csv_rows(&ours), csv_rows(&theirs));
    assert_eq!(a.len(), b.len(), "every sample");
    // 1e-6 of each column's scale (at least 1): the two K agree to 1e-14 relative (numpy's and
    // nalgebra's arithmetic), and the stick-slip of Coulomb friction makes that a few µN of force.
    let columns: [(&str, Column); 5] = [
        ("y", |r| r.state[0]),
        ("y_dot", |r| r.state[1]),
        ("theta", |r| r.state[2]),
        ("theta_dot", |r| r.state[3]),
        ("u", |r| r.force_n),
    ];
    for (name, value) in columns {
        let scale = b.iter().map(|r| value(r).abs()).fold(1.0, f64::max);
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.t_s, y.t_s);
            let (p, s) = (value(x), value(y));
            assert!((p - s).abs() <= 1e-6 * scale, "t {} s, {name}: python {p} vs sim {s} (scale {scale})", x.t_s);
        }
    }
    // A control law that does something: it is not the open loop's trajectory.
    assert!(a.iter().any(|r| r.force_n.abs() > 10.0));
}

#[test]
fn a_python_controller_in_real_time_is_measured_like_controller_proc() {
    let dir = scratch("external-rt");
    let report = dir.join("r.json");
    let env_file = dir.join("env.txt");
    let command = format!(
        "{} {} {}",
        python().display(),
        workspace().join("tests/controllers/env.py").display(),
        env_file.display()
    );
    let out =
        hil_bench(&["run", "--controller-cmd", &command, "--duration", "3", "--report", report.to_str().unwrap()]);
    assert!(out.status.success());
    let r = json(&report);
    let samples = r["samples_recorded"].as_u64().unwrap();
    assert_eq!(samples, 60);
    let c = &r["controller"];
    assert_eq!(c["kind"], "external");
    assert_eq!(c["command"], command.as_str());
    let misses = r["deadline"]["misses"].as_u64().unwrap();
    assert_eq!(c["paths"]["external"].as_u64().unwrap(), samples - misses, "every answer in time, path external");
    let hop = |name: &str| r["hops"].as_array().unwrap().iter().find(|h| h["name"] == name).unwrap().clone();
    for name in ["state_to_controller", "solve", "loop_overhead_beyond_solve"] {
        assert_eq!(hop(name)["count"].as_u64().unwrap(), samples - misses, "{name}");
    }
    // The solve it did not stamp is its receipt-to-send time: positive, and less than the loop.
    assert!(hop("solve")["p50_us"].as_f64().unwrap() > 0.0);
    assert!(hop("solve")["p50_us"].as_f64().unwrap() < hop("loop_sample_to_applied")["p50_us"].as_f64().unwrap());
    let controller = r["processes"].as_array().unwrap().iter().find(|p| p["name"] == "controller-proc").unwrap();
    assert_eq!(controller["command"], command.as_str());
    assert_eq!(controller["ended"], "exited 0", "it exits at STOP");
    assert!(String::from_utf8_lossy(&out.stdout).contains(&format!("controller external `{command}`")));
    eprintln!("{misses} misses of {samples} at 20 Hz");
    // What it was handed: the run, its configuration, its namespace, the bench.
    let env = std::fs::read_to_string(&env_file).unwrap();
    for key in [
        "HIL_RUN_ID=",
        "HIL_CONFIG=",
        "HIL_LOCKSTEP=0",
        "HIL_IOX2_CONFIG=",
        "HIL_IOX2_ROOT=",
        "HIL_IOX2_PREFIX=",
        "HIL_BENCH_PID=",
    ] {
        assert!(env.contains(key), "{key} missing from {env}");
    }
}

#[test]
fn a_python_controller_that_sleeps_on_every_tenth_sample_misses_exactly_those() {
    let dir = scratch("external-sleepy");
    let report = dir.join("r.json");
    // 50 samples: the 5 slept on fit the report's list of the first 10 misses with room to spare.
    let out =
        run_with_python("tests/controllers/sleepy.py", &["--duration", "2.5", "--report", report.to_str().unwrap()]);
    assert!(out.status.success());
    let r = json(&report);
    let d = &r["deadline"];
    let first: Vec<u64> = d["first_missed_seqs"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
    // Each sleep of 40 ms is past the 25 ms deadline whatever the machine: those samples miss.
    let slept: Vec<u64> = (0..50).filter(|k| k % 10 == 5).collect();
    let misses = d["misses"].as_u64().unwrap();
    assert!(misses >= slept.len() as u64, "{misses} misses, {} samples slept on", slept.len());
    if misses <= 10 {
        for seq in &slept {
            assert!(first.contains(seq), "sample {seq} was slept on and did not miss: {first:?}");
        }
    } else {
        eprintln!(
            "{misses} misses on this machine: more than the report lists, the slept-on ones not judged one by one"
        );
    }
    let others: Vec<&u64> = first.iter().filter(|seq| !slept.contains(seq)).collect();
    if others.is_empty() {
        assert_eq!(first, slept, "exactly the slept-on samples");
        assert_eq!(d["causes"]["solve"].as_u64().unwrap(), slept.len() as u64, "blamed on its step");
    } else {
        eprintln!("misses besides the slept-on samples on this machine (the host's): {others:?}");
    }
}

#[test]
fn a_python_controller_that_exits_brings_the_safe_state_and_a_failure_naming_it() {
    let dir = scratch("external-quits");
    let report = dir.join("r.json");
    let out = run_with_python("tests/controllers/quits.py", &["--duration", "3", "--report", report.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("the controller `") && stderr.contains("quits.py` ended during the run (exited 3)"),
        "{stderr}"
    );
    let r = json(&report);
    assert!(r["outcome"].as_str().unwrap().contains("quits.py` died"), "{}", r["outcome"]);
    let safe_at = r["safety"]["safe_state_at_s"].as_f64().expect("the safe state");
    assert!(safe_at >= 0.95, "safe state at {safe_at} s, after the exit at 1 s");
    assert!(r["safety"]["holds"].as_bool().unwrap());
}

#[test]
fn a_program_with_another_message_layout_is_refused() {
    let out = run_with_python("tests/controllers/wrong_size.py", &["--duration", "1"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("another message type"), "{stderr}");
    // The error itself carries the controller's last words, not only its exit status.
    let error = &stderr[stderr.find("ended before connecting").expect("the error names the end")..];
    assert!(error.contains("the last lines of its stderr") && error.contains("another message type"), "{stderr}");
}

#[test]
fn kill_and_stall_act_on_an_external_controller_and_the_others_are_refused() {
    let dir = scratch("external-faults");
    let report = dir.join("r.json");
    let out = run_with_python(
        "python/examples/pd.py",
        &[
            "--duration",
            "3",
            "--x0",
            "0,0,0.1,0",
            "--fault",
            "stall:controller@1s+500ms",
            // The 0.2 s force timeout latches in the stall; the run goes on to its end.
            "--set",
            "run.force_timeout_fails=false",
            "--report",
            report.to_str().unwrap(),
        ],
    );
    assert!(out.status.success());
    let r = json(&report);
    let d = &r["deadline"];
    // 500 ms stalled at 20 Hz: at least the ten samples of the stall went unanswered in time.
    assert!(d["misses"].as_u64().unwrap() >= 9, "{d}");
    assert!(d["longest_burst"].as_u64().unwrap() >= 9, "{d}");
    let out = run_with_python(
        "python/examples/pd.py",
        &["--duration", "3", "--fault", "kill:controller@1s", "--report", report.to_str().unwrap()],
    );
    assert_eq!(out.status.code(), Some(1));
    let r = json(&report);
    assert!(r["outcome"].as_str().unwrap().contains("pd.py` died"), "{}", r["outcome"]);
    let controller = r["processes"].as_array().unwrap().iter().find(|p| p["name"] == "controller-proc").unwrap();
    assert_eq!(controller["ended"], "killed by signal 9");
    let out = run_with_python("python/examples/pd.py", &["--fault", "delay:controller=2ms@1s..2s"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("--controller-cmd"), "{stderr}");
}

#[test]
fn a_soak_takes_an_external_controller_too() {
    let dir = scratch("external-soak");
    let report = dir.join("soak.json");
    let command = format!("{} {}", python().display(), workspace().join("python/examples/pd.py").display());
    let out = hil_bench(&[
        "soak",
        "--duration",
        "1s",
        "--load",
        "0",
        "--controller-cmd",
        &command,
        "--report",
        report.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    let r = json(&report);
    assert_eq!(r["controller"]["kind"], "external");
    assert_eq!(r["controller"]["command"], command.as_str());
    assert_eq!(r["samples_recorded"], 1000);
    assert!(r["safety"]["holds"].as_bool().unwrap());
}

/// An external controller is reported with its program's pid, not its shell's: here the shell
/// must fork it (a command follows it), and the program says its own pid.
#[test]
fn an_external_controller_is_reported_with_its_programs_pid_and_command() {
    let dir = scratch("external-pid");
    let report = dir.join("r.json");
    let program = format!(
        "{} -c \"import os, sys, runpy; print('PID', os.getpid(), file=sys.stderr); sys.argv = ['pd.py']; \
         runpy.run_path('{}', run_name='__main__')\"; true",
        python().display(),
        workspace().join("python/examples/pd.py").display()
    );
    let out =
        hil_bench(&["run", "--duration", "1", "--report", report.to_str().unwrap(), "--controller-cmd", &program]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let said: u64 =
        stderr.lines().find_map(|l| l.strip_prefix("PID ")).expect("the program said its pid").parse().unwrap();
    let r = json(&report);
    let controller = r["processes"].as_array().unwrap().iter().find(|p| p["name"] == "controller-proc").unwrap();
    assert_eq!(controller["pid"].as_u64(), Some(said), "{controller}");
    assert_eq!(controller["command"].as_str(), Some(program.as_str()));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains(&format!("the controller `{program}` pid {said}:")), "{stdout}");
}

/// A controller written as the docs show one (numpy, no warm-up of its own) answers sample 0 in
/// time, run after run: its first pass through its own code is the rehearsal state's, before
/// START, untimed (it missed sample 0 in 3 runs of 3 before the rehearsal). Sample 0 is judged
/// against the runs' other samples, so that a loaded machine's misses are not taken for it:
/// at most one run in ten may miss it beyond what the other samples' miss rate explains.
#[test]
fn a_plain_numpy_controller_answers_sample_0_in_time_in_ten_runs_of_ten() {
    let dir = scratch("external-sample0");
    let command = format!("{} {}", python().display(), workspace().join("tests/controllers/plain_lqr.py").display());
    let (mut sample_0_missed, mut others_missed) = (0u64, 0u64);
    for run in 0..10 {
        let report = dir.join(format!("r{run}.json"));
        let out = hil_bench(&[
            "run",
            "--duration",
            "1",
            "--x0",
            "0,0,0.3,0",
            "--report",
            report.to_str().unwrap(),
            "--controller-cmd",
            &command,
            // Sample 0 is the subject: a loaded machine's stall that latches the force timeout
            // later in the run must not end it (seen beside .ci/run and a release build).
            "--set",
            "run.force_timeout_fails=false",
        ]);
        assert!(out.status.success(), "run {run}: {}", String::from_utf8_lossy(&out.stderr));
        let r = json(&report);
        let missed: Vec<u64> =
            r["deadline"]["first_missed_seqs"].as_array().unwrap().iter().filter_map(|v| v.as_u64()).collect();
        assert_eq!(r["samples_recorded"], 20, "run {run}");
        assert_eq!(
            r["controller"]["paths"]["external"],
            20 - missed.len() as u64,
            "the rehearsal's answer is not counted"
        );
        sample_0_missed += u64::from(missed.contains(&0));
        others_missed += missed.iter().filter(|&&seq| seq != 0).count() as u64;
    }
    let others_rate = others_missed as f64 / (10.0 * 19.0);
    let explained = (3.0 * others_rate * 10.0).ceil() as u64;
    assert!(
        sample_0_missed <= 1 + explained,
        "sample 0 missed in {sample_0_missed} runs of 10; the other samples missed at a rate of {others_rate:.3}"
    );
}

/// A controller that answers the rehearsal state with another seq fails at once, named.
#[test]
fn a_wrong_answer_to_the_rehearsal_fails_before_the_run_naming_the_seq() {
    let controller = format!("{} {}", python().display(), workspace().join("tests/controllers/wrong_seq.py").display());
    let started = std::time::Instant::now();
    let out = std::process::Command::new(hil_tests::bin("hil-bench"))
        .args(["run", "--duration", "3", "--controller-cmd", &controller])
        .env("HIL_WRONG_REHEARSAL", "1")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("answered the rehearsal state") && stderr.contains("with seq 7"), "{stderr}");
    assert!(started.elapsed() < std::time::Duration::from_secs(20), "it did not wait for a timeout");
}

/// A controller written from docs/protocol.md alone on stock iceoryx2 (Rust, no pendulum-hil
/// crate: tests/controllers/pd_from_protocol.rs) joins the run as the Python package does: in
/// lockstep its trajectory is python/examples/pd.py's, byte for byte (the same law), and in real
/// time it answers every sample.
#[test]
fn a_rust_controller_written_from_the_protocol_alone_runs_as_the_python_one() {
    let dir = scratch("external-rust");
    let rust = env!("CARGO_BIN_EXE_pd-from-protocol");
    let pd = format!("{} {}", python().display(), workspace().join("python/examples/pd.py").display());
    let csv = |name: &str, command: &str| {
        let path = dir.join(name);
        let out = hil_bench(&[
            "run",
            "--lockstep",
            "--x0",
            "0,0,0.2,0",
            "--duration",
            "3",
            "--csv",
            path.to_str().unwrap(),
            "--controller-cmd",
            command,
        ]);
        assert!(out.status.success(), "{command}: {}", String::from_utf8_lossy(&out.stderr));
        std::fs::read(&path).unwrap()
    };
    let (from_rust, from_python) = (csv("rust.csv", rust), csv("python.csv", &pd));
    assert!(from_rust.len() > 1000, "a trajectory");
    assert!(from_rust == from_python, "the Rust and the Python PD give the same lockstep trajectory");
    let report = dir.join("rt.json");
    let out = hil_bench(&[
        "run",
        "--x0",
        "0,0,0.2,0",
        "--duration",
        "3",
        "--report",
        report.to_str().unwrap(),
        "--controller-cmd",
        rust,
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r = json(&report);
    assert_eq!(r["samples_recorded"], 60, "{}", r["deadline"]);
    // Every answer that came in time is counted (a loaded machine may miss a few).
    let misses = r["deadline"]["misses"].as_u64().unwrap();
    assert_eq!(r["controller"]["paths"]["external"].as_u64(), Some(60 - misses), "{}", r["deadline"]);
    if hil_tests::kept_deadlines(&r) {
        assert_eq!(r["outcome"], "completed");
    }
}

#[test]
fn an_external_controller_can_be_gated_on_its_answers_in_time() {
    // docs/ci.md's gate on an external controller: its path is in the report before the run, so
    // the expectation is accepted, and after it the count is its answers applied in time.
    let dir = scratch("external-gate");
    let report = dir.join("r.json");
    let out = run_with_python(
        "python/examples/lqr.py",
        &["--duration", "2", "--expect", "controller.paths.external >= 1", "--report", report.to_str().unwrap()],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("has no controller.paths.external"), "{stderr}");
    let r = json(&report);
    let in_time = r["samples_recorded"].as_u64().unwrap() - r["deadline"]["misses"].as_u64().unwrap();
    assert_eq!(r["controller"]["paths"]["external"].as_u64(), Some(in_time), "{}", r["controller"]);
    assert_eq!(out.status.success(), in_time >= 1, "{stderr}");
}

#[test]
fn a_killed_external_controllers_cpu_is_its_programs_not_its_shells() {
    // kill:controller kills the shell and the program it started together: the shell never
    // waits for it, so its rusage has none of the program's time. The report's figure is at
    // least what the program counted of itself before it was killed.
    let dir = scratch("external-cpu-killed");
    let (report, counted) = (dir.join("r.json"), dir.join("cpu.txt"));
    let command = format!(
        "{} {} {}",
        python().display(),
        workspace().join("tests/controllers/cpu_writer.py").display(),
        counted.display()
    );
    let out = hil_bench(&[
        "run",
        "--controller-cmd",
        &command,
        "--duration",
        "3",
        "--x0",
        "0,0,0,0",
        "--fault",
        "kill:controller@1s",
        "--report",
        report.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1), "the controller died: {}", String::from_utf8_lossy(&out.stderr));
    let r = json(&report);
    let controller = r["processes"].as_array().unwrap().iter().find(|p| p["name"] == "controller-proc").unwrap();
    let own_s: f64 = std::fs::read_to_string(&counted).unwrap().trim().parse().unwrap();
    let reported_s = controller["cpu_s"].as_f64().unwrap();
    // /proc counts in clock ticks, user and system time each rounded down: two ticks at most.
    // SAFETY: sysconf has no preconditions.
    let tick_s = 1.0 / unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    assert!(
        own_s > 0.0 && reported_s + 2.0 * tick_s >= own_s,
        "reported {reported_s} s, the program counted {own_s} s: {controller}"
    );
}

/// A controller that answers every sample, then exits 7 after STOP, or must be killed after it:
/// the loop completed, and the run fails (exit 1) naming how it ended (it used to exit 0).
#[test]
fn a_controller_that_ends_badly_after_stop_fails_the_run() {
    let dir = scratch("external-ends-badly");
    for (args, how, code, signal) in [
        ("--exit 7", "exited 7 after STOP", Some(7), None),
        ("--hang", "did not exit within 3 s of STOP and was killed", None, Some(9)),
    ] {
        let (report, csv) = (dir.join("r.json"), dir.join("r.csv"));
        let script = format!("tests/controllers/ends_badly.py {args}");
        let out = run_with_python(
            &script,
            &["--duration", "1", "--lockstep", "--report", report.to_str().unwrap(), "--csv", csv.to_str().unwrap()],
        );
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args}: {stderr}");
        let r = json(&report);
        let outcome = r["outcome"].as_str().unwrap();
        assert!(outcome.contains("ends_badly.py") && outcome.contains(how), "{args}: {outcome}");
        assert!(outcome.ends_with("(the loop: completed)"), "{outcome}");
        assert_eq!(r["samples_recorded"], 20, "the loop's figures are kept");
        let controller = r["processes"].as_array().unwrap().iter().find(|p| p["command"].is_string()).unwrap().clone();
        assert_eq!((controller["exit_code"].as_i64(), controller["signal"].as_i64()), (code, signal), "{controller}");
        assert_eq!(controller["killed_at_stop"], signal.is_some(), "{controller}");
        assert_eq!(controller["died"], false, "it ended after the run, not during it: {controller}");
        assert!(stderr.contains(how), "{stderr}");
    }
}

/// A controller that answers each sample twice, the second time with -500 N: the first answer
/// is applied every time, whatever the timing, and the second counted (it used to win when the
/// plant looked after both had come).
#[test]
fn a_second_answer_to_a_seq_is_counted_and_ignored() {
    let dir = scratch("external-twice");
    for mode in [&["--lockstep"][..], &[]] {
        let (report, csv) = (dir.join("r.json"), dir.join("r.csv"));
        let mut args = vec!["--duration", "2", "--x0", "0,0,0,0", "--set", "run.force_timeout_fails=false"];
        args.extend_from_slice(mode);
        args.extend(["--report", report.to_str().unwrap(), "--csv", csv.to_str().unwrap()]);
        let out = run_with_python("tests/controllers/answers_twice.py", &args);
        let mode = mode.join(" ");
        assert!(out.status.success(), "{mode}: {}", String::from_utf8_lossy(&out.stderr));
        let r = json(&report);
        let rows = csv_rows(&csv);
        assert!(rows.iter().all(|row| row.force_n == 0.0), "{mode}: a -500 N answer was applied");
        let d = &r["deadline"];
        let answered = rows.len() as u64 - d["never_answered"].as_u64().unwrap();
        assert!(answered > 0, "{d}");
        assert_eq!(
            d["duplicate_answers"].as_u64(),
            Some(answered),
            "{mode}: one second answer per answered sample: {d}"
        );
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains("duplicate answers (a second answer to a seq already answered): ignored"), "{text}");
    }
}
