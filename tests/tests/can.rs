//! The CAN loop on a real (virtual) bus: plant-proc's drive emulator, can-bridge and
//! controller-proc on vcan0. These need a CAN interface, which these machines' kernel lacks:
//! `tests/vcan-vm/run` boots a kernel that has one and runs them there with `--ignored` (on a
//! host with vcan0 up, `cargo test -p hil-tests --test can -- --ignored` runs them directly).
//! No timing is asserted beyond the safety timeouts the configuration promises.

use bench::csv::Row;
use bench::timing::TimingRow;
use can_bridge::assembler::Assembler;
use can_bridge::bus::{Bus, Received};
use can_bridge::codec::{self, Message};
use can_bridge::mapping::Mapping;
use hil_tests::{Reaped, bin, csv_rows, hil_bench, json, kept_deadlines, scratch, wait_for_start};
use plant_proc::drive::Drive;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[global_allocator]
static GLOBAL: hil_tests::Counting = hil_tests::Counting;

/// Largest |theta| and |y| over the last second.
fn settled(rows: &[Row]) -> (f64, f64) {
    let tail = &rows[rows.len().saturating_sub(20)..];
    let theta = tail.iter().map(|r| r.state[2].abs()).fold(0.0, f64::max);
    let y = tail.iter().map(|r| r.state[0].abs()).fold(0.0, f64::max);
    (theta, y)
}

/// When can-bridge timed out on a silent controller before `before_s` (s after sample 0): on an
/// emulated CPU of one vCPU the chain's first answer can come after can.force_timeout_s, and
/// the bridge then idles the drive for the rest of the run (the cold start issue 14's warm,
/// connected start is to remove). A fault injected later cannot then be judged; it is said so.
fn bridge_timed_out_before(report: &serde_json::Value, before_s: f64) -> Option<f64> {
    let events = report["can"]["events"].as_array()?;
    let timeout = events.iter().find(|e| e[1].as_str().is_some_and(|what| what.starts_with("no force")))?;
    let at_s = timeout[0].as_f64()?;
    if at_s < before_s {
        eprintln!(
            "can-bridge timed out at {at_s:.3} s, before the fault at {before_s} s (a cold start on this machine): the fault's effect not judged"
        );
        return Some(at_s);
    }
    None
}

/// The loop held the pendulum from 0.2 rad (last second within 0.05 rad and 0.3 m), judged
/// only where it kept its deadlines; otherwise says why it was not judged.
fn assert_settled_if_in_time(what: &str, rows: &[Row], report: &serde_json::Value) {
    let (theta, y) = settled(rows);
    if !kept_deadlines(report) {
        eprintln!("{what}: stabilization not judged");
        return;
    }
    assert!(theta < 0.05 && y < 0.3, "{what}: last second max |theta| {theta} rad, |y| {y} m");
}

#[test]
#[ignore = "needs vcan0: run tests/vcan-vm/run"]
fn the_can_loop_stabilizes_from_0_2_rad_as_the_shared_memory_loop_does() {
    let dir = scratch("can-stabilize");
    let mut finals = Vec::new();
    for mode in ["can", "sil"] {
        let (csv, report) = (dir.join(format!("{mode}.csv")), dir.join(format!("{mode}.json")));
        let out = hil_bench(&[
            "run",
            "--mode",
            mode,
            "--can-if",
            "vcan0",
            "--duration",
            "6",
            "--x0",
            "0,0,0.2,0",
            "--csv",
            csv.to_str().unwrap(),
            "--report",
            report.to_str().unwrap(),
            // An emulated CPU's stall that latches the force timeout is timing, judged below
            // (kept_deadlines), not a failure of the loop: the run goes on to its end.
            "--set",
            "run.force_timeout_fails=false",
        ]);
        assert!(out.status.success(), "{mode}");
        let rows = csv_rows(&csv);
        assert_eq!(rows.len(), 120, "{mode}");
        let r = json(&report);
        assert_settled_if_in_time(mode, &rows, &r);
        let (theta, y) = settled(&rows);
        finals.push((mode, theta, y));
        if mode == "can" {
            let can = &r["can"];
            assert_eq!(can["states_published"], 120, "{can}");
            assert!(can["torque_frames"].as_u64().unwrap() >= 120 - r["deadline"]["misses"].as_u64().unwrap());
            for refused in ["frames_unknown_id", "frames_wrong_length", "frames_non_finite", "frames_wrong_format"] {
                assert_eq!(can[refused], 0, "{refused}: {can}");
            }
            // Every torque frame is measured on the bridge's hop; every sample whose frame reached
            // the drive on the bus's and the drive's (exact relations, not a number of samples:
            // a slow machine misses some).
            let hops = r["hops"].as_array().unwrap();
            let count = |name: &str| {
                let hop = hops.iter().find(|h| h["name"] == name).unwrap_or_else(|| panic!("no hop {name}"));
                hop["count"].as_u64().unwrap()
            };
            // Every torque frame that reached the drive: applied in time, or late.
            let reached = 120 - r["deadline"]["misses"].as_u64().unwrap()
                + r["deadline"]["causes"]["applied_late"].as_u64().unwrap();
            assert_eq!(count("can_force_to_frame"), can["torque_frames"].as_u64().unwrap(), "{can}");
            for name in ["can_frame_to_drive", "can_drive_read"] {
                assert_eq!(count(name), reached, "{name}: {}", r["deadline"]);
            }
            // Only where the state's first encoder frame came after the sample (a pair can be
            // assembled from an older frame when one was late).
            assert!(count("can_encoder_to_bridge") <= reached, "{}", r["deadline"]);
            assert_eq!(r["processes"].as_array().unwrap().len(), 3);
        }
    }
    eprintln!("last second (mode, max |theta| rad, max |y| m): {finals:?}");
}

