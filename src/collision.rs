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
//! # The world as an input
//!
//! Obstacles are added, moved and removed through handles
//! ([`CollisionWorld::add`], [`CollisionWorld::set_pose`],
//! [`CollisionWorld::set_velocity`], [`CollisionWorld::remove`]), e.g. each
//! cycle from a perception stack. Moving an obstacle allocates nothing;
//! adding one builds its parry shape and its pair reports (allocation),
//! removing one frees nothing. A world may be empty.
//!
//! Accuracy and cost: pairs of balls, segments/capsules, boxes, convex hulls
//! and half-spaces are exact (capsules are queried as their core segment
//! dilated by the radius). A cylinder goes through parry's GJK, which stops
//! when the distance bounds agree to ≈ 5e−8 relative; its witness normal, and
//! so the rate row, is then accurate to ≈ 1e−3 relative. Separated pairs are
//! queried without heap allocation; a penetrating pair goes through parry's
//! EPA, which allocates.
//!
//! Broad phase ([`CollisionWorld::set_cutoff`], default off): every body and
//! obstacle carries a bounding sphere. A pair whose spheres are more than the
//! cutoff apart is not queried exactly: its report holds the sphere-gap lower
//! bound on the distance, `exact = false` and a zero row. A queried pair
//! farther than the cutoff also gets a zero row (no point Jacobian). The
//! minimum distance is exact whenever it is below the cutoff.

use nalgebra::{Matrix3xX, Vector3};
use parry3d_f64::math::{Matrix as PMat3, Pose, Rotation as PRot, Vector as PVec};
use parry3d_f64::shape::SharedShape;

use crate::error::{Error, Result};
use crate::kinematics::{Body, Kinematics};
use crate::math::Transform;
use crate::model::{MobileManipulator, PlatformShape};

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

    /// Checks the parameters (positive radii and extents, finite numbers).
    pub fn validate(&self) -> Result<()> {
        let pos = |what: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::param(
                    format!("obstacle '{}'.{what}", self.name),
                    format!("must be positive, got {v}"),
                ))
            }
        };
        match &self.shape {
            ObstacleShape::Ball { radius } => pos("radius", *radius)?,
            ObstacleShape::Cuboid { half_extents } => {
                for v in half_extents {
                    pos("half_extents", *v)?;
                }
            }
            ObstacleShape::Capsule { half_height, radius } | ObstacleShape::Cylinder { half_height, radius } => {
                pos("radius", *radius)?;
                pos("half_height", *half_height)?;
            }
            ObstacleShape::ConvexPolyhedron { points } => {
                if points.len() < 4 || points.iter().flatten().any(|v| !v.is_finite()) {
                    return Err(Error::param(
                        format!("obstacle '{}'.points", self.name),
                        "need at least 4 finite, non-coplanar points",
                    ));
                }
            }
            ObstacleShape::HalfSpace { normal } => {
                let n = Vector3::from(*normal);
                if !n.iter().all(|v| v.is_finite()) || n.norm() < 1e-12 {
                    return Err(Error::param(
                        format!("obstacle '{}'.normal", self.name),
                        "must be a non-zero vector",
                    ));
                }
            }
        }
        if !self.velocity.iter().all(|v| v.is_finite()) {
            return Err(Error::param(
                format!("obstacle '{}'.velocity", self.name),
                "must be finite",
            ));
        }
        check_pose(&self.name, &self.pose)
    }

    /// The parry core shape, its pose in the obstacle frame and its margin
    /// (the obstacle is the core dilated by the margin).
    fn parry_shape(&self) -> Result<(SharedShape, Transform, f64)> {
        self.validate()?;
        let z_up = Transform::from_parts(
            nalgebra::Translation3::identity(),
            nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
        );
        Ok(match &self.shape {
            ObstacleShape::Ball { radius } => (SharedShape::ball(*radius), Transform::identity(), 0.0),
            ObstacleShape::Cuboid { half_extents: h } => {
                (SharedShape::cuboid(h[0], h[1], h[2]), Transform::identity(), 0.0)
            }
            ObstacleShape::Capsule { half_height, radius } => (
                SharedShape::segment(PVec::new(0.0, 0.0, -half_height), PVec::new(0.0, 0.0, *half_height)),
                Transform::identity(),
                *radius,
            ),
            // parry's cylinder axis is y; Rx(π/2) maps y onto z.
            ObstacleShape::Cylinder { half_height, radius } => {
                (SharedShape::cylinder(*half_height, *radius), z_up, 0.0)
            }
            ObstacleShape::ConvexPolyhedron { points } => {
                let pts: Vec<PVec> = points.iter().map(|p| PVec::new(p[0], p[1], p[2])).collect();
                let s = SharedShape::convex_hull(&pts).ok_or_else(|| {
                    Error::param(
                        format!("obstacle '{}'.points", self.name),
                        "the convex hull is degenerate",
                    )
                })?;
                (s, Transform::identity(), 0.0)
            }
            ObstacleShape::HalfSpace { normal } => {
                let n = Vector3::from(*normal).normalize();
                (
                    SharedShape::halfspace(PVec::new(n.x, n.y, n.z)),
                    Transform::identity(),
                    0.0,
                )
            }
        })
    }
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
    /// [`CollisionWorld::id`] for its handle).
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
    /// Bounding sphere in the body frame (centre, radius incl. the margin).
    bound: (Vector3<f64>, f64),
}

