//! Collision geometry of the robot itself (no parry types here; the
//! [`crate::collision`] module turns this description into shapes).
//!
//! * the platform is a vertical cylinder or a box, given in the platform frame;
//! * arm body i (0 = arm base) is a capsule around the segment from its frame
//!   origin to the origin of the next joint frame (the tool origin for the
//!   last body), with radius `link_radii[i]` — the paper's link segments
//!   `[O_i, O_{i+1}]` (docs/global-law.md#criteria);
//! * self-collision pairs name two bodies that must keep apart.

use nalgebra::Vector3;

use crate::kinematics::Body;

/// Shape of the platform body, in the platform frame R'.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlatformShape {
    /// Vertical cylinder (axis z').
    Cylinder {
        /// Radius R_p, in m.
        radius: f64,
        /// Half height, in m.
        half_height: f64,
        /// Centre in R', in m.
        center: Vector3<f64>,
    },
    /// Axis-aligned box in R'.
    Box {
        /// Half extents along x', y', z', in m.
        half_extents: Vector3<f64>,
        /// Centre in R', in m.
        center: Vector3<f64>,
    },
}

/// The robot's collision bodies.
#[derive(Debug, Clone, PartialEq)]
pub struct CollisionGeometry {
    /// The platform body (`None`: the platform is ignored, e.g. a fixed base).
    pub platform: Option<PlatformShape>,
    /// Capsule radius of arm bodies 0..=n_a, in m (0 = a bare segment).
    pub link_radii: Vec<f64>,
    /// Pairs of robot bodies checked against each other.
    pub self_pairs: Vec<(Body, Body)>,
}

impl CollisionGeometry {
    /// Default geometry: a cylinder of radius 0.3 m and height 0.3 m standing
    /// on the ground under O' (none for a fixed base), capsules of radius
    /// 0.05 m, no self-collision pair.
    pub fn default_for(n_links: usize, mobile: bool) -> Self {
        CollisionGeometry {
            platform: mobile.then_some(PlatformShape::Cylinder {
                radius: 0.3,
                half_height: 0.15,
                center: Vector3::new(0.0, 0.0, 0.15),
            }),
            link_radii: vec![0.05; n_links + 1],
            self_pairs: vec![],
        }
    }
}
