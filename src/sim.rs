//! Closed-loop simulation, per-step logs and run summaries
//! (docs/global-law.md#discrete-time, docs/scenarios.md).
//!
//! Each step k at `t_k = k·dt` asks the [`TargetSource`] for the target at
//! t_k, calls the controller once at the measured q_k (this call is the
//! timed "control cycle"), logs the state, and integrates `q̇ = S(q) u`:
//!
//! * [`Integrator::Rk4`]: classical RK4 with the control re-evaluated at
//!   each stage (continuous feedback; the controller's internal state is
//!   integrated with q);
//! * [`Integrator::Zoh`]: u held over the step (zero-order hold), integrated
//!   exactly by [`MobileManipulator::integrate`].
//!
//! The command logged at step k is the one evaluated at (q_k, t_k). Under
//! both integrators the controller's memory advances once per step, with
//! that command ([`Controller::commit`] after the step's evaluations): RK4
//! stages evaluate the law with the memory of step k − 1, as a drive that
//! receives one command per period would see it.
//!
//! A run fails — it stops, keeps the rows logged so far and returns the
//! error with them — when
//!
//! * the controller returns an error, or the configuration q or the task
//!   error ‖e‖ becomes non-finite;
//! * it **diverges**: a configuration coordinate leaves ±[`DIVERGENCE_Q_MAX`]
//!   (m or rad), or the task error exceeds [`DIVERGENCE_ERROR_FACTOR`] times
//!   max(‖e(0)‖, 1) (m, or m and rad for pose tasks);
//! * it **ends in a persistent safe stop**: its last
//!   max(1, round([`PERSISTENT_STOP_TIME`]/dt)) steps (or all its steps,
//!   if fewer) have status `safe_stop` or `fallback_safe_stop`.
//!
//! Each is an [`Error::RunFailed`] (or the controller's own error) naming
//! the step and the time.
//!
//! Moving obstacles: every obstacle of the controller's world (and of the
//! monitor's) whose velocity is non-zero when the run starts moves with that
//! constant velocity from its pose at t = 0; the simulator sets its pose
//! before each evaluation of the law.

use std::collections::BTreeMap;
use std::time::Instant;

use nalgebra::Vector3;
use serde::Serialize;

use crate::collision::{CollisionWorld, ObstacleId};
use crate::control::{Certificate, ControlStatus, Controller, Diagnostics, QpFailure, RowKinds};
use crate::error::{Error, Result};
use crate::kinematics::{Kinematics, TaskRows};
use crate::math::Transform;
use crate::model::MobileManipulator;
use crate::target::{Target, TargetSource};
use crate::task::Task;

/// Bound on every configuration coordinate |q_i| (m or rad) beyond which a
/// run is diverging.
pub const DIVERGENCE_Q_MAX: f64 = 1e6;

/// A run is diverging when ‖e‖ exceeds this factor times max(‖e(0)‖, 1).
pub const DIVERGENCE_ERROR_FACTOR: f64 = 10.0;

/// Bound on every command component |u_i| (m/s or rad/s) beyond which a run
/// is diverging: no wheeled platform or arm joint moves at 1 km/s or
/// 1000 rad/s, and a law that asks for it (a near-singular exact inverse,
/// an unbounded null-space term) has left its domain.
pub const DIVERGENCE_U_MAX: f64 = 1e3;

/// A run that ends with this much time (s) of consecutive safe stops failed.
pub const PERSISTENT_STOP_TIME: f64 = 1.0;

/// Whether a status name is a safe stop (u = 0 because the law failed).
pub fn is_safe_stop(status: &str) -> bool {
    status == "safe_stop" || status == "fallback_safe_stop"
}

/// Integration scheme.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Integrator {
    /// RK4 with the control re-evaluated at every stage.
    Rk4,
    /// Zero-order hold of u over each step, exact integration.
    Zoh,
}

/// Time step and horizon.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimSettings {
    /// Time step dt (s, > 0).
    pub dt: f64,
    /// Duration (s, > 0); the run logs `round(duration/dt) + 1` rows.
    pub duration: f64,
    /// Integration scheme.
    pub integrator: Integrator,
}

