//! A controller on another computer: the bench in one network namespace, the target in another
//! (its own /dev/shm and iceoryx2 folder: only the veth pair joins them), over remote-link's
//! Zenoh session (tests/src/netns.rs). Needs root, as the project's machines and CI have.

use hil_tests::netns::Hosts;
use hil_tests::{bin, json, kept_deadlines, scratch};
use std::process::{Child, Command, Output, Stdio};

/// A token both sides are given.
const TOKEN: &str = "test-token-28";

fn spawn(what: &str, mut command: Command) -> Child {
    // hil-bench starts remote-link (on both sides): built, and not older than its sources.
    let _ = bin("remote-link");
    eprintln!("$ {what}: {command:?}");
    command.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap_or_else(|e| panic!("{what}: {e}"))
}

fn finish(what: &str, child: Child) -> Output {
    let out = child.wait_with_output().unwrap();
    eprintln!(
        "{what}: {}\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// `hil-bench run --controller remote` on the bench's host and `hil-bench join` on the target's,
/// both to their end.
fn bench_and_target(hosts: &Hosts, port: u16, run: &[&str], join: &[&str]) -> (Output, Output) {
    bench_and_target_on(hosts, &hosts.endpoint(port), run, join)
}

/// As [`bench_and_target`], on `endpoint`.
fn bench_and_target_on(hosts: &Hosts, endpoint: &str, run: &[&str], join: &[&str]) -> (Output, Output) {
    let mut run_args = vec!["run", "--controller", "remote", "--listen", endpoint, "--token", TOKEN];
    run_args.extend_from_slice(run);
    let bench = spawn("bench", hosts.on_bench(&bin("hil-bench"), &run_args));
    let mut join_args = vec!["join", endpoint, "--token", TOKEN];
    join_args.extend_from_slice(join);
    let target = spawn("target", hosts.on_target(&bin("hil-bench"), &join_args));
    let target = finish("target", target);
    (finish("bench", bench), target)
}

fn hop<'a>(report: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    report["hops"].as_array().unwrap().iter().find(|h| h["name"] == name).unwrap_or_else(|| panic!("no hop {name}"))
}

/// The three remote hops have a sample for every answer; the network is positive in each (the
/// report counts those that were not) and below the round trip it is part of.
fn check_remote_hops(report: &serde_json::Value, answers: u64) {
    let remote = &report["remote"];
    assert_eq!(remote["joined"], true, "{remote}");
    assert_eq!(remote["network_not_positive"], 0, "{remote}");
    let (round_trip, turn, network) =
        (hop(report, "remote_round_trip"), hop(report, "remote_target"), hop(report, "network"));
    // Every answer timed (the bench drains the link's records until its exit record).
    for h in [round_trip, turn, network] {
        assert!(h["count"].as_u64().unwrap() >= answers, "{h}");
    }
    assert_eq!(remote["answers_timed"], round_trip["count"], "every answer timed once");
    assert!(network["min_us"].as_f64().unwrap() > 0.0, "{network}");
    for p in ["p50_us", "p99_us", "max_us"] {
        assert!(network[p].as_f64().unwrap() < round_trip[p].as_f64().unwrap(), "{p}: {network} vs {round_trip}");
    }
}

#[test]
fn lockstep_with_the_lqr_across_the_link_equals_sim_byte_for_byte() {
    if hil_tests::netns::skip_without_root() {
        return;
    }
    lockstep_with_the_lqr_equals_sim_over("tcp", "ls");
}

/// Over UDP (Zenoh's best-effort link, vendor/zenoh-link-udp): the same answers, byte for byte
/// (a veth pair loses nothing; a lost state would be a miss, not a wrong force).
#[test]
fn lockstep_with_the_lqr_over_udp_equals_sim_byte_for_byte() {
    if hil_tests::netns::skip_without_root() {
        return;
    }
    lockstep_with_the_lqr_equals_sim_over("udp", "lu");
}

fn lockstep_with_the_lqr_equals_sim_over(protocol: &str, tag: &str) {
    let dir = scratch(&format!("remote-lockstep-{protocol}"));
    let hosts = Hosts::new(tag);
    let (csv, report) = (dir.join("run.csv"), dir.join("run.json"));
    let (bench, target) = bench_and_target_on(
        &hosts,
        &hosts.endpoint_over(protocol, 7447),
        &["--lockstep", "--duration", "5", "--csv", csv.to_str().unwrap(), "--report", report.to_str().unwrap()],
        &["--controller", "lqr"],
    );
    assert!(bench.status.success() && target.status.success());
    let joined = String::from_utf8_lossy(&target.stderr);
    assert!(
        joined.contains("the bench's run") && joined.contains("completed"),
        "join says the run completed: {joined}"
    );
    let sim_csv = dir.join("sim.csv");
    let sim =
        hil_tests::hil_bench(&["sim", "--controller", "lqr", "--duration", "5", "--csv", sim_csv.to_str().unwrap()]);
    assert!(sim.status.success());
    assert!(std::fs::read(&csv).unwrap() == std::fs::read(&sim_csv).unwrap(), "the run's CSV differs from sim's");
    let report = json(&report);
    assert_eq!(report["controller"]["paths"]["lqr"], 100, "the target's LQR answered every sample");
    check_remote_hops(&report, 100);
    // The bench's processes: the plant and the link, none of the target's.
    let names: Vec<&str> =
        report["processes"].as_array().unwrap().iter().map(|p| p["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["plant-proc", "remote-link"]);
}

#[test]
fn the_paper_mpc_on_the_target_holds_the_pendulum_in_real_time_at_20_hz() {
    if hil_tests::netns::skip_without_root() {
        return;
    }
    let dir = scratch("remote-realtime");
    let hosts = Hosts::new("rt");
    let report = dir.join("run.json");
    // From 0.3 rad: the embedded default's 0.8 rad is within half a millisecond of falling (a
    // local controller delayed 0.5 ms drops it at the rail's end), and the link adds about that.
    let (bench, target) = bench_and_target(
        &hosts,
        7447,
        &["--duration", "20", "--x0", "0,0,0.3,0", "--report", report.to_str().unwrap()],
        &[],
    );
    assert!(bench.status.success() && target.status.success());
    let report = json(&report);
    assert_eq!(report["outcome"], "completed", "{}", report["outcome"]);
    assert!(report["controller"]["paths"]["fast"].as_u64().unwrap() > 0, "the MPC answered: {}", report["controller"]);
    let samples = report["samples_recorded"].as_u64().unwrap();
    assert_eq!(samples, 400);
    // The deadline is the bench's (sampled -> applied, on its clock), as with a local controller;
    // whether this machine kept it is a figure (the note's), not this test's verdict.
    let _ = kept_deadlines(&report);
    assert!(report["metrics"]["max_abs_theta_rad"].as_f64().unwrap() < 0.35, "{}", report["metrics"]);
    check_remote_hops(&report, samples - report["deadline"]["never_answered"].as_u64().unwrap_or(0));
    // The whole loop contains the round trip, which contains the target's turn.
    let whole = hop(&report, "loop_sample_to_applied")["p50_us"].as_f64().unwrap();
    let round_trip = hop(&report, "remote_round_trip")["p50_us"].as_f64().unwrap();
    assert!(round_trip < whole, "round trip p50 {round_trip} µs, whole loop {whole} µs");
}

#[test]
fn a_wrong_token_is_refused_and_of_two_right_ones_one_joins() {
    if hil_tests::netns::skip_without_root() {
        return;
    }
    let dir = scratch("remote-token");
    let hosts = Hosts::new("tk");
    let endpoint = hosts.endpoint(7447);
    let report = dir.join("run.json");
    let bench = spawn(
        "bench",
        hosts.on_bench(
            &bin("hil-bench"),
            &[
                "run",
                "--duration",
                "3",
                "--x0",
                "0,0,0.3,0",
                "--controller",
                "remote",
                "--listen",
                &endpoint,
                "--token",
                TOKEN,
            ]
            .into_iter()
            .chain(["--report", report.to_str().unwrap()])
            .collect::<Vec<_>>(),
        ),
    );
    let wrong =
        finish("wrong", spawn("wrong", hosts.on_target(&bin("hil-bench"), &["join", &endpoint, "--token", "not-it"])));
    assert!(!wrong.status.success());
    let said = String::from_utf8_lossy(&wrong.stderr);
    assert!(said.contains("refused") && said.contains("wrong token"), "{said}");
    // Two targets with the right token at once: the bench lets one in and refuses the other.
    let join = || hosts.on_target(&bin("hil-bench"), &["join", &endpoint, "--token", TOKEN]);
    let (first, second) = (spawn("first", join()), spawn("second", join()));
    let (first, second) = (finish("first", first), finish("second", second));
    assert!(first.status.success() != second.status.success(), "exactly one of the two targets joins");
    let refused = if first.status.success() { &second } else { &first };
    let said = String::from_utf8_lossy(&refused.stderr);
    assert!(
        said.contains("refused to let this target join")
            && (said.contains("already joined") || said.contains("another target is joining")),
        "{said}"
    );
    let bench = finish("bench", bench);
    assert!(bench.status.success());
    assert!(String::from_utf8_lossy(&bench.stderr).contains("wrong token"));
    let report = json(&report);
    // Every refused join is counted by its cause: one wrong token, one of the two right ones.
    let remote = &report["remote"];
    assert_eq!(remote["wrong_tokens"], 1, "{remote}");
    let taken = remote["joins_already_joined"].as_u64().unwrap() + remote["joins_another_joining"].as_u64().unwrap();
    assert!(taken >= 1, "the second target's refusal (it may ask more than once): {remote}");
    assert_eq!(remote["joins_refused"].as_u64(), Some(1 + taken), "{remote}");
    assert_eq!(report["outcome"], "completed");
}

#[test]
fn the_target_killed_mid_run_brings_the_safe_state_and_the_report_names_it() {
    if hil_tests::netns::skip_without_root() {
        return;
    }
    let dir = scratch("remote-killed");
    let hosts = Hosts::new("kl");
    let endpoint = hosts.endpoint(7447);
    let report = dir.join("run.json");
    let run_args =
        ["run", "--duration", "30", "--controller", "remote", "--listen", &endpoint, "--token", TOKEN, "--report"];
    let mut bench_cmd = hosts.on_bench(&bin("hil-bench"), &run_args);
    bench_cmd.arg(&report);
    let bench = spawn("bench", bench_cmd);
    let mut target = spawn("target", hosts.on_target(&bin("hil-bench"), &["join", &endpoint, "--token", TOKEN]));
    // The run under way on the target (its controller answering), then the target's link killed:
    // its Zenoh session goes with it, as a target computer that crashed.
    let mut err = std::io::BufReader::new(target.stderr.take().unwrap());
    let mut line = String::new();
    while !line.contains("answers it") {
        line.clear();
        assert!(std::io::BufRead::read_line(&mut err, &mut line).unwrap() > 0, "the target never joined");
    }
    std::thread::sleep(std::time::Duration::from_secs(3));
    let join_pid = target.id();
    let link_pid = hil_tests::child_pid(join_pid, "remote-link");
    // SAFETY: a signal to a process of this test's.
    unsafe { libc::kill(link_pid as i32, libc::SIGKILL) };
    let target = finish("target", target);
    assert!(!target.status.success(), "the target's join says its link died");
    let bench = finish("bench", bench);
    assert!(!bench.status.success(), "the run failed");
    let said = String::from_utf8_lossy(&bench.stderr);
    assert!(said.contains("the target left"), "the bench names the target: {said}");
    let report = json(&report);
    let outcome = report["outcome"].as_str().unwrap();
    assert_eq!(outcome, "the remote target left the run (remote-link ended)");
    assert_eq!(report["remote"]["target_left"], true, "{}", report["remote"]);
    assert!(report["samples_recorded"].as_u64().unwrap() < 600, "it ended early");
    assert_eq!(report["safety"]["holds"], true, "{}", report["safety"]);
    let link = report["processes"].as_array().unwrap().iter().find(|p| p["name"] == "remote-link").unwrap();
    assert_eq!(link["died"], true, "{link}");
}

#[test]
fn a_bench_interrupted_mid_run_fails_the_targets_join_with_the_reason() {
    // It exited 0 with no word that the run was cut short.
    if hil_tests::netns::skip_without_root() {
        return;
    }
    let hosts = Hosts::new("ir");
    let endpoint = hosts.endpoint(7447);
    let bench = spawn(
        "bench",
        hosts.on_bench(
            &bin("hil-bench"),
            &["run", "--duration", "30", "--controller", "remote", "--listen", &endpoint, "--token", TOKEN],
        ),
    );
    let mut target = spawn("target", hosts.on_target(&bin("hil-bench"), &["join", &endpoint, "--token", TOKEN]));
    let mut err = std::io::BufReader::new(target.stderr.take().unwrap());
    let mut said = String::new();
    while !said.contains("answers it") {
        assert!(std::io::BufRead::read_line(&mut err, &mut said).unwrap() > 0, "the target never joined: {said}");
    }
    std::thread::sleep(std::time::Duration::from_secs(2));
    // SAFETY: a signal to a process of this test's (`ip netns exec` execs hil-bench).
    unsafe { libc::kill(bench.id() as i32, libc::SIGINT) };
    let bench = finish("bench", bench);
    assert_eq!(bench.status.code(), Some(130), "the bench interrupted");
    std::io::Read::read_to_string(&mut err, &mut said).unwrap();
    let target = finish("target", target);
    eprintln!("target's stderr:\n{said}");
    assert_eq!(target.status.code(), Some(1), "the target's join fails when the bench cut the run short");
    assert!(said.contains("the bench ended run") && said.contains("early: interrupted at the bench"), "{said}");
    assert!(!said.contains("completed"), "{said}");
}

#[test]
fn a_bench_killed_mid_run_fails_the_targets_join_saying_the_bench_went_away() {
    // It said "controller-proc ended during the run (exited 0)": the link's STOP, not a failure
    // of the controller's.
    if hil_tests::netns::skip_without_root() {
        return;
    }
    let hosts = Hosts::new("kb");
    let endpoint = hosts.endpoint(7447);
    let mut bench = spawn(
        "bench",
        hosts.on_bench(
            &bin("hil-bench"),
            &["run", "--duration", "30", "--controller", "remote", "--listen", &endpoint, "--token", TOKEN],
        ),
    );
    let mut target = spawn("target", hosts.on_target(&bin("hil-bench"), &["join", &endpoint, "--token", TOKEN]));
    let mut err = std::io::BufReader::new(target.stderr.take().unwrap());
    let mut said = String::new();
    while !said.contains("answers it") {
        assert!(std::io::BufRead::read_line(&mut err, &mut said).unwrap() > 0, "the target never joined: {said}");
    }
    std::thread::sleep(std::time::Duration::from_secs(2));
    bench.kill().unwrap();
    bench.wait().unwrap();
    std::io::Read::read_to_string(&mut err, &mut said).unwrap();
    let target = finish("target", target);
    eprintln!("target's stderr:\n{said}");
    assert_eq!(target.status.code(), Some(1));
    // Said by join, or by its link when the link saw it first (then join: "remote-link ended").
    assert!(said.contains("went away before its STOP"), "{said}");
    assert!(!said.contains("controller-proc ended"), "not blamed on the controller: {said}");
}

#[test]
fn a_bench_that_no_target_joins_says_where_it_listened() {
    if hil_tests::netns::skip_without_root() {
        return;
    }
    let hosts = Hosts::new("nj");
    let endpoint = hosts.endpoint(7447);
    let out = hosts
        .on_bench(
            &bin("hil-bench"),
            &["run", "--controller", "remote", "--listen", &endpoint, "--set", "run.connect_timeout_s=2"],
        )
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&out.stderr);
    eprintln!("{said}");
    assert!(!out.status.success());
    assert!(said.contains(&format!("no target joined on {endpoint}")), "{said}");
    // Made for the run and printed, with the command the target runs.
    assert!(said.contains(&format!("hil-bench join {endpoint} --token ")), "{said}");
}

#[test]
fn a_run_no_target_joins_writes_its_report_with_the_wrong_tokens_it_refused() {
    // It wrote no report, and the wrong token it refused was lost with it.
    if hil_tests::netns::skip_without_root() {
        return;
    }
    let dir = scratch("remote-no-target");
    let hosts = Hosts::new("nt");
    let endpoint = hosts.endpoint(7447);
    let report = dir.join("run.json");
    let run_args = [
        "run",
        "--controller",
        "remote",
        "--listen",
        &endpoint,
        "--token",
        TOKEN,
        "--set",
        "run.connect_timeout_s=4",
        "--report",
        report.to_str().unwrap(),
    ];
    let bench = spawn("bench", hosts.on_bench(&bin("hil-bench"), &run_args));
    let wrong = hosts.on_target(&bin("hil-bench"), &["join", &endpoint, "--token", "not-it", "--timeout", "3s"]);
    assert!(!finish("wrong", spawn("wrong", wrong)).status.success(), "the wrong token is refused");
    let bench = finish("bench", bench);
    assert_eq!(bench.status.code(), Some(1));
    let r = json(&report);
    let outcome = r["outcome"].as_str().unwrap();
    assert!(outcome.starts_with("not started: no target joined on"), "{outcome}");
    assert_eq!(r["samples_recorded"], 0);
    assert_eq!(r["remote"]["wrong_tokens"], 1, "{}", r["remote"]);
    assert_eq!(r["remote"]["joined"], false, "{}", r["remote"]);
}

#[test]
fn remote_needs_an_endpoint_and_refuses_a_bad_one_by_name() {
    let out = hil_tests::hil_bench(&["run", "--controller", "remote"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--listen ENDPOINT"));
    let out = hil_tests::hil_bench(&["run", "--controller", "remote", "--listen", "192.168.1.10:7447"]);
    assert_eq!(out.status.code(), Some(2));
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(
        said.contains("remote.listen") && said.contains("192.168.1.10:7447") && said.contains("tcp/HOST:PORT"),
        "{said}"
    );
    let out = hil_tests::hil_bench(&["join", "tcp/10.0.0.1:0", "--token", "x"]);
    assert_eq!(out.status.code(), Some(2));
    // Reliable UDP is Zenoh's QUIC, left out of the build: refused by name, before anything starts.
    let out = hil_tests::hil_bench(&["join", "udp/10.0.0.1:7447#rel=1", "--token", "x"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("QUIC"), "{}", String::from_utf8_lossy(&out.stderr));
    let out =
        hil_tests::hil_bench(&["run", "--controller", "remote", "--listen", "tcp/127.0.0.1:7447", "--token", "a b"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("remote.token"));
}

/// A real-time run from 0.3 rad answered by `target` (a command on the target's host); its report.
fn python_on_target(tag: &str, target: impl FnOnce(&Hosts, &str) -> Command) -> serde_json::Value {
    let dir = scratch(&format!("remote-{tag}"));
    let hosts = Hosts::new(tag);
    let endpoint = hosts.endpoint(7447);
    let report = dir.join("run.json");
    let mut bench_cmd = hosts.on_bench(
        &bin("hil-bench"),
        &["run", "--duration", "10", "--x0", "0,0,0.3,0", "--controller", "remote", "--listen", &endpoint],
    );
    let csv = dir.join("run.csv");
    bench_cmd.args(["--token", TOKEN, "--report"]).arg(&report).arg("--csv").arg(&csv);
    let bench = spawn("bench", bench_cmd);
    let target = finish("target", spawn("target", target(&hosts, &endpoint)));
    let bench = finish("bench", bench);
    assert!(bench.status.success() && target.status.success());
    hil_tests::records_agree(&report, &csv);
    // The package answers the newest state it has (docs: a state that came while the last one
    // was answered replaces it): a loaded machine may skip a sample, never stop answering. Each
    // sample never answered has a later one answered.
    let timing = bench::timing::read_rows(&std::fs::read_to_string(dir.join("run.timing.csv")).unwrap()).unwrap();
    let last_answered = timing.iter().rposition(|t| t.answer_sent_ns.is_some()).expect("answers came");
    let stopped: Vec<u64> =
        timing[last_answered..].iter().filter(|t| t.answer_sent_ns.is_none()).map(|t| t.seq).collect();
    assert!(stopped.is_empty(), "never answered after the last answer: {stopped:?}");
    let report = json(&report);
    assert_eq!(report["outcome"], "completed");
    let samples = report["samples_recorded"].as_u64().unwrap();
    assert_eq!(samples, 200);
    let _ = kept_deadlines(&report);
    // Held: never beyond its start (plus the first period's fall before any force), not fallen.
    assert!(report["metrics"]["max_abs_theta_rad"].as_f64().unwrap() < 0.31, "{}", report["metrics"]);
    assert_eq!(report["metrics"]["fell"], false, "{}", report["metrics"]);
    check_remote_hops(&report, samples - report["deadline"]["never_answered"].as_u64().unwrap_or(0));
    report
}

#[test]
fn the_python_package_with_hil_remote_joins_directly_and_holds_the_pendulum() {
    if hil_tests::netns::skip_without_root() {
        return;
    }
    let report = python_on_target("py", |hosts, endpoint| {
        let script = hil_tests::workspace().join("python/examples/lqr.py");
        let mut c = hosts.on_target(&hil_tests::python(), &[script.to_str().unwrap()]);
        c.env("HIL_REMOTE", endpoint).env("HIL_TOKEN", TOKEN);
        c
    });
    // Every sample answered by the Python controller (the paths count the answers in time).
    let misses = report["deadline"]["misses"].as_u64().unwrap();
    assert_eq!(report["controller"]["paths"]["external"].as_u64().unwrap() + misses, 200, "{}", report["controller"]);
}

#[test]
fn join_with_controller_cmd_runs_the_python_example_on_the_target() {
    if hil_tests::netns::skip_without_root() {
        return;
    }
    let report = python_on_target("pc", |hosts, endpoint| {
        let command = format!(
            "{} {}",
            hil_tests::python().display(),
            hil_tests::workspace().join("python/examples/lqr.py").display()
        );
        hosts.on_target(&bin("hil-bench"), &["join", endpoint, "--token", TOKEN, "--controller-cmd", &command])
    });
    // Every sample answered by the Python controller (the paths count the answers in time).
    let misses = report["deadline"]["misses"].as_u64().unwrap();
    assert_eq!(report["controller"]["paths"]["external"].as_u64().unwrap() + misses, 200, "{}", report["controller"]);
}

/// A real-time run from 0.3 rad with `faults`, the MPC on the target; the bench's report and
/// both sides' outputs.
/// A remote run with `faults` and `extra` arguments of `run`.
fn run_with_faults(tag: &str, seconds: &str, faults: &[&str], extra: &[&str]) -> (serde_json::Value, Output, Output) {
    let dir = scratch(&format!("remote-{tag}"));
    let hosts = Hosts::new(tag);
    let (report, csv) = (dir.join("run.json"), dir.join("run.csv"));
    let mut run = vec!["--duration", seconds, "--x0", "0,0,0.3,0", "--report", report.to_str().unwrap()];
    run.extend(["--csv", csv.to_str().unwrap()]);
    for f in faults {
        run.extend(["--fault", f]);
    }
    run.extend_from_slice(extra);
    let (bench, target) = bench_and_target(&hosts, 7447, &run, &[]);
    // A remote run's plant is the shared-memory one: its records replay it, faults and all.
    hil_tests::records_agree(&report, &csv);
    hil_tests::replays_bit_for_bit(&report);
    (json(&report), bench, target)
}

fn hop_count(report: &serde_json::Value, name: &str) -> u64 {
    let hops = report["hops"].as_array().unwrap();
    hops.iter().find(|h| h["name"] == name).unwrap_or_else(|| panic!("no hop {name}"))["count"].as_u64().unwrap()
}

fn fault<'a>(report: &'a serde_json::Value, spec_start: &str) -> &'a serde_json::Value {
    let faults = report["faults"].as_array().unwrap();
    faults.iter().find(|f| f["spec"].as_str().unwrap().starts_with(spec_start)).unwrap_or_else(|| panic!("{faults:?}"))
}

#[test]
fn delay_link_and_drop_link_act_in_their_windows() {
    if hil_tests::netns::skip_without_root() {
        return;
    }
    // 60 ms on each state in [1 s, 1.1 s): beyond the 25 ms deadline whatever the machine, and
    // shorter than the force timeout (0.2 s without an answer in time); then no state for 1 s
    // from 3 s: the plant's force timeout zeroes the force from about 3.15 s, and the run goes
    // on (run.force_timeout_fails = false) under zero force whatever the answers after 4 s.
    let (report, bench, _) = run_with_faults(
        "lf",
        "5",
        &["delay:link=60ms@1s..1.1s", "drop:link@3s+1s"],
        &["--set", "run.force_timeout_fails=false"],
    );
    assert!(bench.status.success());
    let delay = fault(&report, "delay:link");
    assert_eq!(delay["samples"], 2, "{delay}");
    assert_eq!(delay["misses"], 2, "every held state missed: {delay}");
    let drop = fault(&report, "drop:link");
    assert_eq!(drop["samples"], 20, "{drop}");
    assert_eq!(drop["misses"], 20, "no state went out, none was answered: {drop}");
    let remote = &report["remote"];
    assert_eq!(remote["delayed_by_fault"], 2, "{remote}");
    assert_eq!(remote["dropped_by_fault"], 20, "{remote}");
    let timeout_s = report["safety"]["force_timeout_at_s"].as_f64().expect("the force timeout came");
    assert!((3.15..3.5).contains(&timeout_s), "force timeout at {timeout_s} s");
    assert_eq!(report["safety"]["holds"], true);
    // The answers after the link came back (4 s on) found the actuator off: misses, not applied
    // (before, 180 answers were counted in time and applied).
    let off = report["deadline"]["causes"]["actuator_off"].as_u64().unwrap();
    assert!(off >= 10, "{}", report["deadline"]);
    let applied = hop_count(&report, "force_to_applied");
    assert!(applied <= (timeout_s / 0.05).round() as u64, "{applied} applied, the timeout at {timeout_s} s");
    // Held, not lost: every sample's state but the dropped ones was answered and timed, but the
    // delayed ones a later state overtook (the controller answers the newest: a held state that
    // arrives after its successor is stale there; seen under load) and the last, in flight at STOP.
    assert!(remote["answers_timed"].as_u64().unwrap() >= 100 - 20 - 2 - 1, "{remote}");
    assert_eq!(remote["forces_unmatched"], 0, "{remote}");
}

#[test]
fn kill_controller_reaches_the_targets_controller_through_the_link() {
    if hil_tests::netns::skip_without_root() {
        return;
    }
    let (report, bench, target) = run_with_faults("kc", "6", &["kill:controller@2s"], &[]);
    assert!(!bench.status.success(), "the run failed");
    assert!(!target.status.success(), "the join failed");
    let said = String::from_utf8_lossy(&target.stderr);
    assert!(said.contains("signal 9") && said.contains("ended during the run"), "{said}");
    assert_eq!(report["outcome"], "the remote target left the run (remote-link ended)");
    let kill = fault(&report, "kill:controller");
    let sent_s = kill["signals"][0][0].as_f64().expect("the signal was sent");
    assert!((2.0..2.5).contains(&sent_s), "{kill}");
    let safe_s = report["safety"]["safe_state_at_s"].as_f64().expect("the safe state came");
    assert!(safe_s >= sent_s, "{}", report["safety"]);
}

#[test]
fn stall_controller_stops_the_targets_controller_and_the_force_timeout_zeroes_the_force() {
    if hil_tests::netns::skip_without_root() {
        return;
    }
    // The run goes on after the timeout (run.force_timeout_fails = false; by default it would
    // end there, tests/faults.rs): the stall's SIGCONT crosses the link as well.
    let (report, bench, target) =
        run_with_faults("sc", "4", &["stall:controller@1s+500ms"], &["--set", "run.force_timeout_fails=false"]);
    assert!(bench.status.success() && target.status.success(), "a stall is survived");
    let stall = fault(&report, "stall:controller");
    assert_eq!(stall["signals"].as_array().unwrap().len(), 2, "SIGSTOP and SIGCONT: {stall}");
    // Stopped for 500 ms (10 samples at 20 Hz): the samples in it missed, at least once the
    // stop had landed (its signal crosses the network first).
    assert!(stall["misses"].as_u64().unwrap() >= 8, "{stall}");
    let timeout_s = report["safety"]["force_timeout_at_s"].as_f64().expect("the force timeout came");
    assert!((1.15..1.6).contains(&timeout_s), "force timeout at {timeout_s} s");
}
