//! Working-set candidates for the QP (see the `qp` module docs, "Working-set
//! check").
//!
//! Both QP variants, written over u with the task equality (hard) or with δ
//! eliminated (soft), have the form
//!
//! ```text
//!  minimise ½ uᵀ H u + fᵀ u   subject to  E u = b (hard only),  G u ≤ h
//! ```
//!
//! with H positive definite. Let u₀ be the minimiser without inequalities and
//! `K = Q⁻¹ − Q⁻¹J̄ᵀ(J̄Q⁻¹J̄ᵀ + μ²I)⁻¹J̄Q⁻¹` (ζ block: `Q_ζ⁻¹`), with μ² = 0 for
//! the hard task (K is then H⁻¹ projected onto the null space of E) and
//! μ² = 1/λ_δ for the soft one (K = H⁻¹ by the Woodbury identity). For a
//! working set W of rows held with equality, the equality-constrained
//! minimiser and the multipliers of its rows are
//!
//! ```text
//!  (G_W K G_Wᵀ) λ = G_W u₀ − h_W,     u = u₀ − K G_Wᵀ λ.
//! ```
//!
//! When λ ≥ 0 and every row of G u ≤ h holds, u satisfies the KKT
//! conditions of the QP, and since H is positive definite it is the QP's
//! unique minimiser.

use nalgebra::{Cholesky, Const};

/// Relative tolerance on a row `G_r u ≤ h_r` (scaled by `1 + |h_r|`) and on
/// a multiplier (scaled by `1 + max |λ|`) for a candidate to be accepted.
const KKT_TOLERANCE: f64 = 1e-9;

/// Buffers of the working-set check, sized at construction.
#[derive(Debug, Clone)]
pub(super) struct WorkingSet {
    n: usize,
    /// K, row-major n × n.
    k: Vec<f64>,
    /// `L⁻¹J̄Q⁻¹`, row-major 6 × n (the first m rows are used).
    v: Vec<f64>,
    /// Rows of the working set.
    rows: Vec<usize>,
    /// `K g_r` for each working row, row-major |W| × n.
    kg: Vec<f64>,
    /// `G_W K G_Wᵀ`, factored in place (lower triangle), |W| × |W|.
    schur: Vec<f64>,
    /// Multipliers of the working rows.
    lambda: Vec<f64>,
    /// Right-hand side of the Schur system (then its solution).
    rhs: Vec<f64>,
    /// The candidate (the accepted minimiser after [`WorkingSet::solve`]).
    pub(super) u: Vec<f64>,
    /// Rows that held with a positive multiplier in the last accepted
    /// solution, indexed by row identity (see [`super::QpController`]).
    pub(super) previous: Vec<bool>,
}

impl WorkingSet {
    /// Buffers for n variables, `n_rows` inequality rows and `n_ids` row
    /// identities.
    pub(super) fn new(n: usize, n_rows: usize, n_ids: usize) -> Self {
        WorkingSet {
            n,
            k: vec![0.0; n * n],
            v: vec![0.0; 6 * n],
            rows: Vec::with_capacity(n_rows),
            kg: vec![0.0; n_rows * n],
            schur: vec![0.0; n_rows * n_rows],
            lambda: vec![0.0; n_rows],
            rhs: vec![0.0; n_rows],
            u: vec![0.0; n],
            previous: vec![false; n_ids],
        }
    }

