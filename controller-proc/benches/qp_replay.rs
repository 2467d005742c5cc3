//! The MPC's cost on the loop's own sequence of QPs: each case's recorded trajectory
//! (`benches/loop-qps/`, from `hil-bench sim`) is fed state by state to a fresh controller, as the
//! loop feeds it, with the loop's memory of the sample before (its state and force), so that every
//! step solves the QP the loop solved, warm-started from the step before. Warm: the steps one after the other; cold: a pass over 4 MiB between two steps, as the
//! plant's integration and the messaging run through the caches between two samples of the loop.
//! Beside them, today's repeated-QP figure (one binding step re-solved from its own memory,
//! round-robin), which measures a problem the loop never has.
//!
//! `cargo bench -p controller-proc --bench qp_replay [-- ROUNDS]` (ROUNDS: passes over each
//! case, 20 by default).

use controller_proc::{Mpc, SolvePath};
use hil_core::Config;
use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

/// A case: its file under `benches/loop-qps/`, the configuration file it ran with (from the
/// workspace's root) and its `--set`s.
struct Case {
    file: &'static str,
    config: Option<&'static str>,
    sets: &'static [&'static str],
}

const CASES: [Case; 4] = [
    Case { file: "force_limit.csv", config: None, sets: &["mpc.u_max_n=10", "plant.x0=[0, 0, 0.3, 0]"] },
    Case {
        file: "outputs_drop.csv",
        config: None,
        sets: &["mpc.output_constraints=\"drop\"", "plant.x0=[0, 0, 0.6, 0]"],
    },
    Case {
        file: "soft.csv",
        config: None,
        sets: &["mpc.output_constraints=\"soft\"", "mpc.u_max_n=50", "plant.x0=[0, 0, 0.6, 0]"],
    },
    Case { file: "1khz_force_limit.csv", config: Some("configs/1khz.toml"), sets: &["mpc.u_max_n=11"] },
];

/// The bytes swept between two steps of a cold replay: past the 1 MiB L2 of this kind of host.
const SWEEP_BYTES: usize = 4 << 20;

fn main() {
    let rounds: usize = std::env::args().skip(1).find_map(|a| a.parse().ok()).unwrap_or(20);
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut sweep = vec![0u8; SWEEP_BYTES];
    println!("the loop's own QPs, replayed in order ({rounds} passes each); per-step solve time, µs:");
    for case in &CASES {
        let sets: Vec<String> = case.sets.iter().map(|s| s.to_string()).collect();
        let config_file = case.config.map(|c| root.join("..").join(c));
        let config = Config::load(config_file.as_deref(), &sets).expect("the case's configuration loads");
        let (states, forces) = read_trajectory(&root.join("benches/loop-qps").join(case.file));
        let mut mpc = Mpc::new(&config.plant, &config.mpc).expect("the case's MPC builds");
        let (paths, iterations) = check_replay(&mut mpc, &states, &forces, case.file);
        let constrained = paths.iter().filter(|p| **p != SolvePath::Unconstrained).count();
        let added_dropped: Vec<u32> =
            paths.iter().zip(&iterations).filter(|(p, _)| **p != SolvePath::Unconstrained).map(|(_, i)| *i).collect();
        println!(
            "  {} ({} steps, {constrained} constrained; rows added or dropped per constrained step: mean {:.1}, max {}):",
            case.file,
            states.len(),
            added_dropped.iter().sum::<u32>() as f64 / added_dropped.len().max(1) as f64,
            added_dropped.iter().max().unwrap_or(&0)
        );
        for cold in [false, true] {
            let mut fast = Vec::with_capacity(rounds * states.len());
            let mut solved = Vec::with_capacity(rounds * constrained);
            for _ in 0..rounds {
                mpc.reset();
                for (k, state) in states.iter().enumerate() {
                    if k > 0 {
                        // The loop's memory of sample k - 1, so that each QP is the loop's own
                        // whatever this solver's rounding (the warm start stays the solver's).
                        mpc.set_memory(states[k - 1], forces[k - 1]);
                    }
                    if cold {
                        sweep_caches(&mut sweep);
                    }
                    let t0 = Instant::now();
                    let step = black_box(mpc.step(black_box(state)).unwrap());
                    let us = t0.elapsed().as_secs_f64() * 1e6;
                    match step.path {
                        SolvePath::Unconstrained => fast.push(us),
                        _ => solved.push(us),
                    }
                }
            }
            let which = if cold { "cold" } else { "warm" };
            print_quantiles(&format!("replay, {which}, constrained"), &mut solved);
            print_quantiles(&format!("replay, {which}, fast path"), &mut fast);
        }
        let mut repeated = repeated_figure(&mut mpc, &states, &forces, &paths, rounds);
        print_quantiles("repeated (one QP again)", &mut repeated);
    }
}