/// The result of one pair query (see the module docs for the conventions).
#[derive(Debug, Clone)]
pub struct DistanceReport {
    /// Index of the robot body in [`CollisionWorld::bodies`].
    pub robot_body: usize,
    /// The other side.
    pub target: PairTarget,
    /// Signed distance d, m (negative = penetration).
    pub distance: f64,
    /// Witness point on the robot body, world frame.
    pub point_robot: Vector3<f64>,
    /// Witness point on the other shape, world frame.
    pub point_other: Vector3<f64>,
    /// Unit normal from the other shape to the robot body.
    pub normal: Vector3<f64>,
    /// `ḋ = row · η + offset`: row (length Δm); zero when the distance
    /// exceeds the world's cutoff ([`CollisionWorld::set_cutoff`]).
    pub row: Vec<f64>,
    /// `ḋ = row · η + offset`: offset (m/s), `−nᵀ v_o`.
    pub offset: f64,
    /// False when the broad phase skipped the exact query: `distance` is
    /// then a lower bound (the gap between bounding spheres), the normal and
    /// witness points are those of the spheres, and row and offset are zero.
    pub exact: bool,
}

/// Robot bodies, obstacles, the pair list and the latest distance reports.
#[derive(Debug, Clone)]
pub struct CollisionWorld {
    bodies: Vec<RobotShape>,
    obstacles: Vec<(Obstacle, SharedShape, Transform, f64)>,
    /// Handle of each obstacle, increasing with the position.
    ids: Vec<ObstacleId>,
    next_id: u64,
    n_eta: usize,
    reports: Vec<DistanceReport>,
    jp_a: Matrix3xX<f64>,
    jp_b: Matrix3xX<f64>,
    /// Poses of the bodies and obstacles at the last update (each computed
    /// once per update, however many pairs use it).
    body_poses: Vec<Pose>,
    obstacle_poses: Vec<Pose>,
    /// World centres of the bounding spheres at the last update.
    body_centres: Vec<Vector3<f64>>,
    obstacle_centres: Vec<Vector3<f64>>,
    /// Obstacle bounding spheres in the obstacle frame (centre, radius).
    obstacle_bounds: Vec<(Vector3<f64>, f64)>,
    cutoff: f64,
}

fn to_pose(t: &Transform) -> Pose {
    let m = t.rotation.matrix();
    let c = |j: usize| PVec::new(m[(0, j)], m[(1, j)], m[(2, j)]);
    let rot = PRot::from_mat3(&PMat3::from_cols(c(0), c(1), c(2))).normalize();
    let p = t.translation.vector;
    Pose::from_parts(PVec::new(p.x, p.y, p.z), rot)
}

fn from_vec(v: PVec) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

