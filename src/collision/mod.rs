//! Distances between robot bodies and obstacles — the only module that talks
//! to `parry3d-f64`.
//!
//! Conventions (docs/global-law.md#criteria, §7.2.3): for every pair (robot body, obstacle) the
//! report holds the **signed** distance `d` (negative = penetration depth), the
//! witness points on both shapes, and the unit normal `n` **from the obstacle
//! to the robot** (so `p_robot − p_obstacle = d n` when separated). The
//! distance rate is linear in η:
//!
//! ```text
//!  ḋ = nᵀ (J̄_pt(p_robot) η − v_o) = row · η + offset,   offset = −nᵀ v_o
//! ```
//!
//! with `J̄_pt` the point Jacobian of the robot witness point treated as
//! body-fixed (envelope argument). For a self-collision pair (a, b) the normal
//! points from b to a and `row = nᵀ(J̄_pt,a − J̄_pt,b)`.
//!
//! Obstacle frames: a cylinder or capsule has its axis along the obstacle
//! frame's z; a half-space `{x : nᵀx ≤ 0}` is the solid side of the plane
//! through the frame origin with outward normal n. Each obstacle has a
//! current pose and a current linear velocity `v_o` (world frame, m/s); the
//! velocity enters the rate offset, the pose is whatever was set last.
//!
//! # Obstacles, sets and elements
//!
//! An obstacle is one shape ([`ObstacleShape::Ball`], a cuboid, a capsule, a
//! cylinder, a convex polyhedron, a half-space) or a *set* of elements given
//! in the obstacle frame, the shapes perception produces:
//!
//! * [`ObstacleShape::Spheres`] — a point cloud as spheres of one radius
//!   (optionally voxel down-sampled first, [`perception::VoxelFilter`]);
//! * [`ObstacleShape::Boxes`] — axis-aligned boxes of one size, e.g. the
//!   occupied cells of an [`perception::OccupancyGrid`];
//! * [`ObstacleShape::TriangleMesh`] — a surface mesh, one element per triangle;
//! * [`ObstacleShape::ConvexHulls`] — a convex decomposition, one element
//!   per hull.
//!
//! Every element is its own pair with each robot body ([`DistanceReport::element`]):
//! a point cloud of N points gives the same distances as N single spheres.
//! A set moves as one rigid frame (its pose and velocity).
//!
//! # The world as an input
//!
//! Obstacles are added, moved and removed through handles
//! ([`CollisionWorld::add`], [`CollisionWorld::set_pose`],
//! [`CollisionWorld::set_velocity`], [`CollisionWorld::remove`]), e.g. each
//! cycle from a perception stack; a set's elements are replaced in bulk,
//! "the world as seen now" ([`CollisionWorld::set_spheres`],
//! [`CollisionWorld::set_boxes`], [`CollisionWorld::set_mesh`]). Moving an
//! obstacle and replacing a set's elements allocate nothing once the world
//! has held its largest sizes and each set has shrunk once (buffers keep
//! their capacity; the first shrink grows the list where parry's tree keeps
//! freed nodes); adding an obstacle builds its parry shape and
//! bounding-volume tree (allocation), removing one frees nothing. A world
//! may be empty. docs/broad-phase.md#allocation has the details.
//!
//! # What an update computes
//!
//! [`CollisionWorld::update`] runs a broad phase and a narrow phase
//! (docs/broad-phase.md):
//!
//! * broad phase — a bounding-volume hierarchy (parry's `Bvh`) over the
//!   obstacles, and one per set over its elements in the set's frame, is
//!   queried with each robot body's bounding box inflated by the cutoff
//!   ([`CollisionWorld::set_cutoff`]); a moved obstacle's leaf is refitted
//!   (its path to the root), and a tree is rebuilt when refits have made it
//!   worse than the one a rebuild gives (see [`BroadPhaseStats`]);
//! * narrow phase — the exact parry distance of each candidate pair; the
//!   pairs within the cutoff become [`DistanceReport`]s, with their rate
//!   rows.
//!
//! [`CollisionWorld::reports`] therefore holds exactly the pairs whose
//! distance is at most the cutoff (all pairs with the default, infinite
//! cutoff), and [`CollisionWorld::min_distance`] is exact below the cutoff
//! and a lower bound above it (exact everywhere with
//! [`CollisionWorld::set_exact_min_distance`]).
//!
//! Accuracy and cost: pairs of balls, segments/capsules, boxes, convex hulls,
//! triangles and half-spaces are exact (capsules are queried as their core
//! segment dilated by the radius). A cylinder goes through parry's GJK,
//! which stops when the distance bounds agree to ≈ 5e−8 relative; its
//! witness normal, and so the rate row, is then accurate to ≈ 1e−3
//! relative. Separated pairs are queried without heap allocation; a
//! penetrating pair goes through parry's EPA, which allocates.

