//! The QP controller's settings: the rows it is given (velocity box, wheel
//! speeds, dampers, acceleration limits), the solver, the fallback and the
//! stuck detection, with their validation.

use crate::error::{Error, Result};
use crate::model::MobileManipulator;

/// Obstacle rows k of a QP whose [`ObstacleDamper::max_rows`] is not set,
/// whatever its world holds at construction (see
/// docs/qp.md#how-many-obstacle-rows).
pub const DEFAULT_OBSTACLE_ROWS: usize = 32;

/// Most obstacle rows a QP may be given ([`ObstacleDamper::max_rows`]).
pub const MAX_OBSTACLE_ROWS: usize = 4096;

/// Rows kept for the next-step distance check's corrections
/// ([`NextStepCheck`]), after the k obstacle rows: inactive (`0 ≤ 1`) unless
/// a round fills them.
pub const PREDICTION_ROWS: usize = 8;

/// Which solver answers the QP each cycle (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Backend {
    /// The dual active-set method, with Clarabel for what it cannot certify.
    #[default]
    ActiveSet,
    /// Clarabel only, every cycle.
    Clarabel,
}

/// Solver settings (validated at construction). The tolerances and limits
/// are Clarabel's (defaults: tolerances 1e−10, 100 iterations, no time
/// limit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverSettings {
    /// Which solver answers the QP.
    pub backend: Backend,
    /// Absolute duality-gap tolerance.
    pub tol_gap_abs: f64,
    /// Relative duality-gap tolerance.
    pub tol_gap_rel: f64,
    /// Feasibility tolerance.
    pub tol_feas: f64,
    /// Iteration cap.
    pub max_iter: u32,
    /// Time limit per solve, s (`inf` = none). Clarabel 0.11 counts its
    /// one-off setup time (tens of µs) into every solve's time.
    pub time_limit: f64,
    /// Ruiz equilibration. Off by default: with data updates Clarabel keeps
    /// the scaling computed at setup, which would be stale every cycle.
    pub equilibrate: bool,
    /// Iterative refinement of the KKT solves (Clarabel default: on). Off
    /// roughly halves the solve time; the equivalence tests hold either way.
    pub iterative_refinement: bool,
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings {
            backend: Backend::ActiveSet,
            // Tighter than Clarabel's own defaults (1e−8): an interior-point
            // answer at 1e−8 breaks rows by up to ~1e−7 and misses the
            // certificate's complementarity tolerance in some cycles.
            tol_gap_abs: 1e-10,
            tol_gap_rel: 1e-10,
            tol_feas: 1e-10,
            max_iter: 100,
            time_limit: f64::INFINITY,
            equilibrate: false,
            iterative_refinement: false,
        }
    }
}

/// Box bounds on u: rows `u_i ≤ upper_i` and `−u_i ≤ −lower_i` for every
/// finite bound (docs/qp.md#velocity-box). Units of u (m/s, rad/s).
#[derive(Debug, Clone, PartialEq)]
pub struct VelocityBounds {
    /// Lower bounds (length ΔM).
    pub lower: Vec<f64>,
    /// Upper bounds (length ΔM).
    pub upper: Vec<f64>,
}

/// Wheel spin-rate limits `±W_w(β_s) η_p ≤ Φ` for every wheel (docs/qp.md#velocity-box;
/// differential drive: `±(v ± bω) ≤ rΦ`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WheelSpeedLimits {
    /// Φ, rad/s.
    pub max: f64,
}

/// Joint position limits as velocity dampers (docs/qp.md#joint-and-steering-dampers), also applied to
/// the steering angles with their limits:
/// `−q̇_j ≤ ξ_q (q_j − q_min − ρ_s)/(ρ_i − ρ_s)` when `q_j − q_min < ρ_i`, and
/// `q̇_j ≤ ξ_q (q_max − q_j − ρ_s)/(ρ_i − ρ_s)` when `q_max − q_j < ρ_i`.
#[derive(Debug, Clone, PartialEq)]
pub struct JointLimitDamper {
    /// Influence distance ρ_i (rad or m).
    pub influence: f64,
    /// Stopping distance ρ_s < ρ_i.
    pub stopping: f64,
    /// Gain ξ_q (1/s).
    pub gain: f64,
    /// Lower limits of the arm joints (length n_a; `-inf` = none).
    pub min: Vec<f64>,
    /// Upper limits of the arm joints (length n_a; `inf` = none).
    pub max: Vec<f64>,
}

