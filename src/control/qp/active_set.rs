//! A dense dual active-set solver for strictly convex QPs (the method of
//! Goldfarb and Idnani), allocation-free after construction.
//!
//! ```text
//!  minimise   ½ xᵀ H x + fᵀ x          H symmetric positive definite (n × n)
//!  subject to A x = b                   m_e equality rows
//!             G x ≤ h                   m_i inequality rows
//! ```
//!
//! The method starts at the unconstrained minimiser `x = −H⁻¹f`, which is
//! dual feasible (no multiplier yet), adds the equality rows, then repeatedly
//! adds the most violated inequality row (violations measured on rows
//! normalised to ‖G_r‖ = 1, i.e. as distances in x-space). Each addition
//! moves x along the primal direction `z = J₂J₂ᵀn` and the multipliers along
//! the dual direction `r = R⁻¹J₁ᵀn`, where `L⁻¹N = Q̃[R; 0]` is the QR
//! factorisation of the active normals N in the metric of `H = LLᵀ` and
//! `J = L⁻ᵀQ̃`. When a multiplier would become negative first, its row
//! leaves the active set (a partial step) and the same row is tried again.
//! Additions and removals update J and R with Givens rotations in O(n²).
//!
//! Properties (Goldfarb & Idnani 1983; Nocedal & Wright, *Numerical
//! Optimization*, §16.5):
//!
//! * the dual objective increases strictly from one active set to the next,
//!   so no active set repeats and the method terminates;
//! * linearly dependent rows are handled by the removal step;
//! * infeasibility is detected: when the violated row's normal lies in the
//!   span of the active normals and no active multiplier can decrease, the
//!   multipliers `y = (−r, 1)` are a Farkas certificate (`Σ y_j n_j = 0`,
//!   `Σ y_j d_j > 0` with y ≥ 0 on the inequality rows). The certificate is
//!   checked on the data before [`Outcome::Infeasible`] is returned. When
//!   instead `Σ y_j d_j` is zero up to that check's tolerance, the row is
//!   implied by the active rows and its violation is their rounding: the
//!   row is set aside (until the active set next loses a row) rather than
//!   reported as an unconfirmed infeasibility.
//!
//! When no row is violated, x and the multipliers get one step of
//! iterative refinement on the active set and the rows are checked again
//! (a row may hold only by the rounding of x); the answer is what holds
//! after a refinement.
//!
//! In floating point a cap on the iterations guards against cycling on
//! degenerate problems; reaching it returns [`Outcome::Failed`]. Whatever
//! the outcome, the caller checks the returned point against the KKT
//! conditions (see [`super::Certificate`]); this solver only proposes.

/// The result of [`DualActiveSet::solve`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Every included row holds (to [`DualActiveSet::ROW_TOLERANCE`],
    /// normalised, or, for a row implied by the active rows, to the Farkas
    /// check's tolerance) and every inequality multiplier is ≥ 0: x is the
    /// minimiser.
    Optimal,
    /// The rows cannot all hold: a Farkas certificate was found and checked.
    Infeasible,
    /// No answer: H is not positive definite, the data are not finite, the
    /// iteration cap was reached, or an infeasibility could not be
    /// confirmed.
    Failed(FailReason),
}

/// Why [`DualActiveSet::solve`] gave no answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FailReason {
    /// H is not numerically positive definite (or not finite).
    NotPositiveDefinite,
    /// A value became non-finite.
    NonFinite,
    /// The iteration cap was reached.
    IterationCap,
    /// A row seemed infeasible but the Farkas certificate did not hold.
    UnconfirmedInfeasibility,
    /// More rows or variables than the solver was built for.
    Capacity,
}

/// What [`DualActiveSet::confirm_infeasible`] found for a dependent row
/// that no active multiplier can make room for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Verdict {
    /// The Farkas certificate holds: the rows cannot all hold.
    Infeasible,
    /// The row's normal is the combination of the active normals, and so
    /// (up to the certificate's tolerance) is its right-hand side: the row
    /// holds wherever the active rows do.
    Consistent,
    /// The normal is not numerically the combination.
    Unconfirmed,
}

