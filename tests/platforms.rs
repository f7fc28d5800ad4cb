//! Platform models (docs/models.md#wheeled-platforms, §10.6): C1*(β_s)Σ(β_s) = 0, rank Σ = δ_m, the
//! class computed from the wheel list, ∂Σ/∂β, A(q)S(q) = 0, wheel-rate
//! formulas, S(q), and integration without sideways slip.

mod common;

use common::*;
use nalgebra::{DMatrix, DVector, Matrix3xX};
use tandem::{Platform, PlatformGeometry};

fn all_platforms() -> Vec<Platform> {
    [
        PlatformGeometry::ThreeOmniwheels {
            wheel_radius: 0.05,
            wheel_distance: 0.3,
        },
        PlatformGeometry::Mecanum {
            wheel_radius: 0.05,
            half_length: 0.3,
            half_width: 0.2,
        },
        PlatformGeometry::Unicycle {
            wheel_radius: 0.1,
            half_track: 0.2,
        },
        PlatformGeometry::SteeredCentred { wheel_radius: 0.1 },
        PlatformGeometry::CarLike {
            wheel_radius: 0.15,
            half_track: 0.3,
            wheelbase: 0.6,
        },
        PlatformGeometry::DoubleSteered {
            wheel_radius: 0.1,
            half_wheelbase: 0.4,
        },
    ]
    .into_iter()
    .map(|g| Platform::new(g).unwrap())
    .collect()
}

fn sigma(p: &Platform, beta: &[f64]) -> DMatrix<f64> {
    let mut s = Matrix3xX::zeros(p.mobility());
    p.sigma_into(beta, &mut s);
    DMatrix::from_column_slice(3, p.mobility(), s.as_slice())
}

#[test]
fn sigma_spans_the_kernel_of_the_nonslip_rows() {
    let mut rng = Rng::new(21);
    let expected_class = [(3, 0), (3, 0), (2, 0), (2, 1), (1, 1), (1, 2)];
    for (p, class) in all_platforms().iter().zip(expected_class) {
        assert_eq!((p.mobility(), p.steerability()), class, "{}", p.class_name());
        for _ in 0..20 {
            let beta = rng.vec(p.steerability(), -1.2, 1.2);
            let s = sigma(p, &beta);
            let c1 = p.nonslip_rows(&beta);
            if c1.nrows() > 0 {
                assert!(max_abs(&(&c1 * &s)) < 1e-12, "{}: C1*Σ ≠ 0", p.class_name());
            }
            assert_eq!(s.rank(1e-9), p.mobility(), "{}: rank Σ", p.class_name());
            assert_eq!(
                p.classify_from_wheels(&beta),
                class,
                "{}: class from wheels",
                p.class_name()
            );
        }
    }
}

#[test]
fn sigma_derivative_matches_finite_differences() {
    let mut rng = Rng::new(22);
    for p in all_platforms().iter().filter(|p| p.steerability() > 0) {
        for _ in 0..20 {
            let beta = rng.vec(p.steerability(), -1.2, 1.2);
            for j in 0..p.steerability() {
                let mut d = Matrix3xX::zeros(p.mobility());
                p.sigma_derivative_into(&beta, j, &mut d);
                let fd = (sigma(p, &bump(&beta, j, H)) - sigma(p, &bump(&beta, j, -H))) / (2.0 * H);
                let d = DMatrix::from_column_slice(3, p.mobility(), d.as_slice());
                assert!(max_abs(&(d - fd)) < 1e-8, "{}", p.class_name());
            }
        }
    }
}

#[test]
fn double_steered_degenerate_configuration_is_rejected() {
    let p = &all_platforms()[5];
    let half_pi = std::f64::consts::FRAC_PI_2;
    assert!(p.is_degenerate(&[half_pi, half_pi]));
    assert!(!p.is_degenerate(&[0.3, -0.2]));
    let robot = tandem::MobileManipulator::new("ds", p.clone(), tandem::Transform::identity(), rprr_arm());
    let mut kin = tandem::Kinematics::new(&robot);
    let err = kin
        .update(&[0.0, 0.0, 0.0, half_pi, half_pi, 0.0, 0.0, 0.0, 0.0])
        .unwrap_err();
    assert!(matches!(err, tandem::Error::DegenerateSteering { .. }), "{err}");
}