/// Obstacle velocity dampers for every (robot body, obstacle) and
/// self-collision pair (docs/qp.md#obstacle-dampers):
/// `ḋ = row·η + offset ≥ −ξ (d − d_s)/(d_i − d_s)`, i.e.
/// `−row·η ≤ ξ (d − d_s)/(d_i − d_s) + offset`, active when `d < d_i`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObstacleDamper {
    /// Influence distance d_i, m.
    pub influence: f64,
    /// Stopping distance d_s < d_i, m.
    pub stopping: f64,
    /// Gain ξ, 1/s.
    pub gain: f64,
    /// Number k of obstacle rows, fixed for the controller's life (the QP's
    /// pattern never changes as obstacles come and go); `None`:
    /// [`DEFAULT_OBSTACLE_ROWS`], whatever the world holds at construction.
    /// Each cycle fills them with the k row candidates of smallest distance —
    /// the pairs' closest points and their other contact-manifold points
    /// ([`crate::collision::CollisionWorld::closest_rows`]); rows without a
    /// candidate are inactive (`0 ≤ 1`). Candidates within the influence
    /// distance left without a row are counted in
    /// [`crate::control::Diagnostics::rowless`] (and `tandem run` warns):
    /// the stopping distance is not promised for them, and the next-step
    /// check ([`NextStepCheck`]) still measures their pairs.
    pub max_rows: Option<usize>,
}

/// The next-step distance check of every command the QP answers
/// (docs/qp.md#the-next-step-distance-check). With obstacle dampers, the
/// command is integrated over one control period (zero-order hold: the
/// exact kinematic step, [`crate::model::MobileManipulator::integrate`]),
/// every pair that could lose distance in that step is evaluated exactly
/// at the predicted configuration (moving obstacles moved by their velocity
/// over the period), and each must end at or above
/// `min(d_s − tolerance, d)`, d its distance now. Where one does not, its
/// predicted witness becomes a row (linearised at the command, in one of
/// the [`PREDICTION_ROWS`]) and the QP is solved again, at most `rounds`
/// times; a command that still fails is reported as
/// [`crate::control::ControlStatus::DistanceUnproved`]. So is a command
/// from a state where a pair is already nearer than `d_s −
/// state_tolerance` (pushed in by a moving obstacle, or started there):
/// the robot does not keep its distance there, whatever the command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NextStepCheck {
    /// Control period dt, s (> 0).
    pub period: f64,
    /// Tolerance on the predicted distance, m (≥ 0; default
    /// [`NextStepCheck::DEFAULT_TOLERANCE`]).
    pub tolerance: f64,
    /// Re-solves with corrected rows before the command is reported
    /// unproved (default [`NextStepCheck::DEFAULT_ROUNDS`]).
    pub rounds: usize,
    /// A state with a pair nearer than `d_s − state_tolerance` does not keep
    /// its distance: no command from it is `solved` (m, ≥ 0; default
    /// [`NextStepCheck::DEFAULT_STATE_TOLERANCE`]).
    pub state_tolerance: f64,
}

impl NextStepCheck {
    /// 0.1 mm.
    pub const DEFAULT_TOLERANCE: f64 = 1e-4;
    /// Three re-solves.
    pub const DEFAULT_ROUNDS: usize = 3;
    /// 1 mm.
    pub const DEFAULT_STATE_TOLERANCE: f64 = 1e-3;

    /// The check for a control period (s), with the default tolerance and
    /// rounds.
    pub fn new(period: f64) -> Self {
        NextStepCheck {
            period,
            tolerance: Self::DEFAULT_TOLERANCE,
            rounds: Self::DEFAULT_ROUNDS,
            state_tolerance: Self::DEFAULT_STATE_TOLERANCE,
        }
    }
}

/// Acceleration limits relative to the previous command:
/// `|u_i − u_i,prev| ≤ a_i · period`, applied by tightening the box bounds
/// (smooths the command when damper rows switch on, and keeps a blocked QP
/// from switching a component between its bounds from one cycle to the
/// next). The robot's own limits
/// ([`crate::model::MobileManipulator::acceleration_bounds`]) apply by
/// default once a control period is set
/// ([`crate::control::QpBuilder::control_period`]).
#[derive(Debug, Clone, PartialEq)]
pub struct AccelerationLimit {
    /// a_i (length ΔM), in units of u per second (`inf`: no limit on that
    /// component).
    pub max: Vec<f64>,
    /// Control period, s.
    pub period: f64,
}