/// Which constraint an active-set entry is.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Entry {
    /// Equality row i, entered with sign σ (σ aᵢᵀx ≥ σ bᵢ while adding).
    Equality(usize, f64),
    /// Inequality row r (−g_rᵀx ≥ −h_r).
    Inequality(usize),
}

/// Workspace of the solver, sized at construction.
#[derive(Debug, Clone)]
pub struct DualActiveSet {
    n: usize,
    cap_eq: usize,
    cap_in: usize,
    /// Cholesky factor of H (lower, row-major n × n).
    l: Vec<f64>,
    /// Jᵀ with J = L⁻ᵀQ̃, row-major n × n: row k is column k of J.
    jt: Vec<f64>,
    /// R (upper triangle, row-major n × n): column k for active entry k.
    r: Vec<f64>,
    d: Vec<f64>,
    z: Vec<f64>,
    dir: Vec<f64>,
    normal: Vec<f64>,
    x: Vec<f64>,
    entries: Vec<Entry>,
    mult: Vec<f64>,
    in_active: Vec<bool>,
    /// Inequality rows set aside since the last removal: dependent on the
    /// active rows and implied by them up to rounding (see
    /// [`Verdict::Consistent`]).
    set_aside: Vec<bool>,
    row_norm: Vec<f64>,
    /// Per inequality row: the violation above which it is added
    /// (normalised), or infinity when the row takes no part.
    row_tol: Vec<f64>,
    lambda: Vec<f64>,
    nu: Vec<f64>,
    iterations: usize,
    /// (m_e, m_i) of the last solve.
    last_rows: (usize, usize),
}

impl DualActiveSet {
    /// Normalised violation `(g_rᵀx − h_r)/‖g_r‖` above which an
    /// inequality row is added, scaled by `1 + |h_r|/‖g_r‖`.
    pub const ROW_TOLERANCE: f64 = 1e-10;

    /// A row whose normal keeps less than this fraction of its H⁻¹-norm
    /// outside the span of the active normals counts as dependent on them.
    pub const DEPENDENCE_TOLERANCE: f64 = 1e-9;

    /// A workspace for n variables, at most `max_equalities` equality rows
    /// and `max_inequalities` inequality rows.
    pub fn new(n: usize, max_equalities: usize, max_inequalities: usize) -> Self {
        DualActiveSet {
            n,
            cap_eq: max_equalities,
            cap_in: max_inequalities,
            l: vec![0.0; n * n],
            jt: vec![0.0; n * n],
            r: vec![0.0; n * n],
            d: vec![0.0; n],
            z: vec![0.0; n],
            dir: vec![0.0; n],
            normal: vec![0.0; n],
            x: vec![0.0; n],
            entries: Vec::with_capacity(n),
            mult: Vec::with_capacity(n + 1),
            in_active: vec![false; max_inequalities],
            set_aside: vec![false; max_inequalities],
            row_norm: vec![0.0; max_inequalities],
            row_tol: vec![f64::INFINITY; max_inequalities],
            lambda: vec![0.0; max_inequalities],
            nu: vec![0.0; max_equalities],
            iterations: 0,
            last_rows: (0, 0),
        }
    }

    /// Number of variables.
    pub fn n(&self) -> usize {
        self.n
    }

    /// The last solution (meaningful after [`Outcome::Optimal`]).
    pub fn x(&self) -> &[f64] {
        &self.x
    }

    /// Multipliers of the inequality rows of the last solve (length m_i;
    /// zero for inactive rows): `Hx + f + Aᵀν + Gᵀλ = 0`, λ ≥ 0.
    pub fn lambda(&self) -> &[f64] {
        &self.lambda[..self.last_rows.1]
    }

