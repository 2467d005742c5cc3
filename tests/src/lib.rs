//! Shared helpers for the integration tests in `tests/tests/`, which exercise the plant, the
//! controller and the bench together, in-process or as the real binaries.

pub mod netns;

use hil_core::Config;
use std::alloc::{GlobalAlloc, Layout, System};
use std::path::PathBuf;
use std::process::{Command, Output};
use std::sync::atomic::{AtomicBool, AtomicI32, AtomicUsize, Ordering};

/// The embedded default with `table.key=value` overrides, as `--set` would apply them.
pub fn config_with(sets: &[&str]) -> Config {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Config::load(None, &sets).unwrap_or_else(|e| panic!("{sets:?}: {e}"))
}

/// A workspace binary (hil-bench, plant-proc, controller-proc, can-bridge) of the profile under test:
/// `target/<profile>/`, the parent of this test executable's `deps/` folder. Cargo builds other
/// packages' binaries only for `cargo test --workspace`; a binary older than its sources is
/// refused rather than tested.
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test executable");
    let dir = exe.parent().and_then(|deps| deps.parent()).expect("target/<profile>/deps");
    let path = dir.join(name);
    let built = std::fs::metadata(&path)
        .and_then(|m| m.modified())
        .unwrap_or_else(|_| panic!("{} is not built; run `cargo test --workspace`", path.display()));
    let workspace = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    // A binary is stale when a crate it is built from has newer sources.
    let sources: &[&str] = match name {
        "plant-proc" => &["hil-core/src", "can-bridge/src", "plant-proc/src"],
        "controller-proc" => &["hil-core/src", "controller-proc/src"],
        "can-bridge" => &["hil-core/src", "can-bridge/src"],
        "remote-link" => &["hil-core/src", "remote-link/src"],
        _ => &["hil-core/src", "plant-proc/src", "controller-proc/src", "can-bridge/src", "bench/src"],
    };
    for src in sources {
        if let Some(newer) = newest_file(&workspace.join(src)).filter(|(t, _)| *t > built) {
            panic!("{} is older than {}; run `cargo test --workspace`", path.display(), newer.1.display());
        }
    }
    path
}

fn newest_file(dir: &std::path::Path) -> Option<(std::time::SystemTime, PathBuf)> {
    let mut newest: Option<(std::time::SystemTime, PathBuf)> = None;
    for entry in std::fs::read_dir(dir).ok()?.flatten() {
        let path = entry.path();
        let candidate = if path.is_dir() {
            newest_file(&path)
        } else {
            entry.metadata().and_then(|m| m.modified()).ok().map(|t| (t, path))
        };
        if let Some(c) = candidate
            && newest.as_ref().is_none_or(|n| c.0 > n.0)
        {
            newest = Some(c);
        }
    }
    newest
}

/// Runs `hil-bench args`, printing the command, its status and its output (shown on failure).
/// A `run` that wrote both `--report` and `--csv` is checked: its report agrees with its files
/// ([`records_agree`]), whatever the run's outcome.
pub fn hil_bench(args: &[&str]) -> Output {
    let out = Command::new(bin("hil-bench")).args(args).output().expect("hil-bench runs");
    eprintln!(
        "$ hil-bench {}\nstatus: {}\nstdout:\n{}\nstderr:\n{}",
        args.join(" "),
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let flag = |name: &str| args.iter().position(|a| *a == name).and_then(|i| args.get(i + 1)).map(PathBuf::from);
    if args.first() == Some(&"run")
        && let (Some(report), Some(csv)) = (flag("--report"), flag("--csv"))
        && report.is_file()
        && csv.is_file()
    {
        records_agree(&report, &csv);
        replays_bit_for_bit(&report);
    }
    out
}

/// `hil-bench replay` of a shared-memory run's report (real time or lockstep, local or remote:
/// the CAN loop's is refused) re-integrates its trajectory from its timing records and finds it
/// equal to the run's CSV bit for bit; the replayed CSV written is byte for byte the run's.
pub fn replays_bit_for_bit(report: &std::path::Path) {
    let r = json(report);
    let mode = r["mode"].as_str().unwrap_or_default();
    if !matches!(mode, "real-time" | "lockstep") {
        return;
    }
    let replayed = report.with_extension("replayed.csv");
    let out = Command::new(bin("hil-bench"))
        .args(["replay", report.to_str().unwrap(), "--csv", replayed.to_str().unwrap()])
        .output()
        .expect("hil-bench replay runs");
    let said = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "hil-bench replay {}: {}\n{said}", report.display(), out.status);
    let recorded = r["records"]["csv"].as_str().map(PathBuf::from).unwrap_or_else(|| panic!("no CSV named: {said}"));
    assert!(said.contains("bit for bit"), "{said}");
    let (ours, theirs) = (std::fs::read(&replayed).unwrap(), std::fs::read(&recorded).unwrap());
    assert!(ours == theirs, "{} and {} differ", replayed.display(), recorded.display());
    let _ = std::fs::remove_file(&replayed);
}

