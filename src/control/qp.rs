//! The tracking law recast as a QP, solved each cycle by one persistent
//! Clarabel solver (SPEC §7).
//!
//! Decision variable `u = (η, ζ)` (ζ: steering rates, when the platform
//! steers), with the task slack δ ∈ R^m in the soft variant:
//!
//! ```text
//!  minimise   ½ uᵀ Q u + cᵀ η + ½ λ_δ ‖δ‖²          Q = diag(weights), c = ∇_η P (criteria)
//!  subject to J̄ η + δ = b                           b = ξ̇* + W e  (hard: δ ≡ 0)
//!             G u ≤ h                               velocity bounds, wheel speeds, joint and
//!                                                   steering dampers, obstacle dampers
//! ```
//!
//! Clarabel forms (`min ½xᵀPx + qᵀx, Ax + s = b, s ∈ K`):
//!
//! * **hard**: `x = u`, `P = Q` (diagonal), `q = (c, 0)`, `A = [J̄ 0; G]`,
//!   `b = (b, h)`, cones `[Zero(m), Nonnegative(n_in)]` (SPEC §7.4 without δ).
//! * **soft**, condensed: δ = b − J̄η is eliminated, which turns the cost into
//!   `½ uᵀ(Q + λ_δ J̄ᵀJ̄)u + (c − λ_δ J̄ᵀb)ᵀη + const`. Its unconstrained
//!   minimiser is the closed form of T3 (weighted),
//!   `u₀ = (η₀, 0)`, `η₀ = g + Q⁻¹J̄ᵀ(J̄Q⁻¹J̄ᵀ + λ_δ⁻¹I)⁻¹(b − J̄g)`, `g = −Q⁻¹c`,
//!   and Clarabel solves for the step `x = u − u₀`: `P = Q + λ_δ J̄ᵀJ̄` (upper
//!   triangle, dense over η), `q = 0`, `A = G`, `b = h − G u₀`, cones
//!   `[Nonnegative(n_in)]`. This is the QP of SPEC §7.4 with δ substituted:
//!   the same minimiser, m fewer variables and m fewer equality rows, and a
//!   cost that is 0 when no inequality binds, so that Clarabel's relative gap
//!   test is not diluted by the constant `½λ_δ‖b − J̄η₀‖²`-sized offset the
//!   unshifted condensed cost would carry.
//!
//! The sparsity patterns are fixed at construction: every inequality row is
//! always present; an inactive damper row is all (structural) zeros with
//! `h = 1`. Each cycle overwrites the values with `update_P/A/q/b` and
//! solves; presolve is off and structural zeros are kept so that updates stay
//! valid.
//!
//! Unconstrained check (on by default, [`SolverSettings::unconstrained_check`]):
//! before calling Clarabel the closed-form minimiser without inequalities
//! (T2 for the hard task, T3 for the soft one) is evaluated; when it satisfies
//! every inequality row it is the QP's solution (the KKT conditions hold with
//! zero multipliers) and Clarabel is not called that cycle
//! ([`QpController::iterations`] is then 0).
//!
//! Working-set check (with the unconstrained check, up to
//! [`SolverSettings::working_set_guesses`] candidates): when the closed form
//! violates a row, the rows that were active in the previous cycle's solution
//! (or, without any, the rows the closed form violates) are held as
//! equalities and the equality-constrained minimiser is computed in closed
//! form, `(G_W K G_Wᵀ)λ = G_W u₀ − h_W`, `u = u₀ − K G_Wᵀλ`, with
//! `K = Q⁻¹ − Q⁻¹J̄ᵀ(J̄Q⁻¹J̄ᵀ + μ²I)⁻¹J̄Q⁻¹` (μ² = 0 hard, 1/λ_δ soft). If
//! λ ≥ 0 and every row holds (to 1e−9 relative), the KKT conditions hold and,
//! H being positive definite, u is the QP's unique minimiser: Clarabel is not
//! called. Otherwise the working set is corrected as in a primal active-set
//! method (drop the most negative multiplier, else add the most violated
//! row) and the next candidate is tried; when none is accepted, Clarabel
//! solves the QP. In a control loop the active set rarely changes from one
//! cycle to the next, so the first candidate is usually the solution: an
//! interior-point solver such as Clarabel cannot be warm-started, this check
//! is the warm start. [`QpController::solved_by`] says which path produced
//! the command.
//!
//! Status and fallback: `Solved`; `AlmostSolved` when the returned u satisfies
//! every row to 1e−6; otherwise the soft-task QP (when the primary one is
//! hard), then the damped pseudo-inverse law without inequalities scaled into
//! the velocity bounds, then u = 0 — each reported as
//! [`ControlStatus::FellBack`] with the failed Clarabel status.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::{Cholesky, Const, DMatrix, Vector6};