impl CollisionWorld {
    /// Builds the robot bodies from the robot's collision geometry and pairs
    /// every body with every obstacle, plus the declared self-collision pairs.
    /// Arm bodies with zero length and zero radius are skipped.
    pub fn new(robot: &MobileManipulator, obstacles: Vec<Obstacle>) -> Result<Self> {
        let geo = robot.collision();
        let mut bodies = Vec::new();
        if let Some(ps) = geo.platform {
            let (shape, offset) = match ps {
                PlatformShape::Cylinder {
                    radius,
                    half_height,
                    center,
                } => (
                    SharedShape::cylinder(half_height, radius),
                    Transform::from_parts(
                        center.into(),
                        nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
                    ),
                ),
                PlatformShape::Box {
                    half_extents: h,
                    center,
                } => (
                    SharedShape::cuboid(h.x, h.y, h.z),
                    Transform::from_parts(center.into(), nalgebra::Rotation3::identity()),
                ),
            };
            bodies.push(RobotShape {
                name: "platform".into(),
                body: Body::Platform,
                bound: bounding_sphere(&shape),
                shape,
                offset,
                margin: 0.0,
            });
        }
        let arm = robot.arm();
        let n = arm.dof();
        for i in 0..=n {
            let end = if i < n {
                arm.joints()[i].origin.translation.vector
            } else {
                arm.tool().translation.vector
            };
            let r = geo.link_radii[i];
            if r == 0.0 && end.norm() < 1e-12 {
                continue;
            }
            // A capsule is queried as its core segment dilated by r: GJK on a
            // segment converges exactly, on a rounded surface only to about
            // √(GJK tolerance) in the normal.
            let (shape, margin) = if end.norm() < 1e-12 {
                (SharedShape::ball(r), 0.0)
            } else {
                (SharedShape::segment(PVec::ZERO, PVec::new(end.x, end.y, end.z)), r)
            };
            let (c, radius) = bounding_sphere(&shape);
            bodies.push(RobotShape {
                name: format!("link{i}"),
                body: Body::Link(i),
                bound: (c, radius + margin),
                shape,
                offset: Transform::identity(),
                margin,
            });
        }
        let n_eta = robot.n_eta();
        let mut reports = Vec::new();
        for (a, b) in &geo.self_pairs {
            let find = |body: &Body| {
                bodies.iter().position(|s| s.body == *body).ok_or_else(|| {
                    Error::param(
                        "collision.self_collision",
                        format!("body {body:?} has no collision shape"),
                    )
                })
            };
            reports.push(blank_report(find(a)?, PairTarget::Body(find(b)?), n_eta));
        }
        let mut world = CollisionWorld {
            body_poses: vec![Pose::IDENTITY; bodies.len()],
            obstacle_poses: Vec::new(),
            body_centres: vec![Vector3::zeros(); bodies.len()],
            obstacle_centres: Vec::new(),
            obstacle_bounds: Vec::new(),
            cutoff: f64::INFINITY,
            bodies,
            obstacles: Vec::new(),
            ids: Vec::new(),
            next_id: 0,
            n_eta,
            reports,
            jp_a: Matrix3xX::zeros(n_eta),
            jp_b: Matrix3xX::zeros(n_eta),
        };
        for o in obstacles {
            world.add(o)?;
        }
        Ok(world)
    }

    /// Adds an obstacle (validated first) and returns its handle. Its pairs
    /// with every robot body are appended to [`CollisionWorld::reports`];
    /// they are computed at the next [`CollisionWorld::update`].
    pub fn add(&mut self, obstacle: Obstacle) -> Result<ObstacleId> {
        let (shape, off, margin) = obstacle.parry_shape()?;
        let bound = match obstacle.shape {
            ObstacleShape::HalfSpace { .. } => (Vector3::zeros(), f64::INFINITY),
            _ => {
                let (c, r) = bounding_sphere(&shape);
                ((off * nalgebra::Point3::from(c)).coords, r + margin)
            }
        };
        let o = self.obstacles.len();
        let id = ObstacleId(self.next_id);
        self.next_id += 1;
        self.obstacles.push((obstacle, shape, off, margin));
        self.ids.push(id);
        self.obstacle_bounds.push(bound);
        self.obstacle_poses.push(Pose::IDENTITY);
        self.obstacle_centres.push(Vector3::zeros());
        for b in 0..self.bodies.len() {
            self.reports.push(blank_report(b, PairTarget::Obstacle(o), self.n_eta));
        }
        Ok(id)
    }

    /// Removes an obstacle and its pairs and returns it. The obstacles after
    /// it move down one position (their handles do not change).
    pub fn remove(&mut self, id: ObstacleId) -> Result<Obstacle> {
        let o = self.index(id)?;
        self.ids.remove(o);
        self.obstacle_bounds.remove(o);
        self.obstacle_poses.remove(o);
        self.obstacle_centres.remove(o);
        self.reports.retain(|r| r.target != PairTarget::Obstacle(o));
        for r in &mut self.reports {
            if let PairTarget::Obstacle(k) = &mut r.target
                && *k > o
            {
                *k -= 1;
            }
        }
        Ok(self.obstacles.remove(o).0)
    }

    /// Removes every obstacle (the self-collision pairs stay).
    pub fn clear(&mut self) {
        while let Some(&id) = self.ids.last() {
            // The last obstacle always exists: removing it cannot fail.
            let _ = self.remove(id);
        }
    }

