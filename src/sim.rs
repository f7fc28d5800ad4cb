//! Closed-loop simulation, per-step logs and run summaries (SPEC §6.5, §9).
//!
//! Each step k at `t_k = k·dt` calls the controller once at the measured q_k
//! (this call is the timed "control cycle"), logs the state, and integrates
//! `q̇ = S(q) u`:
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
//! A state that becomes non-finite, or a controller error, stops the run;
//! the rows logged so far are kept and the error is returned with them.

use std::collections::BTreeMap;
use std::time::Instant;

use nalgebra::Vector3;
use serde::Serialize;

use crate::collision::CollisionWorld;
use crate::control::{Certificate, ControlStatus, Controller, Diagnostics, QpFailure, RowKinds};
use crate::error::{Error, Result};
use crate::kinematics::{Kinematics, TaskRows};
use crate::model::MobileManipulator;
use crate::task::Task;
use crate::trajectory::Reference;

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
    /// Wall time of the control cycle at this step, µs.
    pub cycle_us: f64,
}

/// Evaluates the logged quantities of a state independently of the controller.
#[derive(Debug, Clone)]
pub struct Monitor {
    kin: Kinematics,
    task: Task,
    reference: Reference,
    world: Option<CollisionWorld>,
    e: Vec<f64>,
    b: Vec<f64>,
}

