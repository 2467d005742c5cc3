//! Recordings made with `--rerun`, checked with the stock Rerun CLI (`rerun rrd verify`) and
//! Python SDK, which `tests/rerun/run` installs (pinned) before running these with `--ignored`.

use bench::csv::read_rows;
use hil_tests::{hil_bench, json, scratch};
use std::path::{Path, PathBuf};
use std::process::Command;

const NEEDS: &str = "needs rerun-sdk: run tests/rerun/run";

/// Entities every recording of a closed loop has.
const ENTITIES: [&str; 15] = [
    "plant/y",
    "plant/y_dot",
    "plant/theta",
    "plant/theta_dot",
    "control/u",
    "control/u_applied",
    "plant/friction/coulomb_n",
    "plant/friction/viscous_n",
    "plant/friction/normal_n",
    "mpc/solve_us",
    "mpc/path",
    "mpc/iterations",
    "cartpole/cart",
    "cartpole/rod",
    "cartpole/rail",
];

fn python() -> PathBuf {
    PathBuf::from(
        std::env::var_os("HIL_RERUN_PYTHON").unwrap_or_else(|| panic!("HIL_RERUN_PYTHON is not set: {NEEDS}")),
    )
}

/// `rerun rrd verify FILE` (the stock CLI of the pinned version).
fn verify(file: &Path) {
    let rerun = python().with_file_name("rerun");
    let out = Command::new(&rerun).args(["rrd", "verify"]).arg(file).output().expect("rerun runs");
    eprintln!(
        "$ rerun rrd verify {}\n{}\n{}",
        file.display(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "rerun rrd verify refused {}", file.display());
}

/// The recording's entities and the sim_time series of `entities`, read by the Python SDK.
fn read(file: &Path, entities: &[&str]) -> serde_json::Value {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("rerun/read_rrd.py");
    let out = Command::new(python()).arg(script).arg(file).args(entities).output().expect("python runs");
    assert!(out.status.success(), "read_rrd.py: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Checks entities, row counts and that plant/theta equals the CSV's theta.
fn check_against_csv(rrd: &Path, csv: &Path, extra: &[String]) {
    verify(rrd);
    let rows = read_rows(&std::fs::read_to_string(csv).unwrap()).unwrap();
    let got = read(rrd, &["plant/theta", "control/u_applied"]);
    let entities: Vec<&str> = got["entities"].as_array().unwrap().iter().map(|e| e.as_str().unwrap()).collect();
    for e in ENTITIES.iter().copied().chain(extra.iter().map(String::as_str)) {
        assert!(entities.contains(&e), "no {e} in {entities:?}");
    }
    assert!(got["blueprints"].as_u64().unwrap() >= 1, "no blueprint in the recording");
    let theta = got["series"]["plant/theta"].as_array().unwrap();
    assert_eq!(theta.len(), rows.len(), "plant/theta rows vs CSV rows");
    for (point, row) in theta.iter().zip(&rows) {
        let (t, value) = (point[0].as_f64().unwrap(), point[1].as_f64().unwrap());
        assert!((t - row.t_s).abs() < 1e-9, "time {t} vs {}", row.t_s);
        assert_eq!(value, row.state[2], "theta at {t} s");
    }
    let u = got["series"]["control/u_applied"].as_array().unwrap();
    assert_eq!(u.len(), rows.len());
    assert!(
        u.iter().zip(&rows).all(|(p, r)| p[1].as_f64().unwrap() == r.force_n),
        "u_applied differs from the CSV's u"
    );
}

#[test]
#[ignore = "needs rerun-sdk: run tests/rerun/run"]
fn a_sim_recording_is_valid_and_holds_what_the_csv_holds() {
    let dir = scratch("rerun-sim");
    let (rrd, csv) = (dir.join("sim.rrd"), dir.join("sim.csv"));
    let out = hil_bench(&["sim", "--csv", csv.to_str().unwrap(), "--rerun", &format!("save={}", rrd.display())]);
    assert!(out.status.success());
    check_against_csv(&rrd, &csv, &[]);
}

#[test]
#[ignore = "needs rerun-sdk: run tests/rerun/run"]
fn a_run_recording_is_valid_and_holds_what_the_csv_holds() {
    let dir = scratch("rerun-run");
    let (rrd, csv, report) = (dir.join("run.rrd"), dir.join("run.csv"), dir.join("run.json"));
    let out = hil_bench(&[
        "run",
        "--duration",
        "3",
        "--x0",
        "0,0,0.2,0",
        "--csv",
        csv.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
        "--rerun",
        &format!("save={}", rrd.display()),
    ]);
    assert!(out.status.success());
    let r = json(&report);
    let sink = &r["rerun"][0];
    assert_eq!(sink["dropped"], 0, "{sink}");
    assert_eq!(sink["logged"], 60, "{sink}");
    assert_eq!(sink["complete"], true, "{sink}");
    let hops: Vec<String> =
        r["hops"].as_array().unwrap().iter().map(|h| format!("latency/{}_us", h["name"].as_str().unwrap())).collect();
    check_against_csv(&rrd, &csv, &hops);
}

#[test]
#[ignore = "needs rerun-sdk: run tests/rerun/run"]
fn a_viewer_that_never_reads_costs_the_loop_nothing_and_is_reported_incomplete() {
    // Accepts connections (the kernel does, from the backlog) and never reads a byte.
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("connect=rerun+http://{}/proxy", listener.local_addr().unwrap());
    let dir = scratch("rerun-stalled");
    let mut misses = Vec::new();
    for (name, rerun) in [("stalled", Some(url.as_str())), ("plain", None)] {
        let report = dir.join(format!("{name}.json"));
        let mut args = vec!["run", "--duration", "3", "--x0", "0,0,0.2,0", "--report", report.to_str().unwrap()];
        if let Some(sink) = rerun {
            args.extend(["--rerun", sink]);
        }
        assert!(hil_bench(&args).status.success(), "{name}");
        let r = json(&report);
        // A supervisor held up by its viewer would fall behind the loop and end the run short.
        assert_eq!((r["outcome"].as_str(), r["samples_recorded"].as_u64()), (Some("completed"), Some(60)), "{name}");
        misses.push(r["deadline"]["misses"].as_u64().unwrap());
        if rerun.is_some() {
            let sink = &r["rerun"][0];
            eprintln!("stalled viewer: {sink}");
            let (logged, dropped, unsent) =
                (sink["logged"].as_u64().unwrap(), sink["dropped"].as_u64().unwrap(), sink["unsent"].as_u64().unwrap());
            assert!(logged + dropped + unsent >= 60, "every sample is logged, dropped or counted as unsent: {sink}");
            assert_eq!(sink["complete"], false, "a viewer that never reads cannot have received everything: {sink}");
        }
    }
    // Misses depend on how busy this machine is, so the two runs' are shown, not compared; the
    // viewer's cost to the loop in time is not a test's to assert (recorder/tests/stalled_viewer.rs
    // checks that a stalled viewer's samples are dropped and counted, not waited for).
    eprintln!("misses with a stalled viewer, without: {misses:?}");
    drop(listener);
}