#[test]
fn admissible_motions_satisfy_the_pfaffian_constraints() {
    // A(q) S(q) u = 0 for every u, and a sideways velocity of a unicycle is
    // reported with its size.
    let mut rng = Rng::new(23);
    for robot in all_robots() {
        for _ in 0..20 {
            let q = random_q(&robot, &mut rng);
            let u = rng.vec(robot.n_u(), -1.0, 1.0);
            let mut qd = vec![0.0; robot.nq()];
            robot.qdot_into(&q, &u, &mut qd).unwrap();
            let res = robot.nonholonomic_residual(&q, &qd).unwrap();
            assert!(res < 1e-12, "{}: residual {res}", robot.name());
            // S(q) as a matrix gives the same q̇.
            let mut s = DMatrix::zeros(robot.nq(), robot.n_u());
            robot.configuration_map_into(&q, &mut s).unwrap();
            let qd2 = &s * DVector::from_column_slice(&u);
            assert!(qd2.iter().zip(&qd).all(|(a, b)| (a - b).abs() < 1e-14));
        }
    }
    let robot = robot_file("pmm2r.toml");
    let theta: f64 = 0.7;
    let q = [0.0, 0.0, theta, 0.1, 0.2];
    let sideways = [-theta.sin() * 0.3, theta.cos() * 0.3, 0.0, 0.0, 0.0];
    assert!((robot.nonholonomic_residual(&q, &sideways).unwrap() - 0.3).abs() < 1e-12);
}

#[test]
fn unicycle_never_slips_sideways_when_integrated() {
    let robot = robot_file("frankie.toml");
    let mut rng = Rng::new(24);
    let mut q = random_q(&robot, &mut rng);
    let mut next = vec![0.0; robot.nq()];
    let mut qd = vec![0.0; robot.nq()];
    for _ in 0..2000 {
        let u = rng.vec(robot.n_u(), -1.5, 1.5);
        let dt = rng.uniform(0.001, 0.1);
        robot.integrate(&q, &u, dt, &mut next).unwrap();
        // The step is an exact arc: the chord is along the mean heading …
        let mid = q[2] + 0.5 * u[1] * dt;
        let (dx, dy) = (next[0] - q[0], next[1] - q[1]);
        assert!((-dx * mid.sin() + dy * mid.cos()).abs() < 1e-12);
        // … of length |2v/ω · sin(ωdt/2)|, and the state derivative has no
        // lateral component.
        let chord = if u[1].abs() > 1e-9 {
            (2.0 * u[0] / u[1] * (u[1] * dt / 2.0).sin()).abs()
        } else {
            (u[0] * dt).abs()
        };
        assert!(((dx * dx + dy * dy).sqrt() - chord).abs() < 1e-12);
        robot.qdot_into(&next, &u, &mut qd).unwrap();
        assert!((-qd[0] * next[2].sin() + qd[1] * next[2].cos()).abs() < 1e-12);
        q.copy_from_slice(&next);
    }
}

