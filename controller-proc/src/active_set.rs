//! A dense dual active-set QP solver (Goldfarb and Idnani, 1983, "A numerically stable dual
//! method for solving strictly convex quadratic programs"): min ½ z'Pz + q'z subject to
//! A z <= b, P positive definite, for the MPC's small QPs re-solved every sample. It starts at the
//! unconstrained minimizer and adds the most violated constraint (those active at the previous
//! solve first), dropping one whenever its multiplier would turn negative; J = L^-T Q and the
//! triangular R of the active normals are updated by Givens rotations. Every buffer is
//! allocated in `new`: a solve allocates nothing.

/// How a solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ActiveSetStatus {
    /// x and the multipliers satisfy the KKT conditions (to the tolerances below).
    Solved,
    /// The constraints contradict each other: no z meets them all.
    Infeasible,
    /// The iteration limit was reached (degeneracy cycling, or rounding): no answer.
    Failed,
}

/// A violated row is added when its slack is below -FEASIBILITY (1 + |b_i|).
const FEASIBILITY: f64 = 1e-11;
/// A step direction is zero (the new normal depends on the active ones) below this share of
/// the normal's length, squared.
const DEPENDENT: f64 = 1e-14;

/// The solver for one P and A (any leading rows of A per solve), with its workspace.
pub struct ActiveSet {
    n: usize,
    n_rows: usize,
    /// P, row-major (for the refinement's residuals).
    p: Vec<f64>,
    /// L^-T, P = L L', column c at [c n..(c + 1) n].
    j0: Vec<f64>,
    /// The working J = L^-T Q, columns as j0.
    j: Vec<f64>,
    /// R, upper triangular, column c at [c n..]: the active normals in J's first k columns.
    r: Vec<f64>,
    /// Active rows and their multipliers, k of them.
    active: Vec<usize>,
    u: Vec<f64>,
    k: usize,
    /// Rows active at the end of the previous solve (tried first).
    was_active: Vec<bool>,
    /// Rows in the active set now.
    is_active: Vec<bool>,
    /// A by columns (n x n_rows): every row's slack in one pass over A, vectorized across rows.
    a_by_columns: Vec<f64>,
    /// A x, one entry per row (the first m of a solve).
    ax: Vec<f64>,
    row_norm: Vec<f64>,
    d: Vec<f64>,
    step: Vec<f64>,
    dual_step: Vec<f64>,
    x: Vec<f64>,
    multipliers: Vec<f64>,
    iterations: u32,
}

impl ActiveSet {
    /// For P (n x n, row-major, symmetric positive definite) and A (n_rows x n, row-major);
    /// None when P is not positive definite.
    pub fn new(p: &[f64], n: usize, a: &[f64], n_rows: usize) -> Option<ActiveSet> {
        assert_eq!((p.len(), a.len()), (n * n, n_rows * n), "P is n x n and A n_rows x n");
        // Cholesky P = L L', L lower triangular, row-major.
        let mut l = vec![0.0; n * n];
        for i in 0..n {
            for c in 0..=i {
                let s: f64 = p[i * n + c] - (0..c).map(|k| l[i * n + k] * l[c * n + k]).sum::<f64>();
                if i == c {
                    if s <= 0.0 || !s.is_finite() {
                        return None;
                    }
                    l[i * n + i] = s.sqrt();
                } else {
                    l[i * n + c] = s / l[c * n + c];
                }
            }
        }
        // L^-1 by forward substitution, column by column; then J0 = L^-T: its column c is row c
        // of L^-1.
        let mut inv = vec![0.0; n * n];
        for col in 0..n {
            for i in col..n {
                let e = if i == col { 1.0 } else { 0.0 };
                let s: f64 = e - (col..i).map(|k| l[i * n + k] * inv[k * n + col]).sum::<f64>();
                inv[i * n + col] = s / l[i * n + i];
            }
        }
        let row_norm = (0..n_rows).map(|i| a[i * n..(i + 1) * n].iter().map(|v| v * v).sum::<f64>().sqrt()).collect();
        Some(ActiveSet {
            n,
            n_rows,
            p: p.to_vec(),
            j0: inv.clone(),
            j: inv,
            r: vec![0.0; n * n],
            active: vec![0; n],
            u: vec![0.0; n],
            k: 0,
            was_active: vec![false; n_rows],
            is_active: vec![false; n_rows],
            a_by_columns: crate::qp::by_columns(a, n_rows, n),
            ax: vec![0.0; n_rows],
            row_norm,
            d: vec![0.0; n],
            step: vec![0.0; n],
            dual_step: vec![0.0; n],
            x: vec![0.0; n],
            multipliers: vec![0.0; n_rows],
            iterations: 0,
        })
    }

    /// The solution of the last solve.
    pub fn x(&self) -> &[f64] {
        &self.x
    }

