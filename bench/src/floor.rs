//! The host's floor: before a soak (or `run --baseline`), a bare timer thread on each CPU the
//! loop will use, with the loop's knobs (pinning, SCHED_FIFO, timer slack, a spinner), wakes at
//! the loop's period; the share of wake-ups later than the deadline is what the host alone
//! causes, and a loop of that many processes can expect 1 - Π(1 - share) of its samples to miss
//! from the host alone. The report's `host_floor` says so, and how the loop compares.

use hil_core::Config;
use hil_core::rt::{RtRequest, Spinner, now_ns, sleep_until_ns};
use serde::Serialize;

/// One CPU's bare timer thread.
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct CpuFloor {
    /// The process whose CPU and knobs it had (a path name: `host_floor.cpus.plant-proc.p99_us`).
    pub name: String,
    /// The CPU it was pinned to (null: not pinned).
    pub cpu: Option<usize>,
    pub wakeups: u64,
    /// Wake-ups later than the deadline after their scheduled time, and their share.
    pub late: u64,
    pub late_share: f64,
    /// Wake-up lateness (cyclictest's measure), µs.
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
    /// Knobs the system refused for the thread.
    pub refused: Vec<String>,
}

/// The floor beside a loop, and the loop against it.
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct HostFloor {
    /// How long the timer threads ran, s.
    pub duration_s: f64,
    pub period_us: f64,
    pub deadline_us: f64,
    pub cpus: Vec<CpuFloor>,
    /// The miss rate a loop of these processes would have if only the host made it miss:
    /// 1 - Π(1 - p_i), each p_i estimated as (late + 1) / (wake-ups + 2) so that a clean
    /// measurement still gives a finite, positive figure.
    pub expected_miss_rate: f64,
    /// Its upper 95 % confidence bound (each p_i's Wilson bound, combined the same way): what
    /// the host may cause, as far as these wake-ups can tell.
    pub expected_miss_rate_upper_95: f64,
    /// The loop's miss rate, estimated the same way ((misses + 1) / (samples + 2)), over
    /// `expected_miss_rate`: about 1 when the host explains the misses, above when the bench adds;
    /// null when the floor is too short to tell (`too_short` says why and how long to measure).
    pub bench_over_floor: Option<f64>,
    /// Why there is no `bench_over_floor`: a floor of n wake-ups per CPU tells a rate down to
    /// about 3 / n (no late wake-up in n: below 3 / n with 95 % confidence), and the loop's miss
    /// rate (1e-3 at the least) needs that many; null when it was long enough.
    pub too_short: Option<String>,
}

/// The smallest miss rate a comparison with the floor has to tell from none.
const SMALLEST_COMPARED_RATE: f64 = 1e-3;

/// The upper bound of the Wilson score interval (95 %) of a rate of `late` in `n`.
pub fn rate_upper_95(late: u64, n: u64) -> f64 {
    if n == 0 {
        return 1.0;
    }
    let (z, n_f) = (1.96_f64, n as f64);
    let p = late as f64 / n_f;
    let centre = p + z * z / (2.0 * n_f);
    let spread = z * (p * (1.0 - p) / n_f + z * z / (4.0 * n_f * n_f)).sqrt();
    ((centre + spread) / (1.0 + z * z / n_f)).min(1.0)
}

/// (late + 1) / (n + 2): the rule of succession, finite and positive for any count.
pub fn rate_estimate(late: u64, n: u64) -> f64 {
    (late as f64 + 1.0) / (n as f64 + 2.0)
}

/// The chance that at least one of independent processes, each late with probability p_i, is late.
pub fn combined_rate(shares: &[f64]) -> f64 {
    1.0 - shares.iter().map(|p| 1.0 - p).product::<f64>()
}

/// One timer thread's wake-up lateness, ns, counted as it comes (constant memory, whatever the
/// floor's length): an HdrHistogram (3 significant digits), the exact largest, the late ones.
pub struct Lateness {
    histogram: hdrhistogram::Histogram<u64>,
    max_ns: u64,
    late: u64,
    deadline_ns: u64,
}

