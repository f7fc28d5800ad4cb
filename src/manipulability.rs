//! Manipulability of a wheeled mobile manipulator (docs/models.md#manipulability).
//!
//! * whole-system `w(q) = √det(J̄ J̄ᵀ)` with J̄ the selected rows of J̄_6;
//! * arm-only `w_a(q) = √det(J_a J_aᵀ)` with J_a the arm columns;
//! * the product `w · w_a` (docs/models.md#caveats).
//!
//! Gradients use Jacobi's formula (docs/models.md#gradient):
//! `∂w/∂q_k = w · tr(M⁻¹ H_k J̄ᵀ)`, `M = J̄J̄ᵀ`, `H_k = ∂J̄/∂q_k`, computed as
//! `w · Σ_{s,c} (H_k)_{sc} (M⁻¹J̄)_{sc}`. At a singular configuration
//! (M not positive definite) the measure is reported as 0 and its gradient
//! as zero, since `w` is not differentiable there.

use nalgebra::{Matrix6, Matrix6xX};

use crate::error::{Error, Result};
use crate::kinematics::{Kinematics, TaskRows};

/// Which manipulability measure to evaluate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Measure {
    /// Whole-system w (platform and arm columns).
    Whole,
    /// Arm-only w_a (arm columns).
    Arm,
    /// The product w · w_a.
    Product,
}

impl Measure {
    /// Name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Measure::Whole => "whole",
            Measure::Arm => "arm",
            Measure::Product => "product",
        }
    }
}

/// `M = J Jᵀ` of the selected rows and columns `c0..c1`, padded with the
/// identity beyond the first m rows so that a fixed-size Cholesky applies.
fn gram(j: &Matrix6xX<f64>, rows: &[usize], c0: usize, c1: usize) -> Matrix6<f64> {
    let mut m = Matrix6::identity();
    for (a, &ra) in rows.iter().enumerate() {
        for (b, &rb) in rows.iter().enumerate().take(a + 1) {
            let mut s = 0.0;
            for c in c0..c1 {
                s += j[(ra, c)] * j[(rb, c)];
            }
            m[(a, b)] = s;
            m[(b, a)] = s;
        }
    }
    m
}

/// `(√det M, M⁻¹)` or `None` when M is not positive definite.
fn sqrt_det_and_inverse(m: Matrix6<f64>) -> Option<(f64, Matrix6<f64>)> {
    let chol = m.cholesky()?;
    let l = chol.l_dirty();
    let w: f64 = (0..6).map(|i| l[(i, i)]).product();
    if !(w.is_finite() && w > 0.0) {
        return None;
    }
    Some((w, chol.inverse()))
}

impl Kinematics {
    fn column_range(&self, measure: Measure) -> (usize, usize) {
        let dm = self.robot().platform().mobility();
        match measure {
            Measure::Arm => (dm, self.jacobian.ncols()),
            _ => (0, self.jacobian.ncols()),
        }
    }

    /// Whole-system manipulability `w = √det(J̄J̄ᵀ)` for the selected rows
    /// (docs/models.md#definition-and-properties). Independent of (x, y, θ). No allocation.
    pub fn manipulability(&self, rows: TaskRows) -> f64 {
        let (c0, c1) = self.column_range(Measure::Whole);
        sqrt_det_and_inverse(gram(&self.jacobian, rows.rows(), c0, c1)).map_or(0.0, |(w, _)| w)
    }

    /// Arm-only manipulability `w_a = √det(J_a J_aᵀ)` for the selected rows
    /// (0 when the arm has fewer joints than the task has rows). No allocation.
    pub fn arm_manipulability(&self, rows: TaskRows) -> f64 {
        let (c0, c1) = self.column_range(Measure::Arm);
        if c1 - c0 < rows.dim() {
            return 0.0;
        }
        sqrt_det_and_inverse(gram(&self.jacobian, rows.rows(), c0, c1)).map_or(0.0, |(w, _)| w)
    }

    /// The value of a measure.
    pub fn measure(&self, measure: Measure, rows: TaskRows) -> f64 {
        match measure {
            Measure::Whole => self.manipulability(rows),
            Measure::Arm => self.arm_manipulability(rows),
            Measure::Product => self.manipulability(rows) * self.arm_manipulability(rows),
        }
    }

    /// Gradient of a measure with respect to q (length nq, docs/models.md#gradient), written
    /// into `grad`; returns the measure's value. The x, y, θ components are
    /// zero up to rounding (docs/models.md#definition-and-properties). No allocation.
    pub fn manipulability_gradient_into(&mut self, measure: Measure, rows: TaskRows, grad: &mut [f64]) -> Result<f64> {
        let nq = self.robot().nq();
        if grad.len() != nq {
            return Err(Error::DimensionMismatch {
                what: "manipulability gradient output".into(),
                expected: nq,
                got: grad.len(),
            });
        }
        match measure {
            Measure::Whole | Measure::Arm => Ok(self.gradient_single(measure, rows, grad)),
            Measure::Product => {
                let mut tmp = std::mem::take(&mut self.grad_scratch);
                let wa = self.gradient_single(Measure::Arm, rows, &mut tmp);
                let w = self.gradient_single(Measure::Whole, rows, grad);
                for (g, ga) in grad.iter_mut().zip(&tmp) {
                    *g = wa * *g + w * ga;
                }
                self.grad_scratch = tmp;
                Ok(w * wa)
            }
        }
    }

    fn gradient_single(&mut self, measure: Measure, rows: TaskRows, grad: &mut [f64]) -> f64 {
        grad.iter_mut().for_each(|g| *g = 0.0);
        let r = rows.rows();
        let (c0, c1) = self.column_range(measure);
        if c1 - c0 < r.len() {
            return 0.0;
        }
        let Some((w, minv)) = sqrt_det_and_inverse(gram(&self.jacobian, r, c0, c1)) else {
            return 0.0;
        };
        // A = M⁻¹ J̄ (m × columns), stored in the first m rows of a_scratch.
        for c in c0..c1 {
            for s in 0..r.len() {
                let mut acc = 0.0;
                for (t, &rt) in r.iter().enumerate() {
                    acc += minv[(s, t)] * self.jacobian[(rt, c)];
                }
                self.a_scratch[(s, c)] = acc;
            }
        }
        let first = match measure {
            // Arm columns depend on q_a only (their θ-dependence is a rotation
            // that leaves w_a unchanged).
            Measure::Arm => self.robot().arm_offset(),
            _ => 0,
        };
        let posture = self.robot().platform().posture_dim();
        let mut dj = std::mem::replace(&mut self.dj, Matrix6xX::zeros(0));
        for (k, g) in grad.iter_mut().enumerate().skip(first) {
            if posture == 3 && k < 2 {
                continue;
            }
            self.derivative_unchecked(k, &mut dj);
            let mut acc = 0.0;
            for c in c0..c1 {
                for (s, &rs) in r.iter().enumerate() {
                    acc += dj[(rs, c)] * self.a_scratch[(s, c)];
                }
            }
            *g = w * acc;
        }
        self.dj = dj;
        w
    }
}
