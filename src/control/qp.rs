//! The tracking law recast as a QP, solved each cycle, and certified.
//!
//! Decision variable `u = (η, ζ)` (ζ: steering rates, when the platform
//! steers), with the task slack δ ∈ R^m in the soft variant:
//!
//! ```text
//!  minimise   ½ uᵀ Q u + cᵀ η + ½ λ_δ ‖δ‖²          Q = diag(weights), c = ∇_η P (criteria)
//!  subject to J̄ η + δ = b                           b = ξ̇* + W e  (hard: δ ≡ 0)
//!             G u ≤ h                               velocity bounds (tightened by the
//!                                                   acceleration limit), wheel speeds, joint
//!                                                   and steering dampers, obstacle dampers
//! ```
//!
//! Both variants are strictly convex QPs `min ½uᵀHu + fᵀu, Au = b, Gu ≤ h`:
//!
//! * **hard**: `H = Q`, `f = (c, 0)`, `A = [J̄ 0]`;
//! * **soft**, condensed: δ = b − J̄η is eliminated, `H = Q + λ_δ J̄ᵀJ̄`,
//!   `f = (c − λ_δ J̄ᵀb, 0)`, no equality rows. Its unconstrained minimiser
//!   is the closed form of T3 (weighted),
//!   `u₀ = (η₀, 0)`, `η₀ = g + Q⁻¹J̄ᵀ(J̄Q⁻¹J̄ᵀ + λ_δ⁻¹I)⁻¹(b − J̄g)`, `g = −Q⁻¹c`,
//!   and the solvers work on the step `x = u − u₀` (`f = 0`,
//!   `h − Gu₀`), so that the cost is 0 when no row binds and no
//!   `½λ_δ‖b‖²`-sized constant dilutes relative tolerances.
//!
//! # Solvers ([`SolverSettings::backend`])
//!
//! * [`Backend::ActiveSet`] (default): the dual active-set method of
//!   Goldfarb and Idnani ([`super::active_set`]), started at the
//!   unconstrained minimiser, allocation-free. Clarabel solves the cycles
//!   whose active-set answer fails its certificate or that the method could
//!   not finish (iteration cap, unconfirmed infeasibility).
//! * [`Backend::Clarabel`]: one persistent Clarabel solver per variant,
//!   every cycle (the interior-point reference). Sparsity patterns are fixed
//!   at construction: every row is always present, an inactive damper row
//!   is all (structural) zeros with `h = 1`, and each cycle overwrites the
//!   values with `update_P/A/q/b`; presolve is off and structural zeros are
//!   kept so that updates stay valid.
//!
//! # Certificate and status
//!
//! Whatever produced a command, it is checked against the KKT conditions of
//! the QP it answers, with the rows as built that cycle
//! ([`super::Certificate`]; multipliers from the active-set method or from
//! Clarabel's duals). The cycle's status:
//!
//! * `solved`: the certificate holds (every row, the task equality of the
//!   hard variant, dual feasibility, stationarity, complementarity);
//! * `feasible_uncertified`: every row holds but optimality could not be
//!   certified;
//! * otherwise a fallback, in this order, each reported as
//!   [`ControlStatus::FellBack`] with why the QP before it failed and which
//!   kinds of rows the command does not satisfy ([`RowKinds`]):
//!   1. the soft-task QP with all rows (when the primary task is hard);
//!   2. with acceleration limits: the soft-task QP without them (the
//!      position limits and obstacles come first);
//!   3. the soft-task QP with the damper rows (joint, steering, obstacle)
//!      relaxed by the least uniform amount σ (a distance per row, in the
//!      units of u) under which they can hold together with the velocity
//!      box, the acceleration limit and the wheel speeds — found by the
//!      active-set method over (u, σ) whatever the backend. A robot started
//!      inside an obstacle or beyond a joint limit is then pushed out as
//!      fast as its bounds allow;
//!   4. the soft-task QP with the velocity box (tightened by the
//!      acceleration limit) and the wheel-speed rows only: the dampers are
//!      dropped;
//!   5. the damped pseudo-inverse law without inequalities, scaled
//!      uniformly into the velocity box;
//!   6. u = 0.
//!
//! # Memory
//!
//! The only memory is the previous step's command, for the acceleration
//! limit; it advances in [`Controller::commit`] / [`Controller::step`],
//! never in [`Controller::control`].

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::{Cholesky, Const, DMatrix, Vector6};

use super::active_set::{DualActiveSet, Outcome};
use super::certificate::Certificate;
use super::tracking::{Tracking, weighted_padded_gram};
use super::{Command, ControlStatus, Controller, Fallback, QpFailure, RowKinds, SolverFailure};
use crate::collision::CollisionWorld;
use crate::collision::Obstacle;
use crate::criteria::Criterion;
use crate::error::{Error, Result};
use crate::model::MobileManipulator;
use crate::target::Target;
use crate::task::Task;

/// Tolerance on a damper row for it to count as binding in
/// [`QpController::binding_dampers`].
pub const ROW_TOLERANCE: f64 = 1e-6;

/// Obstacle rows of a QP whose world has no pair at construction and whose
/// [`ObstacleDamper::max_rows`] is not set.
pub const DEFAULT_OBSTACLE_ROWS: usize = 16;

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
/// finite bound (SPEC §7.2.1). Units of u (m/s, rad/s).
#[derive(Debug, Clone, PartialEq)]
pub struct VelocityBounds {
    /// Lower bounds (length ΔM).
    pub lower: Vec<f64>,
    /// Upper bounds (length ΔM).
    pub upper: Vec<f64>,
}

/// Wheel spin-rate limits `±W_w(β_s) η_p ≤ Φ` for every wheel (SPEC §7.2.1;
/// differential drive: `±(v ± bω) ≤ rΦ`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WheelSpeedLimits {
    /// Φ, rad/s.
    pub max: f64,
}

/// Joint position limits as velocity dampers (SPEC §7.2.2), also applied to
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
/// self-collision pair (SPEC §7.2.3):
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
    /// pattern never changes as obstacles come and go). Each cycle fills
    /// them with the k pairs of smallest distance (a pair is only left out
    /// while k closer pairs exist); rows without a pair are inactive
    /// (`0 ≤ 1`). `None`: as many rows as the world has pairs at
    /// construction, or [`DEFAULT_OBSTACLE_ROWS`] when it has none. While
    /// more than k pairs are within the influence distance, the pairs beyond
    /// the k closest have no row, and the stopping distance is not promised
    /// for them.
    pub max_rows: Option<usize>,
}

/// Acceleration limits relative to the previous command:
/// `|u_i − u_i,prev| ≤ a_i · period`, applied by tightening the box bounds
/// (smooths the command when damper rows switch on).
#[derive(Debug, Clone, PartialEq)]
pub struct AccelerationLimit {
    /// a_i (length ΔM), in units of u per second.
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
    /// Clarabel settings.
    pub solver: SolverSettings,
    /// Damping μ of the pseudo-inverse fallback.
    pub fallback_damping: f64,
    /// When the controller reports that it is stuck.
    pub stuck: StuckDetection,
}

