//! The dual active-set solver against Clarabel on generated QPs
//!
//! ```text
//!  minimise ½ xᵀHx + fᵀx   s.t.   Ax = b,   Gx ≤ h
//! ```
//!
//! with n = 1..12 variables, up to min(n, 6) equality rows and up to 40
//! inequality rows, H strictly convex (MᵀM + εI) or ill-conditioned the way
//! the controller's soft task makes it (Q + 10⁶·JᵀJ with rank J < n). Each
//! family of problems is built so that whether it is feasible is known by
//! construction, and for the families built from the KKT conditions the
//! minimiser x* is known too:
//!
//! * random feasible problems (rows through or around a feasible point);
//! * duplicate rows (exact copies and positive multiples);
//! * linearly dependent rows, active at the solution;
//! * degenerate vertices (n + 2 rows through the minimiser);
//! * infeasible problems (opposite rows, a Farkas combination of rows,
//!   inconsistent equalities, equalities against an inequality, a zero row
//!   with h < 0);
//! * zero rows with h ≥ 0 (left out by both solvers).
//!
//! Every case checks: never the iteration cap; when Clarabel solves, the
//! active set is optimal with the same minimiser; when Clarabel proves
//! infeasibility, so does the active set; the construction's own truth
//! holds whatever Clarabel says (feasible: optimal, the KKT certificate
//! passes with the active set's x, ν and λ, and x = x*; infeasible:
//! `Outcome::Infeasible`, never `UnconfirmedInfeasibility`); and a second
//! workspace with spare capacity that has solved another problem first
//! gives the same bits.
//!
//! Minimisers agree to 10⁻⁷ relative to 1 + ‖x‖∞, plus κ(H)·ε_mach where
//! the data determine x no better ([`x_tolerance`]). Clarabel's x as it
//! stops is too coarse a reference for that, so it is polished on its own
//! active set first ([`polish`]). Clarabel disagreeing with a construction
//! or failing to polish is counted, and each property bounds those counts.
//!
//! Then the `include` mask, worked examples (including the cases behind
//! the fixes in the solver), and a counting allocator for the per-solve
//! allocations (this file is its own test binary, so the global allocator
//! only watches these tests; the counter is per thread).
//!
//! `PROPTEST_CASES` overrides the number of cases per property.

use std::cell::RefCell;

use clarabel::{algebra::*, solver::*};
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use proptest::test_runner::{Config, FileFailurePersistence, TestCaseError, TestRunner};
use tandem::control::Certificate;
use tandem::control::active_set::{DualActiveSet, FailReason, Outcome};

#[path = "support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocations;

/// Cases per property.
const CASES: u32 = 1024;

/// Agreement of the two minimisers, relative to 1 + ‖x‖∞, where the data
/// determine the minimiser that well (see [`x_tolerance`]).
const X_TOLERANCE: f64 = 1e-7;

/// The multiple of κ(H)·ε_mach added to [`X_TOLERANCE`] (see
/// [`x_tolerance`]).
const CONDITIONING_FACTOR: f64 = 1.0;

/// The weight of the soft task in the controller's Hessian.
const SOFT_WEIGHT: f64 = 1e6;

// ---------------------------------------------------------------------------
// Problem data

/// A QP, all matrices dense row-major: H n × n (exactly symmetric), A m_e × n,
/// G m_i × n.
#[derive(Debug, Clone)]
struct Qp {
    n: usize,
    hess: Vec<f64>,
    f: Vec<f64>,
    a: Vec<f64>,
    b: Vec<f64>,
    g: Vec<f64>,
    h: Vec<f64>,
}

impl Qp {
    fn new(hess: Vec<f64>, n: usize) -> Qp {
        Qp {
            n,
            hess,
            f: vec![0.0; n],
            a: vec![],
            b: vec![],
            g: vec![],
            h: vec![],
        }
    }

    fn m_e(&self) -> usize {
        self.b.len()
    }

    fn m_i(&self) -> usize {
        self.h.len()
    }

    fn g_row(&self, r: usize) -> &[f64] {
        &self.g[r * self.n..(r + 1) * self.n]
    }

    fn a_row(&self, i: usize) -> &[f64] {
        &self.a[i * self.n..(i + 1) * self.n]
    }

    fn push_eq(&mut self, row: &[f64], b: f64) {
        self.a.extend_from_slice(row);
        self.b.push(b);
    }

    /// Inserts the inequality row `g·x ≤ h` at position `pos`.
    fn insert_in(&mut self, pos: usize, row: &[f64], h: f64) {
        let n = self.n;
        self.g.splice(pos * n..pos * n, row.iter().copied());
        self.h.insert(pos, h);
    }

    /// Inserts the row at a random position, so that special rows are not
    /// always last (the solver breaks ties by index).
    fn insert_in_anywhere(&mut self, rng: &mut Rng, row: &[f64], h: f64) {
        let pos = rng.int(0, self.m_i());
        self.insert_in(pos, row, h);
    }

    /// `−H⁻¹f`, by Cholesky (test-side, independent of the solver).
    fn unconstrained_minimiser(&self) -> Vec<f64> {
        let n = self.n;
        let mut l = vec![0.0; n * n];
        for c in 0..n {
            let d = self.hess[c * n + c] - (0..c).map(|k| l[c * n + k] * l[c * n + k]).sum::<f64>();
            l[c * n + c] = d.sqrt();
            for i in c + 1..n {
                let v = self.hess[i * n + c] - (0..c).map(|k| l[i * n + k] * l[c * n + k]).sum::<f64>();
                l[i * n + c] = v / l[c * n + c];
            }
        }
        let mut y = vec![0.0; n];
        for i in 0..n {
            y[i] = (-self.f[i] - (0..i).map(|k| l[i * n + k] * y[k]).sum::<f64>()) / l[i * n + i];
        }
        let mut x = vec![0.0; n];
        for i in (0..n).rev() {
            x[i] = (y[i] - (i + 1..n).map(|k| l[k * n + i] * x[k]).sum::<f64>()) / l[i * n + i];
        }
        x
    }

    /// Normalised violations `(g_r·x − h_r)/‖g_r‖` (zero rows: −h_r).
    fn violation(&self, r: usize, x: &[f64]) -> f64 {
        let gr = self.g_row(r);
        let norm = norm2(gr);
        if norm == 0.0 {
            -self.h[r]
        } else {
            (dot(gr, x) - self.h[r]) / norm
        }
    }
}

/// What the construction guarantees about a problem.
#[derive(Debug, Clone)]
enum Truth {
    /// Feasible; the minimiser when the construction fixes it.
    Feasible(Option<Vec<f64>>),
    Infeasible,
}

