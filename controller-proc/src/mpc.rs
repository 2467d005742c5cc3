//! The controller: one `step` per sample, from the measured state to the force.

use crate::active_set::{ActiveSet, ActiveSetStatus};
use crate::model::PredictionModel;
use crate::qp::{QpLayout, RowSetSolver, XA, settings};
use clarabel::solver::SolverStatus;
use hil_core::{MpcConfig, OutputConstraints, PlantConfig, QpSolver};
use nalgebra::DMatrix;

/// How a step's QP was solved.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SolvePath {
    /// The unconstrained minimizer satisfied every constraint: it is the exact QP solution.
    Unconstrained,
    /// The dense dual active-set method solved the QP.
    ActiveSet,
    /// Clarabel solved the QP (`mpc.qp_solver = "clarabel"`, or where the active-set method failed).
    Clarabel,
    /// No solver answered "solved": the force is held (Δu = 0, which meets every hard constraint).
    Failed,
}

impl SolvePath {
    pub fn name(self) -> &'static str {
        match self {
            SolvePath::Unconstrained => "fast",
            SolvePath::ActiveSet => "active-set",
            SolvePath::Clarabel => "clarabel",
            SolvePath::Failed => "failed",
        }
    }
}

/// One controller step's answer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MpcStep {
    /// Force to apply from this sample on, N (within ±u_max_n).
    pub force_n: f64,
    /// Its change from the previous force, N.
    pub delta_u_n: f64,
    pub path: SolvePath,
    /// Solver iterations, summed over every solve of this step (0 on the fast path): Clarabel's,
    /// or the constraints the active-set method added and dropped.
    pub iterations: u32,
    /// The output constraints were infeasible and dropped for this step (policy "drop").
    pub outputs_dropped: bool,
}

/// How many steps took each path.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PathCounts {
    pub unconstrained: u64,
    pub active_set: u64,
    pub clarabel: u64,
    pub failed: u64,
    /// Steps (of the solved ones) whose output constraints were dropped.
    pub outputs_dropped: u64,
    /// Clarabel solves that did not end "solved" and were retried with robust settings.
    pub retries: u64,
    /// Steps the active-set method did not solve (iteration limit, or an answer that failed the
    /// KKT check), which Clarabel then solved or failed.
    pub active_set_fallbacks: u64,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MpcError {
    #[error("state component {index} is {value}: the controller needs finite measurements")]
    NonFiniteState { index: usize, value: f64 },
    /// Boxed: `step` returns this error type on the hot path, where it must stay small.
    #[error(transparent)]
    Horizon(Box<crate::HorizonError>),
}

impl From<Box<crate::HorizonError>> for MpcError {
    fn from(e: Box<crate::HorizonError>) -> MpcError {
        MpcError::Horizon(e)
    }
}

/// The last step's QP and its solution, for checking optimality from outside.
pub struct QpView<'a> {
    pub layout: &'a QpLayout,
    pub q: &'a [f64],
    pub b: &'a [f64],
    /// Primal solution z (ΔU, then slacks).
    pub z: &'a [f64],
    /// Duals on every layout row (zero where not enforced or not active).
    pub duals: &'a [f64],
    /// Rows 0..enforced_rows were constraints of the solved QP (fewer when outputs were dropped).
    pub enforced_rows: usize,
}

impl QpView<'_> {
    /// Largest violation of the KKT conditions of the solved QP: stationarity relative to its
    /// largest term, primal feasibility relative to |b|, the duals' sign absolute,
    /// complementarity relative to the objective's size.
    pub fn kkt_residual(&self) -> f64 {
        let l = self.layout;
        let n = l.n_vars;
        let rows = self.enforced_rows;
        let mut worst = 0.0f64;
        // The duality gap is judged against the objective's size, as Clarabel's own stopping rule
        // does (the QP drops the constant term of the cost, so the objective can be large).
        let mut objective_scale = 1.0;
        for i in 0..n {
            objective_scale += (self.q[i] * self.z[i]).abs();
            for j in 0..n {
                objective_scale += 0.5 * (self.z[i] * l.p[i * n + j] * self.z[j]).abs();
            }
        }
        // Stationarity: P z + q + A' λ = 0.
        for i in 0..n {
            let mut r = self.q[i];
            let mut scale = self.q[i].abs();
            for j in 0..n {
                r += l.p[i * n + j] * self.z[j];
                scale = scale.max((l.p[i * n + j] * self.z[j]).abs());
            }
            for k in 0..rows {
                r += l.a[k * n + i] * self.duals[k];
                scale = scale.max((l.a[k * n + i] * self.duals[k]).abs());
            }
            worst = worst.max(r.abs() / (1.0 + scale));
        }
        for k in 0..rows {
            let slack = self.b[k] - l.row_dot(k, self.z);
            let scale = 1.0 + self.b[k].abs();
            worst = worst.max(-slack / scale);
            worst = worst.max(-self.duals[k]);
            worst = worst.max((self.duals[k] * slack).abs() / objective_scale);
        }
        worst
    }
}

