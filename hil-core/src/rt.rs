//! Clocks and the real-time knobs of Linux: CLOCK_MONOTONIC, absolute sleeps, timer slack, CPU
//! affinity, SCHED_FIFO and memory locking. Knobs the system refuses are reported, not fatal.

/// CLOCK_MONOTONIC now, ns.
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: ts is a valid timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until CLOCK_MONOTONIC reaches `deadline_ns` (TIMER_ABSTIME: no drift).
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: ts is valid; a null remainder is allowed with TIMER_ABSTIME.
        let r = unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) };
        if r != libc::EINTR {
            return;
        }
    }
}

/// The real-time settings one process asks for.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RtRequest {
    /// CPU to pin to, if any.
    pub cpu: Option<usize>,
    /// SCHED_FIFO priority (1..=99), if any.
    pub fifo_priority: Option<i32>,
    /// mlockall(MCL_CURRENT | MCL_FUTURE).
    pub lock_memory: bool,
    /// Timer slack, ns (the default 50 µs makes every wake-up that late).
    pub timer_slack_ns: u64,
    /// A SCHED_IDLE spinner thread on the same CPU, so that the CPU never halts.
    pub keep_cpu_awake: bool,
}

impl RtRequest {
    /// What `[run]` asks for a process pinned (with `pin_cpus`) to `cpu`.
    pub fn from_run(run: &crate::RunConfig, cpu: usize) -> RtRequest {
        RtRequest {
            cpu: run.pin_cpus.then_some(cpu),
            fifo_priority: (run.fifo_priority > 0).then_some(run.fifo_priority as i32),
            lock_memory: run.lock_memory,
            timer_slack_ns: run.timer_slack_ns as u64,
            keep_cpu_awake: run.keep_cpu_awake,
        }
    }
}

/// Applies `request` to the calling process; returns one line per knob the system refused.
pub fn apply(request: &RtRequest) -> Vec<String> {
    let mut refused = Vec::new();
    // SAFETY: plain syscalls with valid arguments.
    unsafe {
        if libc::prctl(libc::PR_SET_TIMERSLACK, request.timer_slack_ns.max(1) as libc::c_ulong, 0, 0, 0) != 0 {
            refused.push(format!("timer slack {} ns: {}", request.timer_slack_ns, std::io::Error::last_os_error()));
        }
        if let Some(cpu) = request.cpu
            && !pin_calling_thread(cpu)
        {
            refused.push(format!("CPU affinity {cpu}: {}", std::io::Error::last_os_error()));
        }
        if let Some(priority) = request.fifo_priority {
            let param = libc::sched_param { sched_priority: priority };
            if libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) != 0 {
                refused.push(format!("SCHED_FIFO priority {priority}: {}", std::io::Error::last_os_error()));
            }
        }
        if request.lock_memory && libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) != 0 {
            refused.push(format!("mlockall: {}", std::io::Error::last_os_error()));
        }
    }
    let fifo_refused = request.fifo_priority.is_some() && refused.iter().any(|r| r.starts_with("SCHED_FIFO"));
    if request.keep_cpu_awake && fifo_refused {
        refused.push(SPINNER_WITHOUT_FIFO.into());
    } else if request.keep_cpu_awake
        && let Err(e) = spawn_spinner(request.cpu)
    {
        refused.push(format!("keep_cpu_awake: {e}"));
    }
    refused
}

/// Said when keep_cpu_awake is not started because SCHED_FIFO was refused: a SCHED_IDLE spinner
/// beside a loop at the normal scheduler, on a loaded machine, makes the loop far worse (the 1 kHz
/// preset beside two busy threads, without root: 1 142 of 2 000 missed with it, 43 without),
/// where with SCHED_FIFO the loop preempts it at once.
pub const SPINNER_WITHOUT_FIFO: &str = "keep_cpu_awake: not started, as SCHED_FIFO was refused (beside a loop at the normal scheduler the spinner makes a loaded machine's loop far worse)";

/// Applies the knobs a program inherits across `exec` (timer slack, CPU affinity, SCHED_FIFO)
/// to the calling process: for a child between `fork` and `exec` (an external controller), so
/// it does only async-signal-safe syscalls, and reports nothing (the parent checks the result
/// with [`inherited_knobs_of`]).
pub fn apply_inheritable(request: &RtRequest) {
    // SAFETY: plain syscalls with valid arguments; no allocation.
    unsafe {
        libc::prctl(libc::PR_SET_TIMERSLACK, request.timer_slack_ns.max(1) as libc::c_ulong, 0, 0, 0);
        if let Some(cpu) = request.cpu {
            pin_calling_thread(cpu);
        }
        if let Some(priority) = request.fifo_priority {
            let param = libc::sched_param { sched_priority: priority };
            libc::sched_setscheduler(0, libc::SCHED_FIFO, &param);
        }
    }
}

