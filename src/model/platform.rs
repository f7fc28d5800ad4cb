//! Wheeled platforms in the Campion–Bastin–d'Andréa-Novel classification
//! (docs/models.md#wheeled-platforms), plus a fixed base for arm-only use.
//!
//! Conventions (docs/conventions.md#notation, §3): the platform frame R' has x' forward and z'
//! vertical; the posture is `ξ_p = (x, y, θ)` in the world frame; the
//! robot-frame velocity is `ν = R3(θ)ᵀ ξ̇_p = (ν_x, ν_y, ν_θ)`; the kinematic
//! model is `ν = Σ(β_s) η_p` with `η_p ∈ R^{δ_m}` the control of mobility and
//! `β̇_s = ζ_p` the steering rates. A wheel's angle β is the angle in R' of its
//! rolling direction `t(β) = (cos β, sin β)`; its lateral direction is
//! `n(β) = (−sin β, cos β)`. Passive castor wheels never restrict ν and are not
//! modelled.

use nalgebra::{DMatrix, Matrix3xX, Vector2, Vector3};

use crate::error::{Error, Result};

/// The kind of one modelled wheel (docs/models.md#wheel-types).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WheelKind {
    /// Fixed conventional wheel: rolls along `t(β)`, no lateral slip.
    Fixed,
    /// Steerable centred wheel; its β is the steering coordinate `β_s[index]`.
    Steerable {
        /// Index into the steering coordinates β_s.
        index: usize,
    },
    /// Swedish wheel with roller angle γ (0 = omniwheel, ±π/4 = mecanum).
    Swedish {
        /// Roller angle γ, in rad, |γ| < π/2.
        gamma: f64,
    },
}

/// One wheel of a platform.
#[derive(Debug, Clone, PartialEq)]
pub struct Wheel {
    /// Wheel name (e.g. `right`, `left`, `front`).
    pub name: String,
    /// Fixed, steerable or Swedish.
    pub kind: WheelKind,
    /// Wheel centre (steering axis) A in the platform frame, in m.
    pub position: Vector2<f64>,
    /// Rolling-direction angle β in R', in rad (ignored for steerable wheels,
    /// whose β is the steering coordinate).
    pub beta: f64,
    /// Wheel radius r, in m.
    pub radius: f64,
}

/// Geometry of the supported platform types.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlatformGeometry {
    /// No mobility: the arm base is fixed in the world (arm-only use).
    Fixed,
    /// (3,0): three omniwheels (γ = 0) at distance `wheel_distance` from O',
    /// at κ = 0, 2π/3, 4π/3, rolling along κ + π/2 (docs/models.md#mobility-basis-per-platform-type).
    ThreeOmniwheels {
        /// Wheel radius r, in m.
        wheel_radius: f64,
        /// Distance L from O' to each wheel centre, in m.
        wheel_distance: f64,
    },
    /// (3,0): four mecanum wheels (γ = ±π/4) at (±l_x, ±l_y), rolling along x'.
    Mecanum {
        /// Wheel radius r, in m.
        wheel_radius: f64,
        /// Half the distance between front and rear axles l_x, in m.
        half_length: f64,
        /// Half the track l_y, in m.
        half_width: f64,
    },
    /// (2,0): differential drive with wheels at (0, ∓b) on an axle through O'.
    /// `η_p = (v, ω)`.
    Unicycle {
        /// Wheel radius r, in m.
        wheel_radius: f64,
        /// Half-track b, in m.
        half_track: f64,
    },
    /// (2,1): one steerable centred wheel at O'. `η_p = (speed of O', ω)`,
    /// `Σ(β) = [[cos β, 0], [sin β, 0], [0, 1]]`.
    SteeredCentred {
        /// Wheel radius r, in m.
        wheel_radius: f64,
    },
    /// (1,1) car-like: rear axle through O' with wheels at (0, ∓b) and one
    /// steerable wheel at (L, 0). `η_p` = speed of the steered-wheel centre,
    /// `Σ(β) = [cos β, 0, sin β / L]ᵀ`.
    CarLike {
        /// Wheel radius r, in m.
        wheel_radius: f64,
        /// Half-track b of the rear axle, in m.
        half_track: f64,
        /// Wheelbase L (O' to the steered wheel), in m.
        wheelbase: f64,
    },
    /// (1,2): two steerable wheels at (±L, 0).
    /// `Σ(β1, β2) = [2L cos β1 cos β2, L sin(β1+β2), sin(β1−β2)]ᵀ`.
    DoubleSteered {
        /// Wheel radius r, in m.
        wheel_radius: f64,
        /// Half wheelbase L, in m.
        half_wheelbase: f64,
    },
}