/// The property every run's files keep: the report's counts are those of its CSV and of the
/// timing records beside it (bench::timing), recomputed here from the rows alone: samples, misses,
/// answers applied in time, the forces (a miss keeps the previous force, an answer in time is
/// applied as asked, in the shared-memory loop), the maxima, the fall and the verdict.
pub fn records_agree(report_path: &std::path::Path, csv_path: &std::path::Path) {
    let r = json(report_path);
    let rows = csv_rows(csv_path);
    let timing_path = bench::timing::beside(csv_path).unwrap();
    let text = std::fs::read_to_string(&timing_path).unwrap_or_else(|e| panic!("{}: {e}", timing_path.display()));
    let timing = bench::timing::read_rows(&text).unwrap_or_else(|e| panic!("{}: {e}", timing_path.display()));
    let what = format!("{} against {} and {}", report_path.display(), csv_path.display(), timing_path.display());
    let n = rows.len() as u64;
    assert_eq!(timing.len() as u64, n, "{what}: rows");
    assert_eq!(r["samples_recorded"].as_u64(), Some(n), "{what}: samples_recorded");
    if let Some(sent) = r["plant_records_sent"].as_u64() {
        let (lost, after) = (r["plant_records_lost"].as_u64().unwrap(), r["plant_records_after_end"].as_u64().unwrap());
        assert_eq!(sent, n + lost + after, "{what}: every record the plant sent is recorded, lost or after the end");
    }
    let dt_s = r["config"]["mpc"]["dt_s"].as_f64().unwrap();
    for (k, (row, t)) in rows.iter().zip(&timing).enumerate() {
        assert_eq!(t.seq, k as u64, "{what}: seq of row {k}");
        assert_eq!(row.t_s, k as f64 * dt_s, "{what}: t of row {k}");
        assert_eq!(row.force_n.to_bits(), t.force_n.to_bits(), "{what}: u of row {k}");
    }
    let d = &r["deadline"];
    let missed = timing.iter().filter(|t| t.missed).count() as u64;
    assert_eq!(d["misses"].as_u64(), Some(missed), "{what}: deadline.misses");
    let hop = |name: &str| r["hops"].as_array().unwrap().iter().find(|h| h["name"] == name).cloned();
    if let Some(h) = hop("loop_sample_to_applied") {
        let applied_in_time = timing.iter().filter(|t| !t.missed && t.applied_ns.is_some()).count() as u64;
        let counted = h["count"].as_u64().unwrap() + h["not_positive"].as_u64().unwrap();
        assert_eq!(counted, applied_in_time, "{what}: loop_sample_to_applied counts the answers applied in time");
    }
    let can = r["mode"].as_str().unwrap().contains("CAN");
    if !can {
        let actuator_off = hil_core::safety::TIMED_OUT | hil_core::safety::SAFE_STATE;
        for k in 1..timing.len() {
            let (t, before) = (&timing[k], &timing[k - 1]);
            if t.missed && t.force_flags & actuator_off == 0 {
                assert_eq!(
                    t.force_n.to_bits(),
                    before.force_n.to_bits(),
                    "{what}: sample {k} missed, its force stayed"
                );
            }
            if !t.missed
                && t.force_flags == 0
                && let Some(asked) = t.answer_force_n
            {
                assert_eq!(t.force_n.to_bits(), asked.to_bits(), "{what}: sample {k} applied as asked");
            }
        }
        let never = timing.iter().filter(|t| t.missed && t.answer_sent_ns.is_none()).count() as u64;
        assert_eq!(d["never_answered"].as_u64(), Some(never), "{what}: deadline.never_answered");
    }
    let max = |f: fn(&bench::csv::Row) -> f64| rows.iter().map(f).fold(0.0, f64::max);
    let m = &r["metrics"];
    // No sample, no maximum (null, not 0).
    let some = |v: f64| (n > 0).then_some(v);
    assert_eq!(m["max_abs_theta_rad"].as_f64(), some(max(|r| r.state[2].abs())), "{what}: max |theta|");
    assert_eq!(m["max_abs_y_m"].as_f64(), some(max(|r| r.state[0].abs())), "{what}: max |y|");
    assert_eq!(m["max_abs_u_n"].as_f64(), some(max(|r| r.force_n.abs())), "{what}: max |u|");
    // The fluctuation's window: from 0.6 of the planned samples' time; null where no row reached it.
    let tail_from_s = 0.6 * (r["samples_planned"].as_u64().unwrap() as f64 * dt_s);
    let tail: Vec<f64> = rows.iter().filter(|row| row.t_s >= tail_from_s - 1e-12).map(|row| row.state[2]).collect();
    let ptp = (!tail.is_empty())
        .then(|| tail.iter().copied().fold(f64::MIN, f64::max) - tail.iter().copied().fold(f64::MAX, f64::min));
    assert_eq!(m["ptp_theta_rad"].as_f64(), ptp, "{what}: metrics.ptp_theta_rad");
    if Some(n) != r["samples_planned"].as_u64() {
        assert!(m["settling_s"].is_null(), "{what}: settling_s of a run cut short");
    }
    let fall = r["config"]["run"]["fall_angle_rad"].as_f64().unwrap();
    let fell = rows.iter().any(|row| row.state[2].abs() > fall);
    assert_eq!(m["fell"].as_bool(), Some(fell), "{what}: metrics.fell");
    match r["control"]["held"].as_bool() {
        Some(true) => assert!(!fell && Some(n) == r["samples_planned"].as_u64(), "{what}: held"),
        Some(false) => assert!(fell || r["control"]["rail_end_at_s"].is_number(), "{what}: not held"),
        None => assert!(!fell, "{what}: a fall is judged"),
    }
}

