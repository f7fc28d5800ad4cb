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

    #[test]
    fn integration_keeps_admissible_motion((robot, q, u) in robot_q_u(), dt in 0.001..0.2f64) {
        let mut next = vec![0.0; robot.nq()];
        robot.integrate(&q, &u, dt, &mut next).unwrap();
        prop_assert!(next.iter().all(|v| v.is_finite()));
        let mut qd = vec![0.0; robot.nq()];
        robot.qdot_into(&next, &u, &mut qd).unwrap();
        prop_assert!(robot.nonholonomic_residual(&next, &qd).unwrap() < 1e-10);
    }
}