    /// Multipliers of the last solve, one per row of A (zero for rows not solved with).
    pub fn multipliers(&self) -> &[f64] {
        &self.multipliers
    }

    /// Constraints added and dropped in the last solve.
    pub fn iterations(&self) -> u32 {
        self.iterations
    }

    /// Forgets the previous solve's active set.
    pub fn forget(&mut self) {
        self.was_active.fill(false);
    }

    /// Solves with gradient `q` and the first `m` rows of A (the `a` given to `new`) and `b`.
    pub fn solve(&mut self, a: &[f64], q: &[f64], b: &[f64], m: usize) -> ActiveSetStatus {
        let n = self.n;
        debug_assert!(m <= self.n_rows && a.len() >= m * n && b.len() >= m && q.len() == n);
        self.j.copy_from_slice(&self.j0);
        self.k = 0;
        self.iterations = 0;
        self.multipliers.fill(0.0);
        // The unconstrained minimizer x = -J J' q.
        for c in 0..n {
            self.d[c] = dot(self.column(c), q);
        }
        self.x.fill(0.0);
        for c in 0..n {
            let dc = self.d[c];
            for (x, jc) in self.x.iter_mut().zip(&self.j[c * n..(c + 1) * n]) {
                *x -= dc * jc;
            }
        }
        let limit = 4 * (m + n) as u32;
        let status = loop {
            let Some(p) = self.most_violated(b, m) else { break ActiveSetStatus::Solved };
            match self.add(a, b, p, limit) {
                Ok(()) => {}
                Err(status) => break status,
            }
        };
        self.was_active.fill(false);
        for &row in &self.active[..self.k] {
            self.is_active[row] = false;
        }
        if status == ActiveSetStatus::Solved {
            self.refine(a, q, b);
            for i in 0..self.k {
                self.multipliers[self.active[i]] = self.u[i];
                self.was_active[self.active[i]] = true;
            }
        }
        status
    }

    /// One Newton step on the KKT system of the final active set, with the factors at hand:
    /// [P A_S'; A_S 0] [dz; du] = -[Pz + q + A_S'u; A_S z - b_S]. The active set's equations
    /// are then met to rounding of their own terms, not of the path that reached them (an
    /// ill-conditioned P leaves ε cond(P) after the updates).
    fn refine(&mut self, a: &[f64], q: &[f64], b: &[f64]) {
        let (n, k) = (self.n, self.k);
        // r_s = P z + q + A_S' u, into `step`; r_p = A_S z - b_S, into `dual_step`.
        for (i, (s, qi)) in self.step.iter_mut().zip(q).enumerate() {
            *s = qi + dot(&self.p[i * n..(i + 1) * n], &self.x);
        }
        for (c, &row) in self.active[..k].iter().enumerate() {
            let normal = &a[row * n..(row + 1) * n];
            for (s, v) in self.step.iter_mut().zip(normal) {
                *s += self.u[c] * v;
            }
            self.dual_step[c] = dot(normal, &self.x) - b[row];
        }
        // With N = -A_S' (the system is P dz - N du = -r_s, N'dz = r_p), J'PJ = I, J1'N = R,
        // J2'N = 0 and dz = J y: y1 = R'^-1 r_p, y2 = -J2' r_s, du = R^-1 (y1 + J1' r_s).
        for c in 0..n {
            self.d[c] = dot(self.column(c), &self.step);
        }
        // y1 into dual_step (forward substitution with R').
        for i in 0..k {
            let mut v = self.dual_step[i];
            for c in 0..i {
                v -= self.r[i * n + c] * self.dual_step[c];
            }
            self.dual_step[i] = v / self.r[i * n + i];
        }
        // dz = J1 y1 - J2 (J2' r_s), applied to x.
        for c in 0..n {
            let weight = if c < k { self.dual_step[c] } else { -self.d[c] };
            for (x, jc) in self.x.iter_mut().zip(&self.j[c * n..(c + 1) * n]) {
                *x += weight * jc;
            }
        }
        // du = R^-1 (y1 + J1' r_s), by back substitution.
        for i in 0..k {
            self.d[i] += self.dual_step[i];
        }
        for i in (0..k).rev() {
            let mut v = self.d[i];
            for c in i + 1..k {
                v -= self.r[c * n + i] * self.d[c];
            }
            self.d[i] = v / self.r[i * n + i];
        }
        for i in 0..k {
            self.u[i] += self.d[i];
        }
    }

    fn column(&self, c: usize) -> &[f64] {
        &self.j[c * self.n..(c + 1) * self.n]
    }