/// A trajectory CSV's rows.
pub fn csv_rows(path: &std::path::Path) -> Vec<bench::csv::Row> {
    bench::csv::read_rows(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Whether a real-time run kept its deadlines well enough for the checks that need answers in
/// time (stabilization, an answer in a fault's window): its start-up (the misses before the first
/// answer in time, when the drive is still idle) at most 0.25 s, and at most 10 % missed after it.
/// A machine too slow for that (an emulated guest of one vCPU on a busy host) is said so, and
/// those checks are skipped; the checks on every answer that did come are not.
pub fn kept_deadlines(report: &serde_json::Value) -> bool {
    let d = &report["deadline"];
    // Null: no sample was answered in time at all.
    let Some(rate) = d["rate_after_start_up"].as_f64() else {
        eprintln!("no sample answered in time on this machine: what needs answers in time is not judged");
        return false;
    };
    let dt_s = report["config"]["mpc"]["dt_s"].as_f64().expect("the report's config.mpc.dt_s");
    let start_up_s = d["start_up_misses"].as_u64().expect("deadline.start_up_misses") as f64 * dt_s;
    eprintln!(
        "start-up: {} misses ({start_up_s:.2} s) before the first answer in time; {:.1} % missed after it",
        d["start_up_misses"],
        rate * 100.0
    );
    if start_up_s > 0.25 {
        eprintln!(
            "a start-up of {start_up_s:.2} s on this machine (no answer in time): what needs answers in time is not judged"
        );
    } else if rate > 0.1 {
        eprintln!(
            "{:.0} % of the deadlines after the start-up missed on this machine: what needs answers in time is not judged",
            rate * 100.0
        );
    }
    start_up_s <= 0.25 && rate <= 0.1
}

/// A JSON file, parsed.
pub fn json(path: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Reads a spawned bench's stderr until it says the run starts (however long the processes
/// take to connect on this machine); the rest is collected in a thread, returned at its end.
pub fn wait_for_start(bench: &mut std::process::Child) -> std::thread::JoinHandle<String> {
    use std::io::BufRead;
    let mut lines = std::io::BufReader::new(bench.stderr.take().expect("stderr piped")).lines();
    let mut seen = String::new();
    for line in lines.by_ref() {
        let line = line.unwrap();
        seen.push_str(&line);
        seen.push('\n');
        if line.contains("connected; sample 0") {
            break;
        }
    }
    assert!(seen.contains("connected; sample 0"), "the run never started:\n{seen}");
    std::thread::spawn(move || {
        for line in lines.map_while(Result::ok) {
            seen.push_str(&line);
            seen.push('\n');
        }
        seen
    })
}

/// The pid of `name` whose parent is `parent`, once it exists.
pub fn child_pid(parent: u32, name: &str) -> u32 {
    let until = std::time::Instant::now() + std::time::Duration::from_secs(30);
    while std::time::Instant::now() < until {
        for entry in std::fs::read_dir("/proc").unwrap().flatten() {
            let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else { continue };
            let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else { continue };
            // pid (comm) state ppid ...
            let Some((comm, rest)) = stat.split_once(") ") else { continue };
            let ppid: u32 = rest.split_whitespace().nth(1).and_then(|p| p.parse().ok()).unwrap_or(0);
            if ppid == parent && comm.ends_with(&format!("({name}")) {
                return pid;
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    panic!("no {name} under pid {parent}");
}

/// A fresh folder for one test's files: removed when the test passes, kept (and its path
/// printed) when it fails. Derefs to its path.
pub struct Scratch(PathBuf);

impl std::ops::Deref for Scratch {
    type Target = std::path::Path;
    fn deref(&self) -> &std::path::Path {
        &self.0
    }
}

impl AsRef<std::path::Path> for Scratch {
    fn as_ref(&self) -> &std::path::Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("test failed: its files are kept in {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// A fresh [`Scratch`] folder for one test's files.
pub fn scratch(name: &str) -> Scratch {
    let dir = std::env::temp_dir().join(format!("hil-tests-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    Scratch(dir)
}

/// A spawned process that is killed and reaped if the test ends (passing or failing) while it
/// still runs, so that a failed test leaves no process behind.
pub struct Reaped(pub std::process::Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

/// A global allocator that counts allocations while counting is on. A test binary installs it
/// with `#[global_allocator] static GLOBAL: hil_tests::Counting = hil_tests::Counting;`.
pub struct Counting;

/// Threads counted by [`WatchedThread`]: their kernel thread ids and allocation counts.
const WATCHED: usize = 4;
static WATCHED_TIDS: [AtomicI32; WATCHED] = [const { AtomicI32::new(0) }; WATCHED];
static WATCHED_COUNTS: [AtomicUsize; WATCHED] = [const { AtomicUsize::new(0) }; WATCHED];
static WATCHING: AtomicBool = AtomicBool::new(false);

thread_local! {
    /// Allocations of this thread while [`allocations_in`] counts them (no destructor, so it
    /// can be touched from inside the allocator).
    static THREAD_COUNT: std::cell::Cell<Option<usize>> = const { std::cell::Cell::new(None) };
}

fn count_one() {
    if WATCHING.load(Ordering::Relaxed) {
        // SAFETY: gettid cannot fail; no allocation, no lock.
        let tid = unsafe { libc::gettid() };
        if let Some(i) = WATCHED_TIDS.iter().position(|t| t.load(Ordering::Relaxed) == tid) {
            WATCHED_COUNTS[i].fetch_add(1, Ordering::Relaxed);
        }
    }
    THREAD_COUNT.with(|c| {
        if let Some(n) = c.get() {
            c.set(Some(n + 1));
        }
    });
}

// SAFETY: forwards to the system allocator; counting touches only atomics and a const
// thread-local without destructor.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count_one();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count_one();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// One thread whose allocations are counted while [`watch`] is on, whatever other threads of
/// the process (the test harness's, the test's own) allocate meanwhile. Created on the thread
/// itself.
#[derive(Clone, Copy, Debug)]
pub struct WatchedThread(usize);

impl WatchedThread {
    /// Registers the calling thread (at most four per test binary).
    pub fn this() -> WatchedThread {
        // SAFETY: gettid cannot fail.
        let tid = unsafe { libc::gettid() };
        let slot = WATCHED_TIDS
            .iter()
            .position(|t| t.compare_exchange(0, tid, Ordering::SeqCst, Ordering::SeqCst).is_ok())
            .expect("at most four watched threads");
        WatchedThread(slot)
    }

    /// Allocations the thread made while watching was on.
    pub fn allocations(self) -> usize {
        WATCHED_COUNTS[self.0].load(Ordering::SeqCst)
    }

    /// Stops counting this thread and frees its slot.
    pub fn release(self) {
        WATCHED_TIDS[self.0].store(0, Ordering::SeqCst);
        WATCHED_COUNTS[self.0].store(0, Ordering::SeqCst);
    }
}

/// Turns counting of the [`WatchedThread`]s on (from zero) or off.
pub fn watch(on: bool) {
    if on {
        WATCHED_COUNTS.iter().for_each(|c| c.store(0, Ordering::SeqCst));
    }
    WATCHING.store(on, Ordering::SeqCst);
}

/// What `f` returns and the allocations it made on this thread (the test harness's own
/// threads may allocate meanwhile; they are not counted).
pub fn allocations_in<R>(f: impl FnOnce() -> R) -> (R, usize) {
    THREAD_COUNT.with(|c| c.set(Some(0)));
    let r = f();
    let n = THREAD_COUNT.with(|c| c.replace(None)).unwrap_or(0);
    (r, n)
}

/// The workspace's root folder.
pub fn workspace() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..").canonicalize().expect("the workspace")
}

/// A Python with the pendulum_hil package installed: `$HIL_PYTHON`, or the venv `python/setup-venv`
/// makes in `target/python-venv` (.ci/run makes it first). A package older than python/src is
/// refused rather than tested.
pub fn python() -> PathBuf {
    static CHECKED: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    CHECKED
        .get_or_init(|| {
            let path = std::env::var_os("HIL_PYTHON")
                .map(PathBuf::from)
                .unwrap_or_else(|| workspace().join("target/python-venv/bin/python"));
            let setup = "run python/setup-venv (it installs python/ and its pinned test dependencies into \
                         target/python-venv), or point $HIL_PYTHON at a Python that has them";
            assert!(path.exists(), "{} does not exist: {setup}", path.display());
            let out = Command::new(&path)
                .args(["-c", "import os, pendulum_hil; print(os.path.dirname(pendulum_hil.__file__))"])
                .output()
                .expect("python runs");
            assert!(out.status.success(), "{} has no pendulum_hil: {setup}", path.display());
            let installed = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim());
            let sources = workspace().join("python/src/pendulum_hil");
            for entry in std::fs::read_dir(&sources).unwrap().flatten() {
                let name = entry.file_name();
                if name.to_string_lossy().ends_with(".py") {
                    let same = std::fs::read(entry.path()).ok() == std::fs::read(installed.join(&name)).ok();
                    assert!(same, "{} is not python/src's: {setup}", installed.join(&name).display());
                }
            }
            path
        })
        .clone()
}

/// `hil-bench run` with the controller `script` (a file of the workspace, run by [`python`]) and
/// `args`, from the workspace's folder.
pub fn run_with_python(script: &str, args: &[&str]) -> Output {
    let command = format!("{} {}", python().display(), workspace().join(script).display());
    let mut all = vec!["run", "--controller-cmd", &command];
    all.extend_from_slice(args);
    hil_bench(&all)
}

/// Every file and folder of this user's iceoryx2 namespace now.
pub fn namespace_files() -> Vec<PathBuf> {
    // SAFETY: getuid cannot fail.
    let uid = unsafe { libc::getuid() };
    let prefix = format!("iox2u{uid}_");
    let mut found: Vec<_> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .map(|e| e.path())
        .collect();
    let mut folders = vec![PathBuf::from(format!("/tmp/iceoryx2-uid{uid}"))];
    while let Some(folder) = folders.pop() {
        found.push(folder.clone());
        for entry in std::fs::read_dir(&folder).into_iter().flatten().flatten() {
            if entry.file_type().unwrap().is_dir() {
                folders.push(entry.path());
            } else {
                found.push(entry.path());
            }
        }
    }
    found.sort();
    found
}

/// Processes whose command line holds `marker`.
pub fn processes_with(marker: &str) -> Vec<String> {
    std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter_map(|e| std::fs::read(e.path().join("cmdline")).ok())
        .map(|c| String::from_utf8_lossy(&c).replace('\0', " "))
        .filter(|c| c.contains(marker))
        .collect()
}
