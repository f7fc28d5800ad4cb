//! The next-step distance check ([`NextStepCheck`],
//! docs/qp.md#the-next-step-distance-check): a command keeps the distance
//! its obstacle rows stand for at the configuration it leads to, or it is
//! solved again with rows at the predicted witnesses, or it says it does
//! not.
//!
//! The rows are first-order: each bounds the rate of one witness pair at
//! the current configuration. Over a step the witnesses move (a box face
//! turning against a table brings another corner forward), the platform
//! turns (a point's path is an arc, not its tangent), obstacles move. The
//! check measures what the rows cannot: the exact distance of every pair
//! that could lose distance in the step, at the configuration that the
//! zero-order-hold step of the command reaches.
//!
//! A pair fails when its predicted distance `d⁺` is below
//! `min(d_s − tol, d)`. Each failing pair's predicted witness — the robot
//! point (and, for a self pair, the other body's point) carried back to
//! the current configuration as a body-fixed point, with the predicted
//! normal n — gives a row linearised at the command u:
//!
//! ```text
//!  d⁺ + dt · g (u' − u) ≥ d_goal,   g = nᵀ J̄_pt,   d_goal = min(d_s − tol, d) + tol/2
//!  ⇔  −g u' ≤ (d⁺ − d_goal)/dt − g u
//! ```
//!
//! (a Gauss–Newton step on the predicted distance; face to face the
//! witness is the deepest manifold point, a corner, whose path the turning
//! platform actually moves), in one of the
//! [`PREDICTION_ROWS`] kept after the obstacle rows; the QP is solved again
//! with it, at most `rounds` times. A pair keeps its slot across rounds
//! (its row is re-linearised at the new command). Cost: one integration,
//! one forward kinematics and one exact query per checked pair; a round
//! adds a QP solve.
//!
//! The fallback QPs that keep every damper row (soft task, no acceleration
//! limit) are corrected the same way. A state with a pair already nearer
//! than `d_s − state_tolerance` gives no `solved` command: the robot does
//! not keep its distance there, whatever the command.
//!
//! Which pairs are checked: a pair whose distance now exceeds `d_s` by more
//! than what its two sides can cover in the step cannot end below `d_s`.
//! The bound is the largest travel of any point of any robot body between
//! the two configurations ([`CollisionWorld::body_travel`]), twice (both
//! sides of a self pair), plus the fastest obstacle's motion. Pairs beyond
//! the world's cutoff are not reported; if the bound reaches the cutoff the
//! command is not proved.

use nalgebra::Matrix3xX;

use super::*;
use crate::collision::{MAX_QUERY_DISTANCE, PairTarget, PredictedPair};
use crate::kinematics::Kinematics;

/// A corrective row aims this fraction of the tolerance above the required
/// distance: a linearised step that falls short of its aim by up to half
/// still ends above the requirement.
const GOAL_MARGIN: f64 = 0.5;

/// The next-step check's working memory (allocated at construction).
#[derive(Debug)]
pub(super) struct NextStep {
    /// Kinematics at the predicted configuration.
    kin: Kinematics,
    q_next: Vec<f64>,
    /// Failing pairs of the last prediction, worst first: report index,
    /// prediction, required distance, shortfall.
    failing: Vec<(usize, PredictedPair, f64, f64)>,
    /// Pair of each filled prediction row.
    slots: Vec<(usize, PairTarget, usize)>,
    /// The first prediction row.
    row0: usize,
    jp_a: Matrix3xX<f64>,
    jp_b: Matrix3xX<f64>,
    /// The command before the first round, with what certifies it.
    u: Vec<f64>,
    lambda: Vec<f64>,
    nu: Vec<f64>,
    certificate: Certificate,
    solved_by: SolvedBy,
    attempt: (bool, Selection),
    /// Worst shortfall and least margin of the last prediction (m).
    shortfall: f64,
    margin: f64,
    /// Re-solves of the last cycle.
    rounds: usize,
}

