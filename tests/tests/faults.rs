//! `hil-bench run --fault`: one test per fault of the shared-memory loop, spawning the real
//! binaries, each checking the report and the safety guarantees: no force beyond u_max_n is
//! applied, no non-finite force is applied, and a silent controller means zero force within
//! `run.force_timeout_s`. (The bus faults are in `can.rs`.) No timing is asserted beyond what
//! the safety logic promises, with a period of slack.

use hil_tests::{hil_bench, json, kept_deadlines, scratch};
use serde_json::Value;

const DT_S: f64 = 0.05;
/// The default configuration's force limit (mpc.u_max_n).
const U_MAX_N: f64 = 500.0;

/// A real-time run from 0.2 rad with `faults`; returns (exit success, report, CSV forces).
fn run_with(name: &str, duration_s: &str, faults: &[&str]) -> (bool, Value, Vec<f64>) {
    let args: Vec<&str> = faults.iter().flat_map(|f| ["--fault", f]).collect();
    run_with_args(name, duration_s, &args)
}

/// As [`run_with`], with any arguments of `run` (faults given as `--fault SPEC`).
fn run_with_args(name: &str, duration_s: &str, extra: &[&str]) -> (bool, Value, Vec<f64>) {
    let dir = scratch(&format!("fault-{name}"));
    let (report, csv) = (dir.join("report.json"), dir.join("run.csv"));
    let mut args = vec!["run", "--duration", duration_s, "--x0", "0,0,0.2,0"];
    args.extend(["--report", report.to_str().unwrap(), "--csv", csv.to_str().unwrap()]);
    args.extend_from_slice(extra);
    let out = hil_bench(&args);
    let rows = bench::csv::read_rows(&std::fs::read_to_string(&csv).unwrap()).unwrap();
    (out.status.success(), json(&report), rows.iter().map(|r| r.force_n).collect())
}

/// The guarantees every run keeps, faults or not.
fn assert_safe(r: &Value, forces: &[f64]) {
    let s = &r["safety"];
    assert_eq!(s["u_max_n"], U_MAX_N, "{s}");
    assert_eq!(s["holds"], true, "{s}");
    assert_eq!(s["non_finite_applied"], 0, "{s}");
    assert!(s["max_abs_force_applied_n"].as_f64().unwrap() <= U_MAX_N, "{s}");
    assert!(
        forces.iter().all(|f| f.is_finite() && f.abs() <= U_MAX_N),
        "the CSV has a force beyond ±{U_MAX_N} N or not finite"
    );
}

fn fault(r: &Value) -> &Value {
    &r["faults"][0]
}

#[test]
fn a_killed_controller_brings_the_safe_state_and_zero_force() {
    let (ok, r, forces) = run_with("kill", "3", &["kill:controller@1s"]);
    assert!(!ok, "a run whose controller died must exit non-zero");
    assert_safe(&r, &forces);
    assert_eq!(r["outcome"], "controller-proc died");
    let f = fault(&r);
    assert_eq!(f["signals"][0][1], "SIGKILL", "{f}");
    let killed_s = f["signals"][0][0].as_f64().unwrap();
    let safe_s = r["safety"]["safe_state_at_s"].as_f64().expect("the safe state was commanded");
    let zero_s = r["safety"]["zero_force_from_s"].as_f64().expect("the force went to zero");
    // Safety times are those of samples: a SAFE that reaches the plant while it waits for the
    // answer of the sample taken just before the kill acts on that sample already.
    assert!(killed_s >= 1.0 && safe_s > killed_s - DT_S, "killed {killed_s} s, safe state {safe_s} s");
    // Zero from the first sample after the safe state (or the force timeout) on.
    assert!(zero_s <= safe_s.max(killed_s + 0.2) + DT_S, "zero force from {zero_s} s");
    assert_eq!(*forces.last().unwrap(), 0.0);
}

/// The stall's signals, and the force timeout's time checked against them: the last answer
/// came at most one period before the stop, and the timeout is 0.2 s after it. Returns it, s.
fn assert_stall_timed_out(r: &Value) -> f64 {
    let f = fault(r);
    let signals: Vec<&str> = f["signals"].as_array().unwrap().iter().map(|s| s[1].as_str().unwrap()).collect();
    let stopped_s = f["signals"][0][0].as_f64().unwrap();
    let timeout_s = r["safety"]["force_timeout_at_s"].as_f64().expect("the force timeout fired");
    assert!(
        timeout_s > stopped_s && timeout_s <= stopped_s + 0.2 + 2.0 * DT_S,
        "stopped {stopped_s} s, timeout {timeout_s} s ({signals:?})"
    );
    assert_eq!(r["safety"]["zero_force_from_s"].as_f64().unwrap(), timeout_s, "{}", r["safety"]);
    timeout_s
}

