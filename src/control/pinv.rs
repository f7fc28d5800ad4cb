//! The global approach: the closed-form pseudo-inverse law (docs/global-law.md#the-global-approach-pseudo-inverse-law).
//!
//! ```text
//!  η = J̄⁺ b + (I − J̄⁺J̄) g,     b = ξ̇* + W e,   g = −∇_η P = −Sᵀ∇_q P
//!  J̄⁺ = J̄ᵀ (J̄J̄ᵀ + μ² I)⁻¹      (μ = 0: exact; μ > 0: damped least squares)
//! ```
//!
//! With μ = 0 and J̄ of full row rank, `J̄J̄⁺ = I` and the error obeys
//! `ė = −W e` exactly in continuous time; the internal motion `N g`
//! decreases P (`Ṗ_int = −‖N∇_η P‖² ≤ 0`, docs/global-law.md#redundancy-term — the seed's term without
//! the gradient is corrected). Using g instead of N g gives the same η.
//! Steering rates ζ (car-like and steered platforms) are not commanded by
//! this law and are set to 0.

use nalgebra::{DMatrix, Matrix6, SymmetricEigen};

use super::tracking::{Tracking, padded_gram};
use super::{Command, ControlStatus, Controller};
use crate::collision::CollisionWorld;
use crate::collision::Obstacle;
use crate::criteria::Criterion;
use crate::error::{Error, Result};
use crate::model::MobileManipulator;
use crate::target::Target;
use crate::task::Task;

/// Damping used when the exact law meets a singular J̄J̄ᵀ (μ = 0.05, docs/global-law.md#damped-least-squares).
pub const SINGULAR_FALLBACK_MU: f64 = 0.05;

/// Choice of (pseudo-)inverse.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PseudoInverse {
    /// μ = 0; if J̄J̄ᵀ is numerically singular the cycle falls back to
    /// μ = [`SINGULAR_FALLBACK_MU`] and reports `Damped`.
    Exact,
    /// Constant damping μ (same units as J̄'s singular values).
    Damped {
        /// μ ≥ 0.
        mu: f64,
    },
    /// Variable damping on the smallest singular value (docs/global-law.md#damped-least-squares (a)):
    /// `μ² = (1 − (σ_min/ε_σ)²) μ_max²` if σ_min < ε_σ, else 0.
    Adaptive {
        /// ε_σ > 0 (default 0.05).
        eps_sigma: f64,
        /// μ_max ≥ 0 (default 0.05).
        mu_max: f64,
    },
}

/// Settings of the pseudo-inverse controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinvSettings {
    /// The inverse.
    pub pseudo_inverse: PseudoInverse,
    /// Bound on ‖g‖ (Euclidean norm in η units): g is scaled down to this norm
    /// when larger. A repulsive potential grows like 1/d³ near contact and can
    /// otherwise command null-space velocities far beyond what the integrator
    /// or the robot can follow (a robot started inside an obstacle was moved
    /// 84 km in one step). Default [`PinvSettings::DEFAULT_NULL_SPACE_NORM_MAX`]; `inf` = no
    /// bound.
    pub null_space_norm_max: f64,
}

impl PinvSettings {
    /// Default bound on ‖g‖, in η units (10): above every ‖g‖ that the
    /// shipped scenarios reach (at most 5.6, in G2), so their results are
    /// unchanged.
    pub const DEFAULT_NULL_SPACE_NORM_MAX: f64 = 10.0;
}

impl Default for PinvSettings {
    fn default() -> Self {
        PinvSettings {
            pseudo_inverse: PseudoInverse::Exact,
            null_space_norm_max: Self::DEFAULT_NULL_SPACE_NORM_MAX,
        }
    }
}

/// The closed-form global law of docs/global-law.md#the-global-approach-pseudo-inverse-law as a [`Controller`].
#[derive(Debug, Clone)]
pub struct PinvController {
    tr: Tracking,
    settings: PinvSettings,
    cmd: Command,
}

impl PinvController {
    /// The tracking quantities of the last cycle (kinematics, distances,
    /// e, b, J̄, ∇_η P).
    pub fn tracking(&self) -> &Tracking {
        &self.tr
    }

    /// Builds the controller. Obstacles (possibly none) are used by an
    /// obstacle criterion and for the distance diagnostics.
    pub fn new(
        robot: &MobileManipulator,
        task: Task,
        criteria: Vec<Criterion>,
        obstacles: Vec<Obstacle>,
        settings: PinvSettings,
    ) -> Result<Self> {
        if settings.null_space_norm_max.is_nan() || settings.null_space_norm_max <= 0.0 {
            return Err(Error::param(
                "controller.null_space_norm_max",
                format!("must be > 0, got {}", settings.null_space_norm_max),
            ));
        }
        match settings.pseudo_inverse {
            PseudoInverse::Exact => {}
            PseudoInverse::Damped { mu } if mu.is_finite() && mu >= 0.0 => {}
            PseudoInverse::Adaptive { eps_sigma, mu_max } if eps_sigma > 0.0 && mu_max >= 0.0 && mu_max.is_finite() => {
            }
            other => {
                return Err(Error::param(
                    "controller.pseudo_inverse",
                    format!("invalid damping {other:?}"),
                ));
            }
        }
        Ok(PinvController {
            tr: Tracking::new(robot, task, criteria, obstacles, None)?,
            cmd: Command::zeros(robot, 0),
            settings,
        })
    }

    /// `M = J̄J̄ᵀ + μ²I` padded with the identity to 6 × 6.
    fn gram(&self, mu2: f64) -> Matrix6<f64> {
        padded_gram(&self.tr.jt, 0, self.tr.jt.ncols(), mu2)
    }

