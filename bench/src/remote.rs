//! A controller on another computer, the target's side: `hil-bench join` starts remote-link's
//! target end, which joins the bench's run and makes a local one, then the controller for it
//! (controller-proc, or the user's program), and acts on the faults the bench sends through it.

use crate::run::process::{self, Proc};
use anyhow::{Context, Result, bail};
use hil_core::ControllerKind;
use hil_core::messages::Command;
use std::io::BufRead;
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Child, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// A run's join token: 128 random bits as 32 hex digits.
pub fn make_token() -> Result<String> {
    use std::io::Read;
    let mut bytes = [0u8; 16];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut bytes))
        .context("reading /dev/urandom for the run's token")?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// What `hil-bench join` runs on the target.
pub struct Join<'a> {
    pub endpoint: &'a str,
    pub token: &'a str,
    /// The built-in controller to run, when `controller_cmd` is None.
    pub controller: ControllerKind,
    pub controller_cmd: Option<&'a str>,
    /// With a tls/ endpoint: the authority that signed the bench's certificate ("": the public
    /// authorities' roots).
    pub tls_root_ca: &'a str,
    /// How long to keep asking the bench, and to wait for the run's end after the last word.
    pub timeout: Duration,
}

/// Joins the bench's run and answers it until the bench's STOP; an error when the link or the
/// controller failed.
pub fn join(j: &Join) -> Result<()> {
    // Set-up: a local run folder (private: it holds the bench's configuration), the link.
    crate::run::remove_dead_runs_folders("hil-join-");
    let local_run_id = format!("join-{}-{}", std::process::id(), hil_core::rt::now_ns() % 1_000_000_000_000);
    let run_dir = std::env::temp_dir().join(format!("hil-{local_run_id}"));
    std::fs::create_dir_all(&run_dir).with_context(|| format!("creating {}", run_dir.display()))?;
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&run_dir, std::fs::Permissions::from_mode(0o700))?;
    let result = join_in(j, &local_run_id, &run_dir);
    let _ = std::fs::remove_dir_all(&run_dir);
    result
}

fn join_in(j: &Join, local_run_id: &str, run_dir: &Path) -> Result<()> {
    let bins = process::bin_dir()?;
    let exe = bins.join("remote-link");
    let mut link = std::process::Command::new(&exe)
        .arg("target")
        .arg(j.endpoint)
        .args(["--token", j.token, "--local-run-id", local_run_id, "--tls-root-ca", j.tls_root_ca])
        .arg("--run-dir")
        .arg(run_dir)
        .arg("--timeout-s")
        .arg(j.timeout.as_secs_f64().to_string())
        .process_group(0)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .spawn()
        .with_context(|| format!("starting {} (build it: cargo build --release -p remote-link)", exe.display()))?;
    let lines = read_lines(&mut link);
    let spawned = Instant::now();
    let result = supervise(j, &mut link, &lines, local_run_id, run_dir);
    // After the run, whatever happened: the link goes too (told at once when we end early: a
    // Ctrl-C while joining, or during the run, ends both now, not after the grace below); then
    // what this side's processes used.
    if result.is_err() && matches!(link.try_wait(), Ok(None)) {
        // SAFETY: a signal to the group our own unreaped child leads.
        unsafe { libc::kill(-(link.id() as i32), libc::SIGTERM) };
    }
    let _ = kill_and_reap(&mut link, Duration::from_secs(3));
    let life_s = spawned.elapsed().as_secs_f64();
    eprintln!(
        "hil-bench join: the link and the controller used {:.3} s of CPU in {life_s:.3} s ({:.1} % of one CPU)",
        children_cpu_s(),
        100.0 * children_cpu_s() / life_s.max(1e-9)
    );
    result
}

/// CPU time (user + system) of this process's reaped children, s.
fn children_cpu_s() -> f64 {
    // SAFETY: an all-zero rusage is valid; getrusage only writes it.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: a valid pointer to our own rusage.
    unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut usage) };
    let seconds = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    seconds(usage.ru_utime) + seconds(usage.ru_stime)
}

/// The link's words on its standard output, line by line.
fn read_lines(link: &mut Child) -> mpsc::Receiver<String> {
    let (send, receive) = mpsc::channel();
    if let Some(out) = link.stdout.take() {
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(out).lines().map_while(Result::ok) {
                if send.send(line).is_err() {
                    break;
                }
            }
        });
    }
    receive
}

