//! The end-effector task: error e and velocity reference b = ξ̇* + W e
//! (docs/conventions.md#tasks-locations-and-errors, §6.1, §7.1).
//!
//! Rows follow [`TaskRows`] (world frame, linear rows first):
//!
//! * position rows: `e_p = p* − p_E`, `b_p = ṗ* + W_p e_p`;
//! * orientation rows (pose task): `e_o = log(R* R_Eᵀ)^∨` and the exact
//!   reference `b_o = R_E R*ᵀ ω* + k_o e_o`, which gives `ė_o = −k_o e_o`
//!   (docs/conventions.md#error-and-velocity-reference);
//! * the planar angle row: `e_φ = wrap(φ* − φ_E)`, `b_φ = φ̇* + k_o e_φ`, with
//!   φ the yaw of the frame's x axis.
//!
//! If the EE realises `J̄η = b`, every component of e decays as `e^{−W t}`.

use nalgebra::{Matrix3, Vector3};

use crate::error::{Error, Result};
use crate::kinematics::{Kinematics, TaskRows};
use crate::math::{log_so3, wrap_angle};
use crate::target::Target;

/// An EE tracking task.
#[derive(Debug, Clone, PartialEq)]
pub struct Task {
    rows: TaskRows,
    /// Gains of the position rows W_p (1/s), one per position row.
    position_gain: Vec<f64>,
    /// Gain k_o of the orientation (or planar angle) rows (1/s).
    orientation_gain: f64,
}

fn yaw(r: &Matrix3<f64>) -> f64 {
    r[(1, 0)].atan2(r[(0, 0)])
}

impl Task {
    /// A task on `rows` with position gains (one value for all rows, or one
    /// per position row) and an orientation gain, all in 1/s and > 0.
    pub fn new(rows: TaskRows, position_gain: &[f64], orientation_gain: f64) -> Result<Self> {
        let n_pos = match rows {
            TaskRows::Position | TaskRows::Pose => 3,
            TaskRows::Planar | TaskRows::PlanarPosition => 2,
        };
        let gains = match position_gain.len() {
            1 => vec![position_gain[0]; n_pos],
            n if n == n_pos => position_gain.to_vec(),
            n => {
                return Err(Error::DimensionMismatch {
                    what: "task.gain (1 value or one per position row)".into(),
                    expected: n_pos,
                    got: n,
                });
            }
        };
        for (i, g) in gains.iter().chain(std::iter::once(&orientation_gain)).enumerate() {
            if !(g.is_finite() && *g > 0.0) {
                return Err(Error::param("task.gain", format!("gain {i} must be positive, got {g}")));
            }
        }
        Ok(Task {
            rows,
            position_gain: gains,
            orientation_gain,
        })
    }

    /// The selected twist rows.
    pub fn rows(&self) -> TaskRows {
        self.rows
    }

    /// Task dimension m.
    pub fn dim(&self) -> usize {
        self.rows.dim()
    }

    /// Smallest gain (sets the transient time 3/min(W)).
    pub fn min_gain(&self) -> f64 {
        let has_angle = matches!(self.rows, TaskRows::Pose | TaskRows::Planar);
        self.position_gain
            .iter()
            .copied()
            .chain(has_angle.then_some(self.orientation_gain))
            .fold(f64::INFINITY, f64::min)
    }

    /// Largest position gain, 1/s.
    pub fn max_gain(&self) -> f64 {
        self.position_gain.iter().copied().fold(0.0, f64::max)
    }

    /// k_o, the gain of the orientation rows, 1/s.
    pub fn orientation_gain(&self) -> f64 {
        self.orientation_gain
    }

    /// The current task location ξ (world): position rows, then orientation as
    /// a rotation vector `log(R_E)` (pose) or the angle φ_E (planar).
    pub fn location(&self, kin: &Kinematics, out: &mut [f64]) {
        let ee = kin.ee_pose();
        let p = ee.translation.vector;
        match self.rows {
            TaskRows::Position => out[..3].copy_from_slice(p.as_slice()),
            TaskRows::Pose => {
                out[..3].copy_from_slice(p.as_slice());
                out[3..6].copy_from_slice(log_so3(ee.rotation.matrix()).as_slice());
            }
            TaskRows::Planar => {
                out[0] = p.x;
                out[1] = p.y;
                out[2] = yaw(ee.rotation.matrix());
            }
            TaskRows::PlanarPosition => {
                out[0] = p.x;
                out[1] = p.y;
            }
        }
    }

    /// The reference location ξ* in the same layout as [`Task::location`].
    pub fn reference_location(&self, r: &Target, out: &mut [f64]) {
        let p = r.position;
        match self.rows {
            TaskRows::Position => out[..3].copy_from_slice(p.as_slice()),
            TaskRows::Pose => {
                out[..3].copy_from_slice(p.as_slice());
                out[3..6].copy_from_slice(log_so3(&r.rotation).as_slice());
            }
            TaskRows::Planar => {
                out[0] = p.x;
                out[1] = p.y;
                out[2] = yaw(&r.rotation);
            }
            TaskRows::PlanarPosition => {
                out[0] = p.x;
                out[1] = p.y;
            }
        }
    }

    /// Writes the error e and the velocity reference b (both length m).
    /// No allocation.
    pub fn evaluate(&self, kin: &Kinematics, r: &Target, e: &mut [f64], b: &mut [f64]) {
        let ee = kin.ee_pose();
        let ep: Vector3<f64> = r.position - ee.translation.vector;
        let n_pos = self.position_gain.len();
        for i in 0..n_pos {
            e[i] = ep[i];
            b[i] = r.velocity[i] + self.position_gain[i] * ep[i];
        }
        let ko = self.orientation_gain;
        match self.rows {
            TaskRows::Pose => {
                let re = ee.rotation.matrix();
                let eo = log_so3(&(r.rotation * re.transpose()));
                let ff = re * r.rotation.transpose() * r.angular_velocity;
                for i in 0..3 {
                    e[3 + i] = eo[i];
                    b[3 + i] = ff[i] + ko * eo[i];
                }
            }
            TaskRows::Planar => {
                let ephi = wrap_angle(yaw(&r.rotation) - yaw(ee.rotation.matrix()));
                e[2] = ephi;
                b[2] = r.angular_velocity.z + ko * ephi;
            }
            _ => {}
        }
    }
}