/// When a QP controller is **stuck**: the task error has not decreased over
/// a window of committed steps while constraints bind, so the command is
/// feasible (and may be certified) but the EE is not getting closer to its
/// target — e.g. a base trapped between two obstacles. Reported as
/// [`super::Diagnostics::stuck`] on each command.
///
/// Stuck at a cycle iff, over the last `window` committed steps and the
/// current cycle: at least one inequality row binds at every one of them
/// (within [`ROW_TOLERANCE`]) or the step fell back, the current task error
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
            solver: SolverSettings::default(),
            fallback_damping: 0.05,
            stuck: StuckDetection::default(),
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

    fn validate(&self, robot: &MobileManipulator) -> Result<()> {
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
        }
        if let Some(a) = &self.acceleration {
            len("controller.acceleration_max", &a.max, nu)?;
            for v in &a.max {
                pos("controller.acceleration_max", *v)?;
            }
            pos("controller.acceleration period", a.period)?;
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

/// What one inequality row constrains.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Row {
    /// `+u_i ≤ hi` (upper) or `−u_i ≤ −lo`, tightened by the damper of
    /// configuration coordinate `k` (an arm joint, or a steering angle when
    /// the flag is set) when it is active.
    Box {
        i: usize,
        upper: bool,
        damper: Option<(usize, bool)>,
    },
    /// `±W_w η_p ≤ Φ`.
    Wheel { w: usize, upper: bool },
    /// Obstacle row `slot`: pair `slot` (one row per pair) or the slot-th
    /// closest pair.
    Obstacle { slot: usize },
}

/// One Clarabel problem with its fixed pattern (see the module docs for the
/// two forms).
struct Problem {
    /// Condensed soft form (x = u − u₀) rather than the hard form (x = u).
    soft: bool,
    /// Upper-triangular entries of P, column-major: (row, column).
    p_entries: Vec<(usize, usize)>,
    p_val: Vec<f64>,
    /// Per nonzero of A: its index in the row-major `[J̄; G]` buffer.
    dense_index: Vec<usize>,
    nzval: Vec<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
    /// u₀ the soft form's data were built with (u = offset + x); zero for
    /// the hard form.
    offset: Vec<f64>,
    solver: DefaultSolver<f64>,
}

impl std::fmt::Debug for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Problem")
            .field("soft", &self.soft)
            .field("p_nnz", &self.p_entries.len())
            .field("a_nnz", &self.dense_index.len())
            .finish()
    }
}

/// One QP in Clarabel's standard form, as solved in a cycle (built by
/// [`QpController::clarabel_problem`] for independent checks).
#[derive(Debug, Clone)]
pub struct ClarabelProblem {
    /// P (upper triangle).
    pub p: CscMatrix<f64>,
    /// q.
    pub q: Vec<f64>,
    /// A.
    pub a: CscMatrix<f64>,
    /// b.
    pub b: Vec<f64>,
    /// Cones, in row order.
    pub cones: Vec<SupportedConeT<f64>>,
    /// u = offset + x: zero for the hard form, u₀ for the condensed soft form.
    pub offset: Vec<f64>,
}

fn status_of(s: SolverStatus) -> SolverFailure {
    match s {
        SolverStatus::PrimalInfeasible => SolverFailure::PrimalInfeasible,
        SolverStatus::DualInfeasible => SolverFailure::DualInfeasible,
        SolverStatus::AlmostSolved => SolverFailure::AlmostSolved,
        SolverStatus::AlmostPrimalInfeasible => SolverFailure::AlmostPrimalInfeasible,
        SolverStatus::AlmostDualInfeasible => SolverFailure::AlmostDualInfeasible,
        SolverStatus::MaxIterations => SolverFailure::MaxIterations,
        SolverStatus::MaxTime => SolverFailure::MaxTime,
        SolverStatus::NumericalError => SolverFailure::NumericalError,
        SolverStatus::InsufficientProgress => SolverFailure::InsufficientProgress,
        SolverStatus::Unsolved | SolverStatus::Solved | SolverStatus::CallbackTerminated => SolverFailure::Other,
    }
}

/// Which solver produced the last cycle's command (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolvedBy {
    /// The unconstrained minimiser (with the task equality for the hard
    /// variant) satisfied every row: no inequality is active.
    ClosedForm,
    /// The dual active-set method.
    ActiveSet {
        /// Inequality rows active at the solution.
        active: usize,
        /// Additions and removals of rows.
        iterations: usize,
    },
    /// Clarabel.
    Clarabel,
    /// No QP: the damped pseudo-inverse or the safe stop.
    Fallback,
}

/// The QP controller (module docs) as a [`Controller`].
#[derive(Debug)]
pub struct QpController {
    tr: Tracking,
    settings: QpSettings,
    cmd: Command,
    rows: Vec<Row>,
    /// G (n_in × ΔM, row-major) and h of the last cycle.
    g: Vec<f64>,
    h: Vec<f64>,
    /// Per box row, the parts of its bound in the row's own direction
    /// (`±u_i ≤ bound`): velocity, acceleration (tightened), damper; `inf`
    /// when absent.
    box_parts: Vec<[f64; 3]>,
    /// h of the box-only fallback (the damper part dropped) and which rows
    /// it keeps.
    h_box: Vec<f64>,
    box_rows: Vec<bool>,
    /// h without the acceleration part of the box rows.
    h_free: Vec<f64>,
    /// h with the damper parts relaxed by the least uniform violation, and
    /// the problem that finds it (over (x, σ)).
    h_relaxed: Vec<f64>,
    relax: DualActiveSet,
    relax_hess: Vec<f64>,
    relax_f: Vec<f64>,
    relax_g: Vec<f64>,
    relax_h: Vec<f64>,
    /// Rows handed to Clarabel when a selection leaves rows out (those are
    /// zero with h = 1).
    g_sel: Vec<f64>,
    h_sel: Vec<f64>,
    /// `[J̄ 0; G]`, row-major (m + n_in) × ΔM: the values of both forms' A.
    a_dense: Vec<f64>,
    /// Closed-form minimiser without inequalities (see the module docs).
    u0: Vec<f64>,
    /// The QP of the current attempt, dense: H (ΔM × ΔM), f (unshifted),
    /// A = [J̄ 0] (m × ΔM, hard only), the shifted h of the soft form, and
    /// the zero linear term of the shifted form.
    hess: Vec<f64>,
    f: Vec<f64>,
    a_eq: Vec<f64>,
    h_shift: Vec<f64>,
    f_zero: Vec<f64>,
    /// Multipliers of the last attempt: equality rows (m), inequality rows.
    nu: Vec<f64>,
    lambda: Vec<f64>,
    scratch: Vec<f64>,
    active_set: DualActiveSet,
    /// Certificate of the last command against the QP it answers.
    certificate: Certificate,
    /// Clarabel was called in the last cycle, and how many times.
    clarabel_called: bool,
    clarabel_solves: u32,
    solved_by: SolvedBy,
    primary: Problem,
    soft: Option<Problem>,
    u_prev: Vec<f64>,
    wheel_rates: Vec<f64>,
    wheel_unit: Vec<f64>,
    /// Per row: the damper (not the plain bound) sets h.
    damper_tight: Vec<bool>,
    /// Pair indices, sorted by distance each cycle when rows are capped.
    pair_order: Vec<usize>,
    /// Cholesky factor of the Gram matrix of the last closed form.
    gram: Option<Cholesky<f64, Const<6>>>,
    /// A feasible but uncertified active-set answer, kept while Clarabel
    /// tries, with its certificate.
    u_alt: Vec<f64>,
    cert_alt: Certificate,
    /// Variant (soft) and rows of the last attempt.
    last_attempt: (bool, Selection),
    /// The variant whose dense QP (and u₀) this cycle has built, and whether
    /// u₀ is finite ([`QpController::prepare`]).
    prepared: Option<(bool, bool)>,
    iterations: u32,
    max_violation: f64,
    active_dampers: usize,
    binding_dampers: usize,
    /// Rows (of any kind) binding at the last command.
    binding_rows: usize,
    /// Progress memory for [`StuckDetection`]: (‖e‖, bound) of the last
    /// `window` committed steps, a ring; and the first evaluation's values
    /// since the last commit.
    progress: Vec<(f64, bool)>,
    progress_head: usize,
    progress_len: usize,
    pending: Option<(f64, bool)>,
}