/// SplitMix64: the generated data are a function of the case's seed.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn unif(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next() >> 11) as f64 / (1u64 << 53) as f64)
    }

    /// Uniform integer in lo..=hi.
    fn int(&mut self, lo: usize, hi: usize) -> usize {
        lo + (self.next() % (hi - lo + 1) as u64) as usize
    }

    fn coin(&mut self, p: f64) -> bool {
        self.unif(0.0, 1.0) < p
    }

    fn vec(&mut self, k: usize, lo: f64, hi: f64) -> Vec<f64> {
        (0..k).map(|_| self.unif(lo, hi)).collect()
    }

    /// 10^U(lo, hi).
    fn log_unif(&mut self, lo: f64, hi: f64) -> f64 {
        10f64.powf(self.unif(lo, hi))
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm2(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

/// `a·b + c` in twice the working precision (Ogita, Rump & Oishi's Dot2:
/// error-free products by fused multiply-add, error-free sums), rounded
/// once.
fn dot2(a: &[f64], b: &[f64], c: f64) -> f64 {
    let (mut sum, mut err) = (c, 0.0);
    for (x, y) in a.iter().zip(b) {
        let p = x * y;
        let ep = x.mul_add(*y, -p);
        let t = sum + p;
        let bb = t - sum;
        let es = (sum - (t - bb)) + (p - bb);
        sum = t;
        err += ep + es;
    }
    sum + err
}

fn inf_norm(a: &[f64]) -> f64 {
    a.iter().fold(0.0_f64, |m, v| m.max(v.abs()))
}

fn mat_vec(m: &[f64], rows: usize, x: &[f64]) -> Vec<f64> {
    let n = x.len();
    (0..rows).map(|r| dot(&m[r * n..(r + 1) * n], x)).collect()
}

/// `Mᵀy` for M with rows of length n.
fn mat_t_vec(m: &[f64], n: usize, y: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; n];
    for (r, yr) in y.iter().enumerate() {
        for c in 0..n {
            out[c] += m[r * n + c] * yr;
        }
    }
    out
}

/// `MᵀM` (m × n row-major M), exactly symmetric.
fn gram(m: &[f64], rows: usize, n: usize) -> Vec<f64> {
    let mut out = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let v: f64 = (0..rows).map(|k| m[k * n + i] * m[k * n + j]).sum();
            out[i * n + j] = v;
            out[j * n + i] = v;
        }
    }
    out
}

/// The parameters of one generated case; the data follow from the seed.
#[derive(Debug, Clone, Copy)]
struct Params {
    n: usize,
    m_e: usize,
    m_i: usize,
    /// H = Q + 10⁶JᵀJ (rank J < n) instead of MᵀM + εI.
    ill: bool,
    seed: u64,
}

fn params() -> impl Strategy<Value = Params> {
    (1usize..=12, 0usize..=6, 0usize..=40, any::<bool>(), any::<u64>()).prop_map(|(n, m_e, m_i, ill, seed)| Params {
        n,
        m_e: m_e.min(n),
        m_i,
        ill,
        seed,
    })
}

/// H = MᵀM + εI (M k × n, k random, ε ∈ [10⁻³, 1] log-uniform), and for
/// `ill` plus 10⁶·JᵀJ with J of rank 1..n−1 (none for n = 1): the soft
/// task's Hessian, whose condition number reaches ~10¹⁰.
fn hessian(rng: &mut Rng, n: usize, ill: bool) -> Vec<f64> {
    let k = rng.int(1, n + 2);
    let m = rng.vec(k * n, -1.0, 1.0);
    let mut hess = gram(&m, k, n);
    let eps = rng.log_unif(-3.0, 0.0);
    for i in 0..n {
        hess[i * n + i] += eps;
    }
    if ill && n > 1 {
        let rank = rng.int(1, n - 1);
        let j = rng.vec(rank * n, -1.0, 1.0);
        let jtj = gram(&j, rank, n);
        for (h, v) in hess.iter_mut().zip(&jtj) {
            *h += SOFT_WEIGHT * v;
        }
    }
    hess
}

/// A random row, scaled by 10^U(−1, 1) so that the normalisation matters.
fn random_row(rng: &mut Rng, n: usize) -> Vec<f64> {
    let s = rng.log_unif(-1.0, 1.0);
    rng.vec(n, -1.0, 1.0).iter().map(|v| v * s).collect()
}

/// A feasible problem around a feasible point x_f: `A x_f = b`, and
/// `h = G x_f + slack` with slack = 0 for about a third of the rows (they
/// pass through x_f) and up to ‖g_r‖ otherwise. The unconstrained minimiser
/// is x_f + U(−3, 3)ⁿ, so that rows bind.
fn random_feasible(rng: &mut Rng, p: &Params) -> (Qp, Vec<f64>) {
    let n = p.n;
    let mut qp = Qp::new(hessian(rng, n, p.ill), n);
    let x_f = rng.vec(n, -1.0, 1.0);
    for _ in 0..p.m_e {
        let row = random_row(rng, n);
        let b = dot(&row, &x_f);
        qp.push_eq(&row, b);
    }
    for r in 0..p.m_i {
        let row = random_row(rng, n);
        let slack = if rng.coin(0.3) {
            0.0
        } else {
            rng.unif(0.0, 1.0) * norm2(&row)
        };
        let h = dot(&row, &x_f) + slack;
        qp.insert_in(r, &row, h);
    }
    let x_u: Vec<f64> = x_f.iter().map(|v| v + rng.unif(-3.0, 3.0)).collect();
    qp.f = mat_vec(&qp.hess, n, &x_u).iter().map(|v| -v).collect();
    (qp, x_f)
}

/// A problem whose minimiser is x* by the KKT conditions: the given
/// equality rows (b = A x*) and inequality rows through x* (`tight`) get
/// multipliers ν ∈ U(−1, 1), λ ≥ 0 (zero for about a third of the tight
/// rows: weakly active), `extra` further rows have a clear positive slack,
/// and f = −Hx* − Aᵀν − Gᵀλ. H strictly convex makes x* the unique
/// minimiser.
fn kkt_problem(
    rng: &mut Rng,
    p: &Params,
    x_star: &[f64],
    equalities: &[Vec<f64>],
    tight: &[Vec<f64>],
    extra: usize,
) -> Qp {
    let n = p.n;
    let mut qp = Qp::new(hessian(rng, n, p.ill), n);
    let mut nu = vec![];
    for row in equalities {
        qp.push_eq(row, dot(row, x_star));
        nu.push(rng.unif(-1.0, 1.0));
    }
    let mut lambda = vec![];
    for row in tight {
        let pos = rng.int(0, qp.m_i());
        qp.insert_in(pos, row, dot(row, x_star));
        lambda.insert(pos, if rng.coin(0.3) { 0.0 } else { rng.unif(0.0, 2.0) });
    }
    for _ in 0..extra {
        let row = random_row(rng, n);
        let h = dot(&row, x_star) + rng.unif(0.05, 1.0) * norm2(&row);
        let pos = rng.int(0, qp.m_i());
        qp.insert_in(pos, &row, h);
        lambda.insert(pos, 0.0);
    }
    let hx = mat_vec(&qp.hess, n, x_star);
    let at = mat_t_vec(&qp.a, n, &nu);
    let gt = mat_t_vec(&qp.g, n, &lambda);
    qp.f = (0..n).map(|c| -hx[c] - at[c] - gt[c]).collect();
    qp
}

// ---------------------------------------------------------------------------
// The families

fn family_random(p: &Params) -> (Qp, Truth) {
    let mut rng = Rng(p.seed);
    let (qp, _) = random_feasible(&mut rng, p);
    (qp, Truth::Feasible(None))
}

/// A random feasible problem plus 1–5 duplicated rows, chosen mostly among
/// the rows most violated at the unconstrained minimiser (so that they are
/// likely active): the same row again, or the row times c = 10^U(−2, 2) > 0
/// (h alike). Sometimes an equality row is repeated too, times any c ≠ 0.
fn family_duplicates(p: &Params) -> (Qp, Truth) {
    let mut rng = Rng(p.seed);
    let (mut qp, _) = random_feasible(
        &mut rng,
        &Params {
            m_i: p.m_i.max(1),
            ..*p
        },
    );
    let x_u = qp.unconstrained_minimiser();
    for _ in 0..rng.int(1, 5) {
        let mut order: Vec<usize> = (0..qp.m_i()).collect();
        order.sort_by(|&r, &s| qp.violation(s, &x_u).total_cmp(&qp.violation(r, &x_u)));
        let r = if rng.coin(0.7) {
            order[rng.int(0, 2.min(order.len() - 1))]
        } else {
            rng.int(0, qp.m_i() - 1)
        };
        let c = if rng.coin(0.5) { 1.0 } else { rng.log_unif(-2.0, 2.0) };
        let row: Vec<f64> = qp.g_row(r).iter().map(|v| c * v).collect();
        let h = c * qp.h[r];
        qp.insert_in_anywhere(&mut rng, &row, h);
    }
    if qp.m_e() > 0 && rng.coin(0.3) {
        let i = rng.int(0, qp.m_e() - 1);
        let c = if rng.coin(0.5) { 1.0 } else { -rng.log_unif(-1.0, 1.0) };
        let row: Vec<f64> = qp.a_row(i).iter().map(|v| c * v).collect();
        let b = c * qp.b[i];
        qp.push_eq(&row, b);
    }
    (qp, Truth::Feasible(None))
}

