//! The active-set QP path against Clarabel: on every step of every `reproduce` case (both models)
//! and of the region-of-attraction sweep, under each output-constraint policy, a KKT residual at
//! rounding level, an objective never above Clarabel's, and the fast path's ΔU to 1e-6 N where no
//! constraint binds (ΔU against Clarabel's is printed: along the flat directions of these
//! ill-conditioned Hessians Clarabel's answer, stopped at a relative gap of 1e-8, is off by N); the same verdicts and region of attraction from `reproduce`
//! with either solver; infeasible and degenerate QPs solved right or handed to Clarabel.

use bench::reproduce::cases::{GROUPS, config_for};
use bench::reproduce::roa::roa_angles;
use controller_proc::{ACTIVE_SET_KKT_TOLERANCE, Mpc, QpView, SolvePath};
use hil_core::{Config, ControllerKind, PlantModel, QpSolver};
use hil_tests::{hil_bench, scratch};
use plant_proc::Plant;

/// What one closed loop's cross-check found.
#[derive(Default, Debug)]
struct Checked {
    steps: usize,
    /// Steps the active-set method answered (the rest fell back to Clarabel).
    active_set: usize,
    /// Steps where it iterated: a constraint was added.
    binding: usize,
    worst_du_n: f64,
    /// Against Clarabel's answer as it stopped, and what its suboptimality allows.
    worst_raw_du_n: f64,
    /// Against the fast path's unconstrained minimizer, where no constraint binds.
    worst_fast_du_n: f64,
    fast_compared: usize,
    /// Steps where Clarabel failed (nothing compared).
    clarabel_failed: usize,
    worst_kkt: f64,
}

/// The objective ½ z'Pz + q'z of `qp` at `z`, its size (1 plus the sum of its terms' absolute
/// values: the scale rounding works at), and the largest row violation max(Az - b).
fn objective_and_violation(qp: &QpView, z: &[f64]) -> (f64, f64, f64) {
    let l = qp.layout;
    let n = l.n_vars;
    let (mut f, mut size) = (0.0, 1.0);
    for i in 0..n {
        f += qp.q[i] * z[i];
        size += (qp.q[i] * z[i]).abs();
        for j in 0..n {
            f += 0.5 * z[i] * l.p[i * n + j] * z[j];
            size += (0.5 * z[i] * l.p[i * n + j] * z[j]).abs();
        }
    }
    let violation = (0..qp.enforced_rows).map(|r| l.row_dot(r, z) - qp.b[r]).fold(f64::NEG_INFINITY, f64::max);
    (f, size, violation)
}

