//! The prediction model: Eqs. (12)-(24) and (29)-(31), and the cost of Eqs. (34)-(37).

use hil_core::PlantConfig;
use nalgebra::{DMatrix, Matrix4, SMatrix, Vector4};

/// The continuous linearization at the upright equilibrium, Eqs. (12)-(14), with B corrected
/// (DESIGN.md erratum 3): ẋ = A x + B u for x = [y, y_dot, theta, theta_dot].
pub fn linearize(plant: &PlantConfig) -> (Matrix4<f64>, Vector4<f64>) {
    let (big_m, m, l, g) = (plant.cart_mass_kg, plant.pole_mass_kg, plant.half_length_m, plant.gravity_mps2);
    let d = 4.0 * big_m + m;
    #[rustfmt::skip]
    let a = Matrix4::new(
        0.0, 1.0, 0.0, 0.0,
        0.0, 0.0, -3.0 * m * g / d, 0.0,
        0.0, 0.0, 0.0, 1.0,
        0.0, 0.0, 3.0 * (big_m + m) * g / (d * l), 0.0,
    );
    let b = Vector4::new(0.0, 4.0 / d, 0.0, -3.0 / (d * l));
    (a, b)
}

/// The linearization at the upright equilibrium with the viscous cart friction c_M and the hinge
/// damping c_m kept (Coulomb friction, not differentiable at rest, left out): the model the LQR
/// is designed on. With c_M = c_m = 0 it is [`linearize`]'s.
pub fn linearize_damped(plant: &PlantConfig) -> (Matrix4<f64>, Vector4<f64>) {
    let (big_m, m, l, g) = (plant.cart_mass_kg, plant.pole_mass_kg, plant.half_length_m, plant.gravity_mps2);
    let (c_cart, c_hinge) = (plant.cart_viscous_ns_per_m, plant.hinge_damping_nms_per_rad);
    let d = 4.0 * big_m + m;
    #[rustfmt::skip]
    let a = Matrix4::new(
        0.0, 1.0, 0.0, 0.0,
        0.0, -4.0 * c_cart / d, -3.0 * m * g / d, 3.0 * c_hinge / (l * d),
        0.0, 0.0, 0.0, 1.0,
        0.0, 3.0 * c_cart / (l * d), 3.0 * (big_m + m) * g / (l * d), -3.0 * (big_m + m) * c_hinge / (m * l * l * d),
    );
    let b = Vector4::new(0.0, 4.0 / d, 0.0, -3.0 / (d * l));
    (a, b)
}

/// Exact zero-order-hold discretization, Eqs. (16)-(17): the exponential of the block matrix
/// [[A, B], [0, 0]] dt holds A_d = e^{A dt} and B_d = ∫_0^dt e^{A t} dt B.
pub fn discretize(a: &Matrix4<f64>, b: &Vector4<f64>, dt_s: f64) -> (Matrix4<f64>, Vector4<f64>) {
    let mut block = SMatrix::<f64, 5, 5>::zeros();
    block.fixed_view_mut::<4, 4>(0, 0).copy_from(&(a * dt_s));
    block.fixed_view_mut::<4, 1>(0, 4).copy_from(&(b * dt_s));
    let e = block.exp();
    (e.fixed_view::<4, 4>(0, 0).into_owned(), e.fixed_view::<4, 1>(0, 4).into_owned())
}

/// The output matrix C of Eq. (14): y and theta.
pub fn output_matrix() -> DMatrix<f64> {
    DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
}

/// The augmented incremental model, Eq. (24): returns (A_a, B_a, C_a) for a plant (A_d, B_d, C_d).
pub fn augment(ad: &DMatrix<f64>, bd: &DMatrix<f64>, cd: &DMatrix<f64>) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let (n, p) = (ad.nrows(), cd.nrows());
    let mut aa = DMatrix::zeros(n + p, n + p);
    aa.view_mut((0, 0), (n, n)).copy_from(ad);
    aa.view_mut((n, 0), (p, n)).copy_from(&(cd * ad));
    aa.view_mut((n, n), (p, p)).fill_with_identity();
    let mut ba = DMatrix::zeros(n + p, bd.ncols());
    ba.view_mut((0, 0), (n, bd.ncols())).copy_from(bd);
    ba.view_mut((n, 0), (p, bd.ncols())).copy_from(&(cd * bd));
    let mut ca = DMatrix::zeros(p, n + p);
    ca.view_mut((0, n), (p, p)).fill_with_identity();
    (aa, ba, ca)
}

