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

pub mod active_set;
mod backend;
pub mod certificate;
mod fallback;
mod next_step;
mod rows;
mod settings;

pub use backend::ClarabelProblem;
pub use settings::{
    AccelerationLimit, Backend, DEFAULT_OBSTACLE_ROWS, JointLimitDamper, MAX_OBSTACLE_ROWS, NextStepCheck,
    ObstacleDamper, PREDICTION_ROWS, QpSettings, SolverSettings, StuckDetection, VelocityBounds, WheelSpeedLimits,
};

use backend::{Problem, build_problem, status_of};
use rows::Row;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::{Cholesky, Const, DMatrix, Vector6};

use crate::collision::CollisionWorld;
use crate::collision::Obstacle;
use crate::control::contract::{CycleContext, Priorities, QpLimit, QpTask};
use crate::control::tracking::{Tracking, weighted_padded_gram};
use crate::control::{Command, ControlStatus, Controller, Fallback, QpFailure, RowKinds, SolverFailure};
use crate::criteria::Criterion;
use crate::error::{Error, Result};
use crate::model::MobileManipulator;
use crate::target::Target;
use crate::task::Task;
use active_set::{DualActiveSet, Outcome};
use certificate::Certificate;

/// Tolerance on a damper row for it to count as binding in
/// [`QpController::binding_dampers`].
pub const ROW_TOLERANCE: f64 = 1e-6;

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
    /// The pair of each obstacle row (length k), the first `pairs_filled`
    /// valid (see [`QpController::fill_inequalities`]).
    pair_order: Vec<usize>,
    pairs_filled: usize,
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
    /// Tasks added through the contract, with their e, J (row-major,
    /// dim × ΔM) and feed-forward of the cycle.
    tasks: Vec<Box<dyn QpTask>>,
    task_e: Vec<Vec<f64>>,
    task_j: Vec<Vec<f64>>,
    task_v: Vec<Vec<f64>>,
    /// Limits added through the contract and their (first row, rows).
    limits: Vec<Box<dyn QpLimit>>,
    limit_rows: Vec<(usize, usize)>,
    /// Cholesky factor of H (the soft minimiser when tasks make H dense).
    chol: Vec<f64>,
    /// The second level of [`Priorities::Strict`]: its solver, H, f, the
    /// EE velocity of level 1, and its solution and multipliers.
    level2: DualActiveSet,
    hess2: Vec<f64>,
    f2: Vec<f64>,
    b2: Vec<f64>,
    u2: Vec<f64>,
    nu2: Vec<f64>,
    lambda2: Vec<f64>,
    /// The next-step check's memory (with obstacle dampers and a period).
    next: Option<next_step::NextStep>,
    /// Row candidates within the influence distance left without a row at
    /// the last cycle.
    rowless: usize,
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
        Self::with_contract(robot, task, criteria, obstacles, settings, Vec::new(), Vec::new())
    }

    /// As [`QpController::new`], with tasks and limits added through the
    /// contract ([`QpTask`], [`QpLimit`]; see [`crate::control::contract`]).
    pub fn with_contract(
        robot: &MobileManipulator,
        task: Task,
        criteria: Vec<Criterion>,
        obstacles: Vec<Obstacle>,
        settings: QpSettings,
        tasks: Vec<Box<dyn QpTask>>,
        limits: Vec<Box<dyn QpLimit>>,
    ) -> Result<Self> {
        settings.validate(robot)?;
        for t in &tasks {
            let name = t.name();
            if t.dim() == 0 {
                return Err(Error::param(format!("controller.tasks.{name}"), "has no rows"));
            }
            if !(t.weight().is_finite() && t.weight() > 0.0) {
                return Err(Error::param(
                    format!("controller.tasks.{name}.weight"),
                    format!("must be positive and finite, got {}", t.weight()),
                ));
            }
            if !(t.gain().is_finite() && t.gain() >= 0.0) {
                return Err(Error::param(
                    format!("controller.tasks.{name}.gain"),
                    format!("must be ≥ 0 and finite, got {}", t.gain()),
                ));
            }
        }
        let mut tr = Tracking::new(
            robot,
            task,
            criteria,
            obstacles,
            settings.obstacles.map(|o| o.influence),
        )?;
        if let Some(o) = &settings.obstacles {
            tr.world.set_feature_reach(o.influence)?;
        }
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
        let mut n_obstacle_rows = 0;
        let mut prediction_row0 = 0;
        if let Some(o) = &settings.obstacles {
            n_obstacle_rows = o.max_rows.unwrap_or(DEFAULT_OBSTACLE_ROWS);
            // The next-step check's rows follow the k obstacle rows, as
            // obstacle rows without a pair of their own.
            let extra = if settings.next_step.is_some() {
                PREDICTION_ROWS
            } else {
                0
            };
            prediction_row0 = rows.len() + n_obstacle_rows;
            rows.extend((0..n_obstacle_rows + extra).map(|slot| Row::Obstacle { slot }));
        }
        let mut limit_rows = Vec::with_capacity(limits.len());
        for (l, limit) in limits.iter().enumerate() {
            limit_rows.push((rows.len(), limit.rows()));
            rows.extend((0..limit.rows()).map(|_| Row::User { limit: l }));
        }
        let n_in = rows.len();
        let dense_cost = !tasks.is_empty();
        let primary = build_problem(settings.soft_task, dense_cost, &settings, &rows, m, n_u, n_eta, dm)?;
        let soft = if settings.soft_task {
            None
        } else {
            Some(build_problem(true, dense_cost, &settings, &rows, m, n_u, n_eta, dm)?)
        };
        let mut cmd = Command::zeros(robot, 0);
        cmd.task_errors = vec![0.0; tasks.len()];
        let task_e = tasks.iter().map(|t| vec![0.0; t.dim()]).collect();
        let task_j = tasks.iter().map(|t| vec![0.0; t.dim() * n_u]).collect();
        let task_v = tasks.iter().map(|t| vec![0.0; t.dim()]).collect();
        let n_wheels = robot.platform().wheels().len();
        Ok(QpController {
            cmd,
            tasks,
            task_e,
            task_j,
            task_v,
            limits,
            limit_rows,
            chol: vec![0.0; n_u * n_u],
            level2: DualActiveSet::new(n_u, m, n_in),
            hess2: vec![0.0; n_u * n_u],
            f2: vec![0.0; n_u],
            b2: vec![0.0; m],
            u2: vec![0.0; n_u],
            nu2: vec![0.0; m],
            lambda2: vec![0.0; n_in],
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
            pair_order: vec![0; n_obstacle_rows],
            next: (settings.obstacles.is_some() && settings.next_step.is_some())
                .then(|| next_step::NextStep::new(robot, prediction_row0, n_in, m)),
            rowless: 0,
            pairs_filled: 0,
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
        let ok = if !soft {
            true
        } else if self.weighted_tasks() {
            self.dense_minimiser()
        } else {
            self.closed_form(1.0 / self.settings.slack_weight)
        };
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
        if self.settings.priorities == Priorities::Weighted {
            add_task_terms(
                &mut self.hess,
                &mut self.f,
                n_u,
                &self.tasks,
                &self.task_e,
                &self.task_j,
                &self.task_v,
            );
        }
    }

    /// Whether the added tasks are in the cost of the primary QP.
    fn weighted_tasks(&self) -> bool {
        !self.tasks.is_empty() && self.settings.priorities == Priorities::Weighted
    }

    /// `u₀ = −H⁻¹f` by a dense Cholesky factorisation of H (the soft QP's
    /// unconstrained minimiser when the added tasks make H dense). False when
    /// H is not positive definite or u₀ is not finite. No allocation.
    fn dense_minimiser(&mut self) -> bool {
        let n = self.u_prev.len();
        self.chol.copy_from_slice(&self.hess);
        if !cholesky_in_place(&mut self.chol, n) {
            return false;
        }
        for (u, f) in self.u0.iter_mut().zip(&self.f) {
            *u = -f;
        }
        cholesky_solve(&self.chol, n, &mut self.u0);
        self.u0.iter().all(|v| v.is_finite())
    }

    /// Level 2 of [`Priorities::Strict`] after level 1 answered with the
    /// rows of `sel`: minimise the added tasks' cost (plus 1e−6·½uᵀQu, so
    /// that H is positive definite) subject to the same rows and to
    /// `J̄η = J̄η₁`. The command becomes level 2's when its certificate
    /// holds; otherwise it stays level 1's. Returns whether level 2 was used.
    fn second_level(&mut self, sel: Selection) -> bool {
        let n_u = self.u_prev.len();
        let m = self.tr.task.dim();
        let n_eta = self.tr.grad.len();
        self.hess2.iter_mut().for_each(|v| *v = 0.0);
        for (c, w) in self.settings.weights.iter().enumerate() {
            self.hess2[c * n_u + c] = 1e-6 * w;
        }
        self.f2.iter_mut().for_each(|v| *v = 0.0);
        add_task_terms(
            &mut self.hess2,
            &mut self.f2,
            n_u,
            &self.tasks,
            &self.task_e,
            &self.task_j,
            &self.task_v,
        );
        self.a_eq.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..m {
            let mut b = 0.0;
            for c in 0..n_eta {
                self.a_eq[i * n_u + c] = self.tr.jt[(i, c)];
                b += self.tr.jt[(i, c)] * self.cmd.u[c];
            }
            self.b2[i] = b;
        }
        let (h, include) = match sel {
            Selection::All => (&self.h[..], None),
            Selection::NoAcceleration => (&self.h_free[..], None),
            Selection::Relaxed => (&self.h_relaxed[..], None),
            Selection::BoxOnly => (&self.h_box[..], Some(&self.box_rows[..])),
        };
        let outcome = self
            .level2
            .solve(&self.hess2, &self.f2, &self.a_eq, &self.b2, &self.g, h, include);
        if outcome != Outcome::Optimal {
            return false;
        }
        self.u2.copy_from_slice(self.level2.x());
        self.nu2.copy_from_slice(self.level2.nu());
        self.lambda2.copy_from_slice(self.level2.lambda());
        let cert = Certificate::evaluate(
            &self.hess2,
            &self.f2,
            &self.a_eq,
            &self.b2,
            &self.g,
            h,
            include,
            &self.u2,
            &self.nu2,
            &self.lambda2,
            &mut self.scratch,
        );
        if !cert.certified() {
            return false;
        }
        self.cmd.u.copy_from_slice(&self.u2);
        self.certificate = cert;
        true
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

    fn cycle(&mut self, q: &[f64], target: &Target) -> Result<()> {
        let p = self.tr.evaluate(q, target)?;
        let ctx = CycleContext {
            robot: self.tr.kin.robot(),
            q: self.tr.kin.q(),
            kinematics: &self.tr.kin,
            target: &self.tr.target,
            world: &self.tr.world,
        };
        for (k, task) in self.tasks.iter_mut().enumerate() {
            let (e, j, v) = (&mut self.task_e[k], &mut self.task_j[k], &mut self.task_v[k]);
            e.iter_mut()
                .chain(j.iter_mut())
                .chain(v.iter_mut())
                .for_each(|x| *x = 0.0);
            task.evaluate(&ctx, e, j, v)?;
            if let Some(i) = e.iter().chain(j.iter()).chain(v.iter()).position(|x| !x.is_finite()) {
                return Err(Error::NonFinite {
                    what: format!("task '{}' (e, then J, then v)", task.name()),
                    index: i,
                    value: f64::NAN,
                });
            }
            self.cmd.task_errors[k] = e.iter().map(|x| x * x).sum::<f64>().sqrt();
        }
        self.fill_inequalities()?;
        self.clarabel_called = false;
        self.clarabel_solves = 0;
        self.prepared = None;
        self.iterations = 0;
        let soft = self.settings.soft_task;
        let mut certified = true;
        let status = match self.attempt(soft, Selection::All) {
            Attempt::Certified => {
                if self.settings.priorities == Priorities::Strict && !self.tasks.is_empty() {
                    self.second_level(Selection::All);
                }
                ControlStatus::Solved
            }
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
        let status = self.check_next_step(status)?;
        self.max_violation = self.check_rows();
        let bound = self.binding_rows > 0 || matches!(status, ControlStatus::FellBack { .. });
        self.cmd.status = status;
        self.cmd.diagnostics = self.tr.diagnostics(p);
        let error = self.cmd.diagnostics.error_norm;
        self.cmd.diagnostics.stuck = self.stuck(error, bound);
        self.pending.get_or_insert((error, bound));
        self.cmd.diagnostics.solver_iterations = self.clarabel_called.then_some(self.iterations);
        self.certificate.distance = self.next_step_shortfall().max(0.0);
        self.cmd.diagnostics.certificate = certified.then_some(self.certificate);
        self.cmd.diagnostics.next_step_margin = self.next_step_margin();
        self.cmd.diagnostics.next_step_rounds = self.next_step_rounds();
        self.cmd.diagnostics.rowless = self.rowless;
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

/// Adds `½ w ‖J u − (v + K e)‖²` of every task to H (dense, n_u × n_u) and
/// f.
fn add_task_terms(
    hess: &mut [f64],
    f: &mut [f64],
    n_u: usize,
    tasks: &[Box<dyn QpTask>],
    e: &[Vec<f64>],
    j: &[Vec<f64>],
    v: &[Vec<f64>],
) {
    for (k, task) in tasks.iter().enumerate() {
        let (w, gain) = (task.weight(), task.gain());
        let jk = &j[k];
        for i in 0..task.dim() {
            let row = &jk[i * n_u..(i + 1) * n_u];
            let r = v[k][i] + gain * e[k][i];
            for c in 0..n_u {
                if row[c] == 0.0 {
                    continue;
                }
                f[c] -= w * row[c] * r;
                for d in 0..n_u {
                    hess[c * n_u + d] += w * row[c] * row[d];
                }
            }
        }
    }
}

/// In-place Cholesky factorisation `A = L Lᵀ` of a dense n × n row-major
/// matrix (L in the lower triangle). False when A is not positive definite.
fn cholesky_in_place(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    true
}

/// Solves `L Lᵀ x = b` in place with the factor of [`cholesky_in_place`].
fn cholesky_solve(l: &[f64], n: usize, b: &mut [f64]) {
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i * n + k] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= l[k * n + i] * b[k];
        }
        b[i] = s / l[i * n + i];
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