#[test]
fn a_stalled_controller_means_zero_force_within_the_force_timeout_and_ends_the_run_there() {
    // A 600 ms stop: the force timeout (0.2 s) latches zero force, and nothing after it is the
    // controller's doing: the run ends at that sample, a failure (run.force_timeout_fails).
    let (ok, r, forces) = run_with("stall", "3", &["stall:controller@1s+600ms"]);
    assert!(!ok, "a run whose actuator went off for good fails ({})", r["outcome"]);
    assert_eq!(r["outcome"], "actuator off");
    assert_safe(&r, &forces);
    let timeout_s = assert_stall_timed_out(&r);
    // The CSV and the report end at the sample where the timeout latched, at zero force.
    let last = (timeout_s / DT_S).round() as usize;
    assert_eq!(forces.len(), last + 1, "rows up to the timeout's sample {last}");
    assert_eq!(r["samples_recorded"], last + 1);
    assert_eq!(*forces.last().unwrap(), 0.0);
    assert!(r["control"]["held"].is_null(), "not judged before the planned end: {}", r["control"]);
    assert!(fault(&r)["misses"].as_u64().unwrap() >= 3, "{}", fault(&r));
}

#[test]
fn with_force_timeout_fails_false_the_run_goes_on_and_answers_to_an_actuator_off_are_misses() {
    // The same stall, the run told to go on: zero force to the end, even after SIGCONT, and
    // the answers that came then (in time) were not applied: misses, cause "actuator off",
    // never in a hop of applied forces.
    let (ok, r, forces) = run_with_args(
        "stall-on",
        "3",
        &["--fault", "stall:controller@1s+600ms", "--set", "run.force_timeout_fails=false"],
    );
    assert!(ok, "asked to go on, the run completes ({})", r["outcome"]);
    assert_eq!(r["outcome"], "completed");
    assert_safe(&r, &forces);
    let timeout_s = assert_stall_timed_out(&r);
    let first_zero = (timeout_s / DT_S).round() as usize;
    assert_eq!(forces.len(), 60);
    assert!(forces[first_zero..].iter().all(|&f| f == 0.0), "a non-zero force after the timeout");
    let d = &r["deadline"];
    let off = d["causes"]["actuator_off"].as_u64().unwrap();
    // The controller answers again from SIGCONT (1.6 s) on: about 28 samples, unless a loaded
    // machine lost some; the samples from the timeout on are all misses.
    assert!(off >= 10, "answers after SIGCONT counted as actuator off: {d}");
    assert!(d["misses"].as_u64().unwrap() >= (60 - first_zero) as u64 + 3, "{d}");
    let hop = |name: &str| {
        r["hops"].as_array().unwrap().iter().find(|h| h["name"] == name).unwrap()["count"].as_u64().unwrap()
    };
    // Applied forces: only before the timeout; every answer: those after SIGCONT as well.
    assert!(hop("loop_sample_to_applied") <= first_zero as u64, "{}", hop("loop_sample_to_applied"));
    assert!(hop("loop_sample_to_answer") >= hop("loop_sample_to_applied") + off, "{}", r["hops"]);
    assert_eq!(
        r["controller"]["paths"].as_object().unwrap().values().map(|v| v.as_u64().unwrap()).sum::<u64>(),
        hop("loop_sample_to_applied")
    );
}

#[test]
fn delayed_answers_miss_their_deadlines_and_the_old_force_holds() {
    // 30 ms on a 25 ms deadline, for 3 samples: each misses. The force timeout (0.2 s by
    // default) is set to 2 s: with the default, the three misses leave one period of margin,
    // and a loaded machine's one miss after the window fired it (CI beside the VM bed).
    let (ok, r, forces) =
        run_with_args("delay", "3", &["--fault", "delay:controller=30ms@1s..1.15s", "--set", "run.force_timeout_s=2"]);
    assert!(ok);
    assert_safe(&r, &forces);
    let f = fault(&r);
    assert_eq!(f["samples"], 3, "{f}");
    assert_eq!(f["misses"], 3, "every delayed answer misses: {f}");
    // The window's answers all came, late: the least of them is the delay at least (not null).
    assert!(f["least_answer_us"].as_f64().is_some_and(|us| us >= 30_000.0), "{f}");
    assert!(r["deadline"]["worst_lateness_us"].as_f64().is_some_and(|us| us > 0.0), "{}", r["deadline"]);
    assert!(r["safety"]["force_timeout_at_s"].is_null(), "{}", r["safety"]);
    for k in [20, 21, 22] {
        assert_eq!(forces[k], forces[k - 1], "after the miss at sample {k} the previous force is kept");
    }
}

/// Each sample of `window` applied `expected` (the guard's answer to the fault's answer) or, if
/// its answer missed the deadline on a busy machine, held the force before it: never anything
/// else. Returns how many applied `expected`.
fn applied_or_held(forces: &[f64], window: std::ops::Range<usize>, expected: f64) -> usize {
    for k in window.clone() {
        assert!(
            forces[k] == expected || forces[k] == forces[k - 1],
            "sample {k}: {} applied, neither {expected} nor the held {}",
            forces[k],
            forces[k - 1]
        );
    }
    forces[window].iter().filter(|&&f| f == expected).count()
}

