//! `hil-bench host-check`: every combination of the real-time knobs that matter on this host
//! (keep_cpu_awake, SCHED_FIFO where permitted, pinning, and the controller's wait strategy),
//! each measured as a bare timer-thread pair (the host's floor) and as the real loop; a table with
//! the best row marked, a plain word on whether this host can keep the deadline at this rate, and
//! a configuration with the best knobs.

use crate::floor::HostFloor;
use crate::loops::{LoopKind, Mode};
use anyhow::Result;
use hil_core::{Config, WaitStrategy};
use serde::Serialize;

/// One combination of knobs.
#[derive(Serialize, Debug, Clone, Copy, PartialEq)]
pub struct Knobs {
    pub keep_cpu_awake: bool,
    /// SCHED_FIFO priority 50 (0: the normal scheduler).
    pub fifo_priority: usize,
    pub pin_cpus: bool,
    pub wait: WaitStrategy,
}

impl Knobs {
    fn apply(&self, config: &mut Config) {
        config.run.keep_cpu_awake = self.keep_cpu_awake;
        config.run.fifo_priority = self.fifo_priority;
        config.run.pin_cpus = self.pin_cpus;
        config.run.wait = self.wait;
    }

    fn label(&self) -> String {
        format!(
            "awake {}, FIFO {}, pinned {}, wait {}",
            if self.keep_cpu_awake { "on" } else { "off" },
            if self.fifo_priority > 0 { "50" } else { "off" },
            if self.pin_cpus { "yes" } else { "no" },
            match self.wait {
                WaitStrategy::Block => "block",
                WaitStrategy::Spin => "spin",
                WaitStrategy::Predictive => "predictive",
            }
        )
    }
}

/// What one combination measured.
#[derive(Serialize, Debug, Clone)]
pub struct Row {
    pub knobs: Knobs,
    /// The bare timer threads with these knobs (the wait strategy does not apply to them): the
    /// share of samples where either was late, the worst CPU's percentiles.
    pub floor_late_share: f64,
    pub floor_p99_us: f64,
    pub floor_p999_us: f64,
    /// The real loop.
    pub loop_miss_rate: f64,
    pub loop_p99_us: f64,
    pub loop_p999_us: f64,
    /// CPU of plant-proc and controller-proc over their lives, % of one CPU.
    pub cpu_percent: [f64; 2],
    /// Null where the floor was too short to tell the loop's rate.
    pub bench_over_floor: Option<f64>,
    /// The run did not complete (interrupted, a process died).
    pub outcome: String,
}

/// The combinations to try: FIFO only where the system grants it.
pub fn combinations(fifo_permitted: bool) -> Vec<Knobs> {
    let mut out = Vec::new();
    for keep_cpu_awake in [false, true] {
        for fifo_priority in if fifo_permitted { vec![0, 50] } else { vec![0] } {
            for pin_cpus in [true, false] {
                for wait in [WaitStrategy::Block, WaitStrategy::Spin, WaitStrategy::Predictive] {
                    out.push(Knobs { keep_cpu_awake, fifo_priority, pin_cpus, wait });
                }
            }
        }
    }
    out
}

/// Whether this process may use SCHED_FIFO (root, or CAP_SYS_NICE with a real-time limit).
pub fn fifo_permitted() -> bool {
    // SAFETY: reads this process's limit into a valid struct.
    unsafe {
        let mut limit = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
        libc::geteuid() == 0 || (libc::getrlimit(libc::RLIMIT_RTPRIO, &mut limit) == 0 && limit.rlim_cur >= 50)
    }
}

/// The index of the best completed row: the fewest misses, then the least CPU.
pub fn best(rows: &[Row]) -> Option<usize> {
    let key = |r: &Row| (r.loop_miss_rate, r.cpu_percent[0] + r.cpu_percent[1]);
    (0..rows.len())
        .filter(|&i| rows[i].outcome == "completed")
        .min_by(|&a, &b| key(&rows[a]).partial_cmp(&key(&rows[b])).unwrap_or(std::cmp::Ordering::Equal))
}

