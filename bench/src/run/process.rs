//! The run's processes: found, spawned in their own process group, watched for their end (with
//! the CPU time they used), and killed if they do not stop.

use crate::report::ProcessSummary;
use anyhow::{Context, Result};
use hil_core::rt::{RtRequest, now_ns};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// A spawned process of the run.
pub struct Proc {
    /// Its part in the loop (an external controller's is "controller-proc" too).
    pub name: &'static str,
    /// An external controller's command (`--controller-cmd`), run through `/bin/sh -c`.
    pub command: Option<String>,
    pub child: Child,
    /// When it was started, ns (CLOCK_MONOTONIC).
    pub spawned_ns: u64,
    /// Exit status, when hil-bench saw it (ns), the CPU time it used (user + system, s) and its
    /// peak resident memory (KiB).
    pub ended: Option<(std::process::ExitStatus, u64, f64)>,
    /// Its peak resident memory as last read (/proc/<pid>/status VmHWM), KiB.
    pub max_rss_kib: Option<u64>,
    /// It did not exit within the time it had after STOP and was killed.
    pub killed_at_stop: bool,
    /// An external controller: the last lines of its stderr (passed on to hil-bench's as they
    /// come), and the pid of its program when the shell did not exec it.
    stderr_tail: Option<Arc<Mutex<StderrTail>>>,
    program_pid: Option<u32>,
    /// An external controller's group (the programs its shell started), CPU time as last read
    /// from /proc, s: what the shell's rusage misses when the group is killed before the shell
    /// waited for them.
    group_cpu_s: f64,
}

/// The last lines a process wrote to stderr, and whether the stream has ended.
#[derive(Default)]
struct StderrTail {
    lines: std::collections::VecDeque<String>,
    ended: bool,
}

/// Lines of an external controller's stderr kept for the message when it fails.
const STDERR_LINES_KEPT: usize = 8;

impl Proc {
    pub fn spawn(
        name: &'static str,
        bin_dir: &Path,
        run_id: &str,
        config_path: &Path,
        lockstep: bool,
        extra_args: &[String],
    ) -> Result<Proc> {
        let exe = bin_dir.join(name);
        let mut command = std::process::Command::new(&exe);
        command.arg("--run-id").arg(run_id).arg("--config").arg(config_path).args(extra_args);
        if lockstep {
            command.arg("--lockstep");
        }
        // Own process group: Ctrl-C reaches hil-bench only, which then stops the run in order.
        command.process_group(0).stdin(Stdio::null());
        let spawned_ns = now_ns();
        let child = command.spawn().with_context(|| {
            format!(
                "starting {} (build every binary with `cargo build --release --workspace`, or point $HIL_BIN_DIR at them)",
                exe.display()
            )
        })?;
        Ok(Proc {
            name,
            command: None,
            child,
            spawned_ns,
            ended: None,
            max_rss_kib: None,
            killed_at_stop: false,
            stderr_tail: None,
            program_pid: None,
            group_cpu_s: 0.0,
        })
    }