#[test]
#[ignore = "needs vcan0: run tests/vcan-vm/run"]
fn in_lockstep_the_can_loop_equals_sim_up_to_the_f32_frames() {
    let dir = scratch("can-lockstep");
    let (run_csv, sim_csv) = (dir.join("can.csv"), dir.join("sim.csv"));
    let quantized_csv = dir.join("can-8192.csv");
    let run = hil_bench(&[
        "run",
        "--mode",
        "can",
        "--can-if",
        "vcan0",
        "--lockstep",
        "--set",
        "can.pendulum_cpr=0",
        "--csv",
        run_csv.to_str().unwrap(),
    ]);
    assert!(run.status.success());
    assert!(hil_bench(&["sim", "--csv", sim_csv.to_str().unwrap()]).status.success());
    let quantized = hil_bench(&["run", "--mode", "can", "--lockstep", "--csv", quantized_csv.to_str().unwrap()]);
    assert!(quantized.status.success());
    let (can, sim, can_8192) = (csv_rows(&run_csv), csv_rows(&sim_csv), csv_rows(&quantized_csv));
    assert_eq!(can.len(), sim.len());
    let max_diff =
        |a: &[Row], f: fn(&Row) -> f64| a.iter().zip(&sim).map(|(x, s)| (f(x) - f(s)).abs()).fold(0.0, f64::max);
    let report = |a: &[Row]| (max_diff(a, |r| r.state[0]), max_diff(a, |r| r.state[2]), max_diff(a, |r| r.force_n));
    let (dy, dtheta, du) = report(&can);
    let (qy, qtheta, qu) = report(&can_8192);
    eprintln!(
        "CAN lockstep vs sim, max |difference| over 200 samples: y {dy:.3e} m, theta {dtheta:.3e} rad, u {du:.3e} N"
    );
    eprintln!("  with the 8192-count pendulum encoder: y {qy:.3e} m, theta {qtheta:.3e} rad, u {qu:.3e} N");
    // f32 carries 24 bits: positions of a few rev are good to ~1e-7 rev, the torque to ~1e-7
    // relative. The closed loop may amplify that, but not by orders of magnitude.
    assert!(dy < 1e-4 && dtheta < 1e-4 && du < 1e-2, "differences beyond f32 rounding");
    assert!(dy > 0.0 || dtheta > 0.0 || du > 0.0, "bit-identical: the frames cannot have been f32");
}