    /// Multipliers of the equality rows of the last solve (length m_e).
    pub fn nu(&self) -> &[f64] {
        &self.nu[..self.last_rows.0]
    }

    /// Number of inequality rows active at the last solution.
    pub fn active_inequalities(&self) -> usize {
        self.entries
            .iter()
            .filter(|e| matches!(e, Entry::Inequality(_)))
            .count()
    }

    /// Additions and removals of the last solve.
    pub fn iterations(&self) -> usize {
        self.iterations
    }

    /// Solves the QP. `hess`: H row-major n × n (symmetric; the lower
    /// triangle is read); `f`: length n; `a`: m_e × n row-major with `b`
    /// (length m_e); `g`: m_i × n row-major with `h` (length m_i); `include`:
    /// which inequality rows take part (`None`: all). A row of G that is
    /// zero is left out when `h_r ≥ 0` and makes the problem infeasible
    /// otherwise.
    #[allow(clippy::too_many_arguments)]
    pub fn solve(
        &mut self,
        hess: &[f64],
        f: &[f64],
        a: &[f64],
        b: &[f64],
        g: &[f64],
        h: &[f64],
        include: Option<&[bool]>,
    ) -> Outcome {
        let n = self.n;
        let (m_e, m_i) = (b.len(), h.len());
        self.iterations = 0;
        self.last_rows = (m_e.min(self.cap_eq), m_i.min(self.cap_in));
        self.entries.clear();
        self.mult.clear();
        if m_e > self.cap_eq
            || m_i > self.cap_in
            || hess.len() != n * n
            || f.len() != n
            || a.len() != m_e * n
            || g.len() != m_i * n
            || include.is_some_and(|v| v.len() != m_i)
        {
            return Outcome::Failed(FailReason::Capacity);
        }
        self.lambda[..m_i].iter_mut().for_each(|v| *v = 0.0);
        self.nu[..m_e].iter_mut().for_each(|v| *v = 0.0);
        self.in_active[..m_i].iter_mut().for_each(|v| *v = false);
        self.set_aside[..m_i].iter_mut().for_each(|v| *v = false);
        if !(hess.iter().all(|v| v.is_finite())
            && f.iter().all(|v| v.is_finite())
            && a.iter().all(|v| v.is_finite())
            && b.iter().all(|v| v.is_finite()))
        {
            return Outcome::Failed(FailReason::NonFinite);
        }
        if !self.factor(hess) {
            return Outcome::Failed(FailReason::NotPositiveDefinite);
        }
        // x = −H⁻¹f = −J Jᵀ f (zero when f is).
        self.x.iter_mut().for_each(|v| *v = 0.0);
        if f.iter().any(|v| *v != 0.0) {
            for (d, col) in self.d.iter_mut().zip(self.jt.chunks_exact(n)) {
                *d = dot(col, f);
            }
            for (d, col) in self.d.iter().zip(self.jt.chunks_exact(n)) {
                for (x, c) in self.x.iter_mut().zip(col) {
                    *x -= d * c;
                }
            }
        }
        let included = |r: usize| include.is_none_or(|v| v[r]);
        for r in 0..m_i {
            let gr = &g[r * n..(r + 1) * n];
            self.row_norm[r] = gr.iter().map(|v| v * v).sum::<f64>().sqrt();
            if included(r) && !(self.row_norm[r].is_finite() && h[r].is_finite()) {
                if h[r] == f64::INFINITY && self.row_norm[r].is_finite() {
                    continue;
                }
                return Outcome::Failed(FailReason::NonFinite);
            }
            if included(r) && self.row_norm[r] == 0.0 && h[r] < 0.0 {
                return Outcome::Infeasible;
            }
            let norm = self.row_norm[r];
            self.row_tol[r] = if included(r) && norm > 0.0 && h[r] != f64::INFINITY {
                Self::ROW_TOLERANCE * (1.0 + h[r].abs() / norm)
            } else {
                f64::INFINITY
            };
        }
        let cap = 4 * (n + m_i + m_e) + 20;
        let mut next_eq = 0;
        // Whether x has been refined since the last addition.
        let mut refined = false;
        loop {
            // Step 1: the next row to add.
            let (entry, mut slack) = if next_eq < m_e {
                let i = next_eq;
                next_eq += 1;
                let ai = &a[i * n..(i + 1) * n];
                let s = dot(ai, &self.x) - b[i];
                let sigma = if s > 0.0 { -1.0 } else { 1.0 };
                (Entry::Equality(i, sigma), sigma * s)
            } else {
                let mut best: Option<(usize, f64)> = None;
                for (r, gr) in g.chunks_exact(n).enumerate() {
                    let tol = self.row_tol[r];
                    if tol == f64::INFINITY || self.in_active[r] || self.set_aside[r] {
                        continue;
                    }
                    let scaled = (dot(gr, &self.x) - h[r]) / self.row_norm[r];
                    if scaled > tol && best.is_none_or(|(_, s)| scaled > s) {
                        best = Some((r, scaled));
                    }
                }
                match best {
                    None if refined => break,
                    None => {
                        // Every row holds: refine x on the active set, and
                        // look again (a row may hold only by x's rounding).
                        self.refine(hess, f, a, b, g, h);
                        refined = true;
                        continue;
                    }
                    Some((r, _)) => (Entry::Inequality(r), h[r] - dot(&g[r * n..(r + 1) * n], &self.x)),
                }
            };
            self.load_normal(entry, a, g);
            let mut t_total = 0.0;
            // Step 2: move until the row is active (or proved infeasible).
            loop {
                self.iterations += 1;
                if self.iterations > cap {
                    return Outcome::Failed(FailReason::IterationCap);
                }
                let q = self.entries.len();
                for (d, col) in self.d.iter_mut().zip(self.jt.chunks_exact(n)) {
                    *d = dot(col, &self.normal);
                }
                let dnorm = self.d.iter().map(|v| v * v).sum::<f64>().sqrt();
                let d2 = self.d[q..].iter().map(|v| v * v).sum::<f64>();
                let dependent = d2.sqrt() <= Self::DEPENDENCE_TOLERANCE * dnorm;
                self.z.iter_mut().for_each(|v| *v = 0.0);
                if !dependent {
                    for (d, col) in self.d[q..].iter().zip(self.jt[q * n..].chunks_exact(n)) {
                        for (z, c) in self.z.iter_mut().zip(col) {
                            *z += d * c;
                        }
                    }
                }
                // r = R⁻¹ d₁ (back substitution).
                for i in (0..q).rev() {
                    let mut v = self.d[i];
                    for k in i + 1..q {
                        v -= self.r[i * n + k] * self.dir[k];
                    }
                    self.dir[i] = v / self.r[i * n + i];
                }
                let mut t1 = f64::INFINITY;
                let mut leave = None;
                for k in 0..q {
                    if matches!(self.entries[k], Entry::Inequality(_)) && self.dir[k] > 0.0 {
                        let ratio = self.mult[k] / self.dir[k];
                        if ratio < t1 {
                            (t1, leave) = (ratio, Some(k));
                        }
                    }
                }
                let t2 = if dependent { f64::INFINITY } else { -slack / d2 };
                if t1 == f64::INFINITY && t2 == f64::INFINITY {
                    if let Entry::Equality(_, _) = entry
                        && slack.abs() <= Self::ROW_TOLERANCE * (1.0 + self.normal_rhs(entry, b, h).abs())
                    {
                        // A dependent equality row that already holds.
                        break;
                    }
                    match (self.confirm_infeasible(entry, a, b, g, h), entry) {
                        (Verdict::Infeasible, _) => return Outcome::Infeasible,
                        (Verdict::Consistent, Entry::Inequality(r)) => {
                            // Implied by the active rows: its violation is
                            // their rounding (e.g. a row through the only
                            // feasible point, off by 10⁻¹⁰ after an
                            // ill-conditioned equality solve). Set aside
                            // until the active set loses a row.
                            self.set_aside[r] = true;
                            break;
                        }
                        _ => return Outcome::Failed(FailReason::UnconfirmedInfeasibility),
                    }
                }
                let t = t1.min(t2);
                if !t.is_finite() {
                    return Outcome::Failed(FailReason::NonFinite);
                }
                if t2.is_finite() {
                    for i in 0..n {
                        self.x[i] += t * self.z[i];
                    }
                }
                for k in 0..q {
                    self.mult[k] -= t * self.dir[k];
                }
                t_total += t;
                slack = dot(&self.normal, &self.x) - self.normal_rhs(entry, b, h);
                if t2 <= t1 {
                    self.add(entry, t_total);
                    refined = false;
                    break;
                }
                let k = leave.expect("a finite partial step has a leaving row");
                self.drop_entry(k);
                // What the set-aside rows were implied by may be gone.
                self.set_aside[..m_i].iter_mut().for_each(|v| *v = false);
            }
        }
        if !self.x.iter().all(|v| v.is_finite()) {
            return Outcome::Failed(FailReason::NonFinite);
        }
        for (k, e) in self.entries.iter().enumerate() {
            match *e {
                Entry::Equality(i, sigma) => self.nu[i] = -sigma * self.mult[k],
                Entry::Inequality(r) => self.lambda[r] = self.mult[k].max(0.0),
            }
        }
        Outcome::Optimal
    }

