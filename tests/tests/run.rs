//! `hil-bench run`: the real processes over iceoryx2, as a user runs them. No timing is
//! asserted: only counts, equalities and what the safety logic did.

use bench::csv::read_rows;
use hil_tests::{Reaped, bin, child_pid, hil_bench, json, scratch, wait_for_start};
use std::process::{Command, Stdio};
use std::time::Duration;

#[test]
fn lockstep_equals_sim_byte_for_byte() {
    let dir = scratch("lockstep");
    for (name, sets) in [("default", vec![]), ("frictionless", vec!["--set", "plant.mu=0"])] {
        let (run_csv, sim_csv) = (dir.join(format!("{name}-run.csv")), dir.join(format!("{name}-sim.csv")));
        let mut run_args = vec!["run", "--lockstep", "--csv", run_csv.to_str().unwrap()];
        run_args.extend(&sets);
        assert!(hil_bench(&run_args).status.success());
        let mut sim_args = vec!["sim", "--csv", sim_csv.to_str().unwrap()];
        sim_args.extend(&sets);
        assert!(hil_bench(&sim_args).status.success());
        let (a, b) = (std::fs::read(&run_csv).unwrap(), std::fs::read(&sim_csv).unwrap());
        assert!(a == b, "{name}: run --lockstep and sim differ");
        assert_eq!(read_rows(&String::from_utf8(a).unwrap()).unwrap().len(), 200);
    }
}

#[test]
fn a_real_time_run_fills_every_histogram() {
    let dir = scratch("realtime");
    let report = dir.join("report.json");
    let out =
        hil_bench(&["run", "--duration", "2", "--report", report.to_str().unwrap(), "--set", "plant.x0=[0,0,0.2,0]"]);
    assert!(out.status.success());
    let r = json(&report);
    let samples = 40; // 2 s at 0.05 s
    assert_eq!(r["samples_recorded"], samples);
    let misses = r["deadline"]["misses"].as_u64().unwrap();
    let never_answered = r["deadline"]["never_answered"].as_u64().unwrap();
    let hops = r["hops"].as_array().unwrap();
    assert_eq!(hops.len(), 9);
    for hop in hops {
        let (name, count) = (hop["name"].as_str().unwrap(), hop["count"].as_u64().unwrap());
        // Every sample wakes the plant; every answer that came is timed, late ones too; the
        // other hops time the answers applied in time.
        let expected = match name {
            "plant_wakeup_lateness" => samples,
            "loop_sample_to_answer" => samples - never_answered,
            _ => samples - misses,
        };
        assert_eq!(count, expected, "{name}");
        assert!(hop["min_us"].as_f64().unwrap() <= hop["p50_us"].as_f64().unwrap());
        assert!(hop["p50_us"].as_f64().unwrap() <= hop["max_us"].as_f64().unwrap());
        let hlog = dir.join(format!("report.{name}.hlog"));
        let text = std::fs::read_to_string(&hlog).unwrap();
        assert!(text.contains("#[StartTime:") && text.lines().any(|l| l.starts_with("Tag=")), "{hlog:?}");
    }
    assert!(hops.iter().any(|h| h["name"].as_str().unwrap().contains("loop")));
    assert_eq!(r["config"]["mpc"]["np"], 15);
    let procs = r["processes"].as_array().unwrap();
    assert!(procs.iter().all(|p| p["ended"] == "exited 0" && p["died"] == false), "{procs:?}");
}