impl QpController {
    /// Builds the controller and its persistent solver(s).
    pub fn new(
        robot: &MobileManipulator,
        task: Task,
        criteria: Vec<Criterion>,
        obstacles: Vec<Obstacle>,
        settings: QpSettings,
    ) -> Result<Self> {
        settings.validate(robot)?;
        let tr = Tracking::new(
            robot,
            task,
            criteria,
            obstacles,
            settings.obstacles.map(|o| o.influence),
        )?;
        let world = &tr.world;
        let (m, n_eta, n_u) = (tr.task.dim(), robot.n_eta(), robot.n_u());
        let dm = robot.platform().mobility();
        // Row layout (fixed). A joint (or steering) damper shares the box row
        // of its velocity: `±u_i ≤ min(box bound, damper bound)`.
        let mut rows = Vec::new();
        let ao = robot.arm_offset();
        let so = robot.steering_offset();
        let l = robot.platform().limits();
        for i in 0..n_u {
            for upper in [true, false] {
                let bound = if upper {
                    settings.velocity.upper[i]
                } else {
                    settings.velocity.lower[i]
                };
                let damper = settings.joint_limits.as_ref().and_then(|j| {
                    if i >= dm && i < n_eta {
                        let a = i - dm;
                        let lim = if upper { j.max[a] } else { j.min[a] };
                        lim.is_finite().then_some((ao + a, false))
                    } else if i >= n_eta {
                        let s = i - n_eta;
                        let lim = if upper { l.steering_max[s] } else { l.steering_min[s] };
                        lim.is_finite().then_some((so + s, true))
                    } else {
                        None
                    }
                });
                if bound.is_finite() || damper.is_some() {
                    rows.push(Row::Box { i, upper, damper });
                }
            }
        }
        if settings.wheel_speed.is_some() {
            for w in 0..robot.platform().wheels().len() {
                rows.push(Row::Wheel { w, upper: true });
                rows.push(Row::Wheel { w, upper: false });
            }
        }
        let n_pairs = world.reports().len();
        if let Some(o) = &settings.obstacles {
            let n = o
                .max_rows
                .unwrap_or(if n_pairs > 0 { n_pairs } else { DEFAULT_OBSTACLE_ROWS });
            rows.extend((0..n).map(|slot| Row::Obstacle { slot }));
        }
        let n_in = rows.len();
        let build = |soft: bool| -> Result<Problem> {
            // Hard: A = [J̄ 0; G] over x = u. Soft (condensed): A = G.
            let first_row = if soft { m } else { 0 };
            let n_rows = m + n_in - first_row;
            let mut colptr = vec![0usize];
            let mut rowval = Vec::new();
            let mut dense_index = Vec::new();
            for c in 0..n_u {
                for r in first_row..m + n_in {
                    let present = if r < m {
                        c < n_eta
                    } else {
                        match rows[r - m] {
                            Row::Box { i, .. } => i == c,
                            Row::Wheel { .. } => c < dm,
                            Row::Obstacle { .. } => c < n_eta,
                        }
                    };
                    if present {
                        rowval.push(r - first_row);
                        dense_index.push(r * n_u + c);
                    }
                }
                colptr.push(rowval.len());
            }
            let nnz = rowval.len();
            // Initial values: ones in the pattern (never solved as such).
            let a = CscMatrix::new(n_rows, n_u, colptr, rowval, vec![1.0; nnz]);
            // P: diagonal Q (hard), or dense upper triangle over η (soft).
            let mut p_entries = Vec::new();
            let mut p_colptr = vec![0usize];
            for c in 0..n_u {
                for r in 0..=c {
                    if r == c || (soft && c < n_eta) {
                        p_entries.push((r, c));
                    }
                }
                p_colptr.push(p_entries.len());
            }
            let p_val: Vec<f64> = p_entries
                .iter()
                .map(|&(r, c)| if r == c { settings.weights[c] } else { 0.0 })
                .collect();
            let p = CscMatrix::new(
                n_u,
                n_u,
                p_colptr,
                p_entries.iter().map(|e| e.0).collect(),
                p_val.clone(),
            );
            let q = vec![0.0; n_u];
            let b = vec![1.0; n_rows];
            let mut cones = Vec::new();
            if !soft {
                cones.push(SupportedConeT::ZeroConeT(m));
            }
            if n_in > 0 {
                cones.push(SupportedConeT::NonnegativeConeT(n_in));
            }
            let s = &settings.solver;
            let cl = DefaultSettingsBuilder::default()
                .verbose(false)
                .presolve_enable(false)
                .input_sparse_dropzeros(false)
                .equilibrate_enable(s.equilibrate)
                .tol_gap_abs(s.tol_gap_abs)
                .tol_gap_rel(s.tol_gap_rel)
                .tol_feas(s.tol_feas)
                .max_iter(s.max_iter)
                .time_limit(s.time_limit)
                .iterative_refinement_enable(s.iterative_refinement)
                .build()
                .map_err(|e| Error::SolverSetup { reason: e.to_string() })?;
            let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, cl).map_err(|e| Error::SolverSetup {
                reason: format!("Clarabel: {e}"),
            })?;
            // One solve of the placeholder data at construction: Clarabel's
            // first solve allocates its timer tables, which must not happen
            // inside a control cycle.
            solver.solve();
            Ok(Problem {
                soft,
                p_entries,
                p_val,
                dense_index,
                nzval: vec![0.0; nnz],
                q,
                b,
                offset: vec![0.0; n_u],
                solver,
            })
        };
        let primary = build(settings.soft_task)?;
        let soft = if settings.soft_task { None } else { Some(build(true)?) };
        let n_wheels = robot.platform().wheels().len();
        Ok(QpController {
            cmd: Command::zeros(robot, 0),
            g: vec![0.0; n_in * n_u],
            h: vec![0.0; n_in],
            box_parts: vec![[f64::INFINITY; 3]; n_in],
            h_box: vec![0.0; n_in],
            h_free: vec![0.0; n_in],
            h_relaxed: vec![0.0; n_in],
            relax: DualActiveSet::new(n_u + 1, 0, 2 * n_in),
            relax_hess: vec![0.0; (n_u + 1) * (n_u + 1)],
            relax_f: vec![0.0; n_u + 1],
            relax_g: vec![0.0; 2 * n_in * (n_u + 1)],
            relax_h: vec![0.0; 2 * n_in],
            box_rows: vec![false; n_in],
            g_sel: vec![0.0; n_in * n_u],
            h_sel: vec![0.0; n_in],
            a_dense: vec![0.0; (m + n_in) * n_u],
            u0: vec![0.0; n_u],
            hess: vec![0.0; n_u * n_u],
            f: vec![0.0; n_u],
            a_eq: vec![0.0; m * n_u],
            h_shift: vec![0.0; n_in],
            f_zero: vec![0.0; n_u],
            nu: vec![0.0; m],
            lambda: vec![0.0; n_in],
            scratch: vec![0.0; 3 * n_u],
            active_set: DualActiveSet::new(n_u, m, n_in),
            certificate: Certificate::default(),
            clarabel_called: false,
            clarabel_solves: 0,
            solved_by: SolvedBy::Fallback,
            rows,
            primary,
            soft,
            u_prev: vec![0.0; n_u],
            wheel_rates: vec![0.0; n_wheels],
            wheel_unit: vec![0.0; dm],
            pair_order: (0..n_pairs).collect(),
            gram: None,
            u_alt: vec![0.0; n_u],
            cert_alt: Certificate::default(),
            last_attempt: (settings.soft_task, Selection::All),
            prepared: None,
            damper_tight: vec![false; n_in],
            iterations: 0,
            max_violation: 0.0,
            active_dampers: 0,
            binding_dampers: 0,
            binding_rows: 0,
            progress: vec![(0.0, false); settings.stuck.window],
            progress_head: 0,
            progress_len: 0,
            pending: None,
            tr,
            settings,
        })
    }

    /// The tracking quantities of the last cycle (kinematics, distances,
    /// e, b, J̄, ∇_η P).
    pub fn tracking(&self) -> &Tracking {
        &self.tr
    }

    /// The command of the last cycle.
    pub fn last_command(&self) -> &Command {
        &self.cmd
    }

    /// The settings.
    pub fn settings(&self) -> &QpSettings {
        &self.settings
    }

    /// Number of inequality rows (fixed).
    pub fn n_inequalities(&self) -> usize {
        self.rows.len()
    }

    /// `(G, h)` of the last cycle: G is n_in × ΔM.
    pub fn inequalities(&self) -> (DMatrix<f64>, Vec<f64>) {
        let n_u = self.u_prev.len();
        (DMatrix::from_row_slice(self.rows.len(), n_u, &self.g), self.h.clone())
    }

    /// Clarabel iterations of the last cycle's last solve (0 when the cycle
    /// did not call Clarabel).
    pub fn iterations(&self) -> u32 {
        self.iterations
    }

    /// `max_r (G_r u − h_r)` for the last command (≤ 0 when every row holds).
    pub fn max_violation(&self) -> f64 {
        self.max_violation
    }

    /// Dampers (joint, steering, obstacle) active at the last cycle.
    pub fn active_dampers(&self) -> usize {
        self.active_dampers
    }

    /// Rows set by an active damper (tighter than the plain bound) that hold
    /// with equality (to 1e−6) at the last cycle.
    pub fn binding_dampers(&self) -> usize {
        self.binding_dampers
    }

    /// The primary problem of the last cycle in Clarabel form, for building
    /// an independent solver (tests, debugging): solving it gives
    /// `u = offset + x`. Allocates.
    pub fn clarabel_problem(&self) -> ClarabelProblem {
        let p = &self.primary;
        let n_u = self.u_prev.len();
        let first_row = if p.soft { self.tr.task.dim() } else { 0 };
        let n_rows = self.tr.task.dim() + self.rows.len() - first_row;
        let mut colptr = vec![0usize];
        let mut rowval = vec![];
        let mut k = 0;
        for c in 0..n_u {
            while k < p.dense_index.len() && (p.dense_index[k] % n_u) == c {
                rowval.push(p.dense_index[k] / n_u - first_row);
                k += 1;
            }
            colptr.push(rowval.len());
        }
        let a = CscMatrix::new(n_rows, n_u, colptr, rowval, p.nzval.clone());
        let mut p_colptr = vec![0usize];
        for c in 0..n_u {
            p_colptr.push(p_colptr[c] + p.p_entries.iter().filter(|e| e.1 == c).count());
        }
        let pm = CscMatrix::new(
            n_u,
            n_u,
            p_colptr,
            p.p_entries.iter().map(|e| e.0).collect(),
            p.p_val.clone(),
        );
        let mut cones = vec![];
        if !p.soft {
            cones.push(SupportedConeT::ZeroConeT(self.tr.task.dim()));
        }
        if !self.rows.is_empty() {
            cones.push(SupportedConeT::NonnegativeConeT(self.rows.len()));
        }
        ClarabelProblem {
            p: pm,
            q: p.q.clone(),
            a,
            b: p.b.clone(),
            cones,
            offset: p.offset.clone(),
        }
    }

    /// Whether Clarabel was called in the last cycle (false when the
    /// unconstrained check found the closed-form minimiser feasible).
    pub fn clarabel_called(&self) -> bool {
        self.clarabel_called
    }

    /// Number of Clarabel solves in the last cycle (the primary QP and any
    /// fallback QP).
    pub fn clarabel_solves(&self) -> u32 {
        self.clarabel_solves
    }

    /// Which solver produced the last cycle's command.
    pub fn solved_by(&self) -> SolvedBy {
        self.solved_by
    }

    /// The certificate of the last command against the QP it answers (see
    /// [`super::Diagnostics::certificate`]).
    pub fn certificate(&self) -> Certificate {
        self.certificate
    }

    /// Evaluates the certificate of the last command again, against the
    /// last QP attempted (its cost is the certificate's share of a cycle).
    pub fn recertify(&mut self) -> Certificate {
        let (soft, sel) = self.last_attempt;
        self.certify(soft, sel)
    }

    fn fill_inequalities(&mut self) {
        let robot = self.tr.kin.robot();
        let n_u = self.u_prev.len();
        let dm = robot.platform().mobility();
        let n_eta = robot.n_eta();
        let q = self.tr.kin.q();
        self.g.iter_mut().for_each(|v| *v = 0.0);
        self.active_dampers = 0;
        let so = robot.steering_offset();
        let ds = robot.platform().steerability();
        // The pairs in report order; when there are more than the k obstacle
        // rows, the k closest first. (`pair_order` grows only when the world
        // has more pairs than ever before.)
        let n_pairs = self.tr.world.reports().len();
        self.pair_order.clear();
        self.pair_order.extend(0..n_pairs);
        let k = self.rows.iter().filter(|r| matches!(r, Row::Obstacle { .. })).count();
        if k > 0 && k < n_pairs {
            let reports = self.tr.world.reports();
            self.pair_order
                .select_nth_unstable_by(k - 1, |a, b| reports[*a].distance.total_cmp(&reports[*b].distance));
        }
        for (r, row) in self.rows.iter().enumerate() {
            let g = &mut self.g[r * n_u..(r + 1) * n_u];
            match *row {
                Row::Box { i, upper, damper } => {
                    let (lo, hi) = (self.settings.velocity.lower[i], self.settings.velocity.upper[i]);
                    let velocity = if upper { hi } else { -lo };
                    let mut acceleration = f64::INFINITY;
                    if let Some(a) = &self.settings.acceleration {
                        let step = a.max[i] * a.period;
                        let (plo, phi) = (self.u_prev[i] - step, self.u_prev[i] + step);
                        // The previous command is inside the box unless a
                        // caller committed one outside it; the limit is then
                        // left out rather than made contradictory.
                        if plo <= hi && phi >= lo {
                            acceleration = if upper { phi } else { -plo };
                        }
                    }
                    let mut bound = velocity.min(acceleration);
                    self.box_parts[r] = [velocity, acceleration, f64::INFINITY];
                    self.h_box[r] = bound;
                    self.box_rows[r] = true;
                    self.damper_tight[r] = false;
                    if let (Some((k, steering)), Some(j)) = (damper, self.settings.joint_limits.as_ref()) {
                        let (qlo, qhi) = if steering {
                            let l = robot.platform().limits();
                            (l.steering_min[k - so], l.steering_max[k - so])
                        } else {
                            let a = k - robot.arm_offset();
                            (j.min[a], j.max[a])
                        };
                        let dist = if upper { qhi - q[k] } else { q[k] - qlo };
                        if dist < j.influence {
                            let hd = j.gain * (dist - j.stopping) / (j.influence - j.stopping);
                            self.box_parts[r][2] = hd;
                            self.active_dampers += 1;
                            if hd < bound {
                                bound = hd;
                                self.damper_tight[r] = true;
                            }
                        }
                    }
                    let [vel, _, damp] = self.box_parts[r];
                    self.h_free[r] = vel.min(damp);
                    if bound.is_finite() {
                        g[i] = if upper { 1.0 } else { -1.0 };
                        self.h[r] = bound;
                    } else {
                        self.h[r] = 1.0;
                        self.h_free[r] = 1.0;
                    }
                }
                Row::Wheel { w, upper } => {
                    let beta = &q[so..so + ds];
                    for (c, gc) in g.iter_mut().enumerate().take(dm) {
                        self.wheel_unit.iter_mut().for_each(|v| *v = 0.0);
                        self.wheel_unit[c] = 1.0;
                        robot
                            .platform()
                            .wheel_rates_into(beta, &self.wheel_unit, &mut self.wheel_rates);
                        *gc = if upper {
                            self.wheel_rates[w]
                        } else {
                            -self.wheel_rates[w]
                        };
                    }
                    self.h[r] = self.settings.wheel_speed.map_or(1.0, |l| l.max);
                    self.h_box[r] = self.h[r];
                    self.h_free[r] = self.h[r];
                    self.box_rows[r] = true;
                }
                Row::Obstacle { slot } => {
                    let o = self.settings.obstacles.expect("obstacle rows exist only with dampers");
                    self.box_rows[r] = false;
                    self.h_box[r] = f64::INFINITY;
                    let Some(&pair) = self.pair_order.get(slot) else {
                        // No pair for this row: inactive.
                        self.damper_tight[r] = false;
                        self.h[r] = 1.0;
                        self.h_free[r] = 1.0;
                        continue;
                    };
                    let rep = &self.tr.world.reports()[pair];
                    self.damper_tight[r] = rep.distance < o.influence;
                    if rep.distance < o.influence {
                        for (gc, rc) in g.iter_mut().zip(&rep.row).take(n_eta) {
                            *gc = -rc;
                        }
                        self.h[r] = o.gain * (rep.distance - o.stopping) / (o.influence - o.stopping) + rep.offset;
                        self.h_free[r] = self.h[r];
                        self.active_dampers += 1;
                    } else {
                        self.h[r] = 1.0;
                        self.h_free[r] = 1.0;
                    }
                }
            }
        }
    }

    /// `u = (η, 0)`, `η = g + Q⁻¹J̄ᵀ(J̄Q⁻¹J̄ᵀ + μ²I)⁻¹(b − J̄g)`, `g = −Q⁻¹c`:
    /// the minimiser of the QP without inequalities for the soft task
    /// (μ² = 1/λ_δ, T3), the hard task (μ = 0, T2), or the damped fallback.
    /// Written into `self.u0`; false when the Gram matrix is not positive
    /// definite or the result is not finite.
    fn closed_form(&mut self, mu2: f64) -> bool {
        let m = self.tr.task.dim();
        let n_eta = self.tr.grad.len();
        let w = &self.settings.weights;
        let jt = &self.tr.jt;
        let gram = weighted_padded_gram(jt, 0, n_eta, |c| 1.0 / w[c], mu2);
        self.gram = gram.cholesky();
        let Some(chol) = self.gram.as_ref() else {
            return false;
        };
        let g = |c: usize| -self.tr.grad[c] / w[c];
        let mut y = Vector6::zeros();
        for i in 0..m {
            let jg: f64 = (0..n_eta).map(|c| jt[(i, c)] * g(c)).sum();
            y[i] = self.tr.b[i] - jg;
        }
        chol.solve_mut(&mut y);
        for c in 0..n_eta {
            let jy: f64 = (0..m).map(|i| jt[(i, c)] * y[i]).sum();
            self.u0[c] = g(c) + jy / w[c];
        }
        self.u0[n_eta..].iter_mut().for_each(|z| *z = 0.0);
        self.u0.iter().all(|v| v.is_finite())
    }

    /// The dense QP of a variant and, for the soft task, u₀: built once per
    /// cycle and variant however many attempts use them. False when u₀ is
    /// not finite.
    fn prepare(&mut self, soft: bool) -> bool {
        if let Some((variant, ok)) = self.prepared
            && variant == soft
        {
            return ok;
        }
        self.build_dense(soft);
        let ok = !soft || self.closed_form(1.0 / self.settings.slack_weight);
        self.prepared = Some((soft, ok));
        ok
    }

    /// Fills the dense QP of a variant: H, the unshifted f and, for the
    /// hard task, A = [J̄ 0] (module docs).
    fn build_dense(&mut self, soft: bool) {
        let n_u = self.u_prev.len();
        let n_eta = self.tr.grad.len();
        let m = self.tr.task.dim();
        let jt = &self.tr.jt;
        self.hess.iter_mut().for_each(|v| *v = 0.0);
        for (c, w) in self.settings.weights.iter().enumerate() {
            self.hess[c * n_u + c] = *w;
        }
        self.f.iter_mut().for_each(|v| *v = 0.0);
        self.f[..n_eta].copy_from_slice(&self.tr.grad);
        if soft {
            let lambda = self.settings.slack_weight;
            for c in 0..n_eta {
                for d in 0..n_eta {
                    self.hess[c * n_u + d] += lambda * (0..m).map(|i| jt[(i, c)] * jt[(i, d)]).sum::<f64>();
                }
                self.f[c] -= lambda * (0..m).map(|i| jt[(i, c)] * self.tr.b[i]).sum::<f64>();
            }
        } else {
            self.a_eq.iter_mut().for_each(|v| *v = 0.0);
            for i in 0..m {
                for c in 0..n_eta {
                    self.a_eq[i * n_u + c] = jt[(i, c)];
                }
            }
        }
    }

    /// The certificate of `self.cmd.u` with the multipliers in `self.nu`
    /// and `self.lambda`, for the variant and rows of an attempt.
    fn certify(&mut self, soft: bool, sel: Selection) -> Certificate {
        let m = if soft { 0 } else { self.tr.task.dim() };
        let (h, include) = match sel {
            Selection::All => (&self.h[..], None),
            Selection::NoAcceleration => (&self.h_free[..], None),
            Selection::Relaxed => (&self.h_relaxed[..], None),
            Selection::BoxOnly => (&self.h_box[..], Some(&self.box_rows[..])),
        };
        Certificate::evaluate(
            &self.hess,
            &self.f,
            &self.a_eq[..m * self.u_prev.len()],
            &self.tr.b[..m],
            &self.g,
            h,
            include,
            &self.cmd.u,
            &self.nu[..m],
            &self.lambda,
            &mut self.scratch,
        )
    }

    /// One QP: the variant (`soft`) over the selected rows, by the backend
    /// of the settings (module docs). On success the command is in
    /// `self.cmd.u` and its certificate in `self.certificate`.
    fn attempt(&mut self, soft: bool, sel: Selection) -> Attempt {
        self.last_attempt = (soft, sel);
        if !self.prepare(soft) {
            return Attempt::Failed(QpFailure::NonFinite);
        }
        let n_u = self.u_prev.len();
        let mut failure = QpFailure::Uncertified;
        let mut feasible_fast = false;
        if self.settings.solver.backend == Backend::ActiveSet {
            let (h, include) = match sel {
                Selection::All => (&self.h[..], None),
                Selection::NoAcceleration => (&self.h_free[..], None),
                Selection::Relaxed => (&self.h_relaxed[..], None),
                Selection::BoxOnly => (&self.h_box[..], Some(&self.box_rows[..])),
            };
            let outcome = if soft {
                for (r, hs) in self.h_shift.iter_mut().enumerate() {
                    let gr = &self.g[r * n_u..(r + 1) * n_u];
                    *hs = h[r] - gr.iter().zip(&self.u0).map(|(a, b)| a * b).sum::<f64>();
                }
                self.active_set
                    .solve(&self.hess, &self.f_zero, &[], &[], &self.g, &self.h_shift, include)
            } else {
                let m = self.tr.task.dim();
                self.active_set
                    .solve(&self.hess, &self.f, &self.a_eq, &self.tr.b[..m], &self.g, h, include)
            };
            match outcome {
                Outcome::Optimal => {
                    let x = self.active_set.x();
                    for ((u, x), u0) in self.cmd.u.iter_mut().zip(x).zip(&self.u0) {
                        *u = if soft { u0 + x } else { *x };
                    }
                    self.lambda.copy_from_slice(self.active_set.lambda());
                    if !soft {
                        self.nu.copy_from_slice(self.active_set.nu());
                    }
                    self.certificate = self.certify(soft, sel);
                    if self.certificate.certified() {
                        let active = self.active_set.active_inequalities();
                        self.solved_by = if active == 0 {
                            SolvedBy::ClosedForm
                        } else {
                            SolvedBy::ActiveSet {
                                active,
                                iterations: self.active_set.iterations(),
                            }
                        };
                        return Attempt::Certified;
                    }
                    if self.certificate.feasible() {
                        feasible_fast = true;
                        self.u_alt.copy_from_slice(&self.cmd.u);
                        self.cert_alt = self.certificate;
                    }
                }
                Outcome::Infeasible => return Attempt::Failed(QpFailure::Infeasible),
                Outcome::Failed(r) => failure = QpFailure::ActiveSet(r),
            }
        }
        let status = self.solve_clarabel(soft, sel);
        let answered = self.cmd.u.iter().all(|v| v.is_finite())
            && !matches!(
                status,
                SolverStatus::PrimalInfeasible | SolverStatus::DualInfeasible | SolverStatus::Unsolved
            );
        if answered {
            let problem = if soft && !self.primary.soft {
                self.soft.as_ref().expect("a hard primary problem has a soft fallback")
            } else {
                &self.primary
            };
            let z = &problem.solver.solution.z;
            let m = if problem.soft { 0 } else { self.tr.task.dim() };
            self.nu[..m].copy_from_slice(&z[..m]);
            self.lambda.copy_from_slice(&z[m..]);
            if sel == Selection::BoxOnly {
                for (l, keep) in self.lambda.iter_mut().zip(&self.box_rows) {
                    if !keep {
                        *l = 0.0;
                    }
                }
            }
            self.certificate = self.certify(soft, sel);
            if self.certificate.certified() {
                self.solved_by = SolvedBy::Clarabel;
                return Attempt::Certified;
            }
            if self.certificate.feasible() && !feasible_fast {
                self.solved_by = SolvedBy::Clarabel;
                return Attempt::Feasible;
            }
        }
        if feasible_fast {
            self.cmd.u.copy_from_slice(&self.u_alt);
            self.certificate = self.cert_alt;
            self.solved_by = SolvedBy::ActiveSet {
                active: self.active_set.active_inequalities(),
                iterations: self.active_set.iterations(),
            };
            return Attempt::Feasible;
        }
        Attempt::Failed(match status {
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => QpFailure::Infeasible,
            SolverStatus::Solved | SolverStatus::AlmostSolved if answered => failure,
            other => QpFailure::Solver(status_of(other)),
        })
    }

    /// Writes P, A, q, b of a Clarabel problem from J̄, the selected rows
    /// of G and h, c (and u₀ for the soft form, which `self.u0` must hold),
    /// solves it and writes `u = offset + x` into the command.
    fn solve_clarabel(&mut self, soft: bool, sel: Selection) -> SolverStatus {
        let m = self.tr.task.dim();
        let n_u = self.u_prev.len();
        let n_eta = self.tr.grad.len();
        let n_in = self.rows.len();
        self.clarabel_called = true;
        self.clarabel_solves += 1;
        let (h, keep): (&[f64], Option<&[bool]>) = match sel {
            Selection::All => (&self.h, None),
            Selection::NoAcceleration => (&self.h_free, None),
            Selection::Relaxed => (&self.h_relaxed, None),
            Selection::BoxOnly => (&self.h_box, Some(&self.box_rows)),
        };
        // Rows left out, or without a finite bound, are zero with h = 1.
        for r in 0..n_in {
            let kept = keep.is_none_or(|k| k[r]) && h[r].is_finite();
            for c in 0..n_u {
                self.g_sel[r * n_u + c] = if kept { self.g[r * n_u + c] } else { 0.0 };
            }
            self.h_sel[r] = if kept { h[r] } else { 1.0 };
        }
        for i in 0..m {
            for c in 0..n_eta {
                self.a_dense[i * n_u + c] = self.tr.jt[(i, c)];
            }
        }
        self.a_dense[m * n_u..(m + n_in) * n_u].copy_from_slice(&self.g_sel);
        let problem = if soft && !self.primary.soft {
            self.soft.as_mut().expect("a hard primary problem has a soft fallback")
        } else {
            &mut self.primary
        };
        for (v, &k) in problem.nzval.iter_mut().zip(&problem.dense_index) {
            *v = self.a_dense[k];
        }
        if problem.soft {
            let lambda = self.settings.slack_weight;
            let jt = &self.tr.jt;
            for (v, &(r, c)) in problem.p_val.iter_mut().zip(&problem.p_entries) {
                let mut x = if r == c { self.settings.weights[c] } else { 0.0 };
                if c < n_eta {
                    x += lambda * (0..m).map(|i| jt[(i, r)] * jt[(i, c)]).sum::<f64>();
                }
                *v = x;
            }
            problem.offset.copy_from_slice(&self.u0);
            for (r, b) in problem.b.iter_mut().enumerate() {
                let g = &self.g_sel[r * n_u..(r + 1) * n_u];
                *b = self.h_sel[r] - g.iter().zip(&problem.offset).map(|(a, u)| a * u).sum::<f64>();
            }
        } else {
            problem.offset.iter_mut().for_each(|v| *v = 0.0);
            problem.q.iter_mut().for_each(|v| *v = 0.0);
            problem.q[..n_eta].copy_from_slice(&self.tr.grad);
            problem.b[..m].copy_from_slice(&self.tr.b);
            problem.b[m..].copy_from_slice(&self.h_sel);
        }
        let finite = problem
            .p_val
            .iter()
            .chain(&problem.nzval)
            .chain(&problem.q)
            .chain(&problem.b)
            .all(|v| v.is_finite());
        let ok = finite
            && (!problem.soft || problem.solver.update_P(&problem.p_val).is_ok())
            && problem.solver.update_A(&problem.nzval).is_ok()
            && problem.solver.update_q(&problem.q).is_ok()
            && problem.solver.update_b(&problem.b).is_ok();
        if !ok {
            self.cmd.u.iter_mut().for_each(|v| *v = f64::NAN);
            return SolverStatus::Unsolved;
        }
        problem.solver.solve();
        let status = problem.solver.solution.status;
        let x = &problem.solver.solution.x[..n_u];
        for ((u, x), u0) in self.cmd.u.iter_mut().zip(x).zip(&problem.offset) {
            *u = u0 + x;
        }
        self.iterations = problem.solver.solution.iterations;
        status
    }

    /// The soft QP with the damper rows (joint, steering and obstacle
    /// dampers, each normalised) relaxed by the least uniform amount σ under
    /// which they can hold with the velocity box, the acceleration limit and
    /// the wheel speeds kept exact: one active-set solve of
    /// `min ½σ² + ½ε xᵀHx` over (x, σ), x = u − u₀, ε = 1e−6/(1 + max H_ii)
    /// (σ is minimised first, the task second). Its x-part is the minimiser
    /// of the soft QP whose damper rows are relaxed by that σ, with the
    /// multipliers λ = μ/ε of the (x, σ) problem's rows: the command is
    /// certified against those relaxed rows (`self.h_relaxed`).
    fn relax_dampers(&mut self) -> Attempt {
        self.last_attempt = (true, Selection::Relaxed);
        let failed = Attempt::Failed(QpFailure::Infeasible);
        if !self.prepare(true) {
            return Attempt::Failed(QpFailure::NonFinite);
        }
        let n_u = self.u_prev.len();
        let n1 = n_u + 1;
        let n_in = self.rows.len();
        let scale = self.hess.iter().step_by(n_u + 1).fold(0.0_f64, |m, v| m.max(v.abs()));
        let eps = 1e-6 / (1.0 + scale);
        self.relax_hess.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..n_u {
            for j in 0..n_u {
                self.relax_hess[i * n1 + j] = eps * self.hess[i * n_u + j];
            }
        }
        self.relax_hess[n_u * n1 + n_u] = 1.0;
        self.relax_f.iter_mut().for_each(|v| *v = 0.0);
        self.relax_g.iter_mut().for_each(|v| *v = 0.0);
        // Rows 0..n_in: the exact parts (box: velocity and acceleration;
        // wheels); rows n_in..2n_in: the damper parts, with −σ‖G_r‖.
        for (r, row) in self.rows.iter().enumerate() {
            let gr = &self.g[r * n_u..(r + 1) * n_u];
            let gu0: f64 = gr.iter().zip(&self.u0).map(|(a, b)| a * b).sum();
            let norm = gr.iter().map(|v| v * v).sum::<f64>().sqrt();
            let (exact, damper) = match row {
                Row::Box { .. } => (self.h_box[r], self.box_parts[r][2]),
                Row::Wheel { .. } => (self.h[r], f64::INFINITY),
                Row::Obstacle { .. } if norm > 0.0 => (f64::INFINITY, self.h[r]),
                Row::Obstacle { .. } => (f64::INFINITY, f64::INFINITY),
            };
            let (a, b) = (r, n_in + r);
            if exact.is_finite() && norm > 0.0 {
                self.relax_g[a * n1..a * n1 + n_u].copy_from_slice(gr);
                self.relax_h[a] = exact - gu0;
            } else {
                self.relax_h[a] = 1.0;
            }
            if damper.is_finite() && norm > 0.0 {
                self.relax_g[b * n1..b * n1 + n_u].copy_from_slice(gr);
                self.relax_g[b * n1 + n_u] = -norm;
                self.relax_h[b] = damper - gu0;
            } else {
                self.relax_h[b] = 1.0;
            }
        }
        let outcome = self.relax.solve(
            &self.relax_hess,
            &self.relax_f,
            &[],
            &[],
            &self.relax_g,
            &self.relax_h,
            None,
        );
        if outcome != Outcome::Optimal {
            return failed;
        }
        let sigma = self.relax.x()[n_u].max(0.0);
        if !sigma.is_finite() {
            return failed;
        }
        for (r, row) in self.rows.iter().enumerate() {
            let gr = &self.g[r * n_u..(r + 1) * n_u];
            let norm = gr.iter().map(|v| v * v).sum::<f64>().sqrt();
            self.h_relaxed[r] = match row {
                Row::Box { .. } => {
                    let [vel, acc, damp] = self.box_parts[r];
                    let h = vel.min(acc).min(damp + sigma);
                    if h.is_finite() { h } else { 1.0 }
                }
                Row::Wheel { .. } => self.h[r],
                Row::Obstacle { .. } if norm > 0.0 => self.h[r] + sigma * norm,
                // A zero row (no motion changes this distance, e.g. a normal
                // the platform cannot move along) cannot be relaxed by σ:
                // it is left out, and reported unmet if it does not hold.
                Row::Obstacle { .. } => self.h[r].max(1.0),
            };
        }
        // The command and the multipliers of the relaxed rows: a box row's
        // exact and damper parts share its G row, so their multipliers add.
        let x = self.relax.x();
        for ((u, x), u0) in self.cmd.u.iter_mut().zip(x).zip(&self.u0) {
            *u = u0 + x;
        }
        let mu = self.relax.lambda();
        for r in 0..n_in {
            self.lambda[r] = (mu[r] + mu[n_in + r]) / eps;
        }
        self.certificate = self.certify(true, Selection::Relaxed);
        self.solved_by = SolvedBy::ActiveSet {
            active: self.relax.active_inequalities(),
            iterations: self.relax.iterations(),
        };
        if self.certificate.certified() {
            Attempt::Certified
        } else if self.certificate.feasible() {
            Attempt::Feasible
        } else {
            Attempt::Failed(QpFailure::Uncertified)
        }
    }

    /// The kinds of rows (with the parts of each box bound, and the
    /// acceleration limit) that the command does not satisfy, to
    /// [`Certificate::PRIMAL_TOLERANCE`] on normalised rows.
    fn unmet(&self) -> RowKinds {
        let n_u = self.u_prev.len();
        let tol = Certificate::PRIMAL_TOLERANCE;
        let u = &self.cmd.u;
        let mut k = RowKinds::default();
        // Written so that NaN counts as broken.
        let holds = |lhs: f64, rhs: f64| lhs <= rhs;
        for (r, row) in self.rows.iter().enumerate() {
            let gr = &self.g[r * n_u..(r + 1) * n_u];
            let norm = gr.iter().map(|v| v * v).sum::<f64>().sqrt();
            let v: f64 = gr.iter().zip(u).map(|(a, b)| a * b).sum();
            match *row {
                Row::Box { i, upper, .. } => {
                    let s = if upper { u[i] } else { -u[i] };
                    let [vel, acc, damp] = self.box_parts[r];
                    k.velocity |= !holds(s, vel + tol);
                    k.acceleration |= !holds(s, acc + tol);
                    k.joint_limits |= !holds(s, damp + tol);
                }
                Row::Wheel { .. } => k.wheel_speed |= !holds(v - self.h[r], tol * norm),
                Row::Obstacle { .. } => {
                    let bad = if norm == 0.0 {
                        self.h[r] < 0.0
                    } else {
                        !holds(v - self.h[r], tol * norm)
                    };
                    k.obstacles |= bad;
                }
            }
        }
        k
    }

    /// `max_r (G_r u − h_r)` for the current command, and the binding count.
    fn check_rows(&mut self) -> f64 {
        let n_u = self.u_prev.len();
        let mut worst = f64::NEG_INFINITY;
        self.binding_dampers = 0;
        self.binding_rows = 0;
        for (r, row) in self.rows.iter().enumerate() {
            let g = &self.g[r * n_u..(r + 1) * n_u];
            let lhs: f64 = g.iter().zip(&self.cmd.u).map(|(a, b)| a * b).sum();
            let viol = lhs - self.h[r];
            worst = worst.max(viol);
            if g.iter().any(|v| *v != 0.0) && viol >= -ROW_TOLERANCE {
                self.binding_rows += 1;
            }
            let damper = matches!(row, Row::Box { .. } | Row::Obstacle { .. }) && self.damper_tight[r];
            if damper && g.iter().any(|v| *v != 0.0) && viol.abs() <= ROW_TOLERANCE {
                self.binding_dampers += 1;
            }
        }
        if self.rows.is_empty() { 0.0 } else { worst }
    }

    /// Damped pseudo-inverse without inequalities,
    /// `η = g + Q⁻¹J̄ᵀ(J̄Q⁻¹J̄ᵀ + μ²I)⁻¹(b − J̄g)`, `g = −Q⁻¹c`, scaled
    /// uniformly into the velocity box; ζ = 0. NaN when it does not exist.
    fn damped_fallback(&mut self) {
        // This closed form overwrites u₀ and the Gram factor.
        self.prepared = None;
        if !self.closed_form(self.settings.fallback_damping.powi(2)) {
            self.cmd.u.iter_mut().for_each(|v| *v = f64::NAN);
            return;
        }
        self.cmd.u.copy_from_slice(&self.u0);
        let mut scale: f64 = 1.0;
        for (i, u) in self.cmd.u.iter().enumerate() {
            let (lo, hi) = (self.settings.velocity.lower[i], self.settings.velocity.upper[i]);
            if *u > hi && *u > 0.0 {
                scale = scale.min(hi / u);
            } else if *u < lo && *u < 0.0 {
                scale = scale.min(lo / u);
            }
        }
        self.cmd.u.iter_mut().for_each(|v| *v *= scale.max(0.0));
    }

    fn cycle(&mut self, q: &[f64], target: &Target) -> Result<()> {
        let p = self.tr.evaluate(q, target)?;
        self.fill_inequalities();
        self.clarabel_called = false;
        self.clarabel_solves = 0;
        self.prepared = None;
        self.iterations = 0;
        let soft = self.settings.soft_task;
        let mut certified = true;
        let status = match self.attempt(soft, Selection::All) {
            Attempt::Certified => ControlStatus::Solved,
            Attempt::Feasible => ControlStatus::Feasible,
            Attempt::Failed(reason) => {
                let fallback = if !soft && self.attempt(true, Selection::All).answered() {
                    Fallback::SoftTask
                } else if self.settings.acceleration.is_some()
                    && self.attempt(true, Selection::NoAcceleration).answered()
                {
                    Fallback::NoAccelerationLimit
                } else if self.relax_dampers().answered() {
                    Fallback::RelaxedDampers
                } else if self.attempt(true, Selection::BoxOnly).answered() {
                    Fallback::BoxOnly
                } else {
                    certified = false;
                    self.solved_by = SolvedBy::Fallback;
                    self.damped_fallback();
                    if self.cmd.u.iter().all(|v| v.is_finite()) {
                        Fallback::DampedPseudoInverse
                    } else {
                        self.cmd.u.iter_mut().for_each(|v| *v = 0.0);
                        Fallback::SafeStop
                    }
                };
                ControlStatus::FellBack {
                    fallback,
                    reason,
                    unmet: self.unmet(),
                }
            }
        };
        self.max_violation = self.check_rows();
        let bound = self.binding_rows > 0 || matches!(status, ControlStatus::FellBack { .. });
        self.cmd.status = status;
        self.cmd.diagnostics = self.tr.diagnostics(p);
        let error = self.cmd.diagnostics.error_norm;
        self.cmd.diagnostics.stuck = self.stuck(error, bound);
        self.pending.get_or_insert((error, bound));
        self.cmd.diagnostics.solver_iterations = self.clarabel_called.then_some(self.iterations);
        self.cmd.diagnostics.certificate = certified.then_some(self.certificate);
        Ok(())
    }
}

