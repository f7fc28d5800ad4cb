//! The inequality rows `G u ≤ h` of a cycle: their fixed layout, their
//! values from the settings, the kinematics and the distances, and the
//! checks of a command against them.

use super::*;

/// What one inequality row constrains.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Row {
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
    /// A row of the limit `limit` added through the contract (its rows are
    /// consecutive).
    User { limit: usize },
}

impl QpController {
    pub(super) fn fill_inequalities(&mut self) -> Result<()> {
        let robot = self.tr.kin.robot();
        let n_u = self.u_prev.len();
        let dm = robot.platform().mobility();
        let n_eta = robot.n_eta();
        let q = self.tr.kin.q();
        self.g.iter_mut().for_each(|v| *v = 0.0);
        self.active_dampers = 0;
        let so = robot.steering_offset();
        let ds = robot.platform().steerability();
        // The pairs of the k obstacle rows: the world's reports (the pairs
        // within its cutoff) in order when there are at most k, else the k
        // closest, nearest first (no allocation whatever the world's size).
        self.pairs_filled = self.tr.world.closest_rows(&mut self.pair_order);
        self.rowless = 0;
        if let Some(o) = &self.settings.obstacles {
            let world = &self.tr.world;
            let within = (0..world.n_row_entries())
                .filter(|&i| world.row_entry(i).distance < o.influence)
                .count();
            let rowed = self.pair_order[..self.pairs_filled]
                .iter()
                .filter(|&&i| world.row_entry(i).distance < o.influence)
                .count();
            self.rowless = within - rowed;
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
                // Filled below, one limit at a time.
                Row::User { .. } => {}
                Row::Obstacle { slot } => {
                    let o = self.settings.obstacles.expect("obstacle rows exist only with dampers");
                    self.box_rows[r] = false;
                    self.h_box[r] = f64::INFINITY;
                    let Some(&pair) = self.pair_order[..self.pairs_filled].get(slot) else {
                        // No pair for this row: inactive.
                        self.damper_tight[r] = false;
                        self.h[r] = 1.0;
                        self.h_free[r] = 1.0;
                        continue;
                    };
                    let rep = self.tr.world.row_entry(pair);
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
        self.clear_prediction_rows();
        let ctx = CycleContext {
            robot: self.tr.kin.robot(),
            q: self.tr.kin.q(),
            kinematics: &self.tr.kin,
            target: &self.tr.target,
            world: &self.tr.world,
        };
        for (limit, &(r0, k)) in self.limits.iter_mut().zip(&self.limit_rows) {
            let g = &mut self.g[r0 * n_u..(r0 + k) * n_u];
            let h = &mut self.h[r0..r0 + k];
            limit.fill(&ctx, g, h)?;
            for r in r0..r0 + k {
                // A row with h = +inf does not apply; NaN or −inf is an error
                // of the limit, not a row the QP could satisfy.
                if self.h[r] == f64::INFINITY {
                    self.g[r * n_u..(r + 1) * n_u].iter_mut().for_each(|v| *v = 0.0);
                    self.h[r] = 1.0;
                }
                let gr = &self.g[r * n_u..(r + 1) * n_u];
                if let Some((i, v)) = gr
                    .iter()
                    .chain(std::iter::once(&self.h[r]))
                    .enumerate()
                    .find(|(_, v)| !v.is_finite())
                {
                    return Err(crate::error::Error::NonFinite {
                        what: format!("row {} of limit '{}' (G then h)", r - r0, limit.name()),
                        index: i,
                        value: *v,
                    });
                }
                let active = gr.iter().any(|v| *v != 0.0);
                self.h_free[r] = self.h[r];
                self.h_box[r] = f64::INFINITY;
                self.box_rows[r] = false;
                self.damper_tight[r] = active;
            }
        }
        Ok(())
    }

    /// `max_r (G_r u − h_r)` for the current command, and the binding count.
    pub(super) fn check_rows(&mut self) -> f64 {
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
            let damper =
                matches!(row, Row::Box { .. } | Row::Obstacle { .. } | Row::User { .. }) && self.damper_tight[r];
            if damper && g.iter().any(|v| *v != 0.0) && viol.abs() <= ROW_TOLERANCE {
                self.binding_dampers += 1;
            }
        }
        if self.rows.is_empty() { 0.0 } else { worst }
    }

    /// The kinds of rows (with the parts of each box bound, and the
    /// acceleration limit) that the command does not satisfy, to
    /// [`Certificate::PRIMAL_TOLERANCE`] on normalised rows.
    pub(super) fn unmet(&self) -> RowKinds {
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
                Row::Obstacle { .. } | Row::User { .. } => {
                    let bad = if norm == 0.0 {
                        self.h[r] < 0.0 || self.h[r].is_nan()
                    } else {
                        !holds(v - self.h[r], tol * norm)
                    };
                    if matches!(row, Row::User { .. }) {
                        k.user |= bad;
                    } else {
                        k.obstacles |= bad;
                    }
                }
            }
        }
        k
    }
}
