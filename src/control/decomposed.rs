//! The decomposition approach (docs/decomposition.md#the-decomposition-approach): a platform reference planned from
//! the EE trajectory, tracked by a unicycle tracker (transverse functions by
//! default, so that non-admissible references work), and an arm that
//! compensates the rest with the platform command actually applied:
//!
//! ```text
//!  p_r = p* − R(θ_r) r0,   ṗ_r = ṗ* − θ̇_r Jm R(θ_r) r0          (r0: EE in R' at q_a⁰)
//!  (v, ω, α̇) = tracker(g, g_r, ν_r)
//!  q̇_a = J̄_a⁺ (ξ̇* + K_a e − J̄_p η_p) + (I − J̄_a⁺J̄_a)(−k_c (q_a − q_a⁰))   ⇒  ė = −K_a e
//! ```
//!
//! K_a is the task gain. Only the (2,0) unicycle platform is supported.

use nalgebra::{DMatrix, Vector2, Vector3};

use super::tracking::{Tracking, padded_gram};
use super::transverse::{PlatformTracker, Pose2};
use super::{Command, ControlStatus, Controller};
use crate::collision::CollisionWorld;
use crate::collision::Obstacle;
use crate::error::{Error, Result};
use crate::math::rot2;
use crate::model::{MobileManipulator, PlatformGeometry};
use crate::target::Target;
use crate::task::Task;

/// Heading law θ_r(t) of the platform reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HeadingLaw {
    /// Constant heading (rad).
    Constant(f64),
    /// Along the EE target velocity, `θ_r = atan2(ṗ*_y, ṗ*_x)` (0 while
    /// the target is at rest); `θ̇_r = (ṗ* × p̈*)_z / ‖ṗ*_xy‖²` from the
    /// target's feed-forward acceleration.
    Tangent,
    /// Towards a point of the plane, `θ_r = atan2(c − p*)` (the EE target
    /// stands in for the platform position); θ̇_r from ṗ*.
    /// The heading is undefined where p* reaches c, and its rate grows like
    /// ‖ṗ*‖/‖c − p*‖ near it: while the EE reference is closer than
    /// `min_distance` to c, the cycle is a safe stop (u = 0, status
    /// `safe_stop`), so the command stays bounded by the rate at that radius.
    Facing {
        /// The point c, m.
        point: [f64; 2],
        /// Radius of the excluded disc around c (> 0), m.
        min_distance: f64,
    },
}

impl HeadingLaw {
    /// Default radius of the disc around a `Facing` point where the heading
    /// is undefined, m.
    pub const FACING_MIN_DISTANCE: f64 = 0.1;

    /// Whether the heading is defined for the EE reference position `p`
    /// (false inside the excluded disc of a `Facing` law).
    pub fn defined_at(&self, p: &Vector3<f64>) -> bool {
        match self {
            HeadingLaw::Facing { point, min_distance } => {
                let d = Vector2::new(point[0] - p.x, point[1] - p.y).norm();
                d >= *min_distance
            }
            _ => true,
        }
    }
}

/// Plans the platform reference from the EE reference (docs/decomposition.md#platform-reference).
#[derive(Debug, Clone, PartialEq)]
pub struct PlatformPlanner {
    /// Heading law.
    pub heading: HeadingLaw,
    /// EE position in the platform frame at the preferred arm posture (x, y), m.
    pub r0: Vector2<f64>,
}

impl PlatformPlanner {
    /// θ_r and θ̇_r for a target (see [`HeadingLaw`]), exact: the tangent
    /// rate is `θ̇ = (ṗ* × p̈*)_z / ‖ṗ*_xy‖²`, the facing rate
    /// `θ̇ = (d × (−ṗ*))_z / ‖d‖²` with `d = c − p*`.
    fn heading(&self, s: &Target) -> (f64, f64) {
        match self.heading {
            HeadingLaw::Constant(a) => (a, 0.0),
            HeadingLaw::Tangent => {
                let v = s.velocity.xy();
                let n2 = v.norm_squared();
                if v.norm() < 1e-12 {
                    (0.0, 0.0)
                } else {
                    let a = s.acceleration.xy();
                    (v.y.atan2(v.x), (v.x * a.y - v.y * a.x) / n2)
                }
            }
            HeadingLaw::Facing { point, .. } => {
                let d = Vector2::new(point[0] - s.position.x, point[1] - s.position.y);
                let v = s.velocity.xy();
                let n2 = d.norm_squared();
                let rate = if n2 > 0.0 { (d.x * -v.y - d.y * -v.x) / n2 } else { 0.0 };
                (d.y.atan2(d.x), rate)
            }
        }
    }