impl Monitor {
    /// A monitor for a task and reference; `world` gives distances.
    pub fn new(robot: &MobileManipulator, task: Task, reference: Reference, world: Option<CollisionWorld>) -> Self {
        let m = task.dim();
        Monitor {
            kin: Kinematics::new(robot),
            task,
            reference,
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

    fn fill(&mut self, q: &[f64], t: f64, row: &mut LogRow) -> Result<()> {
        self.kin.update(q)?;
        let r = self.reference.sample(t);
        self.task.evaluate(&self.kin, &r, &mut self.e, &mut self.b);
        self.task.location(&self.kin, &mut row.xi);
        self.task.reference_location(&r, &mut row.xi_ref);
        row.error_norm = self.e.iter().map(|v| v * v).sum::<f64>().sqrt();
        row.manipulability = self.kin.manipulability(self.task.rows());
        row.arm_manipulability = self.kin.arm_manipulability(self.task.rows());
        row.min_distance = match self.world.as_mut() {
            Some(w) => {
                w.update(&self.kin, t)?;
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
/// logged (e.g. to stream a CSV file).
pub fn simulate(
    controller: &mut dyn Controller,
    monitor: &mut Monitor,
    q0: &[f64],
    settings: &SimSettings,
    sink: &mut dyn FnMut(&LogRow),
) -> Result<SimOutcome> {
    settings.validate()?;
    let robot = controller.robot().clone();
    robot.check_q(q0)?;
    let (nq, nu, m) = (robot.nq(), robot.n_u(), monitor.task.dim());
    let nx = controller.state().len();
    let dt = settings.dt;
    let n_steps = (settings.duration / dt).round() as usize;
    let mut rows = Vec::with_capacity(n_steps + 1);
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

    // Evaluates the control at (q, x, t): writes u and the state rate.
    fn eval(
        c: &mut dyn Controller,
        q: &[f64],
        x: &[f64],
        t: f64,
        u: &mut [f64],
        xr: &mut [f64],
    ) -> Result<(ControlStatus, Diagnostics)> {
        if !x.is_empty() {
            c.set_state(x);
        }
        let cmd = c.control(q, t)?;
        u.copy_from_slice(&cmd.u);
        xr.copy_from_slice(&cmd.state_rate);
        Ok((cmd.status, cmd.diagnostics))
    }

    for k in 0..=n_steps {
        let t = k as f64 * dt;
        let start = Instant::now();
        let (status, diagnostics) = match eval(controller, &q, &x, t, &mut u, &mut xrate) {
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
            cycle_us,
        };
        if let Err(e) = monitor.fill(&q, t, &mut row) {
            return Ok(SimOutcome { rows, error: Some(e) });
        }
        sink(&row);
        rows.push(row);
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
                    eval(controller, &stage_q, &stage_x, t + tt * dt, &mut u, &mut xrate)?;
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
        q.copy_from_slice(&qn);
        last_residual = residual(&robot, &q_prev, &q, dt);
    }
    Ok(SimOutcome { rows, error: None })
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
    /// max ‖e‖ over the run.
    pub tracking_error_max: f64,
    /// ‖e‖ at the last step.
    pub tracking_error_final: f64,
    /// max ‖e‖ for t > transient_time.
    pub tracking_error_max_after_transient: Option<f64>,
    /// 3 / min(W), s.
    pub transient_time: f64,
    /// Smallest signed robot–obstacle distance, m (null without obstacles).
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
    /// Control-cycle wall times, µs.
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
    /// Final configuration.
    pub final_q: Vec<f64>,
    /// Why the run stopped early (null when it completed).
    pub error: Option<String>,
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let idx = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[idx]
}

impl Summary {
    /// Summarises logged rows.
    pub fn from_rows(scenario: &str, controller: &str, task: &Task, rows: &[LogRow], error: Option<&Error>) -> Self {
        let transient = 3.0 / task.min_gain();
        let fold = |f: &dyn Fn(&LogRow) -> f64, init: f64, op: fn(f64, f64) -> f64| rows.iter().map(f).fold(init, op);
        let n = rows.len().max(1) as f64;
        let mut times: Vec<f64> = rows.iter().map(|r| r.cycle_us).collect();
        times.sort_by(f64::total_cmp);
        let mut solver_times: Vec<f64> = rows
            .iter()
            .filter(|r| r.solver_iterations.is_some())
            .map(|r| r.cycle_us)
            .collect();
        solver_times.sort_by(f64::total_cmp);
        let cycle_times = |t: &[f64]| CycleTimes {
            median: percentile(t, 0.5),
            p99: percentile(t, 0.99),
            max: t.last().copied().unwrap_or(f64::NAN),
        };
        let mut status_counts = BTreeMap::new();
        let mut unmet_rows = BTreeMap::new();
        for r in rows {
            *status_counts.entry(r.status.to_string()).or_insert(0) += 1;
            if !r.unmet.none() {
                *unmet_rows.entry(r.unmet.names()).or_insert(0) += 1;
            }
        }
        let after: Vec<f64> = rows.iter().filter(|r| r.t > transient).map(|r| r.error_norm).collect();
        Summary {
            scenario: scenario.to_string(),
            controller: controller.to_string(),
            steps: rows.len(),
            time_reached: rows.last().map_or(0.0, |r| r.t),
            tracking_error_max: fold(&|r| r.error_norm, 0.0, f64::max),
            tracking_error_final: rows.last().map_or(f64::NAN, |r| r.error_norm),
            tracking_error_max_after_transient: after.iter().copied().reduce(f64::max),
            transient_time: transient,
            min_obstacle_distance: rows.iter().filter_map(|r| r.min_distance).reduce(f64::min),
            min_joint_limit_margin: rows.iter().filter_map(|r| r.min_joint_margin).reduce(f64::min),
            nonholonomic_residual_max: fold(&|r| r.nonholonomic_residual, 0.0, f64::max),
            manipulability_mean: rows.iter().map(|r| r.manipulability).sum::<f64>() / n,
            manipulability_min: fold(&|r| r.manipulability, f64::INFINITY, f64::min),
            arm_manipulability_mean: rows.iter().map(|r| r.arm_manipulability).sum::<f64>() / n,
            arm_manipulability_min: fold(&|r| r.arm_manipulability, f64::INFINITY, f64::min),
            status_counts,
            cycle_time_us: cycle_times(&times),
            solver_cycles: solver_times.len(),
            solver_cycle_time_us: (!solver_times.is_empty()).then(|| cycle_times(&solver_times)),
            certificate_worst: rows.iter().filter_map(|r| r.certificate).reduce(|a, b| a.worst(&b)),
            unmet_rows,
            final_q: rows.last().map_or_else(Vec::new, |r| r.q.clone()),
            error: error.map(|e| e.to_string()),
        }
    }
}
