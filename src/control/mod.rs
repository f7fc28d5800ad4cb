//! Controllers: one control cycle turns the measured configuration q and a
//! [`Target`] for the end effector into a command u = (η, ζ)
//! (docs/conventions.md for the layouts).
//!
//! Every controller implements [`Controller`]. A cycle returns `Ok(&Command)`
//! whose `status` says how the command was obtained; `Err` is reserved for
//! misuse (a q of the wrong length, NaN in q or in the target). A command
//! never holds NaN.
//!
//! The obstacles are an input too: each controller owns a
//! [`CollisionWorld`] ([`Controller::world_mut`]) whose obstacles are added,
//! moved and removed between cycles through their handles.

mod builder;
pub mod contract;
mod decomposed;
pub mod limits;
mod pinv;
mod qp;
pub mod tasks;
mod tracking;
pub mod transverse;

pub use builder::{DecomposedBuilder, PinvBuilder, QpBuilder};
pub use contract::{CycleContext, Priorities, QpLimit, QpTask};
pub use qp::active_set;
pub use qp::certificate::{Certificate, primal_residual};

pub use decomposed::{DecomposedController, DecomposedSettings, HeadingLaw, PlatformPlanner};
pub use pinv::{PinvController, PinvSettings, PseudoInverse, SINGULAR_FALLBACK_MU};
pub use qp::{
    AccelerationLimit, Backend, ClarabelProblem, DEFAULT_OBSTACLE_ROWS, JointLimitDamper, MAX_OBSTACLE_ROWS,
    NextStepCheck, ObstacleDamper, PREDICTION_ROWS, QpController, QpSettings, SolvedBy, SolverSettings, StuckDetection,
    VelocityBounds, WheelSpeedLimits,
};
pub use tracking::{EXACT_DISTANCE_REACH, Tracking};

use crate::collision::CollisionWorld;
use crate::error::Result;
pub use crate::target::Target;

/// The damping used by the pseudo-inverse law when none is given (μ = 0.05).
pub fn pinv_fallback_mu() -> f64 {
    pinv::SINGULAR_FALLBACK_MU
}
use crate::model::MobileManipulator;

/// How a command was obtained.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum ControlStatus {
    /// Exact law (full-rank task Jacobian, no damping).
    Exact,
    /// Damped least squares with damping μ² (docs/global-law.md#damped-least-squares).
    Damped {
        /// The damping μ² used.
        mu2: f64,
    },
    /// The law produced a non-finite value; the command is a safe stop u = 0.
    SafeStop,
    /// QP solved: the command's KKT certificate holds (every row, the task
    /// equality of a hard task, dual feasibility, stationarity and
    /// complementarity; see [`Certificate`]), whichever solver produced it.
    Solved,
    /// Every row of the QP holds, but optimality could not be certified.
    Feasible,
    /// The QP's rows hold (the command is its minimiser, or feasible), but
    /// the next-step distance check ([`NextStepCheck`]) found a pair that
    /// ends the step below `min(d_s − tol, d)` even after its re-solves:
    /// the distance promise is not proved for this step.
    DistanceUnproved {
        /// Worst predicted shortfall below the required distance, m (> 0).
        shortfall: f64,
    },
    /// The QP could not be solved; the command comes from a fallback.
    FellBack {
        /// What produced the command.
        fallback: Fallback,
        /// Why the QP before the fallback chain failed.
        reason: QpFailure,
        /// The kinds of the primary QP's rows that the command does not
        /// satisfy (all false: every row holds).
        unmet: RowKinds,
    },
}

/// Why a QP gave no usable command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpFailure {
    /// The rows cannot all hold (a Farkas certificate of the active-set
    /// method, or Clarabel's `PrimalInfeasible`).
    Infeasible,
    /// A command was returned but did not pass its certificate (a row
    /// broken, or optimality unproved with no feasible command).
    Uncertified,
    /// The active-set method gave no answer and neither did Clarabel.
    ActiveSet(active_set::FailReason),
    /// Clarabel's status, when it was not `Solved`.
    Solver(SolverFailure),
    /// The data of the cycle are not finite.
    NonFinite,
}

