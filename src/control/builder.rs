//! Builders of the three controllers, with documented defaults, validated
//! once at `build()`.
//!
//! ```
//! use tandem::control::{Controller, QpController, Target};
//! use tandem::kinematics::TaskRows;
//! use tandem::task::Task;
//!
//! let robot = tandem::load_robot("pmm2r").unwrap();
//! let mut qp = QpController::builder(&robot)
//!     .task(Task::new(TaskRows::PlanarPosition, &[2.0], 2.0).unwrap())
//!     .soft_task(true)
//!     .joint_limit_dampers(0.2, 0.02, 1.0)
//!     .obstacle_dampers(0.3, 0.05, 1.0)
//!     .build()
//!     .unwrap();
//! // An empty world with dampers is valid: obstacles come later.
//! assert_eq!(qp.world().n_obstacles(), 0);
//! let q = vec![0.0, 0.0, 0.0, 0.3, 0.6];
//! let target = Target::at(nalgebra::Vector3::new(1.0, 0.2, 0.0));
//! let cmd = qp.step(&q, &target).unwrap();
//! assert_eq!(cmd.status.name(), "solved");
//! ```
//!
//! Every parameter is named in errors as in the scenario files
//! (`controller.slack_weight`, `task.gain`, …).

use super::contract::{Priorities, QpLimit, QpTask};
use super::decomposed::{DecomposedController, DecomposedSettings, HeadingLaw};
use super::pinv::{PinvController, PinvSettings, PseudoInverse};
use super::qp::{
    AccelerationLimit, Backend, JointLimitDamper, NextStepCheck, ObstacleDamper, QpController, QpSettings,
    SolverSettings, StuckDetection, VelocityBounds, WheelSpeedLimits,
};
use super::transverse::{FeasibleTracker, PlatformTracker, TransverseFunction, TransverseFunctionController};
use crate::collision::Obstacle;
use crate::criteria::Criterion;
use crate::error::{Error, Result};
use crate::kinematics::TaskRows;
use crate::model::MobileManipulator;
use crate::task::Task;

/// The default task of every builder: the EE position with gain 1 1/s —
/// 3 rows ([`TaskRows::Position`]), or 2 ([`TaskRows::PlanarPosition`]) for a
/// planar robot, whose EE cannot move along z (the z row of J̄ is zero at
/// q = 0).
fn default_task(robot: &MobileManipulator) -> Task {
    let mut kin = crate::kinematics::Kinematics::new(robot);
    let planar = kin.update(&vec![0.0; robot.nq()]).is_ok() && kin.jacobian().row(2).iter().all(|v| v.abs() < 1e-12);
    let rows = if planar {
        TaskRows::PlanarPosition
    } else {
        TaskRows::Position
    };
    Task::new(rows, &[1.0], 1.0).expect("a gain of 1 is valid")
}

/// Builder of a [`PinvController`] (the global pseudo-inverse law).
///
/// Defaults: the position task of gain 1 1/s, no criteria, an empty world,
/// the exact pseudo-inverse ([`PseudoInverse::Exact`]) and
/// ‖g‖ ≤ [`PinvSettings::DEFAULT_NULL_SPACE_NORM_MAX`].
#[derive(Debug, Clone)]
pub struct PinvBuilder<'r> {
    robot: &'r MobileManipulator,
    task: Task,
    criteria: Vec<Criterion>,
    obstacles: Vec<Obstacle>,
    settings: PinvSettings,
}

impl PinvController {
    /// A builder for this robot (see [`PinvBuilder`] for the defaults).
    pub fn builder(robot: &MobileManipulator) -> PinvBuilder<'_> {
        PinvBuilder {
            robot,
            task: default_task(robot),
            criteria: Vec::new(),
            obstacles: Vec::new(),
            settings: PinvSettings::default(),
        }
    }
}