    /// The user's controller: `/bin/sh -c command` in the caller's folder, in place of
    /// controller-proc, with what it needs to join the run in its environment ([`external_env`]),
    /// and the knobs of `rt` a program inherits (CPU, SCHED_FIFO, timer slack) set before it
    /// starts; those the system refused are said on stderr.
    pub fn spawn_external(command: &str, env: &[(&'static str, String)], rt: RtRequest) -> Result<Proc> {
        let mut shell = std::process::Command::new("/bin/sh");
        shell.arg("-c").arg(command).envs(env.iter().map(|(k, v)| (*k, v.as_str())));
        shell.process_group(0).stdin(Stdio::null()).stderr(Stdio::piped());
        // SAFETY: the closure makes only async-signal-safe syscalls (no allocation, no lock).
        unsafe {
            shell.pre_exec(move || {
                hil_core::rt::apply_inheritable(&rt);
                Ok(())
            });
        }
        let spawned_ns = now_ns();
        let mut child =
            shell.spawn().with_context(|| format!("starting the controller `{command}` with /bin/sh -c"))?;
        let stderr_tail = child.stderr.take().map(pass_on_and_keep_tail);
        for missing in hil_core::rt::inherited_knobs_of(child.id() as i32, &rt) {
            eprintln!("hil-bench: the system refused {missing} for the controller `{command}`; going on without it");
        }
        Ok(Proc {
            name: "controller-proc",
            command: Some(command.to_string()),
            child,
            spawned_ns,
            ended: None,
            max_rss_kib: None,
            killed_at_stop: false,
            stderr_tail,
            program_pid: None,
            group_cpu_s: 0.0,
        })
    }

    /// The last lines of an external controller's stderr, once it has ended (waited for briefly),
    /// as a message's continuation; empty when it wrote none.
    pub fn stderr_tail(&self) -> String {
        let Some(tail) = &self.stderr_tail else {
            return String::new();
        };
        let until = std::time::Instant::now() + Duration::from_millis(500);
        while !tail.lock().map(|t| t.ended).unwrap_or(true) && std::time::Instant::now() < until {
            std::thread::sleep(Duration::from_millis(5));
        }
        let lines: Vec<String> =
            tail.lock().map(|t| t.lines.iter().map(|l| format!("\n  | {l}")).collect()).unwrap_or_default();
        if lines.is_empty() { String::new() } else { format!("; the last lines of its stderr:{}", lines.concat()) }
    }

    /// An external controller's program: the shell's only child when the shell did not exec it
    /// (dash execs a lone simple command itself, and its pid is then the program's).
    pub fn find_program(&mut self) {
        if self.command.is_none() || self.ended.is_some() {
            return;
        }
        let pid = self.child.id();
        let children = std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children")).unwrap_or_default();
        let children: Vec<u32> = children.split_whitespace().filter_map(|c| c.parse().ok()).collect();
        if let [only] = children[..] {
            self.program_pid = Some(only);
        }
    }

    /// How messages name it: its name, or an external controller's command.
    pub fn label(&self) -> String {
        match &self.command {
            Some(command) => format!("the controller `{command}`"),
            None => self.name.to_string(),
        }
    }

    /// Sends `signal` to its process group: an external controller's shell and what it started.
    pub fn signal(&mut self, signal: i32) {
        self.note_group_cpu();
        // SAFETY: a signal to the group our own unreaped child leads (it was spawned as its leader).
        unsafe { libc::kill(-(self.child.id() as i32), signal) };
    }

    /// Notices the process's end (reaping it with its CPU usage); true if it ended just now.
    pub fn poll(&mut self) -> bool {
        if self.ended.is_some() {
            return false;
        }
        let mut status = 0;
        // SAFETY: an all-zero rusage is valid; wait4 only reaps our own child.
        let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
        let pid = unsafe { libc::wait4(self.child.id() as i32, &mut status, libc::WNOHANG, &mut usage) };
        if pid <= 0 {
            return false;
        }
        let seconds = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
        let cpu_s = seconds(usage.ru_utime) + seconds(usage.ru_stime);
        self.ended = Some((std::process::ExitStatus::from_raw(status), now_ns(), cpu_s));
        true
    }

    /// Reads its peak resident memory while it runs (its rusage's would count what hil-bench
    /// held when it was spawned: the kernel carries the high-water mark across exec).
    pub fn note_memory(&mut self) {
        if self.ended.is_none()
            && let Some(kib) = crate::report::peak_rss_kib(&format!("/proc/{}/status", self.child.id()))
        {
            self.max_rss_kib = Some(self.max_rss_kib.unwrap_or(0).max(kib));
        }
        self.note_group_cpu();
    }

    /// Reads the CPU time of an external controller's group but its shell from /proc (done each
    /// second, and before a signal is sent to the group: a program killed with its shell is never
    /// waited for, and its CPU time would be lost with it).
    pub fn note_group_cpu(&mut self) {
        if self.command.is_some() && self.ended.is_none() {
            self.group_cpu_s = self.group_cpu_s.max(group_cpu_s(self.child.id()));
        }
    }

    /// Kills the process (its whole group) and reaps it.
    pub fn kill(&mut self) {
        if self.ended.is_none() {
            self.signal(libc::SIGKILL);
        }
        while !self.poll() && self.ended.is_none() {
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// How it ended, when (s from sample 0 at `start_ns`), and its CPU time over its life.
    pub fn summary(&self, start_ns: u64, died: bool) -> ProcessSummary {
        // The shell's rusage has its programs' time once it waited for them; killed together,
        // what /proc last said of them.
        let cpu_s = self.ended.map(|(_, _, cpu)| cpu.max(self.group_cpu_s));
        let life_s = self.ended.map(|(_, at_ns, _)| at_ns.saturating_sub(self.spawned_ns) as f64 * 1e-9);
        let (ended, ended_at_s) = match self.ended {
            Some((status, at_ns, _)) => {
                let text = match (status.code(), status.signal()) {
                    (Some(code), _) => format!("exited {code}"),
                    (None, Some(sig)) => format!("killed by signal {sig}"),
                    _ => "ended".into(),
                };
                // Before START (start_ns 0) there is no sample 0 to count from.
                (text, (start_ns != 0).then_some((at_ns as f64 - start_ns as f64) * 1e-9))
            }
            None => ("still running".into(), None),
        };
        ProcessSummary {
            name: self.name.into(),
            command: self.command.clone(),
            pid: self.program_pid.unwrap_or(self.child.id()),
            ended,
            exit_code: self.ended.and_then(|(status, _, _)| status.code()),
            signal: self.ended.and_then(|(status, _, _)| status.signal()),
            ended_at_s,
            died,
            killed_at_stop: self.killed_at_stop,
            cpu_s,
            life_s,
            cpu_percent: cpu_s.zip(life_s).map(|(cpu_s, life_s)| cpu_share_percent(cpu_s, life_s)),
            max_rss_kib: self.max_rss_kib,
        }
    }
}

/// CPU time, s, of the processes of the group `leader` leads, but the leader, from /proc (their
/// own time and that of the children they waited for).
fn group_cpu_s(leader: u32) -> f64 {
    // SAFETY: sysconf has no preconditions.
    let ticks_per_s = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return 0.0;
    };
    let mut ticks = 0u64;
    for entry in entries.flatten() {
        let Some(pid) = entry.file_name().to_str().and_then(|n| n.parse::<u32>().ok()) else {
            continue;
        };
        if pid == leader {
            continue;
        }
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        // After the command's name (in parentheses, which may hold spaces): state, ppid, pgrp, ...,
        // utime and stime (fields 14, 15), cutime and cstime (16, 17).
        let Some((_, rest)) = stat.rsplit_once(')') else {
            continue;
        };
        let fields: Vec<&str> = rest.split_whitespace().collect();
        let field = |i: usize| fields.get(i).and_then(|f| f.parse::<u64>().ok()).unwrap_or(0);
        if fields.get(2).and_then(|g| g.parse::<u32>().ok()) == Some(leader) {
            ticks += field(11) + field(12) + field(13) + field(14);
        }
    }
    ticks as f64 / ticks_per_s
}

/// CPU time as a share of one CPU over the same interval, %: the process's whole life, start-up
/// included, as its rusage counts it.
pub fn cpu_share_percent(cpu_s: f64, life_s: f64) -> f64 {
    if life_s > 0.0 { 100.0 * cpu_s / life_s } else { 0.0 }
}

/// What an external controller finds in its environment to join run `run_id`: the run's id, its
/// configuration file, whether the plant waits for each answer, the iceoryx2 configuration of
/// this user's namespace (and its root folder and prefix), and hil-bench's pid.
pub fn external_env(
    run_id: &str,
    config_path: &Path,
    iceoryx2_config: &Path,
    lockstep: bool,
) -> Vec<(&'static str, String)> {
    let (root, prefix) = hil_core::ipc::namespace();
    vec![
        ("HIL_RUN_ID", run_id.to_string()),
        ("HIL_CONFIG", config_path.display().to_string()),
        ("HIL_LOCKSTEP", if lockstep { "1" } else { "0" }.to_string()),
        ("HIL_IOX2_CONFIG", iceoryx2_config.display().to_string()),
        ("HIL_IOX2_ROOT", root),
        ("HIL_IOX2_PREFIX", prefix),
        ("HIL_BENCH_PID", std::process::id().to_string()),
    ]
}

/// What a program standing in for a board on the bus finds in its environment: the interface,
/// the run's configuration, the two nodes, whether the plant waits for each answer, the run's id
/// and hil-bench's pid.
pub fn board_env(
    config: &hil_core::Config,
    run_id: &str,
    config_path: &Path,
    lockstep: bool,
) -> Vec<(&'static str, String)> {
    vec![
        ("HIL_CAN_IF", config.can.interface.clone()),
        ("HIL_CONFIG", config_path.display().to_string()),
        ("HIL_CART_NODE", config.can.cart_node_id.to_string()),
        ("HIL_PENDULUM_NODE", config.can.pendulum_node_id.to_string()),
        ("HIL_LOCKSTEP", if lockstep { "1" } else { "0" }.to_string()),
        ("HIL_RUN_ID", run_id.to_string()),
        ("HIL_BENCH_PID", std::process::id().to_string()),
    ]
}

/// Where plant-proc and controller-proc are: `$HIL_BIN_DIR`, or beside this executable.
pub fn bin_dir() -> Result<PathBuf> {
    if let Some(dir) = std::env::var_os("HIL_BIN_DIR") {
        return Ok(PathBuf::from(dir));
    }
    let exe = std::env::current_exe().context("locating hil-bench")?;
    Ok(exe.parent().context("hil-bench has no folder")?.to_path_buf())
}

/// Fails, naming the process, how it ended and its last words, when one of `procs` has ended
/// `when` ("before connecting", "before the run started").
pub fn fail_if_one_ended(procs: &mut [Proc], when: &str) -> Result<()> {
    for p in procs.iter_mut() {
        if p.poll() {
            anyhow::bail!("{} ended {when} ({}){}", p.label(), p.summary(0, true).ended, p.stderr_tail());
        }
    }
    Ok(())
}

/// Passes a child's stderr on to ours line by line, keeping the last [`STDERR_LINES_KEPT`].
fn pass_on_and_keep_tail(stderr: std::process::ChildStderr) -> Arc<Mutex<StderrTail>> {
    use std::io::{BufRead, Write};
    let tail = Arc::new(Mutex::new(StderrTail::default()));
    let kept = tail.clone();
    let reader = move || {
        let mut lines = std::io::BufReader::new(stderr);
        let mut line = Vec::new();
        while lines.read_until(b'\n', &mut line).is_ok_and(|n| n > 0) {
            let _ = std::io::stderr().lock().write_all(&line);
            if let Ok(mut t) = kept.lock() {
                t.lines.push_back(String::from_utf8_lossy(&line).trim_end().to_string());
                if t.lines.len() > STDERR_LINES_KEPT {
                    t.lines.pop_front();
                }
            }
            line.clear();
        }
        if let Ok(mut t) = kept.lock() {
            t.ended = true;
        }
    };
    if std::thread::Builder::new().name("controller stderr".into()).spawn(reader).is_err()
        && let Ok(mut t) = tail.lock()
    {
        t.ended = true;
    }
    tail
}

#[cfg(test)]
mod tests {
    use super::cpu_share_percent;

    #[test]
    fn the_cpu_share_divides_by_the_interval_the_cpu_time_covers() {
        // 14 ms of CPU in a 250 ms life: 5.6 %, however short the run's sampled part was.
        assert!((cpu_share_percent(0.014, 0.25) - 5.6).abs() < 1e-12);
        // A single thread busy all its life: 100 %; a process that never ran: 0.
        assert_eq!(cpu_share_percent(1.5, 1.5), 100.0);
        assert_eq!(cpu_share_percent(0.0, 0.0), 0.0);
    }
}