    /// One step of iterative refinement of x and the multipliers on the
    /// current active set. With N the active normals (`nᵀx ≥ d` form), the
    /// equality-constrained minimiser satisfies `Hx + f = N u`, `Nᵀx = d`;
    /// from the residuals of the current x the correction is
    /// `δx = −J₂J₂ᵀ(Hx + f) + J₁R⁻ᵀ(d − Nᵀx)`, and then
    /// `u = R⁻¹J₁ᵀ(Hx + f)` (as `J₁ᵀN = R`, `J₂ᵀN = 0`).
    ///
    /// x is built as −J Jᵀf plus steps along `z = J₂J₂ᵀn`, whose rounding
    /// lies in any direction, stiff ones included: with an ill-conditioned
    /// H (κ ~ 10⁹, the soft task's) that left x 5·10⁻⁷ (relative) from the
    /// minimiser and `Hx + f` off the span of the active normals by 6·10⁻⁸
    /// of its size, above the certificate's 10⁻⁸. No allocation.
    #[allow(clippy::too_many_arguments)]
    fn refine(&mut self, hess: &[f64], f: &[f64], a: &[f64], b: &[f64], g: &[f64], h: &[f64]) {
        let n = self.n;
        let q = self.entries.len();
        let gradient = |s: &Self, i: usize| f[i] + (0..n).map(|k| hess[i * n + k] * s.x[k]).sum::<f64>();
        for i in 0..n {
            self.z[i] = gradient(self, i);
        }
        // Constraint residuals c_k = d_k − n_kᵀx, then w = R⁻ᵀc (forward
        // substitution; Rᵀ is lower triangular), in `dir`.
        for k in 0..q {
            let e = self.entries[k];
            self.load_normal(e, a, g);
            self.dir[k] = self.normal_rhs(e, b, h) - dot(&self.normal, &self.x);
        }
        for k in 0..q {
            let mut v = self.dir[k];
            for i in 0..k {
                v -= self.r[i * n + k] * self.dir[i];
            }
            self.dir[k] = v / self.r[k * n + k];
        }
        // d₂ = J₂ᵀ(Hx + f).
        for k in q..n {
            self.d[k] = (0..n).map(|i| self.jt[k * n + i] * self.z[i]).sum();
        }
        for i in 0..n {
            let from_null: f64 = (q..n).map(|k| self.jt[k * n + i] * self.d[k]).sum();
            let from_rows: f64 = (0..q).map(|k| self.jt[k * n + i] * self.dir[k]).sum();
            self.x[i] += from_rows - from_null;
        }
        // u = R⁻¹J₁ᵀ(Hx + f) at the refined x (back substitution).
        for i in 0..n {
            self.z[i] = gradient(self, i);
        }
        for k in 0..q {
            self.d[k] = (0..n).map(|i| self.jt[k * n + i] * self.z[i]).sum();
        }
        for i in (0..q).rev() {
            let mut v = self.d[i];
            for k in i + 1..q {
                v -= self.r[i * n + k] * self.mult[k];
            }
            self.mult[i] = v / self.r[i * n + i];
        }
    }

