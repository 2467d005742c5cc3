//! Verdicts for CI: `--expect` on sim and run, `hil-bench test` with its summary and JUnit XML
//! (read back by junitparser), bad plans refused before anything runs, `hil-bench compare`.

use hil_tests::{hil_bench, json, scratch};
use std::path::Path;

fn write(path: &Path, text: &str) {
    std::fs::write(path, text).unwrap();
}

fn stdout(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn stderr(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn expectations_on_sim_and_run_set_the_exit_status_and_the_report_is_written_anyway() {
    let dir = scratch("plan-expect");
    for command in ["sim", "run"] {
        let report = dir.join(format!("{command}.json"));
        let mut args = vec![command, "--duration", "2", "--report", report.to_str().unwrap()];
        if command == "run" {
            args.push("--lockstep");
        }
        // From 0.8 rad the MPC pushes hard at first, within its 500 N limit: one expectation
        // true, one false.
        let both =
            [&args[..], &["--expect", "metrics.max_abs_u_n <= 500", "--expect", "metrics.max_abs_u_n < 10"]].concat();
        let out = hil_bench(&both);
        assert_eq!(out.status.code(), Some(1), "{command}: a violated expectation exits 1");
        let written = json(&report);
        let u = written["metrics"]["max_abs_u_n"].as_f64().expect("the report is complete");
        assert!(u > 10.0 && u <= 500.0, "{u}");
        let text = stdout(&out);
        assert!(
            text.contains(&format!("expect metrics.max_abs_u_n <= 500: holds (measured {u}, bound 500)")),
            "{text}"
        );
        assert!(
            text.contains(&format!("expect metrics.max_abs_u_n < 10: VIOLATED (measured {u}, bound 10)")),
            "{text}"
        );
        assert!(stderr(&out).contains("1 of 2 expectations violated"));
        let out = hil_bench(&[&args[..], &["--expect", "metrics.fell == false"]].concat());
        assert_eq!(out.status.code(), Some(0), "{command}: every expectation holds");
    }
}

#[test]
fn sim_and_lockstep_run_reports_have_the_same_metrics() {
    let dir = scratch("plan-metrics");
    let (sim, run) = (dir.join("sim.json"), dir.join("run.json"));
    let common = ["--duration", "6", "--x0", "0.1,0,0.5,0"];
    assert!(hil_bench(&[&["sim"], &common[..], &["--report", sim.to_str().unwrap()]].concat()).status.success());
    assert!(
        hil_bench(&[&["run", "--lockstep"], &common[..], &["--report", run.to_str().unwrap()]].concat())
            .status
            .success()
    );
    let (sim, run) = (json(&sim), json(&run));
    assert_eq!(sim["metrics"], run["metrics"]);
    let m = &sim["metrics"];
    // Independent of the code under test: the pendulum starts at 0.5 rad, so |theta| peaks there
    // or beyond, and it settles inside the 6 s.
    assert!(m["max_abs_theta_rad"].as_f64().unwrap() >= 0.5);
    assert!(m["settling_s"].as_f64().is_some_and(|t| t > 0.0 && t < 6.0), "{m}");
    assert_eq!(m["fell"], false);
    for key in ["mode", "samples_planned", "samples_recorded", "outcome", "control", "controller", "config"] {
        assert!(sim.get(key).is_some() && run.get(key).is_some(), "both reports have {key}");
    }
    assert_eq!(sim["control"], run["control"]);
    assert_eq!(sim["controller"]["paths"], run["controller"]["paths"], "the same steps by the same QP paths");
}

/// A plan of one passing case (a lockstep run), one failing (a sim), one skipped (an interface
/// that exists nowhere).
const PLAN: &str = r#"
[defaults]
set = ["run.duration_s=1.5"]
expect = ["metrics.fell == false"]

[[case]]
name = "held in lockstep"
command = "run"
lockstep = true
x0 = [0.0, 0.0, 0.3, 0.0]
expect = ["controller.paths.failed == 0", "processes.controller-proc.exit_code == 0"]

[[case]]
name = "too gentle"
command = "sim"
expect = ["metrics.max_abs_u_n <= 5"]

[[case]]
name = "on a bus"
command = "run"
mode = "can"
requires = "can"
set = ["can.interface=\"hiltest9\""]
"#;

#[test]
fn a_plan_says_which_case_failed_and_why_in_its_summary_and_its_junit_xml() {
    let dir = scratch("plan-run");
    let (plan, out, junit) = (dir.join("plan.toml"), dir.join("out"), dir.join("junit.xml"));
    write(&plan, PLAN);
    let run = hil_bench(&[
        "test",
        plan.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--junit",
        junit.to_str().unwrap(),
    ]);
    assert_eq!(run.status.code(), Some(1), "a failed case exits 1");
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(summary.contains("3 cases: 1 passed, 1 failed, 1 skipped"), "{summary}");
    assert!(summary.contains("| held in lockstep | passed |"), "{summary}");
    assert!(
        summary.contains(
            "| too gentle | **FAILED** | ✓ `metrics.fell == false` (false)<br>✗ `metrics.max_abs_u_n <= 5` ("
        ),
        "{summary}"
    );
    assert!(summary.contains("| on a bus | skipped | needs the CAN interface hiltest9"), "{summary}");
    let results = json(&out.join("summary.json"));
    assert_eq!(
        (results["passed"].as_u64(), results["failed"].as_u64(), results["skipped"].as_u64()),
        (Some(1), Some(1), Some(1))
    );
    for (slug, files) in [
        ("held-in-lockstep", &["report.json", "trajectory.csv", "output.txt", "report.solve.hlog"][..]),
        ("too-gentle", &["report.json", "trajectory.csv", "output.txt"][..]),
    ] {
        for file in files {
            assert!(out.join(slug).join(file).is_file(), "{slug}/{file}");
        }
    }

    // The XML as a JUnit consumer reads it.
    let read = std::process::Command::new(hil_tests::python())
        .args(["-c", JUNIT_READER, junit.to_str().unwrap()])
        .output()
        .expect("python runs");
    assert!(read.status.success(), "junitparser: {}", stderr(&read));
    let parsed: serde_json::Value = serde_json::from_slice(&read.stdout).unwrap();
    assert_eq!(parsed["tests"], 3);
    assert_eq!(parsed["failures"], 1);
    assert_eq!(parsed["skipped"], 1);
    assert_eq!(parsed["cases"]["held in lockstep"]["result"], serde_json::json!([]));
    let failed = &parsed["cases"]["too gentle"]["result"][0];
    assert_eq!(failed["kind"], "Failure");
    let message = failed["message"].as_str().unwrap();
    let u = json(&out.join("too-gentle/report.json"))["metrics"]["max_abs_u_n"].as_f64().unwrap();
    assert!(message.contains(&format!("metrics.max_abs_u_n <= 5 (measured {u}, bound 5)")), "{message}");
    let skipped = &parsed["cases"]["on a bus"]["result"][0];
    assert_eq!(skipped["kind"], "Skipped");
    assert!(skipped["message"].as_str().unwrap().contains("hiltest9"));
    assert!(parsed["cases"]["held in lockstep"]["time"].as_f64().unwrap() > 0.0);

    // --only runs the one case, and it passes.
    let only =
        hil_bench(&["test", plan.to_str().unwrap(), "--out", out.to_str().unwrap(), "--only", "held in lockstep"]);
    assert_eq!(only.status.code(), Some(0));
    assert!(!out.join("too-gentle").exists(), "the folder was replaced as a whole");

    // The same plan's folder twice: nothing got worse; a test folder against itself.
    let same = hil_bench(&["compare", out.to_str().unwrap(), out.to_str().unwrap()]);
    assert_eq!(same.status.code(), Some(0));
    assert!(stdout(&same).contains("| held-in-lockstep | hops.solve.p50_us |"), "{}", stdout(&same));
}

const JUNIT_READER: &str = r#"
import json, sys
from junitparser import JUnitXml
xml = JUnitXml.fromfile(sys.argv[1])
out = {"tests": 0, "failures": 0, "skipped": 0, "cases": {}}
for suite in xml:
    out["tests"] += suite.tests
    out["failures"] += suite.failures
    out["skipped"] += suite.skipped
    for case in suite:
        out["cases"][case.name] = {
            "time": case.time,
            "result": [{"kind": type(r).__name__, "message": r.message} for r in case.result],
        }
print(json.dumps(out))
"#;

#[test]
fn bad_plans_are_refused_naming_the_case_and_the_key_before_anything_runs() {
    let dir = scratch("plan-bad");
    let out = dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    // An earlier plan's results (its summary.json says so: `--out` replaces only such a folder).
    write(&out.join("kept"), "an earlier plan's results");
    write(&out.join("summary.json"), "{}");
    let good = "[[case]]\nname = \"first\"\ncommand = \"sim\"\n";
    for (case, why) in [
        (
            "name = \"typo\"\ncommand = \"run\"\nfualt = [\"kill:controller@1s\"]\n",
            ["case \"typo\"", "unknown field `fualt`"],
        ),
        (
            "name = \"no path\"\ncommand = \"run\"\nexpect = [\"deadline.rat <= 1\"]\n",
            ["case \"no path\"", "has no deadline.rat; nearest: deadline.rate"],
        ),
        (
            "name = \"bad op\"\ncommand = \"sim\"\nexpect = [\"metrics.fell = false\"]\n",
            ["case \"bad op\"", "metrics.fell = false"],
        ),
        ("name = \"bad set\"\ncommand = \"sim\"\nset = [\"mpc.np=0\"]\n", ["case \"bad set\"", "mpc.np"]),
        ("name = \"bad fault\"\ncommand = \"run\"\nfault = [\"melt:controller@1s\"]\n", ["case \"bad fault\"", "melt"]),
        (
            "name = \"sim fault\"\ncommand = \"sim\"\nfault = [\"kill:controller@1s\"]\n",
            ["case \"sim fault\"", "`fault` does not apply to `sim`"],
        ),
    ] {
        let plan = dir.join("plan.toml");
        write(&plan, &format!("{good}\n[[case]]\n{case}"));
        let run = hil_bench(&["test", plan.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        assert_eq!(run.status.code(), Some(2), "{case}");
        let text = stderr(&run);
        for part in why {
            assert!(text.contains(part), "{case}: {text}");
        }
        let entries: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(entries.len(), 2, "nothing ran, no partial folder: {entries:?}");
        assert!(out.join("kept").is_file() && !out.join("first").exists(), "DIR untouched");
    }
    let plan = dir.join("plan.toml");
    write(&plan, &format!("{good}\n[[case]]\nname = \"First\"\ncommand = \"sim\"\n"));
    let run = hil_bench(&["test", plan.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(run.status.code(), Some(2));
    assert!(stderr(&run).contains("would share the folder first"));
}

/// A run report with the figures `compare` reads.
fn fabricated(solve_p99_us: f64, transport_p99_us: f64, misses: u64) -> serde_json::Value {
    let hop = |name: &str, p99: f64| serde_json::json!({ "name": name, "count": 1000, "p50_us": 10.0, "p99_us": p99, "p999_us": 40.0, "max_us": 50.0 });
    serde_json::json!({
        "hops": [hop("solve", solve_p99_us), hop("state_transport", transport_p99_us)],
        "deadline": { "misses": misses, "rate": misses as f64 / 1000.0 },
        "processes": [ { "name": "controller-proc", "cpu_percent": 12.0 } ],
        "metrics": { "settling_s": 2.5, "max_abs_y_m": 0.3, "max_abs_theta_rad": 0.8, "max_abs_u_n": 50.0,
                     "ptp_y_m": 1e-3, "ptp_theta_rad": 1e-3, "ptp_u_n": 0.5, "fell": false },
        "config": { "mpc": { "dt_s": 0.05 } },
    })
}

#[test]
fn compare_marks_exactly_the_figure_that_got_worse() {
    let dir = scratch("plan-compare");
    let (base, new) = (dir.join("base.json"), dir.join("new.json"));
    write(&base, &fabricated(20.0, 30.0, 2).to_string());
    // The solve's p99 grew 50 % (10 µs), the transport's fell by half; the misses stayed.
    write(&new, &fabricated(30.0, 15.0, 2).to_string());
    let out = hil_bench(&["compare", base.to_str().unwrap(), new.to_str().unwrap(), "--json"]);
    assert_eq!(out.status.code(), Some(1), "a worse figure exits 1");
    let rows: Vec<serde_json::Value> = serde_json::from_slice(&out.stdout).unwrap();
    let marked = |key: &str| -> Vec<String> {
        rows.iter().filter(|r| r[key] == true).map(|r| r["path"].as_str().unwrap().to_string()).collect()
    };
    assert_eq!(marked("worse"), ["hops.solve.p99_us"]);
    assert_eq!(marked("better"), ["hops.state_transport.p99_us"]);
    let solve = rows.iter().find(|r| r["path"] == "hops.solve.p99_us").unwrap();
    assert_eq!((solve["change"].as_f64(), solve["change_percent"].as_f64()), (Some(10.0), Some(50.0)));
    for path in [
        "deadline.misses",
        "deadline.rate",
        "processes.controller-proc.cpu_percent",
        "metrics.settling_s",
        "metrics.fell",
    ] {
        assert!(rows.iter().any(|r| r["path"] == path), "{path} compared");
    }
    // Within a 60 % threshold nothing is worse; a report against itself neither.
    let lenient = hil_bench(&["compare", base.to_str().unwrap(), new.to_str().unwrap(), "--threshold", "60"]);
    assert_eq!(lenient.status.code(), Some(0));
    let table = stdout(&lenient);
    assert!(table.contains("|  | hops.solve.p99_us | 20 | 30 | +10.000 (+50.0 %) |  |"), "{table}");
    assert_eq!(hil_bench(&["compare", base.to_str().unwrap(), base.to_str().unwrap()]).status.code(), Some(0));
}

/// `fabricated` with the run's health: outcome, verdict, safety, a fault's window.
fn with_health(mut report: serde_json::Value, outcome: &str, holds: bool, non_finite: u64) -> serde_json::Value {
    report["mode"] = "real-time".into();
    report["outcome"] = outcome.into();
    report["control"] = serde_json::json!({ "held": true });
    report["safety"] = serde_json::json!({ "holds": holds, "non_finite_applied": non_finite, "forces_clamped": 0,
                                           "non_finite_refused": 0, "max_abs_force_applied_n": 50.0 });
    report["faults"] =
        serde_json::json!([{ "spec": "delay:controller=0.002s@1s..3s", "misses": 0, "clamped": 0, "made_zero": 0 }]);
    report
}

#[test]
fn compare_sees_a_worse_outcome_safety_or_case_and_refuses_what_it_cannot_compare() {
    let dir = scratch("plan-compare-health");
    let compare = |base: &std::path::Path, new: &std::path::Path| {
        let out = hil_bench(&["compare", base.to_str().unwrap(), new.to_str().unwrap(), "--json"]);
        let rows: Vec<serde_json::Value> = serde_json::from_slice(&out.stdout).unwrap_or_default();
        (out.status.code(), rows, String::from_utf8_lossy(&out.stderr).into_owned())
    };
    let worse_paths = |rows: &[serde_json::Value]| -> Vec<String> {
        rows.iter().filter(|r| r["worse"] == true).map(|r| r["path"].as_str().unwrap().to_string()).collect()
    };
    let (base, new) = (dir.join("base.json"), dir.join("new.json"));
    write(&base, &with_health(fabricated(20.0, 30.0, 2), "completed", true, 0).to_string());
    // Same timings, but the controller died, the guarantees broke, and a huge threshold.
    let mut died = with_health(fabricated(20.0, 30.0, 2), "controller-proc died", false, 3);
    died["faults"][0]["misses"] = 5.into();
    write(&new, &died.to_string());
    let (code, rows, _) = compare(&base, &new);
    assert_eq!(code, Some(1));
    let worse = worse_paths(&rows);
    for path in
        ["outcome", "safety.holds", "safety.non_finite_applied", "faults.\"delay:controller=0.002s@1s..3s\".misses"]
    {
        assert!(worse.contains(&path.to_string()), "{path} worse: {worse:?}");
    }
    let outcome = rows.iter().find(|r| r["path"] == "outcome").unwrap();
    assert_eq!(outcome["note"], "completed -> controller-proc died");
    let strict = hil_bench(&["compare", base.to_str().unwrap(), new.to_str().unwrap(), "--threshold", "1e6"]);
    assert_eq!(strict.status.code(), Some(1), "a worse outcome is worse whatever the threshold");

    // A figure that appears is neither better nor worse.
    let mut more = with_health(fabricated(20.0, 30.0, 2), "completed", true, 0);
    more["hops"].as_array_mut().unwrap().push(
        serde_json::json!({ "name": "can_drive_read", "p50_us": 1.0, "p99_us": 2.0, "p999_us": 3.0, "max_us": 4.0 }),
    );
    write(&new, &more.to_string());
    let (code, rows, _) = compare(&base, &new);
    assert_eq!(code, Some(0), "{rows:?}");
    let appeared = rows.iter().find(|r| r["path"] == "hops.can_drive_read.p99_us").unwrap();
    assert_eq!(
        (appeared["worse"].as_bool(), appeared["better"].as_bool(), appeared["note"].as_str()),
        (Some(false), Some(false), Some("appeared"))
    );

    // A sim report against a run report, and a file that is not JSON: exit 2.
    let mut sim = with_health(fabricated(20.0, 30.0, 2), "completed", true, 0);
    sim["mode"] = "sim".into();
    write(&new, &sim.to_string());
    let (code, _, stderr) = compare(&base, &new);
    assert_eq!(code, Some(2), "{stderr}");
    assert!(
        stderr.contains("sim report against a run report") || stderr.contains("run report against a sim report"),
        "{stderr}"
    );
    write(&new, "not json");
    assert_eq!(compare(&base, &new).0, Some(2));

    // Folders: a case missing in NEW is worse; no case in common is exit 2.
    let folder = |name: &str, cases: &[&str]| {
        let root = dir.join(name);
        for case in cases {
            std::fs::create_dir_all(root.join(case)).unwrap();
            write(
                &root.join(case).join("report.json"),
                &with_health(fabricated(20.0, 30.0, 2), "completed", true, 0).to_string(),
            );
        }
        root
    };
    let (two, one, other) = (folder("two", &["a", "b"]), folder("one", &["a"]), folder("other", &["c"]));
    let (code, rows, _) = compare(&two, &one);
    assert_eq!(code, Some(1));
    let missing = rows.iter().find(|r| r["case"] == "b").unwrap();
    assert_eq!((missing["path"].as_str(), missing["worse"].as_bool()), (Some("(case)"), Some(true)));
    assert_eq!(compare(&one, &two).0, Some(0), "a case only in NEW is not worse");
    let (code, _, stderr) = compare(&two, &other);
    assert_eq!(code, Some(2));
    assert!(stderr.contains("no case in common"), "{stderr}");
}

#[test]
fn every_path_docs_report_md_names_is_in_a_report() {
    let mut known = std::collections::BTreeSet::new();
    for args in [
        &["run"][..],
        &["run", "--mode", "can", "--fault", "kill:bridge@1s", "--fault", "can-drop:5%"],
        &["run", "--controller", "lqr", "--fault", "stall:controller@1s+300ms"],
        &["run", "--controller", "remote", "--listen", "tcp/127.0.0.1:7447"],
        &["run", "--controller-cmd", "true"],
        &["sim"],
        &["soak"],
    ] {
        let out = hil_bench(&[args, &["--list-paths"]].concat());
        assert!(out.status.success());
        known.extend(stdout(&out).lines().map(str::to_string));
    }
    let doc = std::fs::read_to_string(hil_tests::workspace().join("docs/report.md")).unwrap();
    let mut checked = 0;
    for row in doc.lines().filter(|l| l.starts_with("| `")) {
        let first = row.split(" | ").next().unwrap();
        for path in first.split('`').skip(1).step_by(2) {
            // A fault's paths are named by position in the table (faults.0.*).
            let path = path.replacen("faults.0.", "faults.kill:bridge@1s.", 1);
            assert!(known.contains(&path), "docs/report.md names {path}, which no report has");
            checked += 1;
        }
    }
    assert!(checked > 50, "the table was read: {checked} paths");
}

#[test]
fn ctrl_c_stops_the_plan_after_the_current_case_and_still_writes_the_summary() {
    let dir = scratch("plan-interrupt");
    let (plan, out, junit) = (dir.join("plan.toml"), dir.join("out"), dir.join("junit.xml"));
    let case = |name: &str| {
        format!(
            "[[case]]\nname = \"{name}\"\ncommand = \"run\"\nduration_s = 2\nexpect = [\"outcome == \\\"completed\\\"\"]\n"
        )
    };
    write(&plan, &format!("{}{}", case("first"), case("second")));
    let mut bench = hil_tests::Reaped(
        std::process::Command::new(hil_tests::bin("hil-bench"))
            .args(["test", plan.to_str().unwrap(), "--out", out.to_str().unwrap(), "--junit", junit.to_str().unwrap()])
            .stdout(std::process::Stdio::piped())
            .spawn()
            .unwrap(),
    );
    // Once the first case has started, Ctrl-C (SIGINT to hil-bench test alone, as a terminal
    // sends it to the foreground group, which the cases are not in).
    let started = dir.join(format!("out.partial-{}", bench.0.id())).join("first/output.txt");
    let until = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while !started.exists() && std::time::Instant::now() < until {
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    assert!(started.exists(), "the first case never started");
    // SAFETY: a signal to our own child.
    unsafe { libc::kill(bench.0.id() as libc::pid_t, libc::SIGINT) };
    let status = bench.0.wait().unwrap();
    assert_eq!(status.code(), Some(1), "an interrupted plan exits 1");
    let results = json(&out.join("summary.json"));
    assert_eq!(results["interrupted"], true);
    assert_eq!(results["cases"].as_array().unwrap().len(), 1, "only the first case ran");
    assert_eq!(results["cases"][0]["verdict"], "passed", "the current case ran to its end: {}", results["cases"][0]);
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        summary.contains("interrupted, 1 not run") && summary.contains("| second | not run (interrupted) |"),
        "{summary}"
    );
    let xml = std::fs::read_to_string(&junit).unwrap();
    assert!(xml.contains("<testcase name=\"second\"") && xml.contains("not run: the plan was interrupted"), "{xml}");
    // The console, summary.md and the JUnit XML count the same: 2 cases, 1 passed, 1 not run.
    let mut console = String::new();
    std::io::Read::read_to_string(&mut bench.0.stdout.take().unwrap(), &mut console).unwrap();
    let counts = "2 cases: 1 passed, 0 failed, 0 skipped; interrupted, 1 not run";
    assert!(console.contains(counts), "console: {console}");
    assert!(summary.contains(counts), "summary.md: {summary}");
    assert!(xml.contains("tests=\"2\" failures=\"0\" errors=\"0\" skipped=\"1\""), "{xml}");
}

/// `--only` checks only the cases it runs: another case's missing configuration file does not
/// stop it (a plan run whole still refuses it, by name).
#[test]
fn only_checks_the_cases_it_runs() {
    let dir = scratch("plan-only");
    let plan = dir.join("plan.toml");
    write(
        &plan,
        r#"
[[case]]
name = "quick"
command = "sim"
duration_s = 0.5

[[case]]
name = "elsewhere"
command = "sim"
config = "not-here.toml"
"#,
    );
    let out = dir.join("out");
    let one = hil_bench(&["test", plan.to_str().unwrap(), "--out", out.to_str().unwrap(), "--only", "quick"]);
    assert_eq!(one.status.code(), Some(0), "{}", String::from_utf8_lossy(&one.stderr));
    assert!(out.join("quick").join("report.json").is_file());
    let whole = hil_bench(&["test", plan.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&whole.stderr);
    assert_eq!(whole.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("\"elsewhere\"") && stderr.contains("not-here.toml"), "{stderr}");
}

#[test]
fn compare_names_what_differs_and_compares_it_only_when_asked() {
    let dir = scratch("compare-differs");
    let (a, b) = (dir.join("a.json"), dir.join("b.json"));
    assert!(hil_bench(&["sim", "--report", a.to_str().unwrap()]).status.success());
    let other = ["sim", "--x0", "0,0,0.3,0", "--duration", "5", "--report", b.to_str().unwrap()];
    assert!(hil_bench(&other).status.success());
    let refused = hil_bench(&["compare", a.to_str().unwrap(), b.to_str().unwrap()]);
    let said = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(2), "{said}");
    assert!(said.contains("config.plant.x0: [0.0,0.0,0.8,0.0] -> [0.0,0.0,0.3,0.0]"), "{said}");
    assert!(said.contains("config.run.duration_s: 10.0 -> 5.0") && said.contains("--anyway"), "{said}");
    let anyway = hil_bench(&["compare", a.to_str().unwrap(), b.to_str().unwrap(), "--anyway", "--json"]);
    let rows: Vec<serde_json::Value> = serde_json::from_slice(&anyway.stdout).unwrap();
    let first: Vec<(&str, &str)> =
        rows.iter().take(2).map(|r| (r["path"].as_str().unwrap(), r["note"].as_str().unwrap())).collect();
    assert_eq!(first, [("config.plant.x0", "differs"), ("config.run.duration_s", "differs")]);
    // Words as words: the outcome and the verdict are shown as the reports say them.
    let row = |path: &str| rows.iter().find(|r| r["path"] == path).unwrap().clone();
    assert_eq!(
        (row("outcome")["base_word"].as_str(), row("outcome")["new_word"].as_str()),
        (Some("completed"), Some("completed"))
    );
    assert_eq!(row("control.held")["base_word"], "true");
    assert!(row("control.held")["change"].is_null());
    // The same run twice: nothing differs, nothing refused.
    assert_eq!(hil_bench(&["compare", a.to_str().unwrap(), a.to_str().unwrap()]).status.code(), Some(0));
    let missing = hil_bench(&["compare", dir.join("nope.json").to_str().unwrap(), a.to_str().unwrap()]);
    assert_eq!(missing.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("nope.json does not exist"));
}

/// Two `test` runs into one `--out`: the second is refused while the first runs (both used to
/// say "wrote", and one plan's results were lost); a lock left by a process that died is taken
/// over, and said.
#[test]
fn a_second_test_into_the_same_out_is_refused_while_the_first_runs() {
    let dir = scratch("plan-out-lock");
    let p = |path: &Path| path.to_str().unwrap().to_string();
    // The first plan's controller waits, before it connects, until the test says go: then it
    // becomes a plain LQR, and the case runs.
    let go = dir.join("go");
    let plan = dir.join("plan.toml");
    let lqr = hil_tests::workspace().join("tests/controllers/plain_lqr.py");
    write(
        &plan,
        &format!(
            "[[case]]\nname = \"waits\"\ncommand = \"run\"\nduration_s = 1\n\
             set = [\"run.connect_timeout_s=300\", \"run.force_timeout_fails=false\"]\n\
             controller_cmd = \"while [ ! -e {} ]; do sleep 0.02; done; exec {} {}\"\n",
            p(&go),
            hil_tests::python().display(),
            lqr.display()
        ),
    );
    let quick = dir.join("quick.toml");
    write(&quick, "[[case]]\nname = \"quick\"\ncommand = \"sim\"\nduration_s = 0.5\n");
    let (out_dir, lock) = (dir.join("same"), dir.join("same.lock"));
    let mut first = hil_tests::Reaped(
        std::process::Command::new(hil_tests::bin("hil-bench"))
            .args(["test", &p(&plan), "--out", &p(&out_dir)])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let started = std::time::Instant::now();
    while std::fs::read_to_string(&lock).map_or(true, |t| t.is_empty()) {
        assert!(started.elapsed().as_secs() < 120, "the first test never took its lock");
        assert!(first.0.try_wait().unwrap().is_none(), "the first test ended before its lock was seen");
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let second = hil_bench(&["test", &p(&quick), "--out", &p(&out_dir)]);
    assert_eq!(second.status.code(), Some(2), "{}", stderr(&second));
    let refused = stderr(&second);
    assert!(refused.contains(&format!("pid {}", first.0.id())) && refused.contains("same.lock"), "{refused}");
    write(&go, "");
    let first = std::mem::replace(&mut first.0, std::process::Command::new("true").spawn().unwrap());
    let first = first.wait_with_output().unwrap();
    assert!(first.status.success(), "{}", String::from_utf8_lossy(&first.stderr));
    let summary = std::fs::read_to_string(out_dir.join("summary.md")).unwrap();
    assert!(summary.contains("waits") && !summary.contains("quick"), "the first plan's results: {summary}");
    assert!(!lock.exists(), "the lock goes with its run");
    // A lock file whose holder died (nobody holds its flock) is taken over, and said.
    write(&lock, "4194303");
    let out = hil_bench(&["test", &p(&quick), "--out", &p(&out_dir)]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("took over the lock") && stderr(&out).contains("pid 4194303"), "{}", stderr(&out));
    assert!(std::fs::read_to_string(out_dir.join("summary.md")).unwrap().contains("quick"));
    assert!(!lock.exists());
}

/// A case whose run never starts (a controller that never connects) has a report, and its
/// failure says why (it said only "no report"; see output.txt).
#[test]
fn a_case_whose_run_never_starts_fails_with_its_cause() {
    let dir = scratch("plan-not-started");
    let plan = dir.join("plan.toml");
    write(
        &plan,
        "[[case]]\nname = \"silent\"\ncommand = \"run\"\nduration_s = 1\n\
         set = [\"run.connect_timeout_s=1\"]\ncontroller_cmd = \"sleep 60\"\n",
    );
    let (out_dir, junit) = (dir.join("out"), dir.join("junit.xml"));
    let out = hil_bench(&[
        "test",
        plan.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--junit",
        junit.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    let xml = std::fs::read_to_string(&junit).unwrap();
    assert!(xml.contains("outcome: not started: ") && xml.contains("run.connect_timeout_s = 1 s"), "{xml}");
    assert!(!xml.contains("no report"), "{xml}");
    assert!(out_dir.join("silent/report.json").exists());
}