    /// Fills K from the Cholesky factor of the padded Gram matrix
    /// `J̄Q⁻¹J̄ᵀ + μ²I` (the one the closed form used), J̄ (m × n_eta, read
    /// through `jt(i, c) = J̄_ic`) and the weights (length n).
    pub(super) fn set_metric(
        &mut self,
        chol: &Cholesky<f64, Const<6>>,
        m: usize,
        n_eta: usize,
        jt: impl Fn(usize, usize) -> f64,
        weights: &[f64],
    ) {
        let n = self.n;
        self.k.iter_mut().for_each(|v| *v = 0.0);
        for (c, w) in weights.iter().enumerate() {
            self.k[c * n + c] = 1.0 / w;
        }
        // V = L⁻¹ J̄ Q⁻¹ (m × n_eta, forward substitution column by column);
        // K_η = Q_η⁻¹ − VᵀV.
        let l = chol.l_dirty();
        for (c, w) in weights.iter().enumerate().take(n_eta) {
            for i in 0..m {
                let mut s = jt(i, c) / w;
                for j in 0..i {
                    s -= l[(i, j)] * self.v[j * n + c];
                }
                self.v[i * n + c] = s / l[(i, i)];
            }
        }
        for c in 0..n_eta {
            for d in c..n_eta {
                let dot: f64 = (0..m).map(|i| self.v[i * n + c] * self.v[i * n + d]).sum();
                self.k[c * n + d] -= dot;
                if d != c {
                    self.k[d * n + c] -= dot;
                }
            }
        }
    }

    /// Loads the working set: the rows whose identity was active in the last
    /// accepted solution (and whose G row is not zero), or, when there is
    /// none, the rows u₀ violates.
    pub(super) fn start(&mut self, g: &[f64], h: &[f64], u0: &[f64], identity: impl Fn(usize) -> usize) {
        let n = self.n;
        self.rows.clear();
        for r in 0..h.len() {
            let gr = &g[r * n..(r + 1) * n];
            if self.previous[identity(r)] && gr.iter().any(|v| *v != 0.0) {
                self.rows.push(r);
            }
        }
        if self.rows.is_empty() {
            for r in 0..h.len() {
                if violation(&g[r * n..(r + 1) * n], h[r], u0) > 0.0 {
                    self.rows.push(r);
                }
            }
        }
    }

    /// Up to `attempts` candidates, as in a primal active-set method: the
    /// minimiser with the working set held as equalities; while it is not
    /// the QP's solution, the working set without its most negative
    /// multiplier or, when every multiplier is ≥ 0, with the most violated
    /// row added. A row that depends on the working set (for instance a third
    /// row on the two platform velocities of a differential drive) replaces
    /// the working row whose multiplier reaches zero first when the new
    /// row's multiplier grows (the dual step of Goldfarb and Idnani). True
    /// when a candidate satisfies the KKT conditions (it is then in
    /// `self.u`); false when none did within `attempts`, or the rows cannot
    /// all hold.
    pub(super) fn solve(&mut self, g: &[f64], h: &[f64], u0: &[f64], attempts: u32) -> bool {
        let n = self.n;
        // Whether the last row of the working set was just added to a set
        // whose multipliers are in `self.lambda`.
        let mut appended = false;
        for _ in 0..attempts {
            let nw = self.rows.len();
            if nw == 0 {
                return false;
            }
            // K g_r for each working row, then the Schur complement.
            for (a, &r) in self.rows.iter().enumerate() {
                let gr = &g[r * n..(r + 1) * n];
                for i in 0..n {
                    let ki = &self.k[i * n..(i + 1) * n];
                    self.kg[a * n + i] = ki.iter().zip(gr).map(|(x, y)| x * y).sum();
                }
            }
            for a in 0..nw {
                let ga = &g[self.rows[a] * n..(self.rows[a] + 1) * n];
                for b in 0..=a {
                    let kgb = &self.kg[b * n..(b + 1) * n];
                    self.schur[a * nw + b] = ga.iter().zip(kgb).map(|(x, y)| x * y).sum();
                }
                self.rhs[a] = ga.iter().zip(u0).map(|(x, y)| x * y).sum::<f64>() - h[self.rows[a]];
            }
            if let Err(j) = cholesky_in_place(&mut self.schur[..nw * nw], nw) {
                if !(appended && j == nw - 1) {
                    // A dependent row in the starting set: leave it out (it
                    // is still checked against the candidate).
                    self.rows.remove(j);
                    appended = false;
                    continue;
                }
                // The new row depends on the others: S_W c = G_W K g_new,
                // with L⁻¹G_W K g_new already in row j of the factor.
                let c = &mut self.rhs[..j];
                for (p, cp) in c.iter_mut().enumerate() {
                    *cp = self.schur[j * nw + p];
                }
                for i in (0..j).rev() {
                    let mut v = c[i];
                    for (p, cp) in c.iter().enumerate().skip(i + 1) {
                        v -= self.schur[p * nw + i] * cp;
                    }
                    c[i] = v / self.schur[i * nw + i];
                }
                let mut leave = None;
                let mut ratio = f64::INFINITY;
                for (a, &ca) in c.iter().enumerate() {
                    if ca > 0.0 && self.lambda[a] / ca < ratio {
                        (leave, ratio) = (Some(a), self.lambda[a] / ca);
                    }
                }
                let Some(a) = leave else {
                    return false;
                };
                self.rows.remove(a);
                appended = false;
                continue;
            }
            cholesky_solve(&self.schur[..nw * nw], nw, &mut self.rhs[..nw]);
            self.lambda[..nw].copy_from_slice(&self.rhs[..nw]);
            self.u.copy_from_slice(u0);
            for a in 0..nw {
                let la = self.lambda[a];
                for (u, kg) in self.u.iter_mut().zip(&self.kg[a * n..(a + 1) * n]) {
                    *u -= la * kg;
                }
            }
            if !self.u.iter().all(|v| v.is_finite()) {
                return false;
            }
            // KKT check, and the next working set.
            let lscale = 1.0 + self.lambda[..nw].iter().fold(0.0_f64, |a, v| a.max(v.abs()));
            let (mut drop, mut lmin) = (None, -KKT_TOLERANCE * lscale);
            for a in 0..nw {
                if self.lambda[a] < lmin {
                    (drop, lmin) = (Some(a), self.lambda[a]);
                }
            }
            let (mut add, mut worst) = (None, 0.0);
            for r in 0..h.len() {
                let gr = &g[r * n..(r + 1) * n];
                let v = violation(gr, h[r], &self.u);
                if v > KKT_TOLERANCE * (1.0 + h[r].abs()) && !self.rows.contains(&r) {
                    let scaled = v / gr.iter().map(|x| x * x).sum::<f64>().sqrt();
                    if scaled > worst {
                        (add, worst) = (Some(r), scaled);
                    }
                }
            }
            match (drop, add) {
                (None, None) => return true,
                (Some(a), _) => {
                    self.rows.remove(a);
                    appended = false;
                }
                (None, Some(r)) => {
                    self.rows.push(r);
                    appended = true;
                }
            }
        }
        false
    }