mod broad_phase;
mod features;
mod geometry;
pub mod perception;
mod world;

pub use broad_phase::BroadPhaseStats;
pub use world::{CollisionWorld, PredictedPair};

use nalgebra::Vector3;
use parry3d_f64::shape::SharedShape;

use crate::error::{Error, Result};
use crate::kinematics::Body;
use crate::math::Transform;

/// Distances larger than this are reported as this value with a zero row.
pub const MAX_QUERY_DISTANCE: f64 = 1.0e3;

/// Geometry of an obstacle, in its own frame.
#[derive(Debug, Clone, PartialEq)]
pub enum ObstacleShape {
    /// Sphere of the given radius (m).
    Ball {
        /// Radius, m.
        radius: f64,
    },
    /// Box with the given half extents (m).
    Cuboid {
        /// Half extents along the frame axes, m.
        half_extents: [f64; 3],
    },
    /// Capsule with axis z: segment of half length `half_height`, radius `radius`.
    Capsule {
        /// Half length of the core segment, m.
        half_height: f64,
        /// Radius, m.
        radius: f64,
    },
    /// Cylinder with axis z.
    Cylinder {
        /// Half height, m.
        half_height: f64,
        /// Radius, m.
        radius: f64,
    },
    /// Convex hull of points given in the obstacle frame (m).
    ConvexPolyhedron {
        /// Vertices (at least 4, not coplanar).
        points: Vec<[f64; 3]>,
    },
    /// Half-space `{x : nᵀx ≤ 0}` in the obstacle frame.
    HalfSpace {
        /// Outward normal (need not be unit).
        normal: [f64; 3],
    },
    /// A set of spheres of one radius, e.g. a point cloud: one element per
    /// centre. May be empty.
    Spheres {
        /// Radius of every sphere, m.
        radius: f64,
        /// Centres in the obstacle frame, m.
        centres: Vec<[f64; 3]>,
    },
    /// A set of boxes of one size, aligned with the obstacle frame, e.g. the
    /// occupied cells of an occupancy grid: one element per centre. May be
    /// empty.
    Boxes {
        /// Half extents of every box, m.
        half_extents: [f64; 3],
        /// Centres in the obstacle frame, m.
        centres: Vec<[f64; 3]>,
    },
    /// A triangle mesh, one element per triangle. A mesh is a surface: a
    /// body inside a closed mesh is at the (positive) distance of the
    /// nearest triangle. May be empty.
    TriangleMesh {
        /// Vertices in the obstacle frame, m.
        vertices: Vec<[f64; 3]>,
        /// Vertex indices of each triangle.
        triangles: Vec<[u32; 3]>,
    },
    /// Several convex hulls (e.g. a convex decomposition of a non-convex
    /// object), one element per hull.
    ConvexHulls {
        /// The vertices of each hull in the obstacle frame (each at least 4,
        /// not coplanar).
        hulls: Vec<Vec<[f64; 3]>>,
    },
}

impl ObstacleShape {
    /// Whether the shape is a set of elements (spheres, boxes, a mesh,
    /// hulls) rather than one shape.
    pub fn is_set(&self) -> bool {
        matches!(
            self,
            ObstacleShape::Spheres { .. }
                | ObstacleShape::Boxes { .. }
                | ObstacleShape::TriangleMesh { .. }
                | ObstacleShape::ConvexHulls { .. }
        )
    }

