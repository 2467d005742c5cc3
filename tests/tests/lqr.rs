//! The built-in LQR against independent facts: the plant's own Jacobian, the Riccati equation
//! solved by plain iteration, a stable closed loop, and what it does to the pendulum.

use bench::metrics::peak_to_peak;
use bench::sim::simulate;
use controller_proc::Lqr;
use controller_proc::model::{discretize, linearize, linearize_damped};
use hil_core::{Config, ControllerKind};
use hil_tests::{config_with, hil_bench};
use nalgebra::{Matrix4, Vector4};
use plant_proc::PlantParams;

fn lqr(config: &Config) -> Lqr {
    Lqr::new(&config.plant, &config.controller, config.mpc.dt_s, config.mpc.u_max_n).expect("the default LQR builds")
}

#[test]
fn the_damped_linearization_is_the_plants_jacobian_at_the_top() {
    // Central differences of plant-proc's equations of motion, without Coulomb friction (not
    // differentiable at rest) and with the viscous friction engaged.
    let config = config_with(&["plant.mu=0"]);
    let params = PlantParams::from_config(&config.plant);
    let (a, b) = linearize_damped(&config.plant);
    let f = |x: [f64; 4], u: f64| params.derivative_in_mode(&x, u, true).dx;
    let h = 1e-6;
    for j in 0..4 {
        let (mut plus, mut minus) = ([0.0; 4], [0.0; 4]);
        plus[j] = h;
        minus[j] = -h;
        let (fp, fm) = (f(plus, 0.0), f(minus, 0.0));
        for i in 0..4 {
            let numeric = (fp[i] - fm[i]) / (2.0 * h);
            assert!(
                (numeric - a[(i, j)]).abs() <= 1e-6 * (1.0 + a[(i, j)].abs()),
                "A[{i}][{j}]: {numeric} vs {}",
                a[(i, j)]
            );
        }
    }
    let (fp, fm) = (f([0.0; 4], h), f([0.0; 4], -h));
    for i in 0..4 {
        let numeric = (fp[i] - fm[i]) / (2.0 * h);
        assert!((numeric - b[i]).abs() <= 1e-6 * (1.0 + b[i].abs()), "B[{i}]: {numeric} vs {}", b[i]);
    }
    // Without friction it is the paper's Eq. (14) (the MPC's model).
    let frictionless = config_with(&["plant.cart_viscous_ns_per_m=0", "plant.hinge_damping_nms_per_rad=0"]);
    assert_eq!(linearize_damped(&frictionless.plant), linearize(&frictionless.plant));
}

#[test]
fn k_solves_the_discrete_riccati_equation_and_stabilizes_at_20_hz_and_1_khz() {
    for dt in ["0.05", "0.001"] {
        let config = config_with(&[&format!("mpc.dt_s={dt}")]);
        let lqr = lqr(&config);
        assert!(lqr.riccati_residual() <= 1e-9, "dt {dt}: residual {:e}", lqr.riccati_residual());
        let k = Vector4::from(lqr.gain()).transpose();
        let closed = lqr.ad - lqr.bd * k;
        let largest = closed.complex_eigenvalues().iter().map(|e| e.norm()).fold(0.0, f64::max);
        assert!(largest < 1.0, "dt {dt}: closed-loop eigenvalue of modulus {largest}");
        // The Riccati recursion, run plainly from P = Q until it stops moving, reaches the same P.
        let (a, b, q, r) = (lqr.ad, lqr.bd, lqr.q, lqr.r);
        let mut p = q;
        for _ in 0..2_000_000 {
            let pb = p * b;
            let next =
                a.transpose() * p * a - (a.transpose() * pb) * (pb.transpose() * a) / (r + (b.transpose() * pb)[0]) + q;
            // Kept symmetric: the recursion amplifies an asymmetric rounding error through the
            // open-loop unstable mode.
            let next = (next + next.transpose()) * 0.5;
            let done = (next - p).norm() <= 1e-14 * next.norm();
            p = next;
            if done {
                break;
            }
        }
        assert!(
            (p - lqr.p).norm() <= 1e-8 * p.norm(),
            "dt {dt}: P differs from the plain recursion's by {:e}",
            (p - lqr.p).norm()
        );
    }
}

