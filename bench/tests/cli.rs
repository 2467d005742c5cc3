//! `hil-bench` as a user runs it: the built binary, its exit status and its output.

use std::process::Output;

mod common;
use common::hil_bench;

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn bad_configuration_exits_2_and_names_key_value_and_range() {
    let cases: &[(&[&str], &[&str])] = &[
        (&["--set", "mpc.nc=20"], &["mpc.nc", "20", "nc <= mpc.np = 15"]),
        (&["--set", "mpc.dt_s=0"], &["mpc.dt_s", "0", "1e-5 <= dt_s"]),
        (&["--set", "mpc.dt_s=-0.05"], &["mpc.dt_s", "-0.05"]),
        (&["--set", "plant.cart_mass_kg=-1"], &["plant.cart_mass_kg", "-1", "> 0"]),
        (&["--set", "plant.v0_mps=0.001"], &["plant.vc_mps", "0.0001", "plant.v0_mps = 0.001"]),
        (&["--set", "plant.mu=nan"], &["plant.mu", "NaN"]),
        (&["--set", "plant.colour=3"], &["unknown key", "plant.colour"]),
        (&["--set", "nosuch.key=3"], &["unknown key", "nosuch.key"]),
        (&["--set", "mpc.np=\"ten\""], &["mpc.np", "wrong type", "integer"]),
        (&["--set", "mpc.np=2.5"], &["mpc.np", "wrong type"]),
        (&["--set", "plant.model=newton"], &["plant.model", "newton", "lagrange"]),
        (&["--set", "mpc.output_constraints=hard"], &["mpc.output_constraints", "drop"]),
        // A flag's error quotes the flag as typed, not the key it sets.
        (&["--x0", "0,0,0.8"], &["--x0 0,0,0.8", "3 numbers", "four finite numbers"]),
        (&["--x0", "0,0,abc,0"], &["--x0 0,0,abc,0", "\"abc\" is not a finite number"]),
        (&["--duration", "-1"], &["--duration -1", "a time >= 0"]),
        (&["--duration", "nan"], &["--duration nan", "a time >= 0"]),
        (&["--duration", "2e6"], &["run.duration_s", "2000000", "duration_s <= 1e6"]),
        (&["--set", "no-equals-sign"], &["--set no-equals-sign", "table.key=value"]),
    ];
    for (args, needles) in cases {
        let mut all = vec!["sim"];
        all.extend_from_slice(args);
        let out = hil_bench(&all);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = stderr(&out);
        for needle in *needles {
            assert!(err.contains(needle), "{args:?}: {err:?} lacks {needle:?}");
        }
        assert!(out.stdout.is_empty(), "{args:?}: something ran before the error");
    }
}

#[test]
fn a_config_file_overrides_key_by_key_and_its_errors_name_the_file() {
    let dir = std::env::temp_dir().join(format!("hil-bench-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good = dir.join("good.toml");
    std::fs::write(&good, "[mpc]\nnp = 20\n").unwrap();
    let out = hil_bench(&["config", "--config", good.to_str().unwrap(), "--set", "mpc.nc=5"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("np = 20") && text.contains("nc = 5") && text.contains("mu = 0.05"), "{text}");

    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[plant]\nmu = \"lots\"\n").unwrap();
    let out = hil_bench(&["sim", "--config", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("bad.toml") && stderr(&out).contains("plant.mu"));
    let out = hil_bench(&["sim", "--config", dir.join("missing.toml").to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("missing.toml"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sim_writes_the_design_csv_deterministically_and_prints_a_summary() {
    let dir = std::env::temp_dir().join(format!("hil-bench-sim-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (a, b) = (dir.join("a.csv"), dir.join("b.csv"));
    for path in [&a, &b] {
        let out = hil_bench(&["sim", "--x0", "0,0,0.3,0", "--duration", "4", "--csv", path.to_str().unwrap()]);
        assert!(out.status.success());
        let summary = String::from_utf8_lossy(&out.stdout);
        for needle in ["settling time", "max |y|", "peak-to-peak", "QP steps", "solve µs"] {
            assert!(summary.contains(needle), "summary lacks {needle:?}");
        }
    }
    let text = std::fs::read_to_string(&a).unwrap();
    assert_eq!(text, std::fs::read_to_string(&b).unwrap(), "two runs differ");
    let rows = bench::csv::read_rows(&text).unwrap();
    assert_eq!(rows.len(), 80, "4 s at 0.05 s");
    assert_eq!(rows[0].state, [0.0, 0.0, 0.3, 0.0]);
    assert_eq!(rows[1].t_s, 0.05);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn every_flag_is_explained() {
    let out = hil_bench(&["sim", "--help"]);
    let help = String::from_utf8_lossy(&out.stdout);
    for flag in ["--config", "--set", "--x0", "--duration", "--controller", "--csv"] {
        assert!(help.contains(flag), "sim --help lacks {flag}");
    }
    assert!(help.contains("rad/s") && help.contains(" s"));
}

#[test]
fn a_set_the_command_does_not_read_is_said_to_have_no_effect() {
    let out = hil_bench(&["sim", "--duration", "0.5", "--set", "can.interface=can0", "--set", "run.wait=spin"]);
    assert!(out.status.success());
    let err = stderr(&out);
    for key in ["--set can.interface=can0 has no effect", "--set run.wait=spin has no effect"] {
        assert!(err.contains(key), "{err}");
    }
    // What sim reads gets no warning.
    let out = hil_bench(&["sim", "--duration", "0.5", "--set", "plant.mu=0", "--set", "run.duration_s=0.5"]);
    assert!(!stderr(&out).contains("no effect"), "{}", stderr(&out));
}

#[test]
fn a_horizon_the_mpc_cannot_be_built_for_exits_2_naming_its_keys() {
    for sets in [&["--set", "mpc.np=60"][..], &["--set", "mpc.np=100", "--set", "mpc.nc=50"], &["--set", "mpc.np=5000"]]
    {
        let mut args = vec!["sim"];
        args.extend(sets);
        let out = hil_bench(&args);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{sets:?}: {err}");
        for key in ["mpc.np", "mpc.nc", "mpc.dt_s", "cannot be built"] {
            assert!(err.contains(key), "{sets:?}: {err}");
        }
        assert!(!err.contains("panicked"), "{err}");
    }
    // The longest horizon the message offers builds and runs.
    let out = hil_bench(&["sim", "--set", "mpc.np=60"]);
    let err = stderr(&out);
    let np = err.split("is mpc.np = ").nth(1).and_then(|rest| rest.split(' ').next()).expect("a longest horizon");
    let out = hil_bench(&["sim", "--duration", "1", "--set", &format!("mpc.np={np}")]);
    assert!(out.status.success(), "mpc.np={np}");
}
