//! Serial arms (docs/models.md#serial-arm): one [`SerialArm`] type built either from modified
//! Denavit–Hartenberg rows or from a URDF chain.
//!
//! Every joint is stored the same way: a constant transform `X_i` from the
//! previous body frame to the joint frame, followed by the joint motion about
//! (revolute) or along (prismatic) a unit axis `a_i` of that joint frame:
//!
//! ```text
//!  ^{i-1}T_i(q_i) = X_i · Rot(a_i, q_i)        (revolute)
//!  ^{i-1}T_i(q_i) = X_i · Trans(a_i q_i)       (prismatic)
//! ```
//!
//! For an MDH row this is `X_i = Rx(α)·Tx(d)·Rz(θ⁰)·Tz(r⁰)` with `a_i = z`,
//! because `Rz(q)` and `Tz(r)` commute. Body 0 is the arm base; body i is the
//! body moved by joint i; the end-effector frame is `^0T_E = ^0T_n · T_tool`.

use nalgebra::{Matrix3, Unit, Vector3};

use crate::error::{Error, Result};
use crate::math::{Transform, mdh_transform, rotate_about_local_z};

/// Kind of a movable joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the joint axis (σ = 0), coordinate in rad.
    Revolute,
    /// Translation along the joint axis (σ = 1), coordinate in m.
    Prismatic,
}

/// Position and velocity limits of one joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lower position limit (rad or m); `-inf` when unlimited.
    pub min: f64,
    /// Upper position limit (rad or m); `+inf` when unlimited.
    pub max: f64,
    /// Speed limit `|q̇| ≤ velocity` (rad/s or m/s); `+inf` when unlimited.
    pub velocity: f64,
    /// Acceleration limit `|q̈| ≤ acceleration` (rad/s² or m/s²); `+inf`
    /// when unlimited. The QP applies it between consecutive commands
    /// (docs/qp.md#acceleration-limits).
    pub acceleration: f64,
}

impl JointLimits {
    /// No position or velocity limit.
    pub const UNLIMITED: JointLimits = JointLimits {
        min: f64::NEG_INFINITY,
        max: f64::INFINITY,
        velocity: f64::INFINITY,
        acceleration: f64::INFINITY,
    };

    /// Validates `min ≤ max` and `velocity > 0`.
    pub fn validate(&self, joint: &str) -> Result<()> {
        if self.min.is_nan() || self.max.is_nan() || self.min > self.max {
            return Err(Error::param(
                format!("{joint}.limits"),
                format!("lower limit {} must not exceed upper limit {}", self.min, self.max),
            ));
        }
        if self.velocity.is_nan() || self.velocity <= 0.0 {
            return Err(Error::param(
                format!("{joint}.velocity"),
                format!("velocity limit must be positive, got {}", self.velocity),
            ));
        }
        if self.acceleration.is_nan() || self.acceleration <= 0.0 {
            return Err(Error::param(
                format!("{joint}.acceleration"),
                format!("acceleration limit must be positive, got {}", self.acceleration),
            ));
        }
        Ok(())
    }
}

/// One movable joint of a [`SerialArm`].
#[derive(Debug, Clone)]
pub struct Joint {
    /// Joint name (from the URDF, or `q1`, `q2`, … for MDH rows).
    pub name: String,
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// Constant transform `X_i` from the previous body frame to the joint frame.
    pub origin: Transform,
    /// Unit joint axis `a_i`, in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// Position and velocity limits.
    pub limits: JointLimits,
}

/// One row of a modified Denavit–Hartenberg (Khalil–Kleinfinger) table
/// (docs/models.md#modified-denavit-hartenberg-parameters): `^{i-1}T_i = Rx(α)·Tx(d)·Rz(θ⁰ + (1−σ)q)·Tz(r⁰ + σq)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MdhRow {
    /// Joint kind (σ = 0 revolute, σ = 1 prismatic).
    pub kind: JointKind,
    /// α_i, in rad: angle from z_{i−1} to z_i about x_{i−1}.
    pub alpha: f64,
    /// d_i, in m: distance between z_{i−1} and z_i along x_{i−1}.
    pub d: f64,
    /// θ_i⁰, in rad: constant offset of the angle from x_{i−1} to x_i about z_i.
    pub theta: f64,
    /// r_i⁰, in m: constant offset along z_i.
    pub r: f64,
    /// Joint limits.
    pub limits: JointLimits,
}

/// A named link of the chain that moves rigidly with one body of the arm.
#[derive(Debug, Clone)]
pub struct ChainLink {
    /// Link name (URDF link name, or `link0`… for MDH arms, `ee` for the EE).
    pub name: String,
    /// Index of the body it belongs to (0 = arm base, i = moved by joint i).
    pub body: usize,
    /// Constant transform from the body frame to the link frame.
    pub offset: Transform,
}

/// A serial chain of revolute and prismatic joints with a constant tool
/// transform (docs/models.md#serial-arm).
#[derive(Debug, Clone)]
pub struct SerialArm {
    joints: Vec<Joint>,
    axis_is_z: Vec<bool>,
    tool: Transform,
    links: Vec<ChainLink>,
    base_name: String,
    ee_name: String,
}

