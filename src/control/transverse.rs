//! Morin–Samson transverse functions on SE(2) and platform trackers for the
//! unicycle (docs/decomposition.md#transverse-function-controller).
//!
//! Group `g = (p, θ)`, `g1 g2 = (p1 + R(θ1) p2, θ1 + θ2)`; unicycle
//! `ġ = g·(v, 0, ω)`. With the reference g_r (possibly non-admissible) and its
//! body velocity `ν_r = (R(θ_r)ᵀ ṗ_r, θ̇_r)`:
//!
//! ```text
//!  z = g_r⁻¹ g,   f(α) = (ε1 sin α, ε1 ε2 sin 2α / 4, ε2 cos α),   z̄ = z f(α)⁻¹
//!  z̄_θ = wrap(z_θ − f_θ),   z̄_p = z_p − R(z̄_θ) f_p
//!  H(α) = [[cos f_θ, f_2, −f_θ' f_2 − f_1'], [sin f_θ, −f_1, f_θ' f_1 − f_2'], [0, 1, −f_θ']]
//!  U = (v, ω, α̇) = H(α)⁻¹ R3(z̄_θ)ᵀ [ −K z̄ + (ν_{r,p} + ω_r Jm z̄_p, ω_r) ]   ⇒  ż̄ = −K z̄
//! ```
//!
//! Once z̄ ≈ 0, `z = f(α)`: `‖p − p_r‖ ≤ ε1 √(1 + ε2²/16)` and `|θ − θ_r| ≤ ε2`.

use nalgebra::{Matrix3, Vector2, Vector3};

use crate::error::{Error, Result};
use crate::math::{rot2, wrap_angle};

/// A planar pose `(x, y, θ)` (m, m, rad).
pub type Pose2 = Vector3<f64>;

/// `g1 g2`.
pub fn se2_compose(a: &Pose2, b: &Pose2) -> Pose2 {
    let p = Vector2::new(a.x, a.y) + rot2(a.z) * Vector2::new(b.x, b.y);
    Vector3::new(p.x, p.y, a.z + b.z)
}

/// `g⁻¹`.
pub fn se2_inverse(a: &Pose2) -> Pose2 {
    let p = -(rot2(a.z).transpose() * Vector2::new(a.x, a.y));
    Vector3::new(p.x, p.y, -a.z)
}

/// The transverse function f(α) with parameters ε1 > 0, 0 < ε2 < π/2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TransverseFunction {
    eps1: f64,
    eps2: f64,
}

impl TransverseFunction {
    /// Validates ε1 > 0 (m) and 0 < ε2 < π/2 (rad; the sufficient
    /// transversality condition of docs/decomposition.md#transverse-function-controller).
    pub fn new(eps1: f64, eps2: f64) -> Result<Self> {
        if !(eps1.is_finite() && eps1 > 0.0) {
            return Err(Error::param("controller.eps1", format!("ε1 must be > 0, got {eps1}")));
        }
        if !(eps2 > 0.0 && eps2 < std::f64::consts::FRAC_PI_2) {
            return Err(Error::param(
                "controller.eps2",
                format!("ε2 must be in (0, π/2), got {eps2}"),
            ));
        }
        Ok(TransverseFunction { eps1, eps2 })
    }

    /// ε1, m.
    pub fn eps1(&self) -> f64 {
        self.eps1
    }

    /// ε2, rad.
    pub fn eps2(&self) -> f64 {
        self.eps2
    }

    /// `f(α) = (f_1, f_2, f_θ)`.
    pub fn f(&self, a: f64) -> Vector3<f64> {
        let (e1, e2) = (self.eps1, self.eps2);
        Vector3::new(e1 * a.sin(), e1 * e2 * (2.0 * a).sin() / 4.0, e2 * a.cos())
    }

    /// `f'(α)`.
    pub fn df(&self, a: f64) -> Vector3<f64> {
        let (e1, e2) = (self.eps1, self.eps2);
        Vector3::new(e1 * a.cos(), e1 * e2 * (2.0 * a).cos() / 2.0, -e2 * a.sin())
    }

    /// `H(α)` (det H = −D(α)).
    pub fn h(&self, a: f64) -> Matrix3<f64> {
        let (f, d) = (self.f(a), self.df(a));
        let (s, c) = f.z.sin_cos();
        Matrix3::new(c, f.y, -d.z * f.y - d.x, s, -f.x, d.z * f.x - d.y, 0.0, 1.0, -d.z)
    }

    /// Transversality determinant `D(α) = sin(f_θ) f_1' − cos(f_θ) f_2'`.
    pub fn d(&self, a: f64) -> f64 {
        let (f, d) = (self.f(a), self.df(a));
        f.z.sin() * d.x - f.z.cos() * d.y
    }

    /// `min_α |det H(α)|`, sampled on 3600 points (> 0 for valid ε).
    pub fn min_abs_det(&self) -> f64 {
        (0..3600)
            .map(|i| self.d(i as f64 * std::f64::consts::TAU / 3600.0).abs())
            .fold(f64::INFINITY, f64::min)
    }

    /// The position error bound `ε1 √(1 + ε2²/16)` (m).
    pub fn position_bound(&self) -> f64 {
        self.eps1 * (1.0 + self.eps2 * self.eps2 / 16.0).sqrt()
    }
}

