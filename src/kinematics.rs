//! Per-cycle kinematics of a [`MobileManipulator`] (docs/models.md#geometric-jacobian–§4.3).
//!
//! A [`Kinematics`] workspace is built once per robot; each control cycle
//! calls [`Kinematics::update`] with the measured configuration q, which
//! computes every body frame, the EE pose and the whole-system twist Jacobian
//!
//! ```text
//!  J̄_6(q) = [ J_ξ(q) R3(θ) Σ(β_s) | J_a^w(q) ] ∈ R^{6×Δm},   t_E = (ṗ_E, ω_E) = J̄_6 η
//!  J_ξ(q) = [[ e_x, e_y, e_z × (p_E − O') ], [ 0, 0, e_z ]]
//!  revolute joint i:  J_i = [ z_i × (p_E − O_i) ; z_i ],   prismatic: [ z_i ; 0 ]
//! ```
//!
//! All vectors are in the world frame; linear rows come first; columns follow
//! the η layout `(η_p, q̇_a)`. After construction nothing here allocates.

use nalgebra::{Matrix3xX, Matrix6xX, Vector3};

use crate::error::{Error, Result, check_vector};
use crate::math::{Transform, planar_transform};
use crate::model::{JointKind, MobileManipulator};

/// Selection of twist rows forming a task (docs/conventions.md#tasks-locations-and-errors).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TaskRows {
    /// EE position (rows vx, vy, vz), m = 3.
    Position,
    /// Full pose (all 6 twist rows), m = 6.
    Pose,
    /// Planar location (x, y, φ): rows vx, vy, ωz, m = 3.
    Planar,
    /// Planar position (x, y): rows vx, vy, m = 2.
    PlanarPosition,
}

impl TaskRows {
    /// Indices of the selected rows of the 6-row twist Jacobian.
    pub fn rows(self) -> &'static [usize] {
        match self {
            TaskRows::Position => &[0, 1, 2],
            TaskRows::Pose => &[0, 1, 2, 3, 4, 5],
            TaskRows::Planar => &[0, 1, 5],
            TaskRows::PlanarPosition => &[0, 1],
        }
    }

    /// Task dimension m.
    pub fn dim(self) -> usize {
        self.rows().len()
    }

    /// Name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            TaskRows::Position => "position",
            TaskRows::Pose => "pose",
            TaskRows::Planar => "planar",
            TaskRows::PlanarPosition => "planar_position",
        }
    }

    /// Parses a name as produced by [`TaskRows::name`].
    pub fn from_name(name: &str) -> Result<Self> {
        [
            TaskRows::Position,
            TaskRows::Pose,
            TaskRows::Planar,
            TaskRows::PlanarPosition,
        ]
        .into_iter()
        .find(|t| t.name() == name)
        .ok_or_else(|| {
            Error::param(
                "task",
                format!("unknown task rows '{name}'; expected one of position, pose, planar, planar_position"),
            )
        })
    }
}

/// A rigid body of the robot, for frames and point Jacobians.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Body {
    /// The platform (frame R', origin O' on the ground plane).
    Platform,
    /// Arm body i: 0 = arm base (rigid with the platform), i = moved by joint i.
    Link(usize),
}

/// Kinematic workspace of one robot: holds a copy of the model and every
/// per-cycle quantity, sized at construction.
#[derive(Debug, Clone)]
pub struct Kinematics {
    robot: MobileManipulator,
    pub(crate) q: Vec<f64>,
    platform_pose: Transform,
    pub(crate) frames: Vec<Transform>,
    pub(crate) axes: Vec<Vector3<f64>>,
    pub(crate) points: Vec<Vector3<f64>>,
    ee: Transform,
    sigma: Matrix3xX<f64>,
    /// R3(θ) Σ(β_s): maps η_p to ξ̇_p.
    platform_columns: Matrix3xX<f64>,
    pub(crate) jacobian: Matrix6xX<f64>,
    sigma_scratch: Matrix3xX<f64>,
    pub(crate) dj: Matrix6xX<f64>,
    pub(crate) a_scratch: Matrix6xX<f64>,
    pub(crate) grad_scratch: Vec<f64>,
    valid: bool,
}