impl NextStep {
    pub(super) fn new(robot: &MobileManipulator, row0: usize, n_in: usize, m: usize) -> Self {
        let n_eta = robot.n_eta();
        NextStep {
            kin: Kinematics::new(robot),
            q_next: vec![0.0; robot.nq()],
            failing: Vec::with_capacity(PREDICTION_ROWS),
            slots: Vec::with_capacity(PREDICTION_ROWS),
            row0,
            jp_a: Matrix3xX::zeros(n_eta),
            jp_b: Matrix3xX::zeros(n_eta),
            u: vec![0.0; robot.n_u()],
            lambda: vec![0.0; n_in],
            nu: vec![0.0; m],
            certificate: Certificate::default(),
            solved_by: SolvedBy::Fallback,
            attempt: (false, Selection::All),
            shortfall: 0.0,
            margin: f64::INFINITY,
            rounds: 0,
        }
    }
}

impl QpController {
    /// Empties the prediction rows (inactive, `0 ≤ 1`); each cycle starts
    /// without them.
    pub(super) fn clear_prediction_rows(&mut self) {
        let n_u = self.u_prev.len();
        let Some(ns) = self.next.as_mut() else {
            return;
        };
        ns.slots.clear();
        for r in ns.row0..ns.row0 + PREDICTION_ROWS {
            self.g[r * n_u..(r + 1) * n_u].iter_mut().for_each(|v| *v = 0.0);
            self.h[r] = 1.0;
            self.h_free[r] = 1.0;
            self.h_box[r] = f64::INFINITY;
            self.box_rows[r] = false;
            self.damper_tight[r] = false;
        }
    }

    /// Predicts the step of the current command and measures every pair
    /// that could lose distance in it; returns the worst shortfall (m; ≤ 0
    /// when every checked pair keeps its required distance) and keeps the
    /// failing pairs, worst first.
    fn predict(&mut self, check: NextStepCheck, o: ObstacleDamper) -> Result<f64> {
        let dt = check.period;
        let ns = self.next.as_mut().expect("the check has its memory");
        let robot = self.tr.kin.robot();
        robot.integrate(self.tr.kin.q(), &self.cmd.u, dt, &mut ns.q_next)?;
        ns.kin.update(&ns.q_next)?;
        let world = &mut self.tr.world;
        let travel = 2.0 * world.body_travel(&self.tr.kin, &ns.kin) + world.max_obstacle_speed() * dt;
        ns.failing.clear();
        let (mut worst, mut margin) = (f64::NEG_INFINITY, f64::INFINITY);
        if o.stopping + travel >= world.cutoff() {
            // Pairs beyond the cutoff are not reported: they could come
            // within d_s unseen.
            worst = f64::INFINITY;
        }
        for i in 0..world.reports().len() {
            let d_now = world.reports()[i].distance;
            if d_now > o.stopping + travel {
                continue;
            }
            let pred = world.predicted_distance(&ns.kin, i, dt)?;
            let d_next = pred.map_or(MAX_QUERY_DISTANCE, |p| p.distance);
            let required = (o.stopping - check.tolerance).min(d_now);
            let shortfall = required - d_next;
            worst = worst.max(shortfall);
            margin = margin.min(d_next - required);
            if shortfall > 0.0
                && let Some(p) = pred
            {
                // Keep the PREDICTION_ROWS worst, worst first.
                let at = ns
                    .failing
                    .iter()
                    .position(|f| f.3 < shortfall)
                    .unwrap_or(ns.failing.len());
                if at < PREDICTION_ROWS {
                    if ns.failing.len() == PREDICTION_ROWS {
                        ns.failing.pop();
                    }
                    ns.failing.insert(at, (i, p, required, shortfall));
                }
            }
        }
        if worst == f64::NEG_INFINITY {
            worst = 0.0;
        }
        ns.shortfall = worst;
        ns.margin = margin;
        Ok(worst)
    }