/// k ≤ n independent rows through x*, and 1–4 rows that are combinations
/// of them (coefficients all positive — the row is implied — or of mixed
/// sign) with the combined h, hence also tight at x*. For n = 2 and k = 2
/// one combination this is "three rows on two variables, all active at one
/// vertex".
fn family_dependent(p: &Params) -> (Qp, Truth) {
    let mut rng = Rng(p.seed);
    let n = p.n;
    let x_star = rng.vec(n, -1.0, 1.0);
    let k = rng.int(1, n);
    let base: Vec<Vec<f64>> = (0..k).map(|_| random_row(&mut rng, n)).collect();
    let mut tight = base.clone();
    for _ in 0..rng.int(1, 4) {
        let positive = rng.coin(0.5);
        let mut row = vec![0.0; n];
        let mut used = 0;
        for b in &base {
            if k == 1 || rng.coin(0.6) {
                let c = rng.unif(0.2, 2.0) * if positive || rng.coin(0.5) { 1.0 } else { -1.0 };
                row.iter_mut().zip(b).for_each(|(r, v)| *r += c * v);
                used += 1;
            }
        }
        if used == 0 {
            row.clone_from(&base[0]);
        }
        tight.push(row);
    }
    let equalities: Vec<Vec<f64>> = (0..p.m_e.min(n - k)).map(|_| random_row(&mut rng, n)).collect();
    let extra = p.m_i.saturating_sub(tight.len());
    let qp = kkt_problem(&mut rng, p, &x_star, &equalities, &tight, extra);
    (qp, Truth::Feasible(Some(x_star)))
}

/// n + 2 random rows through x* (more tight rows than variables), the
/// equality rows through x* too, and further rows with a positive slack.
/// When the tight rows' normals span ℝⁿ positively, x* is the only
/// feasible point.
fn family_degenerate(p: &Params) -> (Qp, Truth) {
    let mut rng = Rng(p.seed);
    let n = p.n;
    let x_star = rng.vec(n, -1.0, 1.0);
    let tight: Vec<Vec<f64>> = (0..n + 2).map(|_| random_row(&mut rng, n)).collect();
    let equalities: Vec<Vec<f64>> = (0..p.m_e).map(|_| random_row(&mut rng, n)).collect();
    let extra = p.m_i.saturating_sub(n + 2);
    let qp = kkt_problem(&mut rng, p, &x_star, &equalities, &tight, extra);
    (qp, Truth::Feasible(Some(x_star)))
}

/// A random feasible problem plus a contradiction, clearly infeasible: any
/// relaxation that makes it feasible moves some row by at least ~0.5 of its
/// norm (or b by 0.5).
fn family_infeasible(p: &Params) -> (Qp, Truth) {
    let mut rng = Rng(p.seed);
    let n = p.n;
    let (mut qp, x_f) = random_feasible(&mut rng, p);
    match rng.int(0, 4) {
        0 => {
            // g·x ≤ −c₁ and −s g·x ≤ −s c₂: g·x ≤ −c₁ < c₂ ≤ g·x.
            let g = random_row(&mut rng, n);
            let norm = norm2(&g);
            let (c1, c2, s) = (
                rng.unif(0.5, 1.5) * norm,
                rng.unif(0.5, 1.5) * norm,
                rng.log_unif(-1.0, 1.0),
            );
            let neg: Vec<f64> = g.iter().map(|v| -s * v).collect();
            qp.insert_in_anywhere(&mut rng, &g, -c1);
            qp.insert_in_anywhere(&mut rng, &neg, -s * c2);
        }
        1 => {
            // A Farkas combination: y > 0 with Σ yᵣgᵣ = 0 and Σ yᵣhᵣ < 0,
            // over k = 2..n+1 rows (the last one dependent on the others).
            let k = rng.int(2, n + 1);
            let y = rng.vec(k, 0.2, 2.0);
            let mut rows: Vec<Vec<f64>> = (0..k - 1).map(|_| random_row(&mut rng, n)).collect();
            let mut hs: Vec<f64> = rows
                .iter()
                .map(|g| dot(g, &x_f) + rng.unif(0.0, 1.0) * norm2(g))
                .collect();
            let last: Vec<f64> = (0..n)
                .map(|c| -rows.iter().zip(&y).map(|(g, yr)| yr * g[c]).sum::<f64>() / y[k - 1])
                .collect();
            rows.push(last);
            let weight: f64 = rows.iter().zip(&y).map(|(g, yr)| yr * norm2(g)).sum();
            let delta = rng.unif(0.5, 2.0) * weight;
            let partial: f64 = hs.iter().zip(&y).map(|(h, yr)| yr * h).sum();
            hs.push((-delta - partial) / y[k - 1]);
            for (g, h) in rows.iter().zip(&hs) {
                qp.insert_in_anywhere(&mut rng, g, *h);
            }
        }
        2 => {
            // An equality row that is a combination of the others (or of a
            // new one) with an inconsistent b.
            if qp.m_e() == 0 {
                let row = random_row(&mut rng, n);
                let b = dot(&row, &x_f);
                qp.push_eq(&row, b);
            }
            let (row, b, weight) = combine_equalities(&mut rng, &qp);
            let delta = rng.unif(0.5, 2.0) * (1.0 + weight) * if rng.coin(0.5) { 1.0 } else { -1.0 };
            qp.push_eq(&row, b + delta);
        }
        3 => {
            // An inequality g = Σ cᵢaᵢ with h below Σ cᵢbᵢ, which the
            // equality rows fix.
            if qp.m_e() == 0 {
                let row = random_row(&mut rng, n);
                let b = dot(&row, &x_f);
                qp.push_eq(&row, b);
            }
            let (row, b, _) = combine_equalities(&mut rng, &qp);
            let delta = rng.unif(0.5, 2.0) * norm2(&row);
            qp.insert_in_anywhere(&mut rng, &row, b - delta);
        }
        _ => {
            // A zero inequality row with h < 0, or a zero equality row with
            // b ≠ 0.
            let zero = vec![0.0; n];
            if rng.coin(0.7) {
                let h = -rng.unif(0.01, 1.0);
                qp.insert_in_anywhere(&mut rng, &zero, h);
            } else {
                qp.push_eq(&zero, rng.unif(0.5, 1.0));
            }
        }
    }
    (qp, Truth::Infeasible)
}

/// `Σ cᵢaᵢ`, `Σ cᵢbᵢ` and `Σ |cᵢ|‖aᵢ‖` over a random nonempty subset of the
/// equality rows, cᵢ = ±U(0.2, 2).
fn combine_equalities(rng: &mut Rng, qp: &Qp) -> (Vec<f64>, f64, f64) {
    let n = qp.n;
    let (mut row, mut b, mut weight) = (vec![0.0; n], 0.0, 0.0);
    let first = rng.int(0, qp.m_e() - 1);
    for i in 0..qp.m_e() {
        if i == first || rng.coin(0.5) {
            let c = rng.unif(0.2, 2.0) * if rng.coin(0.5) { 1.0 } else { -1.0 };
            row.iter_mut().zip(qp.a_row(i)).for_each(|(r, v)| *r += c * v);
            b += c * qp.b[i];
            weight += c.abs() * norm2(qp.a_row(i));
        }
    }
    (row, b, weight)
}