    /// `(g_r, ġ_r)` for a target: `g_r = (p_r, θ_r)`, `ġ_r = (ṗ_r, θ̇_r)`
    /// (world frame; m, rad, m/s, rad/s).
    pub fn sample(&self, target: &Target) -> (Pose2, Vector3<f64>) {
        let (theta, dtheta) = self.heading(target);
        let rr0 = rot2(theta) * self.r0;
        let p = target.position.xy() - rr0;
        // Jm R r0 = (−(R r0)_y, (R r0)_x)
        let v = target.velocity.xy() - dtheta * Vector2::new(-rr0.y, rr0.x);
        (Vector3::new(p.x, p.y, theta), Vector3::new(v.x, v.y, dtheta))
    }

    /// Lateral body velocity of the reference `ν_{r,y} = −sin θ_r ẋ_r + cos θ_r ẏ_r`
    /// (0 iff admissible for a unicycle), m/s.
    pub fn lateral_velocity(&self, target: &Target) -> f64 {
        let (g, gd) = self.sample(target);
        -g.z.sin() * gd.x + g.z.cos() * gd.y
    }
}

/// Settings of the decomposed controller.
#[derive(Debug)]
pub struct DecomposedSettings {
    /// Platform tracker.
    pub tracker: Box<dyn PlatformTracker>,
    /// Heading law of the platform reference.
    pub heading: HeadingLaw,
    /// Preferred arm posture q_a⁰.
    pub preferred_arm: Vec<f64>,
    /// Null-space centring gain k_c ≥ 0 (1/s).
    pub centring_gain: f64,
    /// Initial tracker state α(0).
    pub alpha0: f64,
}

/// Platform tracker + arm compensation as a [`Controller`]; its internal
/// state is α (integrated with the plant by the simulator).
#[derive(Debug)]
pub struct DecomposedController {
    tr: Tracking,
    planner: PlatformPlanner,
    tracker: Box<dyn PlatformTracker>,
    preferred_arm: Vec<f64>,
    centring_gain: f64,
    state: Vec<f64>,
    cmd: Command,
    rhs: Vec<f64>,
    g_r: Pose2,
    lateral: f64,
}

impl DecomposedController {
    /// Builds the controller; the robot must have a unicycle platform and an
    /// arm with at least as many joints as the task has rows.
    pub fn new(
        robot: &MobileManipulator,
        task: Task,
        obstacles: Vec<Obstacle>,
        settings: DecomposedSettings,
    ) -> Result<Self> {
        if !matches!(robot.platform().geometry(), PlatformGeometry::Unicycle { .. }) {
            return Err(Error::param(
                "controller.kind",
                format!(
                    "the decomposition approach needs a unicycle platform, got {}",
                    robot.platform().class_name()
                ),
            ));
        }
        let na = robot.arm().dof();
        if task.dim() > na {
            return Err(Error::param(
                "task",
                format!("the arm ({na} joints) cannot compensate a task of {} rows", task.dim()),
            ));
        }
        crate::error::check_vector("controller.preferred_arm", &settings.preferred_arm, na)?;
        if !(settings.centring_gain.is_finite() && settings.centring_gain >= 0.0) {
            return Err(Error::param("controller.centring_gain", "must be ≥ 0"));
        }
        match settings.heading {
            HeadingLaw::Constant(a) if !a.is_finite() => {
                return Err(Error::param("controller.heading.angle", "must be finite"));
            }
            HeadingLaw::Facing { point, min_distance } => {
                if point.iter().any(|v| !v.is_finite()) {
                    return Err(Error::param("controller.heading.point", "must be finite"));
                }
                if !(min_distance.is_finite() && min_distance > 0.0) {
                    return Err(Error::param("controller.heading.min_distance", "must be > 0"));
                }
            }
            _ => {}
        }
        if !settings.alpha0.is_finite() {
            return Err(Error::param("controller.alpha0", "must be finite"));
        }
        let tr = Tracking::new(robot, task, vec![], obstacles, None)?;
        // r0: EE position in R' at q_a⁰ (mount · arm FK · tool).
        let arm_pose = robot.arm().ee_pose(&settings.preferred_arm)?;
        let r0 = (robot.mount() * arm_pose).translation.vector;
        Ok(DecomposedController {
            planner: PlatformPlanner {
                heading: settings.heading,
                r0: Vector2::new(r0.x, r0.y),
            },
            tracker: settings.tracker,
            preferred_arm: settings.preferred_arm,
            centring_gain: settings.centring_gain,
            state: vec![settings.alpha0],
            cmd: Command::zeros(robot, 1),
            rhs: vec![0.0; tr.task.dim()],
            g_r: Vector3::zeros(),
            lateral: 0.0,
            tr,
        })
    }

    /// The tracking quantities of the last cycle.
    pub fn tracking(&self) -> &Tracking {
        &self.tr
    }

    /// The platform planner.
    pub fn planner(&self) -> &PlatformPlanner {
        &self.planner
    }

