//! Clarabel, the interior-point backend: each variant's problem in
//! Clarabel's standard form with a fixed sparsity pattern, updated in place
//! every cycle (see the module docs of [`super`]).

use super::*;

/// One Clarabel problem with its fixed pattern (see the module docs for the
/// two forms).
pub(super) struct Problem {
    /// Condensed soft form (x = u − u₀) rather than the hard form (x = u).
    pub(super) soft: bool,
    /// H is dense over u (tasks in the cost): P is updated every cycle.
    pub(super) dense_cost: bool,
    /// Upper-triangular entries of P, column-major: (row, column).
    pub(super) p_entries: Vec<(usize, usize)>,
    pub(super) p_val: Vec<f64>,
    /// Per nonzero of A: its index in the row-major `[J̄; G]` buffer.
    pub(super) dense_index: Vec<usize>,
    pub(super) nzval: Vec<f64>,
    pub(super) q: Vec<f64>,
    pub(super) b: Vec<f64>,
    /// u₀ the soft form's data were built with (u = offset + x); zero for
    /// the hard form.
    pub(super) offset: Vec<f64>,
    pub(super) solver: DefaultSolver<f64>,
}

impl std::fmt::Debug for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Problem")
            .field("soft", &self.soft)
            .field("p_nnz", &self.p_entries.len())
            .field("a_nnz", &self.dense_index.len())
            .finish()
    }
}

/// One QP in Clarabel's standard form, as solved in a cycle (built by
/// [`QpController::clarabel_problem`] for independent checks).
#[derive(Debug, Clone)]
pub struct ClarabelProblem {
    /// P (upper triangle).
    pub p: CscMatrix<f64>,
    /// q.
    pub q: Vec<f64>,
    /// A.
    pub a: CscMatrix<f64>,
    /// b.
    pub b: Vec<f64>,
    /// Cones, in row order.
    pub cones: Vec<SupportedConeT<f64>>,
    /// u = offset + x: zero for the hard form, u₀ for the condensed soft form.
    pub offset: Vec<f64>,
}

pub(super) fn status_of(s: SolverStatus) -> SolverFailure {
    match s {
        SolverStatus::PrimalInfeasible => SolverFailure::PrimalInfeasible,
        SolverStatus::DualInfeasible => SolverFailure::DualInfeasible,
        SolverStatus::AlmostSolved => SolverFailure::AlmostSolved,
        SolverStatus::AlmostPrimalInfeasible => SolverFailure::AlmostPrimalInfeasible,
        SolverStatus::AlmostDualInfeasible => SolverFailure::AlmostDualInfeasible,
        SolverStatus::MaxIterations => SolverFailure::MaxIterations,
        SolverStatus::MaxTime => SolverFailure::MaxTime,
        SolverStatus::NumericalError => SolverFailure::NumericalError,
        SolverStatus::InsufficientProgress => SolverFailure::InsufficientProgress,
        SolverStatus::Unsolved | SolverStatus::Solved | SolverStatus::CallbackTerminated => SolverFailure::Other,
    }
}