/// A random feasible problem plus 1–4 zero inequality rows with h = 0 or
/// h > 0 (and sometimes a zero equality row with b = 0): left out, the
/// problem stays feasible.
fn family_zero_rows(p: &Params) -> (Qp, Truth) {
    let mut rng = Rng(p.seed);
    let (mut qp, _) = random_feasible(&mut rng, p);
    let zero = vec![0.0; p.n];
    for _ in 0..rng.int(1, 4) {
        let h = if rng.coin(0.5) { 0.0 } else { rng.unif(0.0, 1.0) };
        qp.insert_in_anywhere(&mut rng, &zero, h);
    }
    if rng.coin(0.3) {
        qp.push_eq(&zero, 0.0);
    }
    (qp, Truth::Feasible(None))
}

// ---------------------------------------------------------------------------
// The two solvers

/// Clarabel's answer: status, x, and the slacks s and duals z of the rows
/// `[A; G]` (`Px + q + Aᵀz = 0`, so z = (ν, λ) in the certificate's signs).
struct Reference {
    status: SolverStatus,
    x: Vec<f64>,
    s: Vec<f64>,
    z: Vec<f64>,
}

/// Clarabel on the QP: P upper triangular, rows `[A; G]` with cones
/// Zero(m_e), Nonnegative(m_i) (`Gx + s = h`, s ≥ 0).
fn clarabel(qp: &Qp) -> Reference {
    clarabel_with(qp, 1e-10)
}

/// [`clarabel`] with the given gap and feasibility tolerances.
fn clarabel_with(qp: &Qp, tol: f64) -> Reference {
    let n = qp.n;
    let p_rows: Vec<Vec<f64>> = (0..n)
        .map(|i| (0..n).map(|j| if j >= i { qp.hess[i * n + j] } else { 0.0 }).collect())
        .collect();
    let p = CscMatrix::from(&p_rows);
    let mut rows: Vec<Vec<f64>> = (0..qp.m_e()).map(|i| qp.a_row(i).to_vec()).collect();
    rows.extend((0..qp.m_i()).map(|r| qp.g_row(r).to_vec()));
    let rhs: Vec<f64> = qp.b.iter().chain(&qp.h).copied().collect();
    // `CscMatrix::from` takes its column count from the first row.
    let a = if rows.is_empty() {
        CscMatrix::new(0, n, vec![0; n + 1], vec![], vec![])
    } else {
        CscMatrix::from(&rows)
    };
    let mut cones = vec![];
    if qp.m_e() > 0 {
        cones.push(ZeroConeT(qp.m_e()));
    }
    if qp.m_i() > 0 {
        cones.push(NonnegativeConeT(qp.m_i()));
    }
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(tol)
        .tol_gap_rel(tol)
        .tol_feas(tol)
        .build()
        .unwrap();
    let mut solver = DefaultSolver::new(&p, &qp.f, &a, &rhs, &cones, settings).unwrap();
    solver.solve();
    let sol = &solver.solution;
    Reference {
        status: sol.status,
        x: sol.x.clone(),
        s: sol.s.clone(),
        z: sol.z.clone(),
    }
}

/// Clarabel's minimiser made exact on Clarabel's own active set.
///
/// An interior-point method stops on a relative duality gap: at 10⁻¹⁰, with
/// objectives of ~10⁶ (the 10⁶·JᵀJ Hessians, or simply f = −H x_u), its x
/// is off by up to ~10⁻³ (Clarabel "Solved"; `worst_vs_raw_clarabel` in the
/// statistics) where the data determine the minimiser to ~10⁻⁹: far too
/// loose to check the active set to 10⁻⁷. So, as interior-point solvers'
/// polishing steps do, the rows where Clarabel's dual exceeds its slack
/// (zᵣ > sᵣ) are taken as equalities with the equality rows and that
/// equality-constrained QP is solved exactly: by the null-space method on
/// the rows normalised to unit length, with an SVD rank decision (so that
/// dependent and duplicate rows are fine), refined with residuals in twice
/// the working precision. The active rows must then hold exactly, and
/// multipliers for the polished x are solved for (see below); the polished
/// point counts only if it passes the KKT certificate with them (H being
/// positive definite, it is then the minimiser). Otherwise there is no
/// polished reference.
fn polish(qp: &Qp, cl: &Reference) -> Option<Vec<f64>> {
    let (n, m_e, m_i) = (qp.n, qp.m_e(), qp.m_i());
    let active: Vec<usize> = (0..m_i).filter(|&r| cl.z[m_e + r] > cl.s[m_e + r]).collect();
    let k = m_e + active.len();
    let raw = |i: usize| {
        if i < m_e {
            qp.a_row(i)
        } else {
            qp.g_row(active[i - m_e])
        }
    };
    let rhs = |i: usize| if i < m_e { qp.b[i] } else { qp.h[active[i - m_e]] };
    let norms: Vec<f64> = (0..k).map(|i| norm2(raw(i))).collect();
    // C (unit rows; zero rows stay zero), padded to at least n rows so that
    // the SVD gives all of V.
    let rows = k.max(n);
    let mut c = DMatrix::zeros(rows, n);
    for i in 0..k {
        if norms[i] > 0.0 {
            for j in 0..n {
                c[(i, j)] = raw(i)[j] / norms[i];
            }
        }
    }
    let svd = c.clone().svd(true, true);
    let (u, v_t) = (svd.u.as_ref()?, svd.v_t.as_ref()?);
    let s_max = svd.singular_values.max();
    let range: Vec<usize> = (0..n).filter(|&i| svd.singular_values[i] > 1e-9 * s_max).collect();
    let null: Vec<usize> = (0..n).filter(|i| !range.contains(i)).collect();
    // x = C⁺d + Z w with (ZᵀHZ) w = −Zᵀ(H C⁺d + f) (d: the unit rows'
    // right-hand sides, Z: the null space of C), solved for the correction
    // from x = 0 and then again for the residuals, computed in twice the
    // working precision from the raw data (iterative refinement: x to
    // about ε_mach, not κ(H)·ε_mach; the reference must be better than
    // what it checks).
    let hess = DMatrix::from_row_slice(n, n, &qp.hess);
    let z = DMatrix::from_fn(n, null.len(), |r, j| v_t[(null[j], r)]);
    let reduced = (z.transpose() * &hess * &z).cholesky()?;
    let mut x = DVector::zeros(n);
    for _ in 0..4 {
        // Residuals: of the unit rows, and g = −(Hx + f).
        let mut rc = DVector::zeros(rows);
        for i in 0..k {
            if norms[i] > 0.0 {
                rc[i] = -dot2(raw(i), x.as_slice(), -rhs(i)) / norms[i];
            }
        }
        let g = DVector::from_fn(n, |r, _| -dot2(&qp.hess[r * n..(r + 1) * n], x.as_slice(), qp.f[r]));
        let mut dx = DVector::zeros(n);
        for &i in &range {
            dx += v_t.row(i).transpose() * (u.column(i).dot(&rc) / svd.singular_values[i]);
        }
        if !null.is_empty() {
            dx += &z * reduced.solve(&(z.transpose() * (g - &hess * &dx)));
        }
        x += dx;
    }
    // The active rows must hold exactly: with more rows than their rank a
    // least-squares x could split a small inconsistency between them, and
    // be no minimiser at all.
    let holds = |(i, norm): (usize, &f64)| {
        *norm == 0.0 || (dot2(raw(i), x.as_slice(), -rhs(i)) / norm).abs() <= 1e-12 * (1.0 + x.amax())
    };
    if !norms.iter().enumerate().all(holds) {
        return None;
    }
    // Multipliers μ of the unit rows for this x: Clarabel's own are off by
    // as much as H times the change of x (and at a degenerate vertex they
    // are not unique), so they are solved for anew, by Clarabel again:
    // min ½‖μ‖² s.t. Σ μᵢcᵢ = −(Hx + f), μᵢ ≥ 0 on the inequality rows.
    // With C = UΣVᵀ the equations Cᵀμ = g₀ are taken as uᵢᵀμ = vᵢᵀg₀/σᵢ
    // over the range (full row rank, which an interior-point method needs);
    // what of g₀ lies outside the range is left to the certificate.
    let g0 = DVector::from_fn(n, |r, _| -dot2(&qp.hess[r * n..(r + 1) * n], x.as_slice(), qp.f[r]));
    let eqs = DMatrix::from_fn(range.len(), k, |e, j| u[(j, range[e])]);
    let eq_rhs: Vec<f64> = range
        .iter()
        .map(|&i| v_t.row(i).transpose().dot(&g0) / svd.singular_values[i])
        .collect();
    let mu = least_multipliers(&eqs, m_e, &eq_rhs)?;
    let y: Vec<f64> = (0..k)
        .map(|i| if norms[i] > 0.0 { mu[i] / norms[i] } else { 0.0 })
        .collect();
    let mut lambda = vec![0.0; m_i];
    for (i, &r) in active.iter().enumerate() {
        lambda[r] = y[m_e + i];
    }
    let answer = Answer {
        outcome: Outcome::Optimal,
        x: x.iter().copied().collect(),
        nu: y[..m_e].to_vec(),
        lambda,
        active: active.len(),
        iterations: 0,
    };
    certificate(qp, None, &answer).certified().then_some(answer.x)
}