    /// The row to add: the most violated (slack over the row's norm) among those active last
    /// time, else among all; None when every row holds.
    // One index over five per-row arrays reads plainer than a five-way zip.
    #[allow(clippy::needless_range_loop)]
    fn most_violated(&mut self, b: &[f64], m: usize) -> Option<usize> {
        // A x for the first m rows, column after column (bit for bit each row's dot product).
        crate::qp::products_by_columns(&self.a_by_columns, self.n_rows, &self.x, &mut self.ax[..m]);
        let (mut best, mut best_was, mut worst, mut worst_was) = (None, None, 0.0f64, 0.0f64);
        for i in 0..m {
            if self.is_active[i] {
                continue;
            }
            let slack = b[i] - self.ax[i];
            if slack < -FEASIBILITY * (1.0 + b[i].abs()) {
                let violation = -slack / self.row_norm[i].max(f64::MIN_POSITIVE);
                if violation > worst {
                    (worst, best) = (violation, Some(i));
                }
                if self.was_active[i] && violation > worst_was {
                    (worst_was, best_was) = (violation, Some(i));
                }
            }
        }
        best_was.or(best)
    }

    /// Makes row p active: dual steps (dropping rows whose multiplier reaches zero) until its
    /// slack is zero.
    fn add(&mut self, a: &[f64], b: &[f64], p: usize, limit: u32) -> Result<(), ActiveSetStatus> {
        let n = self.n;
        let normal = &a[p * n..(p + 1) * n];
        let normal_sq: f64 = normal.iter().map(|v| v * v).sum();
        let mut u_new = 0.0;
        loop {
            self.iterations += 1;
            if self.iterations > limit {
                return Err(ActiveSetStatus::Failed);
            }
            // d = J' n+, with n+ = -a_p (the row as a ">=" constraint).
            for c in 0..n {
                self.d[c] = -dot(self.column(c), normal);
            }
            let k = self.k;
            // Primal direction z = J2 d2; dual direction r = R^-1 d1.
            self.step.fill(0.0);
            for c in k..n {
                let dc = self.d[c];
                for (s, jc) in self.step.iter_mut().zip(&self.j[c * n..(c + 1) * n]) {
                    *s += dc * jc;
                }
            }
            for i in (0..k).rev() {
                let mut v = self.d[i];
                for c in i + 1..k {
                    v -= self.r[c * n + i] * self.dual_step[c];
                }
                self.dual_step[i] = v / self.r[i * n + i];
            }
            // t1: the longest dual step before an active multiplier reaches zero.
            let (mut t1, mut drop) = (f64::INFINITY, usize::MAX);
            for i in 0..k {
                if self.dual_step[i] > 0.0 {
                    let t = self.u[i] / self.dual_step[i];
                    if t < t1 {
                        (t1, drop) = (t, i);
                    }
                }
            }
            // t2: the full step, which makes row p's slack zero.
            let d2_sq: f64 = self.d[k..].iter().map(|v| v * v).sum();
            let slack = b[p] - dot(normal, &self.x);
            let t2 = if d2_sq <= DEPENDENT * normal_sq { f64::INFINITY } else { -slack / d2_sq };
            if t1.is_infinite() && t2.is_infinite() {
                return Err(ActiveSetStatus::Infeasible);
            }
            let t = t1.min(t2);
            if t2.is_finite() {
                for (x, s) in self.x.iter_mut().zip(&self.step) {
                    *x += t * s;
                }
            }
            for i in 0..k {
                self.u[i] -= t * self.dual_step[i];
            }
            u_new += t;
            if t2 <= t1 {
                self.push(p, u_new);
                return Ok(());
            }
            self.remove(drop);
        }
    }

    /// Appends row p (d = J' n+ is current): rotations bring d's tail onto its kth entry.
    fn push(&mut self, p: usize, u: f64) {
        let (n, k) = (self.n, self.k);
        for i in (k + 1..n).rev() {
            let (x, y) = (self.d[i - 1], self.d[i]);
            if y == 0.0 {
                continue;
            }
            let (h, c, s) = givens(x, y);
            self.d[i - 1] = h;
            self.d[i] = 0.0;
            rotate_columns(&mut self.j, n, i - 1, i, c, s);
        }
        self.r[k * n..k * n + k + 1].copy_from_slice(&self.d[..k + 1]);
        self.active[k] = p;
        self.is_active[p] = true;
        self.u[k] = u;
        self.k += 1;
    }

    /// Drops the `l`th active row: its column leaves R, rotations restore the triangle.
    fn remove(&mut self, l: usize) {
        let (n, k) = (self.n, self.k);
        self.is_active[self.active[l]] = false;
        for c in l..k - 1 {
            self.active[c] = self.active[c + 1];
            self.u[c] = self.u[c + 1];
            self.r.copy_within((c + 1) * n..(c + 1) * n + c + 2, c * n);
        }
        for i in l..k - 1 {
            let (x, y) = (self.r[i * n + i], self.r[i * n + i + 1]);
            if y == 0.0 {
                continue;
            }
            let (_, c, s) = givens(x, y);
            for col in i..k - 1 {
                let (ri, ri1) = (self.r[col * n + i], self.r[col * n + i + 1]);
                self.r[col * n + i] = c * ri + s * ri1;
                self.r[col * n + i + 1] = -s * ri + c * ri1;
            }
            rotate_columns(&mut self.j, n, i, i + 1, c, s);
        }
        self.k -= 1;
    }
}

