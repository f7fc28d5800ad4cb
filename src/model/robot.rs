//! The wheeled mobile manipulator: platform + constant mount + arm (docs/models.md#the-wheeled-mobile-manipulator).
//!
//! Layouts (documented once, used everywhere):
//!
//! * configuration `q = (x, y, θ, β_s, q_a)` ∈ R^{3+δ_s+n_a} for a mobile
//!   platform, `q = q_a` for a fixed base (x, y in m, angles in rad);
//! * control of mobility `η = (η_p, q̇_a)` ∈ R^{Δm}, `Δm = δ_m + n_a`;
//! * control of manoeuvrability `u = (η_p, q̇_a, ζ_p)` ∈ R^{ΔM},
//!   `ΔM = Δm + δ_s`, ζ_p the steering rates;
//! * `q̇ = S(q) u` with `S = [[R3(θ)Σ(β_s), 0, 0], [0, 0, I_{δs}], [0, I_{na}, 0]]`
//!   (docs/models.md#configuration-kinematic-model).
//!
//! The EE pose is `^wT_E(q) = T_p(ξ_p) · T_mount · ^0T_{n_a}(q_a) · T_tool`.

use nalgebra::{DMatrix, Vector3};

use super::{CollisionGeometry, Platform, SerialArm};
use crate::error::{Error, Result, check_vector};
use crate::math::{Transform, se2_exp};

/// A wheeled platform carrying a serial arm.
#[derive(Debug, Clone)]
pub struct MobileManipulator {
    name: String,
    platform: Platform,
    mount: Transform,
    arm: SerialArm,
    collision: CollisionGeometry,
}

impl MobileManipulator {
    /// Assembles a robot; `mount = ^{R'}T_0` places the arm base in the
    /// platform frame.
    /// The collision geometry is the default of
    /// [`CollisionGeometry::default_for`]; replace it with
    /// [`MobileManipulator::with_collision`].
    pub fn new(name: impl Into<String>, platform: Platform, mount: Transform, arm: SerialArm) -> Self {
        let collision = CollisionGeometry::default_for(arm.dof(), platform.posture_dim() == 3);
        MobileManipulator {
            name: name.into(),
            platform,
            mount,
            arm,
            collision,
        }
    }

    /// Replaces the collision geometry after checking its dimensions.
    pub fn with_collision(mut self, collision: CollisionGeometry) -> Result<Self> {
        let n = self.arm.dof() + 1;
        if collision.link_radii.len() != n {
            return Err(Error::DimensionMismatch {
                what: "collision link_radii (one per arm body 0..=n_a)".into(),
                expected: n,
                got: collision.link_radii.len(),
            });
        }
        if let Some((i, r)) = collision
            .link_radii
            .iter()
            .enumerate()
            .find(|(_, r)| !(r.is_finite() && **r >= 0.0))
        {
            return Err(Error::param(
                format!("collision.link_radii[{i}]"),
                format!("must be ≥ 0, got {r}"),
            ));
        }
        for (a, b) in &collision.self_pairs {
            for body in [a, b] {
                if let crate::kinematics::Body::Link(i) = body
                    && *i >= n
                {
                    return Err(Error::param(
                        "collision.self_collision",
                        format!("body link{i} does not exist (arm bodies are link0..link{})", n - 1),
                    ));
                }
            }
            if a == b {
                return Err(Error::param(
                    "collision.self_collision",
                    format!("a body cannot collide with itself ({a:?})"),
                ));
            }
        }
        self.collision = collision;
        Ok(self)
    }

    /// The robot's collision geometry.
    pub fn collision(&self) -> &CollisionGeometry {
        &self.collision
    }

    /// Robot name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The platform.
    pub fn platform(&self) -> &Platform {
        &self.platform
    }

    /// The arm.
    pub fn arm(&self) -> &SerialArm {
        &self.arm
    }

    /// Constant transform from the platform frame R' to the arm base frame.
    pub fn mount(&self) -> &Transform {
        &self.mount
    }

    /// Dimension of q: `posture (3 or 0) + δ_s + n_a`.
    pub fn nq(&self) -> usize {
        self.platform.posture_dim() + self.platform.steerability() + self.arm.dof()
    }

    /// Degree of mobility Δm = δ_m + n_a (dimension of η).
    pub fn n_eta(&self) -> usize {
        self.platform.mobility() + self.arm.dof()
    }

    /// Dimension of u, ΔM = Δm + δ_s.
    pub fn n_u(&self) -> usize {
        self.n_eta() + self.platform.steerability()
    }

    /// Index in q of the first steering angle β_s.
    pub fn steering_offset(&self) -> usize {
        self.platform.posture_dim()
    }

    /// Index in q of the first arm joint.
    pub fn arm_offset(&self) -> usize {
        self.platform.posture_dim() + self.platform.steerability()
    }