    /// Sets an obstacle's pose (world frame). Allocation-free.
    pub fn set_pose(&mut self, id: ObstacleId, pose: Transform) -> Result<()> {
        let o = self.index(id)?;
        check_pose(&self.obstacles[o].0.name, &pose)?;
        self.obstacles[o].0.pose = pose;
        Ok(())
    }

    /// Sets an obstacle's linear velocity (world frame, m/s), used in the
    /// rate offset `−nᵀ v_o` of its pairs. Allocation-free.
    pub fn set_velocity(&mut self, id: ObstacleId, velocity: Vector3<f64>) -> Result<()> {
        let o = self.index(id)?;
        if !velocity.iter().all(|v| v.is_finite()) {
            return Err(Error::param(
                format!("obstacle '{}'.velocity", self.obstacles[o].0.name),
                "must be finite",
            ));
        }
        self.obstacles[o].0.velocity = velocity;
        Ok(())
    }

    /// The obstacle of a handle.
    pub fn obstacle(&self, id: ObstacleId) -> Result<&Obstacle> {
        Ok(&self.obstacles[self.index(id)?].0)
    }

    /// The handles of the obstacles, in the order of
    /// [`CollisionWorld::obstacles`].
    pub fn ids(&self) -> &[ObstacleId] {
        &self.ids
    }

    /// The handle of the obstacle at a position (the index of
    /// [`PairTarget::Obstacle`]).
    pub fn id(&self, index: usize) -> Option<ObstacleId> {
        self.ids.get(index).copied()
    }

    /// The position of a handle's obstacle ([`PairTarget::Obstacle`]'s
    /// index), or [`Error::UnknownObstacle`].
    pub fn index(&self, id: ObstacleId) -> Result<usize> {
        self.ids
            .binary_search(&id)
            .map_err(|_| Error::UnknownObstacle { id: id.0 })
    }

    /// The robot collision bodies.
    pub fn bodies(&self) -> &[RobotShape] {
        &self.bodies
    }

    /// The obstacles.
    pub fn obstacles(&self) -> impl Iterator<Item = &Obstacle> {
        self.obstacles.iter().map(|(o, _, _, _)| o)
    }

    /// Number of obstacles.
    pub fn n_obstacles(&self) -> usize {
        self.obstacles.len()
    }

    /// The reports of the last [`CollisionWorld::update`], one per pair: the
    /// self-collision pairs first, then for each obstacle in order its pairs
    /// with every robot body. The order changes only when obstacles are added
    /// or removed.
    pub fn reports(&self) -> &[DistanceReport] {
        &self.reports
    }

    /// Smallest signed distance over all pairs, or `None` without pairs
    /// (an empty world and no self-collision pairs).
    pub fn min_distance(&self) -> Option<f64> {
        self.reports.iter().map(|r| r.distance).reduce(f64::min)
    }

    /// World pose of a robot body's shape at the current kinematics.
    fn body_pose(&self, kin: &Kinematics, b: usize) -> Transform {
        let s = &self.bodies[b];
        let frame = kin.body_frame(s.body).copied().unwrap_or_else(Transform::identity);
        frame * s.offset
    }

