//! Answers that come late are in the figures: a controller late on every sample shows its true
//! loop time in `loop_sample_to_answer` (every answer that came), while the hops of the answers
//! applied in time count none.

use hil_tests::{json, run_with_python, scratch};

#[test]
fn a_controller_30_ms_late_on_every_sample_reads_30_ms_in_the_answers_hop() {
    let dir = scratch("late-every");
    let report = dir.join("r.json");
    let out = run_with_python(
        "tests/controllers/late_every_sample.py",
        // No answer is applied (each is past its deadline), so the plant's force timeout latches
        // zero force at 0.2 s and by default ends the run there; here the run goes on, to see all
        // 40 answers.
        &[
            "--duration",
            "2",
            "--x0",
            "0,0,0,0",
            "--set",
            "run.force_timeout_fails=false",
            "--report",
            report.to_str().unwrap(),
        ],
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    let r = json(&report);
    let hop = |name: &str| r["hops"].as_array().unwrap().iter().find(|h| h["name"] == name).unwrap().clone();
    let samples = r["samples_recorded"].as_u64().unwrap();
    assert_eq!(samples, 40);
    // Each answer is sent 30 ms or more after its state came, past the 25 ms deadline: every
    // sample misses, whatever the machine, and no answer is applied at its sample.
    let d = &r["deadline"];
    assert_eq!(d["misses"].as_u64(), Some(samples), "{d}");
    assert_eq!(hop("loop_sample_to_applied")["count"], 0);
    let answers = hop("loop_sample_to_answer");
    let never = d["never_answered"].as_u64().unwrap();
    assert_eq!(answers["count"].as_u64(), Some(samples - never), "every answer that came: {answers}");
    assert!(samples - never >= samples / 2, "{never} of {samples} never answered");
    assert!(answers["min_us"].as_f64().unwrap() >= 30_000.0, "each at least its 30 ms sleep: {answers}");
    assert!(answers["p50_us"].as_f64().unwrap() >= 30_000.0, "{answers}");
    // The text says it too, and the hop has its interval log.
    let line = stdout.lines().find(|l| l.trim_start().starts_with("loop_sample_to_answer")).expect("in the table");
    assert!(line.split_whitespace().nth(1) == Some(&(samples - never).to_string()), "{line}");
    assert!(dir.join("r.loop_sample_to_answer.hlog").exists());
}

#[test]
fn a_controller_that_never_answers_measures_nothing_and_passes_no_bound() {
    let dir = scratch("silent");
    let report = dir.join("r.json");
    let out = run_with_python(
        "tests/controllers/silent.py",
        &[
            "--duration",
            "1",
            "--x0",
            "0,0,0,0",
            "--report",
            report.to_str().unwrap(),
            "--expect",
            "deadline.rate_after_start_up <= 0.01",
            "--expect",
            "hops.solve.p99_us < 1",
        ],
    );
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    // Nothing was answered: no figure of the controller's can pass a bound.
    assert_eq!(out.status.code(), Some(1), "{stdout}\n{stderr}");
    let r = json(&report);
    let d = &r["deadline"];
    assert_eq!(d["never_answered"], r["samples_recorded"], "{d}");
    assert!(d["rate_after_start_up"].is_null(), "no sample answered in time, no rate after the start-up: {d}");
    assert_eq!(d["rate"], 1.0);
    let solve = r["hops"].as_array().unwrap().iter().find(|h| h["name"] == "solve").unwrap().clone();
    assert_eq!(solve["count"], 0);
    for q in ["min_us", "p50_us", "p90_us", "p99_us", "p999_us", "max_us"] {
        assert!(solve[q].is_null(), "{q}: {solve}");
    }
    let said = format!("{stdout}{stderr}");
    for expectation in ["deadline.rate_after_start_up <= 0.01", "hops.solve.p99_us < 1"] {
        assert!(
            said.contains(&format!("{expectation}: VIOLATED (measured null: nothing measured (or never)")),
            "{said}"
        );
    }
    let line = stdout.lines().find(|l| l.trim_start().starts_with("solve ")).expect("the solve row");
    assert_eq!(line.split_whitespace().skip(2).collect::<Vec<_>>(), ["—"; 6], "{line}");
    assert!(stdout.contains("there is no rate after the start-up"), "{stdout}");
}

/// Upright at rest is an equilibrium: a controller silent from the start "holds" the pendulum
/// there under zero force, and the verdict says that nothing the controller did kept it up.
#[test]
fn a_pendulum_held_with_no_answer_ever_applied_is_not_the_controllers_doing() {
    let dir = scratch("silent-held");
    let report = dir.join("r.json");
    let out = run_with_python(
        "tests/controllers/silent.py",
        &[
            "--duration",
            "1",
            "--x0",
            "0,0,0,0",
            "--set",
            "run.force_timeout_fails=false",
            "--report",
            report.to_str().unwrap(),
        ],
    );
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    let r = json(&report);
    assert_eq!(r["deadline"]["misses"], r["samples_recorded"], "nothing applied: {stdout}\n{stderr}");
    assert_eq!(r["outcome"], "completed", "{stdout}\n{stderr}");
    assert_eq!(r["control"]["held"], true, "upright all run: {}", r["control"]);
    let summary = r["control"]["summary"].as_str().unwrap();
    assert!(summary.contains("no answer was ever applied: the plant's zero force kept it up"), "{summary}");
    assert!(stdout.contains(summary), "the text has the verdict: {stdout}");
}