impl std::fmt::Display for QpFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            QpFailure::Infeasible => write!(f, "infeasible"),
            QpFailure::Uncertified => write!(f, "uncertified"),
            QpFailure::ActiveSet(r) => write!(f, "active set: {r:?}"),
            QpFailure::Solver(s) => write!(f, "Clarabel: {s}"),
            QpFailure::NonFinite => write!(f, "non-finite data"),
        }
    }
}

/// How Clarabel ended a solve that did not give `Solved` (its
/// `SolverStatus`, without the solver's own type in tandem's API).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum SolverFailure {
    /// The rows cannot all hold.
    PrimalInfeasible,
    /// The cost is unbounded below (cannot happen with Q ≻ 0; reported if
    /// Clarabel says so).
    DualInfeasible,
    /// Solved to reduced accuracy.
    AlmostSolved,
    /// Infeasible to reduced accuracy.
    AlmostPrimalInfeasible,
    /// Unbounded to reduced accuracy.
    AlmostDualInfeasible,
    /// The iteration cap was reached.
    MaxIterations,
    /// The time limit was reached.
    MaxTime,
    /// A numerical error (e.g. a failed factorisation).
    NumericalError,
    /// The iterates stopped improving.
    InsufficientProgress,
    /// Any other status.
    Other,
}

impl std::fmt::Display for SolverFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = match self {
            SolverFailure::PrimalInfeasible => "PrimalInfeasible",
            SolverFailure::DualInfeasible => "DualInfeasible",
            SolverFailure::AlmostSolved => "AlmostSolved",
            SolverFailure::AlmostPrimalInfeasible => "AlmostPrimalInfeasible",
            SolverFailure::AlmostDualInfeasible => "AlmostDualInfeasible",
            SolverFailure::MaxIterations => "MaxIterations",
            SolverFailure::MaxTime => "MaxTime",
            SolverFailure::NumericalError => "NumericalError",
            SolverFailure::InsufficientProgress => "InsufficientProgress",
            SolverFailure::Other => "Other",
        };
        f.write_str(s)
    }
}

impl std::fmt::Display for ControlStatus {
    /// The short name of [`ControlStatus::name`]; a fallback adds why and
    /// what it does not satisfy, e.g.
    /// `fallback_box_only (infeasible; unmet: obstacles)`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ControlStatus::FellBack { reason, unmet, .. } => {
                write!(f, "{} ({reason}", self.name())?;
                if !unmet.none() {
                    write!(f, "; unmet: {}", unmet.names())?;
                }
                write!(f, ")")
            }
            ControlStatus::Damped { mu2 } => write!(f, "damped (μ² = {mu2:e})"),
            ControlStatus::DistanceUnproved { shortfall } => {
                write!(f, "{} (predicted shortfall {shortfall:.3e} m)", self.name())
            }
            other => f.write_str(other.name()),
        }
    }
}

/// Kinds of QP rows (used to say which ones a command does not satisfy).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RowKinds {
    /// Velocity bounds (the box).
    pub velocity: bool,
    /// Acceleration limits (the box tightened around the previous command).
    pub acceleration: bool,
    /// Wheel-speed limits.
    pub wheel_speed: bool,
    /// Joint and steering limit dampers.
    pub joint_limits: bool,
    /// Obstacle dampers.
    pub obstacles: bool,
    /// Rows of the limits added through the contract
    /// ([`QpBuilder::add_limit`]).
    pub user: bool,
    /// The distance the obstacle rows stand for, after the step: the
    /// next-step check ([`NextStepCheck`]) predicts a pair below
    /// `min(d_s − tol, d)`.
    pub distance: bool,
}

impl RowKinds {
    /// No kind is set.
    pub fn none(&self) -> bool {
        *self == RowKinds::default()
    }

    /// The names of the kinds that are set, joined by `+` (empty when none).
    pub fn names(&self) -> String {
        let mut v = Vec::new();
        for (set, name) in [
            (self.velocity, "velocity"),
            (self.acceleration, "acceleration"),
            (self.wheel_speed, "wheel_speed"),
            (self.joint_limits, "joint_limits"),
            (self.obstacles, "obstacles"),
            (self.user, "user"),
            (self.distance, "distance"),
        ] {
            if set {
                v.push(name);
            }
        }
        v.join("+")
    }
}