#[test]
#[ignore = "needs vcan0: run tests/vcan-vm/run"]
fn killing_the_bridge_makes_the_drive_stop_within_its_watchdog() {
    let dir = scratch("can-kill");
    let (report, csv) = (dir.join("report.json"), dir.join("run.csv"));
    let out = hil_bench(&[
        "run",
        "--mode",
        "can",
        "--can-if",
        "vcan0",
        "--duration",
        "6",
        "--x0",
        "0,0,0.2,0",
        "--report",
        report.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
        "--fault",
        "kill:bridge@1.5s",
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(!out.status.success() && stdout.contains("can-bridge died"));

    let r = json(&report);
    let bridge_proc = r["processes"].as_array().unwrap().iter().find(|p| p["name"] == "can-bridge").unwrap().clone();
    assert_eq!(bridge_proc["ended"], "killed by signal 9");
    let died_at_s = bridge_proc["ended_at_s"].as_f64().unwrap();
    assert_eq!(r["safety"]["holds"], true, "{}", r["safety"]);
    if bridge_timed_out_before(&r, 1.5).is_some() {
        return;
    }
    let watchdog_at_s = r["can"]["drive_watchdog_at_s"].as_f64().expect("the drive's watchdog expired");
    let (watchdog_s, dt_s) = (0.2, 0.05);
    // The drive saw its last torque before the bench saw the bridge die; its watchdog fires
    // `watchdog_s` after that, noticed at the next tick, recorded at the next sample.
    assert!(
        watchdog_at_s <= died_at_s + watchdog_s + 2.0 * dt_s,
        "watchdog at {watchdog_at_s} s, bridge died at {died_at_s} s"
    );
    let rows = csv_rows(&csv);
    let first_zero = rows.iter().position(|r| r.t_s >= watchdog_at_s).expect("rows after the watchdog");
    assert!(rows[first_zero..].iter().all(|r| r.force_n == 0.0), "force after the watchdog: {:?}", &rows[first_zero..]);
    assert!(rows.len() > first_zero + 2, "recorded past the watchdog");
    let fault = &r["faults"][0];
    assert_eq!(fault["signals"][0][1], "SIGKILL", "{fault}");
    assert!(fault["signals"][0][0].as_f64().unwrap() <= died_at_s, "{fault}");
    assert_eq!(r["safety"]["holds"], true, "{}", r["safety"]);
}

#[test]
#[ignore = "needs vcan0: run tests/vcan-vm/run"]
fn a_burst_of_garbage_frames_is_counted_and_ignored() {
    let dir = scratch("can-garbage");
    let (report, csv) = (dir.join("report.json"), dir.join("run.csv"));
    let mut bench = Reaped(
        Command::new(bin("hil-bench"))
            .args(["run", "--mode", "can", "--can-if", "vcan0", "--duration", "10", "--x0", "0,0,0.2,0"])
            .args(["--report", report.to_str().unwrap(), "--csv", csv.to_str().unwrap()])
            // The garbage is the subject: an emulated CPU's stall that latches the bridge's force
            // timeout (seen at 0.26 s beside a loaded host) must not end the run before it.
            .args(["--set", "run.force_timeout_fails=false"])
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let stderr = wait_for_start(&mut bench.0);
    std::thread::sleep(Duration::from_millis(1000));
    let burst_started = Instant::now();
    let garbage = [
        "029#0000C07F00000000", // pendulum estimates with a NaN position
        "009#00008000",         // cart estimates, 4 bytes instead of 8
        "03F#00",               // node 1, command 0x1F: not one we speak
        "1ABCDEF0#0011",        // 29-bit id
        "029#R",                // remote request
    ];
    let rounds = 3;
    for _ in 0..rounds {
        for frame in garbage {
            let status = Command::new("cansend").args(["vcan0", frame]).status().expect("cansend (can-utils) runs");
            assert!(status.success(), "cansend vcan0 {frame}");
        }
    }
    let burst_s = burst_started.elapsed().as_secs_f64();
    assert!(burst_s < 8.0, "the burst took {burst_s} s: it must end within the run");
    let status = bench.0.wait().unwrap();
    eprintln!("{}", stderr.join().unwrap());
    assert!(status.success(), "the loop kept running");
    let r = json(&report);
    let can = &r["can"];
    eprintln!("{can}");
    assert_eq!(can["frames_non_finite"], rounds);
    assert_eq!(can["frames_wrong_length"], rounds);
    assert_eq!(can["frames_unknown_id"], rounds);
    assert_eq!(can["frames_wrong_format"], 2 * rounds);
    assert_eq!(can["states_published"], 200);
    assert_settled_if_in_time("after the garbage", &csv_rows(&csv), &r);
}

#[test]
#[ignore = "needs vcan0: run tests/vcan-vm/run"]
fn frame_handling_on_the_bus_allocates_nothing() {
    // The bridge's and the drive's per-frame work, over real sockets: encode, write, read with
    // its timestamp, decode, assemble, act.
    let config = hil_core::Config::default();
    let mapping = Mapping::new(&config.can);
    let (drive_side, bridge_side) = (Bus::open("vcan0").unwrap(), Bus::open("vcan0").unwrap());
    let mut assembler = Assembler::new(mapping, 0, 1, 1);
    let mut drive = Drive::new(0, 1e9);
    let mut cycle = |k: u64| {
        let (cart, cart_vel) = mapping.cart_rev(0.01 * k as f64, 0.1);
        let (pend, pend_vel) = mapping.pendulum_rev(0.001 * k as f64, -0.2);
        let est = |p: f64, v: f64| Message::EncoderEstimates { pos_rev: p as f32, vel_rev_s: v as f32 };
        drive_side.send(&codec::encode(0, &est(cart, cart_vel))).unwrap();
        drive_side.send(&codec::encode(1, &est(pend, pend_vel))).unwrap();
        let mut state = None;
        while state.is_none() {
            let arrival = bridge_side.receive_until(hil_core::rt::now_ns() + 1_000_000_000).unwrap().expect("a frame");
            state = assembler.on_arrival(&arrival);
        }
        let torque = mapping.torque_nm(state.unwrap().state[2] * 100.0);
        bridge_side.send(&codec::encode(0, &Message::SetInputTorque { torque_nm: torque as f32 })).unwrap();
        let arrival = drive_side.receive_until(hil_core::rt::now_ns() + 1_000_000_000).unwrap().expect("the torque");
        let Received::Data { id, extended, len, data } = arrival.frame else { panic!("{arrival:?}") };
        let (_, message) = codec::decode(id, extended, false, &data[..len as usize]).unwrap();
        assert!(drive.on_message(&message, arrival.read_ns));
    };
    for k in 0..10 {
        cycle(k);
    }
    let ((), allocations) = hil_tests::allocations_in(|| (10..1010).for_each(&mut cycle));
    assert_eq!(allocations, 0, "allocations in 1000 frame cycles");
    assert_eq!(drive.torque_frames, 1010);
}

#[test]
#[ignore = "needs vcan0: run tests/vcan-vm/run"]
fn a_silent_controller_makes_the_bridge_zero_the_torque_within_its_timeout() {
    let dir = scratch("can-stall");
    let (report, csv) = (dir.join("report.json"), dir.join("run.csv"));
    // The drive's watchdog is set longer, so that the bridge's own timeout is what acts.
    let out = hil_bench(&[
        "run",
        "--mode",
        "can",
        "--can-if",
        "vcan0",
        "--duration",
        "5",
        "--x0",
        "0,0,0.2,0",
        "--set",
        "can.force_timeout_s=0.2",
        "--set",
        "can.watchdog_timeout_s=2",
        // The run goes on under zero torque (by default it ends at the timeout: below).
        "--set",
        "run.force_timeout_fails=false",
        "--report",
        report.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
        "--fault",
        "stall:controller@1.5s+1s",
    ]);
    let status = out.status;

    let r = json(&report);
    let can = &r["can"];
    eprintln!("{can}");
    // Stopped and continued, the controller is not dead: the run completes.
    assert!(status.success(), "{}", r["processes"]);
    if bridge_timed_out_before(&r, 1.5).is_some() {
        return;
    }
    let events = can["events"].as_array().unwrap();
    let timeout = events.iter().find(|e| e[1].as_str().unwrap().starts_with("no force")).expect("a force timeout");
    let timeout_at_s = timeout[0].as_f64().unwrap();
    assert!(can["drive_watchdog_at_s"].is_null(), "the bridge acted first");
    let rows = csv_rows(&csv);
    // The bridge's last force came before the stop; it zeroes the torque `force_timeout_s` after
    // it (checked every dt/4), given four periods of slack for a slow machine's late wake-ups.
    let stopped_s = r["faults"][0]["signals"][0][0].as_f64().unwrap();
    assert!(
        timeout_at_s > stopped_s && timeout_at_s <= stopped_s + 0.2 + 4.0 * 0.05,
        "timeout at {timeout_at_s} s, controller stopped at {stopped_s} s"
    );
    let after: Vec<_> = rows.iter().filter(|r| r.t_s > timeout_at_s + 0.05).collect();
    assert!(!after.is_empty() && after.iter().all(|r| r.force_n == 0.0), "force after the timeout");
    let signals: Vec<&str> =
        r["faults"][0]["signals"].as_array().unwrap().iter().map(|s| s[1].as_str().unwrap()).collect();
    assert_eq!(signals, ["SIGSTOP", "SIGCONT"]);
    assert_eq!(r["safety"]["force_timeout_at_s"].as_f64(), Some(timeout_at_s), "{}", r["safety"]);

    // By default (run.force_timeout_fails) the bridge's latched timeout ends the run there: a
    // failure, "actuator off", its figures stopping at the timeout's sample.
    let out = hil_bench(&[
        "run",
        "--mode",
        "can",
        "--can-if",
        "vcan0",
        "--duration",
        "5",
        "--x0",
        "0,0,0.2,0",
        "--set",
        "can.force_timeout_s=0.2",
        "--set",
        "can.watchdog_timeout_s=2",
        "--report",
        report.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
        "--fault",
        "stall:controller@1.5s+1s",
    ]);
    let r = json(&report);
    if bridge_timed_out_before(&r, 1.5).is_some() {
        return;
    }
    assert_eq!(out.status.code(), Some(1), "{}", r["outcome"]);
    assert_eq!(r["outcome"], "actuator off");
    let timeout_at_s = r["safety"]["force_timeout_at_s"].as_f64().expect("the bridge's timeout");
    let last_t_s = csv_rows(&csv).last().unwrap().t_s;
    assert!(last_t_s <= timeout_at_s + 0.05 + 1e-9, "rows up to {last_t_s} s, the timeout at {timeout_at_s} s");
}

/// A run on vcan0 with `faults`; returns the report and the CSV's rows.
fn can_run_with(name: &str, duration_s: &str, faults: &[&str]) -> (bool, serde_json::Value, Vec<Row>) {
    let dir = scratch(name);
    let (report, csv) = (dir.join("report.json"), dir.join("run.csv"));
    let mut args = vec!["run", "--mode", "can", "--can-if", "vcan0", "--duration", duration_s, "--x0", "0,0,0.2,0"];
    args.extend(["--report", report.to_str().unwrap(), "--csv", csv.to_str().unwrap()]);
    // The faults' subject is the guard and the bus, not timing: a stall of the emulated CPU that
    // latches the force timeout must not end the run before them.
    args.extend(["--set", "run.force_timeout_fails=false"]);
    for f in faults {
        args.extend(["--fault", f]);
    }
    let out = hil_bench(&args);
    (out.status.success(), json(&report), csv_rows(&csv))
}

/// What every CAN run promises: nothing beyond u_max_n and nothing non-finite reached the drive.
fn assert_drive_safe(r: &serde_json::Value, rows: &[Row]) {
    let s = &r["safety"];
    let u_max = s["u_max_n"].as_f64().unwrap();
    assert_eq!(s["holds"], true, "{s}");
    assert!(
        rows.iter().all(|r| r.force_n.is_finite() && r.force_n.abs() <= u_max),
        "a force beyond ±{u_max} N reached the drive"
    );
}

#[test]
#[ignore = "needs vcan0: run tests/vcan-vm/run"]
fn an_oversized_or_nan_force_never_reaches_the_bus() {
    let (ok, r, rows) = can_run_with("can-force", "3", &["force:controller=1e6@1s..1.2s", "nan:controller@1.5s..1.6s"]);
    eprintln!("{}\n{}", r["safety"], r["faults"]);
    assert!(ok, "{}", r["outcome"]);
    assert_drive_safe(&r, &rows);
    // What can-bridge did to each answer of the windows it got (a slow machine may lose an answer
    // to a newer one, or deliver it a sample late; which CSV row a frame lands in is not asserted):
    // every oversized force clamped to the limit, every NaN made zero.
    let (oversized, nan) = (&r["faults"][0], &r["faults"][1]);
    let count = |f: &serde_json::Value, key: &str| f[key].as_u64().unwrap();
    // Answers in both windows are required only of a loop that kept its deadlines (a starved
    // one may have timed the bridge out before the NaNs came; then none reached the bus).
    if kept_deadlines(&r) {
        assert!(count(oversized, "guarded") >= 1 && count(nan, "guarded") >= 1, "{oversized}\n{nan}");
    }
    assert_eq!(count(oversized, "clamped"), count(oversized, "guarded"), "{oversized}");
    assert_eq!(count(nan, "made_zero"), count(nan, "guarded"), "{nan}");
    assert_eq!(count(oversized, "made_zero") + count(nan, "clamped"), 0);
    let s = &r["safety"];
    assert_eq!(s["forces_clamped"], count(oversized, "clamped"), "{s}");
    assert_eq!(s["non_finite_refused"], count(nan, "made_zero"), "{s}");
}

#[test]
#[ignore = "needs vcan0: run tests/vcan-vm/run"]
fn a_lossy_bus_loses_frames_the_report_counts_and_safety_holds() {
    let (_, r, rows) = can_run_with("can-drop", "5", &["can-drop:5%"]);
    let c = &r["can"];
    eprintln!("{c}\n{}\n{}", r["safety"], r["faults"]);
    assert_drive_safe(&r, &rows);
    let (rx, tx) = (c["injected_dropped_rx"].as_u64().unwrap(), c["injected_dropped_tx"].as_u64().unwrap());
    // 5 s at 20 Hz: ~200 encoder frames and ~100 heartbeats read (losing none of ~300 at 5 % has
    // a chance of 2e-7); torque frames are as many as the answers, which a slow machine makes few.
    assert!(rx > 0, "dropped rx {rx}, tx {tx}");
    // A lost torque frame is a sample the drive never got an answer for.
    assert!(r["deadline"]["misses"].as_u64().unwrap() >= tx, "{}: {tx} torque frames lost", r["deadline"]);
    assert!(r["faults"][0]["effect"].as_str().unwrap().contains(&format!("lost {rx} frames read and {tx} written")));
}

#[test]
#[ignore = "needs vcan0: run tests/vcan-vm/run"]
fn corrupted_frames_are_refused_or_survived_and_safety_holds() {
    let (_, r, rows) = can_run_with("can-corrupt", "5", &["can-corrupt:3%"]);
    let c = &r["can"];
    eprintln!("{c}\n{}\n{}", r["safety"], r["faults"]);
    assert_drive_safe(&r, &rows);
    assert!(c["injected_corrupted"].as_u64().unwrap() > 0, "{c}");
    // A flipped bit in a heartbeat's axis error reads as a drive fault: the bridge must then
    // have made the drive safe; a flipped bit in a position is survived or refused (NaN).
    if let Some(event) =
        c["events"].as_array().unwrap().iter().find(|e| e[1].as_str().unwrap().starts_with("drive fault"))
    {
        let fault_at = event[0].as_f64().unwrap();
        assert!(
            rows.iter().filter(|r| r.t_s > fault_at + 0.1).all(|r| r.force_n == 0.0),
            "torque after the drive fault"
        );
    }
}

#[test]
#[ignore = "needs vcan0: run tests/vcan-vm/run"]
fn with_an_external_drive_the_bridge_and_controller_run_unchanged() {
    // A rig of its own on the bus (plant-proc standalone: nobody's iceoryx2 services, the
    // pendulum held until the drive is engaged) stands in for a real ODrive and encoder.
    let dir = scratch("can-external");
    let (rig_toml, report, csv) = (dir.join("rig.toml"), dir.join("report.json"), dir.join("run.csv"));
    // The rig outlives the run however slowly this machine connects (it is killed at the end).
    std::fs::write(&rig_toml, "[plant]\nx0 = [0.0, 0.0, 0.2, 0.0]\n[run]\nduration_s = 600.0\n").unwrap();
    let rig = Reaped(
        Command::new(bin("plant-proc"))
            .args(["--io", "can", "--standalone", "--config", rig_toml.to_str().unwrap()])
            .spawn()
            .unwrap(),
    );
    std::thread::sleep(Duration::from_millis(500));
    let out = hil_bench(&[
        "run",
        "--mode",
        "can",
        "--drive",
        "external",
        "--can-if",
        "vcan0",
        "--duration",
        "5",
        "--report",
        report.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
        // (A stall of the emulated CPU latching the force timeout is timing, not this test's.)
        "--set",
        "run.force_timeout_fails=false",
    ]);
    drop(rig);
    assert!(out.status.success());
    let r = json(&report);
    let names: Vec<_> =
        r["processes"].as_array().unwrap().iter().map(|p| p["name"].as_str().unwrap().to_string()).collect();
    assert_eq!(names, ["can-bridge", "controller-proc"]);
    assert_eq!(r["can"]["states_published"], 100);
    let hops: Vec<_> = r["hops"].as_array().unwrap().iter().map(|h| h["name"].as_str().unwrap().to_string()).collect();
    assert!(
        hops.contains(&"can_force_to_frame".to_string()) && !hops.contains(&"can_frame_to_drive".to_string()),
        "{hops:?}"
    );
    let rows = csv_rows(&csv);
    assert_eq!(rows.len(), 100);
    assert_settled_if_in_time("measured by the bridge", &rows, &r);
}

#[test]
#[ignore = "needs vcan0: run tests/vcan-vm/run"]
fn the_python_lqr_stabilizes_the_can_loop_as_the_built_in_lqr_does() {
    let dir = scratch("can-python");
    let python_lqr = format!(
        "{} {}",
        hil_tests::python().display(),
        hil_tests::workspace().join("python/examples/lqr.py").display()
    );
    for (name, controller) in
        [("built-in", ["--controller", "lqr"]), ("python", ["--controller-cmd", python_lqr.as_str()])]
    {
        let (csv, report) = (dir.join(format!("{name}.csv")), dir.join(format!("{name}.json")));
        // Python's start-up (iceoryx2, numpy, mlockall) takes over 30 s on an emulated CPU.
        let mut args = vec!["run", "--mode", "can", "--can-if", "vcan0", "--duration", "6", "--x0", "0,0,0.2,0"];
        args.extend(["--set", "run.connect_timeout_s=600"]);
        // Stabilization is judged where the deadlines were kept; a stall of the emulated CPU
        // that latches the force timeout (a Python controller's cold start seen: 0.85 s) is
        // timing, not the controller failing: the run goes on to its end.
        args.extend(["--set", "run.force_timeout_fails=false"]);
        args.extend(controller);
        args.extend(["--csv", csv.to_str().unwrap(), "--report", report.to_str().unwrap()]);
        let out = hil_bench(&args);
        assert!(out.status.success(), "{name}");
        let rows = csv_rows(&csv);
        assert_eq!(rows.len(), 120, "{name}");
        let r = json(&report);
        assert_eq!(r["controller"]["kind"], if name == "python" { "external" } else { "lqr" });
        assert!(r["safety"]["holds"].as_bool().unwrap(), "{name}");
        assert_settled_if_in_time(name, &rows, &r);
    }
}

/// `hil-bench run --mode can --controller bus` with the program `board` (python, and its
/// arguments) on vcan0 for `duration_s`, and `more` flags; returns the exit status's success, the
/// report, the CSV's rows and stderr.
fn board_run(name: &str, board: &str, duration_s: &str, more: &[&str]) -> (bool, serde_json::Value, Vec<Row>, String) {
    let (ok, r, rows, _, stderr) = board_run_timed(name, board, duration_s, more);
    (ok, r, rows, stderr)
}

/// [`board_run`], with the run's timing records (read before its scratch folder goes).
fn board_run_timed(
    name: &str,
    board: &str,
    duration_s: &str,
    more: &[&str],
) -> (bool, serde_json::Value, Vec<Row>, Vec<TimingRow>, String) {
    let dir = scratch(name);
    let (report, csv) = (dir.join("report.json"), dir.join("run.csv"));
    let command = format!("{} {board}", hil_tests::python().display());
    let mut args = vec!["run", "--mode", "can", "--can-if", "vcan0", "--controller", "bus"];
    args.extend(["--controller-cmd", &command, "--duration", duration_s]);
    // Python's start-up (numpy, python-can) takes tens of seconds on an emulated CPU.
    args.extend(["--set", "run.connect_timeout_s=600"]);
    args.extend(more);
    args.extend(["--report", report.to_str().unwrap(), "--csv", csv.to_str().unwrap()]);
    let out = hil_bench(&args);
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    let rows = if csv.exists() { csv_rows(&csv) } else { Vec::new() };
    let r = if report.exists() { json(&report) } else { serde_json::Value::Null };
    let timing = match r["records"]["timing"].as_str() {
        Some(path) => bench::timing::read_rows(&std::fs::read_to_string(path).unwrap()).unwrap(),
        None => Vec::new(),
    };
    (out.status.success(), r, rows, timing, stderr)
}

fn example(name: &str) -> String {
    hil_tests::workspace().join("python/examples").join(name).display().to_string()
}

fn test_board(args: &str) -> String {
    format!("{} {args}", hil_tests::workspace().join("tests/controllers/can_board.py").display())
}

#[test]
#[ignore = "needs vcan0: run tests/vcan-vm/run"]
fn the_example_board_holds_the_pendulum_from_0_3_rad_and_is_reported_as_a_board() {
    let (ok, r, rows, stderr) = board_run("board-holds", &example("can_ecu.py"), "6", &["--x0", "0,0,0.3,0"]);
    assert!(ok, "{stderr}");
    assert_eq!(rows.len(), 120);
    assert!(r["mode"].as_str().unwrap().contains("controller on the bus"), "{}", r["mode"]);
    assert_eq!(r["controller"]["kind"], "bus");
    let names: Vec<&str> = r["processes"].as_array().unwrap().iter().map(|p| p["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["plant-proc", "controller-proc"], "the drive emulator and the board's program");
    let hops: Vec<&str> = r["hops"].as_array().unwrap().iter().map(|h| h["name"].as_str().unwrap()).collect();
    assert_eq!(hops, ["loop_sample_to_applied", "plant_wakeup_lateness", "can_drive_read", "can_board_answer"]);
    let hop = |name: &str| r["hops"].as_array().unwrap().iter().find(|h| h["name"] == name).unwrap().clone();
    let (answer, whole) = (hop("can_board_answer"), hop("loop_sample_to_applied"));
    eprintln!("board answer {answer}\nwhole loop {whole}");
    // Every sample answered in time has its answer time, and the answer comes before its
    // application: the board's answer is within the whole loop.
    let in_time = 120 - r["deadline"]["misses"].as_u64().unwrap();
    // Every answer that came is timed, those the drive applied late included.
    let answered = 120 - r["deadline"]["never_answered"].as_u64().unwrap();
    assert_eq!(answer["count"].as_u64(), Some(answered), "{answer}");
    assert_eq!(hop("can_drive_read")["count"].as_u64(), Some(answered));
    // (Of every answer against those applied in time: the fastest whole loop's own answer came
    // within it, so the least answer time is at most the least whole loop. The medians are of
    // two populations: on a slow machine the late answers, counted only in the first, are most.)
    assert!(answer["min_us"].as_f64() <= whole["min_us"].as_f64(), "{answer} {whole}");
    let can = &r["can"];
    assert_eq!(can["counted_by"], "the drive emulator", "{can}");
    // The drive took every torque frame, the engaging commands, nothing it could not use.
    assert!(can["torque_frames"].as_u64().unwrap() >= in_time, "{can}");
    assert_eq!(can["frames_wrong_length"].as_u64().unwrap() + can["frames_wrong_format"].as_u64().unwrap(), 0);
    assert!(r["safety"]["holds"].as_bool().unwrap(), "{}", r["safety"]);
    assert!(r["can"]["drive_watchdog_at_s"].is_null(), "the board fed the watchdog: {can}");
    assert_settled_if_in_time("the example board", &rows, &r);
}

#[test]
#[ignore = "needs vcan0: run tests/vcan-vm/run"]
fn in_lockstep_the_example_board_equals_sim_with_the_lqr_up_to_the_f32_frames() {
    let dir = scratch("board-lockstep");
    let sim_csv = dir.join("sim.csv");
    let x0 = ["--x0", "0,0,0.3,0", "--duration", "5"];
    let (ok, _, board, stderr) = board_run(
        "board-lockstep-run",
        &example("can_ecu.py"),
        "5",
        &["--lockstep", "--x0", "0,0,0.3,0", "--set", "can.pendulum_cpr=0"],
    );
    assert!(ok, "{stderr}");
    let mut sim_args = vec!["sim", "--controller", "lqr", "--csv", sim_csv.to_str().unwrap()];
    sim_args.extend(x0);
    assert!(hil_bench(&sim_args).status.success());
    let sim = csv_rows(&sim_csv);
    assert_eq!(board.len(), sim.len());
    let max_diff = |f: fn(&Row) -> f64| board.iter().zip(&sim).map(|(x, s)| (f(x) - f(s)).abs()).fold(0.0, f64::max);
    let (dy, dtheta, du) = (max_diff(|r| r.state[0]), max_diff(|r| r.state[2]), max_diff(|r| r.force_n));
    eprintln!(
        "board lockstep vs sim --controller lqr over {} samples: y {dy:.3e} m, theta {dtheta:.3e} rad, u {du:.3e} N",
        sim.len()
    );
    // The same tolerance as the bridge's CAN loop: f32 frames, amplified a little by the loop.
    assert!(dy < 1e-4 && dtheta < 1e-4 && du < 1e-2, "differences beyond f32 rounding");
    assert!(dy > 0.0 || dtheta > 0.0 || du > 0.0, "bit-identical: the frames cannot have been f32");
}

#[test]
#[ignore = "needs vcan0: run tests/vcan-vm/run"]
fn a_board_that_falls_silent_is_idled_by_the_drives_watchdog() {
    let (ok, r, rows, timing, stderr) =
        board_run_timed("board-silent", &test_board("--silent-after 1"), "3", &["--x0", "0,0,0.2,0"]);
    assert!(ok, "{stderr}");
    let can = &r["can"];
    eprintln!("{can}\n{}", r["safety"]);
    let watchdog_s = r["config"]["can"]["watchdog_timeout_s"].as_f64().unwrap();
    let fired_s = can["drive_watchdog_at_s"].as_f64().expect("the drive's watchdog fired");
    // The board answers every pair of encoder frames it sees until its own count of them reaches
    // 1 s; on a slow machine it sees pairs before sample 0 (the drive reports while the run
    // starts), so it may fall silent before t = 1 s: judge from the samples it did answer.
    let (samples, never_answered) = (rows.len() as u64, r["deadline"]["never_answered"].as_u64().unwrap());
    assert!(never_answered > 0 && never_answered < samples, "the board answered, then fell silent: {}", r["deadline"]);
    assert!(never_answered >= samples - 20, "silent from t = 1 s of its own count at the latest: {}", r["deadline"]);
    // The last torque frame the drive took, from the timing records (a slow board's answers are
    // sparse, and a late one counts for a later sample: not the answered count times the period).
    let last_answer_s = timing.iter().filter_map(|t| t.applied_ns).max().expect("an answer applied") as f64 * 1e-9;
    // The watchdog fires watchdog_timeout_s after the last answer came, seen at a sample's
    // record (one period before it, four after it, of slack for a slow machine).
    assert!(
        fired_s > last_answer_s + watchdog_s - 0.05 && fired_s <= last_answer_s + watchdog_s + 4.0 * 0.05 + 0.05,
        "watchdog at {fired_s} s, the last answer at sample time {last_answer_s} s"
    );
    assert!(rows.iter().filter(|r| r.t_s > fired_s).all(|r| r.force_n == 0.0), "force after the watchdog");
    assert!(r["safety"]["holds"].as_bool().unwrap());
    assert!(r["safety"]["zero_force_from_s"].as_f64().is_some_and(|s| s <= fired_s + 1e-9), "{}", r["safety"]);
}

#[test]
#[ignore = "needs vcan0: run tests/vcan-vm/run"]
fn in_lockstep_a_board_that_falls_silent_ends_the_run_at_the_sample_it_left_unanswered() {
    let (ok, r, rows, stderr) = board_run(
        "board-silent-lockstep",
        &test_board("--silent-after 1"),
        "3",
        &["--lockstep", "--x0", "0,0,0.2,0", "--set", "run.lockstep_timeout_s=2"],
    );
    assert!(!ok, "a lockstep timeout fails the run: {stderr}");
    let awaited: u64 = stderr
        .split("has not answered sample ")
        .nth(1)
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("names the sample: {stderr}"));
    // Nothing after the failing sample is stepped or counted (before, the drive emulator stepped
    // on under zero force, unpaced, until STOP came: 48 samples more in one run).
    assert_eq!(rows.len() as u64, awaited + 1, "the rows end at sample {awaited}: {stderr}");
    assert_eq!(r["samples_recorded"].as_u64(), Some(awaited + 1), "{}", r["deadline"]);
    let d = &r["deadline"];
    assert_eq!((d["misses"].as_u64(), d["never_answered"].as_u64()), (Some(1), Some(1)), "{d}");
    assert_eq!(d["first_missed_seqs"], serde_json::json!([awaited]), "{d}");
    assert!(r["control"]["held"].is_null(), "not judged: {}", r["control"]);
    let plant = r["processes"].as_array().unwrap().iter().find(|p| p["name"] == "plant-proc").unwrap().clone();
    assert_eq!(plant["died"].as_bool(), Some(false), "{plant}");
}

#[test]
#[ignore = "needs vcan0: run tests/vcan-vm/run"]
fn in_lockstep_a_board_answering_nan_is_refused_by_the_drive_and_the_run_goes_on() {
    let (ok, r, rows, stderr) = board_run(
        "board-nan-lockstep",
        &test_board("--nan-at 1"),
        "2",
        &["--lockstep", "--x0", "0,0,0.2,0", "--set", "run.lockstep_timeout_s=5"],
    );
    assert!(ok, "the run goes on after the refused answer: {stderr}");
    assert_eq!(rows.len(), 40);
    let (d, safety) = (&r["deadline"], &r["safety"]);
    // One answer refused (the NaN), counted as such: not "never answered", not a lockstep stall.
    assert_eq!((d["misses"].as_u64(), d["never_answered"].as_u64()), (Some(1), Some(0)), "{d}");
    assert_eq!(d["causes"]["refused"].as_u64(), Some(1), "{d}");
    assert_eq!(safety["non_finite_refused"].as_u64(), Some(1), "{safety}");
    assert_eq!(r["can"]["frames_non_finite"].as_u64(), Some(1), "{}", r["can"]);
    // The drive kept its old torque at the refused sample.
    let k = d["first_missed_seqs"][0].as_u64().unwrap() as usize;
    assert!(k > 0 && rows[k].force_n == rows[k - 1].force_n && rows[k].force_n.is_finite(), "sample {k}");
}

#[test]
#[ignore = "needs vcan0: run tests/vcan-vm/run"]
fn a_board_that_never_engages_the_drive_fails_the_run_naming_the_interface() {
    let (ok, _, rows, stderr) =
        board_run("board-never", &test_board("--never-engage"), "2", &["--set", "run.connect_timeout_s=20"]);
    assert!(!ok, "{stderr}");
    assert!(stderr.contains("did not engage the cart drive") && stderr.contains("vcan0"), "{stderr}");
    assert!(stderr.contains("Set_Axis_State") && stderr.contains("0x007"), "{stderr}");
    assert!(rows.is_empty(), "no sample without a controller");
}

#[test]
#[ignore = "needs vcan0: run tests/vcan-vm/run"]
fn a_board_answering_every_tenth_sample_late_misses_those_samples() {
    let board = test_board("--late-every 10 --late-s 0.030 --tag");
    let (ok, r, rows, timing, stderr) = board_run_timed("board-late", &board, "5", &["--x0", "0,0,0.2,0"]);
    assert!(ok, "{stderr}");
    let d = &r["deadline"];
    eprintln!("{d}");
    assert_eq!(timing.len(), rows.len());
    // Which of the board's samples the force acting at each sample's end answered: the board
    // writes its count into the torque's lowest mantissa bits (a torque frame has no sample
    // number), which the drive's f64 force (torque / radius) keeps. Clamped answers lose it.
    let radius_m = r["config"]["can"]["pulley_radius_m"].as_f64().unwrap();
    let tag = |t: &TimingRow| -> Option<i64> {
        let clamped = t.force_flags & hil_core::safety::CLAMPED != 0;
        (t.applied_ns.is_some() && !clamped).then(|| i64::from(((t.force_n * radius_m) as f32).to_bits() & 0xFF))
    };
    // The board counts from the first encoder pair it sees; a slow machine's board may see pairs
    // before sample 0, so its count runs ahead of the plant's by a fixed offset, which no answer
    // exceeds (an answer counted for a sample is for that sample's pair or an older one).
    let offset = timing.iter().filter_map(|t| tag(t).map(|k| k - t.seq as i64)).max().expect("an answer");
    assert!((0..10).contains(&offset), "the board's count ahead of the plant's by {offset}");
    let own = |t: &TimingRow| tag(t) == Some(t.seq as i64 + offset);
    // 30 ms after its estimates, past the 25 ms deadline, whatever the machine: a sample whose
    // window holds only the board's own late answer is missed. A board running behind (the
    // previous sample's window did not end with its own answer) may put an older answer first in
    // the window, which the drive takes for this sample's: the attribution docs/can.md says no
    // bus can tell; said, not judged.
    let (mut own_late, mut others_answer) = (0, Vec::new());
    for (i, t) in timing.iter().enumerate().filter(|(_, t)| (t.seq as i64 + offset) % 10 == 9) {
        let behind = i > 0 && !own(&timing[i - 1]);
        if own(t) && !behind {
            assert!(t.missed, "sample {}: the board's late answer counted in time: {t:?}", t.seq);
            own_late += 1;
        } else {
            others_answer.push((t.seq, tag(t).map(|k| k - offset), t.missed));
        }
        assert!(t.missed || t.applied_ns.is_some(), "in time without an answer: {t:?}");
    }
    eprintln!(
        "{own_late} late answers alone in their samples' windows, all missed; the others (seq, the answer \
         acting at its end, missed): {others_answer:?}"
    );
    // A board running behind throughout (an emulated CPU beside a loaded host) leaves no sample
    // with its own late answer alone: what needs one is said, not judged.
    if own_late == 0 {
        eprintln!("no late answer came alone in its sample's window on this machine: the 30 ms are not judged");
    }
    // Others are this machine's (a loaded one misses some); said, not judged: the designed misses
    // alone make the rate 10 %, so kept_deadlines cannot tell a slow machine from a wrong count.
    let start_up = d["start_up_misses"].as_u64().unwrap();
    let others: Vec<_> = timing
        .iter()
        .filter(|t| t.missed && t.seq >= start_up && (t.seq as i64 + offset) % 10 != 9)
        .map(|t| t.seq)
        .collect();
    eprintln!("other misses on this machine: {others:?}");
    // The late answers are in the board's hop with their true times (30 ms and more), and the
    // drive's read of each in its own.
    let hop = |name: &str| r["hops"].as_array().unwrap().iter().find(|h| h["name"] == name).unwrap().clone();
    let answered = rows.len() as u64 - d["never_answered"].as_u64().unwrap();
    assert_eq!(timing.iter().filter(|t| t.applied_ns.is_some()).count() as u64, answered);
    let board = hop("can_board_answer");
    assert_eq!(board["count"].as_u64(), Some(answered), "{board}");
    assert!(own_late == 0 || board["max_us"].as_f64().unwrap() >= 30_000.0, "the late answers' 30 ms: {board}");
    assert_eq!(hop("can_drive_read")["count"].as_u64(), Some(answered));
}

#[test]
#[ignore = "needs vcan0: run tests/vcan-vm/run"]
fn a_board_on_a_lossy_bus_asking_for_too_much_torque_or_sending_garbage_is_counted_and_safety_holds() {
    let board = test_board("--oversize-from 1 --oversize-for 0.2 --garbage");
    let (ok, r, rows, stderr) = board_run("board-lossy", &board, "3", &["--x0", "0,0,0.2,0", "--fault", "can-drop:5%"]);
    assert!(ok, "{stderr}");
    let (can, safety) = (&r["can"], &r["safety"]);
    eprintln!("{can}\n{safety}");
    assert_eq!(can["counted_by"], "the drive emulator");
    // The drive's socket lost frames both ways: ~60 torque frames read, ~120 estimates and ~60
    // heartbeats written; none lost at 5 % has a chance below 1e-4 either way.
    assert!(
        can["injected_dropped_rx"].as_u64().unwrap() > 0 && can["injected_dropped_tx"].as_u64().unwrap() > 0,
        "{can}"
    );
    // Four answers of 1000 times the limit (all four lost: 6e-6): each clamped by the drive.
    let u_max = safety["u_max_n"].as_f64().unwrap();
    assert!(can["forces_clamped"].as_u64().unwrap() >= 1, "{can}");
    assert!(safety["forces_clamped"].as_u64().unwrap() <= can["forces_clamped"].as_u64().unwrap(), "{safety}");
    assert_eq!(safety["holds"], true, "{safety}");
    assert!(
        rows.iter().all(|r| r.force_n.is_finite() && r.force_n.abs() <= u_max),
        "a force beyond ±{u_max} N applied"
    );
    assert!(rows.iter().any(|r| (r.force_n.abs() - u_max).abs() < 1e-3), "the clamped torque applied at the limit");
    // The four frames the drive cannot use, each counted by its reason (each may be lost on the
    // way in: 5 %), none of them applied.
    let counted = |key: &str| can[key].as_u64().unwrap();
    let (lost_rx, refused) = (
        counted("injected_dropped_rx"),
        counted("frames_wrong_length") + counted("frames_non_finite") + counted("frames_wrong_format"),
    );
    assert!(refused + lost_rx >= 4 && refused >= 1, "{can}");
    // The fault's words are the loop's: no can-bridge in a board's loop; its answers are timed.
    let fault = &r["faults"][0];
    let effect = fault["effect"].as_str().unwrap();
    assert!(effect.starts_with("the drive's socket lost") && !effect.contains("can-bridge"), "{effect}");
    assert!(fault["least_answer_us"].as_f64().is_some_and(|us| us > 0.0), "{fault}");
    assert!(
        counted("frames_wrong_length") <= 1 && counted("frames_non_finite") <= 1 && counted("frames_wrong_format") <= 2,
        "{can}"
    );
}

#[test]
#[ignore = "needs vcan0: run tests/vcan-vm/run"]
fn a_remote_controller_closes_the_can_loop_as_a_local_one_in_lockstep() {
    // The bench's link and the target's `join` on one host (over loopback): the CAN loop with its
    // controller behind Zenoh equals the same loop with controller-proc local, byte for byte.
    let dir = scratch("can-remote");
    let (remote_csv, local_csv, report) = (dir.join("remote.csv"), dir.join("local.csv"), dir.join("remote.json"));
    let endpoint = "tcp/127.0.0.1:7449";
    let mut bench = Command::new(bin("hil-bench"));
    bench.args(["run", "--mode", "can", "--lockstep", "--duration", "5", "--controller", "remote"]);
    bench.args(["--listen", endpoint, "--token", "can-test", "--csv", remote_csv.to_str().unwrap()]);
    // An emulated CPU: Zenoh's session and the join take seconds there.
    bench.args(["--report", report.to_str().unwrap(), "--set", "run.connect_timeout_s=120"]);
    eprintln!("$ {bench:?}");
    let mut bench = Reaped(bench.stderr(Stdio::piped()).spawn().unwrap());
    let join = hil_bench(&["join", endpoint, "--token", "can-test", "--controller", "lqr", "--timeout", "100s"]);
    let status = bench.0.wait().unwrap();
    let mut said = String::new();
    std::io::Read::read_to_string(&mut bench.0.stderr.take().unwrap(), &mut said).unwrap();
    eprintln!("bench: {status}\n{said}");
    assert!(status.success() && join.status.success());
    let local = hil_bench(&[
        "run",
        "--mode",
        "can",
        "--lockstep",
        "--duration",
        "5",
        "--controller",
        "lqr",
        "--csv",
        local_csv.to_str().unwrap(),
    ]);
    assert!(local.status.success());
    assert!(std::fs::read(&remote_csv).unwrap() == std::fs::read(&local_csv).unwrap(), "remote and local CSVs differ");
    let report = json(&report);
    assert_eq!(report["remote"]["joined"], true);
    // Every answer's round trip timed (the bench drains the link's records until its exit record).
    assert_eq!(report["remote"]["answers_timed"], 100, "{}", report["remote"]);
    // Every answer matched to its sample (paths, solve, state_to_controller and the CAN hops
    // alike): 64-96 of 100 in the guest while hil-bench took the plant's records before the
    // bridge's (a plant record counted before its torque record came).
    assert_eq!(report["controller"]["paths"]["lqr"], 100, "{}", report["controller"]);
}