impl PinvBuilder<'_> {
    /// The EE task (rows and gains).
    pub fn task(mut self, task: Task) -> Self {
        self.task = task;
        self
    }

    /// The null-space criteria (a weighted sum P; replaces earlier ones).
    pub fn criteria(mut self, criteria: Vec<Criterion>) -> Self {
        self.criteria = criteria;
        self
    }

    /// Adds one null-space criterion.
    pub fn criterion(mut self, criterion: Criterion) -> Self {
        self.criteria.push(criterion);
        self
    }

    /// The initial obstacles (replaces earlier ones; more can be added to
    /// the built controller's world).
    pub fn obstacles(mut self, obstacles: Vec<Obstacle>) -> Self {
        self.obstacles = obstacles;
        self
    }

    /// Adds one initial obstacle.
    pub fn obstacle(mut self, obstacle: Obstacle) -> Self {
        self.obstacles.push(obstacle);
        self
    }

    /// The (pseudo-)inverse: exact, damped with a constant μ, or adaptive.
    pub fn pseudo_inverse(mut self, pseudo_inverse: PseudoInverse) -> Self {
        self.settings.pseudo_inverse = pseudo_inverse;
        self
    }

    /// Bound on the null-space term ‖g‖ (η units; `inf` = none).
    pub fn null_space_norm_max(mut self, max: f64) -> Self {
        self.settings.null_space_norm_max = max;
        self
    }

    /// Validates everything and builds the controller.
    pub fn build(self) -> Result<PinvController> {
        PinvController::new(self.robot, self.task, self.criteria, self.obstacles, self.settings)
    }
}

/// Builder of a [`QpController`].
///
/// Defaults ([`QpSettings::for_robot`]): the position task of gain 1 1/s as
/// a hard equality, Q = I, the robot's velocity and steering-rate limits as
/// the velocity box, its wheel-speed limit when finite, no dampers, no
/// acceleration limit, the active-set backend with Clarabel's tolerances at
/// 1e−10, fallback damping μ = 0.05, the default [`StuckDetection`], no
/// criteria and an empty world.
#[derive(Debug)]
pub struct QpBuilder<'r> {
    robot: &'r MobileManipulator,
    task: Task,
    criteria: Vec<Criterion>,
    obstacles: Vec<Obstacle>,
    settings: QpSettings,
    tasks: Vec<Box<dyn QpTask>>,
    limits: Vec<Box<dyn QpLimit>>,
}

impl QpController {
    /// A builder for this robot (see [`QpBuilder`] for the defaults).
    pub fn builder(robot: &MobileManipulator) -> QpBuilder<'_> {
        QpBuilder {
            robot,
            task: default_task(robot),
            criteria: Vec::new(),
            obstacles: Vec::new(),
            settings: QpSettings::for_robot(robot),
            tasks: Vec::new(),
            limits: Vec::new(),
        }
    }
}