/// The loop of `config` driven by the active-set MPC, every step's QP solved by it and by a
/// Clarabel MPC holding the same memory; ΔU (every entry, N) compared with Clarabel's polished
/// answer, KKT checked.
fn cross_check(config: &Config) -> Checked {
    let mut active = Mpc::new(&config.plant, &config.mpc).unwrap();
    let mut clarabel = Mpc::new(&config.plant, &config.mpc).unwrap();
    let mut fast = Mpc::new(&config.plant, &config.mpc).unwrap();
    active.set_fast_path(false);
    active.set_qp_solver(QpSolver::ActiveSet);
    clarabel.set_fast_path(false);
    clarabel.set_qp_solver(QpSolver::Clarabel);
    let mut plant = Plant::new(&config.plant);
    let nc = config.mpc.nc;
    let p = active.last_qp().layout.p.clone();
    let n = active.last_qp().layout.n_vars;
    let mu = nalgebra::DMatrix::from_row_slice(n, n, &p).symmetric_eigenvalues().min();
    let mut checked = Checked::default();
    for _ in 0..config.samples() {
        let state = plant.state();
        let a = active.step(&state).unwrap();
        let c = clarabel.step(&state).unwrap();
        assert_ne!(a.path, SolvePath::Failed, "the active-set MPC failed at {state:?}");
        // Clarabel fails on some states of a pendulum that has fallen and spins; there is nothing
        // to compare with then.
        let compare = c.path == SolvePath::Clarabel;
        checked.clarabel_failed += usize::from(!compare);
        if compare {
            assert_eq!(a.outputs_dropped, c.outputs_dropped, "both dropped the outputs, or neither, at {state:?}");
        }
        let f = fast.step(&state).unwrap();
        // The controller's own KKT check (a zero dual's terms left out, A z by columns) is the
        // reference's to the bit, on every solver's answer; and A z by columns is row_dot's.
        for mpc in [&mut active, &mut clarabel, &mut fast] {
            let reference = mpc.last_qp().kkt_residual();
            assert_eq!(mpc.kkt_residual(), reference, "the fast KKT residual differs at {state:?}");
            let qp = mpc.last_qp();
            let mut az = vec![0.0; qp.layout.n_rows];
            qp.layout.rows_dot(qp.z, &mut az);
            for (r, az) in az.iter().enumerate() {
                assert_eq!(az.to_bits(), qp.layout.row_dot(r, qp.z).to_bits(), "row {r} of A z at {state:?}");
            }
        }
        let (qa, qc) = (active.last_qp(), clarabel.last_qp());
        // The active-set answer is never worse than Clarabel's, and no farther from it than
        // Clarabel's own suboptimality allows: for a feasible z, ½ μ |z - z*|^2 <= f(z) - f(z*),
        // μ the least eigenvalue of P.
        let (f_a, size_a, v_a) = if compare { objective_and_violation(&qa, qa.z) } else { (0.0, 0.0, 0.0) };
        let (f_c, size_c, v_c) = if compare { objective_and_violation(&qc, qc.z) } else { (0.0, 0.0, 0.0) };
        // Rounding and Clarabel's infeasibility (up to 1e-6 of b) move the objective by this much.
        let scale = size_a + size_c + 10.0;
        let b_scale = 1.0 + qa.b.iter().fold(0.0f64, |m, b| m.max(b.abs()));
        assert!(v_a <= 1e-9 * b_scale && v_c <= 1e-6 * b_scale, "violations {v_a:e} {v_c:e} at {state:?}");
        assert!(f_a <= f_c + 1e-8 * scale, "the active-set objective {f_a} is above Clarabel's {f_c} at {state:?}");
        let allowed = (2.0 * (f_c - f_a + 1e-8 * scale).max(0.0) / mu).sqrt() + 1e-6;
        for i in 0..nc {
            let d = (qa.z[i] - qc.z[i]).abs();
            checked.worst_raw_du_n = checked.worst_raw_du_n.max(d);
            checked.worst_du_n = checked.worst_du_n.max(d - allowed);
        }
        if f.path == SolvePath::Unconstrained && !a.outputs_dropped {
            assert_eq!(a.iterations, 0, "the active-set method added a row where none binds, at {state:?}");
            let z_fast = fast.last_qp().z;
            for (a, f) in qa.z[..nc].iter().zip(&z_fast[..nc]) {
                checked.worst_fast_du_n = checked.worst_fast_du_n.max((a - f).abs());
            }
            checked.fast_compared += 1;
        }
        let kkt = qa.kkt_residual();
        checked.worst_kkt = checked.worst_kkt.max(kkt);
        checked.steps += 1;
        if a.path == SolvePath::ActiveSet {
            checked.active_set += 1;
            checked.binding += usize::from(a.iterations > 0);
            assert!(kkt <= ACTIVE_SET_KKT_TOLERANCE, "KKT residual {kkt:e} at {state:?}");
        }
        // The same history for both: the active-set controller's force.
        clarabel.set_memory(state, a.force_n);
        fast.set_memory(state, a.force_n);
        plant.step(a.force_n, config.mpc.dt_s);
    }
    checked
}

#[test]
fn every_reproduce_case_and_the_roa_sweep_solve_as_clarabel_under_each_policy() {
    let base = Config::default();
    let mut configs: Vec<(String, Config)> = Vec::new();
    for model in [PlantModel::Lagrange, PlantModel::Paper] {
        for policy in ["drop", "soft", "off"] {
            let policy_set = format!("mpc.output_constraints={policy}");
            for group in GROUPS {
                for case in group.cases {
                    let sets: Vec<&str> = case.sets.iter().copied().chain([policy_set.as_str()]).collect();
                    let config = config_for(&base, model, &sets).unwrap();
                    if config.controller.kind == ControllerKind::Mpc {
                        configs.push((format!("{model:?} {policy} {} {}", group.slug, case.slug), config));
                    }
                }
            }
            for angle in roa_angles(true) {
                let x0 = format!("plant.x0=[0.0, 0.0, {angle}, 0.0]");
                configs.push((
                    format!("{model:?} {policy} roa {angle}"),
                    config_for(&base, model, &[&policy_set, &x0]).unwrap(),
                ));
            }
        }
    }
    let (mut steps, mut active_set, mut binding, mut worst_du, mut worst_raw, mut worst_kkt) =
        (0, 0, 0, f64::NEG_INFINITY, 0.0f64, 0.0f64);
    let (mut fast_compared, mut worst_fast, mut clarabel_failed) = (0, 0.0f64, 0);
    for (name, config) in &configs {
        let c = cross_check(config);
        if c.worst_raw_du_n > 1e-3 {
            eprintln!(
                "{name}: ΔU up to {:.2e} N from Clarabel's ({:.2e} N beyond the bound its suboptimality gives)",
                c.worst_raw_du_n,
                c.worst_du_n.max(0.0)
            );
        }
        assert!(c.worst_fast_du_n <= 1e-6, "{name}: ΔU differs from the fast path's by {:e} N", c.worst_fast_du_n);
        (fast_compared, worst_fast) = (fast_compared + c.fast_compared, worst_fast.max(c.worst_fast_du_n));
        clarabel_failed += c.clarabel_failed;
        (steps, active_set, binding) = (steps + c.steps, active_set + c.active_set, binding + c.binding);
        (worst_du, worst_kkt) = (worst_du.max(c.worst_du_n), worst_kkt.max(c.worst_kkt));
        worst_raw = worst_raw.max(c.worst_raw_du_n);
    }
    eprintln!(
        "{} loops, {steps} steps: active-set answered {active_set} ({binding} with a constraint binding), \
         worst |ΔU - Clarabel's| {worst_raw:e} N (its suboptimality's bound minus that: {:e} N), \
         worst |ΔU - the fast path's| {worst_fast:e} N over {fast_compared} steps, worst KKT residual {worst_kkt:e}; \
         Clarabel failed on {clarabel_failed} steps",
        configs.len(),
        -worst_du
    );
    assert!(fast_compared > 1000, "the fast path was compared on {fast_compared} steps");
    assert!(binding > 1000, "the cases bind constraints: {binding} steps did");
    // The rest fell back to Clarabel: answers whose KKT residual was above 1e-8 (rounding in the
    // most ill-conditioned horizons), counted, never used.
    assert!(active_set * 100 >= steps * 95, "the active-set method answered {active_set} of {steps} steps");
}