use super::tracking::{Tracking, weighted_padded_gram};
use super::{Command, ControlStatus, Controller, Fallback};
use crate::collision::Obstacle;
use crate::criteria::Criterion;
use crate::error::{Error, Result};
use crate::model::MobileManipulator;
use crate::task::Task;
use crate::trajectory::Reference;

mod working_set;
use working_set::WorkingSet;

/// Tolerance on an inequality row for a solution to count as feasible.
pub const ROW_TOLERANCE: f64 = 1e-6;

/// Clarabel settings exposed by tandem (validated at construction).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverSettings {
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
    /// Skip Clarabel in cycles where the closed-form minimiser without
    /// inequalities already satisfies every inequality row (it is then the
    /// exact QP solution; see the module docs). Default on; off forces a
    /// Clarabel solve every cycle.
    pub unconstrained_check: bool,
    /// With the unconstrained check on: the number of working-set candidates
    /// tried before calling Clarabel when the closed-form minimiser violates
    /// a row (see the module docs). Each is accepted only when it satisfies
    /// the QP's KKT conditions. Default 20; 0 calls Clarabel whenever the
    /// closed form is infeasible.
    pub working_set_guesses: u32,
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings {
            tol_gap_abs: 1e-8,
            tol_gap_rel: 1e-8,
            tol_feas: 1e-8,
            max_iter: 100,
            time_limit: f64::INFINITY,
            equilibrate: false,
            iterative_refinement: false,
            unconstrained_check: true,
            working_set_guesses: 20,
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
    /// Number of obstacle rows. `None`: one row per pair. `Some(k)`: k rows,
    /// filled each cycle with the k pairs of smallest distance (a pair is
    /// only left out while k closer pairs exist). Fewer rows make the KKT
    /// system smaller: Clarabel's solve time grows with the row count.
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
        }
        if let Some(o) = &self.obstacles {
            pos("controller.obstacle_dampers.gain", o.gain)?;
            if !(o.influence > o.stopping && o.influence.is_finite() && o.stopping.is_finite()) {
                return Err(Error::param(
                    "controller.obstacle_dampers",
                    format!("need stopping < influence, got {} and {}", o.stopping, o.influence),
                ));
            }
        }
        if let Some(a) = &self.acceleration {
            len("controller.acceleration_max", &a.max, nu)?;
            for v in &a.max {
                pos("controller.acceleration_max", *v)?;
            }
            pos("controller.acceleration period", a.period)?;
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

fn status_name(s: SolverStatus) -> &'static str {
    match s {
        SolverStatus::Unsolved => "Unsolved",
        SolverStatus::Solved => "Solved",
        SolverStatus::PrimalInfeasible => "PrimalInfeasible",
        SolverStatus::DualInfeasible => "DualInfeasible",
        SolverStatus::AlmostSolved => "AlmostSolved",
        SolverStatus::AlmostPrimalInfeasible => "AlmostPrimalInfeasible",
        SolverStatus::AlmostDualInfeasible => "AlmostDualInfeasible",
        SolverStatus::MaxIterations => "MaxIterations",
        SolverStatus::MaxTime => "MaxTime",
        SolverStatus::NumericalError => "NumericalError",
        SolverStatus::InsufficientProgress => "InsufficientProgress",
        SolverStatus::CallbackTerminated => "CallbackTerminated",
    }
}

