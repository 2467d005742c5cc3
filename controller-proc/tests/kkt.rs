//! Every QP answer is optimal: the KKT conditions of the QP the controller built (checked with
//! its matrices by `QpView::kkt_residual`), for both solvers, and the fast path agrees with
//! Clarabel.

use controller_proc::{Mpc, SolvePath};
use hil_core::{Config, OutputConstraints, QpSolver};
use plant_proc::Plant;

fn closed_loop_check(policy: OutputConstraints, solver: QpSolver, theta0: f64, model: &str) -> (usize, f64) {
    let config = Config::load(
        None,
        &[format!("mpc.output_constraints={policy:?}").to_lowercase(), format!("plant.model={model}")],
    )
    .unwrap();
    let mut plant = Plant::with_state(&config.plant, [0.0, 0.0, theta0, 0.0]);
    let mut mpc = Mpc::new(&config.plant, &config.mpc).unwrap();
    mpc.set_fast_path(false);
    mpc.set_qp_solver(solver);
    // Clarabel stops at its own tolerances; the active-set answer is exact to rounding.
    let tolerance = if solver == QpSolver::ActiveSet { 1e-8 } else { 1e-6 };
    let mut worst = 0.0f64;
    let mut solved = 0;
    for _ in 0..100 {
        let step = mpc.step(&plant.state()).unwrap();
        assert_ne!(step.path, SolvePath::Failed, "a solve failed at state {:?}", plant.state());
        let r = mpc.last_qp().kkt_residual();
        assert!(r <= tolerance, "KKT residual {r:e} at state {:?} ({policy:?}, {solver:?})", plant.state());
        worst = worst.max(r);
        solved += 1;
        plant.step(step.force_n, config.mpc.dt_s);
        if plant.state()[2].abs() > 3.0 {
            break;
        }
    }
    (solved, worst)
}

#[test]
fn every_answer_satisfies_kkt_for_every_policy_and_solver() {
    for solver in [QpSolver::ActiveSet, QpSolver::Clarabel] {
        for policy in [OutputConstraints::Drop, OutputConstraints::Soft, OutputConstraints::Off] {
            for theta0 in [0.2, 0.8] {
                let (n, worst) = closed_loop_check(policy, solver, theta0, "lagrange");
                eprintln!("{solver:?}, {policy:?} from {theta0}: {n} solves, worst KKT residual {worst:e}");
            }
        }
    }
}

#[test]
fn fast_path_answers_equal_clarabels() {
    let config = Config::default();
    let mut plant = Plant::with_state(&config.plant, [0.0, 0.0, 0.2, 0.0]);
    let mut fast = Mpc::new(&config.plant, &config.mpc).unwrap();
    let mut clarabel = Mpc::new(&config.plant, &config.mpc).unwrap();
    clarabel.set_fast_path(false);
    clarabel.set_qp_solver(QpSolver::Clarabel);
    let mut compared = 0;
    for _ in 0..200 {
        let state = plant.state();
        let a = fast.step(&state).unwrap();
        let b = clarabel.step(&state).unwrap();
        assert_eq!(b.path, SolvePath::Clarabel, "with the fast path off, Clarabel answers");
        if a.path == SolvePath::Unconstrained {
            let (za, zb) = (fast.last_qp().z.to_vec(), clarabel.last_qp().z.to_vec());
            for (x, y) in za.iter().zip(&zb) {
                assert!((x - y).abs() <= 1e-6 * (1.0 + x.abs()), "fast {za:?} vs Clarabel {zb:?}");
            }
            compared += 1;
        }
        // Both controllers must see the same history: continue from the fast one's force.
        clarabel.set_memory(state, a.force_n);
        plant.step(a.force_n, config.mpc.dt_s);
    }
    assert!(compared > 150, "the fast path ran only {compared} times");
}
