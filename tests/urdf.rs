//! The URDF constructor: the Panda written from the MDH table agrees with the
//! MDH Panda to 1e−12; branches are ignored; fixed joints are folded.

mod common;

use common::*;
use tandem::{Body, JointKind, SerialArm, Transform};

#[test]
fn urdf_panda_matches_mdh_panda() {
    let mdh = robot_file("frankie.toml");
    let urdf = robot_file("frankie_urdf.toml");
    assert_eq!(urdf.arm().dof(), 7, "wheels, camera mast and fingers must be ignored");
    assert_eq!(mdh.nq(), urdf.nq());
    let mut rng = Rng::new(31);
    let mut worst: f64 = 0.0;
    for _ in 0..50 {
        let q = random_q(&mdh, &mut rng);
        let (a, b) = (kin_at(&mdh, &q), kin_at(&urdf, &q));
        let dp = (a.ee_pose().to_homogeneous() - b.ee_pose().to_homogeneous())
            .abs()
            .max();
        let dj = (a.jacobian() - b.jacobian()).abs().max();
        worst = worst.max(dp).max(dj);
        // Each MDH body frame equals the URDF link frame of the same joint.
        for i in 1..=7 {
            let d = (a.link_frame(i).unwrap().to_homogeneous() - b.link_frame(i).unwrap().to_homogeneous())
                .abs()
                .max();
            worst = worst.max(d);
        }
    }
    assert!(worst < 1e-12, "MDH vs URDF worst difference {worst:e}");
}

#[test]
fn urdf_links_know_their_bodies() {
    let urdf = robot_file("frankie_urdf.toml");
    let arm = urdf.arm();
    assert_eq!(arm.link("panda_link0").unwrap().body, 0);
    assert_eq!(arm.link("panda_link3").unwrap().body, 3);
    let hand = arm.link("panda_hand").unwrap();
    assert_eq!(hand.body, 7);
    // link8 is Tz(0.107) from link7, the hand is rotated by −π/4 about z.
    let t = hand.offset.translation.vector;
    assert!((t.z - 0.107).abs() < 1e-15 && t.x.abs() < 1e-15);
    let yaw = hand.offset.rotation.euler_angles().2;
    assert!((yaw + std::f64::consts::FRAC_PI_4).abs() < 1e-15);
    // The hand frame placed with its offset equals the EE frame minus the TCP offset.
    let kin = kin_at(&urdf, &random_q(&urdf, &mut Rng::new(3)));
    let hand_world = kin.body_frame(Body::Link(hand.body)).unwrap() * hand.offset;
    let tcp = hand_world * Transform::translation(0.0, 0.0, 0.1034);
    assert!((tcp.to_homogeneous() - kin.ee_pose().to_homogeneous()).abs().max() < 1e-12);
    // Branch links are not part of the chain.
    let err = arm.link("left_wheel").unwrap_err().to_string();
    assert!(err.contains("panda_hand_tcp"), "{err}");
}

#[test]
fn tilted_urdf_axes_prismatic_and_continuous_joints() {
    let arm = SerialArm::from_urdf_str(TILTED_URDF, "world", "tip", Transform::identity()).unwrap();
    assert_eq!(arm.dof(), 3, "the side branch must be ignored");
    let kinds: Vec<JointKind> = arm.joints().iter().map(|j| j.kind).collect();
    assert_eq!(kinds, [JointKind::Revolute, JointKind::Prismatic, JointKind::Revolute]);
    assert!(
        arm.joints()[2].limits.min.is_infinite(),
        "continuous joint is unlimited"
    );
    assert!((arm.joints()[0].axis.norm() - 1.0).abs() < 1e-15, "axis normalised");
    assert!((arm.joints()[1].limits.max - 0.4).abs() < 1e-15);
    // Closed-form FK at q = 0: the product of the origins.
    let expected = tandem::math::transform_from_xyz_rpy([0.1, 0.0, 0.2], [0.1, 0.2, 0.3])
        * tandem::math::transform_from_xyz_rpy([0.0, 0.3, 0.0], [0.0, 0.0, 0.5])
        * tandem::math::transform_from_xyz_rpy([0.0, 0.0, 0.15], [0.3, 0.0, 0.0])
        * tandem::math::transform_from_xyz_rpy([0.2, 0.0, 0.0], [0.0, -0.4, 0.0])
        * tandem::math::transform_from_xyz_rpy([0.0, 0.1, 0.05], [0.0, 0.0, 0.0]);
    let fk = arm.ee_pose(&[0.0, 0.0, 0.0]).unwrap();
    assert!((fk.to_homogeneous() - expected.to_homogeneous()).abs().max() < 1e-14);
    // A prismatic displacement moves the EE along the rotated joint axis.
    let moved = arm.ee_pose(&[0.0, 0.25, 0.0]).unwrap();
    let axis = (tandem::math::transform_from_xyz_rpy([0.1, 0.0, 0.2], [0.1, 0.2, 0.3])
        * tandem::math::transform_from_xyz_rpy([0.0, 0.3, 0.0], [0.0, 0.0, 0.5]))
    .rotation
        * nalgebra::Vector3::x();
    let d = moved.translation.vector - fk.translation.vector;
    assert!((d - axis * 0.25).norm() < 1e-14);
}
