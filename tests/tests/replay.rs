//! `hil-bench replay`: a real-time run re-integrated from its timing records equals its CSV bit
//! for bit, misses and faults included (the same integrator calls at the recorded times); a run
//! without a CSV is replayed from the records beside its report; what cannot be replayed is
//! refused by name, exit 2; a trajectory that differs from its records is found, exit 1, naming
//! the sample and the column. With a controller, the run's own gives the run again bit for bit,
//! another keeps the recorded misses and goes its own way (in lockstep: exactly `sim`'s loop).
//! (Every run of the suite with a report and a CSV is replayed too: hil_tests::hil_bench.)

use hil_tests::{hil_bench, json, scratch};
use std::path::Path;

fn replay(args: &[&str]) -> (Option<i32>, String) {
    let mut all = vec!["replay"];
    all.extend_from_slice(args);
    let out = hil_bench(&all);
    (out.status.code(), format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr)))
}

fn run_to(dir: &Path, name: &str, extra: &[&str]) -> std::path::PathBuf {
    let (report, csv) = (dir.join(format!("{name}.json")), dir.join(format!("{name}.csv")));
    let mut args = vec!["run", "--duration", "3", "--report", report.to_str().unwrap(), "--csv", csv.to_str().unwrap()];
    args.extend_from_slice(extra);
    hil_bench(&args);
    report
}