/// Velocity and steering limits of a platform.
#[derive(Debug, Clone, PartialEq)]
pub struct PlatformLimits {
    /// Lower bounds on η_p (length δ_m), in the units of η_p (m/s, rad/s).
    pub velocity_min: Vec<f64>,
    /// Upper bounds on η_p (length δ_m).
    pub velocity_max: Vec<f64>,
    /// Bound on every wheel's spin rate |φ̇_i|, in rad/s (`inf` = none).
    pub wheel_speed_max: f64,
    /// Lower steering-angle limits (length δ_s), in rad.
    pub steering_min: Vec<f64>,
    /// Upper steering-angle limits (length δ_s), in rad.
    pub steering_max: Vec<f64>,
    /// Steering-rate bounds |ζ_j| (length δ_s), in rad/s.
    pub steering_rate_max: Vec<f64>,
    /// Acceleration bounds on η_p (length δ_m), in units of η_p per s
    /// (m/s², rad/s²; `inf` = none). The QP applies them between
    /// consecutive commands (docs/qp.md#acceleration-limits).
    pub acceleration_max: Vec<f64>,
}

impl PlatformLimits {
    /// Unlimited bounds for a platform with δ_m and δ_s.
    pub fn unlimited(delta_m: usize, delta_s: usize) -> Self {
        PlatformLimits {
            velocity_min: vec![f64::NEG_INFINITY; delta_m],
            velocity_max: vec![f64::INFINITY; delta_m],
            wheel_speed_max: f64::INFINITY,
            steering_min: vec![f64::NEG_INFINITY; delta_s],
            steering_max: vec![f64::INFINITY; delta_s],
            steering_rate_max: vec![f64::INFINITY; delta_s],
            acceleration_max: vec![f64::INFINITY; delta_m],
        }
    }
}

/// A wheeled platform: its type, wheels and limits.
#[derive(Debug, Clone, PartialEq)]
pub struct Platform {
    geometry: PlatformGeometry,
    wheels: Vec<Wheel>,
    limits: PlatformLimits,
}

fn positive(name: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::param(name, format!("must be a positive finite length, got {v}")))
    }
}

impl Platform {
    /// Builds a platform of the given geometry with unlimited velocities.
    pub fn new(geometry: PlatformGeometry) -> Result<Self> {
        use std::f64::consts::FRAC_PI_4;
        let w = |name: &str, kind, x: f64, y: f64, beta: f64, radius: f64| Wheel {
            name: name.to_string(),
            kind,
            position: Vector2::new(x, y),
            beta,
            radius,
        };
        let wheels = match geometry {
            PlatformGeometry::Fixed => vec![],
            PlatformGeometry::ThreeOmniwheels {
                wheel_radius: r,
                wheel_distance: l,
            } => {
                positive("wheel_radius", r)?;
                positive("wheel_distance", l)?;
                (0..3)
                    .map(|i| {
                        let k = i as f64 * 2.0 * std::f64::consts::PI / 3.0;
                        w(
                            &format!("omni{}", i + 1),
                            WheelKind::Swedish { gamma: 0.0 },
                            l * k.cos(),
                            l * k.sin(),
                            k + std::f64::consts::FRAC_PI_2,
                            r,
                        )
                    })
                    .collect()
            }
            PlatformGeometry::Mecanum {
                wheel_radius: r,
                half_length: lx,
                half_width: ly,
            } => {
                positive("wheel_radius", r)?;
                positive("half_length", lx)?;
                positive("half_width", ly)?;
                vec![
                    w("front_left", WheelKind::Swedish { gamma: -FRAC_PI_4 }, lx, ly, 0.0, r),
                    w("front_right", WheelKind::Swedish { gamma: FRAC_PI_4 }, lx, -ly, 0.0, r),
                    w("rear_left", WheelKind::Swedish { gamma: FRAC_PI_4 }, -lx, ly, 0.0, r),
                    w("rear_right", WheelKind::Swedish { gamma: -FRAC_PI_4 }, -lx, -ly, 0.0, r),
                ]
            }
            PlatformGeometry::Unicycle {
                wheel_radius: r,
                half_track: b,
            } => {
                positive("wheel_radius", r)?;
                positive("half_track", b)?;
                vec![
                    w("right", WheelKind::Fixed, 0.0, -b, 0.0, r),
                    w("left", WheelKind::Fixed, 0.0, b, 0.0, r),
                ]
            }
            PlatformGeometry::SteeredCentred { wheel_radius: r } => {
                positive("wheel_radius", r)?;
                vec![w("steered", WheelKind::Steerable { index: 0 }, 0.0, 0.0, 0.0, r)]
            }
            PlatformGeometry::CarLike {
                wheel_radius: r,
                half_track: b,
                wheelbase: l,
            } => {
                positive("wheel_radius", r)?;
                positive("half_track", b)?;
                positive("wheelbase", l)?;
                vec![
                    w("front", WheelKind::Steerable { index: 0 }, l, 0.0, 0.0, r),
                    w("rear_right", WheelKind::Fixed, 0.0, -b, 0.0, r),
                    w("rear_left", WheelKind::Fixed, 0.0, b, 0.0, r),
                ]
            }
            PlatformGeometry::DoubleSteered {
                wheel_radius: r,
                half_wheelbase: l,
            } => {
                positive("wheel_radius", r)?;
                positive("half_wheelbase", l)?;
                vec![
                    w("front", WheelKind::Steerable { index: 0 }, l, 0.0, 0.0, r),
                    w("rear", WheelKind::Steerable { index: 1 }, -l, 0.0, 0.0, r),
                ]
            }
        };
        let mut p = Platform {
            geometry,
            wheels,
            limits: PlatformLimits::unlimited(0, 0),
        };
        p.limits = PlatformLimits::unlimited(p.mobility(), p.steerability());
        Ok(p)
    }

