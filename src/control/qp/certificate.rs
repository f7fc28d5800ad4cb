//! The KKT certificate of a QP command: what `solved` promises.
//!
//! For `min ½xᵀHx + fᵀx  s.t.  Ax = b,  Gx ≤ h` with H positive definite,
//! x is the unique minimiser iff multipliers ν (equalities) and λ
//! (inequalities) exist with
//!
//! 1. primal feasibility: `Ax = b`, `Gx ≤ h`;
//! 2. dual feasibility: `λ ≥ 0`;
//! 3. stationarity: `Hx + f + Aᵀν + Gᵀλ = 0`;
//! 4. complementarity: `λ_r (h_r − G_r x) = 0` for every row.
//!
//! [`Certificate::evaluate`] measures each condition on the returned x with
//! the multipliers of whichever method produced it, in the rows' own units:
//! every inequality row is normalised to ‖G_r‖₂ = 1 (h_r scaled alike), so
//! that a row's residual is a distance in x-space (m/s or rad/s for a
//! command) and its multiplier `λ_r‖G_r‖` is independent of how the row was
//! scaled. The residuals (all ≥ 0) and their tolerances:
//!
//! | residual | definition | tolerance |
//! |---|---|---|
//! | `primal` | `max_r (G_r x − h_r)₊ / ‖G_r‖` | [`Certificate::PRIMAL_TOLERANCE`] = 1e−7 |
//! | `equality` | `‖Ax − b‖∞ / (1 + ‖b‖∞)` | 1e−7 |
//! | `dual` | `max_r (−λ_r‖G_r‖)₊ / (1 + ‖λ‖∞)` | [`Certificate::DUAL_TOLERANCE`] = 1e−9 |
//! | `stationarity` | `‖Hx + f + Aᵀν + Gᵀλ‖∞ / (1 + ‖Hx‖∞ + ‖f‖∞ + ‖Aᵀν‖∞ + ‖Gᵀλ‖∞)` | [`Certificate::STATIONARITY_TOLERANCE`] = 1e−8 |
//! | `complementarity` | `max_r |λ_r| · |h_r − G_r x| / (1 + ‖λ‖∞)` | [`Certificate::COMPLEMENTARITY_TOLERANCE`] = 1e−8 |
//!
//! (‖λ‖∞ over the normalised multipliers.) A zero row of G is a row only
//! when `h_r < 0` (then it cannot hold: its primal residual is `−h_r`).
//! Primal feasibility alone makes a command *feasible*; all four make it
//! *certified* (optimal).

use serde::Serialize;

/// Worst normalised residuals of the KKT conditions for one command (see
/// the module docs for the definitions and tolerances).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Certificate {
    /// Largest inequality-row violation, as a distance in x-space (≥ 0).
    pub primal: f64,
    /// Relative residual of the equality rows (hard task; 0 without).
    pub equality: f64,
    /// Largest negative multiplier, relative.
    pub dual: f64,
    /// Relative stationarity residual.
    pub stationarity: f64,
    /// Largest multiplier × slack product, relative.
    pub complementarity: f64,
    /// Worst shortfall of the next-step distance check (m, ≥ 0; 0 when
    /// the check holds or did not run): how far the command's predicted
    /// step ends below `min(d_s − tol, d)` (see
    /// [`crate::control::NextStepCheck`]).
    pub distance: f64,
}

impl Certificate {
    /// Tolerance on `primal` (distance in x-space) and on `equality`.
    pub const PRIMAL_TOLERANCE: f64 = 1e-7;
    /// Tolerance on `dual`.
    pub const DUAL_TOLERANCE: f64 = 1e-9;
    /// Tolerance on `stationarity`.
    pub const STATIONARITY_TOLERANCE: f64 = 1e-8;
    /// Tolerance on `complementarity`.
    pub const COMPLEMENTARITY_TOLERANCE: f64 = 1e-8;

    /// Every row holds: the command is feasible.
    pub fn feasible(&self) -> bool {
        self.primal <= Self::PRIMAL_TOLERANCE && self.equality <= Self::PRIMAL_TOLERANCE
    }

    /// Feasible and the optimality conditions hold: the command is the QP's
    /// minimiser.
    pub fn certified(&self) -> bool {
        self.feasible()
            && self.dual <= Self::DUAL_TOLERANCE
            && self.stationarity <= Self::STATIONARITY_TOLERANCE
            && self.complementarity <= Self::COMPLEMENTARITY_TOLERANCE
    }

    /// The element-wise maximum of two certificates (worst over cycles).
    pub fn worst(&self, other: &Certificate) -> Certificate {
        Certificate {
            primal: self.primal.max(other.primal),
            equality: self.equality.max(other.equality),
            dual: self.dual.max(other.dual),
            stationarity: self.stationarity.max(other.stationarity),
            complementarity: self.complementarity.max(other.complementarity),
            distance: self.distance.max(other.distance),
        }
    }

