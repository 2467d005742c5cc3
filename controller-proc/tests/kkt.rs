//! Every QP answer is optimal: the KKT conditions of the QP the controller built, checked from
//! outside with its matrices, and the fast path agrees with Clarabel.

use controller_proc::{Mpc, QpView, SolvePath};
use hil_core::{Config, OutputConstraints};
use plant_proc::Plant;

/// Largest violation of the KKT conditions: stationarity relative to its largest term, primal
/// feasibility relative to |b|, dual sign absolute, complementarity relative to the objective.
fn kkt_residual(qp: &QpView) -> f64 {
    let l = qp.layout;
    let n = l.n_vars;
    let rows = qp.enforced_rows;
    let mut worst = 0.0f64;
    // The duality gap is judged against the objective's size, as Clarabel's own stopping rule
    // does (the QP drops the constant term of the cost, so the objective can be large).
    let mut objective_scale = 1.0;
    for i in 0..n {
        objective_scale += (qp.q[i] * qp.z[i]).abs();
        for j in 0..n {
            objective_scale += 0.5 * (qp.z[i] * l.p[i * n + j] * qp.z[j]).abs();
        }
    }
    // Stationarity: P z + q + A' λ = 0.
    for i in 0..n {
        let mut r = qp.q[i];
        let mut scale = qp.q[i].abs();
        for j in 0..n {
            r += l.p[i * n + j] * qp.z[j];
            scale = scale.max((l.p[i * n + j] * qp.z[j]).abs());
        }
        for k in 0..rows {
            r += l.a[k * n + i] * qp.duals[k];
            scale = scale.max((l.a[k * n + i] * qp.duals[k]).abs());
        }
        worst = worst.max(r.abs() / (1.0 + scale));
    }
    for k in 0..rows {
        let slack = qp.b[k] - l.row_dot(k, qp.z);
        let scale = 1.0 + qp.b[k].abs();
        // Primal feasibility, dual feasibility, complementarity.
        worst = worst.max(-slack / scale);
        worst = worst.max(-qp.duals[k]);
        worst = worst.max((qp.duals[k] * slack).abs() / objective_scale);
    }
    worst
}

fn closed_loop_check(policy: OutputConstraints, theta0: f64, model: &str) -> (usize, f64) {
    let config = Config::load(
        None,
        &[format!("mpc.output_constraints={policy:?}").to_lowercase(), format!("plant.model={model}")],
    )
    .unwrap();
    let mut plant = Plant::with_state(&config.plant, [0.0, 0.0, theta0, 0.0]);
    let mut mpc = Mpc::new(&config.plant, &config.mpc).unwrap();
    mpc.set_fast_path(false);
    let mut worst = 0.0f64;
    let mut solved = 0;
    for _ in 0..100 {
        let step = mpc.step(&plant.state()).unwrap();
        assert_ne!(step.path, SolvePath::Failed, "a solve failed at state {:?}", plant.state());
        let r = kkt_residual(&mpc.last_qp());
        assert!(r < 1e-6, "KKT residual {r:e} at state {:?} ({policy:?})", plant.state());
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
fn clarabel_answers_satisfy_kkt_for_every_policy() {
    for policy in [OutputConstraints::Drop, OutputConstraints::Soft, OutputConstraints::Off] {
        for theta0 in [0.2, 0.8] {
            let (n, worst) = closed_loop_check(policy, theta0, "lagrange");
            eprintln!("{policy:?} from {theta0}: {n} solves, worst KKT residual {worst:e}");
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