    /// Replaces the limits after checking their lengths and ordering.
    pub fn with_limits(mut self, limits: PlatformLimits) -> Result<Self> {
        let (dm, ds) = (self.mobility(), self.steerability());
        let len = |what: &str, v: &[f64], n: usize| {
            if v.len() != n {
                Err(Error::DimensionMismatch {
                    what: format!("platform {what}"),
                    expected: n,
                    got: v.len(),
                })
            } else {
                Ok(())
            }
        };
        len("velocity_min", &limits.velocity_min, dm)?;
        len("velocity_max", &limits.velocity_max, dm)?;
        len("steering_min", &limits.steering_min, ds)?;
        len("steering_max", &limits.steering_max, ds)?;
        len("steering_rate_max", &limits.steering_rate_max, ds)?;
        len("acceleration_max", &limits.acceleration_max, dm)?;
        for (i, v) in limits.acceleration_max.iter().enumerate() {
            if v.is_nan() || *v <= 0.0 {
                return Err(Error::param(
                    format!("acceleration_max[{i}]"),
                    format!("must be positive, got {v}"),
                ));
            }
        }
        for (i, (lo, hi)) in limits.velocity_min.iter().zip(&limits.velocity_max).enumerate() {
            if lo.is_nan() || hi.is_nan() || lo > hi {
                return Err(Error::param(
                    format!("velocity_min[{i}]/velocity_max[{i}]"),
                    format!("need min ≤ max, got [{lo}, {hi}]"),
                ));
            }
        }
        for (i, (lo, hi)) in limits.steering_min.iter().zip(&limits.steering_max).enumerate() {
            if lo.is_nan() || hi.is_nan() || lo > hi {
                return Err(Error::param(
                    format!("steering_min[{i}]/steering_max[{i}]"),
                    format!("need min ≤ max, got [{lo}, {hi}]"),
                ));
            }
        }
        for (i, v) in limits.steering_rate_max.iter().enumerate() {
            if v.is_nan() || *v <= 0.0 {
                return Err(Error::param(
                    format!("steering_rate_max[{i}]"),
                    format!("must be positive, got {v}"),
                ));
            }
        }
        if limits.wheel_speed_max.is_nan() || limits.wheel_speed_max <= 0.0 {
            return Err(Error::param(
                "wheel_speed_max",
                format!("must be positive, got {}", limits.wheel_speed_max),
            ));
        }
        self.limits = limits;
        Ok(self)
    }

    /// The geometry this platform was built from.
    pub fn geometry(&self) -> &PlatformGeometry {
        &self.geometry
    }

    /// The modelled wheels.
    pub fn wheels(&self) -> &[Wheel] {
        &self.wheels
    }