impl SimSettings {
    /// Validates dt and the duration.
    pub fn validate(&self) -> Result<()> {
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(Error::param("simulation.dt", format!("must be > 0, got {}", self.dt)));
        }
        if !(self.duration.is_finite() && self.duration > 0.0) {
            return Err(Error::param(
                "simulation.duration",
                format!("must be > 0, got {}", self.duration),
            ));
        }
        if self.duration / self.dt > 1e8 {
            return Err(Error::param("simulation.dt", "more than 1e8 steps"));
        }
        Ok(())
    }
}

/// One logged step.
#[derive(Debug, Clone, PartialEq)]
pub struct LogRow {
    /// Time, s.
    pub t: f64,
    /// Configuration q (layout of [`MobileManipulator::q_names`]).
    pub q: Vec<f64>,
    /// Command u = (η, ζ) computed at (q, t).
    pub u: Vec<f64>,
    /// Task location ξ (see [`Task::location`]).
    pub xi: Vec<f64>,
    /// Reference location ξ*.
    pub xi_ref: Vec<f64>,
    /// ‖e‖.
    pub error_norm: f64,
    /// w on the task rows.
    pub manipulability: f64,
    /// w_a on the task rows.
    pub arm_manipulability: f64,
    /// Smallest robot–obstacle (or self-collision) distance, m.
    pub min_distance: Option<f64>,
    /// Smallest distance of an arm joint to a finite limit (rad or m;
    /// negative = outside the limits).
    pub min_joint_margin: Option<f64>,
    /// Sideways slip of the step that led to this state:
    /// max |non-slip row · Δξ_p/dt| at the mid-step heading (m/s).
    pub nonholonomic_residual: f64,
    /// Lateral body velocity of the platform reference, m/s (decomposition
    /// approach: 0 iff the reference is admissible for a unicycle).
    pub reference_lateral_velocity: Option<f64>,
    /// Controller status name.
    pub status: &'static str,
    /// QP: Clarabel iterations when the cycle called Clarabel.
    pub solver_iterations: Option<u32>,
    /// QP: the command's certificate (see [`crate::control::Diagnostics::certificate`]).
    pub certificate: Option<Certificate>,
    /// QP fallback: why the QP failed.
    pub fallback_reason: Option<QpFailure>,
    /// QP fallback: the kinds of rows the command does not satisfy.
    pub unmet: RowKinds,
    /// The controller reported that it is stuck (QP: the task error has
    /// stopped decreasing while constraints bind).
    pub stuck: bool,
    /// Wall time of the control cycle at this step, µs.
    pub cycle_us: f64,
    /// QP: row candidates within the influence distance that got no
    /// obstacle row ([`crate::control::Diagnostics::rowless`]).
    pub rowless: usize,
}

/// Evaluates the logged quantities of a state independently of the controller.
#[derive(Debug, Clone)]
pub struct Monitor {
    kin: Kinematics,
    task: Task,
    world: Option<CollisionWorld>,
    motion: Vec<Motion>,
    e: Vec<f64>,
    b: Vec<f64>,
}

impl Monitor {
    /// A monitor for a task; `world` gives distances (its obstacles with a
    /// non-zero velocity move, see the module docs).
    pub fn new(robot: &MobileManipulator, task: Task, world: Option<CollisionWorld>) -> Self {
        let m = task.dim();
        Monitor {
            kin: Kinematics::new(robot),
            task,
            motion: world.as_ref().map(motions).unwrap_or_default(),
            world,
            e: vec![0.0; m],
            b: vec![0.0; m],
        }
    }

    /// The task.
    pub fn task(&self) -> &Task {
        &self.task
    }