impl Kinematics {
    /// Builds the workspace for `robot` (copied). Call [`Kinematics::update`]
    /// before reading any quantity.
    pub fn new(robot: &MobileManipulator) -> Self {
        let na = robot.arm().dof();
        let dm = robot.platform().mobility();
        let n_eta = robot.n_eta();
        Kinematics {
            q: vec![0.0; robot.nq()],
            platform_pose: Transform::identity(),
            frames: vec![Transform::identity(); na + 1],
            axes: vec![Vector3::zeros(); na],
            points: vec![Vector3::zeros(); na],
            ee: Transform::identity(),
            sigma: Matrix3xX::zeros(dm),
            platform_columns: Matrix3xX::zeros(dm),
            jacobian: Matrix6xX::zeros(n_eta),
            sigma_scratch: Matrix3xX::zeros(dm),
            dj: Matrix6xX::zeros(n_eta),
            a_scratch: Matrix6xX::zeros(n_eta),
            grad_scratch: vec![0.0; robot.nq()],
            robot: robot.clone(),
            valid: false,
        }
    }

    /// The robot model.
    pub fn robot(&self) -> &MobileManipulator {
        &self.robot
    }

    /// Recomputes frames, EE pose and J̄_6 at configuration `q`
    /// (layout `(x, y, θ, β_s, q_a)`, docs/models.md#variables).
    ///
    /// # Errors
    /// Wrong length, a non-finite component, or a degenerate steering
    /// configuration. On error the previous state is kept. No allocation.
    pub fn update(&mut self, q: &[f64]) -> Result<()> {
        check_vector("configuration q", q, self.robot.nq())?;
        let platform = self.robot.platform();
        let (ds, so, ao) = (
            platform.steerability(),
            self.robot.steering_offset(),
            self.robot.arm_offset(),
        );
        let beta = &q[so..so + ds];
        if platform.is_degenerate(beta) {
            return Err(Error::DegenerateSteering { beta: beta.to_vec() });
        }
        self.q.copy_from_slice(q);
        let (theta, has_posture) = if platform.posture_dim() == 3 {
            (q[2], true)
        } else {
            (0.0, false)
        };
        self.platform_pose = if has_posture {
            planar_transform(q[0], q[1], q[2])
        } else {
            Transform::identity()
        };
        let base = self.platform_pose * self.robot.mount();
        self.ee = self.robot.arm().forward_kinematics_into(
            &base,
            &q[ao..],
            &mut self.frames,
            &mut self.axes,
            &mut self.points,
        );

        platform.sigma_into(&q[so..so + ds], &mut self.sigma);
        let (s, c) = theta.sin_cos();
        for j in 0..self.sigma.ncols() {
            let (nx, ny, nt) = (self.sigma[(0, j)], self.sigma[(1, j)], self.sigma[(2, j)]);
            self.platform_columns[(0, j)] = c * nx - s * ny;
            self.platform_columns[(1, j)] = s * nx + c * ny;
            self.platform_columns[(2, j)] = nt;
        }
        let p_e = self.ee.translation.vector;
        let r = p_e - self.platform_pose.translation.vector;
        let dm = self.sigma.ncols();
        for j in 0..dm {
            let pc = self.platform_columns.column(j);
            let (xd, yd, td) = (pc[0], pc[1], pc[2]);
            let mut col = self.jacobian.column_mut(j);
            col[0] = xd - td * r.y;
            col[1] = yd + td * r.x;
            col[2] = 0.0;
            col[3] = 0.0;
            col[4] = 0.0;
            col[5] = td;
        }
        for (i, joint) in self.robot.arm().joints().iter().enumerate() {
            let z = self.axes[i];
            let mut col = self.jacobian.column_mut(dm + i);
            match joint.kind {
                JointKind::Revolute => {
                    let v = z.cross(&(p_e - self.points[i]));
                    col.fixed_rows_mut::<3>(0).copy_from(&v);
                    col.fixed_rows_mut::<3>(3).copy_from(&z);
                }
                JointKind::Prismatic => {
                    col.fixed_rows_mut::<3>(0).copy_from(&z);
                    col.fixed_rows_mut::<3>(3).fill(0.0);
                }
            }
        }
        self.valid = true;
        Ok(())
    }

    /// True once [`Kinematics::update`] has succeeded at least once.
    pub fn is_valid(&self) -> bool {
        self.valid
    }

    /// The configuration of the last update.
    pub fn q(&self) -> &[f64] {
        &self.q
    }

    /// World pose of the platform frame R', `T_p = Trans(x, y, 0)·Rz(θ)`
    /// (identity for a fixed base).
    pub fn platform_pose(&self) -> &Transform {
        &self.platform_pose
    }

    /// World pose of the EE frame `^wT_E`.
    pub fn ee_pose(&self) -> &Transform {
        &self.ee
    }

