//! Redundancy criteria P(q) and their control-space gradients
//! `∇_η P = Sᵀ ∇_q P` (docs/models.md#from-configuration-gradients-to-control-space, §6.3), shared by the controllers: the
//! pseudo-inverse law uses `g = −∇_η P` in the null space (docs/global-law.md#redundancy-term), the
//! QP uses `c = ∇_η P` as its linear term (docs/qp.md#problem).
//!
//! * joint centring `P = ½ Σ ((q_ai − q̄_i)/Δ_i)²`;
//! * manipulability `P = −w`, `−w_a` or `−w·w_a` (maximised);
//! * obstacle potential `P = Σ_j ½ (1/d_j − 1/d_0)²` over pairs with
//!   `0 < d_j < d_0`, with `∇_η P = −Σ (1/d_j − 1/d_0) d_j⁻² (nᵀJ̄_pt)ᵀ`.
//!
//! The η-space map drops the steering part of `∇_q P` (β_s is driven by ζ,
//! not by η): posture components go through `(R3Σ)ᵀ`, arm components are
//! copied.

use crate::collision::CollisionWorld;
use crate::error::{Error, Result};
use crate::kinematics::{Kinematics, TaskRows};
use crate::manipulability::Measure;

/// Smallest distance used in the obstacle potential (m); at or below it the
/// potential saturates instead of diverging.
pub const MIN_POTENTIAL_DISTANCE: f64 = 1e-3;

/// One criterion.
#[derive(Debug, Clone, PartialEq)]
pub enum CriterionKind {
    /// Liégeois joint centring.
    JointCentering {
        /// Preferred arm posture q̄ (length n_a).
        target: Vec<f64>,
        /// Normalising ranges Δ_i (> 0, length n_a).
        range: Vec<f64>,
    },
    /// Maximise a manipulability measure on the given rows.
    Manipulability {
        /// Which measure.
        measure: Measure,
        /// Its rows.
        rows: TaskRows,
    },
    /// Khatib-type repulsive potential.
    ObstaclePotential {
        /// Influence distance d_0 (m, > 0).
        influence_distance: f64,
    },
}

/// A weighted criterion `k · P`.
#[derive(Debug, Clone, PartialEq)]
pub struct Criterion {
    /// What is measured.
    pub kind: CriterionKind,
    /// Weight k (≥ 0).
    pub gain: f64,
}

/// A weighted sum of criteria with its scratch space.
#[derive(Debug, Clone)]
pub struct Criteria {
    terms: Vec<Criterion>,
    grad_q: Vec<f64>,
}

impl Criteria {
    /// Validates the criteria against the robot.
    pub fn new(terms: Vec<Criterion>, kin: &Kinematics) -> Result<Self> {
        let na = kin.robot().arm().dof();
        for (i, c) in terms.iter().enumerate() {
            if !(c.gain.is_finite() && c.gain >= 0.0) {
                return Err(Error::param(
                    format!("criteria[{i}].gain"),
                    format!("must be ≥ 0, got {}", c.gain),
                ));
            }
            match &c.kind {
                CriterionKind::JointCentering { target, range } => {
                    crate::error::check_vector(&format!("criteria[{i}].target"), target, na)?;
                    crate::error::check_vector(&format!("criteria[{i}].range"), range, na)?;
                    if range.iter().any(|r| *r <= 0.0) {
                        return Err(Error::param(format!("criteria[{i}].range"), "every range must be > 0"));
                    }
                }
                CriterionKind::ObstaclePotential { influence_distance } => {
                    if !(influence_distance.is_finite() && *influence_distance > 0.0) {
                        return Err(Error::param(
                            format!("criteria[{i}].influence_distance"),
                            format!("must be > 0, got {influence_distance}"),
                        ));
                    }
                }
                CriterionKind::Manipulability { .. } => {}
            }
        }
        Ok(Criteria {
            terms,
            grad_q: vec![0.0; kin.robot().nq()],
        })
    }

    /// No criterion (g = 0).
    pub fn none(kin: &Kinematics) -> Self {
        Criteria {
            terms: vec![],
            grad_q: vec![0.0; kin.robot().nq()],
        }
    }

    /// The terms.
    pub fn terms(&self) -> &[Criterion] {
        &self.terms
    }

    /// True when some term needs distance reports.
    pub fn needs_distances(&self) -> bool {
        self.terms
            .iter()
            .any(|c| matches!(c.kind, CriterionKind::ObstaclePotential { .. }))
    }

    /// The largest influence distance of the obstacle terms (m; 0 without).
    pub fn distance_reach(&self) -> f64 {
        self.terms
            .iter()
            .filter_map(|c| match c.kind {
                CriterionKind::ObstaclePotential { influence_distance } => Some(influence_distance),
                _ => None,
            })
            .fold(0.0, f64::max)
    }

    /// Evaluates `P = Σ k_i P_i` and writes `∇_η P` (length Δm) into
    /// `grad_eta`. `kin` must be updated, `world` too when an obstacle term is
    /// present. No allocation.
    pub fn evaluate(
        &mut self,
        kin: &mut Kinematics,
        world: Option<&CollisionWorld>,
        grad_eta: &mut [f64],
    ) -> Result<f64> {
        grad_eta.iter_mut().for_each(|g| *g = 0.0);
        let robot_dm = kin.robot().platform().mobility();
        let ao = kin.robot().arm_offset();
        let posture = kin.robot().platform().posture_dim();
        let mut value = 0.0;
        for c in &self.terms {
            let k = c.gain;
            if k == 0.0 {
                continue;
            }
            match &c.kind {
                CriterionKind::JointCentering { target, range } => {
                    for i in 0..target.len() {
                        let z = (kin.q()[ao + i] - target[i]) / range[i];
                        value += k * 0.5 * z * z;
                        grad_eta[robot_dm + i] += k * z / range[i];
                    }
                }
                CriterionKind::Manipulability { measure, rows } => {
                    let w = kin.manipulability_gradient_into(*measure, *rows, &mut self.grad_q)?;
                    value -= k * w;
                    // η_p part: (R3Σ)ᵀ ∇_{ξ_p}(−w); arm part: −∇_{q_a} w.
                    if posture == 3 {
                        let map = kin.platform_velocity_map();
                        for j in 0..robot_dm {
                            let mut s = 0.0;
                            for r in 0..3 {
                                s += map[(r, j)] * self.grad_q[r];
                            }
                            grad_eta[j] -= k * s;
                        }
                    }
                    for i in 0..kin.robot().arm().dof() {
                        grad_eta[robot_dm + i] -= k * self.grad_q[ao + i];
                    }
                }
                CriterionKind::ObstaclePotential { influence_distance: d0 } => {
                    let Some(world) = world else {
                        return Err(Error::param(
                            "criteria",
                            "an obstacle criterion needs a collision world",
                        ));
                    };
                    for r in world.reports() {
                        if r.distance >= *d0 {
                            continue;
                        }
                        let d = r.distance.max(MIN_POTENTIAL_DISTANCE);
                        let a = 1.0 / d - 1.0 / d0;
                        value += k * 0.5 * a * a;
                        let coef = -k * a / (d * d);
                        for (g, row) in grad_eta.iter_mut().zip(&r.row) {
                            *g += coef * row;
                        }
                    }
                }
            }
        }
        Ok(value)
    }
}
