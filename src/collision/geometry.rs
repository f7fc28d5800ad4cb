//! The parry side of an obstacle: its shapes, the poses of its elements and
//! their bounding boxes.

use nalgebra::Vector3;
use parry3d_f64::bounding_volume::{Aabb, BoundingVolume};
use parry3d_f64::math::{Matrix as PMat3, Pose, Rotation as PRot, Vector as PVec};
use parry3d_f64::shape::{Ball, Cuboid, Shape, SharedShape, Triangle};

use super::{Obstacle, ObstacleShape};
use crate::error::{Error, Result};
use crate::math::Transform;

/// Padding added to every leaf box (m): keeps the boxes of flat elements
/// (a triangle in a coordinate plane) from having zero volume, which the
/// tree builder's surface heuristic cannot split well. Boxes only ever grow,
/// so the broad phase stays conservative.
pub(crate) const LEAF_PADDING: f64 = 1e-4;

pub(crate) fn to_pose(t: &Transform) -> Pose {
    let m = t.rotation.matrix();
    let c = |j: usize| PVec::new(m[(0, j)], m[(1, j)], m[(2, j)]);
    let rot = PRot::from_mat3(&PMat3::from_cols(c(0), c(1), c(2))).normalize();
    let p = t.translation.vector;
    Pose::from_parts(PVec::new(p.x, p.y, p.z), rot)
}

pub(crate) fn from_vec(v: PVec) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

pub(crate) fn pvec(p: &[f64; 3]) -> PVec {
    PVec::new(p[0], p[1], p[2])
}

/// The Euclidean gap between two boxes (0 when they overlap): a lower bound
/// on the distance between any shapes they contain.
pub(crate) fn gap(a: &Aabb, b: &Aabb) -> f64 {
    gap_squared(a, b).sqrt()
}

/// The square of [`gap`] (no square root, for the tree traversal).
#[inline]
pub(crate) fn gap_squared(a: &Aabb, b: &Aabb) -> f64 {
    let d = (a.mins - b.maxs).max(b.mins - a.maxs).max(PVec::ZERO);
    d.length_squared()
}

/// Whether two boxes overlap (touching counts).
pub(crate) fn overlaps(a: &Aabb, b: &Aabb) -> bool {
    a.intersects(b)
}

/// The parry shapes of an obstacle. Set elements are read from the
/// obstacle's own [`ObstacleShape`] data (centres, vertices), so a bulk
/// replacement writes them in one place.
#[derive(Debug, Clone)]
pub(crate) enum Geometry {
    /// One shape: the parry core shape, its pose in the obstacle frame, its
    /// margin (the obstacle is the core dilated by the margin) and its
    /// bounding sphere in the obstacle frame (margin included).
    Single {
        shape: SharedShape,
        offset: Pose,
        margin: f64,
        sphere: (PVec, f64),
    },
    /// A half-space: no bounding box, checked against every body.
    HalfSpace { shape: SharedShape },
    /// [`ObstacleShape::Spheres`].
    Spheres,
    /// [`ObstacleShape::Boxes`].
    Boxes,
    /// [`ObstacleShape::TriangleMesh`].
    Mesh,
    /// [`ObstacleShape::ConvexHulls`]: one parry hull per element, with its
    /// bounding sphere.
    Hulls(Vec<(SharedShape, (PVec, f64))>),
}

fn hull(name: &str, what: &str, points: &[[f64; 3]]) -> Result<SharedShape> {
    let pts: Vec<PVec> = points.iter().map(pvec).collect();
    SharedShape::convex_hull(&pts)
        .ok_or_else(|| Error::param(format!("obstacle '{name}'.{what}"), "the convex hull is degenerate"))
}

impl Geometry {
    /// Validates the obstacle and builds its parry shapes.
    pub(crate) fn build(obstacle: &Obstacle) -> Result<Geometry> {
        obstacle.validate()?;
        let single = |shape: SharedShape, offset: Pose, margin: f64| {
            let b = shape.compute_local_bounding_sphere();
            Geometry::Single {
                sphere: (offset.transform_point(b.center()), b.radius() + margin),
                shape,
                offset,
                margin,
            }
        };
        Ok(match &obstacle.shape {
            ObstacleShape::Ball { radius } => single(SharedShape::ball(*radius), Pose::IDENTITY, 0.0),
            ObstacleShape::Cuboid { half_extents: h } => {
                single(SharedShape::cuboid(h[0], h[1], h[2]), Pose::IDENTITY, 0.0)
            }
            ObstacleShape::Capsule { half_height, radius } => single(
                SharedShape::segment(PVec::new(0.0, 0.0, -half_height), PVec::new(0.0, 0.0, *half_height)),
                Pose::IDENTITY,
                *radius,
            ),
            // parry's cylinder axis is y; Rx(π/2) maps y onto z.
            ObstacleShape::Cylinder { half_height, radius } => single(
                SharedShape::cylinder(*half_height, *radius),
                to_pose(&Transform::from_parts(
                    nalgebra::Translation3::identity(),
                    nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
                )),
                0.0,
            ),
            ObstacleShape::ConvexPolyhedron { points } => {
                single(hull(&obstacle.name, "points", points)?, Pose::IDENTITY, 0.0)
            }
            ObstacleShape::HalfSpace { normal } => {
                let n = Vector3::from(*normal).normalize();
                Geometry::HalfSpace {
                    shape: SharedShape::halfspace(PVec::new(n.x, n.y, n.z)),
                }
            }
            ObstacleShape::Spheres { .. } => Geometry::Spheres,
            ObstacleShape::Boxes { .. } => Geometry::Boxes,
            ObstacleShape::TriangleMesh { .. } => Geometry::Mesh,
            ObstacleShape::ConvexHulls { hulls } => Geometry::Hulls(
                hulls
                    .iter()
                    .enumerate()
                    .map(|(k, h)| {
                        let s = hull(&obstacle.name, &format!("hulls[{k}]"), h)?;
                        let b = s.compute_local_bounding_sphere();
                        Ok((s, (b.center(), b.radius())))
                    })
                    .collect::<Result<_>>()?,
            ),
        })
    }