    /// World frame of arm body i (0 = arm base, n_a = last body, before the tool).
    pub fn link_frame(&self, i: usize) -> Option<&Transform> {
        self.frames.get(i)
    }

    /// World frame of a [`Body`].
    pub fn body_frame(&self, body: Body) -> Option<&Transform> {
        match body {
            Body::Platform => Some(&self.platform_pose),
            Body::Link(i) => self.frames.get(i),
        }
    }

    /// World axis `z_i` and a point `O_i` on it for arm joint i (0-based).
    pub fn joint_axis(&self, i: usize) -> Option<(Vector3<f64>, Vector3<f64>)> {
        Some((*self.axes.get(i)?, *self.points.get(i)?))
    }

    /// Σ(β_s) at the last update (3 × δ_m).
    pub fn sigma(&self) -> &Matrix3xX<f64> {
        &self.sigma
    }

    /// R3(θ)Σ(β_s) at the last update: `ξ̇_p = R3(θ)Σ(β_s) η_p` (3 × δ_m).
    pub fn platform_velocity_map(&self) -> &Matrix3xX<f64> {
        &self.platform_columns
    }

    /// The whole-system twist Jacobian J̄_6 (6 × Δm): linear velocity rows
    /// first, world axes, reference point the EE origin, columns in η order.
    pub fn jacobian(&self) -> &Matrix6xX<f64> {
        &self.jacobian
    }

    /// Writes the rows `rows` of J̄_6 into `out` (m × Δm). No allocation when
    /// `out` has that shape.
    pub fn task_jacobian_into(&self, rows: TaskRows, out: &mut nalgebra::DMatrix<f64>) -> Result<()> {
        let r = rows.rows();
        if out.nrows() != r.len() || out.ncols() != self.jacobian.ncols() {
            return Err(Error::DimensionMismatch {
                what: "task Jacobian output (m × Δm entries)".into(),
                expected: r.len() * self.jacobian.ncols(),
                got: out.len(),
            });
        }
        for (k, &ri) in r.iter().enumerate() {
            out.row_mut(k).copy_from(&self.jacobian.row(ri));
        }
        Ok(())
    }

    /// Writes `∂J̄_6/∂q_k` (6 × Δm) into `out` (docs/models.md#jacobian-derivatives, §5.2).
    ///
    /// * x, y: zero (J̄ does not depend on the platform position);
    /// * θ: every column rotated, `[e_z × J_v ; e_z × J_ω]`;
    /// * β_s: platform columns `J_ξ R3 ∂Σ/∂β`, arm columns zero;
    /// * q_a,k: arm columns by the world-frame Hessian rules, platform columns
    ///   `θ̇_c · e_z × J_{v,k}`.
    ///
    /// No allocation.
    pub fn jacobian_derivative_into(&mut self, k: usize, out: &mut Matrix6xX<f64>) -> Result<()> {
        let nq = self.robot.nq();
        if k >= nq {
            return Err(Error::DimensionMismatch {
                what: "coordinate index k (must be < nq)".into(),
                expected: nq,
                got: k,
            });
        }
        if out.ncols() != self.jacobian.ncols() {
            return Err(Error::DimensionMismatch {
                what: "Jacobian derivative output columns".into(),
                expected: self.jacobian.ncols(),
                got: out.ncols(),
            });
        }
        self.derivative_unchecked(k, out);
        Ok(())
    }

