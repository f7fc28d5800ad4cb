//! Tasks of the QP's cost ([`QpTask`]): the EE task, the platform pose and
//! heading, the arm posture, and the decomposition's planned platform
//! reference.
//!
//! Platform tasks go through the configuration map: the platform's world
//! rates are `(ẋ, ẏ, θ̇) = R3(θ) Σ(β_s) η_p` (the first three rows of S(q)),
//! so a unicycle's heading task can never ask for a lateral velocity: its
//! Jacobian has no column that makes one (docs/models.md#configuration-kinematic-model).

use nalgebra::{DMatrix, Vector2, Vector3};

use super::contract::{CycleContext, QpTask};
use super::decomposed::{HeadingLaw, PlatformPlanner};
use super::transverse::{FeasibleTracker, PlatformTracker};
use crate::error::{Error, Result};
use crate::math::wrap_angle;
use crate::model::MobileManipulator;
use crate::task::Task;

fn check_gain_weight(what: &str, gain: f64, weight: f64) -> Result<()> {
    if !(gain.is_finite() && gain >= 0.0) {
        return Err(Error::param(
            format!("{what}.gain"),
            format!("must be ≥ 0 and finite, got {gain}"),
        ));
    }
    if !(weight.is_finite() && weight > 0.0) {
        return Err(Error::param(
            format!("{what}.weight"),
            format!("must be positive and finite, got {weight}"),
        ));
    }
    Ok(())
}

/// Writes the platform rows (x, y, θ) of S(q) selected by `rows` into `j`
/// (rows × ΔM, row-major). No allocation.
fn platform_rows(ctx: &CycleContext, rows: PlatformRows, j: &mut [f64]) {
    let robot = ctx.robot;
    let p = robot.platform();
    let n_u = robot.n_u();
    let (dm, ds, so) = (p.mobility(), p.steerability(), robot.steering_offset());
    let q = ctx.q;
    let (s, c) = q[2].sin_cos();
    let beta = &q[so..so + ds];
    let mut unit = [0.0; 3];
    for col in 0..dm {
        unit.iter_mut().for_each(|v| *v = 0.0);
        unit[col] = 1.0;
        let nu = p.body_velocity(beta, &unit[..dm]);
        let world = [c * nu.x - s * nu.y, s * nu.x + c * nu.y, nu.z];
        for (r, axis) in rows.axes().iter().enumerate() {
            j[r * n_u + col] = world[*axis];
        }
    }
}

/// Which platform coordinates a platform task constrains.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlatformRows {
    /// (x, y), m.
    Position,
    /// θ, rad.
    Heading,
    /// (x, y, θ).
    Pose,
}

impl PlatformRows {
    fn axes(self) -> &'static [usize] {
        match self {
            PlatformRows::Position => &[0, 1],
            PlatformRows::Heading => &[2],
            PlatformRows::Pose => &[0, 1, 2],
        }
    }

    /// The number of rows.
    pub fn dim(self) -> usize {
        self.axes().len()
    }
}

fn platform_error(
    rows: PlatformRows,
    q: &[f64],
    pose: &Vector3<f64>,
    rate: &Vector3<f64>,
    e: &mut [f64],
    v: &mut [f64],
) {
    let err = [pose.x - q[0], pose.y - q[1], wrap_angle(pose.z - q[2])];
    for (r, axis) in rows.axes().iter().enumerate() {
        e[r] = err[*axis];
        v[r] = rate[*axis];
    }
}

fn needs_posture(robot: &MobileManipulator, what: &str) -> Result<()> {
    if robot.platform().posture_dim() != 3 {
        return Err(Error::param(
            what.to_string(),
            format!(
                "a platform task needs a mobile platform, got {}",
                robot.platform().class_name()
            ),
        ));
    }
    Ok(())
}