/// `min ½‖μ‖²  s.t.  E μ = e,  μᵢ ≥ 0 for i ≥ m_e` (E of full row rank),
/// by Clarabel: the multipliers of [`polish`]. None unless solved.
fn least_multipliers(eqs: &DMatrix<f64>, m_e: usize, rhs: &[f64]) -> Option<Vec<f64>> {
    let (m, k) = eqs.shape();
    if k == 0 {
        // Nothing to solve for: the certificate judges Hx + f = 0.
        return Some(vec![]);
    }
    let p = CscMatrix::new(k, k, (0..=k).collect(), (0..k).collect(), vec![1.0; k]);
    let mut rows: Vec<Vec<f64>> = (0..m).map(|e| (0..k).map(|j| eqs[(e, j)]).collect()).collect();
    for i in m_e..k {
        let mut row = vec![0.0; k];
        row[i] = -1.0;
        rows.push(row);
    }
    // The problem is homogeneous in (μ, e): solved for e/‖e‖∞, as Clarabel
    // misjudges it infeasible at ‖e‖ ~ 10⁶ (the soft task's multipliers).
    let scale = inf_norm(rhs).max(f64::MIN_POSITIVE);
    let mut rhs: Vec<f64> = rhs.iter().map(|v| v / scale).collect();
    rhs.extend(vec![0.0; k - m_e]);
    let a = if rows.is_empty() {
        CscMatrix::new(0, k, vec![0; k + 1], vec![], vec![])
    } else {
        CscMatrix::from(&rows)
    };
    let mut cones = vec![];
    if m > 0 {
        cones.push(ZeroConeT(m));
    }
    if k > m_e {
        cones.push(NonnegativeConeT(k - m_e));
    }
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-10)
        .build()
        .unwrap();
    let mut solver = DefaultSolver::new(&p, &vec![0.0; k], &a, &rhs, &cones, settings).ok()?;
    solver.solve();
    matches!(
        solver.solution.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    )
    .then(|| solver.solution.x.iter().map(|v| v * scale).collect())
}

/// One active-set answer, copied out of the workspace.
#[derive(Debug, Clone, PartialEq)]
struct Answer {
    outcome: Outcome,
    x: Vec<f64>,
    nu: Vec<f64>,
    lambda: Vec<f64>,
    active: usize,
    iterations: usize,
}

fn solve(s: &mut DualActiveSet, qp: &Qp, include: Option<&[bool]>) -> Answer {
    let outcome = s.solve(&qp.hess, &qp.f, &qp.a, &qp.b, &qp.g, &qp.h, include);
    Answer {
        outcome,
        x: s.x().to_vec(),
        nu: s.nu()[..qp.m_e()].to_vec(),
        lambda: s.lambda()[..qp.m_i()].to_vec(),
        active: s.active_inequalities(),
        iterations: s.iterations(),
    }
}

