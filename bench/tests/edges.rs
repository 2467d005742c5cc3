//! The command line keeps its word at the edges: an output never destroys what is at its path (a
//! symlink is followed, a FIFO or a device is written into, a folder that is not an earlier
//! output is not replaced), an output that cannot be written is refused before anything runs, and
//! a loop of no sample or a floor of a few wake-ups is refused by name.

use std::os::unix::fs::FileTypeExt;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

mod common;
use common::hil_bench;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("hil-edges-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

#[test]
fn a_csv_to_a_symlink_writes_its_target_and_the_link_stays() {
    let dir = scratch("symlink");
    let (target, link) = (dir.join("target.csv"), dir.join("link.csv"));
    std::os::unix::fs::symlink(&target, &link).unwrap();
    let out = hil_bench(&["sim", "--duration", "1", "--csv", p(&link)]);
    assert!(out.status.success());
    assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink(), "the link is still a link");
    let text = std::fs::read_to_string(&target).unwrap();
    assert!(text.starts_with("t,y,y_dot,theta,theta_dot,u\n") && text.lines().count() == 21, "{text}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_report_to_a_fifo_reaches_its_reader_and_the_fifo_stays() {
    let dir = scratch("fifo");
    let fifo = dir.join("report.fifo");
    let c = std::ffi::CString::new(p(&fifo)).unwrap();
    // SAFETY: a valid path; mkfifo has no other precondition.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read_to_string(fifo).unwrap())
    };
    let out = hil_bench(&["sim", "--duration", "1", "--report", p(&fifo)]);
    assert!(out.status.success());
    let read = reader.join().unwrap();
    let report: serde_json::Value = serde_json::from_str(&read).expect("the reader got the whole report");
    assert_eq!(report["samples_recorded"], 20);
    assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo(), "still a FIFO");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_csv_to_stdout_is_the_csv_alone_and_the_summary_goes_to_stderr() {
    let out = hil_bench(&["sim", "--duration", "1", "--csv", "-", "--expect", "metrics.fell == false"]);
    assert!(out.status.success());
    let stdout = String::from_utf8(out.stdout).unwrap();
    let rows: Vec<&str> = stdout.lines().collect();
    assert_eq!(rows.len(), 21, "a header and 20 rows, nothing else: {stdout}");
    assert_eq!(rows[0], "t,y,y_dot,theta,theta_dot,u");
    for row in &rows[1..] {
        let fields: Vec<f64> = row.split(',').map(|f| f.parse().expect("a number")).collect();
        assert_eq!(fields.len(), 6, "{row}");
    }
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(stderr.contains("pendulum held") && stderr.contains("expect metrics.fell == false"), "{stderr}");
    let both = hil_bench(&["sim", "--csv", "-", "--report", "-"]);
    assert_eq!(both.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&both.stderr).contains("--csv and --report would all write to stdout"));
}