/// An active-set answer is used only when its KKT residual is at most this; else Clarabel solves.
pub const ACTIVE_SET_KKT_TOLERANCE: f64 = 1e-8;

/// A fast solver and a robust one over the same rows.
struct SolverPair {
    fast: RowSetSolver,
    robust: RowSetSolver,
}

impl SolverPair {
    fn new(layout: &QpLayout, rows: std::ops::Range<usize>) -> SolverPair {
        SolverPair {
            fast: RowSetSolver::new(layout, rows.clone().collect(), settings(false)),
            robust: RowSetSolver::new(layout, rows.collect(), settings(true)),
        }
    }
}

/// The paper's linear MPC.
pub struct Mpc {
    pub model: PredictionModel,
    layout: QpLayout,
    u_max_n: f64,
    /// Unconstrained minimizer ΔU* = gain X_a, N_c x 6.
    gain: Vec<f64>,
    /// All the layout's rows.
    full: SolverPair,
    /// Only the input and rate rows (policy "drop").
    hard: Option<SolverPair>,
    /// The dense dual active-set solver over the layout's rows.
    active_set: ActiveSet,
    qp_solver: QpSolver,
    policy: OutputConstraints,
    fast_path: bool,
    prev_state: Option<[f64; 4]>,
    u_prev_n: f64,
    counts: PathCounts,
    xa: [f64; XA],
    q: Vec<f64>,
    b: Vec<f64>,
    z: Vec<f64>,
    duals: Vec<f64>,
    enforced_rows: usize,
    /// A z, for the KKT check and the fast path's feasibility.
    az: Vec<f64>,
    /// The rows whose dual is not zero (capacity for every row: no allocation per step).
    dual_rows: Vec<usize>,
}

impl Mpc {
    /// Builds the model, the QP and its solvers (all allocation happens here); refuses a horizon
    /// whose QP cannot be solved in floating point ([`crate::horizon::check`]).
    pub fn new(plant: &PlantConfig, mpc: &MpcConfig) -> Result<Mpc, Box<crate::HorizonError>> {
        crate::horizon::check(plant, mpc).map_err(Box::new)?;
        Mpc::build(plant, mpc)
    }

    /// As [`Mpc::new`] for a horizon already checked ([`crate::controller::explain`]).
    pub(crate) fn build(plant: &PlantConfig, mpc: &MpcConfig) -> Result<Mpc, Box<crate::HorizonError>> {
        let model = PredictionModel::new(plant, mpc.dt_s, mpc.np, mpc.nc);
        let layout = QpLayout::new(&model, mpc);
        let nc = mpc.nc;
        let n = layout.n_vars;
        let h = DMatrix::from_fn(nc, nc, |i, j| layout.p[i * n + j]);
        let q_x = DMatrix::from_fn(nc, XA, |i, j| layout.q_x[i * XA + j]);
        // The horizon check judged H in its own arithmetic; a factorization that still fails
        // here is the same refusal, never a panic.
        let refused = || Box::new(crate::horizon::refusal(plant, mpc, &model, None));
        let chol = h.cholesky().ok_or_else(refused)?;
        let gain_m = -chol.solve(&q_x);
        let gain = (0..nc).flat_map(|i| (0..XA).map(move |j| (i, j))).map(|(i, j)| gain_m[(i, j)]).collect();
        let full = SolverPair::new(&layout, 0..layout.n_rows);
        let hard = (mpc.output_constraints == OutputConstraints::Drop)
            .then(|| SolverPair::new(&layout, 0..layout.n_hard_rows));
        let (n_vars, n_rows) = (layout.n_vars, layout.n_rows);
        let active_set = ActiveSet::new(&layout.p, n_vars, &layout.a, n_rows).ok_or_else(refused)?;
        Ok(Mpc {
            model,
            layout,
            u_max_n: mpc.u_max_n,
            gain,
            full,
            hard,
            active_set,
            qp_solver: mpc.qp_solver,
            policy: mpc.output_constraints,
            fast_path: true,
            prev_state: None,
            u_prev_n: 0.0,
            counts: PathCounts::default(),
            xa: [0.0; XA],
            q: vec![0.0; n_vars],
            b: vec![0.0; n_rows],
            z: vec![0.0; n_vars],
            duals: vec![0.0; n_rows],
            enforced_rows: n_rows,
            az: vec![0.0; n_rows],
            dual_rows: Vec::with_capacity(n_rows),
        })
    }