/// The planner of a heading law for the preferred arm posture q_a⁰ (length
/// n_a): r0 is the EE position in the platform frame at q_a⁰.
fn planner(
    robot: &MobileManipulator,
    heading: HeadingLaw,
    preferred_arm: &[f64],
    what: &str,
) -> Result<PlatformPlanner> {
    crate::error::check_vector(&format!("{what}.preferred_arm"), preferred_arm, robot.arm().dof())?;
    let r0 = (robot.mount() * robot.arm().ee_pose(preferred_arm)?).translation.vector;
    Ok(PlatformPlanner {
        heading,
        r0: Vector2::new(r0.x, r0.y),
    })
}

/// The platform pose (or its position, or its heading) in the world frame,
/// towards a target set by the caller (e.g. each cycle, from a planner):
/// `e = (x*, y*, θ*) − (x, y, θ)` (θ wrapped), feed-forward
/// `(ẋ*, ẏ*, θ̇*)`; J = the platform rows of S(q).
#[derive(Debug, Clone, PartialEq)]
pub struct PlatformPoseTask {
    rows: PlatformRows,
    /// (x*, y*, θ*): m, m, rad.
    pub pose: Vector3<f64>,
    /// (ẋ*, ẏ*, θ̇*): m/s, m/s, rad/s.
    pub rate: Vector3<f64>,
    gain: f64,
    weight: f64,
}

impl PlatformPoseTask {
    /// A task on `rows` towards `pose` at rest, with gain K (1/s, ≥ 0) and
    /// weight w (> 0); the robot must have a mobile platform.
    pub fn new(
        robot: &MobileManipulator,
        rows: PlatformRows,
        pose: Vector3<f64>,
        gain: f64,
        weight: f64,
    ) -> Result<Self> {
        needs_posture(robot, "controller.tasks.platform")?;
        check_gain_weight("controller.tasks.platform", gain, weight)?;
        Ok(PlatformPoseTask {
            rows,
            pose,
            rate: Vector3::zeros(),
            gain,
            weight,
        })
    }

    /// Sets the target pose and its feed-forward rate (world frame).
    pub fn set_target(&mut self, pose: Vector3<f64>, rate: Vector3<f64>) {
        self.pose = pose;
        self.rate = rate;
    }
}

impl QpTask for PlatformPoseTask {
    fn name(&self) -> &str {
        match self.rows {
            PlatformRows::Position => "platform_position",
            PlatformRows::Heading => "platform_heading",
            PlatformRows::Pose => "platform_pose",
        }
    }

    fn dim(&self) -> usize {
        self.rows.dim()
    }

    fn gain(&self) -> f64 {
        self.gain
    }

    fn weight(&self) -> f64 {
        self.weight
    }

    fn evaluate(&mut self, ctx: &CycleContext, e: &mut [f64], j: &mut [f64], v: &mut [f64]) -> Result<()> {
        platform_rows(ctx, self.rows, j);
        platform_error(self.rows, ctx.q, &self.pose, &self.rate, e, v);
        Ok(())
    }
}

/// The arm posture: `e = q_a* − q_a` (rad or m), J selects the arm joints'
/// columns of u, no feed-forward.
#[derive(Debug, Clone, PartialEq)]
pub struct PostureTask {
    /// The target posture q_a* (one per arm joint).
    pub posture: Vec<f64>,
    gain: f64,
    weight: f64,
}

impl PostureTask {
    /// A task towards `posture` (length n_a, finite) with gain K and weight w.
    pub fn new(robot: &MobileManipulator, posture: Vec<f64>, gain: f64, weight: f64) -> Result<Self> {
        crate::error::check_vector("controller.tasks.posture.target", &posture, robot.arm().dof())?;
        check_gain_weight("controller.tasks.posture", gain, weight)?;
        Ok(PostureTask { posture, gain, weight })
    }
}

impl QpTask for PostureTask {
    fn name(&self) -> &str {
        "posture"
    }

    fn dim(&self) -> usize {
        self.posture.len()
    }

    fn gain(&self) -> f64 {
        self.gain
    }

