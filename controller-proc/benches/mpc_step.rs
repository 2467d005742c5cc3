//! MPC step cost, by path: the unconstrained fast path, and the active-set method and Clarabel
//! side by side on the same steps where constraints bind. States come from closed-loop runs;
//! each iteration restores the step's memory first.

use controller_proc::{Mpc, SolvePath};
use divan::{Bencher, black_box};
use hil_core::{Config, QpSolver};
use plant_proc::Plant;

fn main() {
    divan::main();
    tails();
}

/// Divan gives medians and extremes; the targets are on p50 and p99 too: each binding case's
/// steps replayed round-robin 20 000 times per solver, each step timed on its own.
fn tails() {
    let cases: [(&str, &[&str]); 3] = [
        ("binding_drop", &["mpc.output_constraints=drop", "plant.x0=[0.0, 0.0, 0.6, 0.0]"]),
        ("binding_force_limit", &["mpc.u_max_n=50", "plant.x0=[0.0, 0.0, 0.6, 0.0]"]),
        ("binding_soft", &["mpc.output_constraints=soft", "plant.x0=[0.0, 0.0, 0.6, 0.0]"]),
    ];
    println!("\nper-step solve time, µs (20 000 steps each, round-robin over the case's binding steps):");
    for (name, sets) in cases {
        let (config, steps) = steps_taking(sets, SolvePath::ActiveSet);
        for solver in [QpSolver::ActiveSet, QpSolver::Clarabel] {
            let mut mpc = Mpc::new(&config.plant, &config.mpc).unwrap();
            mpc.set_qp_solver(solver);
            let mut us: Vec<f64> = (0..20_000)
                .map(|i| {
                    let (prev, prev_u, state) = steps[i % steps.len()];
                    mpc.set_memory(prev, prev_u);
                    let t0 = std::time::Instant::now();
                    black_box(mpc.step(black_box(&state)).unwrap());
                    t0.elapsed().as_secs_f64() * 1e6
                })
                .collect();
            us.sort_by(f64::total_cmp);
            let q = |q: f64| us[((q * us.len() as f64) as usize).min(us.len() - 1)];
            println!(
                "  {name:<20} {:<10} {} steps: p50 {:.2}  p90 {:.2}  p99 {:.2}  max {:.2}",
                format!("{solver:?}"),
                steps.len(),
                q(0.5),
                q(0.9),
                q(0.99),
                us[us.len() - 1]
            );
        }
    }
}

/// One step to replay: (previous state, previous force N, state).
type Step = ([f64; 4], f64, [f64; 4]);

/// Every step of a closed-loop run that took `path`.
fn steps_taking(sets: &[&str], path: SolvePath) -> (Config, Vec<Step>) {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let config = Config::load(None, &sets).unwrap();
    let mut plant = Plant::new(&config.plant);
    let mut mpc = Mpc::new(&config.plant, &config.mpc).unwrap();
    let (mut prev, mut prev_u) = (plant.state(), 0.0);
    let mut found = Vec::new();
    for _ in 0..config.samples() {
        let state = plant.state();
        let step = mpc.step(&state).unwrap();
        if step.path == path {
            found.push((prev, prev_u, state));
        }
        (prev, prev_u) = (state, step.force_n);
        plant.step(step.force_n, config.mpc.dt_s);
    }
    assert!(!found.is_empty(), "no {path:?} steps in {sets:?}");
    (config, found)
}

fn bench_steps(bencher: Bencher, sets: &[&str], path: SolvePath, fast_path: bool, solver: QpSolver) {
    let (config, steps) = steps_taking(sets, path);
    let mut mpc = Mpc::new(&config.plant, &config.mpc).unwrap();
    mpc.set_fast_path(fast_path);
    mpc.set_qp_solver(solver);
    let mut i = 0;
    bencher.bench_local(|| {
        let (prev, prev_u, state) = steps[i % steps.len()];
        i += 1;
        mpc.set_memory(prev, prev_u);
        black_box(mpc.step(black_box(&state)).unwrap())
    });
}

/// The default configuration's steps, all on the fast path.
#[divan::bench]
fn fast_path_default(bencher: Bencher) {
    bench_steps(bencher, &[], SolvePath::Unconstrained, true, QpSolver::ActiveSet);
}

/// The same states with the fast path off: what each solver costs when no constraint binds.
#[divan::bench(args = ["active-set", "clarabel"])]
fn solver_default_states(bencher: Bencher, solver: &str) {
    bench_steps(bencher, &[], SolvePath::Unconstrained, false, solver_of(solver));
}

/// Policy "drop" from 0.6 rad: steps where the output constraints bind.
#[divan::bench(args = ["active-set", "clarabel"])]
fn binding_drop(bencher: Bencher, solver: &str) {
    let sets = ["mpc.output_constraints=drop", "plant.x0=[0.0, 0.0, 0.6, 0.0]"];
    bench_steps(bencher, &sets, SolvePath::ActiveSet, true, solver_of(solver));
}

/// u_max = 50 N from 0.6 rad: steps where the force limit binds (and the loop catches it).
#[divan::bench(args = ["active-set", "clarabel"])]
fn binding_force_limit(bencher: Bencher, solver: &str) {
    bench_steps(
        bencher,
        &["mpc.u_max_n=50", "plant.x0=[0.0, 0.0, 0.6, 0.0]"],
        SolvePath::ActiveSet,
        true,
        solver_of(solver),
    );
}

/// Policy "soft" from 0.6 rad: the slack formulation.
#[divan::bench(args = ["active-set", "clarabel"])]
fn binding_soft(bencher: Bencher, solver: &str) {
    let sets = ["mpc.output_constraints=soft", "plant.x0=[0.0, 0.0, 0.6, 0.0]"];
    bench_steps(bencher, &sets, SolvePath::ActiveSet, true, solver_of(solver));
}

fn solver_of(name: &str) -> QpSolver {
    match name {
        "active-set" => QpSolver::ActiveSet,
        _ => QpSolver::Clarabel,
    }
}