    /// Names of the ξ components.
    pub fn xi_names(&self) -> Vec<&'static str> {
        match self.task.rows() {
            TaskRows::Position => vec!["x", "y", "z"],
            TaskRows::Pose => vec!["x", "y", "z", "rx", "ry", "rz"],
            TaskRows::Planar => vec!["x", "y", "phi"],
            TaskRows::PlanarPosition => vec!["x", "y"],
        }
    }

    fn fill(&mut self, q: &[f64], t: f64, r: &Target, row: &mut LogRow) -> Result<()> {
        self.kin.update(q)?;
        self.task.evaluate(&self.kin, r, &mut self.e, &mut self.b);
        self.task.location(&self.kin, &mut row.xi);
        self.task.reference_location(r, &mut row.xi_ref);
        row.error_norm = self.e.iter().map(|v| v * v).sum::<f64>().sqrt();
        row.manipulability = self.kin.manipulability(self.task.rows());
        row.arm_manipulability = self.kin.arm_manipulability(self.task.rows());
        row.min_distance = match self.world.as_mut() {
            Some(w) => {
                place(w, &self.motion, t)?;
                w.update(&self.kin)?;
                w.min_distance()
            }
            None => None,
        };
        let robot = self.kin.robot();
        let ao = robot.arm_offset();
        row.min_joint_margin = robot
            .arm()
            .joints()
            .iter()
            .enumerate()
            .flat_map(|(i, j)| [q[ao + i] - j.limits.min, j.limits.max - q[ao + i]])
            .filter(|m| m.is_finite())
            .reduce(f64::min);
        Ok(())
    }
}

/// An obstacle that moves with constant velocity: its handle, its pose at
/// t = 0 and its velocity.
type Motion = (ObstacleId, Transform, Vector3<f64>);

/// The obstacles of a world with a non-zero velocity, at their current pose
/// (taken as the pose at t = 0).
fn motions(world: &CollisionWorld) -> Vec<Motion> {
    world
        .ids()
        .iter()
        .zip(world.obstacles())
        .filter(|(_, o)| o.velocity != Vector3::zeros())
        .map(|(id, o)| (*id, o.pose, o.velocity))
        .collect()
}

/// Places the moving obstacles at time t.
fn place(world: &mut CollisionWorld, motion: &[Motion], t: f64) -> Result<()> {
    for (id, pose, v) in motion {
        let mut p = *pose;
        p.translation.vector += v * t;
        world.set_pose(*id, p)?;
    }
    Ok(())
}

/// A finished (or stopped) run.
#[derive(Debug)]
pub struct SimOutcome {
    /// Logged rows, one per step reached.
    pub rows: Vec<LogRow>,
    /// Why the run stopped early, if it did.
    pub error: Option<Error>,
}

fn residual(robot: &MobileManipulator, q0: &[f64], q1: &[f64], dt: f64) -> f64 {
    let p = robot.platform();
    if p.posture_dim() == 0 {
        return 0.0;
    }
    let so = robot.steering_offset();
    let ds = p.steerability();
    let mut beta = [0.0; 2];
    for i in 0..ds {
        beta[i] = 0.5 * (q0[so + i] + q1[so + i]);
    }
    let rate = Vector3::new(q1[0] - q0[0], q1[1] - q0[1], q1[2] - q0[2]) / dt;
    p.nonholonomic_residual(0.5 * (q0[2] + q1[2]), &beta[..ds], &rate)
}

/// Runs the closed loop from q0. `sink` sees every row as soon as it is
/// logged (e.g. to stream a CSV file); every row is also kept in
/// [`SimOutcome::rows`].
pub fn simulate(
    controller: &mut dyn Controller,
    targets: &mut dyn TargetSource,
    monitor: &mut Monitor,
    q0: &[f64],
    settings: &SimSettings,
    sink: &mut dyn FnMut(&LogRow),
) -> Result<SimOutcome> {
    simulate_impl(controller, targets, monitor, q0, settings, true, sink)
}

/// As [`simulate`], but keeps no rows ([`SimOutcome::rows`] is empty): the
/// sink is the only consumer, and memory does not grow with the run length.
pub fn simulate_streaming(
    controller: &mut dyn Controller,
    targets: &mut dyn TargetSource,
    monitor: &mut Monitor,
    q0: &[f64],
    settings: &SimSettings,
    sink: &mut dyn FnMut(&LogRow),
) -> Result<SimOutcome> {
    simulate_impl(controller, targets, monitor, q0, settings, false, sink)
}