/// What produced the last cycle's command (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolvedBy {
    /// The closed-form minimiser without inequalities satisfied every row.
    ClosedForm,
    /// A working-set candidate satisfied the KKT conditions; `rows` rows
    /// held with equality.
    WorkingSet {
        /// Size of the working set.
        rows: usize,
    },
    /// Clarabel was called (and, when the status is a fallback, the chain
    /// of fallbacks after it).
    Clarabel,
}

/// The QP controller of SPEC §7 as a [`Controller`].
#[derive(Debug)]
pub struct QpController {
    tr: Tracking,
    settings: QpSettings,
    cmd: Command,
    rows: Vec<Row>,
    /// G (n_in × ΔM, row-major) and h of the last cycle.
    g: Vec<f64>,
    h: Vec<f64>,
    /// `[J̄ 0; G]`, row-major (m + n_in) × ΔM: the values of both forms' A.
    a_dense: Vec<f64>,
    /// Closed-form minimiser without inequalities (see the module docs).
    u0: Vec<f64>,
    /// Clarabel was called in the last cycle.
    clarabel_called: bool,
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
    /// Index of the first obstacle row (they come last).
    first_obstacle_row: usize,
    /// Cholesky factor of the Gram matrix of the last closed form.
    gram: Option<Cholesky<f64, Const<6>>>,
    working_set: WorkingSet,
    iterations: u32,
    max_violation: f64,
    active_dampers: usize,
    binding_dampers: usize,
}