    pub(crate) fn derivative_unchecked(&mut self, k: usize, out: &mut Matrix6xX<f64>) {
        out.fill(0.0);
        let platform = self.robot.platform();
        let posture = platform.posture_dim();
        let (ds, so, ao) = (
            platform.steerability(),
            self.robot.steering_offset(),
            self.robot.arm_offset(),
        );
        let dm = platform.mobility();
        let ez = Vector3::z();
        if posture == 3 && k < 2 {
            return;
        }
        if posture == 3 && k == 2 {
            for c in 0..self.jacobian.ncols() {
                let col = self.jacobian.column(c);
                let v = Vector3::new(-col[1], col[0], 0.0);
                let w = Vector3::new(-col[4], col[3], 0.0);
                out.fixed_view_mut::<3, 1>(0, c).copy_from(&v);
                out.fixed_view_mut::<3, 1>(3, c).copy_from(&w);
            }
            return;
        }
        if k >= so && k < so + ds {
            platform.sigma_derivative_into(&self.q[so..so + ds], k - so, &mut self.sigma_scratch);
            let theta = self.q[2];
            let (s, c) = theta.sin_cos();
            let r = self.ee.translation.vector - self.platform_pose.translation.vector;
            for j in 0..dm {
                let (nx, ny, nt) = (
                    self.sigma_scratch[(0, j)],
                    self.sigma_scratch[(1, j)],
                    self.sigma_scratch[(2, j)],
                );
                let (xd, yd) = (c * nx - s * ny, s * nx + c * ny);
                out[(0, j)] = xd - nt * r.y;
                out[(1, j)] = yd + nt * r.x;
                out[(5, j)] = nt;
            }
            return;
        }
        // Arm coordinate.
        let ka = k - ao;
        let joints = self.robot.arm().joints();
        let (jw_k, jv_k) = column_parts(&self.jacobian, dm + ka);
        // Platform columns: only e_z × (p_E − O') depends on q_a.
        let ez_x_jvk = ez.cross(&jv_k);
        for j in 0..dm {
            let td = self.platform_columns[(2, j)];
            out.fixed_view_mut::<3, 1>(0, j).copy_from(&(ez_x_jvk * td));
        }
        // For a prismatic joint k, J_ω,k = 0: only columns of joints upstream
        // of it change, through ∂p_E/∂q_k = J_v,k.
        for i in 0..joints.len() {
            let (jw_i, jv_i) = column_parts(&self.jacobian, dm + i);
            let dv = if ka <= i { jw_k.cross(&jv_i) } else { jw_i.cross(&jv_k) };
            let dw = if ka < i { jw_k.cross(&jw_i) } else { Vector3::zeros() };
            out.fixed_view_mut::<3, 1>(0, dm + i).copy_from(&dv);
            out.fixed_view_mut::<3, 1>(3, dm + i).copy_from(&dw);
        }
    }

    /// World position of a point given in a body's frame.
    pub fn body_point(&self, body: Body, local: &Vector3<f64>) -> Result<Vector3<f64>> {
        let f = self.body_frame(body).ok_or_else(|| self.body_error(body))?;
        Ok(f * nalgebra::Point3::from(*local)).map(|p| p.coords)
    }

    fn body_error(&self, body: Body) -> Error {
        Error::DimensionMismatch {
            what: format!("body index of {body:?} (arm bodies are 0..=n_a)"),
            expected: self.frames.len(),
            got: match body {
                Body::Link(i) => i,
                Body::Platform => 0,
            },
        }
    }

    /// Point Jacobian of a body-fixed point (docs/global-law.md#criteria): writes `J̄_pt`
    /// (3 × Δm) such that the world velocity of the point currently at
    /// `p_world` and rigidly attached to `body` is `ṗ = J̄_pt η`.
    ///
    /// Platform columns: `(ẋ, ẏ, 0) + θ̇ e_z × (p − O')` for each column of
    /// R3Σ; arm columns of joints upstream of the body: `z_j × (p − O_j)`
    /// (revolute) or `z_j` (prismatic); downstream columns are zero.
    /// No allocation.
    pub fn point_jacobian_into(&self, body: Body, p_world: &Vector3<f64>, out: &mut Matrix3xX<f64>) -> Result<()> {
        let upstream = match body {
            Body::Platform => 0,
            Body::Link(i) if i < self.frames.len() => i,
            Body::Link(_) => return Err(self.body_error(body)),
        };
        if out.ncols() != self.jacobian.ncols() {
            return Err(Error::DimensionMismatch {
                what: "point Jacobian output columns".into(),
                expected: self.jacobian.ncols(),
                got: out.ncols(),
            });
        }
        out.fill(0.0);
        let dm = self.platform_columns.ncols();
        let r = p_world - self.platform_pose.translation.vector;
        for j in 0..dm {
            let pc = self.platform_columns.column(j);
            out[(0, j)] = pc[0] - pc[2] * r.y;
            out[(1, j)] = pc[1] + pc[2] * r.x;
        }
        for (i, joint) in self.robot.arm().joints().iter().enumerate().take(upstream) {
            let v = match joint.kind {
                JointKind::Revolute => self.axes[i].cross(&(p_world - self.points[i])),
                JointKind::Prismatic => self.axes[i],
            };
            out.column_mut(dm + i).copy_from(&v);
        }
        Ok(())
    }
}

#[inline]
fn column_parts(j: &Matrix6xX<f64>, c: usize) -> (Vector3<f64>, Vector3<f64>) {
    let col = j.column(c);
    (
        Vector3::new(col[3], col[4], col[5]),
        Vector3::new(col[0], col[1], col[2]),
    )
}
