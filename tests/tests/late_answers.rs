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
        &["--duration", "2", "--x0", "0,0,0,0", "--report", report.to_str().unwrap()],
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