    /// H = LLᵀ and J = L⁻ᵀ. False when H is not positive definite.
    fn factor(&mut self, hess: &[f64]) -> bool {
        let n = self.n;
        self.l.iter_mut().for_each(|v| *v = 0.0);
        for c in 0..n {
            let mut d = hess[c * n + c];
            for k in 0..c {
                d -= self.l[c * n + k] * self.l[c * n + k];
            }
            if !(d > 1e-14 * hess[c * n + c].abs() && d > 0.0 && d.is_finite()) {
                return false;
            }
            let d = d.sqrt();
            self.l[c * n + c] = d;
            for i in c + 1..n {
                let mut v = hess[i * n + c];
                for k in 0..c {
                    v -= self.l[i * n + k] * self.l[c * n + k];
                }
                self.l[i * n + c] = v / d;
            }
        }
        // J = L⁻ᵀ, so Jᵀ = L⁻¹: forward substitution row by row,
        // (L⁻¹)_ic = (δ_ic − Σ_{c≤k<i} L_ik (L⁻¹)_kc) / L_ii.
        self.jt.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..n {
            for c in 0..=i {
                let mut v = if i == c { 1.0 } else { 0.0 };
                for k in c..i {
                    v -= self.l[i * n + k] * self.jt[k * n + c];
                }
                self.jt[i * n + c] = v / self.l[i * n + i];
            }
        }
        self.r.iter_mut().for_each(|v| *v = 0.0);
        true
    }