/// `reproduce --quick`'s verdicts and its region of attraction, by solver.
fn verdicts(solver: &str) -> Vec<String> {
    let dir = scratch(&format!("active-set-reproduce-{solver}"));
    let out = dir.join("out");
    let set = format!("mpc.qp_solver={solver}");
    let run = hil_bench(&["reproduce", "--quick", "--model", "both", "--set", &set, "--out", out.to_str().unwrap()]);
    assert!(run.status.success());
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    let roa = report.split("## Region of attraction").nth(1).unwrap().split("## ").next().unwrap();
    let mut lines: Vec<String> =
        roa.lines().filter(|l| l.starts_with("| lagrange") || l.starts_with("| paper")).map(str::to_string).collect();
    // Each verdict: the conclusion and whether it holds (its figures are printed to a few digits
    // and may round differently). Conclusion (5) is judged on measured solve times, which this
    // machine's load moves: not a property of the solver's answers.
    for line in report.lines().filter(|l| l.starts_with("- Conclusion") || l.starts_with("- Not the paper's")) {
        if line.contains("computation time") {
            continue;
        }
        lines.push(line.split("**").take(2).collect::<Vec<_>>().join("**"));
    }
    lines
}

#[test]
fn reproduce_gives_the_same_verdicts_and_region_of_attraction_with_either_solver() {
    let (active, clarabel) = (verdicts("active-set"), verdicts("clarabel"));
    assert!(active.len() >= 6 + 8, "{active:?}");
    assert_eq!(active, clarabel);
}

#[test]
fn contradictory_output_limits_drop_the_outputs_and_never_fail() {
    // y_max 1 µm from a cart already 0.1 m out: no ΔU meets the output rows.
    let sets = ["mpc.output_constraints=drop", "mpc.y_max_m=1e-6", "plant.x0=[0.1, 0.0, 0.3, 0.0]", "mpc.u_max_n=50"];
    let config = Config::load(None, &sets.map(String::from)).unwrap();
    let mut mpc = Mpc::new(&config.plant, &config.mpc).unwrap();
    let mut plant = Plant::new(&config.plant);
    let (mut dropped, mut solved) = (0, 0);
    for _ in 0..100 {
        let step = mpc.step(&plant.state()).unwrap();
        assert_ne!(step.path, SolvePath::Failed);
        if step.path == SolvePath::ActiveSet {
            solved += 1;
            assert!(mpc.last_qp().kkt_residual() <= ACTIVE_SET_KKT_TOLERANCE);
        }
        dropped += usize::from(step.outputs_dropped);
        plant.step(step.force_n, config.mpc.dt_s);
    }
    let counts = mpc.counts();
    eprintln!("{counts:?}");
    assert!(dropped > 0 && counts.outputs_dropped as usize == dropped, "{counts:?}");
    assert_eq!(
        solved as u64 + counts.clarabel,
        100 - counts.unconstrained,
        "every constrained step answered: {counts:?}"
    );
    assert_eq!(
        counts.active_set_fallbacks, counts.clarabel,
        "Clarabel answered only where the active-set method fell back"
    );
}