    /// Writes the row of each failing pair (module docs) into its
    /// prediction slot.
    fn add_prediction_rows(&mut self, check: NextStepCheck) -> Result<()> {
        let n_u = self.u_prev.len();
        let n_eta = self.tr.kin.robot().n_eta();
        let dt = check.period;
        let ns = self.next.as_mut().expect("the check has its memory");
        let world = &self.tr.world;
        let kin = &self.tr.kin;
        for f in 0..ns.failing.len() {
            let (i, p, required, _) = ns.failing[f];
            let rep = &world.reports()[i];
            let key = (rep.robot_body, rep.target, rep.element);
            let slot = match ns.slots.iter().position(|s| *s == key) {
                Some(s) => s,
                None if ns.slots.len() < PREDICTION_ROWS => {
                    ns.slots.push(key);
                    ns.slots.len() - 1
                }
                None => continue,
            };
            // The predicted witness as a body-fixed point, carried back to
            // the current configuration.
            let back = |body: crate::kinematics::Body, point: &nalgebra::Vector3<f64>| match (
                kin.body_frame(body),
                ns.kin.body_frame(body),
            ) {
                (Some(now), Some(next)) => {
                    now.transform_point(&next.inverse_transform_point(&nalgebra::Point3::from(*point)))
                        .coords
                }
                _ => *point,
            };
            let bodies = world.bodies();
            let a = bodies[rep.robot_body].body;
            kin.point_jacobian_into(a, &back(a, &p.point_robot), &mut ns.jp_a)?;
            let other = match rep.target {
                PairTarget::Body(b) => {
                    let b = bodies[b].body;
                    kin.point_jacobian_into(b, &back(b, &p.point_other), &mut ns.jp_b)?;
                    true
                }
                PairTarget::Obstacle(_) => false,
            };
            let r = ns.row0 + slot;
            let g = &mut self.g[r * n_u..(r + 1) * n_u];
            let mut gu = 0.0;
            for (c, (gc, uc)) in g.iter_mut().zip(&self.cmd.u).enumerate() {
                let rate = if c < n_eta {
                    let mut v = p.normal.dot(&ns.jp_a.column(c));
                    if other {
                        v -= p.normal.dot(&ns.jp_b.column(c));
                    }
                    v
                } else {
                    0.0
                };
                *gc = -rate;
                gu += rate * uc;
            }
            let goal = required + GOAL_MARGIN * check.tolerance;
            self.h[r] = (p.witness_distance - goal) / dt - gu;
            self.h_free[r] = self.h[r];
            self.h_box[r] = f64::INFINITY;
            self.box_rows[r] = false;
            self.damper_tight[r] = true;
        }
        Ok(())
    }