impl SerialArm {
    /// Builds an arm from MDH rows and a constant tool transform `T_tool`
    /// (applied after the last joint frame).
    ///
    /// Links are named `link0` (base) … `link{n}`, the end-effector `ee`;
    /// joints `q1` … `q{n}`.
    pub fn from_mdh(rows: &[MdhRow], tool: Transform) -> Result<Self> {
        let joints = rows
            .iter()
            .enumerate()
            .map(|(i, row)| {
                for (name, v) in [("alpha", row.alpha), ("d", row.d), ("theta", row.theta), ("r", row.r)] {
                    if !v.is_finite() {
                        return Err(Error::param(
                            format!("mdh[{i}].{name}"),
                            format!("must be finite, got {v}"),
                        ));
                    }
                }
                Ok(Joint {
                    name: format!("q{}", i + 1),
                    kind: row.kind,
                    origin: mdh_transform(row.alpha, row.d, row.theta, row.r),
                    axis: Vector3::z_axis(),
                    limits: row.limits,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let mut links: Vec<ChainLink> = (0..=rows.len())
            .map(|i| ChainLink {
                name: format!("link{i}"),
                body: i,
                offset: Transform::identity(),
            })
            .collect();
        links.push(ChainLink {
            name: "ee".into(),
            body: rows.len(),
            offset: tool,
        });
        Self::from_parts(joints, tool, links, "link0".into(), "ee".into())
    }

    /// Builds an arm from explicit joints (used by the URDF constructor).
    pub(crate) fn from_parts(
        joints: Vec<Joint>,
        tool: Transform,
        links: Vec<ChainLink>,
        base_name: String,
        ee_name: String,
    ) -> Result<Self> {
        for j in &joints {
            j.limits.validate(&j.name)?;
        }
        let axis_is_z = joints
            .iter()
            .map(|j| (j.axis.into_inner() - Vector3::z()).norm() < 1e-15)
            .collect();
        Ok(SerialArm {
            joints,
            axis_is_z,
            tool,
            links,
            base_name,
            ee_name,
        })
    }

    /// Number of joints n_a.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Sets the joints' acceleration limits (one per joint, rad/s² or m/s²,
    /// > 0, `inf` = none).
    pub fn set_acceleration_limits(&mut self, max: &[f64]) -> Result<()> {
        if max.len() != self.joints.len() {
            return Err(Error::DimensionMismatch {
                what: "arm joint acceleration limits".into(),
                expected: self.joints.len(),
                got: max.len(),
            });
        }
        for (j, a) in self.joints.iter_mut().zip(max) {
            let limits = JointLimits {
                acceleration: *a,
                ..j.limits
            };
            limits.validate(&j.name)?;
            j.limits = limits;
        }
        Ok(())
    }

    /// The joints, in chain order.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// Constant tool transform `T_tool` from the last body frame to the EE frame.
    pub fn tool(&self) -> &Transform {
        &self.tool
    }

    /// Name of the base link (body 0).
    pub fn base_link(&self) -> &str {
        &self.base_name
    }

    /// Name of the end-effector link.
    pub fn ee_link(&self) -> &str {
        &self.ee_name
    }

    /// All named links of the chain with the body they move with.
    pub fn links(&self) -> &[ChainLink] {
        &self.links
    }

    /// Finds a link of the chain by name; the error lists the available names.
    pub fn link(&self, name: &str) -> Result<&ChainLink> {
        self.links
            .iter()
            .find(|l| l.name == name)
            .ok_or_else(|| Error::FrameNotFound {
                name: name.to_string(),
                available: self.links.iter().map(|l| l.name.clone()).collect(),
            })
    }

    /// Forward kinematics in an arbitrary frame.
    ///
    /// Writes the frames of bodies 0..=n (`frames[0] = base`) expressed in the
    /// frame in which `base` is given, and returns the EE frame. For every joint
    /// it also writes the joint axis `z_i` and the point `O_i` on it (both in the
    /// same frame), as needed by the geometric Jacobian.
    ///
    /// `q` must have length n; `frames` n + 1; `axes` and `points` n. No allocation.
    pub fn forward_kinematics_into(
        &self,
        base: &Transform,
        q: &[f64],
        frames: &mut [Transform],
        axes: &mut [Vector3<f64>],
        points: &mut [Vector3<f64>],
    ) -> Transform {
        debug_assert_eq!(q.len(), self.dof());
        frames[0] = *base;
        for (i, joint) in self.joints.iter().enumerate() {
            let mut f = frames[i] * joint.origin;
            let axis_w = f.rotation * joint.axis.into_inner();
            axes[i] = axis_w;
            points[i] = f.translation.vector;
            match joint.kind {
                JointKind::Revolute => {
                    if self.axis_is_z[i] {
                        let mut m: Matrix3<f64> = *f.rotation.matrix();
                        rotate_about_local_z(&mut m, q[i]);
                        f.rotation = nalgebra::Rotation3::from_matrix_unchecked(m);
                    } else {
                        f.rotation *= nalgebra::Rotation3::from_axis_angle(&joint.axis, q[i]);
                    }
                }
                JointKind::Prismatic => {
                    f.translation.vector += axis_w * q[i];
                }
            }
            frames[i + 1] = f;
        }
        frames[self.dof()] * self.tool
    }

    /// Forward kinematics of the EE in the arm base frame, `^0T_E(q_a)`.
    ///
    /// Allocates scratch; for the control cycle use
    /// [`crate::Kinematics`], which does not.
    pub fn ee_pose(&self, q: &[f64]) -> Result<Transform> {
        crate::error::check_vector("arm configuration q_a", q, self.dof())?;
        let n = self.dof();
        let mut frames = vec![Transform::identity(); n + 1];
        let mut axes = vec![Vector3::zeros(); n];
        let mut points = vec![Vector3::zeros(); n];
        Ok(self.forward_kinematics_into(&Transform::identity(), q, &mut frames, &mut axes, &mut points))
    }
}