/// Settings of the QP controller.
#[derive(Debug, Clone, PartialEq)]
pub struct QpSettings {
    /// Soft task (slack δ) instead of the hard equality.
    pub soft_task: bool,
    /// λ_δ of the soft task (> 0).
    pub slack_weight: f64,
    /// Q = diag(weights) (length ΔM, > 0).
    pub weights: Vec<f64>,
    /// Box bounds on u.
    pub velocity: VelocityBounds,
    /// Wheel-speed limits (needs wheels).
    pub wheel_speed: Option<WheelSpeedLimits>,
    /// Joint (and steering) limit dampers.
    pub joint_limits: Option<JointLimitDamper>,
    /// Obstacle dampers.
    pub obstacles: Option<ObstacleDamper>,
    /// Acceleration limits.
    pub acceleration: Option<AccelerationLimit>,
    /// The next-step distance check (needs obstacle dampers to act; `None`:
    /// off, and `solved` then promises the rows, not the distance after the
    /// step).
    pub next_step: Option<NextStepCheck>,
    /// Clarabel settings.
    pub solver: SolverSettings,
    /// Damping μ of the pseudo-inverse fallback.
    pub fallback_damping: f64,
    /// When the controller reports that it is stuck.
    pub stuck: StuckDetection,
    /// How the tasks added through the contract combine with the EE task.
    pub priorities: crate::control::Priorities,
}

/// When a QP controller is **stuck**: the task error has not decreased over
/// a window of committed steps while constraints bind, so the command is
/// feasible (and may be certified) but the EE is not getting closer to its
/// target — e.g. a base trapped between two obstacles. Reported as
/// [`crate::control::Diagnostics::stuck`] on each command.
///
/// Stuck at a cycle iff, over the last `window` committed steps and the
/// current cycle: at least one inequality row binds at every one of them
/// (within 1e−6, the row tolerance) or the step fell back, the current task error
/// ‖e‖ exceeds `min_error`, and it is larger than `(1 − min_decrease)` times
/// the error at the start of the window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StuckDetection {
    /// Window length, in committed steps (≥ 1; default 100, 1 s at 100 Hz).
    pub window: usize,
    /// Relative decrease of ‖e‖ over the window below which the error is not
    /// decreasing (in [0, 1); default 0.01).
    pub min_decrease: f64,
    /// ‖e‖ at or below which the task counts as reached, never stuck (m, or
    /// m and rad for pose tasks; default 1e−3).
    pub min_error: f64,
}

impl Default for StuckDetection {
    fn default() -> Self {
        StuckDetection {
            window: 100,
            min_decrease: 0.01,
            min_error: 1e-3,
        }
    }
}

impl QpSettings {
    /// Defaults from the robot: hard task, Q = I, the robot's velocity and
    /// steering-rate limits as bounds, its wheel-speed limit when finite, no
    /// dampers, Clarabel defaults.
    pub fn for_robot(robot: &MobileManipulator) -> Self {
        let (mut lower, mut upper) = robot.eta_bounds();
        for r in &robot.platform().limits().steering_rate_max {
            lower.push(-r);
            upper.push(*r);
        }
        let w = robot.platform().limits().wheel_speed_max;
        QpSettings {
            soft_task: false,
            slack_weight: 1e6,
            weights: vec![1.0; robot.n_u()],
            velocity: VelocityBounds { lower, upper },
            wheel_speed: (w.is_finite() && !robot.platform().wheels().is_empty())
                .then_some(WheelSpeedLimits { max: w }),
            joint_limits: None,
            obstacles: None,
            acceleration: None,
            next_step: None,
            solver: SolverSettings::default(),
            fallback_damping: 0.05,
            stuck: StuckDetection::default(),
            priorities: crate::control::Priorities::Weighted,
        }
    }

    /// The robot's own arm joint limits with the given damper parameters.
    pub fn joint_damper(robot: &MobileManipulator, influence: f64, stopping: f64, gain: f64) -> JointLimitDamper {
        JointLimitDamper {
            influence,
            stopping,
            gain,
            min: robot.arm().joints().iter().map(|j| j.limits.min).collect(),
            max: robot.arm().joints().iter().map(|j| j.limits.max).collect(),
        }
    }