    /// σ_min(J̄), or 0 when it cannot be computed (non-finite entries, no
    /// convergence within 200 sweeps).
    fn smallest_singular_value(&self) -> f64 {
        let m = self.tr.jt.nrows();
        let mut g = self.gram(0.0);
        if g.iter().any(|v| !v.is_finite()) {
            return 0.0;
        }
        let pad = (0..m).map(|i| g[(i, i)]).fold(1.0, f64::max) * 2.0;
        for i in m..6 {
            g[(i, i)] = pad;
        }
        match SymmetricEigen::try_new(g, f64::EPSILON, 200) {
            Some(eig) => eig
                .eigenvalues
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min)
                .max(0.0)
                .sqrt(),
            None => 0.0,
        }
    }

    /// Solves `y = (J̄J̄ᵀ + μ²I)⁻¹ v` for the first m entries of `v`, in place.
    fn solve(chol: &nalgebra::Cholesky<f64, nalgebra::U6>, v: &mut [f64]) {
        let mut x = nalgebra::Vector6::zeros();
        x.as_mut_slice()[..v.len()].copy_from_slice(v);
        chol.solve_mut(&mut x);
        v.copy_from_slice(&x.as_slice()[..v.len()]);
    }

    fn cycle(&mut self, q: &[f64], target: &Target) -> Result<()> {
        let p = self.tr.evaluate(q, target)?;
        let gnorm = self.tr.grad.iter().map(|v| v * v).sum::<f64>().sqrt();
        if gnorm > self.settings.null_space_norm_max {
            let s = self.settings.null_space_norm_max / gnorm;
            self.tr.grad.iter_mut().for_each(|v| *v *= s);
        }

        // Damping and factorisation.
        let (mut mu2, mut status) = match self.settings.pseudo_inverse {
            PseudoInverse::Exact => (0.0, ControlStatus::Exact),
            PseudoInverse::Damped { mu } => (mu * mu, ControlStatus::Damped { mu2: mu * mu }),
            PseudoInverse::Adaptive { eps_sigma, mu_max } => {
                let s = self.smallest_singular_value();
                if s < eps_sigma {
                    let mu2 = (1.0 - (s / eps_sigma).powi(2)) * mu_max * mu_max;
                    (mu2, ControlStatus::Damped { mu2 })
                } else {
                    (0.0, ControlStatus::Exact)
                }
            }
        };
        let scale = (0..self.tr.jt.nrows())
            .map(|i| self.tr.jt.row(i).norm_squared())
            .fold(1e-300, f64::max);
        let chol = match self.gram(mu2).cholesky() {
            Some(c) if mu2 > 0.0 || self.smallest_singular_value().powi(2) > 1e-12 * scale => c,
            _ => {
                mu2 = SINGULAR_FALLBACK_MU * SINGULAR_FALLBACK_MU;
                status = ControlStatus::Damped { mu2 };
                self.gram(mu2)
                    .cholesky()
                    .ok_or_else(|| Error::param("controller", "damped Gram matrix is not positive definite"))?
            }
        };

        // η = J̄ᵀ M⁻¹ b + g − J̄ᵀ M⁻¹ J̄ g, with g = −∇_η P.
        let m = self.tr.jt.nrows();
        let n = self.tr.jt.ncols();
        let mut y = [0.0f64; 6];
        for (i, yi) in y.iter_mut().enumerate().take(m) {
            let jg: f64 = (0..n).map(|c| -self.tr.jt[(i, c)] * self.tr.grad[c]).sum();
            *yi = self.tr.b[i] - jg;
        }
        Self::solve(&chol, &mut y[..m]);
        let eta = &mut self.cmd.u[..n];
        for (c, out) in eta.iter_mut().enumerate() {
            let mut s = -self.tr.grad[c];
            for (i, yi) in y.iter().enumerate().take(m) {
                s += self.tr.jt[(i, c)] * yi;
            }
            *out = s;
        }
        self.cmd.u[n..].iter_mut().for_each(|z| *z = 0.0);
        if self.cmd.u.iter().any(|v| !v.is_finite()) {
            self.cmd.u.iter_mut().for_each(|v| *v = 0.0);
            status = ControlStatus::SafeStop;
        }
        self.cmd.status = status;
        self.cmd.diagnostics = self.tr.diagnostics(p);
        Ok(())
    }

    /// `(J̄⁺, N = I − J̄⁺J̄)` at the last cycle with the given damping μ²
    /// (allocates; for analysis and tests).
    pub fn projector(&self, mu2: f64) -> (DMatrix<f64>, DMatrix<f64>) {
        let m = self.tr.jt.nrows();
        let n = self.tr.jt.ncols();
        let g = self.gram(mu2).fixed_view::<6, 6>(0, 0).into_owned();
        let gm = DMatrix::from_fn(m, m, |i, j| g[(i, j)]);
        let inv = gm.try_inverse().unwrap_or_else(|| DMatrix::zeros(m, m));
        let pinv = self.tr.jt.transpose() * inv;
        let nproj = DMatrix::identity(n, n) - &pinv * &self.tr.jt;
        (pinv, nproj)
    }
}

impl Controller for PinvController {
    fn name(&self) -> &str {
        "pinv"
    }

    fn robot(&self) -> &MobileManipulator {
        self.tr.kin.robot()
    }

    fn control(&mut self, q: &[f64], target: &Target) -> Result<&Command> {
        self.cycle(q, target)?;
        Ok(&self.cmd)
    }

    fn step(&mut self, q: &[f64], target: &Target) -> Result<&Command> {
        self.cycle(q, target)?;
        Ok(&self.cmd)
    }

    fn world(&self) -> &CollisionWorld {
        &self.tr.world
    }

    fn world_mut(&mut self) -> &mut CollisionWorld {
        &mut self.tr.world
    }
}