    /// Velocity and steering limits.
    pub fn limits(&self) -> &PlatformLimits {
        &self.limits
    }

    /// Degree of mobility δ_m (dimension of η_p).
    pub fn mobility(&self) -> usize {
        match self.geometry {
            PlatformGeometry::Fixed => 0,
            PlatformGeometry::ThreeOmniwheels { .. } | PlatformGeometry::Mecanum { .. } => 3,
            PlatformGeometry::Unicycle { .. } | PlatformGeometry::SteeredCentred { .. } => 2,
            PlatformGeometry::CarLike { .. } | PlatformGeometry::DoubleSteered { .. } => 1,
        }
    }

    /// Degree of steerability δ_s (number of steering coordinates β_s).
    pub fn steerability(&self) -> usize {
        match self.geometry {
            PlatformGeometry::SteeredCentred { .. } | PlatformGeometry::CarLike { .. } => 1,
            PlatformGeometry::DoubleSteered { .. } => 2,
            _ => 0,
        }
    }

    /// Number of posture coordinates in q: 3 for a mobile platform `(x, y, θ)`,
    /// 0 for a fixed base.
    pub fn posture_dim(&self) -> usize {
        if matches!(self.geometry, PlatformGeometry::Fixed) {
            0
        } else {
            3
        }
    }