    /// The normal n of an entry, as the row `nᵀx ≥ d` is written, into
    /// `self.normal`.
    fn load_normal(&mut self, e: Entry, a: &[f64], g: &[f64]) {
        let n = self.n;
        match e {
            Entry::Equality(i, sigma) => {
                for c in 0..n {
                    self.normal[c] = sigma * a[i * n + c];
                }
            }
            Entry::Inequality(r) => {
                for c in 0..n {
                    self.normal[c] = -g[r * n + c];
                }
            }
        }
    }

    /// d of `nᵀx ≥ d` for an entry.
    fn normal_rhs(&self, e: Entry, b: &[f64], h: &[f64]) -> f64 {
        match e {
            Entry::Equality(i, sigma) => sigma * b[i],
            Entry::Inequality(r) => -h[r],
        }
    }

    /// Adds the entry whose normal is in `self.normal` (d = Jᵀn in
    /// `self.d`) with multiplier `mult`.
    fn add(&mut self, e: Entry, mult: f64) {
        let n = self.n;
        let q = self.entries.len();
        for k in (q + 1..n).rev() {
            let (c, s, rho) = givens(self.d[k - 1], self.d[k]);
            self.d[k - 1] = rho;
            self.d[k] = 0.0;
            if s != 0.0 {
                rotate(&mut self.jt, n, k - 1, c, s);
            }
        }
        for i in 0..=q {
            self.r[i * n + q] = self.d[i];
        }
        for i in q + 1..n {
            self.r[i * n + q] = 0.0;
        }
        self.entries.push(e);
        self.mult.push(mult);
        if let Entry::Inequality(r) = e {
            self.in_active[r] = true;
        }
    }