/// The states and forces of a `sim --csv` file.
fn read_trajectory(path: &Path) -> (Vec<[f64; 4]>, Vec<f64>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t,y,y_dot,theta,theta_dot,u"), "{} is a sim --csv file", path.display());
    lines
        .map(|line| {
            let v: Vec<f64> = line.split(',').map(|f| f.parse().expect("a number")).collect();
            ([v[1], v[2], v[3], v[4]], v[5])
        })
        .unzip()
}

/// How far a replayed force may be from the recorded one, N per N (and 1e-6 N near zero): the
/// tolerance the tests give the solver's answers. Each step starts from the loop's own memory
/// (the recorded previous state and force), so a solver that changed its order of operations
/// since the recording differs by its rounding alone, not by a drift; a changed QP differs by
/// more.
const FORCE_TOLERANCE: f64 = 1e-6;

/// Replays once and checks that every force is the recorded one (to [`FORCE_TOLERANCE`]): the
/// replay is the loop's own sequence of QPs. Returns each step's path and iterations; prints the largest
/// difference.
fn check_replay(mpc: &mut Mpc, states: &[[f64; 4]], forces: &[f64], file: &str) -> (Vec<SolvePath>, Vec<u32>) {
    mpc.reset();
    let mut largest = 0.0f64;
    let replayed = states
        .iter()
        .zip(forces)
        .enumerate()
        .map(|(k, (state, &recorded))| {
            if k > 0 {
                mpc.set_memory(states[k - 1], forces[k - 1]);
            }
            let step = mpc.step(state).unwrap();
            assert!(
                (step.force_n - recorded).abs() <= FORCE_TOLERANCE * (1.0 + recorded.abs()),
                "{file}, sample {k}: the controller computes {} N where the loop recorded {recorded} N; \
                 the recording is not this controller's (regenerate it: benches/loop-qps/README.md)",
                step.force_n
            );
            largest = largest.max((step.force_n - recorded).abs());
            (step.path, step.iterations)
        })
        .unzip();
    println!("  {file}: replayed forces within {largest:.1e} N of the recorded ones");
    replayed
}

/// Today's figure: each constrained step re-solved from its own memory, round-robin, as many
/// solves as the replay made.
fn repeated_figure(mpc: &mut Mpc, states: &[[f64; 4]], forces: &[f64], paths: &[SolvePath], rounds: usize) -> Vec<f64> {
    let steps: Vec<([f64; 4], f64, [f64; 4])> = (1..states.len())
        .filter(|&k| paths[k] != SolvePath::Unconstrained)
        .map(|k| (states[k - 1], forces[k - 1], states[k]))
        .collect();
    let mut us = Vec::with_capacity(rounds * steps.len());
    for _ in 0..rounds {
        for &(prev, prev_u, state) in &steps {
            mpc.set_memory(prev, prev_u);
            let t0 = Instant::now();
            black_box(mpc.step(black_box(&state)).unwrap());
            us.push(t0.elapsed().as_secs_f64() * 1e6);
        }
    }
    us
}

/// Writes every cache line of `buffer`, evicting the controller's data from L1 and L2.
fn sweep_caches(buffer: &mut [u8]) {
    for line in buffer.chunks_mut(64) {
        line[0] = line[0].wrapping_add(1);
    }
    black_box(&buffer[0]);
}

fn print_quantiles(what: &str, us: &mut [f64]) {
    if us.is_empty() {
        println!("    {what:<32} (no step)");
        return;
    }
    us.sort_by(f64::total_cmp);
    let q = |q: f64| us[((q * us.len() as f64) as usize).min(us.len() - 1)];
    println!(
        "    {what:<32} p50 {:>6.2}  p90 {:>6.2}  p99 {:>6.2}  max {:>7.2}  (n {})",
        q(0.5),
        q(0.9),
        q(0.99),
        us[us.len() - 1],
        us.len()
    );
}