/// Late answers, a stall and the force timeout's zero force (run.force_timeout_fails = false: the
/// run goes on under it): misses that held the old force, answers applied late in their sample.
#[test]
fn a_real_time_run_with_misses_and_a_stall_replays_bit_for_bit() {
    let dir = scratch("replay-faults");
    let report = run_to(
        &dir,
        "faults",
        &[
            "--fault",
            "delay:controller=20ms@0.5s..1s",
            "--fault",
            "delay:controller=30ms@1s..1.1s",
            "--fault",
            "stall:controller@1.5s+400ms",
            "--set",
            "run.force_timeout_fails=false",
        ],
    );
    let r = json(&report);
    assert!(r["deadline"]["misses"].as_u64().unwrap() >= 3, "the faults made misses: {}", r["deadline"]);
    assert!(r["deadline"]["causes"]["actuator_off"].as_u64().unwrap() >= 1, "the timeout latched: {}", r["deadline"]);
    // hil_bench replayed it already; the replay's own words:
    let (code, said) = replay(&[report.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{said}");
    assert!(said.contains(&format!("replay: {} samples re-integrated", r["samples_recorded"])), "{said}");
    assert!(said.contains("bit for bit"), "{said}");
    // The run's own controller, re-run on the replayed states under the recorded timing, gives
    // the run again bit for bit (the MPC is deterministic), the recorded misses kept.
    let own = dir.join("own.json");
    let (code, said) = replay(&[report.to_str().unwrap(), "--controller", "mpc", "--report", own.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{said}");
    let own = json(&own);
    assert_eq!(own["equal_to_run"], true, "{said}");
    assert!(own["departs"].is_null(), "{said}");
    assert_eq!(own["misses"], r["deadline"]["misses"], "{said}");
    assert_eq!(own["missed_seqs"], r["deadline"]["first_missed_seqs"], "{said}");
}

/// Another controller under a recorded stall: the LQR for the MPC answers the samples the MPC
/// answered, keeps the recorded misses (the same seqs), and gives a trajectory of its own that
/// still holds the pendulum from 0.3 rad; the report says where it left the run's.
#[test]
fn the_lqr_under_the_mpcs_recorded_stall_keeps_its_misses_and_departs_from_the_run() {
    let dir = scratch("replay-lqr");
    let report = run_to(&dir, "mpc", &["--x0", "0,0,0.3,0", "--fault", "stall:controller@1s+150ms"]);
    let r = json(&report);
    assert!(r["deadline"]["misses"].as_u64().unwrap() >= 2, "the stall made misses: {}", r["deadline"]);
    let (out, csv) = (dir.join("lqr.json"), dir.join("lqr.csv"));
    let (code, said) = replay(&[
        report.to_str().unwrap(),
        "--controller",
        "lqr",
        "--report",
        out.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(0), "{said}");
    let lqr = json(&out);
    assert_eq!(lqr["equal_to_run"], false, "{said}");
    assert_eq!(lqr["missed_seqs"], r["deadline"]["first_missed_seqs"], "{said}");
    assert_eq!(lqr["control"]["held"], true, "{said}");
    let departs = &lqr["departs"];
    assert!(departs["dtheta_rad"].as_f64().unwrap() > 1e-3, "{said}");
    // During a recorded miss the force is the one before it, whoever computed it.
    let rows = hil_tests::csv_rows(&csv);
    for seq in lqr["missed_seqs"].as_array().unwrap() {
        let k = seq.as_u64().unwrap() as usize;
        assert_eq!(rows[k].force_n.to_bits(), rows[k - 1].force_n.to_bits(), "sample {k} held the force");
    }
    // The LQR's figures are those of its own trajectory.
    let max_theta = rows.iter().map(|row| row.state[2].abs()).fold(0.0, f64::max);
    assert_eq!(lqr["control"]["max_abs_theta_rad"].as_f64(), Some(max_theta));
}

/// In lockstep a replay with a controller is `sim`'s loop (the state, its answer, a whole period):
/// the LQR replayed over a lockstep MPC run's records equals `sim --controller lqr`, bit for bit.
#[test]
fn the_lqr_replayed_over_a_lockstep_run_equals_sim_with_the_lqr() {
    let dir = scratch("replay-lockstep");
    let report = run_to(&dir, "mpc", &["--lockstep", "--x0", "0,0,0.3,0"]);
    let (replayed, sim) = (dir.join("lqr.csv"), dir.join("sim.csv"));
    let (code, said) = replay(&[report.to_str().unwrap(), "--controller", "lqr", "--csv", replayed.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{said}");
    let out = hil_bench(&[
        "sim",
        "--controller",
        "lqr",
        "--x0",
        "0,0,0.3,0",
        "--duration",
        "3",
        "--csv",
        sim.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    assert!(
        std::fs::read(&replayed).unwrap() == std::fs::read(&sim).unwrap(),
        "{} and {} differ",
        replayed.display(),
        sim.display()
    );
}

/// The replay is the bench's auditor: one bit changed in the recorded trajectory is found, by
/// sample and column, exit 1; so is a record that was cut.
#[test]
fn a_trajectory_that_differs_from_its_records_is_found_by_sample_and_column() {
    let dir = scratch("replay-tampered");
    let report = run_to(&dir, "r", &[]);
    let csv = dir.join("r.csv");
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    // Sample 20's theta, one ulp away.
    let mut fields: Vec<String> = lines[21].split(',').map(str::to_string).collect();
    let theta: f64 = fields[3].parse().unwrap();
    fields[3] = f64::from_bits(theta.to_bits() + 1).to_string();
    lines[21] = fields.join(",");
    std::fs::write(&csv, lines.join("\n") + "\n").unwrap();
    let (code, said) = replay(&[report.to_str().unwrap()]);
    assert_eq!(code, Some(1), "{said}");
    assert!(
        said.contains("differs from") && said.contains("at sample 20") && said.contains("theta recorded"),
        "{said}"
    );
    assert!(said.contains("1 of 60 rows differ"), "{said}");
    // Records cut short: the report counts more samples than they hold.
    let timing = dir.join("r.timing.csv");
    let text = std::fs::read_to_string(&timing).unwrap();
    let kept: Vec<&str> = text.lines().take(31).collect();
    std::fs::write(&timing, kept.join("\n") + "\n").unwrap();
    let (code, said) = replay(&[report.to_str().unwrap()]);
    assert_eq!(code, Some(1), "{said}");
    assert!(said.contains("the records hold 30 samples, the report counts 60"), "{said}");
}

/// Without --csv a run writes its timing records beside its report, names them in it, and the
/// replay gives its trajectory: the report's own figures (samples, largest |theta| and |y|)
/// are the replayed CSV's. A folder moved whole still replays (the records found by name).
#[test]
fn a_run_without_a_csv_replays_from_the_records_beside_its_report() {
    let dir = scratch("replay-nocsv");
    let report = dir.join("r.json");
    hil_bench(&["run", "--duration", "2", "--x0", "0,0,0.3,0", "--report", report.to_str().unwrap()]);
    let r = json(&report);
    let named = r["records"]["timing"].as_str().unwrap().to_string();
    assert_eq!(Path::new(&named), std::path::absolute(dir.join("r.timing.csv")).unwrap(), "{}", r["records"]);
    assert!(r["records"]["csv"].is_null(), "{}", r["records"]);
    let moved = dir.join("moved");
    std::fs::create_dir(&moved).unwrap();
    for name in ["r.json", "r.timing.csv"] {
        std::fs::rename(dir.join(name), moved.join(name)).unwrap();
    }
    let replayed = dir.join("replayed.csv");
    let (code, said) = replay(&[moved.join("r.json").to_str().unwrap(), "--csv", replayed.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{said}");
    assert!(said.contains("no trajectory (no --csv) to compare with"), "{said}");
    let rows = hil_tests::csv_rows(&replayed);
    assert_eq!(rows.len() as u64, r["samples_recorded"].as_u64().unwrap());
    let max = |k: usize| rows.iter().map(|row| row.state[k].abs()).fold(0.0, f64::max);
    assert_eq!(Some(max(2)), r["control"]["max_abs_theta_rad"].as_f64(), "{}", r["control"]);
    assert_eq!(Some(max(0)), r["control"]["max_abs_y_m"].as_f64(), "{}", r["control"]);
}

/// What cannot be replayed is refused before anything is integrated, exit 2, saying why.
#[test]
fn what_cannot_be_replayed_is_refused_by_name() {
    let dir = scratch("replay-refused");
    let report = run_to(&dir, "r", &[]);
    let r = json(&report);
    // A sim's report, a CAN run's, a real drive's: rewritten modes of a real report.
    for (mode, why) in [
        ("sim", "sim is deterministic already"),
        ("real-time, CAN on vcan0", "a run of the CAN loop"),
        ("real-time, CAN on can0, external drive", "there is no model to re-integrate"),
    ] {
        let mut other = r.clone();
        other["mode"] = mode.into();
        let path = dir.join("other.json");
        std::fs::write(&path, serde_json::to_string(&other).unwrap()).unwrap();
        let (code, said) = replay(&[path.to_str().unwrap()]);
        assert_eq!(code, Some(2), "{mode}: {said}");
        assert!(said.contains(why), "{mode}: {said}");
    }
    // Records of another period.
    let mut other = r.clone();
    other["config"]["mpc"]["dt_s"] = 0.04.into();
    let path = dir.join("other.json");
    std::fs::write(&path, serde_json::to_string(&other).unwrap()).unwrap();
    let (code, said) = replay(&[path.to_str().unwrap()]);
    assert_eq!(code, Some(1), "{said}");
    assert!(said.contains("records of another configuration"), "{said}");
    // The replay's output on the recorded trajectory, or on the report itself.
    for target in ["r.csv", "r.json", "r.timing.csv"] {
        let out = dir.join(target);
        let (code, said) = replay(&[report.to_str().unwrap(), "--csv", out.to_str().unwrap()]);
        assert_eq!(code, Some(2), "{said}");
        assert!(said.contains("the replay would overwrite what it replays"), "{said}");
    }
    // A controller's keys may change, the plant's and the period may not (unless asked).
    for (set, why) in [("plant.mu=0.1", "--allow-plant-change"), ("mpc.dt_s=0.1", "keeps the run's period")] {
        let (code, said) = replay(&[report.to_str().unwrap(), "--set", set]);
        assert_eq!(code, Some(2), "{set}: {said}");
        assert!(said.contains(why), "{set}: {said}");
    }
    let (code, said) = replay(&[report.to_str().unwrap(), "--report", dir.join("x.json").to_str().unwrap()]);
    assert_eq!(code, Some(2), "{said}");
    assert!(said.contains("--report goes with --controller"), "{said}");
    // No records where the report says, nor beside it.
    std::fs::remove_file(dir.join("r.timing.csv")).unwrap();
    let (code, said) = replay(&[report.to_str().unwrap()]);
    assert_eq!(code, Some(2), "{said}");
    assert!(said.contains("no timing records") && said.contains("--timing FILE"), "{said}");
    let (code, said) = replay(&[dir.join("r.csv").to_str().unwrap()]);
    assert_eq!(code, Some(2), "{said}");
    assert!(said.contains("not a report"), "{said}");
}

/// What-if on the recorded timing: answers later than the deadline are misses (the plant applies
/// nothing after it), so every sample misses, the force stays zero and the force timeout latches
/// at the first sample whose deadline is force_timeout_s past the start (0.2 s at 20 Hz: sample 4's
/// deadline at 0.225 s); with the misses dropped the stall's samples are answered and held.
#[test]
fn what_if_the_answers_came_later_or_the_misses_never_happened() {
    let dir = scratch("replay-whatif");
    let report = run_to(&dir, "mpc", &["--x0", "0,0,0.3,0", "--fault", "stall:controller@1s+150ms"]);
    let r = json(&report);
    let late = dir.join("late.json");
    let (code, said) = replay(&[report.to_str().unwrap(), "--extra-delay", "30ms", "--report", late.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{said}");
    let late = json(&late);
    assert_eq!(late["misses"], r["samples_recorded"], "{said}");
    assert_eq!(late["force_timeout_at_s"], 0.2, "{said}");
    assert_eq!(late["metrics"]["max_abs_u_n"], 0.0, "never a force: {said}");
    assert_eq!(late["control"]["held"], false, "{said}");
    let kept = dir.join("kept.json");
    let (code, said) = replay(&[report.to_str().unwrap(), "--no-misses", "--report", kept.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{said}");
    let kept = json(&kept);
    assert_eq!((kept["misses"].as_u64(), kept["no_misses"].as_bool()), (Some(0), Some(true)), "{said}");
    assert!(kept["force_timeout_at_s"].is_null(), "{said}");
    assert_eq!(kept["control"]["held"], true, "{said}");
    // Up to the stall the run is the run: it departs only where the recorded misses were.
    let first_miss = r["deadline"]["first_missed_seqs"][0].as_u64().unwrap();
    assert!(kept["departs"]["seq"].as_u64().unwrap() >= first_miss, "{said}");
    // A lockstep run has no timing to change.
    let lockstep = run_to(&dir, "lockstep", &["--lockstep"]);
    let (code, said) = replay(&[lockstep.to_str().unwrap(), "--delay-scale", "2"]);
    assert_eq!(code, Some(2), "{said}");
    assert!(said.contains("there is no timing to change"), "{said}");
}

/// The report and its records must be of one run, and the records what a plant writes: what a
/// hostile user tried (a report beside another run's files, edited counts, a deleted CSV, a CSV
/// with CRs, a NaN force, a flag of 2, two choices of controller, a what-if that changes nothing)
/// is found, each by name.
#[test]
fn a_report_and_records_that_are_not_one_runs_are_refused() {
    let dir = scratch("replay-mismatch");
    let report = run_to(&dir, "r", &["--fault", "stall:controller@1s+300ms", "--set", "run.force_timeout_fails=false"]);
    let r = json(&report);
    let edited = dir.join("edited.json");
    let write = |v: &serde_json::Value| std::fs::write(&edited, serde_json::to_string(v).unwrap()).unwrap();
    // Edited counts.
    let mut other = r.clone();
    other["deadline"]["misses"] = 0.into();
    write(&other);
    let (code, said) = replay(&[edited.to_str().unwrap()]);
    assert_eq!(code, Some(1), "{said}");
    assert!(said.contains("the report says 0 misses, its records"), "{said}");
    let mut other = r.clone();
    other["control"]["max_abs_theta_rad"] = 0.1.into();
    write(&other);
    let (code, said) = replay(&[edited.to_str().unwrap()]);
    assert_eq!(code, Some(1), "{said}");
    assert!(said.contains("max |theta| 0.1 rad"), "{said}");
    // The recorded force timeout is said with a controller too (the run's own: the run again).
    let own = dir.join("own.json");
    let (code, said) = replay(&[report.to_str().unwrap(), "--controller", "mpc", "--report", own.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{said}");
    assert_eq!(json(&own)["force_timeout_at_s"], r["safety"]["force_timeout_at_s"], "{said}");
    // --report - is JSON on stdout alone (the text on stderr).
    let out = hil_bench(&["replay", report.to_str().unwrap(), "--controller", "lqr", "--report", "-"]);
    let parsed: Result<serde_json::Value, _> = serde_json::from_slice(&out.stdout);
    assert!(parsed.is_ok_and(|v| v["mode"] == "replay"), "{}", String::from_utf8_lossy(&out.stdout));
    // Two choices of controller; a what-if that changes nothing is still a what-if.
    let (code, said) = replay(&[report.to_str().unwrap(), "--controller", "lqr", "--set", "controller.kind=\"none\""]);
    assert_eq!(code, Some(2), "{said}");
    assert!(said.contains("both choose the controller"), "{said}");
    let same = dir.join("same.json");
    let (code, said) = replay(&[report.to_str().unwrap(), "--delay-scale", "1", "--report", same.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{said}");
    assert_eq!(json(&same)["equal_to_run"], true, "the recorded timing, the run's controller: {said}");
    let (code, said) = replay(&[report.to_str().unwrap(), "--extra-delay", "1e9"]);
    assert_eq!(code, Some(2), "{said}");
    // A CSV with CRs is not the bytes a run writes; the run's own controller then fails too.
    let csv = dir.join("r.csv");
    let original = std::fs::read_to_string(&csv).unwrap();
    let mut with_cr: Vec<String> = original.lines().map(str::to_string).collect();
    with_cr[10].push('\r');
    std::fs::write(&csv, with_cr.join("\n") + "\n").unwrap();
    let (code, said) = replay(&[report.to_str().unwrap()]);
    assert_eq!(code, Some(1), "{said}");
    assert!(said.contains("in its line's text only"), "{said}");
    let (code, said) = replay(&[report.to_str().unwrap(), "--controller", "mpc"]);
    assert_eq!(code, Some(1), "{said}");
    assert!(said.contains("the run's own controller and configuration did not give the run again"), "{said}");
    std::fs::write(&csv, &original).unwrap();
    // Records no plant writes: a NaN force, a flag of 2, a repeated row.
    let timing = dir.join("r.timing.csv");
    let records = std::fs::read_to_string(&timing).unwrap();
    let mut lines: Vec<String> = records.lines().map(str::to_string).collect();
    let edit = |lines: &[String], k: usize, field: usize, value: &str| -> String {
        let mut lines = lines.to_vec();
        let mut fields: Vec<String> = lines[k].split(',').map(str::to_string).collect();
        fields[field] = value.to_string();
        lines[k] = fields.join(",");
        lines.join("\n") + "\n"
    };
    // A sample this run answered in time (a loaded machine misses some: the edits need one that
    // was not).
    let k = (1..lines.len())
        .find(|&k| {
            let fields: Vec<&str> = lines[k].split(',').collect();
            k >= 2 && fields[5] == "0" && !fields[4].is_empty()
        })
        .expect("a sample answered in time");
    let line = format!("line {}", k + 1);
    for (text, why) in [
        (edit(&lines, k, 6, "NaN"), "the plant applies only finite forces"),
        (edit(&lines, k, 5, "2"), "missed = \"2\": 0 or 1"),
        (edit(&lines, k, 5, "1"), "a sample misses exactly when no answer was applied"),
    ] {
        std::fs::write(&timing, text).unwrap();
        let (code, said) = replay(&[report.to_str().unwrap()]);
        assert_eq!(code, Some(1), "{why}: {said}");
        assert!(said.contains(why) && said.contains(&line), "{why}: {said}");
    }
    lines.insert(k + 1, lines[k].clone());
    std::fs::write(&timing, lines.join("\n") + "\n").unwrap();
    let (code, said) = replay(&[report.to_str().unwrap()]);
    assert_eq!(code, Some(1), "{said}");
    let repeated = format!("line {}: sample {} where sample {} was expected", k + 2, k - 1, k);
    assert!(said.contains(&repeated), "{said}");
    std::fs::write(&timing, &records).unwrap();
    // A report beside its own files (copied whole) replays those, not the ones its paths name.
    let copy = dir.join("copy");
    std::fs::create_dir(&copy).unwrap();
    for name in ["r.json", "r.csv", "r.timing.csv"] {
        std::fs::copy(dir.join(name), copy.join(name)).unwrap();
    }
    let (code, said) = replay(&[copy.join("r.json").to_str().unwrap()]);
    assert_eq!(code, Some(0), "{said}");
    assert!(said.contains(&copy.join("r.timing.csv").display().to_string()), "{said}");
    // The CSV the report names, deleted: refused, not taken for a run without one.
    std::fs::remove_file(&csv).unwrap();
    let (code, said) = replay(&[report.to_str().unwrap()]);
    assert_eq!(code, Some(2), "{said}");
    assert!(said.contains("is not there, nor beside the report"), "{said}");
}
