//! The QP of Eqs. (36)-(43) laid out for Clarabel: min ½ z'Pz + q'z subject to A z <= b, where
//! z = ΔU (plus two output slacks under the "soft" policy), q = Q_x X_a and
//! b = b_0 + b_u u(k-1) + B_x X_a. Only q and b change from step to step.

use crate::model::{PredictionModel, gradient_map, hessian, output_weights};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
};
use hil_core::{MpcConfig, OutputConstraints};

/// Dimension of the augmented state X_a.
pub const XA: usize = 6;

/// The problem data, independent of any solver. Matrices are dense, row-major.
#[derive(Clone, Debug)]
pub struct QpLayout {
    /// Decision variables: N_c increments, then (policy "soft") the y and theta slacks, scaled:
    /// σ = sqrt(slack_weight) ε, where ε is the slack in m or rad.
    pub n_vars: usize,
    /// Control horizon N_c.
    pub nc: usize,
    /// Rows of A: 4 N_c input and rate rows first, then 4 N_p output rows (unless "off").
    pub n_rows: usize,
    /// Rows of the input and rate constraints (Eqs. 38-39), always first.
    pub n_hard_rows: usize,
    /// Hessian P, n_vars x n_vars.
    pub p: Vec<f64>,
    /// Gradient map: q = q_x X_a, n_vars x 6.
    pub q_x: Vec<f64>,
    /// Constraint matrix A, n_rows x n_vars.
    pub a: Vec<f64>,
    /// A by columns (n_vars x n_rows): every row's product with z in one pass that the compiler
    /// vectorizes across rows, in the same order of operations per row as [`QpLayout::row_dot`].
    pub a_by_columns: Vec<f64>,
    /// b = b0 + b_u u(k-1) + b_x X_a.
    pub b0: Vec<f64>,
    pub b_u: Vec<f64>,
    /// n_rows x 6.
    pub b_x: Vec<f64>,
    /// b_x by columns (6 x n_rows), for [`QpLayout::bounds`].
    b_x_by_columns: Vec<f64>,
}

impl QpLayout {
    pub fn new(model: &PredictionModel, mpc: &MpcConfig) -> QpLayout {
        let (nc, np) = (mpc.nc, mpc.np);
        let soft = mpc.output_constraints == OutputConstraints::Soft;
        let outputs = mpc.output_constraints != OutputConstraints::Off;
        let n_vars = nc + if soft { 2 } else { 0 };
        let n_hard_rows = 4 * nc;
        // The slacks need no sign rows: a negative slack only tightens the rows and costs more,
        // so the optimum never takes one.
        let n_rows = n_hard_rows + if outputs { 4 * np } else { 0 };

        let q_diag = output_weights(mpc.w_y, mpc.w_theta, np);
        let h = hessian(&model.g, &q_diag, mpc.w_du);
        let mut p = vec![0.0; n_vars * n_vars];
        for i in 0..nc {
            for j in 0..nc {
                p[i * n_vars + j] = h[(i, j)];
            }
        }
        // Each slack is carried scaled, σ = sqrt(slack_weight) ε, so its Hessian entry is 2 like
        // the cost's other terms and Clarabel needs no equilibration to converge on it.
        let slack_scale = 1.0 / mpc.slack_weight.sqrt();
        if soft {
            for s in nc..n_vars {
                p[s * n_vars + s] = 2.0;
            }
        }
        let gq = gradient_map(&model.g, &q_diag) * &model.f;
        let mut q_x = vec![0.0; n_vars * XA];
        for i in 0..nc {
            for j in 0..XA {
                q_x[i * XA + j] = gq[(i, j)];
            }
        }

        let mut layout = QpLayout {
            n_vars,
            nc,
            n_rows,
            n_hard_rows,
            p,
            q_x,
            a: vec![0.0; n_rows * n_vars],
            a_by_columns: Vec::new(),
            b0: vec![0.0; n_rows],
            b_u: vec![0.0; n_rows],
            b_x: vec![0.0; n_rows * XA],
            b_x_by_columns: Vec::new(),
        };
        // Eq. (38): -u_max <= u(k-1) + C2 ΔU <= u_max, C2 lower triangular ones.
        for i in 0..nc {
            for j in 0..=i {
                layout.a[i * n_vars + j] = -1.0;
                layout.a[(nc + i) * n_vars + j] = 1.0;
            }
            layout.b0[i] = mpc.u_max_n;
            layout.b_u[i] = 1.0;
            layout.b0[nc + i] = mpc.u_max_n;
            layout.b_u[nc + i] = -1.0;
        }
        // Eq. (39): |Δu| <= Δu_max per sample (erratum 5).
        for i in 0..nc {
            layout.a[(2 * nc + i) * n_vars + i] = -1.0;
            layout.a[(3 * nc + i) * n_vars + i] = 1.0;
            layout.b0[2 * nc + i] = mpc.du_max_n;
            layout.b0[3 * nc + i] = mpc.du_max_n;
        }
        if outputs {
            // Eq. (40): -Y_max <= F X_a + G ΔU <= Y_max, minus a slack when soft.
            let first = n_hard_rows;
            for j in 0..2 * np {
                let limit = if j % 2 == 0 { mpc.y_max_m } else { mpc.theta_max_rad };
                let (low, high) = (first + j, first + 2 * np + j);
                for c in 0..nc {
                    layout.a[low * n_vars + c] = -model.g[(j, c)];
                    layout.a[high * n_vars + c] = model.g[(j, c)];
                }
                if soft {
                    layout.a[low * n_vars + nc + j % 2] = -slack_scale;
                    layout.a[high * n_vars + nc + j % 2] = -slack_scale;
                }
                layout.b0[low] = limit;
                layout.b0[high] = limit;
                for c in 0..XA {
                    layout.b_x[low * XA + c] = model.f[(j, c)];
                    layout.b_x[high * XA + c] = -model.f[(j, c)];
                }
            }
        }
        layout.a_by_columns = by_columns(&layout.a, n_rows, n_vars);
        layout.b_x_by_columns = by_columns(&layout.b_x, n_rows, XA);
        layout
    }

