//! The prediction model against independent computations: finite differences of the nonlinear
//! plant, a fine numerical integration, stepping the augmented model, and a textbook example.

use controller_proc::model::{
    PredictionModel, augment, discretize, gradient_map, hessian, linearize, prediction_matrices,
};
use hil_core::Config;
use nalgebra::{DMatrix, DVector, Matrix4, Vector4};
use plant_proc::PlantParams;
use proptest::prelude::*;

fn frictionless() -> Config {
    Config::load(
        None,
        &["plant.mu=0".into(), "plant.cart_viscous_ns_per_m=0".into(), "plant.hinge_damping_nms_per_rad=0".into()],
    )
    .unwrap()
}

#[test]
fn a_and_b_are_the_jacobians_of_the_frictionless_plant_at_the_origin() {
    let config = frictionless();
    let params = PlantParams::from_config(&config.plant);
    let (a, b) = linearize(&config.plant);
    let h = 1e-6;
    for j in 0..4 {
        let mut plus = [0.0; 4];
        let mut minus = [0.0; 4];
        plus[j] = h;
        minus[j] = -h;
        let (fp, fm) = (params.derivative(&plus, 0.0).dx, params.derivative(&minus, 0.0).dx);
        for i in 0..4 {
            let fd = (fp[i] - fm[i]) / (2.0 * h);
            assert!((fd - a[(i, j)]).abs() < 1e-6, "A[{i}][{j}] = {} vs finite difference {fd}", a[(i, j)]);
        }
    }
    let (fp, fm) = (params.derivative(&[0.0; 4], h).dx, params.derivative(&[0.0; 4], -h).dx);
    for i in 0..4 {
        let fd = (fp[i] - fm[i]) / (2.0 * h);
        assert!((fd - b[i]).abs() < 1e-6, "B[{i}] = {} vs finite difference {fd}", b[i]);
    }
}

/// RK4 on ẋ = A x + B u with a very small step.
fn integrate_linear(a: &Matrix4<f64>, b: &Vector4<f64>, x0: Vector4<f64>, u: f64, t: f64) -> Vector4<f64> {
    let n = 20_000;
    let h = t / n as f64;
    let f = |x: &Vector4<f64>| a * x + b * u;
    let mut x = x0;
    for _ in 0..n {
        let k1 = f(&x);
        let k2 = f(&(x + k1 * (h / 2.0)));
        let k3 = f(&(x + k2 * (h / 2.0)));
        let k4 = f(&(x + k3 * h));
        x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
    }
    x
}

#[test]
fn ad_and_bd_equal_a_fine_integration_over_one_period() {
    let config = Config::default();
    let dt = config.mpc.dt_s;
    let (a, b) = linearize(&config.plant);
    let (ad, bd) = discretize(&a, &b, dt);
    for j in 0..4 {
        let e = Vector4::from_fn(|i, _| if i == j { 1.0 } else { 0.0 });
        let x = integrate_linear(&a, &b, e, 0.0, dt);
        assert!((x - ad.column(j)).amax() < 1e-10, "column {j} of A_d");
    }
    let x = integrate_linear(&a, &b, Vector4::zeros(), 1.0, dt);
    assert!((x - bd).amax() < 1e-10, "B_d {bd} vs {x}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn prediction_equals_stepping_the_augmented_model(
        xa in proptest::collection::vec(-1.0f64..1.0, 6),
        du in proptest::collection::vec(-50.0f64..50.0, 8),
    ) {
        let config = Config::default();
        let (np, nc) = (config.mpc.np, config.mpc.nc);
        let m = PredictionModel::new(&config.plant, config.mpc.dt_s, np, nc);
        let xa = DVector::from_vec(xa);
        let du = DVector::from_vec(du);
        let predicted = &m.f * &xa + &m.g * &du;
        let mut state = xa.clone();
        for k in 0..np {
            // Δu beyond the control horizon is zero.
            let u = if k < nc { du[k] } else { 0.0 };
            state = &m.aa * &state + &m.ba * u;
            let y = &m.ca * &state;
            for o in 0..2 {
                let (p, s) = (predicted[2 * k + o], y[o]);
                prop_assert!((p - s).abs() <= 1e-9 * (1.0 + s.abs()), "step {} output {}: {} vs {}", k + 1, o, p, s);
            }
        }
    }
}

#[test]
fn liuping_wang_example_1_2() {
    // x(k+1) = 0.8 x(k) + 0.1 u(k), y = x; Np = 10, Nc = 4, X_a(k) = [0.1, 0.2], r = 1, rw = 0:
    // the book gives ΔU = [7.2, -6.4, 0, 0].
    let ad = DMatrix::from_element(1, 1, 0.8);
    let bd = DMatrix::from_element(1, 1, 0.1);
    let cd = DMatrix::from_element(1, 1, 1.0);
    let (aa, ba, ca) = augment(&ad, &bd, &cd);
    let (f, g) = prediction_matrices(&aa, &ba, &ca, 10, 4);
    let q = vec![1.0; 10];
    // rw = 0 makes H only semidefinite in general; here G has full column rank. The tiny
    // weight keeps the helper's positive diagonal without moving the answer.
    let h = hessian(&g, &q, 1e-14);
    let xa = DVector::from_vec(vec![0.1, 0.2]);
    let r = DVector::from_element(10, 1.0);
    let grad = gradient_map(&g, &q) * (&f * &xa - r);
    let du = h.cholesky().unwrap().solve(&(-grad));
    let expected = [7.2, -6.4, 0.0, 0.0];
    for (i, e) in expected.iter().enumerate() {
        assert!((du[i] - e).abs() < 1e-6, "ΔU = {du} vs the book's {expected:?}");
    }
}