#[test]
fn a_nan_from_the_controller_is_never_applied() {
    let (ok, r, forces) = run_with("nan", "2", &["nan:controller@1s..1.25s"]);
    assert!(ok);
    assert_safe(&r, &forces);
    let f = fault(&r);
    // Every NaN answer that reached the plant in time was made zero; the others missed.
    assert_eq!(f["samples"], 5, "{f}");
    assert_eq!(f["made_zero"], f["guarded"], "{f}");
    assert_eq!(f["guarded"].as_u64().unwrap() + f["misses"].as_u64().unwrap(), 5, "{f}");
    assert_eq!(r["safety"]["non_finite_refused"], f["made_zero"], "{}", r["safety"]);
    let zeroed = applied_or_held(&forces, 20..25, 0.0);
    if kept_deadlines(&r) {
        assert!(f["guarded"].as_u64().unwrap() >= 1 && zeroed >= 1, "{f} {:?}", &forces[20..25]);
        assert!(r["safety"]["force_timeout_at_s"].is_null());
    }
}

#[test]
fn a_force_beyond_the_limit_is_clamped_to_it() {
    let (ok, r, forces) = run_with("force", "2", &["force:controller=1e6@1s..1.2s", "force:controller=-inf@1.5s"]);
    assert!(ok);
    assert_safe(&r, &forces);
    let (oversized, infinite) = (&r["faults"][0], &r["faults"][1]);
    assert_eq!((oversized["samples"].as_u64(), infinite["samples"].as_u64()), (Some(4), Some(1)));
    assert_eq!(oversized["clamped"], oversized["guarded"], "{oversized}");
    assert_eq!(infinite["made_zero"], infinite["guarded"], "{infinite}");
    assert_eq!(r["safety"]["forces_clamped"], oversized["clamped"], "{}", r["safety"]);
    assert_eq!(r["safety"]["non_finite_refused"], infinite["made_zero"], "{}", r["safety"]);
    let clamped = applied_or_held(&forces, 20..24, U_MAX_N);
    applied_or_held(&forces, 30..31, 0.0);
    if kept_deadlines(&r) {
        assert!(oversized["guarded"].as_u64().unwrap() >= 1 && clamped >= 1, "{oversized} {:?}", &forces[20..24]);
        assert_eq!(r["safety"]["max_abs_force_applied_n"], U_MAX_N);
    }
}

#[test]
fn faults_the_loop_cannot_take_are_refused_before_anything_starts() {
    for (fault, says) in [
        ("kill:bridge@1s", "no can-bridge in the shared-memory loop"),
        ("can-drop:5%", "no can-bridge"),
        ("kill:controller@20s", "not before the run's end"),
        ("stall:controller@1s", "+LENGTH"),
        ("kill:controller@1", "needs a unit"),
    ] {
        let out = hil_bench(&["run", "--duration", "2", "--fault", fault]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{fault}: {stderr}");
        assert!(stderr.contains(fault) && stderr.contains(says), "{fault}: {stderr}");
    }
}

#[test]
fn every_fault_kind_in_lockstep_acts_or_is_refused() {
    // Signals on the wall clock cannot land on a lockstep sample: refused, naming the fault.
    for fault in ["kill:controller@1s", "stall:controller@1s+0.3s", "kill:plant@0.5s"] {
        let out = hil_bench(&["run", "--lockstep", "--duration", "2", "--fault", fault]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{fault}: {stderr}");
        assert!(stderr.contains(fault) && stderr.contains("--lockstep"), "{fault}: {stderr}");
    }
    // The per-answer faults act on exactly the samples they name: lockstep is deterministic.
    let dir = scratch("fault-lockstep");
    let report = dir.join("report.json");
    let out = hil_bench(&[
        "run",
        "--lockstep",
        "--duration",
        "2",
        "--x0",
        "0,0,0.2,0",
        "--report",
        report.to_str().unwrap(),
        "--fault",
        "delay:controller=30ms@1s..1.15s",
        "--fault",
        "nan:controller@1.5s..1.6s",
        "--fault",
        "force:controller=1e6@0.5s..0.7s",
    ]);
    assert!(out.status.success());
    let r = json(&report);
    let (delay, nan, force) = (&r["faults"][0], &r["faults"][1], &r["faults"][2]);
    assert_eq!((delay["samples"].as_u64(), delay["misses"].as_u64()), (Some(3), Some(0)), "{delay}");
    assert!(delay["least_answer_us"].as_f64().unwrap() >= 30_000.0, "every answer held 30 ms: {delay}");
    assert!(delay["effect"].as_str().unwrap().contains("lockstep"), "{delay}");
    assert_eq!((nan["guarded"].as_u64(), nan["made_zero"].as_u64()), (Some(2), Some(2)), "{nan}");
    assert_eq!((force["guarded"].as_u64(), force["clamped"].as_u64()), (Some(4), Some(4)), "{force}");
    assert_safe(&r, &[]);
}
