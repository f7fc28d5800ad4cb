//! The part of a control cycle that every EE-tracking controller shares:
//! kinematics, distances, the reference, the task error and velocity
//! reference `b = ξ̇* + We`, the task Jacobian J̄ and the criterion gradient
//! `∇_η P` (SPEC §6.1, §7.1).

use nalgebra::{DMatrix, Matrix6};

use super::Diagnostics;
use crate::collision::{CollisionWorld, Obstacle};
use crate::criteria::{Criteria, Criterion};
use crate::error::{Error, Result};
use crate::kinematics::Kinematics;
use crate::model::MobileManipulator;
use crate::task::Task;
use crate::trajectory::Reference;

/// Per-cycle tracking quantities, sized at construction.
#[derive(Debug, Clone)]
pub struct Tracking {
    pub(crate) kin: Kinematics,
    pub(crate) task: Task,
    pub(crate) reference: Reference,
    pub(crate) criteria: Criteria,
    pub(crate) world: Option<CollisionWorld>,
    pub(crate) e: Vec<f64>,
    pub(crate) b: Vec<f64>,
    pub(crate) grad: Vec<f64>,
    pub(crate) jt: DMatrix<f64>,
}

/// Distances below this (m) are always computed exactly by the controllers'
/// collision worlds, whatever their laws use (so that
/// [`super::Diagnostics::min_distance`] is exact up to it).
pub const EXACT_DISTANCE_REACH: f64 = 0.5;

impl Tracking {
    /// Validates the reference and the criteria, checks m ≤ Δm, and builds
    /// the collision world when there are obstacles or self-collision pairs.
    /// `reach`: the distance below which the controller's own law uses
    /// distance rows (e.g. the damper influence distance); `Some` adds the
    /// requirement of obstacles.
    ///
    /// The world's broad-phase cutoff is the largest of `reach`, the obstacle
    /// criteria's influence distances and [`EXACT_DISTANCE_REACH`]: pairs
    /// farther apart than that are bounded, not queried.
    pub(crate) fn new(
        robot: &MobileManipulator,
        task: Task,
        reference: Reference,
        criteria: Vec<Criterion>,
        obstacles: Vec<Obstacle>,
        reach: Option<f64>,
    ) -> Result<Self> {
        reference.validate()?;
        if task.dim() > robot.n_eta() {
            return Err(Error::param(
                "task",
                format!(
                    "task dimension {} exceeds the degree of mobility Δm = {}",
                    task.dim(),
                    robot.n_eta()
                ),
            ));
        }
        let kin = Kinematics::new(robot);
        let criteria = Criteria::new(criteria, &kin)?;
        let mut world = if obstacles.is_empty() && robot.collision().self_pairs.is_empty() {
            None
        } else {
            Some(CollisionWorld::new(robot, obstacles)?)
        };
        if let Some(w) = world.as_mut() {
            let cutoff = criteria
                .distance_reach()
                .max(reach.unwrap_or(0.0))
                .max(EXACT_DISTANCE_REACH);
            w.set_cutoff(cutoff)?;
        }
        if (criteria.needs_distances() || reach.is_some()) && world.is_none() {
            return Err(Error::param(
                "controller",
                "obstacle criteria or dampers need obstacles",
            ));
        }
        let m = task.dim();
        Ok(Tracking {
            e: vec![0.0; m],
            b: vec![0.0; m],
            grad: vec![0.0; robot.n_eta()],
            jt: DMatrix::zeros(m, robot.n_eta()),
            kin,
            task,
            reference,
            criteria,
            world,
        })
    }

    /// Updates everything at (q, t) and returns the criterion value P.
    /// No allocation.
    pub(crate) fn evaluate(&mut self, q: &[f64], t: f64) -> Result<f64> {
        if !t.is_finite() {
            return Err(Error::NonFinite {
                what: "time t".into(),
                index: 0,
                value: t,
            });
        }
        self.kin.update(q)?;
        if let Some(w) = self.world.as_mut() {
            w.update(&self.kin, t)?;
        }
        let r = self.reference.sample(t);
        self.task.evaluate(&self.kin, &r, &mut self.e, &mut self.b);
        self.kin.task_jacobian_into(self.task.rows(), &mut self.jt)?;
        self.criteria
            .evaluate(&mut self.kin, self.world.as_ref(), &mut self.grad)
    }

    /// Diagnostics of the current cycle.
    pub(crate) fn diagnostics(&self, criterion: f64) -> Diagnostics {
        let rows = self.task.rows();
        Diagnostics {
            error_norm: self.e.iter().map(|v| v * v).sum::<f64>().sqrt(),
            manipulability: self.kin.manipulability(rows),
            arm_manipulability: self.kin.arm_manipulability(rows),
            min_distance: self.world.as_ref().and_then(|w| w.min_distance()),
            criterion,
            reference_lateral_velocity: None,
            solver_iterations: None,
            certificate: None,
        }
    }

    /// The kinematics at the last cycle.
    pub fn kinematics(&self) -> &Kinematics {
        &self.kin
    }

    /// The collision world (when obstacles or self-collision pairs exist).
    pub fn world(&self) -> Option<&CollisionWorld> {
        self.world.as_ref()
    }

    /// The task.
    pub fn task(&self) -> &Task {
        &self.task
    }

    /// The reference trajectory.
    pub fn reference(&self) -> &Reference {
        &self.reference
    }

    /// The task error e at the last cycle.
    pub fn task_error(&self) -> &[f64] {
        &self.e
    }

    /// The velocity reference b = ξ̇* + We at the last cycle.
    pub fn velocity_reference(&self) -> &[f64] {
        &self.b
    }

    /// The task Jacobian J̄ (m × Δm) at the last cycle.
    pub fn task_jacobian(&self) -> &DMatrix<f64> {
        &self.jt
    }

    /// `∇_η P` at the last cycle (for the pseudo-inverse law after the bound
    /// of `PinvSettings::null_space_norm_max`).
    pub fn criterion_gradient(&self) -> &[f64] {
        &self.grad
    }
}

/// `J Jᵀ + μ² I` over the columns `c0..c1` of J (m ≤ 6 rows), padded with the
/// identity to 6 × 6 so that a fixed-size (allocation-free) Cholesky applies.
pub(crate) fn padded_gram(j: &DMatrix<f64>, c0: usize, c1: usize, mu2: f64) -> Matrix6<f64> {
    weighted_padded_gram(j, c0, c1, |_| 1.0, mu2)
}

/// `J W Jᵀ + μ² I`, `W = diag(weight(c))`, over the columns `c0..c1` of J,
/// padded like [`padded_gram`].
pub(crate) fn weighted_padded_gram(
    j: &DMatrix<f64>,
    c0: usize,
    c1: usize,
    weight: impl Fn(usize) -> f64,
    mu2: f64,
) -> Matrix6<f64> {
    let m = j.nrows();
    let mut g = Matrix6::identity();
    for a in 0..m {
        for b in 0..=a {
            let v: f64 = (c0..c1).map(|c| j[(a, c)] * j[(b, c)] * weight(c)).sum();
            g[(a, b)] = v;
            g[(b, a)] = v;
        }
        g[(a, a)] += mu2;
    }
    g
}