    /// Removes active entry k, restoring R to triangular form.
    fn drop_entry(&mut self, k: usize) {
        let n = self.n;
        let q = self.entries.len();
        if let Entry::Inequality(r) = self.entries[k] {
            self.in_active[r] = false;
        }
        self.entries.remove(k);
        self.mult.remove(k);
        for col in k..q - 1 {
            for i in 0..=col + 1 {
                self.r[i * n + col] = self.r[i * n + col + 1];
            }
        }
        for i in 0..n {
            self.r[i * n + q - 1] = 0.0;
        }
        for col in k..q - 1 {
            let (c, s, rho) = givens(self.r[col * n + col], self.r[(col + 1) * n + col]);
            self.r[col * n + col] = rho;
            self.r[(col + 1) * n + col] = 0.0;
            if s == 0.0 {
                continue;
            }
            for c2 in col + 1..q - 1 {
                let (x, y) = (self.r[col * n + c2], self.r[(col + 1) * n + c2]);
                self.r[col * n + c2] = c * x + s * y;
                self.r[(col + 1) * n + c2] = -s * x + c * y;
            }
            rotate(&mut self.jt, n, col, c, s);
        }
    }

    /// Checks the Farkas certificate `y = (−r, 1)` of an infeasible row:
    /// `‖Σ y_j n_j‖∞` small against `Σ |y_j| ‖n_j‖∞` and `Σ y_j d_j > 0`
    /// clearly; `dir` holds r for the active entries. With the residual
    /// small but the gap not clearly positive the row is implied by the
    /// active rows up to rounding ([`Verdict::Consistent`]).
    fn confirm_infeasible(&mut self, p: Entry, a: &[f64], b: &[f64], g: &[f64], h: &[f64]) -> Verdict {
        let n = self.n;
        let q = self.entries.len();
        // Residual n_p − Σ r_k n_k, into z; scale Σ |y| ‖n‖∞.
        self.z.copy_from_slice(&self.normal);
        let mut scale = self.normal.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        let mut gap = self.normal_rhs(p, b, h);
        let mut gap_scale = gap.abs();
        for k in 0..q {
            let rk = self.dir[k];
            self.load_normal(self.entries[k], a, g);
            for c in 0..n {
                self.z[c] -= rk * self.normal[c];
            }
            scale += rk.abs() * self.normal.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
            let dk = self.normal_rhs(self.entries[k], b, h);
            gap -= rk * dk;
            gap_scale += (rk * dk).abs();
        }
        let residual = self.z.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        if residual > 1e-9 * scale {
            Verdict::Unconfirmed
        } else if gap > 1e-9 * (1.0 + gap_scale) {
            Verdict::Infeasible
        } else {
            Verdict::Consistent
        }
    }
}

/// Rows `a` and `a + 1` of the row-major `m` (row length n) ←
/// `[c s; −s c]` times them.
fn rotate(m: &mut [f64], n: usize, a: usize, c: f64, s: f64) {
    let (first, second) = m[a * n..(a + 2) * n].split_at_mut(n);
    for (x, y) in first.iter_mut().zip(second.iter_mut()) {
        let (u, v) = (*x, *y);
        *x = c * u + s * v;
        *y = -s * u + c * v;
    }
}