#[test]
fn integration_with_steering_matches_a_fine_reference() {
    // Car-like base with a steering rate: the RK4 step against 20 000 Euler-midpoint sub-steps.
    let robot = robot_file("car_panda.toml");
    let mut rng = Rng::new(25);
    for _ in 0..10 {
        let q = random_q(&robot, &mut rng);
        let u = rng.vec(robot.n_u(), -1.0, 1.0);
        let dt = 0.05;
        let mut next = vec![0.0; robot.nq()];
        robot.integrate(&q, &u, dt, &mut next).unwrap();
        let mut r = q.clone();
        let n = 20_000;
        let h = dt / n as f64;
        let mut qd = vec![0.0; robot.nq()];
        for _ in 0..n {
            robot.qdot_into(&r, &u, &mut qd).unwrap();
            let mid: Vec<f64> = r.iter().zip(&qd).map(|(a, b)| a + 0.5 * h * b).collect();
            robot.qdot_into(&mid, &u, &mut qd).unwrap();
            r.iter_mut().zip(&qd).for_each(|(a, b)| *a += h * b);
        }
        let err = next.iter().zip(&r).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(err < 1e-9, "car step error {err:e}");
        assert!(
            robot
                .nonholonomic_residual(&next, &{
                    robot.qdot_into(&next, &u, &mut qd).unwrap();
                    qd.clone()
                })
                .unwrap()
                < 1e-12
        );
    }
}

#[test]
fn wheel_rates_follow_the_closed_forms_and_round_trip() {
    let p = all_platforms();
    let mut rng = Rng::new(26);
    for _ in 0..20 {
        // Unicycle: φ̇_R = (v + bω)/r, φ̇_L = (v − bω)/r.
        let (v, w) = (rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0));
        let mut out = [0.0; 2];
        p[2].wheel_rates_into(&[], &[v, w], &mut out);
        assert!((out[0] - (v + 0.2 * w) / 0.1).abs() < 1e-12 && (out[1] - (v - 0.2 * w) / 0.1).abs() < 1e-12);
        // Car: φ̇_F = η/r, φ̇_R = η(cos β + b sin β / L)/r, φ̇_L = η(cos β − b sin β / L)/r.
        let (eta, beta) = (rng.uniform(-1.0, 1.0), rng.uniform(-0.6, 0.6));
        let mut out = [0.0; 3];
        p[4].wheel_rates_into(&[beta], &[eta], &mut out);
        let (b, l, r) = (0.3, 0.6, 0.15);
        assert!((out[0] - eta / r).abs() < 1e-12);
        assert!((out[1] - eta * (beta.cos() + b * beta.sin() / l) / r).abs() < 1e-12);
        assert!((out[2] - eta * (beta.cos() - b * beta.sin() / l) / r).abs() < 1e-12);
        // Three omniwheels: φ̇_i = (−sin κ_i ν_x + cos κ_i ν_y + L ν_θ)/r.
        let nu = rng.vec(3, -1.0, 1.0);
        let mut out = [0.0; 3];
        p[0].wheel_rates_into(&[], &nu, &mut out);
        for (i, o) in out.iter().enumerate() {
            let k = i as f64 * 2.0 * std::f64::consts::PI / 3.0;
            assert!((o - (-k.sin() * nu[0] + k.cos() * nu[1] + 0.3 * nu[2]) / 0.05).abs() < 1e-12);
        }
        // Mecanum, front-left: (ν_x − ν_y − (l_x + l_y) ν_θ)/r.
        let mut out = [0.0; 4];
        p[1].wheel_rates_into(&[], &nu, &mut out);
        assert!((out[0] - (nu[0] - nu[1] - 0.5 * nu[2]) / 0.05).abs() < 1e-12);
    }
    // Round trip: η_p recovered from the wheel rates by least squares.
    for pl in &p {
        let beta = rng.vec(pl.steerability(), -0.5, 0.5);
        let eta = DVector::from_vec(rng.vec(pl.mobility(), -1.0, 1.0));
        let w = pl.wheel_rate_matrix(&beta);
        if matches!(pl.geometry(), PlatformGeometry::SteeredCentred { .. }) {
            // A single wheel at O' does not spin when the platform turns in
            // place: ω is not observable from the wheel rate.
            assert_eq!(w.rank(1e-9), 1);
            continue;
        }
        let rates = &w * &eta;
        let back = w.clone().pseudo_inverse(1e-12).unwrap() * rates;
        assert!((back - eta).abs().max() < 1e-10, "{}", pl.class_name());
    }
}