    fn weight(&self) -> f64 {
        self.weight
    }

    fn evaluate(&mut self, ctx: &CycleContext, e: &mut [f64], j: &mut [f64], _v: &mut [f64]) -> Result<()> {
        let robot = ctx.robot;
        let (n_u, dm, ao) = (robot.n_u(), robot.platform().mobility(), robot.arm_offset());
        for (i, target) in self.posture.iter().enumerate() {
            e[i] = target - ctx.q[ao + i];
            j[i * n_u + dm + i] = 1.0;
        }
        Ok(())
    }
}

/// The platform reference of the decomposition approach as a task: each
/// cycle, the [`PlatformPlanner`] turns the EE target into
/// `(g_r, ġ_r) = ((p_r, θ_r), (ṗ_r, θ̇_r))` — the platform pose from which
/// the arm at its preferred posture q_a⁰ reaches the target, with the
/// heading law — and the task pulls the platform pose towards it (J = the
/// platform rows of S(q), feed-forward ġ_r). A non-admissible reference (a
/// lateral ṗ_r for a unicycle) is followed in the least-squares sense: the
/// Jacobian has no lateral column.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerTask {
    planner: PlatformPlanner,
    rows: PlatformRows,
    gain: f64,
    weight: f64,
}

impl PlannerTask {
    /// The planner of the heading law and the preferred arm posture q_a⁰
    /// (length n_a), on `rows`, with gain K and weight w.
    pub fn new(
        robot: &MobileManipulator,
        heading: HeadingLaw,
        preferred_arm: &[f64],
        rows: PlatformRows,
        gain: f64,
        weight: f64,
    ) -> Result<Self> {
        needs_posture(robot, "controller.tasks.planner")?;
        check_gain_weight("controller.tasks.planner", gain, weight)?;
        Ok(PlannerTask {
            planner: planner(robot, heading, preferred_arm, "controller.tasks.planner")?,
            rows,
            gain,
            weight,
        })
    }

    /// The planner.
    pub fn planner(&self) -> &PlatformPlanner {
        &self.planner
    }
}

impl QpTask for PlannerTask {
    fn name(&self) -> &str {
        "planner"
    }

    fn dim(&self) -> usize {
        self.rows.dim()
    }

    fn gain(&self) -> f64 {
        self.gain
    }

    fn weight(&self) -> f64 {
        self.weight
    }

    fn evaluate(&mut self, ctx: &CycleContext, e: &mut [f64], j: &mut [f64], v: &mut [f64]) -> Result<()> {
        let (pose, rate) = self.planner.sample(ctx.target);
        platform_rows(ctx, self.rows, j);
        platform_error(self.rows, ctx.q, &pose, &rate, e, v);
        Ok(())
    }
}

/// An EE task ([`Task`]: position, planar or pose rows) as a cost term, e.g.
/// a second EE task in a weighted or lower-priority slot. Its gains are the
/// task's own, per row: the contract's gain is 0 and the feed-forward is the
/// task's whole velocity reference `b = ξ̇* + W e`.
#[derive(Debug, Clone)]
pub struct EeTask {
    task: Task,
    weight: f64,
    jt: DMatrix<f64>,
    b: Vec<f64>,
}

impl EeTask {
    /// The task with weight w (> 0).
    pub fn new(robot: &MobileManipulator, task: Task, weight: f64) -> Result<Self> {
        check_gain_weight("controller.tasks.ee", 0.0, weight)?;
        let m = task.dim();
        Ok(EeTask {
            task,
            weight,
            jt: DMatrix::zeros(m, robot.n_eta()),
            b: vec![0.0; m],
        })
    }
}

impl QpTask for EeTask {
    fn name(&self) -> &str {
        "ee"
    }

    fn dim(&self) -> usize {
        self.task.dim()
    }

    fn gain(&self) -> f64 {
        0.0
    }

    fn weight(&self) -> f64 {
        self.weight
    }

