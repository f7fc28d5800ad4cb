//! Small rigid-body helpers shared by the models (docs/conventions.md#notation, §1.2).
//!
//! Conventions: right-handed frames, z vertical; a transform `T_ab` maps
//! coordinates in frame b to frame a; roll–pitch–yaw angles follow URDF
//! (`R = Rz(yaw)·Ry(pitch)·Rx(roll)`).

use nalgebra::{Isometry3, IsometryMatrix3, Matrix2, Matrix3, Rotation3, Translation3, Vector3};

/// A rigid transform with a rotation-matrix representation.
pub type Transform = IsometryMatrix3<f64>;

/// Maps an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let mut r = a % two_pi;
    if r <= -std::f64::consts::PI {
        r += two_pi;
    } else if r > std::f64::consts::PI {
        r -= two_pi;
    }
    r
}

/// Planar rotation `R(θ)`.
pub fn rot2(theta: f64) -> Matrix2<f64> {
    let (s, c) = theta.sin_cos();
    Matrix2::new(c, -s, s, c)
}

/// Skew-symmetric matrix `[w]×` with `[w]× v = w × v`.
pub fn skew(w: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

/// Rotation vector `log(R)^∨` (axis × angle, angle in [0, π]).
///
/// Uses `vee(R − Rᵀ)/2` scaled by `θ / sin θ`, with the θ → 0 limit, and a
/// stable branch near θ = π.
pub fn log_so3(r: &Matrix3<f64>) -> Vector3<f64> {
    let cos = ((r.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
    let v = Vector3::new(r[(2, 1)] - r[(1, 2)], r[(0, 2)] - r[(2, 0)], r[(1, 0)] - r[(0, 1)]) * 0.5;
    let theta = v.norm().atan2(cos);
    if theta < 1e-6 {
        return v * (1.0 + theta * theta / 6.0);
    }
    if std::f64::consts::PI - theta < 1e-4 {
        // Near π: (R + Rᵀ)/2 = cos θ I + (1 − cos θ) a aᵀ; take the axis from
        // the column of a aᵀ with the largest diagonal, the sign from vee(R − Rᵀ).
        let sym = (r + r.transpose()) * 0.5;
        let aat = (sym - Matrix3::identity() * cos) / (1.0 - cos);
        let i = (0..3).max_by(|&i, &j| aat[(i, i)].total_cmp(&aat[(j, j)])).unwrap_or(0);
        let mut axis = aat.column(i).into_owned() / aat[(i, i)].max(1e-300).sqrt();
        axis.normalize_mut();
        if axis.dot(&v) < 0.0 {
            axis = -axis;
        }
        return axis * theta;
    }
    v * (theta / theta.sin())
}

/// The transform `Trans(xyz)·Rot(rpy)` (URDF `<origin xyz rpy>` convention).
pub fn transform_from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Transform {
    Transform::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

/// The modified Denavit–Hartenberg (Khalil–Kleinfinger) transform
/// `Rx(α)·Tx(d)·Rz(θ)·Tz(r)` (docs/models.md#modified-denavit-hartenberg-parameters).
pub fn mdh_transform(alpha: f64, d: f64, theta: f64, r: f64) -> Transform {
    let (sa, ca) = alpha.sin_cos();
    let (st, ct) = theta.sin_cos();
    let rot = Matrix3::new(ct, -st, 0.0, ca * st, ca * ct, -sa, sa * st, sa * ct, ca);
    Transform::from_parts(
        Translation3::new(d, -r * sa, r * ca),
        Rotation3::from_matrix_unchecked(rot),
    )
}

/// The platform pose transform `T_p(ξ_p) = Trans(x, y, 0)·Rz(θ)` (docs/models.md#forward-kinematics-tool-and-mounting).
pub fn planar_transform(x: f64, y: f64, theta: f64) -> Transform {
    let (s, c) = theta.sin_cos();
    Transform::from_parts(
        Translation3::new(x, y, 0.0),
        Rotation3::from_matrix_unchecked(Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)),
    )
}

/// Converts an [`Isometry3`] (unit quaternion) into a [`Transform`].
pub fn to_transform(iso: &Isometry3<f64>) -> Transform {
    Transform::from_parts(iso.translation, iso.rotation.to_rotation_matrix())
}

/// Right-multiplies a rotation by `Rz(q)` in place: `R ← R·Rz(q)`.
#[inline]
pub(crate) fn rotate_about_local_z(r: &mut Matrix3<f64>, q: f64) {
    let (s, c) = q.sin_cos();
    for row in 0..3 {
        let a = r[(row, 0)];
        let b = r[(row, 1)];
        r[(row, 0)] = a * c + b * s;
        r[(row, 1)] = -a * s + b * c;
    }
}

/// Exact displacement of a rigid body moving with constant body twist
/// `(v_x, v_y, ω)` during `dt` (the SE(2) exponential): returns the
/// displacement expressed in the initial body frame and the heading change.
pub fn se2_exp(vx: f64, vy: f64, omega: f64, dt: f64) -> (f64, f64, f64) {
    let phi = omega * dt;
    // V(φ) = [[sinφ/φ, −(1−cosφ)/φ], [(1−cosφ)/φ, sinφ/φ]]
    let (a, b) = if phi.abs() < 1e-6 {
        let p2 = phi * phi;
        (1.0 - p2 / 6.0, phi / 2.0 - phi * p2 / 24.0)
    } else {
        (phi.sin() / phi, (1.0 - phi.cos()) / phi)
    };
    ((a * vx - b * vy) * dt, (b * vx + a * vy) * dt, phi)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn wrap_is_in_range() {
        for k in -20..20 {
            let a = 0.37 * k as f64;
            let w = wrap_angle(a);
            assert!(w > -PI && w <= PI);
            assert!(((a - w) / (2.0 * PI)).fract().abs() < 1e-9 || ((a - w) / (2.0 * PI)).fract().abs() > 1.0 - 1e-9);
        }
        assert_eq!(wrap_angle(PI), PI);
        assert_eq!(wrap_angle(-PI), PI);
    }

    #[test]
    fn mdh_is_product_of_elementary_transforms() {
        let (alpha, d, theta, r) = (0.3, -0.2, 1.1, 0.45);
        let rx = Transform::from_parts(
            Translation3::identity(),
            Rotation3::from_axis_angle(&Vector3::x_axis(), alpha),
        );
        let tx = Transform::from_parts(Translation3::new(d, 0.0, 0.0), Rotation3::identity());
        let rz = Transform::from_parts(
            Translation3::identity(),
            Rotation3::from_axis_angle(&Vector3::z_axis(), theta),
        );
        let tz = Transform::from_parts(Translation3::new(0.0, 0.0, r), Rotation3::identity());
        let prod = rx * tx * rz * tz;
        let m = mdh_transform(alpha, d, theta, r);
        assert!((prod.to_homogeneous() - m.to_homogeneous()).abs().max() < 1e-12);
    }

    #[test]
    fn log_recovers_rotation_vectors() {
        for v in [
            Vector3::new(0.1, -0.2, 0.3),
            Vector3::new(1e-9, 0.0, 2e-9),
            Vector3::new(0.0, 3.1, 0.0),
            Vector3::new(1.0, 1.0, 1.0).normalize() * (PI - 1e-6),
        ] {
            let r = Rotation3::new(v);
            let l = log_so3(r.matrix());
            assert!((l - v).norm() < 1e-7, "{v} -> {l}");
        }
    }

    #[test]
    fn rotate_about_local_z_matches_product() {
        let mut r = *Rotation3::from_euler_angles(0.3, -0.4, 1.2).matrix();
        let expected = r * Rotation3::from_axis_angle(&Vector3::z_axis(), 0.7).matrix();
        rotate_about_local_z(&mut r, 0.7);
        assert!((r - expected).abs().max() < 1e-14);
    }

    #[test]
    fn se2_exp_matches_fine_integration() {
        let (vx, vy, w, dt) = (0.7, -0.2, 1.3, 0.4);
        let (mut x, mut y, mut th) = (0.0, 0.0, 0.0);
        let n = 100_000;
        let h = dt / n as f64;
        for _ in 0..n {
            let thm = th + 0.5 * w * h;
            x += (thm.cos() * vx - thm.sin() * vy) * h;
            y += (thm.sin() * vx + thm.cos() * vy) * h;
            th += w * h;
        }
        let (dx, dy, dth) = se2_exp(vx, vy, w, dt);
        assert!((dx - x).abs() < 1e-9 && (dy - y).abs() < 1e-9 && (dth - th).abs() < 1e-12);
    }
}