    /// Number of elements: 1 for a single shape, the set's size otherwise.
    pub fn n_elements(&self) -> usize {
        match self {
            ObstacleShape::Spheres { centres, .. } | ObstacleShape::Boxes { centres, .. } => centres.len(),
            ObstacleShape::TriangleMesh { triangles, .. } => triangles.len(),
            ObstacleShape::ConvexHulls { hulls } => hulls.len(),
            _ => 1,
        }
    }

    /// A point cloud as spheres of `radius`, optionally down-sampled first
    /// to one point per voxel of edge `voxel` (the centroid of its points,
    /// [`perception::VoxelFilter`]).
    pub fn point_cloud(points: &[[f64; 3]], radius: f64, voxel: Option<f64>) -> Result<ObstacleShape> {
        let centres = match voxel {
            Some(v) => perception::VoxelFilter::new().downsample(points, v)?.to_vec(),
            None => points.to_vec(),
        };
        Ok(ObstacleShape::Spheres { radius, centres })
    }
}

/// The handle of an obstacle in a [`CollisionWorld`]: unique within the
/// world for its whole life (a removed obstacle's handle is never reused).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ObstacleId(pub u64);

impl std::fmt::Display for ObstacleId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "obstacle #{}", self.0)
    }
}

/// An obstacle: a shape, a pose and a linear velocity.
///
/// In a [`CollisionWorld`], `pose` is the current pose and `velocity` the
/// current velocity (the rate offset of its damper rows). In a scenario
/// file, `pose` is the pose at t = 0 and the obstacle moves with `velocity`
/// ([`Obstacle::pose_at`]), which the simulator applies.
#[derive(Debug, Clone)]
pub struct Obstacle {
    /// Name used in logs.
    pub name: String,
    /// Geometry.
    pub shape: ObstacleShape,
    /// Pose (world frame).
    pub pose: Transform,
    /// Linear velocity, world frame, m/s.
    pub velocity: Vector3<f64>,
}

impl Obstacle {
    /// A static obstacle.
    pub fn new(name: impl Into<String>, shape: ObstacleShape, pose: Transform) -> Self {
        Obstacle {
            name: name.into(),
            shape,
            pose,
            velocity: Vector3::zeros(),
        }
    }

    /// The same obstacle with a linear velocity (world frame, m/s).
    pub fn with_velocity(mut self, velocity: Vector3<f64>) -> Self {
        self.velocity = velocity;
        self
    }

    /// Pose at time t when `pose` is the pose at t = 0 and the obstacle
    /// moves with its constant velocity: the frame translated by `v_o t`.
    pub fn pose_at(&self, t: f64) -> Transform {
        let mut p = self.pose;
        p.translation.vector += self.velocity * t;
        p
    }

    /// Checks the parameters (positive radii and extents, finite numbers,
    /// valid mesh indices, hulls of at least 4 points).
    pub fn validate(&self) -> Result<()> {
        validate_shape(&self.name, &self.shape)?;
        if !self.velocity.iter().all(|v| v.is_finite()) {
            return Err(Error::param(
                format!("obstacle '{}'.velocity", self.name),
                "must be finite",
            ));
        }
        check_pose(&self.name, &self.pose)
    }
}

fn positive(name: &str, what: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::param(
            format!("obstacle '{name}'.{what}"),
            format!("must be positive, got {v}"),
        ))
    }
}

fn finite_points(name: &str, what: &str, points: &[[f64; 3]]) -> Result<()> {
    match points.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        None => Ok(()),
        Some(k) => Err(Error::param(format!("obstacle '{name}'.{what}[{k}]"), "must be finite")),
    }
}

fn hull_points(name: &str, what: &str, points: &[[f64; 3]]) -> Result<()> {
    if points.len() < 4 || points.iter().flatten().any(|v| !v.is_finite()) {
        return Err(Error::param(
            format!("obstacle '{name}'.{what}"),
            "need at least 4 finite, non-coplanar points",
        ));
    }
    Ok(())
}