impl QpController {
    /// [`StuckDetection`] at the current cycle (error ‖e‖, rows bound).
    fn stuck(&self, error: f64, bound: bool) -> bool {
        let st = &self.settings.stuck;
        if self.progress_len < st.window || !bound || error <= st.min_error {
            return false;
        }
        // The oldest entry is at the head of a full ring.
        let (e_old, _) = self.progress[self.progress_head];
        self.progress.iter().all(|(_, b)| *b) && error > (1.0 - st.min_decrease) * e_old
    }

    /// Advances the progress memory with the step's first evaluation.
    fn record_progress(&mut self) {
        if let Some(entry) = self.pending.take() {
            let w = self.progress.len();
            self.progress[self.progress_head] = entry;
            self.progress_head = (self.progress_head + 1) % w;
            self.progress_len = (self.progress_len + 1).min(w);
        }
    }
}

/// Which rows an attempt keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Selection {
    /// Every row.
    All,
    /// Every row, the box rows without their acceleration part.
    NoAcceleration,
    /// Every row, the damper parts relaxed ([`QpController::relax_dampers`]).
    Relaxed,
    /// Box (velocity and acceleration parts) and wheel-speed rows.
    BoxOnly,
}

/// The result of one QP attempt.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Attempt {
    /// Certified minimiser.
    Certified,
    /// Every row holds; optimality not certified.
    Feasible,
    /// No command that satisfies the rows.
    Failed(QpFailure),
}

impl Attempt {
    fn answered(self) -> bool {
        matches!(self, Attempt::Certified | Attempt::Feasible)
    }
}

impl Controller for QpController {
    fn name(&self) -> &str {
        "qp"
    }

    fn robot(&self) -> &MobileManipulator {
        self.tr.kin.robot()
    }

    fn control(&mut self, q: &[f64], target: &Target) -> Result<&Command> {
        self.cycle(q, target)?;
        Ok(&self.cmd)
    }

    fn commit(&mut self, u: &[f64]) {
        if u.len() == self.u_prev.len() {
            self.u_prev.copy_from_slice(u);
        }
        self.record_progress();
    }

    fn step(&mut self, q: &[f64], target: &Target) -> Result<&Command> {
        self.cycle(q, target)?;
        self.u_prev.copy_from_slice(&self.cmd.u);
        self.record_progress();
        Ok(&self.cmd)
    }

    fn world(&self) -> &CollisionWorld {
        &self.tr.world
    }

    fn world_mut(&mut self) -> &mut CollisionWorld {
        &mut self.tr.world
    }
}
