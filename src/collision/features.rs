//! Several witness points per pair: the contact-manifold points of a pair
//! whose distance is the minimum over several near features.
//!
//! One closest-point pair per (body, obstacle) is a poor model of the
//! distance between two flat faces: face to face, the distance is the
//! minimum over the corners of the near faces, and the closest pair jumps
//! between them from one configuration to the next. A velocity row at one
//! corner then leaves the other free to advance (docs/qp.md#several-rows-per-pair).
//!
//! For a pair whose shapes both have polygonal features (cuboids, convex
//! polyhedra, triangles, segments — a capsule's core —, cylinders through
//! parry's polygonal approximation of their caps) the manifold is built as
//! parry's own convex–convex manifold is: the support features of both
//! shapes along the pair's contact normal, clipped against each other
//! ([`PolygonalFeature::contacts`]). Each clipped point is a witness pair
//! (a point on each surface) whose separation along the normal is the
//! distance of that feature pair. Against a half-space, the points are the
//! vertices of the body's support feature toward the plane. Balls and
//! other smooth shapes have one witness (the closest pair).
//!
//! A manifold point's separation is measured along the pair's normal, so it
//! is at most the point's true distance to the other shape: its row is at
//! least as strict as the true distance of that point needs.

use parry3d_f64::math::{Pose, Vector as PVec};
use parry3d_f64::query::{Contact, ContactManifold};
use parry3d_f64::shape::{PolygonalFeature, Shape};

/// Most manifold points of one pair (two clipped quadrilaterals give at
/// most eight).
pub(crate) const MAX_FEATURES_PER_PAIR: usize = 8;

/// A manifold point whose robot point lies closer than this (m) to the
/// pair's closest point repeats that point's row and is left out.
pub(crate) const SAME_POINT: f64 = 1e-4;

/// The manifold of one pair; its point buffer keeps its capacity between
/// pairs.
pub(crate) type Manifold = ContactManifold<(), ()>;

/// A new manifold with room for [`MAX_FEATURES_PER_PAIR`] points.
pub(crate) fn manifold() -> Manifold {
    let mut m = Manifold::new();
    m.points.reserve(2 * MAX_FEATURES_PER_PAIR);
    m
}

/// One witness pair of a manifold, world frame, on the dilated surfaces.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct FeaturePoint {
    /// Point on the other shape.
    pub point_other: PVec,
    /// Point on the robot body.
    pub point_robot: PVec,
    /// Separation along the pair's normal (m; negative = penetration).
    pub distance: f64,
}

/// The manifold points of the pair (`shape1` the other shape at `pose1`,
/// dilated by `margin1`; `shape2` the robot body at `pose2`, dilated by
/// `margin2`) whose contact is `contact` (from
/// `parry3d_f64::query::contact(pose1, shape1, pose2, shape2, …)`, world
/// frame, between the core shapes). Writes the points with a distance
/// below `reach` into `out` and returns how many; the closest pair itself
/// and points within [`SAME_POINT`] of it are left out. Allocation-free once
/// the manifold has held a pair's points.
#[allow(clippy::too_many_arguments)]
pub(crate) fn manifold_points(
    pose1: &Pose,
    shape1: &dyn Shape,
    margin1: f64,
    pose2: &Pose,
    shape2: &dyn Shape,
    margin2: f64,
    contact: &Contact,
    reach: f64,
    manifold: &mut Manifold,
    out: &mut [FeaturePoint; MAX_FEATURES_PER_PAIR],
) -> usize {
    let n = contact.normal1;
    if !n.is_finite() || n.length_squared() < 0.5 {
        return 0;
    }
    let closest_robot = contact.point2 - n * margin2;
    let mut count = 0;
    let mut push = |p_other: PVec, p_robot: PVec, separation: f64| {
        let distance = separation - margin1 - margin2;
        let point_robot = p_robot - n * margin2;
        if count < MAX_FEATURES_PER_PAIR
            && distance < reach
            && distance.is_finite()
            && (point_robot - closest_robot).length() > SAME_POINT
        {
            out[count] = FeaturePoint {
                point_other: p_other + n * margin1,
                point_robot,
                distance,
            };
            count += 1;
        }
    };
    let Some((pfm2, border2)) = shape2.as_polygonal_feature_map() else {
        return 0;
    };
    if let Some(hs) = shape1.as_halfspace() {
        // The body's support feature toward the plane: each of its vertices
        // against the plane.
        let normal = pose1.rotation * hs.normal;
        let mut f2 = PolygonalFeature::default();
        pfm2.local_support_feature(pose2.rotation.inverse() * -normal, &mut f2);
        for v in &f2.vertices[..f2.num_vertices.min(4)] {
            let w = pose2.transform_point(*v) - normal * border2;
            let separation = (w - pose1.translation).dot(normal);
            push(w - normal * separation, w, separation);
        }
        return count;
    }
    let Some((pfm1, border1)) = shape1.as_polygonal_feature_map() else {
        return 0;
    };
    let pos12 = pose1.inv_mul(pose2);
    let local_n1 = pose1.rotation.inverse() * n;
    let local_n2 = pose2.rotation.inverse() * -n;
    let mut f1 = PolygonalFeature::default();
    let mut f2 = PolygonalFeature::default();
    pfm1.local_support_feature_toward(local_n1, pose1.inverse_transform_point(contact.point1), &mut f1);
    pfm2.local_support_feature_toward(local_n2, pose2.inverse_transform_point(contact.point2), &mut f2);
    manifold.clear();
    PolygonalFeature::contacts(&pos12, &pos12.inverse(), local_n1, local_n2, &f1, &f2, manifold, false);
    for c in &manifold.points {
        let p1 = pose1.transform_point(c.local_p1) + n * border1;
        let p2 = pose2.transform_point(c.local_p2) - n * border2;
        push(p1, p2, (p2 - p1).dot(n));
    }
    count
}