/// Why a logged row means the run failed (see the module docs), if it does.
fn row_failure(row: &LogRow, e0: f64) -> Option<String> {
    if !row.error_norm.is_finite() {
        return Some(format!("the task error is not finite ({})", row.error_norm));
    }
    if let Some((i, v)) = row.q.iter().enumerate().find(|(_, v)| v.abs() > DIVERGENCE_Q_MAX) {
        return Some(format!(
            "diverging: |q[{i}]| = {v:e} exceeds {DIVERGENCE_Q_MAX:e} (m or rad)"
        ));
    }
    if let Some((i, v)) = row
        .u
        .iter()
        .enumerate()
        .find(|(_, v)| v.is_nan() || v.abs() > DIVERGENCE_U_MAX)
    {
        return Some(format!(
            "diverging: the command |u[{i}]| = {v:e} exceeds {DIVERGENCE_U_MAX:e} (m/s or rad/s)"
        ));
    }
    let bound = DIVERGENCE_ERROR_FACTOR * e0.max(1.0);
    if row.error_norm > bound {
        return Some(format!(
            "diverging: the task error {:e} exceeds {DIVERGENCE_ERROR_FACTOR} × max(‖e(0)‖, 1) = {bound:e}",
            row.error_norm
        ));
    }
    None
}