#[test]
fn a_reader_that_leaves_early_is_no_error() {
    // `hil-bench sim --csv - | head -2`: the reader closes the pipe after two lines; the sim goes
    // on to its end and its report, and exits 0 without a panic's message.
    use std::io::BufRead;
    let dir = scratch("head");
    let report = dir.join("r.json");
    let mut child = Command::new(env!("CARGO_BIN_EXE_hil-bench"))
        .args(["sim", "--duration", "100", "--csv", "-", "--report", p(&report)])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufReader::new(child.stdout.take().unwrap()).lines();
    assert_eq!(lines.next().unwrap().unwrap(), "t,y,y_dot,theta,theta_dot,u");
    assert!(lines.next().unwrap().unwrap().starts_with("0,"));
    drop(lines);
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("status {}\nstderr:\n{stderr}", out.status);
    assert!(out.status.success() && !stderr.contains("panicked"), "{stderr}");
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(report["samples_recorded"], 2000, "the sim ran to its end");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `sim` with its stdout, and each output in turn, on /dev/full (every write: ENOSPC).
fn sim_onto_a_full_device(args: &[&str], stdout_full: bool) -> (Option<i32>, String) {
    let full = || std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_hil-bench"))
        .args(["sim", "--duration", "1"])
        .args(args)
        .stdout(match stdout_full {
            true => std::process::Stdio::from(full()),
            false => std::process::Stdio::null(),
        })
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    eprintln!("sim --duration 1 {args:?} (stdout on /dev/full: {stdout_full}): {}\nstderr:\n{stderr}", out.status);
    (out.status.code(), stderr)
}

#[test]
fn a_full_disk_under_stdout_or_an_output_fails_the_command_with_one_message_and_keeps_the_rest() {
    if !Path::new("/dev/full").exists() {
        eprintln!("skipped: no /dev/full here");
        return;
    }
    let dir = scratch("full");
    let report = dir.join("r.json");
    // The summary lost: exit 1 (it was 0, the summary gone in silence); the report still written.
    let (code, stderr) = sim_onto_a_full_device(&["--report", p(&report)], true);
    assert_eq!(code, Some(1), "{stderr}");
    assert_eq!(stderr.matches("error:").count(), 1, "one message: {stderr}");
    assert!(stderr.contains("writing the summary to stdout: No space left on device"), "{stderr}");
    let written: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(written["samples_recorded"], 20);
    std::fs::remove_file(&report).unwrap();
    // The CSV lost: exit 1, one message naming it once (it said "writing /dev/full: writing
    // /dev/full: ..."), and the report beside it written all the same.
    let (code, stderr) = sim_onto_a_full_device(&["--csv", "/dev/full", "--report", p(&report)], false);
    assert_eq!(code, Some(1), "{stderr}");
    assert_eq!(stderr.matches("error:").count(), 1, "one message: {stderr}");
    assert_eq!(stderr.matches("/dev/full").count(), 1, "the output named once: {stderr}");
    assert!(stderr.contains("No space left on device"), "{stderr}");
    assert!(report.exists(), "the report is written although the CSV failed");
    // The report lost.
    let (code, stderr) = sim_onto_a_full_device(&["--report", "/dev/full"], false);
    assert_eq!(code, Some(1), "{stderr}");
    assert_eq!(stderr.matches("/dev/full").count(), 1, "{stderr}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_rerun_save_into_a_missing_folder_is_a_usage_error_named_once() {
    let out = hil_bench(&["sim", "--duration", "1", "--rerun", "save=no-such-folder/x.rrd"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.matches("error:").count(), 1, "said once: {stderr}");
    assert!(stderr.contains("--rerun save=no-such-folder/x.rrd: the folder no-such-folder does not exist"), "{stderr}");
}

#[test]
fn dev_stdout_is_the_standard_output_written_into_never_a_file_beside_it() {
    // `--csv /dev/stdout` into a pipe failed after the run ("creating /proc/self/fd/pipe:[..].tmp-N")
    // and took the report with it; into a file, it was renamed over what stdout had written.
    let dir = scratch("dev-stdout");
    let report = dir.join("r.json");
    let out = hil_bench(&["sim", "--duration", "1", "--csv", "/dev/stdout", "--report", p(&report)]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert_eq!(bench::csv::read_rows(&stdout).unwrap().len(), 20, "the CSV alone on stdout: {stdout}");
    assert!(stderr.contains("pendulum held"), "the summary on stderr: {stderr}");
    assert!(report.exists());
    // Two outputs on stdout, one of them through /dev/stdout: refused, as `- -` is.
    let both = hil_bench(&["sim", "--csv", "/dev/stdout", "--report", "-"]);
    assert_eq!(both.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&both.stderr).contains("would all write to stdout"));
    // Stdout a file: written into, not replaced.
    let file = dir.join("out.txt");
    let status = Command::new(env!("CARGO_BIN_EXE_hil-bench"))
        .args(["sim", "--duration", "1", "--csv", "/dev/stdout", "--report", "-"])
        .stdout(std::fs::File::create(&file).unwrap())
        .status()
        .unwrap();
    assert_eq!(status.code(), Some(2), "refused before anything runs");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_output_on_one_of_the_reports_hlog_files_is_refused_before_the_run() {
    // `--csv d.solve.hlog --report d.json` ran, exit 0, and the solve hop's .hlog was lost; a
    // `--rerun save=` there overwrote it in silence.
    let dir = scratch("hlog-clash");
    let (report, hlog) = (dir.join("d.json"), dir.join("d.solve.hlog"));
    let save = format!("save={}", p(&hlog));
    for clash in [["--csv", p(&hlog)], ["--rerun", save.as_str()]] {
        let mut args = vec!["run", "--controller", "lqr", "--duration", "1", "--report", p(&report)];
        args.extend(clash);
        let out = hil_bench(&args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains("name the same file") && stderr.contains("--report's .hlog file"), "{stderr}");
        assert!(!report.exists() && !hlog.exists(), "nothing ran");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_csv_to_dev_null_leaves_the_device_a_device() {
    let out = hil_bench(&["sim", "--duration", "1", "--csv", "/dev/null", "--report", "/dev/null"]);
    assert!(out.status.success());
    assert!(std::fs::metadata("/dev/null").unwrap().file_type().is_char_device(), "/dev/null is a device still");
}

#[test]
fn an_output_into_a_missing_folder_is_refused_before_the_run() {
    let dir = scratch("missing");
    for (flag, file) in [("--csv", "nodir/x.csv"), ("--report", "nodir2/r.json")] {
        let path = dir.join(file);
        let started = Instant::now();
        let out = hil_bench(&["run", "--duration", "30", flag, p(&path)]);
        assert_eq!(out.status.code(), Some(2));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(flag) && stderr.contains("does not exist"), "{stderr}");
        assert!(started.elapsed() < Duration::from_secs(20), "refused before the 30 s run");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn test_out_onto_a_file_or_a_foreign_folder_or_the_current_one_is_refused_and_nothing_is_deleted() {
    let dir = scratch("test-out");
    let (plans, work) = (dir.join("plans"), dir.join("work"));
    std::fs::create_dir_all(&plans).unwrap();
    std::fs::create_dir_all(&work).unwrap();
    let plan = plans.join("plan.toml");
    std::fs::write(&plan, "[[case]]\nname = \"one\"\ncommand = \"sim\"\nduration_s = 0.5\n").unwrap();
    let file = dir.join("results");
    std::fs::write(&file, "keep me").unwrap();
    let foreign = dir.join("photos");
    std::fs::create_dir_all(&foreign).unwrap();
    std::fs::write(foreign.join("holiday.jpg"), "keep me too").unwrap();
    for (out_dir, why) in [
        (p(&file).to_string(), "not a folder"),
        (p(&foreign).to_string(), "no summary.json"),
        (".".to_string(), "current folder"),
        ("..".to_string(), "current folder or one above"),
        ("/".to_string(), "current folder or one above"),
        (p(&dir).to_string(), "current folder or one above"),
        (p(&plans).to_string(), "plan.toml, which the plan reads"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_hil-bench"))
            .args(["test", p(&plan), "--out", &out_dir])
            .current_dir(&work)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "--out {out_dir}: {stderr}");
        assert!(stderr.contains(why) && stderr.contains("nothing was run"), "--out {out_dir}: {stderr}");
    }
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "keep me");
    assert_eq!(std::fs::read_to_string(foreign.join("holiday.jpg")).unwrap(), "keep me too");
    // An earlier output is replaced, as before.
    let results = dir.join("out");
    for _ in 0..2 {
        assert!(hil_bench(&["test", p(&plan), "--out", p(&results)]).status.success());
    }
    assert!(results.join("summary.json").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `test --out` above the plan's folder (not the current one) used to pass and delete the plan;
/// a folder holding a file a case reads (its --config) is refused the same way.
#[test]
fn test_out_onto_a_folder_that_holds_the_plan_or_a_file_it_reads_is_refused() {
    let dir = scratch("test-out-holds");
    let base = dir.join("base");
    let plans = base.join("myplans");
    let configs = dir.join("configs");
    std::fs::create_dir_all(&plans).unwrap();
    std::fs::create_dir_all(&configs).unwrap();
    let plan = plans.join("p.toml");
    std::fs::write(&plan, "[[case]]\nname = \"one\"\ncommand = \"sim\"\nduration_s = 0.5\n").unwrap();
    let config = configs.join("slow.toml");
    std::fs::write(&config, "[mpc]\nnp = 10\n").unwrap();
    let with_config = dir.join("with-config.toml");
    std::fs::write(
        &with_config,
        format!("[[case]]\nname = \"one\"\ncommand = \"sim\"\nduration_s = 0.5\nconfig = {:?}\n", p(&config)),
    )
    .unwrap();
    for (plan, out_dir, held) in [(&plan, &base, &plan), (&with_config, &configs, &config)] {
        let out = hil_bench(&["test", p(plan), "--out", p(out_dir)]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "--out {}: {stderr}", out_dir.display());
        assert!(
            stderr.contains(&format!("holds {}", held.display())) && stderr.contains("nothing was run"),
            "{stderr}"
        );
        assert!(held.exists(), "{} kept", held.display());
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn no_sample_a_part_of_a_period_and_a_floor_of_a_few_wakeups_are_refused_by_name() {
    let cases: &[(&[&str], &[&str])] = &[
        (&["sim", "--duration", "0.01"], &["--duration 0.01", "shorter than one control period", "mpc.dt_s = 0.05"]),
        (&["run", "--duration", "0.01"], &["--duration 0.01", "no sample"]),
        (&["sim", "--duration", "0.025"], &["--duration 0.025", "no sample", "the shortest run is 0.05 s (1 sample)"]),
        // Not a whole number of periods: refused with the two nearest (they were rounded in silence).
        (
            &["sim", "--duration", "0.075"],
            &["--duration 0.075", "not a whole number", "0.05 s (1 sample) or 0.1 s (2 samples)"],
        ),
        (
            &["run", "--duration", "1.01"],
            &["--duration 1.01", "20.200 periods", "1 s (20 samples) or 1.05 s (21 samples)"],
        ),
        (&["sim", "--set", "run.duration_s=0.049"], &["run.duration_s = 0.049", "no sample"]),
        (&["run", "--baseline", "0s"], &["--baseline 0s", "at least 1 s"]),
        (
            &["run", "--baseline", "10s", "--set", "mpc.dt_s=1", "--controller", "none"],
            &["--baseline 10s", "at least 20 s"],
        ),
        (&["run", "--baseline", "0.5s", "--set", "mpc.dt_s=0.001"], &["--baseline 0.5s", "at least 1 s"]),
        (&["soak", "--duration", "0.5s"], &["--duration 0.5s", "at least 1 s"]),
        (&["host-check", "--duration", "100ms"], &["--duration 100ms", "at least 1 s"]),
    ];
    for (args, needles) in cases {
        let out = hil_bench(args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        for needle in *needles {
            assert!(stderr.contains(needle), "{args:?}: no {needle:?} in {stderr}");
        }
    }
}

#[test]
fn a_saved_configuration_runs_with_another_period() {
    let dir = scratch("saved-config");
    let saved = hil_bench(&["config"]);
    assert!(saved.status.success());
    let file = dir.join("full.toml");
    std::fs::write(&file, &saved.stdout).unwrap();
    let text = String::from_utf8_lossy(&saved.stdout);
    assert!(text.contains("# deadline_us = 25000.0  (follows mpc.dt_s"), "{text}");
    let out = hil_bench(&["sim", "--config", p(&file), "--set", "mpc.dt_s=0.01", "--duration", "1"]);
    assert!(out.status.success(), "a saved file runs at another period");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_configuration_file_that_is_not_one_is_refused_by_size_at_once() {
    let started = Instant::now();
    let out = hil_bench(&["config", "--config", "/dev/zero"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("larger than 1024 KiB"));
    assert!(started.elapsed() < Duration::from_secs(20));
}

#[test]
fn a_plan_with_an_empty_name_or_an_exit_code_beyond_255_is_refused() {
    let dir = scratch("plan-keys");
    let plan = dir.join("plan.toml");
    for (case, why) in [
        ("name = \"\"\ncommand = \"sim\"\n", "`name` is empty"),
        ("name = \"x\"\ncommand = \"sim\"\nexit_code = 300\n", "exit_code = 300: an exit status is 0-255"),
    ] {
        std::fs::write(&plan, format!("[[case]]\n{case}")).unwrap();
        let out = hil_bench(&["test", p(&plan), "--out", p(&dir.join("out"))]);
        assert_eq!(out.status.code(), Some(2), "{case}");
        assert!(String::from_utf8_lossy(&out.stderr).contains(why), "{case}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn reproduce_says_that_x0_and_the_duration_have_no_effect() {
    let dir = scratch("reproduce-sets");
    let out = hil_bench(&[
        "reproduce",
        "--quick",
        "--model",
        "lagrange",
        "--set",
        "run.duration_s=3",
        "--set",
        "plant.x0=[0,0,0.1,0]",
        "--out",
        p(&dir.join("r")),
    ]);
    assert!(out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    for key in ["run.duration_s=3 has no effect", "plant.x0=[0,0,0.1,0] has no effect", "set their own x0, duration"] {
        assert!(stderr.contains(key), "no {key:?} in {stderr}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn two_outputs_on_one_file_are_refused_before_anything_runs() {
    let dir = std::env::temp_dir().join(format!("hil-edges-same-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (out, link, hard) = (dir.join("out.json"), dir.join("link.json"), dir.join("hard.json"));
    std::fs::write(&out, "kept").unwrap();
    std::os::unix::fs::symlink(&out, &link).unwrap();
    std::fs::hard_link(&out, &hard).unwrap();
    let s = |p: &std::path::Path| p.to_str().unwrap().to_string();
    let rrd = format!("save={}", s(&out));
    let cases: [(&[&str], &str, &str); 5] = [
        (&["sim", "--csv", &s(&out), "--report", &s(&out)], "--csv", "--report"),
        (&["run", "--csv", &s(&out), "--report", &s(&out)], "--csv", "--report"),
        (&["sim", "--csv", &s(&out), "--report", &s(&link)], "--csv", "--report"),
        (&["sim", "--csv", &s(&hard), "--report", &s(&out)], "--csv", "--report"),
        (&["sim", "--csv", &s(&out), "--rerun", &rrd], "--csv", "--rerun save="),
    ];
    for (args, first, second) in cases {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_hil-bench")).args(args).output().unwrap();
        let said = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {said}");
        assert!(
            said.contains(first) && said.contains(second) && said.contains("name the same file"),
            "{args:?}: {said}"
        );
        assert_eq!(std::fs::read_to_string(&out).unwrap(), "kept", "{args:?}: nothing was written");
    }
    // A new file named twice, by two spellings of one path.
    let fresh = dir.join("fresh.csv");
    let other = dir.join(".").join("fresh.csv");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_hil-bench"))
        .args(["sim", "--csv", &s(&fresh), "--report", &s(&other)])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!fresh.exists());
    std::fs::remove_dir_all(&dir).unwrap();
}
