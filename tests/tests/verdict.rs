//! A run that loses the pendulum says so: the fall and the rail end are events of every report,
//! with times that agree with the trajectory; the end stops hold the cart on the rail; with
//! run.stop_on_fall the plant goes to zero force at the fall and the run ends.

use bench::csv::Row;
use hil_tests::{csv_rows, hil_bench, json, scratch};

const DT_S: f64 = 0.05;

#[test]
fn a_run_beyond_the_region_of_attraction_reports_the_fall_where_the_csv_shows_it() {
    let dir = scratch("verdict-fall");
    let (report, csv) = (dir.join("report.json"), dir.join("run.csv"));
    let out = hil_bench(&[
        "run",
        "--x0",
        "0,0,1.3,0",
        "--duration",
        "5",
        "--report",
        report.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
    ]);
    // The bench worked: exit 0, whatever the pendulum did.
    assert!(out.status.success());
    let control = &json(&report)["control"];
    let rows = csv_rows(&csv);
    let crossing = rows.iter().find(|r| r.state[2].abs() > std::f64::consts::FRAC_PI_2).expect("the CSV shows a fall");
    let fell_at_s = control["fell_at_s"].as_f64().expect("a fall event");
    assert!((fell_at_s - crossing.t_s).abs() <= DT_S + 1e-9, "fell at {fell_at_s} s, CSV at {} s", crossing.t_s);
    assert_eq!(control["held"], false);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let outcome_line = stdout.lines().position(|l| l.starts_with("run (")).unwrap();
    assert!(stdout.lines().nth(outcome_line + 1).unwrap().contains("pendulum fell at"), "{stdout}");
}

#[test]
fn a_run_without_controller_reports_the_fall_where_the_csv_shows_it() {
    let dir = scratch("verdict-none");
    let (report, csv) = (dir.join("report.json"), dir.join("run.csv"));
    let out = hil_bench(&[
        "run",
        "--controller",
        "none",
        "--duration",
        "3",
        "--report",
        report.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    let r = json(&report);
    let rows = csv_rows(&csv);
    assert!(rows.iter().all(|r| r.force_n == 0.0), "no controller, no force");
    let c = &r["controller"];
    assert_eq!(c["kind"], "none");
    let paths = c["paths"].as_object().expect("paths by name");
    assert_eq!(paths.keys().collect::<Vec<_>>(), ["none"], "nothing was solved: {paths:?}");
    let crossing = rows.iter().find(|r| r.state[2].abs() > std::f64::consts::FRAC_PI_2).expect("it falls");
    let fell_at_s = r["control"]["fell_at_s"].as_f64().expect("a fall event");
    assert!((fell_at_s - crossing.t_s).abs() <= DT_S + 1e-9, "fell at {fell_at_s} s, CSV at {} s", crossing.t_s);
    assert!(String::from_utf8_lossy(&out.stdout).contains("pendulum fell at"));
}

#[test]
fn sim_says_whether_the_pendulum_held() {
    let out = hil_bench(&["sim", "--controller", "none", "--duration", "3"]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("pendulum fell at"));
    let out = hil_bench(&["sim", "--x0", "0,0,0.2,0", "--duration", "3"]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("pendulum held"));
}

#[test]
fn the_end_stop_holds_the_cart_on_the_rail() {
    // The paper's case travels to 1.31 m; a 1 m rail stops it.
    let dir = scratch("verdict-rail");
    let csv = dir.join("sim.csv");
    let out = hil_bench(&["sim", "--set", "plant.rail_half_length_m=1.0", "--csv", csv.to_str().unwrap()]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("cart at the rail end from"));
    let rows = csv_rows(&csv);
    assert!(rows.iter().all(|r| r.state[0].abs() <= 1.0 + 1e-9), "a row beyond the stop");
    let held: Vec<&Row> = rows.iter().filter(|r| r.state[0].abs() == 1.0 && r.force_n * r.state[0] > 0.0).collect();
    assert!(!held.is_empty(), "the cart was never held at the stop");
    assert!(held.iter().all(|r| r.state[1] == 0.0), "a cart held at the stop and pushed outward moves");
}

#[test]
fn stop_on_fall_makes_the_force_zero_at_the_fall_and_ends_the_run() {
    let dir = scratch("verdict-stop");
    for mode in ["real-time", "lockstep"] {
        let (report, csv) = (dir.join(format!("{mode}.json")), dir.join(format!("{mode}.csv")));
        let mut args = vec![
            "run",
            "--x0",
            "0,0,1.3,0",
            "--duration",
            "5",
            "--set",
            "run.stop_on_fall=true",
            "--report",
            report.to_str().unwrap(),
            "--csv",
            csv.to_str().unwrap(),
        ];
        if mode == "lockstep" {
            args.push("--lockstep");
        }
        let out = hil_bench(&args);
        assert!(out.status.success(), "{mode}: stopping at the fall is the bench working");
        let r = json(&report);
        assert!(r["outcome"].as_str().unwrap().starts_with("stopped: the pendulum fell"), "{mode}: {}", r["outcome"]);
        let fell_at_s = r["control"]["fell_at_s"].as_f64().unwrap();
        let rows = csv_rows(&csv);
        let fall = rows.iter().position(|r| r.t_s >= fell_at_s - 1e-9).unwrap();
        // Zero force from the fall sample on (so from the next at the latest), a few samples, the end.
        assert!(rows[fall + 1..].iter().all(|r| r.force_n == 0.0), "{mode}: force after the fall");
        assert_eq!(rows.len(), fall + 4, "{mode}: three samples recorded after the fall");
        assert!(r["safety"]["safe_state_at_s"].as_f64().unwrap() <= fell_at_s + DT_S + 1e-9, "{mode}: {}", r["safety"]);
    }
}

#[test]
fn a_run_cut_short_upright_is_not_judged_held() {
    // The controller exits at 1 s of a 3 s run, the pendulum at rest: upright when the run ended,
    // held by nothing; and a run interrupted while connecting has nothing to judge at all.
    let dir = hil_tests::scratch("verdict-short");
    let report = dir.join("r.json");
    let out = hil_tests::run_with_python(
        "tests/controllers/quits.py",
        &["--duration", "3", "--x0", "0,0,0,0", "--report", report.to_str().unwrap()],
    );
    assert_eq!(out.status.code(), Some(1));
    let r = hil_tests::json(&report);
    let control = &r["control"];
    assert!(control["held"].is_null() && control["fell_at_s"].is_null(), "{control}");
    let summary = control["summary"].as_str().unwrap();
    assert!(
        summary.starts_with("not judged: the run ended at ") && summary.ends_with("of its 3.00 s (upright until then)")
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains(summary) && !stdout.contains("pendulum held"), "{stdout}");
}