/// F and G of Eqs. (30)-(31): the outputs at k+1..k+Np are F X_a(k) + G ΔU, ΔU of length Nc
/// (erratum 6: the predictions start at k+1).
pub fn prediction_matrices(
    aa: &DMatrix<f64>,
    ba: &DMatrix<f64>,
    ca: &DMatrix<f64>,
    np: usize,
    nc: usize,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let p = ca.nrows();
    let mut f = DMatrix::zeros(p * np, aa.ncols());
    let mut g = DMatrix::zeros(p * np, nc);
    // markov[i] = C_a A_a^i B_a.
    let mut power = aa.clone();
    let mut markov = Vec::with_capacity(np);
    let mut ab = ba.clone();
    for i in 0..np {
        f.view_mut((p * i, 0), (p, aa.ncols())).copy_from(&(ca * &power));
        power = &power * aa;
        markov.push(ca * &ab);
        ab = aa * ab;
    }
    for i in 0..np {
        for j in 0..nc.min(i + 1) {
            g.view_mut((p * i, j), (p, 1)).copy_from(&markov[i - j]);
        }
    }
    (f, g)
}

/// The output weight Q of Eq. (35) as its diagonal: [w_y, w_theta] repeated Np times.
pub fn output_weights(w_y: f64, w_theta: f64, np: usize) -> Vec<f64> {
    (0..np).flat_map(|_| [w_y, w_theta]).collect()
}

/// R_m = 2 (G^T Q G + R) of Eq. (37), with R = w_du I.
pub fn hessian(g: &DMatrix<f64>, q_diag: &[f64], w_du: f64) -> DMatrix<f64> {
    let qg = DMatrix::from_fn(g.nrows(), g.ncols(), |i, j| q_diag[i] * g[(i, j)]);
    let mut h = g.transpose() * qg * 2.0;
    for i in 0..h.nrows() {
        h[(i, i)] += 2.0 * w_du;
    }
    // Symmetric by construction; make it so to the last bit.
    (&h + h.transpose()) * 0.5
}

/// The map from (F X_a - R) to E_m of Eq. (37): E_m = 2 G^T Q (F X_a - R).
pub fn gradient_map(g: &DMatrix<f64>, q_diag: &[f64]) -> DMatrix<f64> {
    DMatrix::from_fn(g.ncols(), g.nrows(), |i, j| 2.0 * g[(j, i)] * q_diag[j])
}

/// Everything the controller derives from the configuration, once.
#[derive(Clone, Debug)]
pub struct PredictionModel {
    /// Continuous A, B (Eqs. 12-14).
    pub a: Matrix4<f64>,
    pub b: Vector4<f64>,
    /// Discrete A_d, B_d over dt_s (Eqs. 16-17).
    pub ad: Matrix4<f64>,
    pub bd: Vector4<f64>,
    /// Augmented model (Eq. 24).
    pub aa: DMatrix<f64>,
    pub ba: DMatrix<f64>,
    pub ca: DMatrix<f64>,
    /// Prediction matrices (Eqs. 30-31), 2Np x 6 and 2Np x Nc.
    pub f: DMatrix<f64>,
    pub g: DMatrix<f64>,
}

impl PredictionModel {
    pub fn new(plant: &PlantConfig, dt_s: f64, np: usize, nc: usize) -> PredictionModel {
        let (a, b) = linearize(plant);
        let (ad, bd) = discretize(&a, &b, dt_s);
        let ad_dyn = DMatrix::from_iterator(4, 4, ad.iter().copied());
        let bd_dyn = DMatrix::from_iterator(4, 1, bd.iter().copied());
        let (aa, ba, ca) = augment(&ad_dyn, &bd_dyn, &output_matrix());
        let (f, g) = prediction_matrices(&aa, &ba, &ca, np, nc);
        PredictionModel { a, b, ad, bd, aa, ba, ca, f, g }
    }
}
