//! The part of a control cycle that every EE-tracking controller shares:
//! kinematics, distances, the target, the task error and velocity
//! reference `b = ξ̇* + We`, the task Jacobian J̄ and the criterion gradient
//! `∇_η P` (docs/global-law.md, docs/qp.md).

use nalgebra::{DMatrix, Matrix6};

use super::Diagnostics;
use crate::collision::{CollisionWorld, Obstacle};
use crate::criteria::{Criteria, Criterion};
use crate::error::{Error, Result};
use crate::kinematics::Kinematics;
use crate::model::MobileManipulator;
use crate::target::Target;
use crate::task::Task;

/// Per-cycle tracking quantities, sized at construction.
#[derive(Debug, Clone)]
pub struct Tracking {
    pub(crate) kin: Kinematics,
    pub(crate) task: Task,
    pub(crate) target: Target,
    pub(crate) criteria: Criteria,
    pub(crate) world: CollisionWorld,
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
    /// Validates the criteria, checks m ≤ Δm, and builds the collision
    /// world (which may be empty: obstacles can be added later).
    /// `reach`: the distance below which the controller's own law uses
    /// distance rows (e.g. the damper influence distance).
    ///
    /// The world's broad-phase cutoff is the largest of `reach`, the obstacle
    /// criteria's influence distances and [`EXACT_DISTANCE_REACH`]: pairs
    /// farther apart than that are bounded, not queried.
    pub(crate) fn new(
        robot: &MobileManipulator,
        task: Task,
        criteria: Vec<Criterion>,
        obstacles: Vec<Obstacle>,
        reach: Option<f64>,
    ) -> Result<Self> {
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
        let mut world = CollisionWorld::new(robot, obstacles)?;
        let cutoff = criteria
            .distance_reach()
            .max(reach.unwrap_or(0.0))
            .max(EXACT_DISTANCE_REACH);
        world.set_cutoff(cutoff)?;
        let m = task.dim();
        Ok(Tracking {
            e: vec![0.0; m],
            b: vec![0.0; m],
            grad: vec![0.0; robot.n_eta()],
            jt: DMatrix::zeros(m, robot.n_eta()),
            kin,
            task,
            target: Target::default(),
            criteria,
            world,
        })
    }

    /// Updates everything at q for the target and returns the criterion
    /// value P. No allocation.
    pub(crate) fn evaluate(&mut self, q: &[f64], target: &Target) -> Result<f64> {
        target.validate()?;
        self.kin.update(q)?;
        self.world.update(&self.kin)?;
        self.target = *target;
        self.task.evaluate(&self.kin, target, &mut self.e, &mut self.b);
        self.kin.task_jacobian_into(self.task.rows(), &mut self.jt)?;
        self.criteria.evaluate(&mut self.kin, Some(&self.world), &mut self.grad)
    }

    /// Diagnostics of the current cycle.
    pub(crate) fn diagnostics(&self, criterion: f64) -> Diagnostics {
        let rows = self.task.rows();
        Diagnostics {
            error_norm: self.e.iter().map(|v| v * v).sum::<f64>().sqrt(),
            manipulability: self.kin.manipulability(rows),
            arm_manipulability: self.kin.arm_manipulability(rows),
            min_distance: self.world.min_distance(),
            criterion,
            reference_lateral_velocity: None,
            solver_iterations: None,
            certificate: None,
            stuck: false,
            next_step_margin: None,
            next_step_rounds: 0,
            rowless: 0,
        }
    }

    /// The kinematics at the last cycle.
    pub fn kinematics(&self) -> &Kinematics {
        &self.kin
    }

    /// The collision world (possibly empty).
    pub fn world(&self) -> &CollisionWorld {
        &self.world
    }

    /// The task.
    pub fn task(&self) -> &Task {
        &self.task
    }

    /// The target of the last cycle.
    pub fn target(&self) -> &Target {
        &self.target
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