    /// Names of the components of q, in order.
    pub fn q_names(&self) -> Vec<String> {
        let mut v: Vec<String> = Vec::with_capacity(self.nq());
        if self.platform.posture_dim() == 3 {
            v.extend(["x", "y", "theta"].map(String::from));
        }
        v.extend((0..self.platform.steerability()).map(|i| format!("beta_{}", i + 1)));
        v.extend(self.arm.joints().iter().map(|j| j.name.clone()));
        v
    }

    /// Names of the components of η, in order.
    pub fn eta_names(&self) -> Vec<String> {
        let mut v: Vec<String> = self.platform.eta_names().iter().map(|s| s.to_string()).collect();
        v.extend(self.arm.joints().iter().map(|j| format!("{}_dot", j.name)));
        v
    }

    /// Names of the components of u = (η, ζ): [`MobileManipulator::eta_names`]
    /// followed by the steering rates `zeta_1`, … (rad/s).
    pub fn u_names(&self) -> Vec<String> {
        let mut v = self.eta_names();
        v.extend((0..self.platform.steerability()).map(|i| format!("zeta_{}", i + 1)));
        v
    }

    /// Lower and upper bounds on η: platform velocity limits followed by the
    /// arm joint velocity limits (±q̇_max).
    pub fn eta_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let l = self.platform.limits();
        let mut lo = l.velocity_min.clone();
        let mut hi = l.velocity_max.clone();
        for j in self.arm.joints() {
            lo.push(-j.limits.velocity);
            hi.push(j.limits.velocity);
        }
        (lo, hi)
    }

    /// Acceleration bounds on u (length ΔM: η_p, the arm joints, then the
    /// steering rates ζ, which have none), in units of u per s; `inf` where
    /// the robot states none.
    pub fn acceleration_bounds(&self) -> Vec<f64> {
        let mut a = self.platform.limits().acceleration_max.clone();
        a.extend(self.arm.joints().iter().map(|j| j.limits.acceleration));
        a.resize(self.n_u(), f64::INFINITY);
        a
    }

    /// Sets the arm joints' acceleration limits (one per joint, > 0, `inf` =
    /// none).
    pub fn set_joint_acceleration_limits(&mut self, max: &[f64]) -> Result<()> {
        self.arm.set_acceleration_limits(max)
    }

    /// Checks that `q` has length nq and finite components.
    pub fn check_q(&self, q: &[f64]) -> Result<()> {
        check_vector("configuration q", q, self.nq())
    }

    /// Writes `S(q)` (nq × ΔM) into `out` (docs/models.md#configuration-kinematic-model). `out` must already have
    /// that shape; no allocation.
    pub fn configuration_map_into(&self, q: &[f64], out: &mut DMatrix<f64>) -> Result<()> {
        self.check_q(q)?;
        if out.shape() != (self.nq(), self.n_u()) {
            return Err(Error::DimensionMismatch {
                what: "S(q) output rows × columns".into(),
                expected: self.nq() * self.n_u(),
                got: out.len(),
            });
        }
        out.fill(0.0);
        let (dm, ds, na) = (self.platform.mobility(), self.platform.steerability(), self.arm.dof());
        let (po, so, ao) = (0, self.steering_offset(), self.arm_offset());
        if self.platform.posture_dim() == 3 {
            let (s, c) = q[2].sin_cos();
            let beta = &q[so..so + ds];
            let mut e = [0.0; 3];
            for j in 0..dm {
                e.iter_mut().for_each(|v| *v = 0.0);
                e[j] = 1.0;
                let nu = self.platform.body_velocity(beta, &e[..dm]);
                out[(po, j)] = c * nu.x - s * nu.y;
                out[(po + 1, j)] = s * nu.x + c * nu.y;
                out[(po + 2, j)] = nu.z;
            }
        }
        for i in 0..ds {
            out[(so + i, dm + na + i)] = 1.0;
        }
        for i in 0..na {
            out[(ao + i, dm + i)] = 1.0;
        }
        Ok(())
    }

    /// `q̇ = S(q) u`, written into `qdot` (length nq). No allocation.
    pub fn qdot_into(&self, q: &[f64], u: &[f64], qdot: &mut [f64]) -> Result<()> {
        self.check_q(q)?;
        check_vector("control u", u, self.n_u())?;
        check_vector_len("q̇ output", qdot.len(), self.nq())?;
        self.qdot_unchecked(q, u, qdot);
        Ok(())
    }

    fn qdot_unchecked(&self, q: &[f64], u: &[f64], qdot: &mut [f64]) {
        let (dm, ds, na) = (self.platform.mobility(), self.platform.steerability(), self.arm.dof());
        let (so, ao) = (self.steering_offset(), self.arm_offset());
        if self.platform.posture_dim() == 3 {
            let nu = self.platform.body_velocity(&q[so..so + ds], &u[..dm]);
            let (s, c) = q[2].sin_cos();
            qdot[0] = c * nu.x - s * nu.y;
            qdot[1] = s * nu.x + c * nu.y;
            qdot[2] = nu.z;
        }
        qdot[so..so + ds].copy_from_slice(&u[dm + na..dm + na + ds]);
        qdot[ao..ao + na].copy_from_slice(&u[dm..dm + na]);
    }

    /// Integrates `q̇ = S(q) u` over `dt` with u held constant (zero-order
    /// hold) and writes the result into `q_next`.
    ///
    /// Without steering (δ_s = 0) the platform moves with a constant body
    /// twist ν = Σ η_p and the step is exact (SE(2) exponential), so a
    /// nonholonomic platform never slips sideways. With steering, Σ(β_s)
    /// changes during the step and the platform part is integrated by RK4 with
    /// `substeps` sub-steps; the arm and steering coordinates are exact.
    /// No allocation.
    pub fn integrate(&self, q: &[f64], u: &[f64], dt: f64, q_next: &mut [f64]) -> Result<()> {
        self.check_q(q)?;
        check_vector("control u", u, self.n_u())?;
        check_vector_len("integrated q output", q_next.len(), self.nq())?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(Error::param(
                "dt",
                format!("time step must be positive and finite, got {dt}"),
            ));
        }
        let (dm, ds, na) = (self.platform.mobility(), self.platform.steerability(), self.arm.dof());
        let (so, ao) = (self.steering_offset(), self.arm_offset());
        q_next.copy_from_slice(q);
        for i in 0..na {
            q_next[ao + i] = q[ao + i] + u[dm + i] * dt;
        }
        if self.platform.posture_dim() == 0 {
            return Ok(());
        }
        let eta_p = &u[..dm];
        let zeta = &u[dm + na..dm + na + ds];
        if ds == 0 {
            let nu = self.platform.body_velocity(&[], eta_p);
            let (dx, dy, dth) = se2_exp(nu.x, nu.y, nu.z, dt);
            let (s, c) = q[2].sin_cos();
            q_next[0] = q[0] + c * dx - s * dy;
            q_next[1] = q[1] + s * dx + c * dy;
            q_next[2] = q[2] + dth;
            return Ok(());
        }
        // RK4 on (x, y, θ, β_s) with β̇_s = ζ constant.
        const SUBSTEPS: usize = 8;
        let h = dt / SUBSTEPS as f64;
        let mut state = [0.0f64; 5];
        state[..3].copy_from_slice(&q[..3]);
        state[3..3 + ds].copy_from_slice(&q[so..so + ds]);
        let f = |st: &[f64; 5]| -> [f64; 5] {
            let nu: Vector3<f64> = self.platform.body_velocity(&st[3..3 + ds], eta_p);
            let (s, c) = st[2].sin_cos();
            let mut d = [0.0; 5];
            d[0] = c * nu.x - s * nu.y;
            d[1] = s * nu.x + c * nu.y;
            d[2] = nu.z;
            d[3..3 + ds].copy_from_slice(zeta);
            d
        };
        let axpy = |a: &[f64; 5], k: &[f64; 5], t: f64| -> [f64; 5] { std::array::from_fn(|i| a[i] + t * k[i]) };
        for _ in 0..SUBSTEPS {
            let k1 = f(&state);
            let k2 = f(&axpy(&state, &k1, h / 2.0));
            let k3 = f(&axpy(&state, &k2, h / 2.0));
            let k4 = f(&axpy(&state, &k3, h));
            for i in 0..5 {
                state[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
        q_next[..3].copy_from_slice(&state[..3]);
        q_next[so..so + ds].copy_from_slice(&state[3..3 + ds]);
        Ok(())
    }

    /// Largest violation of the platform's non-slip constraints by a
    /// configuration rate q̇ (m/s): `max_i |A_i(q) q̇|` (docs/models.md#platform-models). Zero for
    /// every `q̇ = S(q)u`.
    pub fn nonholonomic_residual(&self, q: &[f64], qdot: &[f64]) -> Result<f64> {
        self.check_q(q)?;
        check_vector("configuration rate q̇", qdot, self.nq())?;
        if self.platform.posture_dim() == 0 {
            return Ok(0.0);
        }
        let so = self.steering_offset();
        let beta = &q[so..so + self.platform.steerability()];
        Ok(self
            .platform
            .nonholonomic_residual(q[2], beta, &Vector3::new(qdot[0], qdot[1], qdot[2])))
    }
}

fn check_vector_len(what: &str, got: usize, expected: usize) -> Result<()> {
    if got != expected {
        Err(Error::DimensionMismatch {
            what: what.to_string(),
            expected,
            got,
        })
    } else {
        Ok(())
    }
}
