//! proptest strategies: random MDH arms on random platforms, with a
//! configuration and a control inside the robot's layout.
#![allow(dead_code)]

use proptest::prelude::*;
use tandem::{JointKind, JointLimits, MdhRow, MobileManipulator, Platform, PlatformGeometry, SerialArm, Transform};

pub fn mdh_row() -> impl Strategy<Value = MdhRow> {
    (
        prop::bool::weighted(0.3),
        -3.2..3.2f64,
        -0.5..0.5f64,
        -3.2..3.2f64,
        -0.5..0.5f64,
    )
        .prop_map(|(prismatic, alpha, d, theta, r)| MdhRow {
            kind: if prismatic {
                JointKind::Prismatic
            } else {
                JointKind::Revolute
            },
            alpha,
            d,
            theta,
            r,
            limits: JointLimits::UNLIMITED,
        })
}

pub fn transform() -> impl Strategy<Value = Transform> {
    (prop::array::uniform3(-0.5..0.5f64), prop::array::uniform3(-3.2..3.2f64))
        .prop_map(|(xyz, rpy)| tandem::math::transform_from_xyz_rpy(xyz, rpy))
}

pub fn platform() -> impl Strategy<Value = Platform> {
    let len = || 0.05..1.0f64;
    prop_oneof![
        Just(PlatformGeometry::Fixed),
        (len(), len()).prop_map(|(r, l)| PlatformGeometry::ThreeOmniwheels {
            wheel_radius: r,
            wheel_distance: l
        }),
        (len(), len(), len()).prop_map(|(r, a, b)| PlatformGeometry::Mecanum {
            wheel_radius: r,
            half_length: a,
            half_width: b
        }),
        (len(), len()).prop_map(|(r, b)| PlatformGeometry::Unicycle {
            wheel_radius: r,
            half_track: b
        }),
        len().prop_map(|r| PlatformGeometry::SteeredCentred { wheel_radius: r }),
        (len(), len(), len()).prop_map(|(r, b, l)| PlatformGeometry::CarLike {
            wheel_radius: r,
            half_track: b,
            wheelbase: l
        }),
        (len(), len()).prop_map(|(r, l)| PlatformGeometry::DoubleSteered {
            wheel_radius: r,
            half_wheelbase: l
        }),
    ]
    .prop_map(|g| Platform::new(g).unwrap())
}

pub fn robot() -> impl Strategy<Value = MobileManipulator> {
    (
        platform(),
        transform(),
        prop::collection::vec(mdh_row(), 1..=8),
        transform(),
    )
        .prop_map(|(platform, mount, rows, tool)| {
            MobileManipulator::new("random", platform, mount, SerialArm::from_mdh(&rows, tool).unwrap())
        })
}

/// A robot with a configuration q (steering kept away from the (1,2)
/// degeneracy) and a control u.
pub fn robot_q_u() -> impl Strategy<Value = (MobileManipulator, Vec<f64>, Vec<f64>)> {
    robot().prop_flat_map(|r| {
        let nq = r.nq();
        let nu = r.n_u();
        let ds = r.platform().steerability();
        let so = r.steering_offset();
        (
            Just(r),
            prop::collection::vec(-3.0..3.0f64, nq),
            prop::collection::vec(-1.0..1.0f64, nu),
        )
            .prop_map(move |(r, mut q, mut u)| {
                for b in &mut q[so..so + ds] {
                    *b *= 0.4; // |β| < 1.2 rad
                }
                let n_eta = r.n_eta();
                u[n_eta..].iter_mut().for_each(|z| *z = 0.0);
                (r, q, u)
            })
    })
}