/// The fallback chain of the QP controller (in this order).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fallback {
    /// The soft-task QP (task slack δ) instead of the hard one.
    SoftTask,
    /// The soft-task QP without the acceleration limits (velocity bounds,
    /// wheel speeds and dampers kept).
    NoAccelerationLimit,
    /// The soft-task QP with the damper rows relaxed by the least uniform
    /// amount that makes them compatible with the velocity box, the
    /// acceleration limit and the wheel speeds (see the QP controller's
    /// docs).
    RelaxedDampers,
    /// The soft-task QP with the velocity box (tightened by the acceleration
    /// limit) and the wheel-speed rows only: dampers dropped.
    BoxOnly,
    /// Damped pseudo-inverse law without inequalities, scaled into the
    /// velocity bounds.
    DampedPseudoInverse,
    /// u = 0.
    SafeStop,
}

impl ControlStatus {
    /// Whether the command is a safe stop (u = 0 because no law gave a
    /// usable command): `safe_stop` or `fallback_safe_stop`.
    pub fn is_safe_stop(&self) -> bool {
        matches!(
            self,
            ControlStatus::SafeStop
                | ControlStatus::FellBack {
                    fallback: Fallback::SafeStop,
                    ..
                }
        )
    }

    /// Short name used in logs and summaries.
    pub fn name(&self) -> &'static str {
        match self {
            ControlStatus::Exact => "exact",
            ControlStatus::Damped { .. } => "damped",
            ControlStatus::SafeStop => "safe_stop",
            ControlStatus::Solved => "solved",
            ControlStatus::Feasible => "feasible_uncertified",
            ControlStatus::DistanceUnproved { .. } => "distance_unproved",
            ControlStatus::FellBack { fallback, .. } => match fallback {
                Fallback::SoftTask => "fallback_soft_task",
                Fallback::NoAccelerationLimit => "fallback_no_acceleration_limit",
                Fallback::RelaxedDampers => "fallback_relaxed_dampers",
                Fallback::BoxOnly => "fallback_box_only",
                Fallback::DampedPseudoInverse => "fallback_damped_pinv",
                Fallback::SafeStop => "fallback_safe_stop",
            },
        }
    }
}

/// Per-cycle diagnostics.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Diagnostics {
    /// ‖e‖ of the task error (mixed units for pose tasks: m and rad).
    pub error_norm: f64,
    /// Whole-system manipulability w on the task rows.
    pub manipulability: f64,
    /// Arm-only manipulability w_a on the task rows.
    pub arm_manipulability: f64,
    /// Smallest signed distance over the world's pairs (m): robot–obstacle
    /// pairs and the robot's declared self-collision pairs; `None` when there
    /// is no pair. Exact below the controller's broad-phase cutoff (at least
    /// [`EXACT_DISTANCE_REACH`]); above it, a lower bound.
    pub min_distance: Option<f64>,
    /// Value of the criterion P.
    pub criterion: f64,
    /// Decomposition approach: lateral body velocity ν_{r,y} of the platform
    /// reference (m/s; 0 iff admissible for a unicycle).
    pub reference_lateral_velocity: Option<f64>,
    /// QP: Clarabel's iterations, when the cycle called Clarabel (`None`
    /// when it did not, and for the other laws).
    pub solver_iterations: Option<u32>,
    /// QP: the certificate of the command against the QP it answers (the
    /// primary QP, or the fallback QP for `fallback_soft_task` and
    /// `fallback_box_only`); `None` for the other laws and for the
    /// fallbacks that are not QPs.
    pub certificate: Option<Certificate>,
    /// QP: the controller is stuck — the task error has stopped decreasing
    /// while constraints bind (see [`StuckDetection`]); always false for the
    /// other laws.
    pub stuck: bool,
    /// QP with the next-step check: the least predicted margin
    /// `d⁺ − min(d_s − tol, d)` over the pairs it measured (m; ≥ 0 when the
    /// distance promise is proved for the step); `None` without a check or
    /// when no pair was near enough to be measured.
    pub next_step_margin: Option<f64>,
    /// QP: re-solves the next-step check made this cycle.
    pub next_step_rounds: usize,
    /// QP: row candidates (pairs' closest points and manifold points)
    /// within the influence distance that got no obstacle row this cycle
    /// (more than [`ObstacleDamper::max_rows`] were near).
    pub rowless: usize,
}