    /// The check of the cycle's command (module docs): keeps `status`, or
    /// re-solves with prediction rows, or reports the command unproved. A
    /// fallback QP that keeps every damper row (`fallback_soft_task`,
    /// `fallback_no_acceleration_limit`) is corrected the same way; any
    /// other fallback, and one that stays short, lists `distance` unmet.
    pub(super) fn check_next_step(&mut self, status: ControlStatus) -> Result<ControlStatus> {
        let (Some(check), Some(o)) = (self.settings.next_step, self.settings.obstacles) else {
            return Ok(status);
        };
        if self.next.is_none() {
            return Ok(status);
        }
        let mut worst = self.predict(check, o)?;
        self.next.as_mut().expect("checked").rounds = 0;
        // A pair already nearer than d_s − state tolerance: the robot is not
        // keeping its distance at this state, whatever the command.
        let deficit = self.tr.world.reports().iter().fold(f64::NEG_INFINITY, |m, r| {
            m.max(o.stopping - check.state_tolerance - r.distance)
        });
        let unproved = |status: ControlStatus, shortfall: f64| match status {
            ControlStatus::FellBack {
                fallback,
                reason,
                mut unmet,
            } => {
                unmet.distance = true;
                ControlStatus::FellBack {
                    fallback,
                    reason,
                    unmet,
                }
            }
            ControlStatus::Solved | ControlStatus::Feasible => ControlStatus::DistanceUnproved { shortfall },
            other => other,
        };
        if worst <= 0.0 {
            return Ok(if deficit > 0.0 {
                unproved(status, deficit)
            } else {
                status
            });
        }
        let selection = match status {
            ControlStatus::Solved
            | ControlStatus::Feasible
            | ControlStatus::FellBack {
                fallback: Fallback::SoftTask,
                ..
            } => Selection::All,
            ControlStatus::FellBack {
                fallback: Fallback::NoAccelerationLimit,
                ..
            } => Selection::NoAcceleration,
            other => return Ok(unproved(other, worst)),
        };
        {
            let ns = self.next.as_mut().expect("checked");
            ns.u.copy_from_slice(&self.cmd.u);
            ns.lambda.copy_from_slice(&self.lambda);
            ns.nu.copy_from_slice(&self.nu);
            ns.certificate = self.certificate;
            ns.solved_by = self.solved_by;
            ns.attempt = self.last_attempt;
        }
        let (soft, _) = self.last_attempt;
        let mut answered = false;
        for round in 0..check.rounds {
            self.add_prediction_rows(check)?;
            self.next.as_mut().expect("checked").rounds = round + 1;
            let mut attempt = self.attempt(soft, selection);
            if !attempt.answered() && self.settings.solver.backend == Backend::Clarabel {
                // A correction row next to the obstacle row of the same
                // corner is nearly parallel to it: the interior point may
                // miss the certificate where the active-set method, which
                // handles such degenerate rows, finds the minimiser.
                self.settings.solver.backend = Backend::ActiveSet;
                attempt = self.attempt(soft, selection);
                self.settings.solver.backend = Backend::Clarabel;
            }
            let corrected = match (attempt, status) {
                (Attempt::Failed(_), _) => {
                    answered = false;
                    break;
                }
                (Attempt::Certified, ControlStatus::Solved | ControlStatus::Feasible) => {
                    if self.settings.priorities == Priorities::Strict && !self.tasks.is_empty() {
                        self.second_level(Selection::All);
                    }
                    ControlStatus::Solved
                }
                (Attempt::Feasible, ControlStatus::Solved | ControlStatus::Feasible) => ControlStatus::Feasible,
                (_, ControlStatus::FellBack { fallback, reason, .. }) => ControlStatus::FellBack {
                    fallback,
                    reason,
                    unmet: self.unmet(),
                },
                (_, other) => other,
            };
            answered = true;
            worst = self.predict(check, o)?;
            if worst <= 0.0 {
                return Ok(if deficit > 0.0 {
                    unproved(corrected, deficit)
                } else {
                    corrected
                });
            }
        }
        if !answered {
            // The corrected rows have no answer: the first command, which
            // holds every row it was given without them.
            let ns = self.next.as_mut().expect("checked");
            self.cmd.u.copy_from_slice(&ns.u);
            self.lambda.copy_from_slice(&ns.lambda);
            self.nu.copy_from_slice(&ns.nu);
            self.certificate = ns.certificate;
            self.solved_by = ns.solved_by;
            self.last_attempt = ns.attempt;
            self.clear_prediction_rows();
            worst = self.predict(check, o)?;
        }
        Ok(unproved(status, worst.max(deficit)))
    }

    /// The least predicted margin `d⁺ − min(d_s − tol, d)` over the pairs
    /// the last check measured (m; `None` when no check ran or no pair was
    /// near enough to be measured).
    pub(super) fn next_step_margin(&self) -> Option<f64> {
        self.next
            .as_ref()
            .filter(|_| self.settings.next_step.is_some() && self.settings.obstacles.is_some())
            .map(|n| n.margin)
            .filter(|m| m.is_finite())
    }

    /// Re-solves of the last cycle's check.
    pub(super) fn next_step_rounds(&self) -> usize {
        self.next.as_ref().map_or(0, |n| n.rounds)
    }

    /// Worst shortfall of the last check (m; ≤ 0 when proved).
    pub(super) fn next_step_shortfall(&self) -> f64 {
        self.next.as_ref().map_or(0.0, |n| n.shortfall)
    }
}