impl QpBuilder<'_> {
    /// The EE task (rows and gains).
    pub fn task(mut self, task: Task) -> Self {
        self.task = task;
        self
    }

    /// The criteria whose gradient is the linear cost term c = ∇_η P
    /// (replaces earlier ones).
    pub fn criteria(mut self, criteria: Vec<Criterion>) -> Self {
        self.criteria = criteria;
        self
    }

    /// Adds one criterion.
    pub fn criterion(mut self, criterion: Criterion) -> Self {
        self.criteria.push(criterion);
        self
    }

    /// The initial obstacles (replaces earlier ones).
    pub fn obstacles(mut self, obstacles: Vec<Obstacle>) -> Self {
        self.obstacles = obstacles;
        self
    }

    /// Adds one initial obstacle.
    pub fn obstacle(mut self, obstacle: Obstacle) -> Self {
        self.obstacles.push(obstacle);
        self
    }

    /// Soft task (`J̄η + δ = b`, ½λ_δ‖δ‖² in the cost) instead of the hard
    /// equality. Default false.
    pub fn soft_task(mut self, soft: bool) -> Self {
        self.settings.soft_task = soft;
        self
    }

    /// λ_δ of the soft task (> 0; default 1e6).
    pub fn slack_weight(mut self, weight: f64) -> Self {
        self.settings.slack_weight = weight;
        self
    }

    /// Q = diag(weights), one per component of u (> 0; default 1).
    pub fn weights(mut self, weights: Vec<f64>) -> Self {
        self.settings.weights = weights;
        self
    }

    /// The velocity box `lower ≤ u ≤ upper` (units of u; lower ≤ 0 ≤ upper,
    /// ±inf = none).
    pub fn velocity_bounds(mut self, lower: Vec<f64>, upper: Vec<f64>) -> Self {
        self.settings.velocity = VelocityBounds { lower, upper };
        self
    }

    /// A symmetric velocity box `|u_i| ≤ max_i`.
    pub fn velocity_max(self, max: Vec<f64>) -> Self {
        let lower = max.iter().map(|v| -v).collect();
        self.velocity_bounds(lower, max)
    }

    /// The wheel spin-rate limit Φ (rad/s), or `None` for no wheel rows.
    pub fn wheel_speed_max(mut self, max: Option<f64>) -> Self {
        self.settings.wheel_speed = max.map(|max| WheelSpeedLimits { max });
        self
    }

    /// Joint and steering limit dampers on the robot's own limits: influence
    /// ρ_i and stopping ρ_s (rad or m), gain ξ_q (1/s).
    pub fn joint_limit_dampers(mut self, influence: f64, stopping: f64, gain: f64) -> Self {
        self.settings.joint_limits = Some(QpSettings::joint_damper(self.robot, influence, stopping, gain));
        self
    }

    /// Joint limit dampers with explicit limits.
    pub fn joint_limit_damper(mut self, damper: JointLimitDamper) -> Self {
        self.settings.joint_limits = Some(damper);
        self
    }

    /// Obstacle velocity dampers: influence d_i and stopping d_s (m), gain ξ
    /// (1/s); the number of rows stays the default (see
    /// [`ObstacleDamper::max_rows`]).
    pub fn obstacle_dampers(mut self, influence: f64, stopping: f64, gain: f64) -> Self {
        let max_rows = self.settings.obstacles.and_then(|o| o.max_rows);
        self.settings.obstacles = Some(ObstacleDamper {
            influence,
            stopping,
            gain,
            max_rows,
        });
        self
    }

    /// The number k of obstacle rows (≥ 1), fixed for the controller's life:
    /// the k closest pairs each cycle. Needs [`QpBuilder::obstacle_dampers`]
    /// (before or after).
    pub fn obstacle_rows(mut self, k: usize) -> Self {
        match self.settings.obstacles.as_mut() {
            Some(o) => o.max_rows = Some(k),
            None => {
                self.settings.obstacles = Some(ObstacleDamper {
                    influence: f64::NAN,
                    stopping: f64::NAN,
                    gain: f64::NAN,
                    max_rows: Some(k),
                })
            }
        }
        self
    }

    /// Acceleration limits `|u_i − u_i,prev| ≤ a_i · period` (a: one value
    /// per component of u, in units of u per second; period: the control
    /// period, s).
    pub fn acceleration_limit(mut self, max: Vec<f64>, period: f64) -> Self {
        self.settings.acceleration = Some(AccelerationLimit { max, period });
        self
    }

    /// No acceleration limit (the default).
    pub fn no_acceleration_limit(mut self) -> Self {
        self.settings.acceleration = None;
        self
    }

    /// The control period dt (s, > 0) at which the commands are applied:
    /// turns on the next-step distance check with its default tolerance
    /// and rounds ([`NextStepCheck`]; it acts with obstacle dampers). Without
    /// it, `solved` promises the rows, not the distance after the step.
    pub fn control_period(mut self, period: f64) -> Self {
        self.settings.next_step = Some(NextStepCheck::new(period));
        self
    }

    /// The robot's own acceleration limits
    /// ([`MobileManipulator::acceleration_bounds`]) at a control period (s):
    /// `|u_i − u_i,prev| ≤ a_i · period`. No limit when the robot states
    /// none.
    pub fn robot_acceleration_limits(mut self, period: f64) -> Self {
        let max = self.robot.acceleration_bounds();
        self.settings.acceleration = max
            .iter()
            .any(|a| a.is_finite())
            .then_some(AccelerationLimit { max, period });
        self
    }

    /// The next-step distance check's settings, or `None` to turn it off
    /// (see [`QpBuilder::control_period`]).
    pub fn next_step_check(mut self, check: Option<NextStepCheck>) -> Self {
        self.settings.next_step = check;
        self
    }

    /// Which solver answers the QP (default [`Backend::ActiveSet`]).
    pub fn backend(mut self, backend: Backend) -> Self {
        self.settings.solver.backend = backend;
        self
    }

    /// Clarabel's settings (and the backend).
    pub fn solver(mut self, solver: SolverSettings) -> Self {
        self.settings.solver = solver;
        self
    }

    /// Damping μ of the pseudo-inverse fallback (> 0; default 0.05).
    pub fn fallback_damping(mut self, mu: f64) -> Self {
        self.settings.fallback_damping = mu;
        self
    }

    /// When a run counts as stuck (see [`StuckDetection`]).
    pub fn stuck_detection(mut self, stuck: StuckDetection) -> Self {
        self.settings.stuck = stuck;
        self
    }

    /// Adds a task to the cost through the contract (see
    /// [`crate::control::contract`]): e.g. a
    /// [`crate::control::tasks::PlatformPoseTask`], a
    /// [`crate::control::tasks::PostureTask`], the decomposition's
    /// [`crate::control::tasks::PlannerTask`], or one of yours.
    pub fn add_task(mut self, task: impl QpTask + 'static) -> Self {
        self.tasks.push(Box::new(task));
        self
    }

    /// Adds a boxed task (as [`QpBuilder::add_task`]).
    pub fn add_boxed_task(mut self, task: Box<dyn QpTask>) -> Self {
        self.tasks.push(task);
        self
    }

    /// Adds a limit: its fixed number of rows `G u ≤ h` join the QP's (and
    /// its certificate); see [`crate::control::contract`].
    pub fn add_limit(mut self, limit: impl QpLimit + 'static) -> Self {
        self.limits.push(Box::new(limit));
        self
    }

    /// Adds a boxed limit (as [`QpBuilder::add_limit`]).
    pub fn add_boxed_limit(mut self, limit: Box<dyn QpLimit>) -> Self {
        self.limits.push(limit);
        self
    }

    /// How the added tasks combine with the EE task (default
    /// [`Priorities::Weighted`]).
    pub fn priorities(mut self, priorities: Priorities) -> Self {
        self.settings.priorities = priorities;
        self
    }

    /// Replaces every setting at once.
    pub fn settings(mut self, settings: QpSettings) -> Self {
        self.settings = settings;
        self
    }

    /// The settings as they stand (e.g. to inspect the defaults).
    pub fn current_settings(&self) -> &QpSettings {
        &self.settings
    }

    /// Validates everything and builds the controller and its solvers.
    pub fn build(self) -> Result<QpController> {
        if let Some(o) = &self.settings.obstacles
            && o.influence.is_nan()
        {
            return Err(Error::param(
                "controller.obstacle_dampers",
                "obstacle_rows needs obstacle_dampers (influence, stopping, gain)",
            ));
        }
        QpController::with_contract(
            self.robot,
            self.task,
            self.criteria,
            self.obstacles,
            self.settings,
            self.tasks,
            self.limits,
        )
    }
}