fn simulate_impl(
    controller: &mut dyn Controller,
    targets: &mut dyn TargetSource,
    monitor: &mut Monitor,
    q0: &[f64],
    settings: &SimSettings,
    keep_rows: bool,
    sink: &mut dyn FnMut(&LogRow),
) -> Result<SimOutcome> {
    settings.validate()?;
    let robot = controller.robot().clone();
    robot.check_q(q0)?;
    let (nq, nu, m) = (robot.nq(), robot.n_u(), monitor.task.dim());
    let nx = controller.state().len();
    let dt = settings.dt;
    let n_steps = (settings.duration / dt).round() as usize;
    let mut rows = Vec::with_capacity(if keep_rows { (n_steps + 1).min(1 << 16) } else { 0 });
    let stop_window = ((PERSISTENT_STOP_TIME / dt).round() as usize).clamp(1, n_steps + 1);
    let mut stops_since: Option<(usize, f64)> = None;
    let mut e0 = 0.0;
    let mut q = q0.to_vec();
    let mut q_prev = q0.to_vec();
    let mut x = controller.state().to_vec();
    let mut u = vec![0.0; nu];
    let mut u_step = vec![0.0; nu];
    let mut xrate = vec![0.0; nx];
    let mut qn = vec![0.0; nq];
    let (mut k1, mut k2, mut k3, mut k4) = (vec![0.0; nq], vec![0.0; nq], vec![0.0; nq], vec![0.0; nq]);
    let (mut x1, mut x2, mut x3, mut x4) = (vec![0.0; nx], vec![0.0; nx], vec![0.0; nx], vec![0.0; nx]);
    let mut stage_q = vec![0.0; nq];
    let mut stage_x = vec![0.0; nx];
    let mut last_residual = 0.0;
    let motion = motions(controller.world());

    // Evaluates the control at (q, x) for the target of time t, with the
    // moving obstacles placed at t: writes u and the state rate.
    #[allow(clippy::too_many_arguments)]
    fn eval(
        c: &mut dyn Controller,
        motion: &[Motion],
        q: &[f64],
        x: &[f64],
        target: &Target,
        t: f64,
        u: &mut [f64],
        xr: &mut [f64],
    ) -> Result<(ControlStatus, Diagnostics)> {
        if !x.is_empty() {
            c.set_state(x);
        }
        place(c.world_mut(), motion, t)?;
        let cmd = c.control(q, target)?;
        u.copy_from_slice(&cmd.u);
        xr.copy_from_slice(&cmd.state_rate);
        Ok((cmd.status, cmd.diagnostics))
    }

    for k in 0..=n_steps {
        let t = k as f64 * dt;
        let target = targets.target(t);
        let start = Instant::now();
        let (status, diagnostics) = match eval(controller, &motion, &q, &x, &target, t, &mut u, &mut xrate) {
            Ok(s) => s,
            Err(e) => return Ok(SimOutcome { rows, error: Some(e) }),
        };
        let cycle_us = start.elapsed().as_secs_f64() * 1e6;
        let mut row = LogRow {
            t,
            q: q.clone(),
            u: u.clone(),
            xi: vec![0.0; m],
            xi_ref: vec![0.0; m],
            error_norm: 0.0,
            manipulability: 0.0,
            arm_manipulability: 0.0,
            min_distance: None,
            min_joint_margin: None,
            nonholonomic_residual: last_residual,
            reference_lateral_velocity: diagnostics.reference_lateral_velocity,
            status: status.name(),
            solver_iterations: diagnostics.solver_iterations,
            certificate: diagnostics.certificate,
            fallback_reason: match status {
                ControlStatus::FellBack { reason, .. } => Some(reason),
                _ => None,
            },
            unmet: match status {
                ControlStatus::FellBack { unmet, .. } => unmet,
                _ => RowKinds::default(),
            },
            stuck: diagnostics.stuck,
            cycle_us,
            rowless: diagnostics.rowless,
        };
        if let Err(e) = monitor.fill(&q, t, &target, &mut row) {
            return Ok(SimOutcome { rows, error: Some(e) });
        }
        if k == 0 {
            e0 = row.error_norm;
        }
        sink(&row);
        let failure = row_failure(&row, e0);
        if is_safe_stop(row.status) {
            stops_since.get_or_insert((k, t));
        } else {
            stops_since = None;
        }
        if keep_rows {
            rows.push(row);
        }
        if let Some(reason) = failure {
            let error = Error::RunFailed {
                step: k,
                time: t,
                reason,
            };
            return Ok(SimOutcome {
                rows,
                error: Some(error),
            });
        }
        if k == n_steps {
            break;
        }
        u_step.copy_from_slice(&u);
        q_prev.copy_from_slice(&q);
        let step = match settings.integrator {
            Integrator::Zoh => robot.integrate(&q, &u, dt, &mut qn).map(|_| {
                for (xi, r) in x.iter_mut().zip(&xrate) {
                    *xi += dt * r;
                }
            }),
            Integrator::Rk4 => (|| -> Result<()> {
                robot.qdot_into(&q, &u, &mut k1)?;
                x1.copy_from_slice(&xrate);
                for (ks, xs, h, tt) in [(1usize, 1usize, 0.5, 0.5), (2, 2, 0.5, 0.5), (3, 3, 1.0, 1.0)] {
                    let (kprev, xprev) = match ks {
                        1 => (&k1, &x1),
                        2 => (&k2, &x2),
                        _ => (&k3, &x3),
                    };
                    for i in 0..nq {
                        stage_q[i] = q[i] + h * dt * kprev[i];
                    }
                    for i in 0..nx {
                        stage_x[i] = x[i] + h * dt * xprev[i];
                    }
                    let ts = t + tt * dt;
                    let target = targets.target(ts);
                    eval(controller, &motion, &stage_q, &stage_x, &target, ts, &mut u, &mut xrate)?;
                    let (kout, xout) = match xs {
                        1 => (&mut k2, &mut x2),
                        2 => (&mut k3, &mut x3),
                        _ => (&mut k4, &mut x4),
                    };
                    robot.qdot_into(&stage_q, &u, kout)?;
                    xout.copy_from_slice(&xrate);
                }
                for i in 0..nq {
                    qn[i] = q[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
                }
                for i in 0..nx {
                    x[i] += dt / 6.0 * (x1[i] + 2.0 * x2[i] + 2.0 * x3[i] + x4[i]);
                }
                Ok(())
            })(),
        };
        if let Err(e) = step {
            return Ok(SimOutcome { rows, error: Some(e) });
        }
        controller.commit(&u_step);
        if let Some(i) = qn.iter().position(|v| !v.is_finite()) {
            let e = Error::NonFinite {
                what: format!("state q after the step from t = {t} s"),
                index: i,
                value: qn[i],
            };
            return Ok(SimOutcome { rows, error: Some(e) });
        }
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            let e = Error::NonFinite {
                what: format!("controller state after the step from t = {t} s"),
                index: i,
                value: x[i],
            };
            return Ok(SimOutcome { rows, error: Some(e) });
        }
        q.copy_from_slice(&qn);
        last_residual = residual(&robot, &q_prev, &q, dt);
    }
    if let Some((step, time)) = stops_since
        && n_steps + 1 - step >= stop_window
    {
        let error = Error::RunFailed {
            step,
            time,
            reason: format!(
                "the run ends in a persistent safe stop: every step from here to the end ({} steps) is a safe stop",
                n_steps + 1 - step
            ),
        };
        return Ok(SimOutcome {
            rows,
            error: Some(error),
        });
    }
    Ok(SimOutcome { rows, error: None })
}