impl Lateness {
    pub fn new(deadline_us: f64) -> Lateness {
        Lateness {
            histogram: hdrhistogram::Histogram::new_with_bounds(1, 3_600_000_000_000, 3).expect("valid bounds"),
            max_ns: 0,
            late: 0,
            deadline_ns: (deadline_us * 1e3) as u64,
        }
    }

    pub fn record(&mut self, lateness_ns: u64) {
        self.histogram.saturating_record(lateness_ns);
        self.max_ns = self.max_ns.max(lateness_ns);
        self.late += u64::from(lateness_ns > self.deadline_ns);
    }
}

/// The summary of one thread's wake-ups.
pub fn summarize(process: &str, cpu: Option<usize>, lateness: &Lateness, refused: Vec<String>) -> CpuFloor {
    let h = &lateness.histogram;
    let n = h.len();
    // Nothing measured (the report's skeleton) reads as 0, not NaN; a percentile is its bucket's
    // highest value, never above the exact largest.
    let q = |q: f64| if n == 0 { 0.0 } else { h.value_at_quantile(q).min(lateness.max_ns) as f64 / 1e3 };
    CpuFloor {
        name: process.into(),
        cpu,
        wakeups: n,
        late: lateness.late,
        late_share: if n == 0 { 0.0 } else { lateness.late as f64 / n as f64 },
        p50_us: q(0.5),
        p99_us: q(0.99),
        p999_us: q(0.999),
        max_us: lateness.max_ns as f64 / 1e3,
        refused,
    }
}

/// The loop's processes and their CPUs and knobs, as they will run.
fn loop_threads(config: &Config, can: bool) -> Vec<(&'static str, RtRequest)> {
    let run = &config.run;
    let mut threads = vec![
        ("plant-proc", RtRequest::from_run(run, run.plant_cpu)),
        ("controller-proc", RtRequest::from_run(run, run.controller_cpu)),
    ];
    if can {
        threads.push(("can-bridge", RtRequest::from_run(run, config.can.bridge_cpu)));
    }
    threads
}

