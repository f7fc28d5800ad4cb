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
        }
    }

    /// Only the primal part, for a command without multipliers (a
    /// fallback): the optimality residuals are set to infinity.
    pub fn primal_only(g: &[f64], h: &[f64], include: Option<&[bool]>, x: &[f64]) -> Certificate {
        Certificate {
            primal: primal_residual(g, h, include, x),
            equality: 0.0,
            dual: f64::INFINITY,
            stationarity: f64::INFINITY,
            complementarity: f64::INFINITY,
        }
    }

    /// Evaluates the certificate of x with multipliers ν (length m_e) and λ
    /// (length m_i) for the QP `(H, f, A, b, G, h)`, all row-major dense
    /// (H: n × n full, A: m_e × n, G: m_i × n); `include` selects the
    /// inequality rows of the problem (`None`: all; an excluded row must
    /// have λ_r = 0 and is not checked). `scratch` has length n. No
    /// allocation. A non-finite input gives infinite residuals.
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
        let (m_e, m_i) = (b.len(), h.len());
        let inc = |r: usize| include.is_none_or(|v| v[r]);
        let primal = primal_residual(g, h, include, x);
        let b_inf = b.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        let mut eq = 0.0_f64;
        for i in 0..m_e {
            eq = eq.max((dot(&a[i * n..(i + 1) * n], x) - b[i]).abs());
        }
        let equality = eq / (1.0 + b_inf);
        // Normalised multipliers.
        let mut l_inf = 0.0_f64;
        let mut l_neg = 0.0_f64;
        for r in 0..m_i {
            if !inc(r) {
                continue;
            }
            let lr = lambda[r] * norm2(&g[r * n..(r + 1) * n]);
            l_inf = l_inf.max(lr.abs());
            l_neg = l_neg.max(-lr);
        }
        let dual = l_neg / (1.0 + l_inf);
        let mut comp = 0.0_f64;
        for r in 0..m_i {
            if !inc(r) {
                continue;
            }
            let s = h[r] - dot(&g[r * n..(r + 1) * n], x);
            if lambda[r] != 0.0 {
                comp = comp.max((lambda[r] * s).abs());
            }
        }
        let complementarity = comp / (1.0 + l_inf);
        // Stationarity, term by term for the scale.
        let (mut hx_inf, mut f_inf, mut at_inf, mut gt_inf, mut res_inf) =
            (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64);
        for c in 0..n {
            let hx: f64 = (0..n).map(|k| hess[c * n + k] * x[k]).sum();
            let at: f64 = (0..m_e).map(|i| a[i * n + c] * nu[i]).sum();
            let gt: f64 = (0..m_i).filter(|&r| inc(r)).map(|r| g[r * n + c] * lambda[r]).sum();
            scratch[c] = hx + f[c] + at + gt;
            hx_inf = hx_inf.max(hx.abs());
            f_inf = f_inf.max(f[c].abs());
            at_inf = at_inf.max(at.abs());
            gt_inf = gt_inf.max(gt.abs());
            res_inf = res_inf.max(scratch[c].abs());
        }
        let stationarity = res_inf / (1.0 + hx_inf + f_inf + at_inf + gt_inf);
        let nan_to_inf = |v: f64| if v.is_nan() { f64::INFINITY } else { v };
        Certificate {
            primal: nan_to_inf(primal),
            equality: nan_to_inf(equality),
            dual: nan_to_inf(dual),
            stationarity: nan_to_inf(stationarity),
            complementarity: nan_to_inf(complementarity),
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
        let mut s = [0.0; 2];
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