    /// Size of the current working set.
    pub(super) fn len(&self) -> usize {
        self.rows.len()
    }

    /// Marks the rows of the accepted candidate with a positive multiplier
    /// as the next cycle's starting working set.
    pub(super) fn remember(&mut self, identity: impl Fn(usize) -> usize) {
        self.previous.iter_mut().for_each(|v| *v = false);
        for (a, &r) in self.rows.iter().enumerate() {
            if self.lambda[a] > 0.0 {
                self.previous[identity(r)] = true;
            }
        }
    }
}

/// `g·u − h`.
pub(super) fn violation(g: &[f64], h: f64, u: &[f64]) -> f64 {
    g.iter().zip(u).map(|(a, b)| a * b).sum::<f64>() - h
}

/// Cholesky factorisation `S = LLᵀ` of the k × k row-major matrix whose
/// lower triangle `s` holds, in place (L in the lower triangle). `Err(j)`
/// when S is not numerically positive definite: pivot j is at most 1e−12 of
/// `S_jj` (row j depends on the rows before it) or not finite.
fn cholesky_in_place(s: &mut [f64], k: usize) -> Result<(), usize> {
    for j in 0..k {
        let sjj = s[j * k + j];
        let mut d = sjj;
        for p in 0..j {
            d -= s[j * k + p] * s[j * k + p];
        }
        if !(d > 1e-12 * sjj && d.is_finite()) {
            return Err(j);
        }
        let d = d.sqrt();
        s[j * k + j] = d;
        for i in j + 1..k {
            let mut v = s[i * k + j];
            for p in 0..j {
                v -= s[i * k + p] * s[j * k + p];
            }
            s[i * k + j] = v / d;
        }
    }
    Ok(())
}