    fn evaluate(&mut self, ctx: &CycleContext, e: &mut [f64], j: &mut [f64], v: &mut [f64]) -> Result<()> {
        self.task.evaluate(ctx.kinematics, ctx.target, e, &mut self.b);
        ctx.kinematics.task_jacobian_into(self.task.rows(), &mut self.jt)?;
        let n_u = ctx.robot.n_u();
        for i in 0..self.task.dim() {
            v[i] = self.b[i];
            for c in 0..self.jt.ncols() {
                j[i * n_u + c] = self.jt[(i, c)];
            }
        }
        Ok(())
    }
}

/// The decomposition's platform reference tracked by a unicycle tracker, as
/// a velocity task: each cycle the [`PlatformPlanner`] gives
/// `(g_r, ġ_r)` from the EE target, the tracker (the Samson/Kanayama law
/// of [`FeasibleTracker`]: `v = v_r cos e_θ + k_x e_x`,
/// `ω = ω_r + k_y v_r e_y + k_θ sin e_θ`) turns the platform's error into a
/// platform command (v*, ω*), and the task asks `(v, ω) = (v*, ω*)`
/// (J selects the two platform columns of u, e = 0, feed-forward (v*, ω*)).
/// Unlike [`PlannerTask`], whose least-squares pose error cannot steer a
/// unicycle towards a path beside it, the tracker turns the base towards
/// the path while it moves. Unicycle platforms only.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackedPlannerTask {
    planner: PlatformPlanner,
    tracker: FeasibleTracker,
    weight: f64,
}

impl TrackedPlannerTask {
    /// The planner of the heading law and q_a⁰, the tracker's gains
    /// (k_x, k_y, k_θ) > 0 and the task's weight w.
    pub fn new(
        robot: &MobileManipulator,
        heading: HeadingLaw,
        preferred_arm: &[f64],
        gain: [f64; 3],
        weight: f64,
    ) -> Result<Self> {
        if !matches!(
            robot.platform().geometry(),
            crate::model::PlatformGeometry::Unicycle { .. }
        ) {
            return Err(Error::param(
                "controller.tasks.tracked_planner",
                format!("needs a unicycle platform, got {}", robot.platform().class_name()),
            ));
        }
        check_gain_weight("controller.tasks.tracked_planner", 0.0, weight)?;
        if let Some((i, k)) = gain.iter().enumerate().find(|(_, k)| !(k.is_finite() && **k > 0.0)) {
            return Err(Error::param(
                format!("controller.tasks.tracked_planner.gain_k[{i}]"),
                format!("must be positive and finite, got {k}"),
            ));
        }
        Ok(TrackedPlannerTask {
            planner: planner(robot, heading, preferred_arm, "controller.tasks.tracked_planner")?,
            tracker: FeasibleTracker { gain },
            weight,
        })
    }
}

impl QpTask for TrackedPlannerTask {
    fn name(&self) -> &str {
        "tracked_planner"
    }

    fn dim(&self) -> usize {
        2
    }

    fn gain(&self) -> f64 {
        0.0
    }

    fn weight(&self) -> f64 {
        self.weight
    }

    fn evaluate(&mut self, ctx: &CycleContext, _e: &mut [f64], j: &mut [f64], v: &mut [f64]) -> Result<()> {
        let (g_r, gd) = self.planner.sample(ctx.target);
        let (s, c) = g_r.z.sin_cos();
        let nu_r = Vector3::new(c * gd.x + s * gd.y, -s * gd.x + c * gd.y, gd.z);
        let g = Vector3::new(ctx.q[0], ctx.q[1], ctx.q[2]);
        let out = self.tracker.command(&g, &g_r, &nu_r, 0.0);
        let n_u = ctx.robot.n_u();
        j[0] = 1.0;
        j[n_u + 1] = 1.0;
        v[0] = out.v;
        v[1] = out.omega;
        Ok(())
    }
}