/// The LQR gain for (A, B) continuous, designed as the built-in one is, by the plain recursion.
fn gain_for(a: &Matrix4<f64>, b: &Vector4<f64>, config: &Config) -> [f64; 4] {
    let (ad, bd) = discretize(a, b, config.mpc.dt_s);
    let q = Matrix4::from_diagonal(&Vector4::from(config.controller.lqr_q));
    let r = config.controller.lqr_r;
    let mut p = q;
    for _ in 0..100_000 {
        let pb = p * bd;
        p = ad.transpose() * p * ad - (ad.transpose() * pb) * (pb.transpose() * ad) / (r + (bd.transpose() * pb)[0])
            + q;
        p = (p + p.transpose()) * 0.5;
    }
    let k = (bd.transpose() * p * ad) / (r + (bd.transpose() * p * bd)[0]);
    [k[0], k[1], k[2], k[3]]
}

/// 10 s of the plant under u = -K x clamped to u_max, from x0; the last |theta|.
fn final_angle(config: &Config, k: [f64; 4]) -> f64 {
    let mut plant = plant_proc::Plant::new(&config.plant);
    let u_max = config.mpc.u_max_n;
    for _ in 0..config.samples() {
        let x = plant.state();
        let u = -(0..4).map(|i| k[i] * x[i]).sum::<f64>();
        plant.step(u.clamp(-u_max, u_max), config.mpc.dt_s);
    }
    plant.state()[2].abs()
}

#[test]
fn the_friction_matters_an_lqr_of_the_frictionless_model_loses_the_pendulum_this_one_catches() {
    let config = config_with(&["plant.x0=[0.0, 0.0, 0.3, 0.0]"]);
    let (a, b) = linearize_damped(&config.plant);
    let damped = gain_for(&a, &b, &config);
    let built_in = lqr(&config).gain();
    for i in 0..4 {
        assert!(
            (damped[i] - built_in[i]).abs() <= 1e-6 * built_in[i].abs().max(1.0),
            "K[{i}]: {damped:?} vs {built_in:?}"
        );
    }
    let (a0, b0) = linearize(&config.plant);
    let frictionless = gain_for(&a0, &b0, &config);
    assert!(final_angle(&config, damped) < 0.01, "the damped design holds it upright");
    assert!(final_angle(&config, frictionless) > 1.0, "the frictionless design loses it");
}

#[test]
fn sim_with_the_lqr_settles_and_fluctuates_only_with_coulomb_friction() {
    let x0 = "plant.x0=[0.0, 0.0, 0.3, 0.0]";
    let tail = |rows: &[bench::csv::Row]| peak_to_peak(rows, 6.0, |r| r.state[2]);
    let with = simulate(&config_with(&[x0]), ControllerKind::Lqr).unwrap();
    let without = simulate(&config_with(&[x0, "plant.mu=0"]), ControllerKind::Lqr).unwrap();
    assert!(
        bench::metrics::settling_time_s(&without.rows, Default::default()).is_some(),
        "it settles without friction"
    );
    // The same threshold as reproduce's fluctuation verdict: at least 1 mrad, ten times the other.
    assert!(tail(&with.rows) >= 1e-3, "a fluctuation with mu = 0.05: {:e} rad", tail(&with.rows));
    assert!(tail(&with.rows) >= 10.0 * tail(&without.rows), "none without: {:e} rad", tail(&without.rows));
    assert!(with.rows.iter().all(|r| r.state[2].abs() < 0.31), "never beyond its start");
    let k = with.lqr_gain.expect("the LQR's gain");
    assert_eq!(k, lqr(&config_with(&[x0])).gain());

    let out = hil_bench(&["sim", "--controller", "lqr", "--x0", "0,0,0.3,0"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    assert!(stdout.contains(&format!("LQR gain K           [{:.6}, ", k[0])), "sim prints K: {stdout}");
    assert!(stdout.contains("solve µs, lqr"), "{stdout}");
}

#[test]
fn weights_that_cannot_stabilize_are_refused_before_anything_runs() {
    let out = hil_bench(&["sim", "--controller", "lqr", "--set", "controller.lqr_q=[0, 0, 0, 0]"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("controller.lqr_q"), "{stderr}");
    let out = hil_bench(&["sim", "--set", "controller.lqr_r=0"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("`controller.lqr_r` = 0 is out of range"), "{stderr}");
}