    /// Turns the unconstrained fast path on or off (off: the QP solver solves every step).
    pub fn set_fast_path(&mut self, enabled: bool) {
        self.fast_path = enabled;
    }

    /// Sets the solver of the constrained steps (`mpc.qp_solver` at start).
    pub fn set_qp_solver(&mut self, solver: QpSolver) {
        self.qp_solver = solver;
    }

    /// Forgets the past: the next step is k = 0 (X(-1) = X(0), u(-1) = 0).
    pub fn reset(&mut self) {
        self.prev_state = None;
        self.u_prev_n = 0.0;
        self.active_set.forget();
    }

    /// Sets the memory of the previous sample, as if the last step had seen `state` and
    /// commanded `force_n`.
    pub fn set_memory(&mut self, state: [f64; 4], force_n: f64) {
        self.prev_state = Some(state);
        self.u_prev_n = force_n;
    }

    pub fn counts(&self) -> PathCounts {
        self.counts
    }

    /// The QP of the last step and its solution.
    pub fn last_qp(&self) -> QpView<'_> {
        QpView {
            layout: &self.layout,
            q: &self.q,
            b: &self.b,
            z: &self.z,
            duals: &self.duals,
            enforced_rows: self.enforced_rows,
        }
    }

    /// One receding-horizon step for the state measured at this sample.
    pub fn step(&mut self, state: &[f64; 4]) -> Result<MpcStep, MpcError> {
        if let Some(index) = state.iter().position(|v| !v.is_finite()) {
            return Err(MpcError::NonFiniteState { index, value: state[index] });
        }
        let prev = self.prev_state.unwrap_or(*state);
        for i in 0..4 {
            self.xa[i] = state[i] - prev[i];
        }
        self.xa[4] = state[0];
        self.xa[5] = state[2];
        self.layout.gradient(&self.xa, &mut self.q);
        self.layout.bounds(&self.xa, self.u_prev_n, &mut self.b);

        let mut step = MpcStep {
            force_n: self.u_prev_n,
            delta_u_n: 0.0,
            path: SolvePath::Unconstrained,
            iterations: 0,
            outputs_dropped: false,
        };
        self.enforced_rows = self.layout.n_rows;
        let unconstrained_ok = self.try_unconstrained();
        if !(self.fast_path && unconstrained_ok) {
            step.path = match self.qp_solver {
                QpSolver::ActiveSet => {
                    self.solve_active_set(&mut step.iterations, &mut step.outputs_dropped).unwrap_or_else(|| {
                        self.counts.active_set_fallbacks += 1;
                        (step.outputs_dropped, self.enforced_rows) = (false, self.layout.n_rows);
                        self.solve_constrained(&mut step.iterations, &mut step.outputs_dropped)
                    })
                }
                QpSolver::Clarabel => self.solve_constrained(&mut step.iterations, &mut step.outputs_dropped),
            };
        }
        match step.path {
            SolvePath::Unconstrained => self.counts.unconstrained += 1,
            SolvePath::ActiveSet => self.counts.active_set += 1,
            SolvePath::Clarabel => self.counts.clarabel += 1,
            SolvePath::Failed => {
                self.counts.failed += 1;
                self.z.fill(0.0);
            }
        }
        if step.outputs_dropped {
            self.counts.outputs_dropped += 1;
        }
        // The constraints hold to solver precision; the clamp makes |u| <= u_max exact.
        let force_n = (self.u_prev_n + self.z[0]).clamp(-self.u_max_n, self.u_max_n);
        step.delta_u_n = force_n - self.u_prev_n;
        step.force_n = force_n;
        self.prev_state = Some(*state);
        self.u_prev_n = force_n;
        Ok(step)
    }

    /// The active-set method on every row (policy "drop": on the input and rate rows alone when
    /// those with the outputs are infeasible); None when it gives no answer, or one whose KKT
    /// residual exceeds [`ACTIVE_SET_KKT_TOLERANCE`].
    fn solve_active_set(&mut self, iterations: &mut u32, dropped: &mut bool) -> Option<SolvePath> {
        let (a, n_rows, n_hard) = (&self.layout.a, self.layout.n_rows, self.layout.n_hard_rows);
        let mut status = self.active_set.solve(a, &self.q, &self.b, n_rows);
        *iterations += self.active_set.iterations();
        if status == ActiveSetStatus::Infeasible && self.policy == OutputConstraints::Drop {
            *dropped = true;
            self.enforced_rows = n_hard;
            status = self.active_set.solve(a, &self.q, &self.b, n_hard);
            *iterations += self.active_set.iterations();
        }
        if status != ActiveSetStatus::Solved {
            return None;
        }
        self.z.copy_from_slice(self.active_set.x());
        self.duals.copy_from_slice(self.active_set.multipliers());
        (self.kkt_residual() <= ACTIVE_SET_KKT_TOLERANCE).then_some(SolvePath::ActiveSet)
    }

    /// [`QpView::kkt_residual`] of the last step's QP, to the bit, in fewer operations: the rows'
    /// products by columns in one vectorized pass, and the terms of a zero dual (every row off
    /// the active set) left out, as adding them changes no bit.
    // Indices, as in the reference, so that both sum in the same order.
    #[allow(clippy::needless_range_loop)]
    pub fn kkt_residual(&mut self) -> f64 {
        let l = &self.layout;
        let (n, rows) = (l.n_vars, self.enforced_rows);
        let (z, q, b, duals) = (&self.z, &self.q, &self.b, &self.duals);
        self.dual_rows.clear();
        self.dual_rows.extend((0..rows).filter(|&k| duals[k] != 0.0));
        let mut worst = 0.0f64;
        let mut objective_scale = 1.0;
        for i in 0..n {
            objective_scale += (q[i] * z[i]).abs();
            for j in 0..n {
                objective_scale += 0.5 * (z[i] * l.p[i * n + j] * z[j]).abs();
            }
        }
        for i in 0..n {
            let mut r = q[i];
            let mut scale = q[i].abs();
            for j in 0..n {
                r += l.p[i * n + j] * z[j];
                scale = scale.max((l.p[i * n + j] * z[j]).abs());
            }
            for &k in &self.dual_rows {
                r += l.a[k * n + i] * duals[k];
                scale = scale.max((l.a[k * n + i] * duals[k]).abs());
            }
            worst = worst.max(r.abs() / (1.0 + scale));
        }
        l.rows_dot(z, &mut self.az);
        // Primal feasibility, -(b - Az) / (1 + |b|), on every row.
        for (b, az) in b[..rows].iter().zip(&self.az) {
            worst = worst.max((az - b) / (1.0 + b.abs()));
        }
        for &k in &self.dual_rows {
            let slack = b[k] - self.az[k];
            worst = worst.max(-duals[k]);
            worst = worst.max((duals[k] * slack).abs() / objective_scale);
        }
        worst
    }

    /// The unconstrained minimizer into `z`; true when it meets every constraint.
    fn try_unconstrained(&mut self) -> bool {
        let nc = self.layout.nc;
        for i in 0..nc {
            self.z[i] = self.gain[i * XA..(i + 1) * XA].iter().zip(&self.xa).map(|(g, x)| g * x).sum();
        }
        for s in &mut self.z[nc..] {
            *s = 0.0;
        }
        self.layout.rows_dot(&self.z, &mut self.az);
        let feasible = self.az.iter().zip(&self.b).all(|(az, b)| *az <= b + 1e-9 * (1.0 + b.abs()));
        if feasible {
            self.duals.fill(0.0);
        }
        feasible
    }

    fn solve_constrained(&mut self, iterations: &mut u32, dropped: &mut bool) -> SolvePath {
        let status = solve_pair(&mut self.full, &self.q, &self.b, iterations, &mut self.counts);
        if let Ok(solver) = status {
            self.z.copy_from_slice(solver.x());
            solver.scatter_duals(&mut self.duals);
            return SolvePath::Clarabel;
        }
        let infeasible = matches!(status, Err(SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible));
        if let (true, Some(hard)) = (infeasible, self.hard.as_mut()) {
            *dropped = true;
            self.enforced_rows = self.layout.n_hard_rows;
            if let Ok(solver) = solve_pair(hard, &self.q, &self.b, iterations, &mut self.counts) {
                self.z.copy_from_slice(solver.x());
                solver.scatter_duals(&mut self.duals);
                return SolvePath::Clarabel;
            }
        }
        self.duals.fill(0.0);
        SolvePath::Failed
    }
}

/// Solves with the fast settings, then with the robust ones if the first did not end "solved".
fn solve_pair<'a>(
    pair: &'a mut SolverPair,
    q: &[f64],
    b: &[f64],
    iterations: &mut u32,
    counts: &mut PathCounts,
) -> Result<&'a RowSetSolver, SolverStatus> {
    let status = pair.fast.solve(q, b);
    *iterations += pair.fast.iterations();
    if status == SolverStatus::Solved {
        return Ok(&pair.fast);
    }
    counts.retries += 1;
    let status = pair.robust.solve(q, b);
    *iterations += pair.robust.iterations();
    if status == SolverStatus::Solved { Ok(&pair.robust) } else { Err(status) }
}