/// Builds one Clarabel problem with its fixed pattern (see the module docs
/// for the two forms) and solves its placeholder data once.
#[allow(clippy::too_many_arguments)]
pub(super) fn build_problem(
    soft: bool,
    dense_cost: bool,
    settings: &QpSettings,
    rows: &[Row],
    m: usize,
    n_u: usize,
    n_eta: usize,
    dm: usize,
) -> Result<Problem> {
    let n_in = rows.len();
    // Hard: A = [J̄ 0; G] over x = u. Soft (condensed): A = G.
    let first_row = if soft { m } else { 0 };
    let n_rows = m + n_in - first_row;
    let mut colptr = vec![0usize];
    let mut rowval = Vec::new();
    let mut dense_index = Vec::new();
    for c in 0..n_u {
        for r in first_row..m + n_in {
            let present = if r < m {
                c < n_eta
            } else {
                match rows[r - m] {
                    Row::Box { i, .. } => i == c,
                    Row::Wheel { .. } => c < dm,
                    Row::Obstacle { .. } => c < n_eta,
                    Row::User { .. } => true,
                }
            };
            if present {
                rowval.push(r - first_row);
                dense_index.push(r * n_u + c);
            }
        }
        colptr.push(rowval.len());
    }
    let nnz = rowval.len();
    // Initial values: ones in the pattern (never solved as such).
    let a = CscMatrix::new(n_rows, n_u, colptr, rowval, vec![1.0; nnz]);
    // P: diagonal Q (hard), or dense upper triangle over η (soft).
    let mut p_entries = Vec::new();
    let mut p_colptr = vec![0usize];
    for c in 0..n_u {
        for r in 0..=c {
            if r == c || dense_cost || (soft && c < n_eta) {
                p_entries.push((r, c));
            }
        }
        p_colptr.push(p_entries.len());
    }
    let p_val: Vec<f64> = p_entries
        .iter()
        .map(|&(r, c)| if r == c { settings.weights[c] } else { 0.0 })
        .collect();
    let p = CscMatrix::new(
        n_u,
        n_u,
        p_colptr,
        p_entries.iter().map(|e| e.0).collect(),
        p_val.clone(),
    );
    let q = vec![0.0; n_u];
    let b = vec![1.0; n_rows];
    let mut cones = Vec::new();
    if !soft {
        cones.push(SupportedConeT::ZeroConeT(m));
    }
    if n_in > 0 {
        cones.push(SupportedConeT::NonnegativeConeT(n_in));
    }
    let s = &settings.solver;
    let cl = DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .equilibrate_enable(s.equilibrate)
        .tol_gap_abs(s.tol_gap_abs)
        .tol_gap_rel(s.tol_gap_rel)
        .tol_feas(s.tol_feas)
        .max_iter(s.max_iter)
        .time_limit(s.time_limit)
        .iterative_refinement_enable(s.iterative_refinement)
        .build()
        .map_err(|e| Error::SolverSetup { reason: e.to_string() })?;
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, cl).map_err(|e| Error::SolverSetup {
        reason: format!("Clarabel: {e}"),
    })?;
    // One solve of the placeholder data at construction: Clarabel's
    // first solve allocates its timer tables, which must not happen
    // inside a control cycle.
    solver.solve();
    Ok(Problem {
        soft,
        dense_cost,
        p_entries,
        p_val,
        dense_index,
        nzval: vec![0.0; nnz],
        q,
        b,
        offset: vec![0.0; n_u],
        solver,
    })
}

impl QpController {
    /// The primary problem of the last cycle in Clarabel form, for building
    /// an independent solver (tests, debugging): solving it gives
    /// `u = offset + x`. Allocates.
    pub fn clarabel_problem(&self) -> ClarabelProblem {
        let p = &self.primary;
        let n_u = self.u_prev.len();
        let first_row = if p.soft { self.tr.task.dim() } else { 0 };
        let n_rows = self.tr.task.dim() + self.rows.len() - first_row;
        let mut colptr = vec![0usize];
        let mut rowval = vec![];
        let mut k = 0;
        for c in 0..n_u {
            while k < p.dense_index.len() && (p.dense_index[k] % n_u) == c {
                rowval.push(p.dense_index[k] / n_u - first_row);
                k += 1;
            }
            colptr.push(rowval.len());
        }
        let a = CscMatrix::new(n_rows, n_u, colptr, rowval, p.nzval.clone());
        let mut p_colptr = vec![0usize];
        for c in 0..n_u {
            p_colptr.push(p_colptr[c] + p.p_entries.iter().filter(|e| e.1 == c).count());
        }
        let pm = CscMatrix::new(
            n_u,
            n_u,
            p_colptr,
            p.p_entries.iter().map(|e| e.0).collect(),
            p.p_val.clone(),
        );
        let mut cones = vec![];
        if !p.soft {
            cones.push(SupportedConeT::ZeroConeT(self.tr.task.dim()));
        }
        if !self.rows.is_empty() {
            cones.push(SupportedConeT::NonnegativeConeT(self.rows.len()));
        }
        ClarabelProblem {
            p: pm,
            q: p.q.clone(),
            a,
            b: p.b.clone(),
            cones,
            offset: p.offset.clone(),
        }
    }