/// Builder of a [`DecomposedController`] (platform tracker + arm
/// compensation; unicycle platforms only).
///
/// Defaults: the position task of gain 1 1/s; the transverse-function
/// tracker with ε1 = [`DecomposedBuilder::DEFAULT_EPS1`] m, ε2 =
/// [`DecomposedBuilder::DEFAULT_EPS2`] rad and K = (1, 1, 1); the
/// [`HeadingLaw::Tangent`] heading; the preferred arm posture q_a⁰ = 0
/// (each joint's zero clamped into its limits); no centring (k_c = 0);
/// α(0) = 0; an empty world.
#[derive(Debug)]
pub struct DecomposedBuilder<'r> {
    robot: &'r MobileManipulator,
    task: Task,
    obstacles: Vec<Obstacle>,
    tracker: TrackerChoice,
    heading: HeadingLaw,
    preferred_arm: Option<Vec<f64>>,
    centring_gain: f64,
    alpha0: f64,
}

/// The platform tracker a [`DecomposedBuilder`] builds.
#[derive(Debug)]
enum TrackerChoice {
    /// ε1, ε2, K.
    Transverse(f64, f64, [f64; 3]),
    /// (k_x, k_y, k_θ).
    Feasible([f64; 3]),
    Custom(Box<dyn PlatformTracker>),
}