    /// Evaluates the certificate of x with multipliers ν (length m_e) and λ
    /// (length m_i) for the QP `(H, f, A, b, G, h)`, all row-major dense
    /// (H: n × n full, A: m_e × n, G: m_i × n); `include` selects the
    /// inequality rows of the problem (`None`: all; an excluded row must
    /// have λ_r = 0 and is not checked). `scratch` has length ≥ 3n. No
    /// allocation. A NaN anywhere gives infinite residuals.
    #[allow(clippy::too_many_arguments)]
    pub fn evaluate(
        hess: &[f64],
        f: &[f64],
        a: &[f64],
        b: &[f64],
        g: &[f64],
        h: &[f64],
        include: Option<&[bool]>,
        x: &[f64],
        nu: &[f64],
        lambda: &[f64],
        scratch: &mut [f64],
    ) -> Certificate {
        let n = x.len();
        let (hx, rest) = scratch[..3 * n].split_at_mut(n);
        let (at, gt) = rest.split_at_mut(n);
        // One pass over the inequality rows: violation, normalised
        // multiplier, complementarity, and Gᵀλ.
        gt.iter_mut().for_each(|v| *v = 0.0);
        let (mut primal, mut l_inf, mut l_neg, mut comp) = (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64);
        let mut nan = false;
        for (r, (gr, (&hr, &lr))) in g.chunks_exact(n).zip(h.iter().zip(lambda)).enumerate() {
            if include.is_some_and(|v| !v[r]) {
                continue;
            }
            let norm = gr.iter().map(|v| v * v).sum::<f64>().sqrt();
            let gx = dot(gr, x);
            let v = if norm == 0.0 { -hr } else { (gx - hr) / norm };
            nan |= v.is_nan() || lr.is_nan();
            primal = primal.max(v);
            let ln = lr * norm;
            l_inf = l_inf.max(ln.abs());
            l_neg = l_neg.max(-ln);
            if lr != 0.0 {
                comp = comp.max((lr * (hr - gx)).abs());
                for (t, gc) in gt.iter_mut().zip(gr) {
                    *t += gc * lr;
                }
            }
        }
        let b_inf = b.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        let mut eq = 0.0_f64;
        at.iter_mut().for_each(|v| *v = 0.0);
        for ((ai, &bi), &ni) in a.chunks_exact(n).zip(b).zip(nu) {
            eq = eq.max((dot(ai, x) - bi).abs());
            for (t, ac) in at.iter_mut().zip(ai) {
                *t += ac * ni;
            }
        }
        for (hc, row) in hx.iter_mut().zip(hess.chunks_exact(n)) {
            *hc = dot(row, x);
        }
        let inf = |v: &[f64]| v.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        let mut res_inf = 0.0_f64;
        for c in 0..n {
            res_inf = res_inf.max((hx[c] + f[c] + at[c] + gt[c]).abs());
        }
        let stationarity = res_inf / (1.0 + inf(hx) + inf(f) + inf(at) + inf(gt));
        let fix = |v: f64| if nan || v.is_nan() { f64::INFINITY } else { v };
        Certificate {
            primal: fix(primal),
            equality: fix(eq / (1.0 + b_inf)),
            dual: fix(l_neg / (1.0 + l_inf)),
            stationarity: fix(stationarity),
            complementarity: fix(comp / (1.0 + l_inf)),
            distance: 0.0,
        }
    }
}

/// `max_r (G_r x − h_r)₊ / ‖G_r‖` over the included rows; a zero row
/// counts with `(−h_r)₊`; NaN anywhere gives infinity.
pub fn primal_residual(g: &[f64], h: &[f64], include: Option<&[bool]>, x: &[f64]) -> f64 {
    let n = x.len();
    let mut worst = 0.0_f64;
    for r in 0..h.len() {
        if include.is_some_and(|v| !v[r]) {
            continue;
        }
        let gr = &g[r * n..(r + 1) * n];
        let norm = norm2(gr);
        let v = if norm == 0.0 { -h[r] } else { (dot(gr, x) - h[r]) / norm };
        if v.is_nan() {
            return f64::INFINITY;
        }
        worst = worst.max(v);
    }
    worst
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm2(a: &[f64]) -> f64 {
    a.iter().map(|v| v * v).sum::<f64>().sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_minimiser_is_certified_and_a_perturbed_point_is_not() {
        // min ½‖x‖² − 2x₁ − 2x₂ s.t. x₁ + x₂ ≤ 1.5: x = (0.75, 0.75), λ = 1.25.
        let hess = [1.0, 0.0, 0.0, 1.0];
        let f = [-2.0, -2.0];
        let g = [1.0, 1.0];
        let h = [1.5];
        let mut s = [0.0; 6];
        let c = Certificate::evaluate(&hess, &f, &[], &[], &g, &h, None, &[0.75, 0.75], &[], &[1.25], &mut s);
        assert!(c.certified(), "{c:?}");
        assert!(c.primal == 0.0 && c.stationarity < 1e-15);
        // Feasible but not optimal.
        let c = Certificate::evaluate(&hess, &f, &[], &[], &g, &h, None, &[0.5, 0.75], &[], &[1.25], &mut s);
        assert!(c.feasible() && !c.certified(), "{c:?}");
        // A violation is measured as a distance: (1 + 1 − 1.5)/√2.
        let c = Certificate::evaluate(&hess, &f, &[], &[], &g, &h, None, &[1.0, 1.0], &[], &[1.0], &mut s);
        assert!((c.primal - 0.5 / 2f64.sqrt()).abs() < 1e-15 && !c.feasible());
        // A negative multiplier fails the dual part.
        let c = Certificate::evaluate(&hess, &f, &[], &[], &g, &h, None, &[0.75, 0.75], &[], &[-1.0], &mut s);
        assert!(c.dual > 0.1 && !c.certified());
        // NaN is never certified.
        let c = Certificate::evaluate(&hess, &f, &[], &[], &g, &h, None, &[f64::NAN, 0.0], &[], &[0.0], &mut s);
        assert!(!c.feasible() && !c.certified());
    }
}