fn certificate(qp: &Qp, include: Option<&[bool]>, ans: &Answer) -> Certificate {
    let mut scratch = vec![0.0; 3 * qp.n];
    Certificate::evaluate(
        &qp.hess,
        &qp.f,
        &qp.a,
        &qp.b,
        &qp.g,
        &qp.h,
        include,
        &ans.x,
        &ans.nu,
        &ans.lambda,
        &mut scratch,
    )
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// The agreement to require of two minimisers of the QP, relative to
/// 1 + ‖x‖∞: [`X_TOLERANCE`], plus κ(H)·ε_mach, the relative accuracy to
/// which the data, rounded to doubles, determine x (one rounding of f or H
/// moves x by up to that much along H's flattest direction). It matters
/// only for the soft-task Hessians, where κ(H) reaches 10¹⁰ (λ_min ≈ 10⁻³,
/// λ_max ≈ 10⁶·‖J‖²) and the term 2·10⁻⁶; the differences seen stay below
/// a tenth of it (`needed_factor` in the statistics). For H = MᵀM + εI it
/// adds at most 2·10⁻¹².
fn x_tolerance(qp: &Qp) -> f64 {
    X_TOLERANCE + CONDITIONING_FACTOR * condition_number(qp) * f64::EPSILON
}

/// κ(H) = λ_max/λ_min.
fn condition_number(qp: &Qp) -> f64 {
    let eig = DMatrix::from_row_slice(qp.n, qp.n, &qp.hess).symmetric_eigenvalues();
    eig.max() / eig.min()
}

// ---------------------------------------------------------------------------
// The check of one case

/// What a property saw over its cases.
#[derive(Debug, Default)]
struct Stats {
    cases: usize,
    clarabel_solved: usize,
    clarabel_almost_solved: usize,
    clarabel_infeasible: usize,
    clarabel_almost_infeasible: usize,
    clarabel_other: usize,
    /// Clarabel's status contradicts the construction (counted, bounded).
    clarabel_wrong: usize,
    /// Clarabel answers (Solved or AlmostSolved) made exact by [`polish`].
    polished: usize,
    /// Solved by Clarabel, but neither polish certified (counted, bounded).
    unpolished: usize,
    /// Optimal answers with at least one active inequality row.
    with_active_rows: usize,
    most_active_rows: usize,
    most_iterations: usize,
    /// Optimal answers with more rows tight (|slack| ≤ 10⁻⁷) than variables.
    over_determined: usize,
    /// Largest |x − x_ref| / (1 + ‖x_ref‖∞): against Clarabel polished, and
    /// as it stopped; against the constructed x*.
    worst_vs_clarabel: f64,
    worst_vs_raw_clarabel: f64,
    worst_vs_construction: f64,
    /// Largest difference over its [`x_tolerance`].
    worst_over_tolerance: f64,
    /// Comparisons that needed the relaxed problem (see [`Stats::agree`]).
    relaxed: usize,
    /// Largest (d − X_TOLERANCE)/(κ(H)·ε_mach) over the comparisons: the
    /// [`CONDITIONING_FACTOR`] actually needed.
    needed_factor: f64,
    /// Largest condition number of H.
    worst_condition: f64,
}

impl Stats {
    /// The active set's answer against a reference minimiser `x_ref` of
    /// `qp`.
    ///
    /// The active set stops when no row is violated by more than
    /// [`DualActiveSet::ROW_TOLERANCE`] (normalised, relative); its x is then
    /// the minimiser of the problem with those rows relaxed by its own
    /// violations, and where the normals of the rows tight at the solution
    /// are nearly dependent that can be 10⁴ times further from the exact
    /// minimiser (e.g. 4·10⁻¹¹ of violation, 1.5·10⁻⁶ in x, with κ(H) =
    /// 258 and the smallest singular value of the tight unit normals
    /// 7·10⁻⁴). So when x is not within the tolerance of `x_ref`, the
    /// relaxations must be within the row tolerance and the answer must be
    /// the relaxed problem's minimiser: it passes the KKT conditions there
    /// with residuals at rounding level (10⁻¹², four orders below the
    /// certificate's), which for H positive definite is sufficient.
    fn agree(&mut self, what: &str, qp: &Qp, ans: &Answer, x_ref: &[f64]) -> Result<(), TestCaseError> {
        let tol = x_tolerance(qp);
        let d = max_diff(&ans.x, x_ref) / (1.0 + inf_norm(x_ref));
        self.worst_over_tolerance = self.worst_over_tolerance.max(d / tol);
        if d <= tol {
            let factor = (d - X_TOLERANCE) / (condition_number(qp) * f64::EPSILON);
            self.needed_factor = self.needed_factor.max(factor);
            return Ok(());
        }
        let (relaxed, worst) = relaxed_through(qp, &ans.x);
        prop_assert!(
            worst <= 1.0,
            "x differs from {what} by {d:e} > {tol:e}, and violates a row by {worst} row tolerances"
        );
        let c = certificate(&relaxed, None, ans);
        prop_assert!(
            c.primal == 0.0
                && c.equality <= 1e-12
                && c.dual == 0.0
                && c.stationarity <= 1e-12
                && c.complementarity <= 1e-12,
            "x differs from {what} by {d:e} > {tol:e}, and is not the minimiser of the problem relaxed by its own \
             violations: {c:?}"
        );
        self.relaxed += 1;
        Ok(())
    }
}

/// `qp` with every inequality row that x violates moved to pass through x,
/// and the largest such move in units of the active set's row tolerance
/// (`ROW_TOLERANCE·(1 + |h_r|/‖g_r‖)`, normalised).
fn relaxed_through(qp: &Qp, x: &[f64]) -> (Qp, f64) {
    let mut relaxed = qp.clone();
    let mut worst = 0.0_f64;
    for r in 0..qp.m_i() {
        let norm = norm2(qp.g_row(r));
        let v = qp.violation(r, x);
        if norm > 0.0 && v > 0.0 {
            relaxed.h[r] = dot(qp.g_row(r), x);
            worst = worst.max(v / (DualActiveSet::ROW_TOLERANCE * (1.0 + qp.h[r].abs() / norm)));
        }
    }
    (relaxed, worst)
}

fn check(qp: &Qp, truth: &Truth, stats: &RefCell<Stats>) -> Result<(), TestCaseError> {
    let (n, m_e, m_i) = (qp.n, qp.m_e(), qp.m_i());
    let mut ws = DualActiveSet::new(n, m_e, m_i);
    let ans = solve(&mut ws, qp, None);
    prop_assert_ne!(ans.outcome, Outcome::Failed(FailReason::IterationCap));

    // No state carries over from one solve to the next, and spare capacity
    // changes nothing: a larger workspace that has first solved another
    // problem (f reversed) gives the same bits.
    let mut spare = DualActiveSet::new(n, m_e + 2, m_i + 5);
    let mut other = qp.clone();
    other.f.iter_mut().for_each(|v| *v = -*v);
    solve(&mut spare, &other, None);
    prop_assert_eq!(&solve(&mut spare, qp, None), &ans);

    let cl = clarabel(qp);
    let status = cl.status;
    let mut st = stats.borrow_mut();
    st.cases += 1;
    st.worst_condition = st.worst_condition.max(condition_number(qp));
    let feasible = matches!(truth, Truth::Feasible(_));

    // Clarabel's verdict, where it agrees with the construction.
    match status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            if status == SolverStatus::Solved {
                st.clarabel_solved += 1;
            } else {
                st.clarabel_almost_solved += 1;
            }
            if !feasible {
                // E.g. a zero row with h < 0: AlmostSolved at ‖x‖ ~ 10⁷.
                st.clarabel_wrong += 1;
            } else {
                if status == SolverStatus::Solved {
                    prop_assert_eq!(ans.outcome, Outcome::Optimal, "Clarabel solved it");
                }
                let raw = max_diff(&ans.x, &cl.x) / (1.0 + inf_norm(&cl.x));
                st.worst_vs_raw_clarabel = st.worst_vs_raw_clarabel.max(raw);
                // From Clarabel at the brief's tolerances; failing that, at
                // 10⁻¹⁴ (its active set is then clearer).
                let polished = polish(qp, &cl).or_else(|| polish(qp, &clarabel_with(qp, 1e-14)));
                match polished {
                    Some(x_ref) => {
                        st.polished += 1;
                        let d = max_diff(&ans.x, &x_ref) / (1.0 + inf_norm(&x_ref));
                        st.worst_vs_clarabel = st.worst_vs_clarabel.max(d);
                        st.agree("Clarabel's (polished)", qp, &ans, &x_ref)?;
                    }
                    None => st.unpolished += usize::from(status == SolverStatus::Solved),
                }
            }
        }
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            if status == SolverStatus::PrimalInfeasible {
                st.clarabel_infeasible += 1;
            } else {
                st.clarabel_almost_infeasible += 1;
            }
            if feasible {
                st.clarabel_wrong += 1;
            } else if status == SolverStatus::PrimalInfeasible {
                prop_assert_eq!(ans.outcome, Outcome::Infeasible, "Clarabel proved infeasibility");
            }
        }
        _ => st.clarabel_other += 1,
    }

    // The construction's truth, whatever Clarabel says.
    match truth {
        Truth::Feasible(x_star) => {
            prop_assert_eq!(ans.outcome, Outcome::Optimal, "feasible by construction");
            let cert = certificate(qp, None, &ans);
            prop_assert!(cert.certified(), "not certified: {cert:?}");
            if let Some(x_star) = x_star {
                let d = max_diff(&ans.x, x_star) / (1.0 + inf_norm(x_star));
                st.worst_vs_construction = st.worst_vs_construction.max(d);
                st.agree("the constructed x*", qp, &ans, x_star)?;
            }
            st.with_active_rows += usize::from(ans.active > 0);
            st.most_active_rows = st.most_active_rows.max(ans.active);
            let tight = (0..m_i)
                .filter(|&r| norm2(qp.g_row(r)) > 0.0 && qp.violation(r, &ans.x).abs() <= 1e-7)
                .count();
            st.over_determined += usize::from(tight + m_e > n);
        }
        Truth::Infeasible => {
            prop_assert_eq!(ans.outcome, Outcome::Infeasible, "infeasible by construction");
        }
    }
    st.most_iterations = st.most_iterations.max(ans.iterations);
    Ok(())
}