impl DecomposedController {
    /// A builder for this robot (see [`DecomposedBuilder`] for the defaults).
    pub fn builder(robot: &MobileManipulator) -> DecomposedBuilder<'_> {
        DecomposedBuilder {
            robot,
            task: default_task(robot),
            obstacles: Vec::new(),
            tracker: TrackerChoice::Transverse(
                DecomposedBuilder::DEFAULT_EPS1,
                DecomposedBuilder::DEFAULT_EPS2,
                [1.0; 3],
            ),
            heading: HeadingLaw::Tangent,
            preferred_arm: None,
            centring_gain: 0.0,
            alpha0: 0.0,
        }
    }
}

impl DecomposedBuilder<'_> {
    /// Default ε1 of the transverse function, m.
    pub const DEFAULT_EPS1: f64 = 0.15;
    /// Default ε2 of the transverse function, rad.
    pub const DEFAULT_EPS2: f64 = 0.3;

    /// The EE task (rows and gains; at most as many rows as arm joints).
    pub fn task(mut self, task: Task) -> Self {
        self.task = task;
        self
    }

    /// The obstacles (distances are reported; the law has no obstacle term).
    pub fn obstacles(mut self, obstacles: Vec<Obstacle>) -> Self {
        self.obstacles = obstacles;
        self
    }

    /// The transverse-function tracker with ε1 (m), ε2 (rad, in (0, π/2))
    /// and the gain K (1/s, > 0).
    pub fn transverse(mut self, eps1: f64, eps2: f64, gain: [f64; 3]) -> Self {
        self.tracker = TrackerChoice::Transverse(eps1, eps2, gain);
        self
    }

    /// The plain tracker for admissible references with gains
    /// (k_x, k_y, k_θ) (> 0).
    pub fn feasible_tracker(mut self, gain: [f64; 3]) -> Self {
        self.tracker = TrackerChoice::Feasible(gain);
        self
    }

    /// Any platform tracker.
    pub fn tracker(mut self, tracker: Box<dyn PlatformTracker>) -> Self {
        self.tracker = TrackerChoice::Custom(tracker);
        self
    }

    /// The heading law of the platform reference.
    pub fn heading(mut self, heading: HeadingLaw) -> Self {
        self.heading = heading;
        self
    }

    /// The preferred arm posture q_a⁰ (one value per arm joint).
    pub fn preferred_arm(mut self, q_a: Vec<f64>) -> Self {
        self.preferred_arm = Some(q_a);
        self
    }

    /// The null-space centring gain k_c on q_a⁰ (≥ 0, 1/s).
    pub fn centring_gain(mut self, k_c: f64) -> Self {
        self.centring_gain = k_c;
        self
    }

    /// The tracker's initial state α(0).
    pub fn alpha0(mut self, alpha0: f64) -> Self {
        self.alpha0 = alpha0;
        self
    }

    /// Validates everything and builds the controller.
    pub fn build(self) -> Result<DecomposedController> {
        let tracker: Box<dyn PlatformTracker> = match self.tracker {
            TrackerChoice::Custom(t) => t,
            TrackerChoice::Transverse(e1, e2, k) => {
                Box::new(TransverseFunctionController::new(TransverseFunction::new(e1, e2)?, k)?)
            }
            TrackerChoice::Feasible(gain) => {
                if let Some((i, k)) = gain.iter().enumerate().find(|(_, k)| !(k.is_finite() && **k > 0.0)) {
                    return Err(Error::param(
                        format!("controller.gain_k[{i}]"),
                        format!("must be positive and finite, got {k}"),
                    ));
                }
                Box::new(FeasibleTracker { gain })
            }
        };
        let preferred_arm = self.preferred_arm.unwrap_or_else(|| {
            self.robot
                .arm()
                .joints()
                .iter()
                .map(|j| 0.0f64.clamp(j.limits.min.min(j.limits.max), j.limits.max.max(j.limits.min)))
                .collect()
        });
        DecomposedController::new(
            self.robot,
            self.task,
            self.obstacles,
            DecomposedSettings {
                tracker,
                heading: self.heading,
                preferred_arm,
                centring_gain: self.centring_gain,
                alpha0: self.alpha0,
            },
        )
    }
}