    pub(super) fn validate(&self, robot: &MobileManipulator) -> Result<()> {
        let nu = robot.n_u();
        let pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::param(name, format!("must be positive and finite, got {v}")))
            }
        };
        let len = |name: &str, v: &[f64], n: usize| {
            if v.len() == n {
                Ok(())
            } else {
                Err(Error::DimensionMismatch {
                    what: name.into(),
                    expected: n,
                    got: v.len(),
                })
            }
        };
        pos("controller.slack_weight", self.slack_weight)?;
        pos("controller.fallback_damping", self.fallback_damping)?;
        len("controller.weights", &self.weights, nu)?;
        for w in &self.weights {
            pos("controller.weights", *w)?;
        }
        len("controller.velocity lower bounds", &self.velocity.lower, nu)?;
        len("controller.velocity upper bounds", &self.velocity.upper, nu)?;
        for (i, (lo, hi)) in self.velocity.lower.iter().zip(&self.velocity.upper).enumerate() {
            if lo.is_nan() || hi.is_nan() || lo > hi || *lo > 0.0 || *hi < 0.0 {
                return Err(Error::param(
                    format!("controller.velocity[{i}]"),
                    format!("need lower ≤ 0 ≤ upper, got [{lo}, {hi}]"),
                ));
            }
        }
        if let Some(w) = &self.wheel_speed {
            pos("controller.wheel_speed_max", w.max)?;
        }
        if let Some(j) = &self.joint_limits {
            pos("controller.joint_limits.gain", j.gain)?;
            if !(j.stopping >= 0.0 && j.influence > j.stopping && j.influence.is_finite()) {
                return Err(Error::param(
                    "controller.joint_limits",
                    format!("need 0 ≤ stopping < influence, got {} and {}", j.stopping, j.influence),
                ));
            }
            len("controller.joint_limits.q_min", &j.min, robot.arm().dof())?;
            len("controller.joint_limits.q_max", &j.max, robot.arm().dof())?;
            for (a, (lo, hi)) in j.min.iter().zip(&j.max).enumerate() {
                if lo.is_nan() || hi.is_nan() || lo >= hi || *lo == f64::INFINITY || *hi == f64::NEG_INFINITY {
                    return Err(Error::param(
                        format!("controller.joint_limits.q_min[{a}]"),
                        format!("need q_min < q_max (±inf = none), got [{lo}, {hi}]"),
                    ));
                }
            }
        }
        if let Some(o) = &self.obstacles {
            pos("controller.obstacle_dampers.gain", o.gain)?;
            if !(o.influence > o.stopping && o.influence.is_finite() && o.stopping >= 0.0) {
                return Err(Error::param(
                    "controller.obstacle_dampers",
                    format!("need 0 ≤ stopping < influence, got {} and {}", o.stopping, o.influence),
                ));
            }
            if o.max_rows == Some(0) {
                return Err(Error::param("controller.obstacle_dampers.max_rows", "must be ≥ 1"));
            }
            if let Some(k) = o.max_rows
                && k > MAX_OBSTACLE_ROWS
            {
                return Err(Error::param(
                    "controller.obstacle_dampers.max_rows",
                    format!("must be at most {MAX_OBSTACLE_ROWS}, got {k}"),
                ));
            }
        }
        if let Some(a) = &self.acceleration {
            len("controller.acceleration_max", &a.max, nu)?;
            for v in &a.max {
                // inf: no limit on that component.
                if v.is_nan() || *v <= 0.0 {
                    return Err(Error::param(
                        "controller.acceleration_max",
                        format!("must be positive (inf = none), got {v}"),
                    ));
                }
            }
            pos("controller.acceleration period", a.period)?;
        }
        if let Some(n) = &self.next_step {
            pos("controller.next_step.period (simulation.dt)", n.period)?;
            for (name, v) in [("tolerance", n.tolerance), ("state_tolerance", n.state_tolerance)] {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(Error::param(
                        format!("controller.next_step.{name}"),
                        format!("must be ≥ 0 and finite, got {v}"),
                    ));
                }
            }
        }
        let st = &self.stuck;
        if st.window == 0 {
            return Err(Error::param("controller.stuck.window", "must be ≥ 1"));
        }
        if !(st.min_decrease.is_finite() && (0.0..1.0).contains(&st.min_decrease)) {
            return Err(Error::param(
                "controller.stuck.min_decrease",
                format!("must be in [0, 1), got {}", st.min_decrease),
            ));
        }
        if !(st.min_error.is_finite() && st.min_error >= 0.0) {
            return Err(Error::param(
                "controller.stuck.min_error",
                format!("must be ≥ 0 and finite, got {}", st.min_error),
            ));
        }
        let s = &self.solver;
        for (n, v) in [
            ("tol_gap_abs", s.tol_gap_abs),
            ("tol_gap_rel", s.tol_gap_rel),
            ("tol_feas", s.tol_feas),
        ] {
            pos(&format!("controller.solver.{n}"), v)?;
        }
        if s.max_iter == 0 {
            return Err(Error::param("controller.solver.max_iter", "must be ≥ 1"));
        }
        if s.time_limit.is_nan() || s.time_limit <= 0.0 {
            return Err(Error::param("controller.solver.time_limit", "must be > 0 (inf = none)"));
        }
        Ok(())
    }
}
