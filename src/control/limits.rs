//! Limits of the QP ([`QpLimit`]): the controller's own row kinds written
//! through the contract — the velocity box, the wheel speeds, the joint and
//! steering limit dampers, the obstacle dampers — so that they can be
//! stacked like any user limit, plus the damper formulas that the
//! controller's built-in rows use too.
//!
//! A QP built from these limits alone (no built-in rows) has the same
//! feasible set as one built from the settings, and the same solution;
//! the built-in rows additionally carry what the fallback chain needs (the
//! velocity, acceleration and damper parts of each box row).

use super::contract::{CycleContext, QpLimit};
use super::qp::{JointLimitDamper, ObstacleDamper, VelocityBounds};
use crate::error::{Error, Result};
use crate::model::MobileManipulator;

/// The bound of a velocity damper: `ξ (d − d_s)/(d_i − d_s)` for a distance
/// d inside the influence distance d_i (d_s: stopping distance, ξ: gain).
pub fn damper_bound(distance: f64, influence: f64, stopping: f64, gain: f64) -> f64 {
    gain * (distance - stopping) / (influence - stopping)
}

fn inactive(g: &mut [f64], h: &mut f64) {
    g.iter_mut().for_each(|v| *v = 0.0);
    *h = 1.0;
}

/// `lower_i ≤ u_i ≤ upper_i`: two rows per component of u (a row with an
/// infinite bound is inactive).
#[derive(Debug, Clone, PartialEq)]
pub struct VelocityBoxLimit {
    bounds: VelocityBounds,
}

impl VelocityBoxLimit {
    /// The box (lengths ΔM, lower ≤ 0 ≤ upper).
    pub fn new(robot: &MobileManipulator, bounds: VelocityBounds) -> Result<Self> {
        let n = robot.n_u();
        crate::error::check_vector_len("limits.velocity.lower", &bounds.lower, n)?;
        crate::error::check_vector_len("limits.velocity.upper", &bounds.upper, n)?;
        for (i, (lo, hi)) in bounds.lower.iter().zip(&bounds.upper).enumerate() {
            if lo.is_nan() || hi.is_nan() || *lo > 0.0 || *hi < 0.0 {
                return Err(Error::param(
                    format!("limits.velocity[{i}]"),
                    format!("need lower ≤ 0 ≤ upper, got [{lo}, {hi}]"),
                ));
            }
        }
        Ok(VelocityBoxLimit { bounds })
    }
}

impl QpLimit for VelocityBoxLimit {
    fn name(&self) -> &str {
        "velocity"
    }

    fn rows(&self) -> usize {
        2 * self.bounds.upper.len()
    }

    fn fill(&mut self, ctx: &CycleContext, g: &mut [f64], h: &mut [f64]) -> Result<()> {
        let n_u = ctx.robot.n_u();
        for i in 0..n_u {
            for (k, (sign, bound)) in [(1.0, self.bounds.upper[i]), (-1.0, -self.bounds.lower[i])]
                .into_iter()
                .enumerate()
            {
                let r = 2 * i + k;
                let row = &mut g[r * n_u..(r + 1) * n_u];
                if bound.is_finite() {
                    row.iter_mut().for_each(|v| *v = 0.0);
                    row[i] = sign;
                    h[r] = bound;
                } else {
                    inactive(row, &mut h[r]);
                }
            }
        }
        Ok(())
    }
}

/// `±W_w(β_s) η_p ≤ Φ`: two rows per wheel.
#[derive(Debug, Clone, PartialEq)]
pub struct WheelSpeedLimit {
    max: f64,
    rates: Vec<f64>,
    unit: Vec<f64>,
}

impl WheelSpeedLimit {
    /// The limit Φ (rad/s, > 0) on every wheel of the robot.
    pub fn new(robot: &MobileManipulator, max: f64) -> Result<Self> {
        crate::error::positive("limits.wheel_speed_max", max, None)?;
        Ok(WheelSpeedLimit {
            max,
            rates: vec![0.0; robot.platform().wheels().len()],
            unit: vec![0.0; robot.platform().mobility()],
        })
    }
}

impl QpLimit for WheelSpeedLimit {
    fn name(&self) -> &str {
        "wheel_speed"
    }

    fn rows(&self) -> usize {
        2 * self.rates.len()
    }

    fn fill(&mut self, ctx: &CycleContext, g: &mut [f64], h: &mut [f64]) -> Result<()> {
        let robot = ctx.robot;
        let (n_u, dm) = (robot.n_u(), robot.platform().mobility());
        let (so, ds) = (robot.steering_offset(), robot.platform().steerability());
        let beta = &ctx.q[so..so + ds];
        g.iter_mut().for_each(|v| *v = 0.0);
        for c in 0..dm {
            self.unit.iter_mut().for_each(|v| *v = 0.0);
            self.unit[c] = 1.0;
            robot.platform().wheel_rates_into(beta, &self.unit, &mut self.rates);
            for (w, rate) in self.rates.iter().enumerate() {
                g[(2 * w) * n_u + c] = *rate;
                g[(2 * w + 1) * n_u + c] = -rate;
            }
        }
        h.iter_mut().for_each(|v| *v = self.max);
        Ok(())
    }
}