/// Runs the bare timer threads for `duration_s`, all at once, and compares `loop_misses` of
/// `loop_samples` (when known) with what they found.
pub fn measure(config: &Config, can: bool, duration_s: f64) -> HostFloor {
    let period_ns = (config.mpc.dt_s * 1e9).round() as u64;
    let wakeups = ((duration_s * 1e9) as u64 / period_ns.max(1)).max(1) as usize;
    let start_ns = now_ns() + 50_000_000;
    let deadline_us = config.run.deadline_us;
    let threads: Vec<_> = loop_threads(config, can)
        .into_iter()
        .map(|(process, request)| {
            let handle = std::thread::Builder::new()
                .name(format!("floor-{process}"))
                .spawn(move || timer_thread(&request, start_ns, period_ns, wakeups, deadline_us))
                .expect("a timer thread starts");
            (process, request.cpu, handle)
        })
        .collect();
    // The threads keep their own time; this one shows the floor's progress meanwhile.
    let progress = crate::progress::bar(duration_s.ceil() as u64, "s");
    progress.set_message("host floor");
    let began = std::time::Instant::now();
    while !threads.iter().all(|(_, _, handle)| handle.is_finished()) {
        progress.set_position(began.elapsed().as_secs().min(duration_s.ceil() as u64));
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    progress.finish_and_clear();
    let cpus: Vec<CpuFloor> = threads
        .into_iter()
        .map(|(process, cpu, handle)| {
            let (lateness, refused) = handle.join().unwrap_or_else(|_| (Lateness::new(deadline_us), Vec::new()));
            summarize(process, cpu, &lateness, refused)
        })
        .collect();
    let shares: Vec<f64> = cpus.iter().map(|c| rate_estimate(c.late, c.wakeups)).collect();
    let uppers: Vec<f64> = cpus.iter().map(|c| rate_upper_95(c.late, c.wakeups)).collect();
    HostFloor {
        duration_s,
        period_us: period_ns as f64 / 1e3,
        deadline_us,
        expected_miss_rate: combined_rate(&shares),
        expected_miss_rate_upper_95: combined_rate(&uppers),
        cpus,
        bench_over_floor: None,
        too_short: None,
    }
}

impl HostFloor {
    /// The floor of a loop with nothing measured (the report's skeleton, for `--expect`).
    pub fn empty(config: &Config, can: bool, duration_s: f64) -> HostFloor {
        let cpus = loop_threads(config, can)
            .into_iter()
            .map(|(process, request)| {
                summarize(process, request.cpu, &Lateness::new(config.run.deadline_us), Vec::new())
            })
            .collect();
        HostFloor {
            duration_s,
            period_us: config.mpc.dt_s * 1e6,
            deadline_us: config.run.deadline_us,
            cpus,
            expected_miss_rate: 0.0,
            expected_miss_rate_upper_95: 0.0,
            bench_over_floor: Some(0.0),
            too_short: None,
        }
    }

    /// Sets `bench_over_floor` from the loop's misses, where the floor's wake-ups are enough to
    /// tell the loop's rate (or 1e-3, the smallest compared) from none; else says how long to
    /// measure.
    pub fn compare(&mut self, misses: u64, samples: u64) {
        let loop_rate = if samples == 0 { 0.0 } else { misses as f64 / samples as f64 };
        let needed = (3.0 / loop_rate.max(SMALLEST_COMPARED_RATE)).ceil() as u64;
        let fewest = self.cpus.iter().map(|c| c.wakeups).min().unwrap_or(0);
        if fewest < needed {
            let seconds = (needed as f64 * self.period_us * 1e-6).ceil();
            self.bench_over_floor = None;
            self.too_short = Some(format!(
                "floor too short: {fewest} wake-ups per CPU tell a miss rate down to {:.1e}, and the loop's {loop_rate:.1e} \
                 needs {needed}: measure {seconds} s",
                3.0 / fewest.max(1) as f64
            ));
        } else {
            self.too_short = None;
            self.bench_over_floor = Some(rate_estimate(misses, samples) / self.expected_miss_rate);
        }
    }

    /// The report's line, under the deadline's.
    pub fn line(&self) -> String {
        let cpus: Vec<String> = self
            .cpus
            .iter()
            .map(|c| {
                format!(
                    "{} (CPU {}) {} late of {}, p99 {:.1} µs, max {:.1} µs",
                    c.name,
                    c.cpu.map_or("any".into(), |cpu| cpu.to_string()),
                    c.late,
                    c.wakeups,
                    c.p99_us,
                    c.max_us
                )
            })
            .collect();
        let over = match (&self.too_short, self.bench_over_floor) {
            (Some(why), _) => format!("— ({why})"),
            (None, Some(r)) => format!("{r:.2}"),
            (None, None) => "—".into(),
        };
        format!(
            "host floor over {:.1} s: {}; expected miss rate from the host alone {:.2e} (95 % bound {:.2e}), bench over floor {over}",
            self.duration_s,
            cpus.join("; "),
            self.expected_miss_rate,
            self.expected_miss_rate_upper_95,
        )
    }
}

/// One bare timer thread with the loop process's knobs: its wake-ups' lateness and the knobs
/// refused.
fn timer_thread(
    request: &RtRequest,
    start_ns: u64,
    period_ns: u64,
    wakeups: usize,
    deadline_us: f64,
) -> (Lateness, Vec<String>) {
    // Per-thread knobs only (timer slack, pinning, SCHED_FIFO: what a process keeps across exec,
    // and what applies to the calling thread); memory locking is the process's, hil-bench's own.
    hil_core::rt::apply_inheritable(request);
    // SAFETY: gettid has no preconditions.
    let mut refused = hil_core::rt::inherited_knobs_of(unsafe { libc::gettid() }, request);
    // The loop's keep_cpu_awake, stopped when the measurement ends; as the loop's processes, none
    // when SCHED_FIFO was refused (hil_core::rt::apply).
    let fifo_refused = refused.iter().any(|r| r.starts_with("SCHED_FIFO"));
    if request.keep_cpu_awake && fifo_refused {
        refused.push(hil_core::rt::SPINNER_WITHOUT_FIFO.into());
    }
    let spinner = match (request.keep_cpu_awake && !fifo_refused).then(|| Spinner::start(request.cpu)) {
        Some(Err(e)) => {
            refused.push(format!("keep_cpu_awake: {e}"));
            None
        }
        started => started.and_then(Result::ok),
    };
    let mut lateness = Lateness::new(deadline_us);
    for k in 0..wakeups as u64 {
        // Ctrl-C ends the measurement within a period: the floor is then of the wake-ups so far.
        if crate::interrupt::requested() {
            break;
        }
        let due_ns = start_ns + k * period_ns;
        sleep_until_ns(due_ns);
        lateness.record(now_ns().saturating_sub(due_ns));
    }
    drop(spinner);
    (lateness, refused)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn late_share_and_percentiles_of_synthetic_wakeups() {
        // 1000 wake-ups: 990 at 10 µs, 7 at 400 µs, 3 at 800 µs; deadline 500 µs.
        let of = |samples: &[u64], deadline_us: f64| {
            let mut lateness = Lateness::new(deadline_us);
            samples.iter().for_each(|&ns| lateness.record(ns));
            lateness
        };
        let mut samples = vec![10_000u64; 990];
        samples.extend([400_000; 7]);
        samples.extend([800_000; 3]);
        let c = summarize("plant-proc", Some(0), &of(&samples, 500.0), Vec::new());
        assert_eq!((c.wakeups, c.late), (1000, 3));
        assert!((c.late_share - 0.003).abs() < 1e-15);
        // Percentiles to the histogram's 3 significant digits; the largest exact.
        let close = |got: f64, want: f64| (got - want).abs() <= want * 1e-3;
        assert!(close(c.p50_us, 10.0) && close(c.p99_us, 10.0) && close(c.p999_us, 800.0), "{c:?}");
        assert_eq!(c.max_us, 800.0);
        let c = summarize("x", None, &of(&[5_000, 1_000, 3_000, 2_000], 2.5), Vec::new());
        assert!(close(c.p50_us, 2.0) && c.max_us == 5.0 && c.late == 2, "{c:?}");
    }

    #[test]
    fn the_combined_rate_is_the_brute_force_count_over_every_pairing() {
        // Two processes' late flags over their samples; with independent processes a sample of
        // the loop misses when either is late: count that over every pairing of their samples.
        let a = [true, false, false, false, true, false, false, false, false, false];
        let b = [false, false, true, false, false, false, false];
        let c = [false, true, false];
        let share = |v: &[bool]| v.iter().filter(|&&x| x).count() as f64 / v.len() as f64;
        let mut missed = 0;
        let mut total = 0;
        for &x in &a {
            for &y in &b {
                for &z in &c {
                    missed += usize::from(x || y || z);
                    total += 1;
                }
            }
        }
        let brute = missed as f64 / total as f64;
        let formula = combined_rate(&[share(&a), share(&b), share(&c)]);
        assert!((brute - formula).abs() < 1e-12, "{brute} vs {formula}");
        assert_eq!(combined_rate(&[]), 0.0);
        assert_eq!(rate_estimate(0, 998), 1.0 / 1000.0);
    }

    #[test]
    fn the_wilson_bound_matches_its_known_values() {
        // 0 of n: z^2 / (n + z^2); 5 of 100: the textbook interval [0.0215, 0.1118].
        assert!((rate_upper_95(0, 20) - 3.8416 / 23.8416).abs() < 1e-12);
        assert!((rate_upper_95(0, 3000) - 3.8416 / 3003.8416).abs() < 1e-12);
        assert!((rate_upper_95(5, 100) - 0.1118).abs() < 5e-5, "{}", rate_upper_95(5, 100));
        assert_eq!(rate_upper_95(0, 0), 1.0);
    }
}