/// Measures one combination: the floor, then the loop, `duration_s` each.
pub fn measure(base: &Config, knobs: Knobs, duration_s: f64) -> Result<Row> {
    let mut config = base.clone();
    knobs.apply(&mut config);
    config.run.duration_s = duration_s;
    let mut floor: HostFloor = crate::floor::measure(&config, false, duration_s);
    let outcome = if crate::interrupt::requested() {
        crate::run::not_started(&config, Mode::RealTime, LoopKind::Sil, &[], None, "while measuring the host's floor")
    } else {
        crate::run::run(&config, Mode::RealTime, LoopKind::Sil, &[], &[], None, crate::run::Outputs::default())?
    };
    let r = &outcome.report;
    floor.compare(r.deadline.misses, r.head.samples_recorded);
    let hop = |name: &str| r.hops.iter().find(|h| h.name == name);
    let share = |name: &str| r.processes.iter().find(|p| p.name == name).and_then(|p| p.cpu_percent).unwrap_or(0.0);
    let worst = |f: fn(&crate::floor::CpuFloor) -> f64| floor.cpus.iter().map(f).fold(0.0, f64::max);
    Ok(Row {
        knobs,
        floor_late_share: crate::floor::combined_rate(&floor.cpus.iter().map(|c| c.late_share).collect::<Vec<_>>()),
        floor_p99_us: worst(|c| c.p99_us),
        floor_p999_us: worst(|c| c.p999_us),
        loop_miss_rate: r.deadline.rate.unwrap_or(f64::NAN),
        // Every answer's time, late ones included: the tail a deadline has to cover.
        loop_p99_us: hop("loop_sample_to_answer").and_then(|h| h.p99_us).unwrap_or(f64::NAN),
        loop_p999_us: hop("loop_sample_to_answer").and_then(|h| h.p999_us).unwrap_or(f64::NAN),
        cpu_percent: [share("plant-proc"), share("controller-proc")],
        bench_over_floor: floor.bench_over_floor,
        outcome: r.head.outcome.clone(),
    })
}

/// The table, the best row marked; a verdict on the host unless the sweep was `interrupted`
/// (the row it stopped in is marked, and its loop figures are not shown: there are none).
pub fn render(rows: &[Row], config: &Config, interrupted: bool) -> String {
    let mut s = String::from(
        "| knobs | floor: late share | floor p99 / p99.9 (µs) | loop: miss rate | loop p99 / p99.9 (µs) | CPU plant / controller | bench over floor | |\n\
         | --- | --- | --- | --- | --- | --- | --- | --- |\n",
    );
    let best = best(rows);
    for (i, r) in rows.iter().enumerate() {
        let mark = if Some(i) == best {
            "**best**"
        } else if r.outcome != "completed" {
            r.outcome.as_str()
        } else {
            ""
        };
        let looped = if r.outcome == "completed" {
            format!(
                "{:.2e} | {:.1} / {:.1} | {:.0} % / {:.0} % | {}",
                r.loop_miss_rate,
                r.loop_p99_us,
                r.loop_p999_us,
                r.cpu_percent[0],
                r.cpu_percent[1],
                r.bench_over_floor.map_or_else(|| "— (floor too short)".to_string(), |b| format!("{b:.2}"))
            )
        } else {
            "- | - | - | -".into()
        };
        s.push_str(&format!(
            "| {} | {:.2e} | {:.1} / {:.1} | {looped} | {mark} |\n",
            r.knobs.label(),
            r.floor_late_share,
            r.floor_p99_us,
            r.floor_p999_us,
        ));
    }
    if interrupted {
        let done = rows.iter().filter(|r| r.outcome == "completed").count();
        s.push_str(&format!(
            "\nInterrupted by {}: {done} of the {} combinations completed; no verdict on this host.\n",
            crate::interrupt::signal_name().unwrap_or("a signal"),
            crate::host_check::combinations(crate::host_check::fifo_permitted()).len()
        ));
        return s;
    }
    if let Some(b) = best.map(|b| &rows[b]) {
        let (rate_hz, deadline_us) = (1.0 / config.mpc.dt_s, config.run.deadline_us);
        s.push('\n');
        if b.loop_miss_rate == 0.0 {
            s.push_str(&format!(
                "This host kept every {deadline_us} µs deadline at {rate_hz:.0} Hz with the best knobs ({}).\n",
                b.knobs.label()
            ));
        } else {
            s.push_str(&format!(
                "This host cannot keep a {deadline_us} µs deadline at {rate_hz:.0} Hz: even the best knobs ({}) \
                 missed {:.2e} of the samples, where a bare timer thread pair with them was late {:.2e} of the \
                 time. By how much: that pair woke up to {:.1} µs late at p99.9 and the loop took {:.1} µs at \
                 p99.9 once awake, so a deadline of about {:.0} µs is what this host holds 999 times in 1000 at \
                 this rate.\n",
                b.knobs.label(),
                b.loop_miss_rate,
                b.floor_late_share,
                b.floor_p999_us,
                b.loop_p999_us,
                (b.floor_p999_us + b.loop_p999_us).ceil()
            ));
        }
    }
    s
}

/// The configuration of `base` with the best knobs, as TOML.
/// `set_keys`: the keys the configuration's file and sets gave (kept as keys).
pub fn config_with(base: &Config, set_keys: &hil_core::config::SetKeys, knobs: Knobs) -> String {
    let mut config = base.clone();
    knobs.apply(&mut config);
    config.to_editable_toml_string(set_keys)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_combination_once_and_fifo_only_where_permitted() {
        let all = combinations(true);
        assert_eq!(all.len(), 24);
        for (i, a) in all.iter().enumerate() {
            assert!(all[i + 1..].iter().all(|b| b != a));
        }
        assert_eq!(combinations(false).len(), 12);
        assert!(combinations(false).iter().all(|k| k.fifo_priority == 0));
    }
}