    /// Whether the obstacle's elements live in a tree of their own.
    pub(crate) fn is_set(&self) -> bool {
        matches!(
            self,
            Geometry::Spheres | Geometry::Boxes | Geometry::Mesh | Geometry::Hulls(_)
        )
    }

    /// Calls `f` with element `i`'s core shape, its world pose (the
    /// obstacle frame at `pose`) and its margin.
    #[inline]
    pub(crate) fn with_element<R>(
        &self,
        data: &ObstacleShape,
        pose: &Pose,
        i: usize,
        f: impl FnOnce(&dyn Shape, &Pose, f64) -> R,
    ) -> R {
        match (self, data) {
            (
                Geometry::Single {
                    shape, offset, margin, ..
                },
                _,
            ) => f(shape.as_ref(), &(*pose * *offset), *margin),
            (Geometry::HalfSpace { shape }, _) => f(shape.as_ref(), pose, 0.0),
            (Geometry::Spheres, ObstacleShape::Spheres { radius, centres }) => f(
                &Ball::new(*radius),
                &(*pose * Pose::from_translation(pvec(&centres[i]))),
                0.0,
            ),
            (Geometry::Boxes, ObstacleShape::Boxes { half_extents, centres }) => f(
                &Cuboid::new(pvec(half_extents)),
                &(*pose * Pose::from_translation(pvec(&centres[i]))),
                0.0,
            ),
            (Geometry::Mesh, ObstacleShape::TriangleMesh { vertices, triangles }) => {
                let [a, b, c] = triangles[i].map(|k| pvec(&vertices[k as usize]));
                f(&Triangle::new(a, b, c), pose, 0.0)
            }
            (Geometry::Hulls(h), _) => f(h[i].0.as_ref(), pose, 0.0),
            _ => unreachable!("geometry built from another shape"),
        }
    }

    /// Element `i`'s box in the obstacle frame, margin and padding included.
    pub(crate) fn local_aabb(&self, data: &ObstacleShape, i: usize) -> Aabb {
        let b = match (self, data) {
            (Geometry::Spheres, ObstacleShape::Spheres { radius, centres }) => {
                Aabb::from_half_extents(pvec(&centres[i]), PVec::splat(*radius))
            }
            (Geometry::Boxes, ObstacleShape::Boxes { half_extents, centres }) => {
                Aabb::from_half_extents(pvec(&centres[i]), pvec(half_extents))
            }
            (Geometry::Mesh, ObstacleShape::TriangleMesh { vertices, triangles }) => {
                Aabb::from_points(triangles[i].map(|k| pvec(&vertices[k as usize])))
            }
            (Geometry::Hulls(h), _) => h[i].0.compute_local_aabb(),
            (
                Geometry::Single {
                    shape, offset, margin, ..
                },
                _,
            ) => shape.compute_aabb(offset).loosened(*margin),
            (Geometry::HalfSpace { .. }, _) => unreachable!("a half-space has no box"),
            _ => unreachable!("geometry built from another shape"),
        };
        b.loosened(LEAF_PADDING)
    }

    /// The box of a single (non-set, bounded) shape at the obstacle pose,
    /// margin and padding included.
    pub(crate) fn single_aabb(&self, pose: &Pose) -> Aabb {
        match self {
            Geometry::Single {
                shape, offset, margin, ..
            } => shape.compute_aabb(&(*pose * *offset)).loosened(*margin + LEAF_PADDING),
            _ => unreachable!("only for single shapes"),
        }
    }

    /// Element `i`'s bounding sphere at the obstacle pose (centre, radius,
    /// margin included); `None` for a half-space.
    #[inline]
    pub(crate) fn sphere(&self, data: &ObstacleShape, pose: &Pose, i: usize) -> Option<(PVec, f64)> {
        Some(match (self, data) {
            (Geometry::Single { sphere, .. }, _) => (pose.transform_point(sphere.0), sphere.1),
            (Geometry::HalfSpace { .. }, _) => return None,
            (Geometry::Spheres, ObstacleShape::Spheres { radius, centres }) => {
                (pose.transform_point(pvec(&centres[i])), *radius)
            }
            (Geometry::Boxes, ObstacleShape::Boxes { half_extents, centres }) => {
                (pose.transform_point(pvec(&centres[i])), pvec(half_extents).length())
            }
            (Geometry::Mesh, ObstacleShape::TriangleMesh { vertices, triangles }) => {
                let [a, b, c] = triangles[i].map(|k| pvec(&vertices[k as usize]));
                let m = (a + b + c) / 3.0;
                let r = (a - m).length().max((b - m).length()).max((c - m).length());
                (pose.transform_point(m), r)
            }
            (Geometry::Hulls(h), _) => (pose.transform_point(h[i].1.0), h[i].1.1),
            _ => unreachable!("geometry built from another shape"),
        })
    }
}