fn supervise(
    j: &Join,
    link: &mut Child,
    lines: &mpsc::Receiver<String>,
    local_run_id: &str,
    run_dir: &Path,
) -> Result<()> {
    // The bench's answer to the join, relayed by the link.
    let (bench_run, lockstep) = loop {
        if crate::interrupt::requested() {
            return Err(crate::interrupt::Interrupted { phase: "while joining".into() }.into());
        }
        match lines.recv_timeout(Duration::from_millis(50)) {
            Ok(line) => {
                if let Some(rest) = line.strip_prefix("joined ") {
                    let (run, mode) = rest.split_once(' ').unwrap_or((rest, "realtime"));
                    break (run.to_string(), mode == "lockstep");
                }
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                let status = link.wait()?;
                bail!("remote-link could not join the bench on {} ({status})", j.endpoint);
            }
        }
    };
    // The bench's configuration, with this host's controller.
    let config_path = run_dir.join("config.toml");
    let mut config = hil_core::Config::load(Some(&config_path), &[]).context("the bench's configuration")?;
    config.controller.kind = j.controller;
    std::fs::write(&config_path, config.to_toml_string()).context("writing the local run's configuration")?;
    let mut controller = match j.controller_cmd {
        None => Proc::spawn("controller-proc", &process::bin_dir()?, local_run_id, &config_path, lockstep, &[])?,
        Some(command) => {
            let iceoryx2_config = run_dir.join("iceoryx2.toml");
            hil_core::ipc::write_iceoryx2_config(&iceoryx2_config)?;
            let env = process::external_env(local_run_id, &config_path, &iceoryx2_config, lockstep);
            let rt = hil_core::rt::RtRequest::from_run(&config.run, config.run.controller_cpu);
            Proc::spawn_external(command, &env, rt)?
        }
    };
    eprintln!(
        "hil-bench join: joined run {bench_run} on {} ({}); {} answers it",
        j.endpoint,
        if lockstep { "lockstep" } else { "real time" },
        controller.label()
    );

    // The run: the bench's faults on our controller, until the link ends (the bench's STOP).
    let mut said_ended = false;
    let mut stopped = false;
    let mut end_code = Command::END_COMPLETED;
    let link_status = loop {
        if crate::interrupt::requested() {
            controller.kill();
            return Err(crate::interrupt::Interrupted { phase: "during the run".into() }.into());
        }
        while let Ok(line) = lines.try_recv() {
            // "stopped CODE": the bench's STOP, and how its run ended (Command::END_...).
            if let Some(code) =
                line.strip_prefix("stopped").map(|c| c.trim().parse::<u64>().unwrap_or(Command::END_COMPLETED))
            {
                stopped = true;
                end_code = code;
            }
            // The bench's faults (kill:controller, stall:controller) reach the controller here.
            if let Some(signal) = line.strip_prefix("signal ").and_then(|n| n.parse::<i32>().ok())
                && matches!(signal, libc::SIGKILL | libc::SIGSTOP | libc::SIGCONT)
            {
                eprintln!("hil-bench join: the bench's fault: signal {signal} to {}", controller.label());
                controller.signal(signal);
            }
        }
        // A controller that exited 0 before the bench's STOP was told to stop by the link: the
        // bench went away (the link says so as it ends), and that is the run's end to report.
        // (poll is true once, when it notices the end: asked once per pass.)
        let ended_now = controller.poll();
        if ended_now && !stopped && !said_ended && controller.ended.is_some_and(|(status, _, _)| status.success()) {
            let until = Instant::now() + Duration::from_secs(1);
            while Instant::now() < until {
                if let Some(status) = link.try_wait()?
                    && !status.success()
                {
                    bail!("the bench went away before its STOP (remote-link ended: {status}; its message is above)");
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        if ended_now && !stopped && !said_ended {
            // A controller gone mid-run: the target leaves, and the bench goes to the safe state.
            said_ended = true;
            eprintln!(
                "hil-bench join: {} ended during the run ({}); leaving the run",
                controller.label(),
                controller.summary(0, true).ended
            );
            // SAFETY: a signal to the group our own unreaped child leads.
            unsafe { libc::kill(-(link.id() as i32), libc::SIGTERM) };
        }
        if let Some(status) = link.try_wait()? {
            break status;
        }
        std::thread::sleep(Duration::from_millis(2));
    };
    // The link forwarded the bench's STOP (or the bench is gone and it said STOP itself).
    controller.signal(libc::SIGCONT);
    let until = Instant::now() + Duration::from_secs(3);
    while controller.ended.is_none() && Instant::now() < until {
        controller.poll();
        std::thread::sleep(Duration::from_millis(5));
    }
    controller.kill();
    if said_ended {
        bail!(
            "{} ended during the run ({}){}",
            controller.label(),
            controller.summary(0, true).ended,
            controller.stderr_tail()
        );
    }
    if !link_status.success() {
        bail!("remote-link ended: {link_status} (its message is above)");
    }
    match controller.ended {
        Some((status, _, _)) if !status.success() => {
            bail!("{} ended: {}{}", controller.label(), controller.summary(0, true).ended, controller.stderr_tail())
        }
        _ if end_code != Command::END_COMPLETED => {
            bail!("the bench ended run {bench_run} early: {}", Command::end_words(end_code))
        }
        _ => {
            eprintln!("hil-bench join: the bench's run {bench_run} completed");
            Ok(())
        }
    }
}

/// Lets `child` end within `grace`, then kills its group; reaps it.
fn kill_and_reap(child: &mut Child, grace: Duration) -> Result<()> {
    let until = Instant::now() + grace;
    while child.try_wait()?.is_none() {
        if Instant::now() >= until {
            // SAFETY: a signal to the group our own unreaped child leads.
            unsafe { libc::kill(-(child.id() as i32), libc::SIGKILL) };
            child.wait()?;
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    Ok(())
}