    /// Writes P, A, q, b of a Clarabel problem from J̄, the selected rows
    /// of G and h, c (and u₀ for the soft form, which `self.u0` must hold),
    /// solves it and writes `u = offset + x` into the command.
    pub(super) fn solve_clarabel(&mut self, soft: bool, sel: Selection) -> SolverStatus {
        let m = self.tr.task.dim();
        let n_u = self.u_prev.len();
        let n_eta = self.tr.grad.len();
        let n_in = self.rows.len();
        self.clarabel_called = true;
        self.clarabel_solves += 1;
        let (h, keep): (&[f64], Option<&[bool]>) = match sel {
            Selection::All => (&self.h, None),
            Selection::NoAcceleration => (&self.h_free, None),
            Selection::Relaxed => (&self.h_relaxed, None),
            Selection::BoxOnly => (&self.h_box, Some(&self.box_rows)),
        };
        // Rows left out, or without a finite bound, are zero with h = 1.
        for r in 0..n_in {
            let kept = keep.is_none_or(|k| k[r]) && h[r].is_finite();
            for c in 0..n_u {
                self.g_sel[r * n_u + c] = if kept { self.g[r * n_u + c] } else { 0.0 };
            }
            self.h_sel[r] = if kept { h[r] } else { 1.0 };
        }
        for i in 0..m {
            for c in 0..n_eta {
                self.a_dense[i * n_u + c] = self.tr.jt[(i, c)];
            }
        }
        self.a_dense[m * n_u..(m + n_in) * n_u].copy_from_slice(&self.g_sel);
        let problem = if soft && !self.primary.soft {
            self.soft.as_mut().expect("a hard primary problem has a soft fallback")
        } else {
            &mut self.primary
        };
        for (v, &k) in problem.nzval.iter_mut().zip(&problem.dense_index) {
            *v = self.a_dense[k];
        }
        // P: the upper triangle of the dense H of the attempt's variant.
        for (v, &(r, c)) in problem.p_val.iter_mut().zip(&problem.p_entries) {
            *v = self.hess[r * n_u + c];
        }
        if problem.soft {
            problem.offset.copy_from_slice(&self.u0);
            for (r, b) in problem.b.iter_mut().enumerate() {
                let g = &self.g_sel[r * n_u..(r + 1) * n_u];
                *b = self.h_sel[r] - g.iter().zip(&problem.offset).map(|(a, u)| a * u).sum::<f64>();
            }
        } else {
            problem.offset.iter_mut().for_each(|v| *v = 0.0);
            problem.q.iter_mut().for_each(|v| *v = 0.0);
            problem.q.copy_from_slice(&self.f);
            problem.b[..m].copy_from_slice(&self.tr.b);
            problem.b[m..].copy_from_slice(&self.h_sel);
        }
        let finite = problem
            .p_val
            .iter()
            .chain(&problem.nzval)
            .chain(&problem.q)
            .chain(&problem.b)
            .all(|v| v.is_finite());
        let ok = finite
            && ((!problem.soft && !problem.dense_cost) || problem.solver.update_P(&problem.p_val).is_ok())
            && problem.solver.update_A(&problem.nzval).is_ok()
            && problem.solver.update_q(&problem.q).is_ok()
            && problem.solver.update_b(&problem.b).is_ok();
        if !ok {
            self.cmd.u.iter_mut().for_each(|v| *v = f64::NAN);
            return SolverStatus::Unsolved;
        }
        problem.solver.solve();
        let status = problem.solver.solution.status;
        let x = &problem.solver.solution.x[..n_u];
        for ((u, x), u0) in self.cmd.u.iter_mut().zip(x).zip(&problem.offset) {
            *u = u0 + x;
        }
        self.iterations = problem.solver.solution.iterations;
        status
    }
}
