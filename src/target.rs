//! What a control cycle is asked to do: a [`Target`] for the end effector,
//! given anew every cycle.
//!
//! A target is a plain value: the desired EE pose `(p*, R*)` in the world
//! frame with its feed-forward twist `(ṗ*, ω*)` and, for the decomposition
//! approach's heading laws, the feed-forward acceleration `p̈*`. A robot loop
//! builds one per cycle from whatever produces its goals (a planner, a
//! teleoperation device, a perception stack); a [`crate::trajectory::Reference`]
//! is one such producer, sampled by time ([`TargetSource`]).
//!
//! The task rows decide which parts are used: a position task reads `p*`
//! and `ṗ*` only, a planar task `(x*, y*)`, the yaw of `R*` and `ω*_z`, a
//! pose task all of `(p*, R*, ṗ*, ω*)` (see [`crate::task::Task`]).
//!
//! A target that jumps is safe: the task error it creates is multiplied by
//! the task gain and the command still obeys every limit of the law (the
//! QP's rows; the pseudo-inverse law has no limits of its own).

use nalgebra::{Matrix3, Vector3};

use crate::error::{Error, Result};

/// One target of the end effector (world frame; m, rad, s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    /// Desired EE position p*, world, m.
    pub position: Vector3<f64>,
    /// Feed-forward EE velocity ṗ*, world, m/s.
    pub velocity: Vector3<f64>,
    /// Desired EE orientation R* (a rotation matrix), world.
    pub rotation: Matrix3<f64>,
    /// Feed-forward angular velocity ω*, world, rad/s (`Ṙ* = [ω*]× R*`).
    pub angular_velocity: Vector3<f64>,
    /// Feed-forward EE acceleration p̈*, world, m/s². Only the decomposition
    /// approach reads it (the rate of a `tangent` platform heading is
    /// `θ̇ = (ṗ* × p̈*)_z / ‖ṗ*_xy‖²`); zero is a valid value.
    pub acceleration: Vector3<f64>,
}

impl Default for Target {
    /// The world origin, identity orientation, at rest.
    fn default() -> Self {
        Target::at(Vector3::zeros())
    }
}

impl Target {
    /// A position at rest, with the identity orientation.
    pub fn at(position: Vector3<f64>) -> Self {
        Target {
            position,
            velocity: Vector3::zeros(),
            rotation: Matrix3::identity(),
            angular_velocity: Vector3::zeros(),
            acceleration: Vector3::zeros(),
        }
    }

    /// A pose at rest.
    pub fn pose(position: Vector3<f64>, rotation: Matrix3<f64>) -> Self {
        Target {
            rotation,
            ..Target::at(position)
        }
    }

    /// The same target with the feed-forward velocity ṗ* (m/s).
    pub fn with_velocity(mut self, velocity: Vector3<f64>) -> Self {
        self.velocity = velocity;
        self
    }

    /// The same target with the feed-forward angular velocity ω* (rad/s).
    pub fn with_angular_velocity(mut self, angular_velocity: Vector3<f64>) -> Self {
        self.angular_velocity = angular_velocity;
        self
    }

    /// The same target with the feed-forward acceleration p̈* (m/s²).
    pub fn with_acceleration(mut self, acceleration: Vector3<f64>) -> Self {
        self.acceleration = acceleration;
        self
    }

    /// Checks that every number is finite and that R* is a rotation
    /// (‖R*ᵀR* − I‖∞ ≤ 1e−6, det R* > 0). Every controller calls it at the
    /// start of a cycle.
    pub fn validate(&self) -> Result<()> {
        let fields: [(&str, &[f64]); 5] = [
            ("target.position", self.position.as_slice()),
            ("target.velocity", self.velocity.as_slice()),
            ("target.rotation", self.rotation.as_slice()),
            ("target.angular_velocity", self.angular_velocity.as_slice()),
            ("target.acceleration", self.acceleration.as_slice()),
        ];
        for (what, v) in fields {
            if let Some((index, value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                return Err(Error::NonFinite {
                    what: what.into(),
                    index,
                    value: *value,
                });
            }
        }
        let r = &self.rotation;
        let off = (r.transpose() * r - Matrix3::identity()).amax();
        if off > 1e-6 || r.determinant() <= 0.0 {
            return Err(Error::param(
                "target.rotation",
                format!(
                    "must be a rotation matrix (‖RᵀR − I‖ = {off:e}, det = {})",
                    r.determinant()
                ),
            ));
        }
        Ok(())
    }
}

/// Something that produces a target for each time t (s): a trajectory
/// follower. The simulator asks it once per evaluation of the law.
pub trait TargetSource {
    /// The target at time t.
    fn target(&mut self, t: f64) -> Target;
}

impl TargetSource for crate::trajectory::Reference {
    fn target(&mut self, t: f64) -> Target {
        self.sample(t)
    }
}

impl<F: FnMut(f64) -> Target> TargetSource for F {
    fn target(&mut self, t: f64) -> Target {
        self(t)
    }
}
