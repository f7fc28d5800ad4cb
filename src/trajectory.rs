//! Reference trajectories ξ*(t) with exact derivatives ξ̇*(t): one way to
//! produce the per-cycle [`Target`]s of a controller.
//!
//! A [`Reference`] combines a position path (world frame, m) and an
//! orientation law (world frame). Sampling returns `p*`, `ṗ*`, `R*` and the
//! world angular velocity `ω*` with `Ṙ* = [ω*]× R*`. Before the start and
//! after the end of a timed path the reference holds its end point with zero
//! velocity.

use nalgebra::{Matrix3, Rotation3, Unit, Vector3};

use crate::error::{Error, Result};
pub use crate::target::Target;

/// Time law `s(τ)` on τ ∈ [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimeLaw {
    /// `s = τ` (constant velocity).
    Linear,
    /// `s = 10τ³ − 15τ⁴ + 6τ⁵` (zero velocity and acceleration at both ends).
    Quintic,
}

impl TimeLaw {
    /// `(s(τ), ds/dτ)`. On the closed interval [0, 1] the derivative is the
    /// law's own (one-sided at τ = 0 and τ = 1: the linear law moves at
    /// ds/dτ = 1 from its first instant to its last); outside it τ is
    /// clamped and ds/dτ = 0.
    pub fn eval(self, tau: f64) -> (f64, f64) {
        let (s, ds, _) = self.eval2(tau);
        (s, ds)
    }

    /// `(s(τ), ds/dτ, d²s/dτ²)`, with the same one-sided convention as
    /// [`TimeLaw::eval`] (the linear law's second derivative is 0 on the
    /// whole interval).
    pub fn eval2(self, tau: f64) -> (f64, f64, f64) {
        if tau < 0.0 {
            return (0.0, 0.0, 0.0);
        }
        if tau > 1.0 {
            return (1.0, 0.0, 0.0);
        }
        match self {
            TimeLaw::Linear => (tau, 1.0, 0.0),
            TimeLaw::Quintic => {
                let t2 = tau * tau;
                let t3 = t2 * tau;
                (
                    10.0 * t3 - 15.0 * t3 * tau + 6.0 * t3 * t2,
                    30.0 * t2 - 60.0 * t3 + 30.0 * t2 * t2,
                    60.0 * tau - 180.0 * t2 + 120.0 * t3,
                )
            }
        }
    }
}

/// A position path.
#[derive(Debug, Clone, PartialEq)]
pub enum PositionPath {
    /// Fixed point.
    Constant {
        /// The point, m.
        point: Vector3<f64>,
    },
    /// Straight line from `start` to `end` during `[t0, t0 + duration]`.
    Line {
        /// Start point, m.
        start: Vector3<f64>,
        /// End point, m.
        end: Vector3<f64>,
        /// Start time t0, s.
        start_time: f64,
        /// Duration, s (> 0).
        duration: f64,
        /// Time law.
        time_law: TimeLaw,
    },
    /// Circle `c + r (cos φ u + sin φ v)`, `φ = φ0 + 2π t / period`.
    Circle {
        /// Centre, m.
        center: Vector3<f64>,
        /// Radius, m (> 0).
        radius: f64,
        /// First in-plane unit axis u.
        u: Vector3<f64>,
        /// Second in-plane unit axis v = n × u.
        v: Vector3<f64>,
        /// Period, s (> 0; the circle runs counter-clockwise about n).
        period: f64,
        /// Phase φ0, rad.
        phase: f64,
    },
    /// Piecewise straight segments through `points` at `times`, each segment
    /// with the time law (quintic: stops at every waypoint).
    Waypoints {
        /// Waypoints, m (≥ 2).
        points: Vec<Vector3<f64>>,
        /// Strictly increasing times, s (same length).
        times: Vec<f64>,
        /// Time law of each segment.
        time_law: TimeLaw,
    },
}

/// An orientation law.
#[derive(Debug, Clone, PartialEq)]
pub enum OrientationPath {
    /// Constant orientation.
    Constant {
        /// The rotation R*.
        rotation: Matrix3<f64>,
    },
    /// Geodesic (slerp) from `from` to `to` during `[t0, t0 + duration]`:
    /// `R*(t) = R0 Exp(s(τ) θ a)` with `θ a = log(R0ᵀ R1)`.
    Slerp {
        /// Start orientation R0.
        from: Matrix3<f64>,
        /// End orientation R1.
        to: Matrix3<f64>,
        /// Start time, s.
        start_time: f64,
        /// Duration, s (> 0).
        duration: f64,
        /// Time law.
        time_law: TimeLaw,
    },
}

/// A reference trajectory: position path and orientation law.
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    /// Position part.
    pub position: PositionPath,
    /// Orientation part.
    pub orientation: OrientationPath,
}

fn positive(name: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::param(name, format!("must be positive and finite, got {v}")))
    }
}

impl PositionPath {
    /// A circle in the plane with normal `normal` through `center`; the start
    /// point is at angle `phase` from the in-plane axis closest to world x.
    pub fn circle(center: Vector3<f64>, radius: f64, normal: Vector3<f64>, period: f64, phase: f64) -> Result<Self> {
        positive("trajectory.radius", radius)?;
        positive("trajectory.period", period)?;
        if !(normal.iter().all(|v| v.is_finite()) && normal.norm() > 1e-12) {
            return Err(Error::param("trajectory.normal", "must be a non-zero vector"));
        }
        let n = normal.normalize();
        let seed = if n.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
        let u = (seed - n * n.dot(&seed)).normalize();
        let v = n.cross(&u);
        Ok(PositionPath::Circle {
            center,
            radius,
            u,
            v,
            period,
            phase,
        })
    }