/// Of the inheritable knobs `request` asks for, those process `pid` does not have, in words.
pub fn inherited_knobs_of(pid: i32, request: &RtRequest) -> Vec<String> {
    let mut missing = Vec::new();
    // SAFETY: plain syscalls reading another process's settings into valid buffers.
    unsafe {
        if let Some(cpu) = request.cpu {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            let read = libc::sched_getaffinity(pid, std::mem::size_of::<libc::cpu_set_t>(), &mut set) == 0;
            if read && (!libc::CPU_ISSET(cpu, &set) || libc::CPU_COUNT(&set) != 1) {
                missing.push(format!("CPU affinity {cpu}"));
            }
        }
        if let Some(priority) = request.fifo_priority
            && libc::sched_getscheduler(pid) != libc::SCHED_FIFO
        {
            missing.push(format!("SCHED_FIFO priority {priority}"));
        }
    }
    missing
}

/// Keeps `cpu` from halting for the rest of this process's life: a SCHED_IDLE spinner thread
/// pinned to it (for an external controller's CPU, from hil-bench).
pub fn keep_cpu_awake(cpu: Option<usize>) -> std::io::Result<()> {
    spawn_spinner(cpu)
}

/// Pins every thread this process has now (a library's threads started before the process knew
/// its CPU, as Zenoh's runtime) to `cpu`; threads started later inherit the caller's affinity.
pub fn pin_all_threads(cpu: usize) -> std::io::Result<()> {
    for task in std::fs::read_dir("/proc/self/task")? {
        let Some(tid) = task?.file_name().to_str().and_then(|t| t.parse::<libc::pid_t>().ok()) else { continue };
        // A thread that ended since the listing is no failure.
        if !pin_thread(tid, cpu) {
            let error = std::io::Error::last_os_error();
            if error.raw_os_error() != Some(libc::ESRCH) {
                return Err(error);
            }
        }
    }
    Ok(())
}

/// Pins the calling thread (and the threads it starts later) to `cpu`; false if refused.
fn pin_calling_thread(cpu: usize) -> bool {
    pin_thread(0, cpu)
}

/// Pins thread `tid` (0: the calling one) to `cpu`; false if refused (errno says why).
fn pin_thread(tid: libc::pid_t, cpu: usize) -> bool {
    // SAFETY: a zeroed cpu_set_t is the empty set; the call reads it only.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(tid, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
    }
}

/// A thread that spins at SCHED_IDLE on a CPU while this value lives: the CPU then never halts
/// while its real work sleeps, and any wake-up of that work preempts the spinner at once (an
/// idle-policy task always yields to a normal one). Dropping it stops and joins the thread.
pub struct Spinner {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Spinner {
    /// Starts the spinner on `cpu` (on any CPU with None); an error if the thread could not
    /// be started at idle priority or pinned (it then ends at once instead of competing).
    pub fn start(cpu: Option<usize>) -> std::io::Result<Spinner> {
        use std::sync::atomic::Ordering;
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let flag = stop.clone();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = std::thread::Builder::new().name("keep-cpu-awake".into()).spawn(move || {
            // SAFETY: plain syscalls on the calling thread (0) with valid arguments.
            let set_up = unsafe {
                let param = libc::sched_param { sched_priority: 0 };
                let ok =
                    libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) == 0 && cpu.is_none_or(pin_calling_thread);
                if ok { Ok(()) } else { Err(std::io::Error::last_os_error()) }
            };
            let spin = set_up.is_ok();
            let _ = ready_tx.send(set_up);
            while spin && !flag.load(Ordering::Relaxed) {
                std::hint::spin_loop();
            }
        })?;
        let spinner = Spinner { stop, thread: Some(thread) };
        ready_rx.recv().unwrap_or_else(|_| Err(std::io::Error::other("the spinner thread ended")))?;
        Ok(spinner)
    }
}

impl Drop for Spinner {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// A spinner for the rest of the process's life.
fn spawn_spinner(cpu: Option<usize>) -> std::io::Result<()> {
    std::mem::forget(Spinner::start(cpu)?);
    Ok(())
}

/// A process's start: its configuration from `config_path`, then the real-time knobs of `[run]`
/// with the process pinned (if asked) to the CPU `cpu_of` picks. Refused knobs are reported once
/// on stderr, prefixed with `process`, and the process goes on without them.
pub fn start_process(
    process: &str,
    config_path: &std::path::Path,
    cpu_of: fn(&crate::Config) -> usize,
) -> Result<crate::Config, crate::ConfigError> {
    let config = crate::Config::load(Some(config_path), &[])?;
    for refused in apply(&RtRequest::from_run(&config.run, cpu_of(&config))) {
        eprintln!("{process}: the system refused {refused}; going on without it");
    }
    Ok(config)
}