impl QpController {
    /// Builds the controller and its persistent solver(s).
    pub fn new(
        robot: &MobileManipulator,
        task: Task,
        reference: Reference,
        criteria: Vec<Criterion>,
        obstacles: Vec<Obstacle>,
        settings: QpSettings,
    ) -> Result<Self> {
        settings.validate(robot)?;
        let tr = Tracking::new(
            robot,
            task,
            reference,
            criteria,
            obstacles,
            settings.obstacles.map(|o| o.influence),
        )?;
        let world = tr.world.as_ref();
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
        let n_pairs = world.as_ref().map_or(0, |w| w.reports().len());
        let first_obstacle_row = rows.len();
        if let Some(o) = &settings.obstacles {
            let n = o.max_rows.map_or(n_pairs, |k| k.min(n_pairs));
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
                .map_err(|e| Error::param("controller.solver", e.to_string()))?;
            let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, cl)
                .map_err(|e| Error::param("controller.solver", format!("Clarabel setup failed: {e}")))?;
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
            a_dense: vec![0.0; (m + n_in) * n_u],
            u0: vec![0.0; n_u],
            clarabel_called: false,
            solved_by: SolvedBy::Clarabel,
            rows,
            primary,
            soft,
            u_prev: vec![0.0; n_u],
            wheel_rates: vec![0.0; n_wheels],
            wheel_unit: vec![0.0; dm],
            pair_order: (0..n_pairs).collect(),
            first_obstacle_row,
            gram: None,
            working_set: WorkingSet::new(n_u, n_in, first_obstacle_row + n_pairs),
            damper_tight: vec![false; n_in],
            iterations: 0,
            max_violation: 0.0,
            active_dampers: 0,
            binding_dampers: 0,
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

    /// What produced the last cycle's command.
    pub fn solved_by(&self) -> SolvedBy {
        self.solved_by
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
        if let (Some(o), Some(w)) = (&self.settings.obstacles, self.tr.world.as_ref())
            && let Some(k) = o.max_rows
            && k > 0
            && k < self.pair_order.len()
        {
            let reports = w.reports();
            self.pair_order
                .select_nth_unstable_by(k - 1, |a, b| reports[*a].distance.total_cmp(&reports[*b].distance));
        }
        for (r, row) in self.rows.iter().enumerate() {
            let g = &mut self.g[r * n_u..(r + 1) * n_u];
            match *row {
                Row::Box { i, upper, damper } => {
                    let (mut lo, mut hi) = (self.settings.velocity.lower[i], self.settings.velocity.upper[i]);
                    if let Some(a) = &self.settings.acceleration {
                        let step = a.max[i] * a.period;
                        let (plo, phi) = (self.u_prev[i] - step, self.u_prev[i] + step);
                        if plo <= hi && phi >= lo {
                            lo = lo.max(plo);
                            hi = hi.min(phi);
                        }
                    }
                    let mut bound = if upper { hi } else { -lo };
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
                            self.active_dampers += 1;
                            if hd < bound {
                                bound = hd;
                                self.damper_tight[r] = true;
                            }
                        }
                    }
                    if bound.is_finite() {
                        g[i] = if upper { 1.0 } else { -1.0 };
                        self.h[r] = bound;
                    } else {
                        self.h[r] = 1.0;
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
                }
                Row::Obstacle { slot } => {
                    let o = self.settings.obstacles.expect("obstacle rows exist only with dampers");
                    let pair = if o.max_rows.is_some() {
                        self.pair_order[slot]
                    } else {
                        slot
                    };
                    let rep = &self.tr.world.as_ref().expect("obstacle rows need a world").reports()[pair];
                    self.damper_tight[r] = rep.distance < o.influence;
                    if rep.distance < o.influence {
                        for (gc, rc) in g.iter_mut().zip(&rep.row).take(n_eta) {
                            *gc = -rc;
                        }
                        self.h[r] = o.gain * (rep.distance - o.stopping) / (o.influence - o.stopping) + rep.offset;
                        self.active_dampers += 1;
                    } else {
                        self.h[r] = 1.0;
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

    /// The closed-form minimiser without inequalities of the hard (T2) or
    /// soft (T3) task into `self.u0`; false when it does not exist (hard task
    /// with a rank-deficient J̄: the Gram matrix is singular or the task
    /// equation is not met to 1e−9 relative).
    fn unconstrained(&mut self, soft: bool) -> bool {
        if soft {
            return self.closed_form(1.0 / self.settings.slack_weight);
        }
        if !self.closed_form(0.0) {
            return false;
        }
        let n_eta = self.tr.grad.len();
        let scale = 1.0 + self.tr.b.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        (0..self.tr.task.dim()).all(|i| {
            let r: f64 = (0..n_eta).map(|c| self.tr.jt[(i, c)] * self.u0[c]).sum::<f64>() - self.tr.b[i];
            r.abs() <= 1e-9 * scale
        })
    }

    /// `max_r (G_r u − h_r)` (−∞ without rows).
    fn row_violation(&self, u: &[f64]) -> f64 {
        let n_u = u.len();
        (0..self.rows.len())
            .map(|r| working_set::violation(&self.g[r * n_u..(r + 1) * n_u], self.h[r], u))
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// Writes P, A, q, b of a problem from J̄, G, h, c (and u₀ for the soft
    /// form, which `self.u0` must hold) and solves it.
    fn solve(&mut self, soft: bool) -> SolverStatus {
        let m = self.tr.task.dim();
        let n_u = self.u_prev.len();
        let n_eta = self.tr.grad.len();
        let n_in = self.rows.len();
        self.clarabel_called = true;
        for i in 0..m {
            for c in 0..n_eta {
                self.a_dense[i * n_u + c] = self.tr.jt[(i, c)];
            }
        }
        self.a_dense[m * n_u..(m + n_in) * n_u].copy_from_slice(&self.g);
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
                let g = &self.g[r * n_u..(r + 1) * n_u];
                *b = self.h[r] - g.iter().zip(&problem.offset).map(|(a, u)| a * u).sum::<f64>();
            }
        } else {
            problem.q.iter_mut().for_each(|v| *v = 0.0);
            problem.q[..n_eta].copy_from_slice(&self.tr.grad);
            problem.b[..m].copy_from_slice(&self.tr.b);
            problem.b[m..].copy_from_slice(&self.h);
        }
        let ok = (!problem.soft || problem.solver.update_P(&problem.p_val).is_ok())
            && problem.solver.update_A(&problem.nzval).is_ok()
            && problem.solver.update_q(&problem.q).is_ok()
            && problem.solver.update_b(&problem.b).is_ok();
        if !ok {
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

    /// `max_r (G_r u − h_r)` for the current command, and the binding count.
    fn check_rows(&mut self) -> f64 {
        let n_u = self.u_prev.len();
        let mut worst = f64::NEG_INFINITY;
        self.binding_dampers = 0;
        for (r, row) in self.rows.iter().enumerate() {
            let g = &self.g[r * n_u..(r + 1) * n_u];
            let lhs: f64 = g.iter().zip(&self.cmd.u).map(|(a, b)| a * b).sum();
            let viol = lhs - self.h[r];
            worst = worst.max(viol);
            let damper = matches!(row, Row::Box { .. } | Row::Obstacle { .. }) && self.damper_tight[r];
            if damper && g.iter().any(|v| *v != 0.0) && viol.abs() <= ROW_TOLERANCE {
                self.binding_dampers += 1;
            }
        }
        if self.rows.is_empty() { 0.0 } else { worst }
    }

    fn accept(&mut self, status: SolverStatus) -> bool {
        let finite = self.cmd.u.iter().all(|v| v.is_finite());
        match status {
            SolverStatus::Solved => finite,
            SolverStatus::AlmostSolved => finite && self.check_rows() <= ROW_TOLERANCE,
            _ => false,
        }
    }

    /// Damped pseudo-inverse without inequalities,
    /// `η = g + Q⁻¹J̄ᵀ(J̄Q⁻¹J̄ᵀ + μ²I)⁻¹(b − J̄g)`, `g = −Q⁻¹c`, scaled
    /// uniformly into the velocity box; ζ = 0. NaN when it does not exist.
    fn damped_fallback(&mut self) {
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

    fn cycle(&mut self, q: &[f64], t: f64) -> Result<()> {
        let p = self.tr.evaluate(q, t)?;
        self.fill_inequalities();
        self.clarabel_called = false;
        self.iterations = 0;

        let soft = self.settings.soft_task;
        let have_u0 = self.unconstrained(soft);
        let check = have_u0 && self.settings.solver.unconstrained_check;
        let status = if check && self.row_violation(&self.u0) <= 0.0 {
            self.cmd.u.copy_from_slice(&self.u0);
            self.working_set.previous.iter_mut().for_each(|v| *v = false);
            self.solved_by = SolvedBy::ClosedForm;
            ControlStatus::Solved
        } else if check && self.working_set_candidate() {
            self.cmd.u.copy_from_slice(&self.working_set.u);
            self.solved_by = SolvedBy::WorkingSet {
                rows: self.working_set.len(),
            };
            ControlStatus::Solved
        } else {
            self.solved_by = SolvedBy::Clarabel;
            // The soft closed form exists unless the data are not finite.
            let first = if have_u0 || !soft {
                self.solve(soft)
            } else {
                SolverStatus::NumericalError
            };
            let status = self.first_status(first);
            self.remember_clarabel_active_set(matches!(status, ControlStatus::Solved | ControlStatus::AlmostSolved));
            status
        };
        self.max_violation = self.check_rows();
        self.cmd.status = status;
        self.cmd.diagnostics = self.tr.diagnostics(p);
        self.cmd.diagnostics.solver_iterations = self.clarabel_called.then_some(self.iterations);
        Ok(())
    }

    /// Row identity that survives the per-cycle reordering of capped obstacle
    /// rows: the row index for box and wheel rows, and
    /// `first_obstacle_row + pair` for obstacle rows.
    fn row_identity(first_obstacle_row: usize, pair_order: &[usize], capped: bool, r: usize) -> usize {
        if r < first_obstacle_row {
            r
        } else if capped {
            first_obstacle_row + pair_order[r - first_obstacle_row]
        } else {
            r
        }
    }

    /// The working-set check (module docs): true when a candidate solves the
    /// QP; it is then in `self.working_set.u` and its active rows are kept
    /// for the next cycle. Needs `self.u0` and `self.gram` from the closed
    /// form of this cycle.
    fn working_set_candidate(&mut self) -> bool {
        let attempts = self.settings.solver.working_set_guesses;
        let Some(chol) = self.gram.as_ref() else {
            return false;
        };
        if attempts == 0 || self.rows.is_empty() {
            return false;
        }
        let jt = &self.tr.jt;
        self.working_set.set_metric(
            chol,
            self.tr.task.dim(),
            self.tr.grad.len(),
            |i, c| jt[(i, c)],
            &self.settings.weights,
        );
        let (first, order) = (self.first_obstacle_row, &self.pair_order);
        let capped = self.settings.obstacles.is_some_and(|o| o.max_rows.is_some());
        let id = |r: usize| Self::row_identity(first, order, capped, r);
        self.working_set.start(&self.g, &self.h, &self.u0, id);
        if self.working_set.solve(&self.g, &self.h, &self.u0, attempts) {
            self.working_set.remember(id);
            true
        } else {
            false
        }
    }

    /// After a Clarabel cycle: the rows of an accepted primary solution whose
    /// dual exceeds their slack (`z_r > s_r`) start the next cycle's working
    /// set; any other outcome clears it.
    fn remember_clarabel_active_set(&mut self, accepted: bool) {
        let previous = &mut self.working_set.previous;
        previous.iter_mut().for_each(|v| *v = false);
        if !accepted || !self.clarabel_called {
            return;
        }
        let p = &self.primary;
        let skip = if p.soft { 0 } else { self.tr.task.dim() };
        let (z, s) = (&p.solver.solution.z[skip..], &p.solver.solution.s[skip..]);
        let capped = self.settings.obstacles.is_some_and(|o| o.max_rows.is_some());
        for r in 0..self.rows.len() {
            if z[r] > s[r] {
                previous[Self::row_identity(self.first_obstacle_row, &self.pair_order, capped, r)] = true;
            }
        }
    }

    /// The cycle's status after the primary solve returned `first`, running
    /// the fallbacks when it is not accepted.
    fn first_status(&mut self, first: SolverStatus) -> ControlStatus {
        if self.accept(first) {
            if first == SolverStatus::Solved {
                ControlStatus::Solved
            } else {
                ControlStatus::AlmostSolved
            }
        } else {
            let reason = status_name(first);
            let soft_ok = if self.soft.is_some() && self.unconstrained(true) {
                let s = self.solve(true);
                self.accept(s)
            } else {
                false
            };
            if soft_ok {
                ControlStatus::FellBack {
                    fallback: Fallback::SoftTask,
                    reason,
                }
            } else {
                self.damped_fallback();
                if self.cmd.u.iter().all(|v| v.is_finite()) {
                    ControlStatus::FellBack {
                        fallback: Fallback::DampedPseudoInverse,
                        reason,
                    }
                } else {
                    self.cmd.u.iter_mut().for_each(|v| *v = 0.0);
                    ControlStatus::FellBack {
                        fallback: Fallback::SafeStop,
                        reason,
                    }
                }
            }
        }
    }
}

impl Controller for QpController {
    fn name(&self) -> &str {
        "qp"
    }

    fn robot(&self) -> &MobileManipulator {
        self.tr.kin.robot()
    }

    fn control(&mut self, q: &[f64], t: f64) -> Result<&Command> {
        self.cycle(q, t)?;
        Ok(&self.cmd)
    }

    fn commit(&mut self, u: &[f64]) {
        if u.len() == self.u_prev.len() {
            self.u_prev.copy_from_slice(u);
        }
    }

    fn step(&mut self, q: &[f64], t: f64) -> Result<&Command> {
        self.cycle(q, t)?;
        self.u_prev.copy_from_slice(&self.cmd.u);
        Ok(&self.cmd)
    }
}
