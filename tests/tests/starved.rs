//! A hil-bench starved of CPU while the loop runs (as on a slow machine whose loop processes,
//! at SCHED_FIFO, leave it none): what the plant sent still reaches the report, and what could
//! not is counted, never taken for a death. The controller `tests/controllers/starves_bench.py`
//! stops hil-bench (SIGSTOP) at sample 0 and lets it go on only after the last answer.

use hil_tests::{csv_rows, hil_bench, json, python, scratch, workspace};

fn starving_controller(samples: u64) -> String {
    format!("{} {} {samples}", python().display(), workspace().join("tests/controllers/starves_bench.py").display())
}

fn plant_proc(report: &serde_json::Value) -> serde_json::Value {
    report["processes"].as_array().unwrap().iter().find(|p| p["name"] == "plant-proc").unwrap().clone()
}

#[test]
fn a_lockstep_run_that_ends_before_hil_bench_looks_is_recorded_whole() {
    let dir = scratch("starved-short");
    let (report, csv, sim_csv) = (dir.join("r.json"), dir.join("run.csv"), dir.join("sim.csv"));
    let command = starving_controller(200);
    let args = ["--x0", "0,0,0,0", "--duration", "10"];
    let mut run = vec!["run", "--lockstep", "--controller-cmd", &command, "--report", report.to_str().unwrap()];
    run.extend(["--csv", csv.to_str().unwrap()]);
    run.extend(args);
    let out = hil_bench(&run);
    let r = json(&report);
    assert!(out.status.success(), "{}\n{}", r["outcome"], String::from_utf8_lossy(&out.stderr));
    assert_eq!(r["outcome"], "completed");
    assert_eq!((r["samples_recorded"].as_u64(), r["plant_records_sent"].as_u64()), (Some(200), Some(200)));
    assert_eq!(r["plant_records_lost"], 0);
    let plant = plant_proc(&r);
    assert_eq!((plant["died"].as_bool(), plant["ended"].as_str()), (Some(false), Some("exited 0")), "{plant}");
    // What was recorded is the loop's own trajectory: the open loop at rest, as sim has it.
    let mut sim = vec!["sim", "--controller", "none", "--csv", sim_csv.to_str().unwrap()];
    sim.extend(args);
    assert!(hil_bench(&sim).status.success());
    assert_eq!(csv_rows(&csv).len(), 200);
    assert_eq!(std::fs::read(&csv).unwrap(), std::fs::read(&sim_csv).unwrap(), "the CSV equals sim's");
}

#[test]
fn records_lost_past_the_taps_buffer_are_counted_and_the_plant_did_not_die() {
    // 5000 samples while hil-bench sleeps: its record tap keeps the newest 4096 records
    // (hil_core::ipc::TAP_BUFFER), the plant's last one among them, so exactly the first 905
    // sample records are lost, and the report says so.
    let dir = scratch("starved-long");
    let report = dir.join("r.json");
    let command = starving_controller(5000);
    let out = hil_bench(&[
        "run",
        "--lockstep",
        "--controller-cmd",
        &command,
        "--x0",
        "0,0,0,0",
        "--duration",
        "250",
        "--report",
        report.to_str().unwrap(),
    ]);
    let r = json(&report);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "records were lost: the run fails\n{stderr}");
    let kept = hil_core::ipc::TAP_BUFFER as u64 - 1;
    let lost = 5000 - kept;
    assert_eq!((r["plant_records_sent"].as_u64(), r["plant_records_lost"].as_u64()), (Some(5000), Some(lost)));
    assert_eq!(r["samples_recorded"].as_u64(), Some(kept));
    let outcome = r["outcome"].as_str().unwrap();
    assert!(
        outcome.starts_with("incomplete: plant-proc's loop ended normally (ran every sample, 5000 records sent)")
            && outcome.contains(&format!("{lost} of its 5000 records never reached hil-bench")),
        "{outcome}"
    );
    let plant = plant_proc(&r);
    assert_eq!((plant["died"].as_bool(), plant["ended"].as_str()), (Some(false), Some("exited 0")), "{plant}");
    assert!(!stderr.contains("died"), "{stderr}");
}