/// Solves `LLᵀx = b` in place with the factor of [`cholesky_in_place`].
fn cholesky_solve(l: &[f64], k: usize, b: &mut [f64]) {
    for i in 0..k {
        let mut v = b[i];
        for p in 0..i {
            v -= l[i * k + p] * b[p];
        }
        b[i] = v / l[i * k + i];
    }
    for i in (0..k).rev() {
        let mut v = b[i];
        for p in i + 1..k {
            v -= l[p * k + i] * b[p];
        }
        b[i] = v / l[i * k + i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_a_spd_system_and_rejects_a_singular_one() {
        // S = AAᵀ + I for a fixed A; x compared with a direct solve.
        let a = [[1.0, 2.0, 0.5], [0.0, -1.0, 3.0], [2.0, 0.5, 1.0]];
        let mut s = vec![0.0; 9];
        for i in 0..3 {
            for j in 0..3 {
                s[i * 3 + j] = (0..3).map(|p| a[i][p] * a[j][p]).sum::<f64>() + f64::from(u8::from(i == j));
            }
        }
        let full = nalgebra::Matrix3::from_row_slice(&s);
        let b = nalgebra::Vector3::new(1.0, -2.0, 0.25);
        let expected = full.try_inverse().unwrap() * b;
        assert_eq!(cholesky_in_place(&mut s, 3), Ok(()));
        let mut x = [b[0], b[1], b[2]];
        cholesky_solve(&s, 3, &mut x);
        for i in 0..3 {
            assert!((x[i] - expected[i]).abs() <= 1e-12, "{x:?} vs {expected:?}");
        }
        // The second row repeats the first: singular at pivot 1.
        let mut t = vec![1.0, 1.0, 1.0, 1.0];
        assert_eq!(cholesky_in_place(&mut t, 2), Err(1));
    }

    /// K = I (no task rows, Q = I) for two variables.
    fn identity_metric() -> WorkingSet {
        let mut ws = WorkingSet::new(2, 3, 3);
        let chol = nalgebra::Matrix6::identity().cholesky().unwrap();
        ws.set_metric(&chol, 0, 2, |_, _| 0.0, &[1.0, 1.0]);
        ws
    }

    #[test]
    fn a_dependent_row_replaces_the_row_whose_multiplier_vanishes_first() {
        // Project u₀ = (2, 2) onto u₁ ≤ 1, u₂ ≤ 1, u₁ + u₂ ≤ 1.5: the
        // minimiser is (0.75, 0.75) with only the third row active (λ = 1.25).
        // Starting from the first two rows, the third depends on them.
        let g = [1.0, 0.0, 0.0, 1.0, 1.0, 1.0];
        let h = [1.0, 1.0, 1.5];
        let u0 = [2.0, 2.0];
        let mut ws = identity_metric();
        ws.previous[0] = true;
        ws.previous[1] = true;
        ws.start(&g, &h, &u0, |r| r);
        assert_eq!(ws.len(), 2);
        assert!(!ws.solve(&g, &h, &u0, 3), "four candidates are needed");
        ws.start(&g, &h, &u0, |r| r);
        assert!(ws.solve(&g, &h, &u0, 4));
        assert!(
            (ws.u[0] - 0.75).abs() < 1e-14 && (ws.u[1] - 0.75).abs() < 1e-14,
            "{:?}",
            ws.u
        );
        ws.remember(|r| r);
        assert_eq!(ws.previous, vec![false, false, true]);
        assert!((ws.lambda[0] - 1.25).abs() < 1e-14);
    }

    #[test]
    fn contradictory_rows_give_no_candidate() {
        // u₁ ≤ −1 and u₁ ≥ 1.
        let g = [1.0, 0.0, -1.0, 0.0, 0.0, 0.0];
        let h = [-1.0, -1.0, 1.0];
        let u0 = [2.0, 2.0];
        let mut ws = identity_metric();
        ws.start(&g, &h, &u0, |r| r);
        assert!(!ws.solve(&g, &h, &u0, 10));
    }
}