fn config() -> Config {
    Config {
        // PROPTEST_CASES=… for a longer run.
        cases: std::env::var("PROPTEST_CASES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(CASES),
        source_file: Some(file!()),
        failure_persistence: Some(Box::new(FileFailurePersistence::SourceParallel("proptest-regressions"))),
        ..Config::default()
    }
}

/// Runs a family through [`check`] and returns what was seen.
fn run_family(name: &str, family: fn(&Params) -> (Qp, Truth)) -> Stats {
    let stats = RefCell::new(Stats::default());
    let mut runner = TestRunner::new(config());
    if let Err(e) = runner.run(&params(), |p| {
        let (qp, truth) = family(&p);
        check(&qp, &truth, &stats)
    }) {
        panic!("{name}: {e}");
    }
    let stats = stats.into_inner();
    eprintln!("{name}: {stats:?}");
    // Clarabel is the independent reference: it must mostly agree with the
    // constructions, and its answers must mostly polish.
    assert!(stats.clarabel_wrong * 50 <= stats.cases, "{name}: {stats:?}");
    assert!(stats.unpolished * 20 <= stats.clarabel_solved, "{name}: {stats:?}");
    stats
}

// ---------------------------------------------------------------------------
// The properties

#[test]
fn random_feasible_problems_match_clarabel() {
    let s = run_family("random", family_random);
    // The families must exercise what they claim: Clarabel solves nearly
    // all, and most answers have rows active.
    assert!(s.clarabel_solved * 10 >= s.cases * 9, "{s:?}");
    assert!(s.with_active_rows * 2 >= s.cases, "{s:?}");
}

#[test]
fn duplicate_rows_match_clarabel() {
    let s = run_family("duplicates", family_duplicates);
    assert!(s.with_active_rows * 2 >= s.cases, "{s:?}");
}

#[test]
fn dependent_active_rows_give_the_constructed_minimiser() {
    let s = run_family("dependent", family_dependent);
    assert!(s.with_active_rows * 2 >= s.cases, "{s:?}");
}

#[test]
fn degenerate_vertices_give_the_constructed_minimiser() {
    let s = run_family("degenerate", family_degenerate);
    // n + 2 rows through x* by construction.
    assert_eq!(s.over_determined, s.cases, "{s:?}");
}

#[test]
fn infeasible_problems_are_infeasible() {
    let s = run_family("infeasible", family_infeasible);
    assert!(
        (s.clarabel_infeasible + s.clarabel_almost_infeasible) * 50 >= s.cases * 49,
        "{s:?}"
    );
}

#[test]
fn zero_rows_with_nonnegative_h_are_left_out() {
    let s = run_family("zero rows", family_zero_rows);
    assert!(s.clarabel_solved * 10 >= s.cases * 9, "{s:?}");
}

/// Masking rows out equals deleting them: a random feasible problem with
/// some of its rows masked, plus 1–4 masked rows that are violated (by at
/// least 0.1 of their norm) at the solution without them, gives the same
/// bits as the problem without all those rows; with everything included the
/// new rows hold.
#[test]
fn masked_rows_are_left_out() {
    let mut runner = TestRunner::new(config());
    let result = runner.run(&params(), |p| {
        let mut rng = Rng(p.seed);
        let (base, _) = random_feasible(&mut rng, &p);
        let n = p.n;
        let masked: Vec<bool> = (0..base.m_i()).map(|_| rng.coin(0.2)).collect();
        let mut reduced = base.clone();
        (reduced.g, reduced.h) = (vec![], vec![]);
        for (r, _) in masked.iter().enumerate().filter(|(_, m)| !**m) {
            let pos = reduced.m_i();
            reduced.insert_in(pos, base.g_row(r), base.h[r]);
        }
        let mut ws = DualActiveSet::new(n, base.m_e(), base.m_i() + 4);
        let reference = solve(&mut ws, &reduced, None);
        prop_assert_eq!(reference.outcome, Outcome::Optimal);
        // The full problem: the base rows (masked ones included) and the
        // new violated rows, interleaved; `include` keeps what `reduced` has.
        let mut full = base.clone();
        let mut include = masked.iter().map(|m| !m).collect::<Vec<_>>();
        for _ in 0..rng.int(1, 4) {
            let row = random_row(&mut rng, n);
            let h = dot(&row, &reference.x) - rng.unif(0.1, 1.0) * norm2(&row);
            let pos = rng.int(0, full.m_i());
            full.insert_in(pos, &row, h);
            include.insert(pos, false);
        }
        let masked_answer = solve(&mut ws, &full, Some(&include));
        prop_assert_eq!(masked_answer.outcome, reference.outcome);
        prop_assert_eq!(&masked_answer.x, &reference.x);
        prop_assert_eq!(&masked_answer.nu, &reference.nu);
        let kept: Vec<f64> = (0..full.m_i())
            .filter(|&r| include[r])
            .map(|r| masked_answer.lambda[r])
            .collect();
        prop_assert_eq!(&kept, &reference.lambda);
        prop_assert!((0..full.m_i()).all(|r| include[r] || masked_answer.lambda[r] == 0.0));
        let cert = certificate(&full, Some(&include), &masked_answer);
        prop_assert!(cert.certified(), "{cert:?}");
        // Included, the new rows change the answer: it satisfies them.
        let all = solve(&mut ws, &full, None);
        prop_assert_ne!(all.outcome, Outcome::Failed(FailReason::IterationCap));
        if all.outcome == Outcome::Optimal {
            let cert = certificate(&full, None, &all);
            prop_assert!(cert.certified(), "{cert:?}");
            let moved: Vec<f64> = all.x.iter().zip(&reference.x).map(|(a, b)| a - b).collect();
            prop_assert!(norm2(&moved) >= 0.1 - 1e-7);
        }
        Ok(())
    });
    if let Err(e) = result {
        panic!("{e}");
    }
}

// ---------------------------------------------------------------------------
// Worked examples

fn identity(n: usize) -> Vec<f64> {
    let mut h = vec![0.0; n * n];
    for i in 0..n {
        h[i * n + i] = 1.0;
    }
    h
}

#[test]
fn three_rows_on_two_variables_active_at_one_vertex() {
    // x₁ ≤ 1, x₂ ≤ 1 and x₁ + x₂ ≤ 2 all pass through (1, 1); the
    // unconstrained minimiser (3, 2) of an anisotropic H lies beyond, in
    // the cone of the normals, so (1, 1) is the minimiser with several
    // multiplier vectors; each row order is tried.
    let hess = vec![1.0, 0.3, 0.3, 4.0];
    let x_u = [3.0, 2.0];
    let f: Vec<f64> = mat_vec(&hess, 2, &x_u).iter().map(|v| -v).collect();
    let rows = [([1.0, 0.0], 1.0), ([0.0, 1.0], 1.0), ([1.0, 1.0], 2.0)];
    for order in [[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]] {
        let mut qp = Qp::new(hess.clone(), 2);
        qp.f.clone_from(&f);
        for (k, &r) in order.iter().enumerate() {
            qp.insert_in(k, &rows[r].0, rows[r].1);
        }
        let mut ws = DualActiveSet::new(2, 0, 3);
        let ans = solve(&mut ws, &qp, None);
        assert_eq!(ans.outcome, Outcome::Optimal, "{order:?}");
        assert!(max_diff(&ans.x, &[1.0, 1.0]) < 1e-14, "{order:?}: {:?}", ans.x);
        assert!(certificate(&qp, None, &ans).certified(), "{order:?}");
        let cl = clarabel(&qp);
        assert_eq!(cl.status, SolverStatus::Solved);
        assert!(max_diff(&polish(&qp, &cl).unwrap(), &[1.0, 1.0]) < 1e-14);
    }
}

#[test]
fn equalities_against_an_inequality_are_infeasible() {
    // x₁ + x₂ = 1, x₁ − x₂ = 0 fix (½, ½); x₁ ≤ 0 cannot hold.
    let mut qp = Qp::new(identity(2), 2);
    qp.push_eq(&[1.0, 1.0], 1.0);
    qp.push_eq(&[1.0, -1.0], 0.0);
    qp.insert_in(0, &[1.0, 0.0], 0.0);
    let mut ws = DualActiveSet::new(2, 2, 1);
    assert_eq!(solve(&mut ws, &qp, None).outcome, Outcome::Infeasible);
    assert_eq!(clarabel(&qp).status, SolverStatus::PrimalInfeasible);
}

/// One generated case through [`check`].
fn check_one(family: fn(&Params) -> (Qp, Truth), p: Params) -> Stats {
    let stats = RefCell::new(Stats::default());
    let (qp, truth) = family(&p);
    if let Err(e) = check(&qp, &truth, &stats) {
        panic!("{p:?}: {e}");
    }
    stats.into_inner()
}

#[test]
fn a_row_through_the_only_feasible_point_is_not_an_infeasibility() {
    // Five equality rows fix x (A's smallest singular value 1.6·10⁻⁴,
    // κ(H) = 7·10⁷), and a third of the 27 rows pass through that point.
    // The equality solve leaves x 2·10⁻¹⁰ off, so two of those rows are
    // violated by 1.4 and 1.6·10⁻¹⁰, just over the row tolerance: each is
    // dependent on the active rows with nothing to drop, and its Farkas gap
    // is zero. This was `Failed(UnconfirmedInfeasibility)`.
    let p = Params {
        n: 5,
        m_e: 5,
        m_i: 27,
        ill: true,
        seed: 9226133899554221662,
    };
    let s = check_one(family_random, p);
    assert_eq!(s.clarabel_solved, 1);
}

#[test]
fn the_unconstrained_minimiser_is_accurate_with_a_soft_task_hessian() {
    // κ(H) = 1.1·10⁸, ‖f‖∞ = 5.8·10⁶, one equality row: x = −J Jᵀf with
    // the explicit inverse factor was 5.5·10⁻⁷ off (relative); refined once
    // on the active set it is within 2·10⁻⁹ (κ(H)·ε_mach = 2.5·10⁻⁸).
    let p = Params {
        n: 10,
        m_e: 1,
        m_i: 0,
        ill: true,
        seed: 12376162430005674072,
    };
    let s = check_one(family_random, p);
    assert!(s.worst_vs_clarabel <= 1e-8, "{s:?}");
}

#[test]
fn stationarity_holds_with_a_soft_task_hessian() {
    // κ(H) = 2.4·10⁹, 8 active rows with multipliers up to 2.4·10⁷: the
    // rounding of the steps left Hx + f + Aᵀν + Gᵀλ at 6·10⁻⁸ of its terms
    // (the certificate allows 10⁻⁸); after refinement it is ~10⁻¹⁵.
    let p = Params {
        n: 12,
        m_e: 3,
        m_i: 38,
        ill: true,
        seed: 4714553330708760314,
    };
    let (qp, _) = family_random(&p);
    let mut ws = DualActiveSet::new(qp.n, qp.m_e(), qp.m_i());
    let ans = solve(&mut ws, &qp, None);
    assert_eq!(ans.outcome, Outcome::Optimal);
    let c = certificate(&qp, None, &ans);
    assert!(c.stationarity <= 1e-12 && c.certified(), "{c:?}");
    check_one(family_random, p);
}

#[test]
fn a_row_that_holds_only_by_rounding_is_added_after_refinement() {
    // κ(H) = 3.7·10⁹, six rows through x* of which two are combinations of
    // others. The steps end on four of them with a fifth 1.3·10⁻⁸ inside,
    // which refinement shows to be 1.4·10⁻⁷ outside (over the
    // certificate's 10⁻⁷): the row holds only by the rounding of x, and is
    // added.
    let p = Params {
        n: 12,
        m_e: 0,
        m_i: 28,
        ill: true,
        seed: 741878677939374147,
    };
    let s = check_one(family_dependent, p);
    assert_eq!(s.most_active_rows, 5, "{s:?}");
}

#[test]
fn near_dependent_tight_rows_end_within_the_row_tolerance() {
    // Nine rows and three equalities through x* on eight variables, the
    // smallest singular value of the unit normals 7·10⁻⁴. The active set
    // stops with one row violated by 4·10⁻¹¹ (inside its row tolerance),
    // which moves x 1.5·10⁻⁶ from x*: it is the exact minimiser of the
    // problem relaxed by that violation instead (see [`Stats::agree`]).
    let p = Params {
        n: 8,
        m_e: 3,
        m_i: 0,
        ill: false,
        seed: 12939867893204750296,
    };
    let s = check_one(family_dependent, p);
    // Both comparisons (with Clarabel polished, with x*) went the relaxed
    // way; should the solver ever end at x* here, this count drops to 0.
    assert_eq!(s.relaxed, 2, "{s:?}");
}

// ---------------------------------------------------------------------------
// Allocations

#[test]
fn solving_allocates_nothing() {
    // One workspace for a mix of problems on 12 variables: feasible with
    // rows active (both Hessians), degenerate, dependent, infeasible, and
    // with rows masked out.
    let mut problems: Vec<(Qp, Option<Vec<bool>>, Outcome)> = vec![];
    for (k, ill) in [false, true].into_iter().enumerate() {
        let p = Params {
            n: 12,
            m_e: 4,
            m_i: 40,
            ill,
            seed: 11 + k as u64,
        };
        problems.push((family_random(&p).0, None, Outcome::Optimal));
        problems.push((family_degenerate(&p).0, None, Outcome::Optimal));
        problems.push((family_dependent(&p).0, None, Outcome::Optimal));
        problems.push((family_duplicates(&p).0, None, Outcome::Optimal));
        problems.push((family_infeasible(&p).0, None, Outcome::Infeasible));
        let qp = family_random(&Params { seed: 99, ..p }).0;
        let include: Vec<bool> = (0..qp.m_i()).map(|r| r % 3 != 0).collect();
        problems.push((qp, Some(include), Outcome::Optimal));
    }
    let cap_eq = problems.iter().map(|(qp, _, _)| qp.m_e()).max().unwrap();
    let cap_in = problems.iter().map(|(qp, _, _)| qp.m_i()).max().unwrap();
    let mut ws = DualActiveSet::new(12, cap_eq, cap_in);
    let mut scratch = vec![0.0; 36];
    let mut outcomes = [Outcome::Optimal; 100];
    let mut iterations = 0;
    let mut certified = 0;
    for (qp, include, _) in &problems {
        ws.solve(&qp.hess, &qp.f, &qp.a, &qp.b, &qp.g, &qp.h, include.as_deref());
    }

    let before = allocations();
    for (k, out) in outcomes.iter_mut().enumerate() {
        let (qp, include, _) = &problems[k % problems.len()];
        let include = include.as_deref();
        *out = ws.solve(&qp.hess, &qp.f, &qp.a, &qp.b, &qp.g, &qp.h, include);
        iterations += ws.iterations();
        let c = Certificate::evaluate(
            &qp.hess,
            &qp.f,
            &qp.a,
            &qp.b,
            &qp.g,
            &qp.h,
            include,
            ws.x(),
            &ws.nu()[..qp.m_e()],
            &ws.lambda()[..qp.m_i()],
            &mut scratch,
        );
        certified += usize::from(c.certified());
    }
    let after = allocations();
    assert_eq!(after - before, 0, "allocations in 100 solves");

    for (k, out) in outcomes.iter().enumerate() {
        assert_eq!(*out, problems[k % problems.len()].2, "problem {}", k % problems.len());
    }
    let optimal = outcomes.iter().filter(|o| **o == Outcome::Optimal).count();
    assert_eq!(certified, optimal);
    assert!(iterations > 500, "the solves did work: {iterations} iterations");
}