#[test]
fn killing_the_controller_brings_the_safe_state_and_the_next_run_starts_cleanly() {
    let dir = scratch("kill");
    let (report, csv) = (dir.join("report.json"), dir.join("run.csv"));
    let mut bench = Reaped(
        Command::new(bin("hil-bench"))
            .args(["run", "--duration", "6", "--report", report.to_str().unwrap(), "--csv", csv.to_str().unwrap()])
            .args(["--set", "plant.x0=[0,0,0.2,0]"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let controller = child_pid(bench.0.id(), "controller-proc");
    // 1.5 s into the run, however long the processes took to connect.
    let stderr = wait_for_start(&mut bench.0);
    std::thread::sleep(Duration::from_millis(1500));
    // SAFETY: sending SIGKILL to a pid we just looked up.
    assert_eq!(unsafe { libc::kill(controller as i32, libc::SIGKILL) }, 0);
    let status = bench.0.wait().unwrap();
    let mut stdout = String::new();
    std::io::Read::read_to_string(&mut bench.0.stdout.take().unwrap(), &mut stdout).unwrap();
    let stderr = stderr.join().unwrap();
    eprintln!("status {status}\nstdout:\n{stdout}\nstderr:\n{stderr}");
    assert!(!status.success(), "the bench must fail");
    assert!(stdout.contains("controller-proc died") && stderr.contains("controller-proc"));

    let r = json(&report);
    let died: Vec<_> = r["processes"].as_array().unwrap().iter().filter(|p| p["died"] == true).collect();
    assert_eq!(died.len(), 1);
    assert_eq!(died[0]["name"], "controller-proc");
    assert_eq!(died[0]["ended"], "killed by signal 9");
    let rows = read_rows(&std::fs::read_to_string(&csv).unwrap()).unwrap();
    assert!(rows.len() < 120 && rows.len() > 20, "{} rows", rows.len());
    // The plant ends at zero force: the safe state reached it.
    assert_eq!(rows.last().unwrap().force_n, 0.0, "last rows {:?}", &rows[rows.len().saturating_sub(3)..]);

    // The killed node's shared memory is cleaned up by the next run, which succeeds.
    let out = hil_bench(&["run", "--duration", "1"]);
    assert!(out.status.success());
}

#[test]
fn two_benches_at_once_do_not_see_each_other() {
    let dir = scratch("two");
    let runs: Vec<_> = ["0.2", "0.5"]
        .iter()
        .map(|theta| {
            let csv = dir.join(format!("run-{theta}.csv"));
            let child = Command::new(bin("hil-bench"))
                .args(["run", "--lockstep", "--duration", "5", "--csv", csv.to_str().unwrap()])
                .args(["--x0".to_string(), format!("0,0,{theta},0")].iter().map(String::as_str).collect::<Vec<_>>())
                .stdout(Stdio::null())
                .spawn()
                .unwrap();
            (theta, csv, child)
        })
        .collect();
    for (theta, csv, mut child) in runs {
        assert!(child.wait().unwrap().success(), "run from {theta}");
        let sim = dir.join(format!("sim-{theta}.csv"));
        let x0 = format!("0,0,{theta},0");
        assert!(hil_bench(&["sim", "--duration", "5", "--x0", &x0, "--csv", sim.to_str().unwrap()]).status.success());
        assert!(std::fs::read(&csv).unwrap() == std::fs::read(&sim).unwrap(), "run from {theta} saw foreign samples");
    }
}

#[test]
fn sigint_and_sigterm_stop_the_run_and_it_still_reports() {
    let dir = scratch("signal");
    for (signal, name) in [(libc::SIGINT, "int"), (libc::SIGTERM, "term")] {
        let (report, csv) = (dir.join(format!("{name}.json")), dir.join(format!("{name}.csv")));
        let mut bench = Reaped(
            Command::new(bin("hil-bench"))
                .args(["run", "--duration", "10", "--report", report.to_str().unwrap(), "--csv", csv.to_str().unwrap()])
                .args(["--set", "plant.x0=[0,0,0.2,0]"])
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap(),
        );
        // 1.5 s into the run, however long the processes took to connect.
        let stderr = wait_for_start(&mut bench.0);
        std::thread::sleep(Duration::from_millis(1500));
        // SAFETY: signalling our own child.
        assert_eq!(unsafe { libc::kill(bench.0.id() as i32, signal) }, 0);
        let status = bench.0.wait().unwrap();
        eprintln!("{name}: status {status}\n{}", stderr.join().unwrap());
        assert!(!status.success());
        let r = json(&report);
        assert_eq!(r["outcome"], "interrupted");
        let recorded = r["samples_recorded"].as_u64().unwrap();
        assert!(recorded > 10 && recorded < 200, "{recorded} samples");
        // Both processes were stopped in order, not killed.
        assert!(r["processes"].as_array().unwrap().iter().all(|p| p["ended"] == "exited 0"), "{}", r["processes"]);
        assert_eq!(read_rows(&std::fs::read_to_string(&csv).unwrap()).unwrap().len() as u64, recorded);
    }
}

#[test]
fn changing_the_control_period_alone_works_for_sim_run_and_reproduce() {
    let dir = scratch("period");
    // The deadline (and every key tied to the period) follows mpc.dt_s unless it is set.
    assert!(hil_bench(&["sim", "--set", "mpc.dt_s=0.01", "--duration", "2"]).status.success());
    let report = dir.join("report.json");
    let out = hil_bench(&[
        "run",
        "--set",
        "mpc.dt_s=0.01",
        "--duration",
        "1",
        "--x0",
        "0,0,0.1,0",
        "--report",
        report.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    let r = json(&report);
    assert_eq!(r["deadline"]["deadline_us"], 5000.0, "half the 10 ms period");
    assert_eq!(r["samples_recorded"], 100);
    let results = dir.join("results");
    let out = hil_bench(&[
        "reproduce",
        "--quick",
        "--model",
        "lagrange",
        "--set",
        "mpc.dt_s=0.02",
        "--out",
        results.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    assert!(std::fs::read_to_string(results.join("report.md")).unwrap().contains("dt = 0.02 s"));
    // A deadline the user gave that the new period cannot hold is still refused, by name.
    let out = hil_bench(&["sim", "--set", "run.deadline_us=25000", "--set", "mpc.dt_s=0.01"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("run.deadline_us"));
}

#[test]
fn each_process_uses_at_most_one_cpu_over_its_life() {
    let dir = scratch("cpu");
    for (name, extra) in [("lockstep", &["--lockstep"][..]), ("real-time", &[][..])] {
        let report = dir.join(format!("{name}.json"));
        let mut args = vec!["run", "--duration", "1", "--x0", "0,0,0.2,0", "--report", report.to_str().unwrap()];
        args.extend(extra);
        assert!(hil_bench(&args).status.success(), "{name}");
        let r = json(&report);
        for p in r["processes"].as_array().unwrap() {
            // Single-threaded loops (no keep_cpu_awake spinner): the share of one CPU over the
            // interval the CPU time covers can never pass 100 %.
            let (cpu_s, life_s, percent) =
                (p["cpu_s"].as_f64().unwrap(), p["life_s"].as_f64().unwrap(), p["cpu_percent"].as_f64().unwrap());
            assert!(cpu_s <= life_s && (0.0..=100.0).contains(&percent), "{name}: {p}");
            assert!((percent - 100.0 * cpu_s / life_s).abs() < 1e-9, "{name}: {p}");
        }
    }
}

#[test]
fn the_hlog_files_hold_one_interval_per_hlog_interval_read_back_with_python_hdrh() {
    let dir = scratch("hlog");
    let report = dir.join("r.json");
    // 5 s in intervals of 250 ms: 20 intervals per hop, as a 20 s run in 1 s intervals.
    let out = hil_bench(&[
        "run",
        "--x0",
        "0,0,0.3,0",
        "--duration",
        "5",
        "--hlog-interval",
        "250ms",
        "--report",
        report.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r = json(&report);
    // Python's hdrh reads each log back: the number of intervals, and the values in all of them.
    let script = r#"
import glob, json, sys
from hdrh.histogram import HdrHistogram
from hdrh.log import HistogramLogReader
counts = {}
for path in glob.glob(sys.argv[1] + ".*.hlog"):
    reader = HistogramLogReader(path, HdrHistogram(1, 3600 * 10**9, 3))
    intervals, values = 0, 0
    while (h := reader.get_next_interval_histogram()) is not None:
        intervals, values = intervals + 1, values + h.get_total_count()
    counts[path.rsplit(".", 2)[-2]] = [intervals, values]
print(json.dumps(counts))
"#;
    let stem = dir.join("r");
    let read = Command::new(hil_tests::python()).args(["-c", script, stem.to_str().unwrap()]).output().unwrap();
    assert!(read.status.success(), "{}", String::from_utf8_lossy(&read.stderr));
    let counts: serde_json::Value = serde_json::from_slice(&read.stdout).unwrap();
    let hops = r["hops"].as_array().unwrap();
    assert_eq!(counts.as_object().unwrap().len(), hops.len(), "one log per hop: {counts}");
    for hop in hops {
        let name = hop["name"].as_str().unwrap();
        let [intervals, values] = [0, 1].map(|i| counts[name][i].as_u64().unwrap());
        // Every interval with a value; a hop that missed a whole interval may have one less.
        assert!((19..=21).contains(&intervals), "{name}: {intervals} intervals");
        assert_eq!(values, hop["count"].as_u64().unwrap(), "{name}: the intervals hold every value of the run");
    }
}

/// A hop that measures nothing in the run's last seconds (a controller stalled from 1 s on: no
/// solve after it) still has an interval for each of them: the log's timeline runs to the run's
/// end (a 100 s run's solve log had 24 intervals once its force timeout latched at 24 s).
#[test]
fn a_hop_silent_at_the_end_of_the_run_has_its_intervals_to_the_end() {
    let dir = scratch("hlog-silent-end");
    let report = dir.join("r.json");
    let out = hil_bench(&[
        "run",
        "--duration",
        "5",
        "--hlog-interval",
        "250ms",
        "--fault",
        "stall:controller@1s+10s",
        "--set",
        "run.force_timeout_fails=false",
        "--report",
        report.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let solve = std::fs::read_to_string(dir.join("r.solve.hlog")).unwrap();
    let intervals = solve.lines().filter(|l| l.starts_with("Tag=solve,")).count();
    assert_eq!(intervals, 20, "5 s in 250 ms intervals, the stalled 4 s included");
}

/// The timing records beside the CSV: row for row, and the suite's check of every run against
/// them ([`hil_tests::records_agree`]) fails on a report that says another count.
#[test]
fn a_real_time_run_writes_its_timing_records_and_a_report_that_disagrees_is_caught() {
    let dir = scratch("timing");
    let (report, csv) = (dir.join("r.json"), dir.join("r.csv"));
    let args = ["run", "--duration", "1", "--report", report.to_str().unwrap(), "--csv", csv.to_str().unwrap()];
    assert!(hil_bench(&args).status.success(), "checked by records_agree on the way");
    let timing = bench::timing::read_rows(&std::fs::read_to_string(dir.join("r.timing.csv")).unwrap()).unwrap();
    assert_eq!(timing.len(), 20);
    for (k, t) in timing.iter().enumerate() {
        assert_eq!(t.scheduled_ns, k as i64 * 50_000_000, "sample {k} due at k dt");
        assert!(t.woke_ns >= t.scheduled_ns, "sample {k} woke before it was due: {t:?}");
        if !t.missed {
            let (sent, applied) = (t.answer_sent_ns.unwrap(), t.applied_ns.unwrap());
            assert!(t.woke_ns <= sent && sent <= applied, "sample {k}: woke, answered, applied in order: {t:?}");
        }
    }
    // A report one miss off, or one sample off, is refused by the check.
    for (path, bump) in [("/deadline/misses", 1), ("/samples_recorded", 1)] {
        let mut r = json(&report);
        let v = r.pointer_mut(path).unwrap();
        *v = serde_json::json!(v.as_u64().unwrap() + bump);
        let tampered = dir.join("tampered.json");
        std::fs::write(&tampered, r.to_string()).unwrap();
        let caught = std::panic::catch_unwind(|| hil_tests::records_agree(&tampered, &csv));
        assert!(caught.is_err(), "{path} + {bump} went unnoticed");
    }
}

/// `hil-bench config` keeps what the user gave: a key set to the value it would follow to is
/// written as a key (it was a comment, so the saved file run at another period moved it), and
/// so is a file's (the 1 kHz preset's deadline_us = 500.0); an untouched derived key stays a
/// comment and follows.
#[test]
fn config_writes_every_key_the_user_gave_as_a_key() {
    let dir = scratch("config-keeps");
    let out = hil_bench(&["config", "--set", "run.deadline_us=25000"]);
    assert!(out.status.success());
    let saved = String::from_utf8(out.stdout).unwrap();
    assert!(saved.lines().any(|l| l == "deadline_us = 25000.0"), "{saved}");
    let file = dir.join("saved.toml");
    std::fs::write(&file, &saved).unwrap();
    let out = hil_bench(&["config", "--config", file.to_str().unwrap(), "--set", "mpc.dt_s=0.1"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let slower = String::from_utf8(out.stdout).unwrap();
    assert!(slower.lines().any(|l| l == "deadline_us = 25000.0"), "kept at 0.1 s: {slower}");
    assert!(slower.contains("# force_timeout_s = 0.4  (follows mpc.dt_s"), "{slower}");
    let preset = hil_tests::workspace().join("configs/1khz.toml");
    let out = hil_bench(&["config", "--config", preset.to_str().unwrap()]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.lines().any(|l| l == "deadline_us = 500.0"), "{text}");
}

#[test]
fn a_csv_the_disk_refuses_fails_the_run_and_its_report_is_written() {
    // It exited 0, the report saying "completed" and the lost CSV said in a line of stderr.
    if !std::path::Path::new("/dev/full").exists() {
        eprintln!("skipped: no /dev/full here");
        return;
    }
    let dir = scratch("csv-full");
    let report = dir.join("r.json");
    let out = hil_bench(&[
        "run",
        "--lockstep",
        "--duration",
        "1",
        "--csv",
        "/dev/full",
        "--report",
        report.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert_eq!(stderr.matches("error:").count(), 1, "one message: {stderr}");
    assert!(stderr.contains("writing /dev/full: No space left on device"), "{stderr}");
    let r = json(&report);
    assert_eq!(r["samples_recorded"], 20, "the report is written, whole");
    assert!(String::from_utf8_lossy(&out.stdout).contains("20 of 20 samples"), "and the summary printed");
    // The report lost: the summary is printed all the same (it was lost with it).
    let csv = dir.join("r.csv");
    let out =
        hil_bench(&["run", "--lockstep", "--duration", "1", "--csv", csv.to_str().unwrap(), "--report", "/dev/full"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("20 of 20 samples"), "the summary printed: {stderr}");
    assert_eq!(read_rows(&std::fs::read_to_string(&csv).unwrap()).unwrap().len(), 20, "the CSV whole");
}

#[test]
fn a_run_folder_left_by_a_killed_bench_is_removed_by_the_next_run() {
    // A hil-bench killed by SIGKILL leaves its run folder in the temporary folder; no later run
    // removed it. A pid that has just ended is the dead bench's.
    let mut gone = Command::new("true").spawn().unwrap();
    let pid = gone.id();
    gone.wait().unwrap();
    let left = std::env::temp_dir().join(format!("hil-bench-{pid}-123456"));
    std::fs::create_dir_all(&left).unwrap();
    std::fs::write(left.join("config.toml"), "").unwrap();
    // One of a live process (this test's) is not touched.
    let alive = std::env::temp_dir().join(format!("hil-bench-{}-654321", std::process::id()));
    std::fs::create_dir_all(&alive).unwrap();
    let out = hil_bench(&["run", "--lockstep", "--duration", "0.1"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(!left.exists(), "{} is removed", left.display());
    assert!(alive.exists(), "{} (a live pid's) stays", alive.display());
    std::fs::remove_dir_all(&alive).unwrap();
}