/// The p-quantile (p in [0, 1]) of a sample: its `round((n − 1)·p)`-th
/// smallest value, the rank convention of every percentile tandem reports
/// (the summaries' histograms use it to their 0.1 % bin resolution). Sorts
/// `values` in place; NaN for an empty sample.
pub fn percentile(values: &mut [f64], p: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(f64::total_cmp);
    values[((values.len() - 1) as f64 * p.clamp(0.0, 1.0)).round() as usize]
}

/// Cycle-time statistics, µs.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct CycleTimes {
    /// Median.
    pub median: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Maximum.
    pub max: f64,
}

/// The `summary.json` of a run.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Controller name.
    pub controller: String,
    /// Number of logged steps.
    pub steps: usize,
    /// Simulated time reached, s.
    pub time_reached: f64,
    /// max ‖e‖ over the run (NaN if any logged ‖e‖ is NaN).
    pub tracking_error_max: f64,
    /// ‖e‖ at the last step.
    pub tracking_error_final: f64,
    /// max ‖e‖ for t > transient_time.
    pub tracking_error_max_after_transient: Option<f64>,
    /// 3 / min(W), s.
    pub transient_time: f64,
    /// Smallest signed distance over the pairs (robot–obstacle and the
    /// declared self-collision pairs), m (null without pairs).
    pub min_obstacle_distance: Option<f64>,
    /// Smallest joint-limit margin (null without finite limits).
    pub min_joint_limit_margin: Option<f64>,
    /// Largest sideways-slip residual, m/s.
    pub nonholonomic_residual_max: f64,
    /// Mean w on the task rows.
    pub manipulability_mean: f64,
    /// Minimum w on the task rows.
    pub manipulability_min: f64,
    /// Mean w_a.
    pub arm_manipulability_mean: f64,
    /// Minimum w_a.
    pub arm_manipulability_min: f64,
    /// Number of steps per controller status.
    pub status_counts: BTreeMap<String, usize>,
    /// Control-cycle wall times, µs (median and p99 to 0.1 %, see
    /// [`SummaryAccumulator`]).
    pub cycle_time_us: CycleTimes,
    /// QP: number of logged cycles that called Clarabel.
    pub solver_cycles: usize,
    /// QP: wall times of those cycles, µs (null when none).
    pub solver_cycle_time_us: Option<CycleTimes>,
    /// QP: the worst residual of each part of the certificate over the
    /// cycles that have one (null for the other laws).
    pub certificate_worst: Option<Certificate>,
    /// QP: number of fallback cycles per kind of row they do not satisfy.
    pub unmet_rows: BTreeMap<String, usize>,
    /// Number of steps at which the controller reported that it is stuck.
    pub stuck_steps: usize,
    /// The time from which the controller reported stuck at every step to
    /// the end of the run (null when the last step is not stuck), s.
    pub stuck_since: Option<f64>,
    /// QP: steps at which row candidates within the influence distance got
    /// no obstacle row, and the largest number left without one.
    pub rowless_steps: usize,
    /// See `rowless_steps`.
    pub rowless_max: usize,
    /// Final configuration.
    pub final_q: Vec<f64>,
    /// Why the run stopped early or failed (null when it completed).
    pub error: Option<String>,
    /// The step at which it stopped or failed (null when it completed).
    pub error_step: Option<usize>,
    /// The time of that step, s (null when it completed).
    pub error_time: Option<f64>,
}

/// NaN-propagating maximum (`f64::max` drops a NaN).
fn nan_max(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() { f64::NAN } else { a.max(b) }
}

/// NaN-propagating minimum.
fn nan_min(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() { f64::NAN } else { a.min(b) }
}