/// Output of a platform tracker at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerOutput {
    /// Unicycle command (v, ω), m/s and rad/s.
    pub v: f64,
    /// Angular velocity ω, rad/s.
    pub omega: f64,
    /// Rate of the tracker's internal state (α̇ for transverse functions).
    pub state_rate: f64,
}

/// A unicycle platform tracker: from the platform pose g, the reference g_r
/// and its body velocity ν_r to (v, ω) and the rate of an internal scalar
/// state.
pub trait PlatformTracker: std::fmt::Debug + Send {
    /// One evaluation; `state` is the tracker's internal state (α).
    fn command(&mut self, g: &Pose2, g_r: &Pose2, nu_r: &Vector3<f64>, state: f64) -> TrackerOutput;
    /// Name for summaries.
    fn name(&self) -> &'static str;
}

/// The transverse-function tracker (docs/decomposition.md#transverse-function-controller).
#[derive(Debug, Clone, PartialEq)]
pub struct TransverseFunctionController {
    tf: TransverseFunction,
    gain: Vector3<f64>,
    z: Pose2,
    z_bar: Pose2,
}

impl TransverseFunctionController {
    /// With f(α) and the gain K = diag(k1, k2, k3) ≻ 0.
    pub fn new(tf: TransverseFunction, gain: [f64; 3]) -> Result<Self> {
        if gain.iter().any(|k| !(k.is_finite() && *k > 0.0)) {
            return Err(Error::param(
                "controller.gain_k",
                format!("K must be positive, got {gain:?}"),
            ));
        }
        Ok(TransverseFunctionController {
            tf,
            gain: Vector3::from(gain),
            z: Vector3::zeros(),
            z_bar: Vector3::zeros(),
        })
    }

    /// The transverse function.
    pub fn function(&self) -> &TransverseFunction {
        &self.tf
    }

    /// z = g_r⁻¹ g at the last evaluation (z_θ wrapped).
    pub fn z(&self) -> &Pose2 {
        &self.z
    }

    /// z̄ = z f(α)⁻¹ at the last evaluation.
    pub fn z_bar(&self) -> &Pose2 {
        &self.z_bar
    }

    /// z̄ from z and α (docs/decomposition.md#transverse-function-controller).
    pub fn modified_error(&self, z: &Pose2, alpha: f64) -> Pose2 {
        let f = self.tf.f(alpha);
        let zt = wrap_angle(z.z - f.z);
        let zp = Vector2::new(z.x, z.y) - rot2(zt) * Vector2::new(f.x, f.y);
        Vector3::new(zp.x, zp.y, zt)
    }
}

impl PlatformTracker for TransverseFunctionController {
    fn command(&mut self, g: &Pose2, g_r: &Pose2, nu_r: &Vector3<f64>, alpha: f64) -> TrackerOutput {
        let mut z = se2_compose(&se2_inverse(g_r), g);
        z.z = wrap_angle(z.z);
        self.z = z;
        let zb = self.modified_error(&z, alpha);
        self.z_bar = zb;
        // −K z̄ + (ν_{r,p} + ω_r Jm z̄_p, ω_r), Jm (x, y) = (−y, x).
        let w_r = nu_r.z;
        let rhs = Vector3::new(
            -self.gain.x * zb.x + nu_r.x - w_r * zb.y,
            -self.gain.y * zb.y + nu_r.y + w_r * zb.x,
            -self.gain.z * zb.z + w_r,
        );
        let (s, c) = zb.z.sin_cos();
        let rt = Vector3::new(c * rhs.x + s * rhs.y, -s * rhs.x + c * rhs.y, rhs.z);
        let u = self.tf.h(alpha).lu().solve(&rt).unwrap_or_else(Vector3::zeros);
        TrackerOutput {
            v: u.x,
            omega: u.y,
            state_rate: u.z,
        }
    }

    fn name(&self) -> &'static str {
        "transverse"
    }
}

/// A plain tracker for admissible references (Samson/Kanayama type):
/// with the error in the platform frame `e = R(θ)ᵀ(p_r − p)`, `e_θ = wrap(θ_r − θ)`
/// and the reference speeds `v_r = ν_{r,x}`, `ω_r`:
/// `v = v_r cos e_θ + k_x e_x`, `ω = ω_r + k_y v_r e_y + k_θ sin e_θ`.
/// It has no internal state; on non-admissible references it lags.
#[derive(Debug, Clone, PartialEq)]
pub struct FeasibleTracker {
    /// (k_x, k_y, k_θ) > 0.
    pub gain: [f64; 3],
}

impl PlatformTracker for FeasibleTracker {
    fn command(&mut self, g: &Pose2, g_r: &Pose2, nu_r: &Vector3<f64>, _state: f64) -> TrackerOutput {
        let e = rot2(g.z).transpose() * Vector2::new(g_r.x - g.x, g_r.y - g.y);
        let et = wrap_angle(g_r.z - g.z);
        let (vr, wr) = (nu_r.x, nu_r.z);
        let [kx, ky, kt] = self.gain;
        TrackerOutput {
            v: vr * et.cos() + kx * e.x,
            omega: wr + ky * vr * e.y + kt * et.sin(),
            state_rate: 0.0,
        }
    }

    fn name(&self) -> &'static str {
        "feasible"
    }
}