/// Joint (and steering) limit dampers: for every coordinate with a finite
/// limit, `q̇ ≤ ξ_q (q_max − q − ρ_s)/(ρ_i − ρ_s)` while `q_max − q < ρ_i`,
/// and `−q̇ ≤ ξ_q (q − q_min − ρ_s)/(ρ_i − ρ_s)` while `q − q_min < ρ_i`; two
/// rows per arm joint and per steering angle.
#[derive(Debug, Clone, PartialEq)]
pub struct JointDamperLimit {
    damper: JointLimitDamper,
}

impl JointDamperLimit {
    /// The damper (its q_min/q_max: the arm joints' limits; the steering
    /// angles use the platform's).
    pub fn new(robot: &MobileManipulator, damper: JointLimitDamper) -> Result<Self> {
        let na = robot.arm().dof();
        crate::error::check_vector_len("limits.joint_limits.q_min", &damper.min, na)?;
        crate::error::check_vector_len("limits.joint_limits.q_max", &damper.max, na)?;
        if !(damper.stopping >= 0.0 && damper.influence > damper.stopping && damper.influence.is_finite()) {
            return Err(Error::param("limits.joint_limits", "need 0 ≤ stopping < influence"));
        }
        crate::error::positive("limits.joint_limits.gain", damper.gain, None)?;
        Ok(JointDamperLimit { damper })
    }
}

impl QpLimit for JointDamperLimit {
    fn name(&self) -> &str {
        "joint_limits"
    }

    fn rows(&self) -> usize {
        2 * self.damper.min.len()
    }

    fn fill(&mut self, ctx: &CycleContext, g: &mut [f64], h: &mut [f64]) -> Result<()> {
        let robot = ctx.robot;
        let (n_u, dm, ao) = (robot.n_u(), robot.platform().mobility(), robot.arm_offset());
        let j = &self.damper;
        g.iter_mut().for_each(|v| *v = 0.0);
        for a in 0..j.min.len() {
            let q = ctx.q[ao + a];
            for (k, (sign, dist)) in [(1.0, j.max[a] - q), (-1.0, q - j.min[a])].into_iter().enumerate() {
                let r = 2 * a + k;
                if dist < j.influence {
                    g[r * n_u + dm + a] = sign;
                    h[r] = damper_bound(dist, j.influence, j.stopping, j.gain);
                } else {
                    h[r] = 1.0;
                }
            }
        }
        Ok(())
    }
}

/// Obstacle velocity dampers on k rows, filled each cycle with the k
/// closest pairs of the world: `−row·η ≤ ξ (d − d_s)/(d_i − d_s) + offset`
/// while `d < d_i` (docs/qp.md).
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleDamperLimit {
    damper: ObstacleDamper,
    k: usize,
    order: Vec<usize>,
}

impl ObstacleDamperLimit {
    /// The damper on k rows (k ≥ 1).
    pub fn new(damper: ObstacleDamper, k: usize) -> Result<Self> {
        if k == 0 {
            return Err(Error::param("limits.obstacle_dampers.max_rows", "must be ≥ 1"));
        }
        if !(damper.influence > damper.stopping && damper.influence.is_finite() && damper.stopping >= 0.0) {
            return Err(Error::param("limits.obstacle_dampers", "need 0 ≤ stopping < influence"));
        }
        crate::error::positive("limits.obstacle_dampers.gain", damper.gain, None)?;
        Ok(ObstacleDamperLimit {
            damper,
            k,
            order: vec![0; k],
        })
    }
}

impl QpLimit for ObstacleDamperLimit {
    fn name(&self) -> &str {
        "obstacles"
    }

    fn rows(&self) -> usize {
        self.k
    }

    fn fill(&mut self, ctx: &CycleContext, g: &mut [f64], h: &mut [f64]) -> Result<()> {
        let n_u = ctx.robot.n_u();
        let n_eta = ctx.robot.n_eta();
        // The row candidates: the pairs' closest points, and their manifold
        // points when the world computes them
        // (`CollisionWorld::set_feature_reach`).
        let filled = ctx.world.closest_rows(&mut self.order);
        let o = &self.damper;
        for slot in 0..self.k {
            let row = &mut g[slot * n_u..(slot + 1) * n_u];
            row.iter_mut().for_each(|v| *v = 0.0);
            h[slot] = 1.0;
            if slot >= filled {
                continue;
            }
            let rep = ctx.world.row_entry(self.order[slot]);
            if rep.distance < o.influence {
                for (gc, rc) in row.iter_mut().zip(&rep.row).take(n_eta) {
                    *gc = -rc;
                }
                h[slot] = damper_bound(rep.distance, o.influence, o.stopping, o.gain) + rep.offset;
            }
        }
        Ok(())
    }
}