/// A fixed-size histogram of cycle times on a logarithmic grid: bins of
/// relative width 0.1 % from 1 ns to 10⁹ µs (27 632 bins). Percentiles are
/// read as the centre of their bin (within 0.05 % of the exact order
/// statistic), clamped to the exact extremes.
#[derive(Debug, Clone)]
struct TimeHistogram {
    counts: Vec<u32>,
    n: usize,
    min: f64,
    max: f64,
}

impl TimeHistogram {
    const LOW: f64 = 1e-3;
    const RATIO: f64 = 1.001;
    const BINS: usize = 27_632;

    fn new() -> Self {
        TimeHistogram {
            counts: vec![0; Self::BINS],
            n: 0,
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
        }
    }

    fn bin(x: f64) -> usize {
        if x.is_nan() || x <= Self::LOW {
            return 0;
        }
        ((x / Self::LOW).ln() / Self::RATIO.ln())
            .floor()
            .min((Self::BINS - 1) as f64) as usize
    }

    fn push(&mut self, x: f64) {
        let b = Self::bin(x);
        self.counts[b] = self.counts[b].saturating_add(1);
        self.n += 1;
        self.min = nan_min(self.min, x);
        self.max = nan_max(self.max, x);
    }

    /// The ((n − 1)·p).round()-th smallest value, to the bin's resolution.
    fn percentile(&self, p: f64) -> f64 {
        if self.n == 0 {
            return f64::NAN;
        }
        let idx = ((self.n - 1) as f64 * p).round() as usize;
        let mut seen = 0usize;
        for (b, &c) in self.counts.iter().enumerate() {
            seen += c as usize;
            if seen > idx {
                let centre = Self::LOW * Self::RATIO.powf(b as f64 + 0.5);
                return centre.clamp(self.min, self.max);
            }
        }
        self.max
    }

    fn times(&self) -> Option<CycleTimes> {
        (self.n > 0).then(|| CycleTimes {
            median: self.percentile(0.5),
            p99: self.percentile(0.99),
            max: self.max,
        })
    }
}

/// The [`Summary`] computed online, one row at a time, in memory that does
/// not grow with the run length; [`Summary::from_rows`] is this accumulator
/// fed with every row, so the two give the same numbers.
#[derive(Debug, Clone)]
pub struct SummaryAccumulator {
    transient: f64,
    steps: usize,
    last_t: f64,
    error_max: f64,
    error_final: f64,
    error_after: Option<f64>,
    min_distance: Option<f64>,
    min_margin: Option<f64>,
    residual_max: f64,
    w_sum: f64,
    w_min: f64,
    wa_sum: f64,
    wa_min: f64,
    status_counts: BTreeMap<&'static str, usize>,
    cycle: TimeHistogram,
    solver: TimeHistogram,
    certificate: Option<Certificate>,
    unmet_rows: BTreeMap<String, usize>,
    stuck_steps: usize,
    stuck_since: Option<f64>,
    rowless_steps: usize,
    rowless_max: usize,
    final_q: Vec<f64>,
}

impl SummaryAccumulator {
    /// An empty accumulator for a task (its gains set the transient time).
    pub fn new(task: &Task) -> Self {
        SummaryAccumulator {
            transient: 3.0 / task.min_gain(),
            steps: 0,
            last_t: 0.0,
            error_max: 0.0,
            error_final: f64::NAN,
            error_after: None,
            min_distance: None,
            min_margin: None,
            residual_max: 0.0,
            w_sum: 0.0,
            w_min: f64::INFINITY,
            wa_sum: 0.0,
            wa_min: f64::INFINITY,
            status_counts: BTreeMap::new(),
            cycle: TimeHistogram::new(),
            solver: TimeHistogram::new(),
            certificate: None,
            unmet_rows: BTreeMap::new(),
            stuck_steps: 0,
            stuck_since: None,
            rowless_steps: 0,
            rowless_max: 0,
            final_q: Vec::new(),
        }
    }