    /// Checks durations, radii and waypoint times.
    pub fn validate(&self) -> Result<()> {
        match self {
            PositionPath::Constant { .. } => Ok(()),
            PositionPath::Line {
                duration, start_time, ..
            } => {
                positive("trajectory.duration", *duration)?;
                if !start_time.is_finite() {
                    return Err(Error::param("trajectory.start_time", "must be finite"));
                }
                Ok(())
            }
            PositionPath::Circle { radius, period, .. } => {
                positive("trajectory.radius", *radius)?;
                positive("trajectory.period", *period)
            }
            PositionPath::Waypoints { points, times, .. } => {
                if points.len() < 2 || points.len() != times.len() {
                    return Err(Error::param(
                        "trajectory.waypoints",
                        format!(
                            "need ≥ 2 points and as many times (got {} points, {} times)",
                            points.len(),
                            times.len()
                        ),
                    ));
                }
                if times
                    .windows(2)
                    .any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
                    || times.iter().any(|t| !t.is_finite())
                {
                    return Err(Error::param(
                        "trajectory.times",
                        "must be finite and strictly increasing",
                    ));
                }
                Ok(())
            }
        }
    }

    /// End time of the path (`inf` for a circle, 0 for a constant).
    pub fn end_time(&self) -> f64 {
        match self {
            PositionPath::Constant { .. } => 0.0,
            PositionPath::Line {
                start_time, duration, ..
            } => start_time + duration,
            PositionPath::Circle { .. } => f64::INFINITY,
            PositionPath::Waypoints { times, .. } => *times.last().unwrap_or(&0.0),
        }
    }

    /// `(p*(t), ṗ*(t))`.
    pub fn sample(&self, t: f64) -> (Vector3<f64>, Vector3<f64>) {
        let (p, v, _) = self.sample2(t);
        (p, v)
    }

    /// `(p*(t), ṗ*(t), p̈*(t))`, exact (the time laws' own derivatives).
    pub fn sample2(&self, t: f64) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        let segment = |a: &Vector3<f64>, b: &Vector3<f64>, t0: f64, d: f64, law: TimeLaw| {
            let (s, ds, dds) = law.eval2((t - t0) / d);
            (a + (b - a) * s, (b - a) * (ds / d), (b - a) * (dds / (d * d)))
        };
        match self {
            PositionPath::Constant { point } => (*point, Vector3::zeros(), Vector3::zeros()),
            PositionPath::Line {
                start,
                end,
                start_time,
                duration,
                time_law,
            } => segment(start, end, *start_time, *duration, *time_law),
            PositionPath::Circle {
                center,
                radius,
                u,
                v,
                period,
                phase,
            } => {
                let rate = 2.0 * std::f64::consts::PI / period;
                let (s, c) = (phase + rate * t).sin_cos();
                (
                    center + (u * c + v * s) * *radius,
                    (v * c - u * s) * (radius * rate),
                    -(u * c + v * s) * (radius * rate * rate),
                )
            }
            PositionPath::Waypoints {
                points,
                times,
                time_law,
            } => {
                let k = times.partition_point(|&tk| tk <= t).clamp(1, times.len() - 1) - 1;
                segment(&points[k], &points[k + 1], times[k], times[k + 1] - times[k], *time_law)
            }
        }
    }
}

impl OrientationPath {
    /// Checks the slerp duration.
    pub fn validate(&self) -> Result<()> {
        match self {
            OrientationPath::Constant { .. } => Ok(()),
            OrientationPath::Slerp { duration, .. } => positive("trajectory.orientation.duration", *duration),
        }
    }

    /// `(R*(t), ω*(t))`.
    pub fn sample(&self, t: f64) -> (Matrix3<f64>, Vector3<f64>) {
        match self {
            OrientationPath::Constant { rotation } => (*rotation, Vector3::zeros()),
            OrientationPath::Slerp {
                from,
                to,
                start_time,
                duration,
                time_law,
            } => {
                let (s, ds) = time_law.eval((t - start_time) / duration);
                let rel = crate::math::log_so3(&(from.transpose() * to));
                let angle = rel.norm();
                if angle < 1e-15 {
                    return (*from, Vector3::zeros());
                }
                let axis = Unit::new_normalize(rel);
                let r = from * Rotation3::from_axis_angle(&axis, s * angle).matrix();
                // Rotation about the body-fixed axis a (constant in the R0 frame):
                // ω_world = R0 a θ ṡ.
                (r, from * axis.into_inner() * (angle * ds / duration))
            }
        }
    }
}

impl Reference {
    /// Validates both parts.
    pub fn validate(&self) -> Result<()> {
        self.position.validate()?;
        self.orientation.validate()
    }

    /// The target at time t (with the exact feed-forward acceleration).
    pub fn sample(&self, t: f64) -> Target {
        let (position, velocity, acceleration) = self.position.sample2(t);
        let (rotation, angular_velocity) = self.orientation.sample(t);
        Target {
            position,
            velocity,
            rotation,
            angular_velocity,
            acceleration,
        }
    }
}