/// `(c, s, ρ)` with `[c s; −s c]·(a, b) = (ρ, 0)`.
fn givens(a: f64, b: f64) -> (f64, f64, f64) {
    if b == 0.0 {
        return (1.0, 0.0, a);
    }
    // Plain √(a² + b²): the values here are far from overflow, and hypot's
    // extra care costs a tenth of the solve.
    let rho = (a * a + b * b).sqrt();
    (a / rho, b / rho, rho)
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn identity(n: usize) -> Vec<f64> {
        let mut h = vec![0.0; n * n];
        for i in 0..n {
            h[i * n + i] = 1.0;
        }
        h
    }

    #[test]
    fn projection_onto_a_dependent_set_of_rows() {
        // Project (2, 2) onto u₁ ≤ 1, u₂ ≤ 1, u₁ + u₂ ≤ 1.5: (0.75, 0.75),
        // only the third row active with λ = 1.25.
        let mut s = DualActiveSet::new(2, 0, 3);
        let g = [1.0, 0.0, 0.0, 1.0, 1.0, 1.0];
        let h = [1.0, 1.0, 1.5];
        let out = s.solve(&identity(2), &[-2.0, -2.0], &[], &[], &g, &h, None);
        assert_eq!(out, Outcome::Optimal);
        assert!(
            (s.x()[0] - 0.75).abs() < 1e-14 && (s.x()[1] - 0.75).abs() < 1e-14,
            "{:?}",
            s.x()
        );
        assert!((s.lambda()[2] - 1.25).abs() < 1e-14 && s.lambda()[0] == 0.0 && s.lambda()[1] == 0.0);
    }

    #[test]
    fn contradictory_rows_are_infeasible() {
        // u₁ ≤ −1 and −u₁ ≤ −1 (u₁ ≥ 1).
        let mut s = DualActiveSet::new(2, 0, 2);
        let g = [1.0, 0.0, -1.0, 0.0];
        let out = s.solve(&identity(2), &[-2.0, -2.0], &[], &[], &g, &[-1.0, -1.0], None);
        assert_eq!(out, Outcome::Infeasible);
    }

    #[test]
    fn equality_rows_and_an_inequality() {
        // min ½‖x‖² s.t. x₁ + x₂ + x₃ = 3, x₁ ≤ 0.5: x = (0.5, 1.25, 1.25).
        let mut s = DualActiveSet::new(3, 1, 1);
        let out = s.solve(
            &identity(3),
            &[0.0; 3],
            &[1.0, 1.0, 1.0],
            &[3.0],
            &[1.0, 0.0, 0.0],
            &[0.5],
            None,
        );
        assert_eq!(out, Outcome::Optimal);
        let x = s.x();
        assert!((x[0] - 0.5).abs() < 1e-14 && (x[1] - 1.25).abs() < 1e-14 && (x[2] - 1.25).abs() < 1e-14);
        // Stationarity x + ν a + λ g = 0: ν = −1.25, λ = 0.75.
        assert!((s.nu()[0] + 1.25).abs() < 1e-14 && (s.lambda()[0] - 0.75).abs() < 1e-14);
    }

    #[test]
    fn inconsistent_equalities_are_infeasible() {
        let mut s = DualActiveSet::new(2, 2, 0);
        let a = [1.0, 1.0, 2.0, 2.0];
        assert_eq!(
            s.solve(&identity(2), &[0.0; 2], &a, &[1.0, 3.0], &[], &[], None),
            Outcome::Infeasible
        );
        // Consistent but dependent: solved.
        assert_eq!(
            s.solve(&identity(2), &[0.0; 2], &a, &[1.0, 2.0], &[], &[], None),
            Outcome::Optimal
        );
        assert!((s.x()[0] - 0.5).abs() < 1e-14 && (s.x()[1] - 0.5).abs() < 1e-14);
    }

    #[test]
    fn excluded_rows_and_zero_rows() {
        let mut s = DualActiveSet::new(2, 0, 3);
        let g = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        let h = [1.0, 1.0, -5.0];
        // Row 2 excluded: only u₁ ≤ 1 binds; the zero row with h = 1 is left out.
        let out = s.solve(
            &identity(2),
            &[-2.0, -2.0],
            &[],
            &[],
            &g,
            &h,
            Some(&[true, true, false]),
        );
        assert_eq!(out, Outcome::Optimal);
        assert_eq!(s.x(), &[1.0, 2.0]);
        // A zero row with h < 0 cannot hold.
        let out = s.solve(&identity(2), &[0.0; 2], &[], &[], &[0.0; 6], &[1.0, -1.0, 1.0], None);
        assert_eq!(out, Outcome::Infeasible);
    }
}
