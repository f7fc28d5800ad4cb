//! The fallbacks that are not plain attempts of the QP: the relaxed
//! dampers (one active-set solve over (u, σ)) and the damped pseudo-inverse
//! scaled into the velocity box.

use super::*;

impl QpController {
    /// The soft QP with the damper rows (joint, steering and obstacle
    /// dampers, each normalised) relaxed by the least uniform amount σ under
    /// which they can hold with the velocity box, the acceleration limit and
    /// the wheel speeds kept exact: one active-set solve of
    /// `min ½σ² + ½ε xᵀHx` over (x, σ), x = u − u₀, ε = 1e−6/(1 + max H_ii)
    /// (σ is minimised first, the task second). Its x-part is the minimiser
    /// of the soft QP whose damper rows are relaxed by that σ, with the
    /// multipliers λ = μ/ε of the (x, σ) problem's rows: the command is
    /// certified against those relaxed rows (`self.h_relaxed`).
    pub(super) fn relax_dampers(&mut self) -> Attempt {
        self.last_attempt = (true, Selection::Relaxed);
        let failed = Attempt::Failed(QpFailure::Infeasible);
        if !self.prepare(true) {
            return Attempt::Failed(QpFailure::NonFinite);
        }
        let n_u = self.u_prev.len();
        let n1 = n_u + 1;
        let n_in = self.rows.len();
        let scale = self.hess.iter().step_by(n_u + 1).fold(0.0_f64, |m, v| m.max(v.abs()));
        let eps = 1e-6 / (1.0 + scale);
        self.relax_hess.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..n_u {
            for j in 0..n_u {
                self.relax_hess[i * n1 + j] = eps * self.hess[i * n_u + j];
            }
        }
        self.relax_hess[n_u * n1 + n_u] = 1.0;
        self.relax_f.iter_mut().for_each(|v| *v = 0.0);
        self.relax_g.iter_mut().for_each(|v| *v = 0.0);
        // Rows 0..n_in: the exact parts (box: velocity and acceleration;
        // wheels); rows n_in..2n_in: the damper parts, with −σ‖G_r‖.
        for (r, row) in self.rows.iter().enumerate() {
            let gr = &self.g[r * n_u..(r + 1) * n_u];
            let gu0: f64 = gr.iter().zip(&self.u0).map(|(a, b)| a * b).sum();
            let norm = gr.iter().map(|v| v * v).sum::<f64>().sqrt();
            let (exact, damper) = match row {
                Row::Box { .. } => (self.h_box[r], self.box_parts[r][2]),
                Row::Wheel { .. } => (self.h[r], f64::INFINITY),
                Row::Obstacle { .. } | Row::User { .. } if norm > 0.0 => (f64::INFINITY, self.h[r]),
                Row::Obstacle { .. } | Row::User { .. } => (f64::INFINITY, f64::INFINITY),
            };
            let (a, b) = (r, n_in + r);
            if exact.is_finite() && norm > 0.0 {
                self.relax_g[a * n1..a * n1 + n_u].copy_from_slice(gr);
                self.relax_h[a] = exact - gu0;
            } else {
                self.relax_h[a] = 1.0;
            }
            if damper.is_finite() && norm > 0.0 {
                self.relax_g[b * n1..b * n1 + n_u].copy_from_slice(gr);
                self.relax_g[b * n1 + n_u] = -norm;
                self.relax_h[b] = damper - gu0;
            } else {
                self.relax_h[b] = 1.0;
            }
        }
        let outcome = self.relax.solve(
            &self.relax_hess,
            &self.relax_f,
            &[],
            &[],
            &self.relax_g,
            &self.relax_h,
            None,
        );
        if outcome != Outcome::Optimal {
            return failed;
        }
        let sigma = self.relax.x()[n_u].max(0.0);
        if !sigma.is_finite() {
            return failed;
        }
        for (r, row) in self.rows.iter().enumerate() {
            let gr = &self.g[r * n_u..(r + 1) * n_u];
            let norm = gr.iter().map(|v| v * v).sum::<f64>().sqrt();
            self.h_relaxed[r] = match row {
                Row::Box { .. } => {
                    let [vel, acc, damp] = self.box_parts[r];
                    let h = vel.min(acc).min(damp + sigma);
                    if h.is_finite() { h } else { 1.0 }
                }
                Row::Wheel { .. } => self.h[r],
                Row::Obstacle { .. } | Row::User { .. } if norm > 0.0 => self.h[r] + sigma * norm,
                // A zero row (no motion changes this distance, e.g. a normal
                // the platform cannot move along) cannot be relaxed by σ:
                // it is left out, and reported unmet if it does not hold.
                Row::Obstacle { .. } | Row::User { .. } => self.h[r].max(1.0),
            };
        }
        // The command and the multipliers of the relaxed rows: a box row's
        // exact and damper parts share its G row, so their multipliers add.
        let x = self.relax.x();
        for ((u, x), u0) in self.cmd.u.iter_mut().zip(x).zip(&self.u0) {
            *u = u0 + x;
        }
        let mu = self.relax.lambda();
        for r in 0..n_in {
            self.lambda[r] = (mu[r] + mu[n_in + r]) / eps;
        }
        self.certificate = self.certify(true, Selection::Relaxed);
        self.solved_by = SolvedBy::ActiveSet {
            active: self.relax.active_inequalities(),
            iterations: self.relax.iterations(),
        };
        if self.certificate.certified() {
            Attempt::Certified
        } else if self.certificate.feasible() {
            Attempt::Feasible
        } else {
            Attempt::Failed(QpFailure::Uncertified)
        }
    }

    /// Damped pseudo-inverse without inequalities,
    /// `η = g + Q⁻¹J̄ᵀ(J̄Q⁻¹J̄ᵀ + μ²I)⁻¹(b − J̄g)`, `g = −Q⁻¹c`, scaled
    /// uniformly into the velocity box; ζ = 0. NaN when it does not exist.
    pub(super) fn damped_fallback(&mut self) {
        // This closed form overwrites u₀ and the Gram factor.
        self.prepared = None;
        if !self.closed_form(self.settings.fallback_damping.powi(2)) {
            self.cmd.u.iter_mut().for_each(|v| *v = f64::NAN);
            return;
        }
        self.cmd.u.copy_from_slice(&self.u0);
        let mut scale: f64 = 1.0;
        for (i, u) in self.cmd.u.iter().enumerate() {
            let (lo, hi) = (self.settings.velocity.lower[i], self.settings.velocity.upper[i]);
            if *u > hi && *u > 0.0 {
                scale = scale.min(hi / u);
            } else if *u < lo && *u < 0.0 {
                scale = scale.min(lo / u);
            }
        }
        self.cmd.u.iter_mut().for_each(|v| *v *= scale.max(0.0));
    }
}
