//! The hot loop allocates nothing after warm-up: a counting global allocator watches the plant
//! step and the MPC step, on the fast path, the active-set path and the Clarabel path, and the
//! LQR's answer.

use controller_proc::{BuiltIn, Controller, Mpc, SolvePath};
use hil_core::Config;
use hil_tests::allocations_in;
use plant_proc::Plant;

#[global_allocator]
static GLOBAL: hil_tests::Counting = hil_tests::Counting;

/// Runs the closed loop twice with one controller; returns, for the second pass, (allocations in
/// plant steps, in MPC steps, steps per path [fast, active-set, Clarabel], steps where the
/// solver iterated). The first pass is the warm-up.
fn count(sets: &[&str], fast_path: bool, x0: [f64; 4]) -> (usize, usize, [usize; 3], usize) {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let config = Config::load(None, &sets).unwrap();
    let mut mpc = Mpc::new(&config.plant, &config.mpc).unwrap();
    mpc.set_fast_path(fast_path);
    let mut result = (0, 0, [0, 0, 0], 0);
    for _pass in 0..2 {
        mpc.reset();
        let mut plant = Plant::with_state(&config.plant, x0);
        result = (0, 0, [0, 0, 0], 0);
        for _ in 0..100 {
            let state = plant.state();
            let (step, n) = allocations_in(|| mpc.step(&state).unwrap());
            result.1 += n;
            let path = match step.path {
                SolvePath::Unconstrained => 0,
                SolvePath::ActiveSet => 1,
                _ => 2,
            };
            result.2[path] += 1;
            result.3 += usize::from(step.iterations > 0);
            let (_, n) = allocations_in(|| plant.step(step.force_n, config.mpc.dt_s));
            result.0 += n;
        }
    }
    result
}

#[test]
fn plant_and_mpc_steps_do_not_allocate() {
    // One test function: the counter is global, and the harness runs tests in parallel threads.
    let (plant, mpc, paths, _) = count(&[], true, [0.0, 0.0, 0.2, 0.0]);
    assert!(paths[0] > 90, "fast path ran only {} times", paths[0]);
    assert_eq!((plant, mpc), (0, 0), "allocations on the fast path (plant, mpc)");

    // Every step through the QP solver, from where the 50 N limit binds.
    for (solver, path) in [("active-set", 1), ("clarabel", 2)] {
        for policy in ["drop", "soft", "off"] {
            let sets = [format!("mpc.output_constraints={policy}"), format!("mpc.qp_solver={solver}")];
            let sets = [sets[0].as_str(), sets[1].as_str(), "mpc.u_max_n=50"];
            let (plant, mpc, paths, iterated) = count(&sets, false, [0.0, 0.0, 0.8, 0.0]);
            assert_eq!(paths[path], 100, "{solver}, {policy}: {paths:?}");
            assert!(iterated > 0, "{solver}, {policy}: no step met a binding constraint");
            assert_eq!((plant, mpc), (0, 0), "allocations on the {solver} path, policy {policy} (plant, mpc)");
        }
    }

    // The LQR through the controller interface, as the process calls it.
    let config = Config::load(None, &["controller.kind=lqr".to_string()]).unwrap();
    let mut lqr = BuiltIn::new(&config, config.controller.kind).unwrap();
    let mut plant = Plant::with_state(&config.plant, [0.0, 0.0, 0.3, 0.0]);
    let mut answers = 0;
    for _ in 0..100 {
        let state = plant.state();
        let (answer, n) = allocations_in(|| lqr.answer(&state).unwrap());
        answers += n;
        plant.step(answer.force_n, config.mpc.dt_s);
    }
    assert_eq!(answers, 0, "allocations in the LQR's answers");
}