    /// Adds one logged row.
    pub fn push(&mut self, r: &LogRow) {
        if r.rowless > 0 {
            self.rowless_steps += 1;
            self.rowless_max = self.rowless_max.max(r.rowless);
        }
        self.steps += 1;
        self.last_t = r.t;
        self.error_max = nan_max(self.error_max, r.error_norm);
        self.error_final = r.error_norm;
        if r.t > self.transient {
            self.error_after = Some(self.error_after.map_or(r.error_norm, |m| nan_max(m, r.error_norm)));
        }
        if let Some(d) = r.min_distance {
            self.min_distance = Some(self.min_distance.map_or(d, |m| nan_min(m, d)));
        }
        if let Some(d) = r.min_joint_margin {
            self.min_margin = Some(self.min_margin.map_or(d, |m| nan_min(m, d)));
        }
        self.residual_max = nan_max(self.residual_max, r.nonholonomic_residual);
        self.w_sum += r.manipulability;
        self.w_min = nan_min(self.w_min, r.manipulability);
        self.wa_sum += r.arm_manipulability;
        self.wa_min = nan_min(self.wa_min, r.arm_manipulability);
        *self.status_counts.entry(r.status).or_insert(0) += 1;
        self.cycle.push(r.cycle_us);
        if r.solver_iterations.is_some() {
            self.solver.push(r.cycle_us);
        }
        if let Some(c) = r.certificate {
            self.certificate = Some(self.certificate.map_or(c, |w| w.worst(&c)));
        }
        if !r.unmet.none() {
            *self.unmet_rows.entry(r.unmet.names()).or_insert(0) += 1;
        }
        if r.stuck {
            self.stuck_steps += 1;
            self.stuck_since.get_or_insert(r.t);
        } else {
            self.stuck_since = None;
        }
        self.final_q.clear();
        self.final_q.extend_from_slice(&r.q);
    }

    /// Number of rows pushed.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The summary of the rows pushed; `error` is why the run stopped, and
    /// `dt` gives the time of the step that could not be completed when the
    /// error does not say (a controller or integration error).
    pub fn finish(&self, scenario: &str, controller: &str, error: Option<&Error>, dt: f64) -> Summary {
        let n = self.steps.max(1) as f64;
        let (error_step, error_time) = match error.map(Error::root) {
            None => (None, None),
            Some(Error::RunFailed { step, time, .. }) => (Some(*step), Some(*time)),
            Some(_) => (Some(self.steps), Some(self.steps as f64 * dt)),
        };
        Summary {
            scenario: scenario.to_string(),
            controller: controller.to_string(),
            steps: self.steps,
            time_reached: self.last_t,
            tracking_error_max: self.error_max,
            tracking_error_final: self.error_final,
            tracking_error_max_after_transient: self.error_after,
            transient_time: self.transient,
            min_obstacle_distance: self.min_distance,
            min_joint_limit_margin: self.min_margin,
            nonholonomic_residual_max: self.residual_max,
            manipulability_mean: self.w_sum / n,
            manipulability_min: self.w_min,
            arm_manipulability_mean: self.wa_sum / n,
            arm_manipulability_min: self.wa_min,
            status_counts: self.status_counts.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
            cycle_time_us: self.cycle.times().unwrap_or(CycleTimes {
                median: f64::NAN,
                p99: f64::NAN,
                max: f64::NAN,
            }),
            solver_cycles: self.solver.n,
            solver_cycle_time_us: self.solver.times(),
            certificate_worst: self.certificate,
            unmet_rows: self.unmet_rows.clone(),
            stuck_steps: self.stuck_steps,
            stuck_since: self.stuck_since,
            rowless_steps: self.rowless_steps,
            rowless_max: self.rowless_max,
            final_q: self.final_q.clone(),
            error: error.map(|e| e.to_string()),
            error_step,
            error_time,
        }
    }
}

impl Summary {
    /// Summarises logged rows (see [`SummaryAccumulator`]).
    pub fn from_rows(scenario: &str, controller: &str, task: &Task, rows: &[LogRow], error: Option<&Error>) -> Self {
        let mut acc = SummaryAccumulator::new(task);
        for r in rows {
            acc.push(r);
        }
        let dt = if rows.len() >= 2 { rows[1].t - rows[0].t } else { 0.0 };
        acc.finish(scenario, controller, error, dt)
    }
}