    /// q = q_x X_a.
    pub fn gradient(&self, xa: &[f64; XA], q: &mut [f64]) {
        for (i, qi) in q.iter_mut().enumerate() {
            let row = &self.q_x[i * XA..(i + 1) * XA];
            *qi = row.iter().zip(xa).map(|(r, x)| r * x).sum();
        }
    }

    /// b = b0 + b_u u(k-1) + b_x X_a (b_x X_a by columns, each row's sum in the order of a dot
    /// product over its row).
    pub fn bounds(&self, xa: &[f64; XA], u_prev: f64, b: &mut [f64]) {
        products_by_columns(&self.b_x_by_columns, self.n_rows, xa, &mut b[..self.n_rows]);
        for ((bi, b0), b_u) in b.iter_mut().zip(&self.b0).zip(&self.b_u) {
            *bi += b0 + b_u * u_prev;
        }
    }

    /// Row i of A times z.
    pub fn row_dot(&self, i: usize, z: &[f64]) -> f64 {
        self.a[i * self.n_vars..(i + 1) * self.n_vars].iter().zip(z).map(|(a, z)| a * z).sum()
    }

    /// A z into `out` (n_rows), each entry bit for bit [`QpLayout::row_dot`]'s.
    pub fn rows_dot(&self, z: &[f64], out: &mut [f64]) {
        products_by_columns(&self.a_by_columns, self.n_rows, z, &mut out[..self.n_rows]);
    }
}

/// `m` (rows x cols, row-major) as cols x rows, row-major.
pub fn by_columns(m: &[f64], rows: usize, cols: usize) -> Vec<f64> {
    let mut t = vec![0.0; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            t[c * rows + r] = m[r * cols + c];
        }
    }
    t
}

/// M z into `out` for the first `out.len()` rows of M, M given by columns (`columns`: cols x
/// `rows`, row-major): column after column, so that the loop over rows vectorizes; each entry is
/// summed in the order a dot product over its row sums it (from -0.0, as `Iterator::sum` starts),
/// so the result is the same to the bit.
pub fn products_by_columns(columns: &[f64], rows: usize, z: &[f64], out: &mut [f64]) {
    let m = out.len();
    debug_assert!(m <= rows);
    out.fill(-0.0);
    for (column, zc) in columns.chunks_exact(rows).zip(z) {
        for (o, a) in out.iter_mut().zip(&column[..m]) {
            *o += a * zc;
        }
    }
}

/// Solver settings: `fast` for the hot path, `robust` for the retry after a failed solve.
pub fn settings(robust: bool) -> DefaultSettings<f64> {
    let mut builder = DefaultSettingsBuilder::default();
    builder.verbose(false).presolve_enable(false);
    if !robust {
        builder.equilibrate_enable(false).iterative_refinement_enable(false).static_regularization_enable(false);
    }
    builder.build().expect("valid Clarabel settings")
}

/// One Clarabel solver over a fixed subset of the layout's rows, built once.
pub struct RowSetSolver {
    solver: DefaultSolver<f64>,
    rows: Vec<usize>,
    q: Vec<f64>,
    b: Vec<f64>,
}

impl RowSetSolver {
    pub fn new(layout: &QpLayout, rows: Vec<usize>, settings: DefaultSettings<f64>) -> RowSetSolver {
        let n = layout.n_vars;
        let p = dense_to_csc(n, n, |i, j| if i <= j { layout.p[i * n + j] } else { 0.0 });
        let a = dense_to_csc(rows.len(), n, |r, j| layout.a[rows[r] * n + j]);
        let q = vec![0.0; n];
        let b: Vec<f64> = rows.iter().map(|&r| layout.b0[r]).collect();
        let cones = [NonnegativeConeT(rows.len())];
        let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).expect("a well-formed QP");
        // One solve now creates Clarabel's internal timers, so later solves allocate nothing.
        solver.solve();
        RowSetSolver { solver, rows, q, b }
    }

    /// Solves with gradient `q` and the full-layout bounds `b_full`; returns the status.
    pub fn solve(&mut self, q: &[f64], b_full: &[f64]) -> SolverStatus {
        for (dst, &r) in self.b.iter_mut().zip(&self.rows) {
            *dst = b_full[r];
        }
        self.q.copy_from_slice(q);
        self.solver.update_q(&self.q).expect("updates allowed without presolve");
        self.solver.update_b(&self.b).expect("updates allowed without presolve");
        self.solver.solve();
        self.solver.solution.status
    }

    pub fn x(&self) -> &[f64] {
        &self.solver.solution.x
    }

    /// The duals, scattered onto the full layout's rows (zero for rows not in this set).
    pub fn scatter_duals(&self, z_full: &mut [f64]) {
        z_full.fill(0.0);
        for (&r, &z) in self.rows.iter().zip(&self.solver.solution.z) {
            z_full[r] = z;
        }
    }

    pub fn iterations(&self) -> u32 {
        self.solver.solution.iterations
    }
}

/// A CSC matrix of the nonzero entries of a dense m x n matrix given by `entry(i, j)`.
fn dense_to_csc(m: usize, n: usize, entry: impl Fn(usize, usize) -> f64) -> CscMatrix<f64> {
    let mut colptr = Vec::with_capacity(n + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for j in 0..n {
        for i in 0..m {
            let v = entry(i, j);
            if v != 0.0 {
                rowval.push(i);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(m, n, colptr, rowval, nzval)
}