/// The output of a control cycle.
#[derive(Debug, Clone, PartialEq)]
pub struct Command {
    /// u = (η, ζ): η = (η_p, q̇_a) (length Δm), then steering rates ζ (δ_s).
    pub u: Vec<f64>,
    /// Status of the cycle.
    pub status: ControlStatus,
    /// Diagnostics.
    pub diagnostics: Diagnostics,
    /// Time derivative of the controller's internal state (empty if none).
    pub state_rate: Vec<f64>,
    /// QP: ‖e‖ of each task added through the contract, in the order they
    /// were added (empty for the other laws).
    pub task_errors: Vec<f64>,
    n_eta: usize,
}

impl Command {
    /// A zero command for a robot.
    pub fn zeros(robot: &MobileManipulator, state_dim: usize) -> Self {
        Command {
            u: vec![0.0; robot.n_u()],
            status: ControlStatus::Exact,
            diagnostics: Diagnostics::default(),
            state_rate: vec![0.0; state_dim],
            task_errors: Vec::new(),
            n_eta: robot.n_eta(),
        }
    }

    /// η = (η_p, q̇_a).
    pub fn eta(&self) -> &[f64] {
        &self.u[..self.n_eta]
    }

    /// Steering rates ζ.
    pub fn zeta(&self) -> &[f64] {
        &self.u[self.n_eta..]
    }
}

/// A control law evaluated once per control cycle.
///
/// # Inputs
///
/// A cycle reads the measured configuration q (layout of
/// [`MobileManipulator::nq`]), the [`Target`] of the end effector and the
/// obstacles of the controller's [`CollisionWorld`] at their current poses.
/// There is no clock: a trajectory is followed by sampling it into targets
/// ([`crate::target::TargetSource`]), and moving obstacles are moved by
/// setting their poses.
///
/// # Evaluation and memory
///
/// The law is a function of (q, target, world) and of the controller's
/// *memory*: the previous step's command (acceleration limits), the
/// progress monitor, and anything else that must change once per control
/// step, never per evaluation.
///
/// * [`Controller::control`] evaluates the law with the memory of the last
///   committed step and changes no memory: it can be called any number of
///   times per step (the stages of an RK4 integration, a dry run, a what-if).
/// * [`Controller::commit`] advances the memory once per step with the
///   command that is applied over that step.
/// * [`Controller::step`] is both, for a robot loop that evaluates once per
///   cycle and applies what it gets.
///
/// The continuous internal state of a controller (the transverse function's
/// α, see [`Controller::state`]) is not memory in this sense: it is
/// integrated with q by whoever integrates the plant.
pub trait Controller {
    /// Name used in summaries (`pinv`, `qp`, `decomposed`).
    fn name(&self) -> &str;

    /// The robot model.
    fn robot(&self) -> &MobileManipulator;

    /// Evaluates the law at configuration q for the target with the memory
    /// of the last committed step; changes no memory (see the trait docs).
    fn control(&mut self, q: &[f64], target: &Target) -> Result<&Command>;

    /// Advances the memory by one control step: `u` (length
    /// [`MobileManipulator::n_u`]) is the command applied over the step that
    /// starts now. The default does nothing, right for a controller without
    /// memory.
    fn commit(&mut self, _u: &[f64]) {}

    /// One control step: [`Controller::control`] at (q, target), then
    /// [`Controller::commit`] of the command it returns.
    fn step(&mut self, q: &[f64], target: &Target) -> Result<&Command>;

    /// The collision world: the obstacles the law sees.
    fn world(&self) -> &CollisionWorld;

    /// The collision world, to add, move and remove obstacles between cycles.
    fn world_mut(&mut self) -> &mut CollisionWorld;

    /// Internal state integrated with the plant (e.g. the transverse
    /// function's α); empty by default.
    fn state(&self) -> &[f64] {
        &[]
    }

    /// Sets the internal state (length of [`Controller::state`]).
    fn set_state(&mut self, _x: &[f64]) {}
}