/// Checks a shape's parameters (see [`Obstacle::validate`]).
pub(crate) fn validate_shape(name: &str, shape: &ObstacleShape) -> Result<()> {
    match shape {
        ObstacleShape::Ball { radius } => positive(name, "radius", *radius)?,
        ObstacleShape::Cuboid { half_extents } => {
            for v in half_extents {
                positive(name, "half_extents", *v)?;
            }
        }
        ObstacleShape::Capsule { half_height, radius } | ObstacleShape::Cylinder { half_height, radius } => {
            positive(name, "radius", *radius)?;
            positive(name, "half_height", *half_height)?;
        }
        ObstacleShape::ConvexPolyhedron { points } => hull_points(name, "points", points)?,
        ObstacleShape::HalfSpace { normal } => {
            let n = Vector3::from(*normal);
            if !n.iter().all(|v| v.is_finite()) || n.norm() < 1e-12 {
                return Err(Error::param(
                    format!("obstacle '{name}'.normal"),
                    "must be a non-zero vector",
                ));
            }
        }
        ObstacleShape::Spheres { radius, centres } => {
            positive(name, "radius", *radius)?;
            finite_points(name, "centres", centres)?;
        }
        ObstacleShape::Boxes { half_extents, centres } => {
            for v in half_extents {
                positive(name, "half_extents", *v)?;
            }
            finite_points(name, "centres", centres)?;
        }
        ObstacleShape::TriangleMesh { vertices, triangles } => {
            finite_points(name, "vertices", vertices)?;
            if let Some(k) = triangles
                .iter()
                .position(|t| t.iter().any(|&i| i as usize >= vertices.len()))
            {
                return Err(Error::param(
                    format!("obstacle '{name}'.triangles[{k}]"),
                    format!("vertex index out of range (the mesh has {} vertices)", vertices.len()),
                ));
            }
        }
        ObstacleShape::ConvexHulls { hulls } => {
            for (k, h) in hulls.iter().enumerate() {
                hull_points(name, &format!("hulls[{k}]"), h)?;
            }
        }
    }
    Ok(())
}

/// A pose is finite and its rotation orthonormal.
fn check_pose(name: &str, pose: &Transform) -> Result<()> {
    let t = pose.translation.vector;
    let r = pose.rotation.matrix();
    if !(t.iter().chain(r.iter()).all(|v| v.is_finite())) {
        return Err(Error::param(format!("obstacle '{name}'.pose"), "must be finite"));
    }
    if (r.transpose() * r - nalgebra::Matrix3::identity()).amax() > 1e-6 {
        return Err(Error::param(
            format!("obstacle '{name}'.pose"),
            "the rotation is not orthonormal",
        ));
    }
    Ok(())
}

/// What the robot body of a pair is checked against.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PairTarget {
    /// Obstacle index (position in [`CollisionWorld::obstacles`]; see
    /// [`CollisionWorld::id`] for its handle); the element of a set is
    /// [`DistanceReport::element`].
    Obstacle(usize),
    /// Another robot body (self-collision), by index into the body list.
    Body(usize),
}

/// One robot collision body.
#[derive(Debug, Clone)]
pub struct RobotShape {
    /// Name: `platform` or `link{i}`.
    pub name: String,
    /// The body it moves with.
    pub body: Body,
    shape: SharedShape,
    /// Pose of the shape in the body frame.
    offset: Transform,
    /// The body is `shape` dilated by this radius (m).
    margin: f64,
    /// Bounding sphere in the shape's frame (centre, radius with the margin).
    sphere: (parry3d_f64::math::Vector, f64),
}

/// The result of one pair query (see the module docs for the conventions).
#[derive(Debug, Clone)]
pub struct DistanceReport {
    /// Index of the robot body in [`CollisionWorld::bodies`].
    pub robot_body: usize,
    /// The other side.
    pub target: PairTarget,
    /// The element of a set obstacle (sphere, box, triangle or hull index);
    /// 0 for a single shape and for a self-collision pair.
    pub element: usize,
    /// Signed distance d, m (negative = penetration).
    pub distance: f64,
    /// Witness point on the robot body, world frame.
    pub point_robot: Vector3<f64>,
    /// Witness point on the other shape, world frame.
    pub point_other: Vector3<f64>,
    /// Unit normal from the other shape to the robot body.
    pub normal: Vector3<f64>,
    /// `ḋ = row · η + offset`: row (length Δm); zero beyond
    /// [`MAX_QUERY_DISTANCE`].
    pub row: Vec<f64>,
    /// `ḋ = row · η + offset`: offset (m/s), `−nᵀ v_o`.
    pub offset: f64,
}