    /// A human-readable class name, e.g. `"(2,0) unicycle / differential drive"`.
    pub fn class_name(&self) -> &'static str {
        match self.geometry {
            PlatformGeometry::Fixed => "fixed base",
            PlatformGeometry::ThreeOmniwheels { .. } => "(3,0) omnidirectional, three omniwheels",
            PlatformGeometry::Mecanum { .. } => "(3,0) omnidirectional, four mecanum wheels",
            PlatformGeometry::Unicycle { .. } => "(2,0) unicycle / differential drive",
            PlatformGeometry::SteeredCentred { .. } => "(2,1) one steerable centred wheel",
            PlatformGeometry::CarLike { .. } => "(1,1) car-like",
            PlatformGeometry::DoubleSteered { .. } => "(1,2) two steerable wheels",
        }
    }

    /// Names of the components of η_p, in the platform frame: `vx`, `vy`,
    /// `v` (m/s), `omega` (rad/s), `v_steer` (m/s, speed of the steered
    /// wheel's centre), `eta` (the (1,2) type's single mobility coordinate).
    pub fn eta_names(&self) -> &'static [&'static str] {
        match self.geometry {
            PlatformGeometry::Fixed => &[],
            PlatformGeometry::ThreeOmniwheels { .. } | PlatformGeometry::Mecanum { .. } => &["vx", "vy", "omega"],
            PlatformGeometry::Unicycle { .. } | PlatformGeometry::SteeredCentred { .. } => &["v", "omega"],
            PlatformGeometry::CarLike { .. } => &["v_steer"],
            PlatformGeometry::DoubleSteered { .. } => &["eta"],
        }
    }

    /// Robot-frame velocity `ν = Σ(β_s) η_p` (docs/models.md#mobility-basis-per-platform-type). `beta` has length
    /// δ_s and `eta_p` length δ_m (not checked here). No allocation.
    pub fn body_velocity(&self, beta: &[f64], eta_p: &[f64]) -> Vector3<f64> {
        match self.geometry {
            PlatformGeometry::Fixed => Vector3::zeros(),
            PlatformGeometry::ThreeOmniwheels { .. } | PlatformGeometry::Mecanum { .. } => {
                Vector3::new(eta_p[0], eta_p[1], eta_p[2])
            }
            PlatformGeometry::Unicycle { .. } => Vector3::new(eta_p[0], 0.0, eta_p[1]),
            PlatformGeometry::SteeredCentred { .. } => {
                let (s, c) = beta[0].sin_cos();
                Vector3::new(c * eta_p[0], s * eta_p[0], eta_p[1])
            }
            PlatformGeometry::CarLike { wheelbase, .. } => {
                let (s, c) = beta[0].sin_cos();
                Vector3::new(c, 0.0, s / wheelbase) * eta_p[0]
            }
            PlatformGeometry::DoubleSteered { half_wheelbase: l, .. } => {
                let (b1, b2) = (beta[0], beta[1]);
                Vector3::new(2.0 * l * b1.cos() * b2.cos(), l * (b1 + b2).sin(), (b1 - b2).sin()) * eta_p[0]
            }
        }
    }

    /// Writes `Σ(β_s)` (3 × δ_m) into `out`. No allocation.
    pub fn sigma_into(&self, beta: &[f64], out: &mut Matrix3xX<f64>) {
        self.sigma_impl(beta, None, out)
    }

    /// Writes `∂Σ/∂β_{s,j}` (3 × δ_m) into `out`. No allocation.
    pub fn sigma_derivative_into(&self, beta: &[f64], j: usize, out: &mut Matrix3xX<f64>) {
        self.sigma_impl(beta, Some(j), out)
    }

    fn sigma_impl(&self, beta: &[f64], deriv: Option<usize>, out: &mut Matrix3xX<f64>) {
        out.fill(0.0);
        match (self.geometry, deriv) {
            (PlatformGeometry::Fixed, _) => {}
            (PlatformGeometry::ThreeOmniwheels { .. } | PlatformGeometry::Mecanum { .. }, None) => {
                out.fill_with_identity();
            }
            (PlatformGeometry::Unicycle { .. }, None) => {
                out[(0, 0)] = 1.0;
                out[(2, 1)] = 1.0;
            }
            (PlatformGeometry::SteeredCentred { .. }, d) => {
                let (s, c) = beta[0].sin_cos();
                if d.is_none() {
                    out[(0, 0)] = c;
                    out[(1, 0)] = s;
                    out[(2, 1)] = 1.0;
                } else {
                    out[(0, 0)] = -s;
                    out[(1, 0)] = c;
                }
            }
            (PlatformGeometry::CarLike { wheelbase, .. }, d) => {
                let (s, c) = beta[0].sin_cos();
                if d.is_none() {
                    out[(0, 0)] = c;
                    out[(2, 0)] = s / wheelbase;
                } else {
                    out[(0, 0)] = -s;
                    out[(2, 0)] = c / wheelbase;
                }
            }
            (PlatformGeometry::DoubleSteered { half_wheelbase: l, .. }, d) => {
                let (b1, b2) = (beta[0], beta[1]);
                match d {
                    None => {
                        out[(0, 0)] = 2.0 * l * b1.cos() * b2.cos();
                        out[(1, 0)] = l * (b1 + b2).sin();
                        out[(2, 0)] = (b1 - b2).sin();
                    }
                    Some(0) => {
                        out[(0, 0)] = -2.0 * l * b1.sin() * b2.cos();
                        out[(1, 0)] = l * (b1 + b2).cos();
                        out[(2, 0)] = (b1 - b2).cos();
                    }
                    Some(_) => {
                        out[(0, 0)] = -2.0 * l * b1.cos() * b2.sin();
                        out[(1, 0)] = l * (b1 + b2).cos();
                        out[(2, 0)] = -(b1 - b2).cos();
                    }
                }
            }
            (_, Some(_)) => {}
        }
    }

    /// True when Σ(β_s) loses rank (type (1,2) with both wheels rolling along
    /// y', docs/models.md#mobility-basis-per-platform-type).
    pub fn is_degenerate(&self, beta: &[f64]) -> bool {
        match self.geometry {
            PlatformGeometry::DoubleSteered { half_wheelbase: l, .. } => {
                self.body_velocity(beta, &[1.0]).norm() < 1e-9 * l.max(1.0)
            }
            _ => false,
        }
    }

    fn wheel_beta(&self, w: &Wheel, beta_s: &[f64]) -> f64 {
        match w.kind {
            WheelKind::Steerable { index } => beta_s[index],
            _ => w.beta,
        }
    }

    /// Stacked non-slip rows of fixed and steerable wheels,
    /// `C1*(β_s) = [n(β_i)ᵀ [I₂ | Jm a_i]]_i` (rows × 3), such that
    /// `C1*(β_s) ν = 0` (docs/models.md#mobility-steerability-and-the-five-types). Allocates (not for the control cycle).
    pub fn nonslip_rows(&self, beta_s: &[f64]) -> DMatrix<f64> {
        self.rows_where(beta_s, |k| matches!(k, WheelKind::Fixed | WheelKind::Steerable { .. }))
    }

    /// The steerable-wheel non-slip rows `C1s(β_s)` (their rank is δ_s).
    pub fn steerable_rows(&self, beta_s: &[f64]) -> DMatrix<f64> {
        self.rows_where(beta_s, |k| matches!(k, WheelKind::Steerable { .. }))
    }

    fn rows_where(&self, beta_s: &[f64], keep: impl Fn(&WheelKind) -> bool) -> DMatrix<f64> {
        let rows: Vec<[f64; 3]> = self
            .wheels
            .iter()
            .filter(|w| keep(&w.kind))
            .map(|w| {
                let (s, c) = self.wheel_beta(w, beta_s).sin_cos();
                let a = w.position;
                // n = (−s, c); [I | Jm a] with Jm a = (−a_y, a_x).
                [-s, c, s * a.y + c * a.x]
            })
            .collect();
        DMatrix::from_fn(rows.len(), 3, |i, j| rows[i][j])
    }

    /// Degrees of mobility and steerability `(δ_m, δ_s)` computed from the
    /// wheel list by rank (docs/models.md#mobility-steerability-and-the-five-types): `δ_m = 3 − rank C1*`, `δ_s = rank C1s`.
    pub fn classify_from_wheels(&self, beta_s: &[f64]) -> (usize, usize) {
        let rank = |m: DMatrix<f64>| if m.nrows() == 0 { 0 } else { m.rank(1e-9) };
        if matches!(self.geometry, PlatformGeometry::Fixed) {
            return (0, 0);
        }
        (3 - rank(self.nonslip_rows(beta_s)), rank(self.steerable_rows(beta_s)))
    }

    /// Wheel spin rates `φ̇ = W(β_s) η_p` for every wheel (rad/s), from the
    /// rolling constraints of docs/models.md#wheel-types: `φ̇_i = t(β_i+γ_i)ᵀ v_{A_i} / (r_i cos γ_i)`
    /// with `v_{A_i} = [I₂ | Jm a_i] Σ(β_s) η_p`. `out` has one entry per wheel.
    /// No allocation.
    pub fn wheel_rates_into(&self, beta_s: &[f64], eta_p: &[f64], out: &mut [f64]) {
        let nu = self.body_velocity(beta_s, eta_p);
        for (w, o) in self.wheels.iter().zip(out.iter_mut()) {
            let a = w.position;
            let va = Vector2::new(nu.x - a.y * nu.z, nu.y + a.x * nu.z);
            let beta = self.wheel_beta(w, beta_s);
            let gamma = match w.kind {
                WheelKind::Swedish { gamma } => gamma,
                _ => 0.0,
            };
            let (s, c) = (beta + gamma).sin_cos();
            *o = (c * va.x + s * va.y) / (w.radius * gamma.cos());
        }
    }

    /// The wheel-rate matrix `W(β_s)` (n_wheels × δ_m) with `φ̇ = W η_p`.
    /// Allocates.
    pub fn wheel_rate_matrix(&self, beta_s: &[f64]) -> DMatrix<f64> {
        let dm = self.mobility();
        let mut m = DMatrix::zeros(self.wheels.len(), dm);
        let mut col = vec![0.0; self.wheels.len()];
        let mut e = vec![0.0; dm];
        for j in 0..dm {
            e.iter_mut().for_each(|v| *v = 0.0);
            e[j] = 1.0;
            self.wheel_rates_into(beta_s, &e, &mut col);
            m.column_mut(j).copy_from_slice(&col);
        }
        m
    }

    /// Largest violation of the non-slip constraints by a posture rate:
    /// `max_i |n(β_i)ᵀ [I₂ | Jm a_i] R3(θ)ᵀ ξ̇_p|`, in m/s (0 for an
    /// admissible motion). For the unicycle this is `|−ẋ sin θ + ẏ cos θ|`.
    /// No allocation.
    pub fn nonholonomic_residual(&self, theta: f64, beta_s: &[f64], xi_dot_p: &Vector3<f64>) -> f64 {
        let (s, c) = theta.sin_cos();
        let nu = Vector3::new(
            c * xi_dot_p.x + s * xi_dot_p.y,
            -s * xi_dot_p.x + c * xi_dot_p.y,
            xi_dot_p.z,
        );
        self.wheels
            .iter()
            .filter(|w| matches!(w.kind, WheelKind::Fixed | WheelKind::Steerable { .. }))
            .map(|w| {
                let (sb, cb) = self.wheel_beta(w, beta_s).sin_cos();
                let a = w.position;
                (-sb * (nu.x - a.y * nu.z) + cb * (nu.y + a.x * nu.z)).abs()
            })
            .fold(0.0, f64::max)
    }
}