    /// The platform reference g_r of the last cycle.
    pub fn platform_reference(&self) -> &Pose2 {
        &self.g_r
    }

    /// Lateral reference velocity ν_{r,y} of the last cycle (admissibility).
    pub fn lateral_reference_velocity(&self) -> f64 {
        self.lateral
    }

    /// The platform tracker.
    pub fn tracker(&self) -> &dyn PlatformTracker {
        self.tracker.as_ref()
    }

    fn cycle(&mut self, q: &[f64], target: &Target) -> Result<()> {
        let p = self.tr.evaluate(q, target)?;
        let sample = *target;
        if !self.planner.heading.defined_at(&sample.position) {
            self.cmd.u.iter_mut().for_each(|v| *v = 0.0);
            self.cmd.state_rate[0] = 0.0;
            self.cmd.status = ControlStatus::SafeStop;
            self.cmd.diagnostics = self.tr.diagnostics(p);
            self.cmd.diagnostics.reference_lateral_velocity = None;
            return Ok(());
        }
        let (g_r, gd) = self.planner.sample(target);
        self.g_r = g_r;
        let (s, c) = g_r.z.sin_cos();
        let nu_r = Vector3::new(c * gd.x + s * gd.y, -s * gd.x + c * gd.y, gd.z);
        self.lateral = nu_r.y;
        let g = Vector3::new(q[0], q[1], q[2]);
        let out = self.tracker.command(&g, &g_r, &nu_r, self.state[0]);
        let (m, na, ao) = (self.tr.task.dim(), self.preferred_arm.len(), 3);
        // rhs = b − J̄_p η_p.
        for i in 0..m {
            self.rhs[i] = self.tr.b[i] - self.tr.jt[(i, 0)] * out.v - self.tr.jt[(i, 1)] * out.omega;
        }
        // J̄_a⁺ = J̄_aᵀ (J̄_a J̄_aᵀ)⁻¹ with the 6 × 6 padded Gram matrix; damped
        // (μ = 0.05) if singular.
        let ja = |i: usize, j: usize| self.tr.jt[(i, 2 + j)];
        let mut gram = padded_gram(&self.tr.jt, 2, 2 + na, 0.0);
        let (chol, status) = match gram.cholesky() {
            Some(ch) => (ch, ControlStatus::Exact),
            None => {
                let mu2 = 0.05f64 * 0.05;
                for a in 0..m {
                    gram[(a, a)] += mu2;
                }
                match gram.cholesky() {
                    Some(ch) => (ch, ControlStatus::Damped { mu2 }),
                    None => {
                        self.cmd.u.iter_mut().for_each(|v| *v = 0.0);
                        self.cmd.status = ControlStatus::SafeStop;
                        return Ok(());
                    }
                }
            }
        };
        // Centring velocity w = −k_c (q_a − q_a⁰); q̇_a = w + J̄_a⁺ (rhs − J̄_a w).
        let kc = self.centring_gain;
        let w = |j: usize| -kc * (q[ao + j] - self.preferred_arm[j]);
        let mut y = nalgebra::Vector6::zeros();
        for i in 0..m {
            y[i] = self.rhs[i] - (0..na).map(|j| ja(i, j) * w(j)).sum::<f64>();
        }
        chol.solve_mut(&mut y);
        self.cmd.u[0] = out.v;
        self.cmd.u[1] = out.omega;
        for j in 0..na {
            self.cmd.u[2 + j] = w(j) + (0..m).map(|i| ja(i, j) * y[i]).sum::<f64>();
        }
        self.cmd.state_rate[0] = out.state_rate;
        self.cmd.status = status;
        if self.cmd.u.iter().chain(&self.cmd.state_rate).any(|v| !v.is_finite()) {
            self.cmd.u.iter_mut().for_each(|v| *v = 0.0);
            self.cmd.state_rate[0] = 0.0;
            self.cmd.status = ControlStatus::SafeStop;
        }
        self.cmd.diagnostics = self.tr.diagnostics(p);
        self.cmd.diagnostics.reference_lateral_velocity = Some(self.lateral);
        Ok(())
    }

    /// J̄ split helper for tests: `(J̄_p, J̄_a)` of the last cycle (allocates).
    pub fn split_jacobian(&self) -> (DMatrix<f64>, DMatrix<f64>) {
        let j = &self.tr.jt;
        (j.columns(0, 2).into_owned(), j.columns(2, j.ncols() - 2).into_owned())
    }
}

impl Controller for DecomposedController {
    fn name(&self) -> &str {
        "decomposed"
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

    fn state(&self) -> &[f64] {
        &self.state
    }

    fn set_state(&mut self, x: &[f64]) {
        if let Some(a) = x.first() {
            self.state[0] = *a;
        }
    }
}