/// Columns c1 < c2 of J (column-major, n rows) <- (c J1 + s J2, -s J1 + c J2).
fn rotate_columns(j: &mut [f64], n: usize, c1: usize, c2: usize, c: f64, s: f64) {
    debug_assert!(c1 < c2);
    let (head, tail) = j.split_at_mut(c2 * n);
    for (a, b) in head[c1 * n..(c1 + 1) * n].iter_mut().zip(&mut tail[..n]) {
        let (x, y) = (*a, *b);
        *a = c * x + s * y;
        *b = -s * x + c * y;
    }
}

/// The Givens rotation that brings (x, y) onto (h, 0): (h, c, s). sqrt(x² + y²) where it can
/// neither overflow nor underflow (the solver's numbers are far from either), `hypot` otherwise:
/// the square root is a few cycles, glibc's `hypot` a call of tens, and a rotation's length
/// waits on the one before it.
fn givens(x: f64, y: f64) -> (f64, f64, f64) {
    let mut h = (x * x + y * y).sqrt();
    if !(h > 1e-150 && h < 1e150) {
        h = x.hypot(y);
    }
    (h, x / h, y / h)
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solve(p: &[f64], n: usize, q: &[f64], a: &[f64], b: &[f64]) -> (ActiveSetStatus, Vec<f64>, Vec<f64>) {
        let mut s = ActiveSet::new(p, n, a, b.len()).unwrap();
        let status = s.solve(a, q, b, b.len());
        (status, s.x().to_vec(), s.multipliers().to_vec())
    }

    #[test]
    fn nocedal_wright_example_16_4() {
        // min (x1 - 1)^2 + (x2 - 2.5)^2 s.t. x1 - 2 x2 + 2 >= 0, -x1 - 2 x2 + 6 >= 0,
        // -x1 + 2 x2 + 2 >= 0, x1 >= 0, x2 >= 0: the solution is (1.4, 1.7), the first row
        // active with multiplier 0.8 (for the cost as written, P = 2 I, q = (-2, -5)).
        let a = [-1.0, 2.0, 1.0, 2.0, 1.0, -2.0, -1.0, 0.0, 0.0, -1.0];
        let b = [2.0, 6.0, 2.0, 0.0, 0.0];
        let (status, x, lambda) = solve(&[2.0, 0.0, 0.0, 2.0], 2, &[-2.0, -5.0], &a, &b);
        assert_eq!(status, ActiveSetStatus::Solved);
        assert!((x[0] - 1.4).abs() < 1e-12 && (x[1] - 1.7).abs() < 1e-12, "{x:?}");
        assert!((lambda[0] - 0.8).abs() < 1e-12 && lambda[1..].iter().all(|&l| l == 0.0), "{lambda:?}");
    }

    #[test]
    fn contradictory_rows_are_infeasible() {
        // x <= -1 and x >= 1.
        let (status, _, _) = solve(&[1.0], 1, &[0.0], &[1.0, -1.0], &[-1.0, -1.0]);
        assert_eq!(status, ActiveSetStatus::Infeasible);
    }

    #[test]
    fn duplicated_rows_and_a_row_exactly_at_the_optimum() {
        // min ½|x - (2, 2)|^2 s.t. x1 <= 1 (three times), x1 + x2 <= 3 (active at the optimum
        // (1, 2) with a zero multiplier).
        let a = [1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 1.0];
        let b = [1.0, 1.0, 1.0, 3.0];
        let (status, x, lambda) = solve(&[1.0, 0.0, 0.0, 1.0], 2, &[-2.0, -2.0], &a, &b);
        assert_eq!(status, ActiveSetStatus::Solved);
        assert!((x[0] - 1.0).abs() < 1e-12 && (x[1] - 2.0).abs() < 1e-12, "{x:?}");
        // The multipliers of the copies sum to the one of a single row x1 <= 1: 1.
        assert!((lambda[..3].iter().sum::<f64>() - 1.0).abs() < 1e-12, "{lambda:?}");
        assert!(lambda.iter().all(|&l| l >= 0.0) && lambda[3].abs() < 1e-12);
    }

    #[test]
    fn a_not_positive_definite_hessian_is_refused() {
        assert!(ActiveSet::new(&[1.0, 2.0, 2.0, 1.0], 2, &[], 0).is_none());
    }
}