    /// Recomputes every pair at the kinematics' configuration and the
    /// obstacles' current poses.
    pub fn update(&mut self, kin: &Kinematics) -> Result<()> {
        for b in 0..self.bodies.len() {
            let tf = self.body_pose(kin, b);
            self.body_poses[b] = to_pose(&tf);
            let (c, _) = self.bodies[b].bound;
            self.body_centres[b] = (tf * nalgebra::Point3::from(c)).coords;
        }
        for (o, (obs, _, off, _)) in self.obstacles.iter().enumerate() {
            let pose = obs.pose;
            self.obstacle_poses[o] = to_pose(&(pose * off));
            self.obstacle_centres[o] = (pose * nalgebra::Point3::from(self.obstacle_bounds[o].0)).coords;
        }
        for k in 0..self.reports.len() {
            let (rb, target) = (self.reports[k].robot_body, self.reports[k].target);
            let (c_b, r_b) = match target {
                PairTarget::Obstacle(o) => (self.obstacle_centres[o], self.obstacle_bounds[o].1),
                PairTarget::Body(b) => (self.body_centres[b], self.bodies[b].bound.1),
            };
            let (c_a, r_a) = (self.body_centres[rb], self.bodies[rb].bound.1);
            let gap = (c_a - c_b).norm() - r_a - r_b;
            if gap > self.cutoff {
                let rep = &mut self.reports[k];
                let n = (c_a - c_b) / (c_a - c_b).norm();
                rep.distance = gap;
                rep.normal = n;
                rep.point_robot = c_a - n * r_a;
                rep.point_other = c_b + n * r_b;
                rep.row.iter_mut().for_each(|v| *v = 0.0);
                rep.offset = 0.0;
                rep.exact = false;
                continue;
            }
            let pose_a = self.body_poses[rb];
            let (pose_b, shape_b, margin_b, v_o, body_b) = match target {
                PairTarget::Obstacle(o) => {
                    let (obs, shape, _, margin) = &self.obstacles[o];
                    (self.obstacle_poses[o], shape.as_ref(), *margin, obs.velocity, None)
                }
                PairTarget::Body(b) => (
                    self.body_poses[b],
                    self.bodies[b].shape.as_ref(),
                    self.bodies[b].margin,
                    Vector3::zeros(),
                    Some(self.bodies[b].body),
                ),
            };
            let margin_a = self.bodies[rb].margin;
            // The other shape goes first: parry 0.31.1's support-map/half-space
            // dispatch passes the relative pose un-inverted when the half-space
            // is the second shape, so a half-space must be shape 1. Then
            // normal1 points from the other shape toward the robot body.
            let contact = parry3d_f64::query::contact(
                &pose_b,
                shape_b,
                &pose_a,
                self.bodies[rb].shape.as_ref(),
                MAX_QUERY_DISTANCE,
            )
            .map_err(|_| Error::Collision {
                body: self.bodies[rb].name.clone(),
                other: match target {
                    PairTarget::Obstacle(o) => self.obstacles[o].0.name.clone(),
                    PairTarget::Body(b) => self.bodies[b].name.clone(),
                },
                reason: "parry has no distance query for this pair of shapes".into(),
            })?;
            let rep = &mut self.reports[k];
            rep.exact = true;
            let Some(c) = contact else {
                rep.distance = MAX_QUERY_DISTANCE;
                rep.row.iter_mut().for_each(|v| *v = 0.0);
                rep.offset = 0.0;
                continue;
            };
            // Dilations move the surfaces along the normal.
            rep.normal = from_vec(c.normal1);
            rep.distance = c.dist - margin_a - margin_b;
            rep.point_robot = from_vec(c.point2) - rep.normal * margin_a;
            rep.point_other = from_vec(c.point1) + rep.normal * margin_b;
            let n = rep.normal;
            rep.offset = -n.dot(&v_o);
            if rep.distance > self.cutoff {
                rep.row.iter_mut().for_each(|v| *v = 0.0);
                continue;
            }
            kin.point_jacobian_into(self.bodies[rb].body, &rep.point_robot, &mut self.jp_a)?;
            for (j, r) in rep.row.iter_mut().enumerate() {
                *r = n.dot(&self.jp_a.column(j).into_owned());
            }
            if let Some(bb) = body_b {
                kin.point_jacobian_into(bb, &rep.point_other, &mut self.jp_b)?;
                for (j, r) in rep.row.iter_mut().enumerate() {
                    *r -= n.dot(&self.jp_b.column(j).into_owned());
                }
            }
        }
        Ok(())
    }

    /// Sets the broad-phase cutoff (m, ≥ 0; `inf` = every pair exact, the
    /// default): pairs farther apart than this get a lower bound and a zero
    /// row instead of an exact query (see the module docs).
    pub fn set_cutoff(&mut self, cutoff: f64) -> Result<()> {
        if cutoff.is_nan() || cutoff < 0.0 {
            return Err(Error::param("collision cutoff", format!("must be ≥ 0, got {cutoff}")));
        }
        self.cutoff = cutoff;
        Ok(())
    }

    /// The broad-phase cutoff (m).
    pub fn cutoff(&self) -> f64 {
        self.cutoff
    }
}

/// A pair's report before its first update.
fn blank_report(robot_body: usize, target: PairTarget, n_eta: usize) -> DistanceReport {
    DistanceReport {
        robot_body,
        target,
        distance: MAX_QUERY_DISTANCE,
        point_robot: Vector3::zeros(),
        point_other: Vector3::zeros(),
        normal: Vector3::z(),
        row: vec![0.0; n_eta],
        offset: 0.0,
        exact: true,
    }
}

/// A shape's bounding sphere in its own frame.
fn bounding_sphere(shape: &SharedShape) -> (Vector3<f64>, f64) {
    let b = shape.compute_local_bounding_sphere();
    (from_vec(b.center()), b.radius())
}
