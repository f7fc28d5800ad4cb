//! Property tests on random MDH arms (1–8 joints, mixed revolute/prismatic)
//! on random platforms of every class: FK is a proper rigid transform, J̄
//! matches finite differences, and the model never panics.

mod common;

use common::strategies::robot_q_u;
use common::*;
use proptest::prelude::*;
use tandem::{Kinematics, Measure, TaskRows};

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn fk_is_rigid_and_jacobian_matches_finite_differences((robot, q, u) in robot_q_u()) {
        let mut kin = Kinematics::new(&robot);
        kin.update(&q).unwrap();
        for i in 0..=robot.arm().dof() {
            let r = kin.link_frame(i).unwrap().rotation.matrix();
            prop_assert!((r.transpose() * r - nalgebra::Matrix3::identity()).abs().max() < 1e-12);
            prop_assert!((r.determinant() - 1.0).abs() < 1e-12);
        }
        let r = kin.ee_pose().rotation.matrix();
        prop_assert!((r.transpose() * r - nalgebra::Matrix3::identity()).abs().max() < 1e-12);
        prop_assert!((r.determinant() - 1.0).abs() < 1e-12);

        let eta = nalgebra::DVector::from_column_slice(&u[..robot.n_eta()]);
        let err = (kin.jacobian() * eta - ee_twist_fd(&robot, &q, &u)).abs().max();
        prop_assert!(err < 1e-6, "J̄η vs FD: {err:e}");

        let mut grad = vec![0.0; robot.nq()];
        for m in [Measure::Whole, Measure::Arm, Measure::Product] {
            let w = kin.manipulability_gradient_into(m, TaskRows::Position, &mut grad).unwrap();
            prop_assert!(w.is_finite() && w >= 0.0 && grad.iter().all(|g| g.is_finite()));
        }
    }

}

/// A fine reference integration of q̇ = S(q)u with u held: RK4 with 2000
/// sub-steps on the whole configuration.
fn fine_integration(robot: &tandem::MobileManipulator, q: &[f64], u: &[f64], dt: f64) -> Vec<f64> {
    let n = 2000;
    let h = dt / n as f64;
    let nq = q.len();
    let mut x = q.to_vec();
    let (mut k1, mut k2, mut k3, mut k4) = (vec![0.0; nq], vec![0.0; nq], vec![0.0; nq], vec![0.0; nq]);
    let mut tmp = vec![0.0; nq];
    for _ in 0..n {
        robot.qdot_into(&x, u, &mut k1).unwrap();
        tmp.iter_mut()
            .enumerate()
            .for_each(|(i, t)| *t = x[i] + 0.5 * h * k1[i]);
        robot.qdot_into(&tmp, u, &mut k2).unwrap();
        tmp.iter_mut()
            .enumerate()
            .for_each(|(i, t)| *t = x[i] + 0.5 * h * k2[i]);
        robot.qdot_into(&tmp, u, &mut k3).unwrap();
        tmp.iter_mut().enumerate().for_each(|(i, t)| *t = x[i] + h * k3[i]);
        robot.qdot_into(&tmp, u, &mut k4).unwrap();
        for i in 0..nq {
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
    x
}

/// A robot of one platform class (index 0..7 in the order of
/// `PlatformGeometry`) with a random arm, q, u (steering rates included) and dt.
fn class_case(class: usize) -> impl Strategy<Value = (tandem::MobileManipulator, Vec<f64>, Vec<f64>, f64)> {
    use common::strategies::{mdh_row, transform};
    use tandem::{MobileManipulator, Platform, PlatformGeometry, SerialArm};
    (
        prop::array::uniform3(0.05..1.0f64),
        transform(),
        prop::collection::vec(mdh_row(), 1..=6),
        transform(),
    )
        .prop_map(move |([a, b, c], mount, rows, tool)| {
            let g = match class {
                0 => PlatformGeometry::Fixed,
                1 => PlatformGeometry::ThreeOmniwheels {
                    wheel_radius: a,
                    wheel_distance: b,
                },
                2 => PlatformGeometry::Mecanum {
                    wheel_radius: a,
                    half_length: b,
                    half_width: c,
                },
                3 => PlatformGeometry::Unicycle {
                    wheel_radius: a,
                    half_track: b,
                },
                4 => PlatformGeometry::SteeredCentred { wheel_radius: a },
                5 => PlatformGeometry::CarLike {
                    wheel_radius: a,
                    half_track: b,
                    wheelbase: c,
                },
                _ => PlatformGeometry::DoubleSteered {
                    wheel_radius: a,
                    half_wheelbase: b,
                },
            };
            let arm = SerialArm::from_mdh(&rows, tool).unwrap();
            MobileManipulator::new("random", Platform::new(g).unwrap(), mount, arm)
        })
        .prop_flat_map(|r| {
            let (nq, nu) = (r.nq(), r.n_u());
            (
                Just(r),
                prop::collection::vec(-3.0..3.0f64, nq),
                prop::collection::vec(-1.0..1.0f64, nu),
                0.001..0.2f64,
            )
        })
        .prop_map(|(r, mut q, u, dt)| {
            let (so, ds) = (r.steering_offset(), r.platform().steerability());
            for b in &mut q[so..so + ds] {
                *b *= 0.4; // |β| < 1.2 rad, away from the (1,2) degeneracy
            }
            (r, q, u, dt)
        })
}

#[test]
fn integration_keeps_admissible_motion() {
    // For every platform class: the step of `integrate` (exact for
    // platforms without steering, RK4 with 8 sub-steps with steering) is the
    // solution of q̇ = S(q)u with u held — it matches a fine reference
    // integration — so the motion is admissible along the whole step; the
    // end state is finite and the rate there satisfies the non-slip rows.
    use proptest::test_runner::{Config, TestRunner};
    for class in 0..7 {
        let mut runner = TestRunner::new(Config {
            cases: 60,
            failure_persistence: None,
            ..Config::default()
        });
        runner
            .run(&class_case(class), |(robot, q, u, dt)| {
                let mut next = vec![0.0; robot.nq()];
                robot.integrate(&q, &u, dt, &mut next).unwrap();
                prop_assert!(next.iter().all(|v| v.is_finite()));
                let reference = fine_integration(&robot, &q, &u, dt);
                let err = next
                    .iter()
                    .zip(&reference)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                let tol = if robot.platform().steerability() == 0 {
                    1e-10
                } else {
                    1e-6
                };
                prop_assert!(
                    err < tol,
                    "class {class} ({}): integrate vs fine RK4 differ by {err:e} (dt = {dt})",
                    robot.platform().class_name()
                );
                let mut qd = vec![0.0; robot.nq()];
                robot.qdot_into(&next, &u, &mut qd).unwrap();
                prop_assert!(robot.nonholonomic_residual(&next, &qd).unwrap() < 1e-10);
                Ok(())
            })
            .unwrap_or_else(|e| panic!("{e}"));
    }
}
