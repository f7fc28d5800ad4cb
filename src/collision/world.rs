//! [`CollisionWorld`]: robot bodies, obstacles by handle, and the broad and
//! narrow phases of each update (see the module docs of [`super`]).

use nalgebra::{Matrix3xX, Vector3};
use parry3d_f64::bounding_volume::{Aabb, BoundingVolume};
use parry3d_f64::math::{Pose, Vector as PVec};
use parry3d_f64::query::Contact;
use parry3d_f64::shape::{Shape, SharedShape};

use super::broad_phase::{BroadPhaseStats, Tree};
use super::features::{self, FeaturePoint, MAX_FEATURES_PER_PAIR, Manifold};
use super::geometry::{Geometry, from_vec, gap, to_pose};
use super::{DistanceReport, MAX_QUERY_DISTANCE, Obstacle, ObstacleId, ObstacleShape, PairTarget, RobotShape};
use crate::error::{Error, Result};
use crate::kinematics::{Body, Kinematics};
use crate::math::Transform;
use crate::model::{MobileManipulator, PlatformShape};

/// Report buffers made in advance, at most (see [`CollisionWorld::reserve`]),
/// and an eighth of the candidate capacity; beyond, a buffer is made the
/// first time that many pairs are within the cutoff.
const RESERVED_REPORTS: usize = 512;

/// One obstacle of the world with its parry side.
#[derive(Debug, Clone)]
struct Entry {
    obstacle: Obstacle,
    geometry: Geometry,
    /// The tree of a set's elements, in the obstacle frame.
    elements: Option<Tree>,
    /// Union of a set's element boxes, obstacle frame (invalid when empty).
    local_box: Aabb,
    /// World pose of the obstacle frame at the last refresh, and the
    /// rotation it was converted from (a pose that only translates keeps
    /// its converted rotation).
    pose: Pose,
    rotation: nalgebra::Rotation3<f64>,
    /// The obstacle is a leaf of the obstacles' tree (not a half-space,
    /// not an empty set).
    in_tree: bool,
    /// Its position in [`CollisionWorld::obstacles`].
    position: usize,
    /// Its pose changed since the last refresh.
    dirty: bool,
}

impl Entry {
    /// The world box of the obstacle at its current `pose`.
    fn world_box(&self) -> Aabb {
        if self.geometry.is_set() {
            self.local_box.transform_by(&self.pose)
        } else {
            self.geometry.single_aabb(&self.pose)
        }
    }
}

/// A pair whose exact distance the narrow phase computes; ordered as the
/// reports are (obstacle position, element, body).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
struct Candidate {
    position: u32,
    element: u32,
    body: u32,
    slot: u32,
}

/// The result of one exact query, before it becomes a report.
struct Exact {
    distance: f64,
    normal: Vector3<f64>,
    point_robot: Vector3<f64>,
    point_other: Vector3<f64>,
}

/// Robot bodies, obstacles (by handle), their bounding-volume trees and the
/// distance reports of the last update.
#[derive(Debug, Clone)]
pub struct CollisionWorld {
    bodies: Vec<RobotShape>,
    /// Self-collision pairs (body indices).
    self_pairs: Vec<(usize, usize)>,
    n_eta: usize,
    cutoff: f64,
    exact_min: bool,
    /// Obstacles by slot (the slot is the leaf index in `tree`); a removed
    /// obstacle's slot is reused.
    slots: Vec<Option<Entry>>,
    free: Vec<u32>,
    /// The slot of each position, and the handle of each position
    /// (increasing).
    order: Vec<u32>,
    ids: Vec<ObstacleId>,
    next_id: u64,
    /// Slots of the half-spaces (checked against every body).
    unbounded: Vec<u32>,
    /// The obstacles' tree, world frame.
    tree: Tree,
    /// Slots whose pose changed since the last update.
    dirty: Vec<u32>,
    /// Elements over all obstacles.
    n_elements: usize,
    /// Per body at the last update: pose, box, the least exact distance of
    /// its candidates, and a lower bound on the distance of its pruned pairs.
    body_poses: Vec<Pose>,
    body_boxes: Vec<Aabb>,
    body_spheres: Vec<(PVec, f64)>,
    body_best: Vec<f64>,
    body_lower: Vec<f64>,
    candidates: Vec<Candidate>,
    /// Report buffers; the first `n_reports` are the last update's.
    reports: Vec<DistanceReport>,
    n_reports: usize,
    /// The reports are the placeholders of the world as built.
    placeholders: bool,
    min_distance: Option<f64>,
    stats: BroadPhaseStats,
    jp_a: Matrix3xX<f64>,
    jp_b: Matrix3xX<f64>,
    /// Pairs nearer than this get their manifold points as features (0 =
    /// none; see [`CollisionWorld::set_feature_reach`]).
    feature_reach: f64,
    /// Feature buffers; the first `n_features` are the last update's.
    features: Vec<DistanceReport>,
    n_features: usize,
    manifold: Manifold,
}

/// A pair's exact distance at a predicted configuration
/// ([`CollisionWorld::predicted_distance`]), world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PredictedPair {
    /// Signed distance, m.
    pub distance: f64,
    /// Unit normal from the other shape to the robot body.
    pub normal: Vector3<f64>,
    /// Witness point on the robot body.
    pub point_robot: Vector3<f64>,
    /// Witness point on the other shape.
    pub point_other: Vector3<f64>,
    /// Separation of the witness points along the normal, m (the distance
    /// itself for the closest points, at least it for a manifold point).
    pub witness_distance: f64,
}

impl CollisionWorld {
    /// Builds the robot bodies from the robot's collision geometry, adds the
    /// obstacles and takes the declared self-collision pairs. Arm bodies
    /// with zero length and zero radius are skipped. Nothing is computed
    /// before the first [`CollisionWorld::update`].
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
                sphere: local_sphere(&shape, 0.0),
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
            bodies.push(RobotShape {
                name: format!("link{i}"),
                body: Body::Link(i),
                sphere: local_sphere(&shape, margin),
                shape,
                offset: Transform::identity(),
                margin,
            });
        }
        let mut self_pairs = Vec::new();
        for (a, b) in &geo.self_pairs {
            let find = |body: &Body| {
                bodies.iter().position(|s| s.body == *body).ok_or_else(|| {
                    Error::param(
                        "collision.self_collision",
                        format!("body {body:?} has no collision shape"),
                    )
                })
            };
            self_pairs.push((find(a)?, find(b)?));
        }
        let (nb, n_eta) = (bodies.len(), robot.n_eta());
        let mut world = CollisionWorld {
            bodies,
            self_pairs,
            n_eta,
            cutoff: f64::INFINITY,
            exact_min: false,
            slots: Vec::new(),
            free: Vec::new(),
            order: Vec::new(),
            ids: Vec::new(),
            next_id: 0,
            unbounded: Vec::new(),
            tree: Tree::default(),
            dirty: Vec::new(),
            n_elements: 0,
            body_poses: vec![Pose::IDENTITY; nb],
            body_boxes: vec![Aabb::new_invalid(); nb],
            body_spheres: vec![(PVec::ZERO, 0.0); nb],
            body_best: vec![f64::INFINITY; nb],
            body_lower: vec![f64::INFINITY; nb],
            candidates: Vec::new(),
            reports: Vec::new(),
            n_reports: 0,
            placeholders: false,
            min_distance: None,
            stats: BroadPhaseStats::default(),
            jp_a: Matrix3xX::zeros(n_eta),
            jp_b: Matrix3xX::zeros(n_eta),
            feature_reach: 0.0,
            features: Vec::new(),
            n_features: 0,
            manifold: features::manifold(),
        };
        for o in obstacles {
            world.add(o)?;
        }
        world.reserve();
        world.set_placeholders();
        Ok(world)
    }

    /// Before the first update, [`CollisionWorld::reports`] holds one
    /// placeholder per pair (what the world has to watch, nothing computed
    /// yet: distance [`MAX_QUERY_DISTANCE`], zero row), in report order.
    fn set_placeholders(&mut self) {
        let n = self.n_pairs();
        let nb = self.bodies.len();
        let mut keys = Vec::with_capacity(n);
        keys.extend(self.self_pairs.iter().map(|&(a, b)| (a, PairTarget::Body(b), 0)));
        for p in 0..self.order.len() {
            for element in 0..self.entry(p).obstacle.shape.n_elements() {
                keys.extend((0..nb).map(|b| (b, PairTarget::Obstacle(p), element)));
            }
        }
        for (k, (robot_body, target, element)) in keys.into_iter().enumerate() {
            if k == self.reports.len() {
                // Beyond the reserved buffers a placeholder has an empty row
                // (no allocation per pair of a large world); a buffer gets
                // its row when an update first uses it.
                self.reports.push(blank_report(0));
            }
            let r = &mut self.reports[k];
            (r.robot_body, r.target, r.element) = (robot_body, target, element);
        }
        self.n_reports = n;
        self.placeholders = true;
    }

    /// Sizes the per-update buffers for the pairs the world has (up to
    /// [`RESERVED_REPORTS`] reports), so that a control loop over a world
    /// that only moves does not allocate when more pairs come within the
    /// cutoff than before.
    fn reserve(&mut self) {
        let want = self.n_pairs().min(RESERVED_REPORTS);
        while self.reports.len() < want {
            self.reports.push(blank_report(self.n_eta));
        }
        let candidates = self.n_pairs().min(8 * RESERVED_REPORTS);
        self.candidates
            .reserve(candidates.saturating_sub(self.candidates.len()));
        self.dirty
            .reserve((self.order.len() + 1).saturating_sub(self.dirty.len()));
    }

    /// Adds an obstacle (validated first) and returns its handle; its pairs
    /// are computed from the next [`CollisionWorld::update`] on. Allocates
    /// (the parry shapes, a set's tree).
    pub fn add(&mut self, obstacle: Obstacle) -> Result<ObstacleId> {
        let geometry = Geometry::build(&obstacle)?;
        let slot = match self.free.pop() {
            Some(s) => s,
            None => {
                self.slots.push(None);
                (self.slots.len() - 1) as u32
            }
        };
        let pose = to_pose(&obstacle.pose);
        let obstacle_rotation = obstacle.pose.rotation;
        let entry = Entry {
            obstacle,
            geometry,
            elements: None,
            local_box: Aabb::new_invalid(),
            rotation: obstacle_rotation,
            pose,
            in_tree: false,
            position: self.order.len(),
            dirty: false,
        };
        self.slots[slot as usize] = Some(entry);
        self.attach(slot);
        let id = ObstacleId(self.next_id);
        self.next_id += 1;
        self.order.push(slot);
        self.ids.push(id);
        self.reserve();
        Ok(id)
    }

    /// Builds the trees' side of the obstacle in `slot`: its elements' tree,
    /// its leaf in the obstacles' tree or its place among the half-spaces.
    fn attach(&mut self, slot: u32) {
        let Some(e) = self.slots[slot as usize].as_mut() else {
            return;
        };
        let n = e.obstacle.shape.n_elements();
        self.n_elements += n;
        if e.geometry.is_set() {
            let mut tree = Tree::default();
            let mut union = Aabb::new_invalid();
            for i in 0..n {
                let b = e.geometry.local_aabb(&e.obstacle.shape, i);
                union.merge(&b);
                tree.insert(i as u32, b);
            }
            tree.maintain(true, &mut self.stats);
            e.elements = Some(tree);
            e.local_box = union;
        }
        if matches!(e.geometry, Geometry::HalfSpace { .. }) {
            self.unbounded.push(slot);
        } else if n > 0 {
            self.tree.insert(slot, e.world_box());
            e.in_tree = true;
        }
    }

    /// Undoes [`CollisionWorld::attach`].
    fn detach(&mut self, slot: u32) {
        let Some(e) = self.slots[slot as usize].as_mut() else {
            return;
        };
        self.n_elements -= e.obstacle.shape.n_elements();
        if e.in_tree {
            self.tree.remove(slot);
            e.in_tree = false;
        }
        if matches!(e.geometry, Geometry::HalfSpace { .. }) {
            self.unbounded.retain(|s| *s != slot);
        }
        e.elements = None;
    }

    /// Removes an obstacle and returns it. The obstacles after it move down
    /// one position (their handles do not change).
    pub fn remove(&mut self, id: ObstacleId) -> Result<Obstacle> {
        let o = self.index(id)?;
        let slot = self.order[o];
        self.detach(slot);
        let entry = self.slots[slot as usize]
            .take()
            .expect("a listed slot holds an obstacle");
        self.order.remove(o);
        self.ids.remove(o);
        for p in o..self.order.len() {
            if let Some(e) = self.slots[self.order[p] as usize].as_mut() {
                e.position = p;
            }
        }
        self.free.push(slot);
        Ok(entry.obstacle)
    }

    /// Removes every obstacle (the self-collision pairs stay).
    pub fn clear(&mut self) {
        while let Some(&id) = self.ids.last() {
            // The last obstacle always exists: removing it cannot fail.
            let _ = self.remove(id);
        }
    }

    fn entry_mut(&mut self, id: ObstacleId) -> Result<(u32, &mut Entry)> {
        let slot = self.order[self.index(id)?];
        Ok((
            slot,
            self.slots[slot as usize]
                .as_mut()
                .expect("a listed slot holds an obstacle"),
        ))
    }

    fn entry(&self, position: usize) -> &Entry {
        self.slots[self.order[position] as usize]
            .as_ref()
            .expect("a listed slot holds an obstacle")
    }

    /// Sets an obstacle's pose (world frame; a set moves as one frame).
    /// Allocation-free; the trees follow at the next update.
    pub fn set_pose(&mut self, id: ObstacleId, pose: Transform) -> Result<()> {
        let (slot, e) = self.entry_mut(id)?;
        if pose.rotation == e.obstacle.pose.rotation {
            // Only the translation is new (a crowd, a tracked object).
            if !pose.translation.vector.iter().all(|v| v.is_finite()) {
                return Err(Error::param(
                    format!("obstacle '{}'.pose", e.obstacle.name),
                    "must be finite",
                ));
            }
        } else {
            super::check_pose(&e.obstacle.name, &pose)?;
        }
        e.obstacle.pose = pose;
        if !e.dirty {
            e.dirty = true;
            self.dirty.push(slot);
        }
        Ok(())
    }

    /// Sets an obstacle's linear velocity (world frame, m/s), used in the
    /// rate offset `−nᵀ v_o` of its pairs. Allocation-free.
    pub fn set_velocity(&mut self, id: ObstacleId, velocity: Vector3<f64>) -> Result<()> {
        let (_, e) = self.entry_mut(id)?;
        if !velocity.iter().all(|v| v.is_finite()) {
            return Err(Error::param(
                format!("obstacle '{}'.velocity", e.obstacle.name),
                "must be finite",
            ));
        }
        e.obstacle.velocity = velocity;
        Ok(())
    }

    /// Replaces the spheres of an [`ObstacleShape::Spheres`] set (a point
    /// cloud as seen now): radius and centres in the obstacle frame. The
    /// set's tree is refitted, or rebuilt when the new centres have made it
    /// worse than a rebuild would (see docs/broad-phase.md). Allocates
    /// nothing once the set has held as many centres.
    pub fn set_spheres(&mut self, id: ObstacleId, radius: f64, centres: &[[f64; 3]]) -> Result<()> {
        let (slot, e) = self.entry_mut(id)?;
        if !matches!(e.obstacle.shape, ObstacleShape::Spheres { .. }) {
            return Err(not_a(&e.obstacle, "a set of spheres"));
        }
        super::validate_shape(&e.obstacle.name, &ObstacleShape::Ball { radius })?;
        super::finite_points(&e.obstacle.name, "centres", centres)?;
        let old = e.obstacle.shape.n_elements();
        if let ObstacleShape::Spheres { radius: r, centres: c } = &mut e.obstacle.shape {
            *r = radius;
            c.clear();
            c.extend_from_slice(centres);
        }
        self.replaced(slot, old);
        Ok(())
    }

    /// Replaces the boxes of an [`ObstacleShape::Boxes`] set (e.g. the
    /// occupied cells of an occupancy grid, [`super::perception::OccupancyGrid`]):
    /// half extents and centres in the obstacle frame. As
    /// [`CollisionWorld::set_spheres`] for the tree and allocations.
    pub fn set_boxes(&mut self, id: ObstacleId, half_extents: [f64; 3], centres: &[[f64; 3]]) -> Result<()> {
        let (slot, e) = self.entry_mut(id)?;
        if !matches!(e.obstacle.shape, ObstacleShape::Boxes { .. }) {
            return Err(not_a(&e.obstacle, "a set of boxes"));
        }
        super::validate_shape(&e.obstacle.name, &ObstacleShape::Cuboid { half_extents })?;
        super::finite_points(&e.obstacle.name, "centres", centres)?;
        let old = e.obstacle.shape.n_elements();
        if let ObstacleShape::Boxes {
            half_extents: h,
            centres: c,
        } = &mut e.obstacle.shape
        {
            *h = half_extents;
            c.clear();
            c.extend_from_slice(centres);
        }
        self.replaced(slot, old);
        Ok(())
    }

    /// Replaces the vertices and triangles of an
    /// [`ObstacleShape::TriangleMesh`]. As [`CollisionWorld::set_spheres`]
    /// for the tree and allocations.
    pub fn set_mesh(&mut self, id: ObstacleId, vertices: &[[f64; 3]], triangles: &[[u32; 3]]) -> Result<()> {
        let (slot, e) = self.entry_mut(id)?;
        if !matches!(e.obstacle.shape, ObstacleShape::TriangleMesh { .. }) {
            return Err(not_a(&e.obstacle, "a triangle mesh"));
        }
        super::finite_points(&e.obstacle.name, "vertices", vertices)?;
        if let Some(k) = triangles
            .iter()
            .position(|t| t.iter().any(|&i| i as usize >= vertices.len()))
        {
            return Err(Error::param(
                format!("obstacle '{}'.triangles[{k}]", e.obstacle.name),
                format!("vertex index out of range (the mesh has {} vertices)", vertices.len()),
            ));
        }
        let old = e.obstacle.shape.n_elements();
        if let ObstacleShape::TriangleMesh {
            vertices: v,
            triangles: t,
        } = &mut e.obstacle.shape
        {
            v.clear();
            v.extend_from_slice(vertices);
            t.clear();
            t.extend_from_slice(triangles);
        }
        self.replaced(slot, old);
        Ok(())
    }

    /// Replaces an obstacle's shape by any other (the handle, pose and
    /// velocity stay). Allocates: it builds the new parry shapes.
    pub fn set_shape(&mut self, id: ObstacleId, shape: ObstacleShape) -> Result<()> {
        let (slot, e) = self.entry_mut(id)?;
        let mut new = Obstacle::new(e.obstacle.name.clone(), shape, e.obstacle.pose);
        new.velocity = e.obstacle.velocity;
        let geometry = Geometry::build(&new)?;
        self.detach(slot);
        let e = self.slots[slot as usize].as_mut().expect("the slot was just used");
        e.obstacle = new;
        e.geometry = geometry;
        e.local_box = Aabb::new_invalid();
        self.attach(slot);
        self.reserve();
        Ok(())
    }

    /// Brings a set's tree and its leaf in the obstacles' tree up to date
    /// after its elements were replaced (`old` of them before).
    fn replaced(&mut self, slot: u32, old: usize) {
        let e = self.slots[slot as usize].as_mut().expect("the slot was just used");
        let n = e.obstacle.shape.n_elements();
        self.n_elements = self.n_elements + n - old;
        let tree = e.elements.as_mut().expect("a set has a tree");
        for i in n..old {
            tree.remove(i as u32);
        }
        let mut union = Aabb::new_invalid();
        for i in 0..n {
            let b = e.geometry.local_aabb(&e.obstacle.shape, i);
            union.merge(&b);
            if i < old {
                tree.set(i as u32, b);
            } else {
                tree.insert(i as u32, b);
            }
        }
        tree.maintain(true, &mut self.stats);
        e.local_box = union;
        match (n > 0, e.in_tree) {
            (true, true) => self.tree.set(slot, e.world_box()),
            (true, false) => {
                self.tree.insert(slot, e.world_box());
                e.in_tree = true;
            }
            (false, true) => {
                self.tree.remove(slot);
                e.in_tree = false;
            }
            (false, false) => {}
        }
        self.reserve();
    }

    /// The obstacle of a handle.
    pub fn obstacle(&self, id: ObstacleId) -> Result<&Obstacle> {
        Ok(&self.entry(self.index(id)?).obstacle)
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
        (0..self.order.len()).map(|p| &self.entry(p).obstacle)
    }

    /// Number of obstacles (a set counts once).
    pub fn n_obstacles(&self) -> usize {
        self.order.len()
    }

    /// Number of pairs: every robot body with every obstacle element, and
    /// the self-collision pairs.
    pub fn n_pairs(&self) -> usize {
        self.self_pairs.len() + self.bodies.len() * self.n_elements
    }

    /// The reports of the last [`CollisionWorld::update`]: one per pair
    /// whose distance is at most the cutoff (every pair with the default,
    /// infinite cutoff), the self-collision pairs first, then the pairs of
    /// each obstacle in order, element by element, body by body. Before the
    /// first update: a placeholder for every pair of the world as built by
    /// [`CollisionWorld::new`] (distance [`MAX_QUERY_DISTANCE`]; a zero row,
    /// or an empty one beyond the first 512 placeholders), so that its
    /// length is then [`CollisionWorld::n_pairs`].
    pub fn reports(&self) -> &[DistanceReport] {
        &self.reports[..self.n_reports]
    }

    /// Smallest signed distance over all pairs at the last update: exact
    /// below the cutoff, a lower bound above it (exact everywhere with
    /// [`CollisionWorld::set_exact_min_distance`]). `None` without pairs
    /// (no obstacle element and no self-collision pair) and before the
    /// first update.
    pub fn min_distance(&self) -> Option<f64> {
        self.min_distance
    }

    /// The pairs of `out.len() = k` rows (report indices, written to the
    /// front of `out`; returns how many): every report in order when there
    /// are at most k, else the k of smallest distance, nearest first (ties
    /// in report order: the choice is a function of the current distances
    /// alone). Allocation-free.
    pub fn closest_pairs(&self, out: &mut [usize]) -> usize {
        let reports = self.reports();
        closest(reports.len(), |i| reports[i].distance, out)
    }

    /// Sets the feature reach (m, ≥ 0; 0 = none, the default): each
    /// update also gives every pair nearer than it its contact-manifold
    /// points as [`CollisionWorld::features`] (see the module docs of
    /// `collision::features` and docs/qp.md#several-rows-per-pair). A
    /// controller with obstacle dampers sets it to their influence distance.
    /// Reserves the feature buffers of the pairs the world has now.
    pub fn set_feature_reach(&mut self, reach: f64) -> Result<()> {
        if reach.is_nan() || reach < 0.0 {
            return Err(Error::param(
                "collision feature reach",
                format!("must be ≥ 0, got {reach}"),
            ));
        }
        self.feature_reach = reach;
        if reach > 0.0 {
            let want = (self.n_pairs() * 2).clamp(2 * MAX_FEATURES_PER_PAIR, RESERVED_REPORTS);
            while self.features.len() < want {
                self.features.push(blank_report(self.n_eta));
            }
        }
        Ok(())
    }

    /// The feature reach (m).
    pub fn feature_reach(&self) -> f64 {
        self.feature_reach
    }

    /// The features of the last update: for each report nearer than the
    /// feature reach whose shapes have polygonal features, its other
    /// contact-manifold points (within the reach, at least
    /// 1e−4 m from the report's own witness), each with its own witness
    /// points, the pair's normal and its own rate row `ḋ_k = row·η +
    /// offset`, where `d_k` is the separation of that witness pair along the
    /// normal (an upper bound of neither shape's distance: at most the true
    /// distance of its robot point). In report order.
    pub fn features(&self) -> &[DistanceReport] {
        &self.features[..self.n_features]
    }

    /// The entry `i` of the list of rows' candidates: the reports, then the
    /// features ([`CollisionWorld::closest_rows`]).
    pub fn row_entry(&self, i: usize) -> &DistanceReport {
        let n = self.n_reports;
        if i < n { &self.reports[i] } else { &self.features[i - n] }
    }

    /// Number of rows' candidates (reports and features).
    pub fn n_row_entries(&self) -> usize {
        self.n_reports + self.n_features
    }

    /// As [`CollisionWorld::closest_pairs`] over the reports and the
    /// features together (indices for [`CollisionWorld::row_entry`]): the
    /// witnesses of `out.len() = k` distance rows. Allocation-free.
    pub fn closest_rows(&self, out: &mut [usize]) -> usize {
        closest(self.n_row_entries(), |i| self.row_entry(i).distance, out)
    }

    /// The exact distance of the pair of report `i` with the robot at the
    /// kinematics `next` and each obstacle moved by its velocity over `dt`
    /// (a set as one frame): the pair one step ahead, with the witness a
    /// row should use there — the pair's closest points, or, for shapes
    /// with polygonal features, the deepest of its contact-manifold points
    /// when it is as deep (to 1e−9 m): face to face, a corner rather than an
    /// arbitrary point of the face. `None` beyond [`MAX_QUERY_DISTANCE`].
    /// Allocation-free for separated pairs.
    pub fn predicted_distance(&mut self, next: &Kinematics, i: usize, dt: f64) -> Result<Option<PredictedPair>> {
        let (a, target, element) = {
            let rep = &self.reports()[i];
            (rep.robot_body, rep.target, rep.element)
        };
        let pose_a = to_pose(&self.body_pose(next, a));
        let mut manifold = std::mem::replace(&mut self.manifold, Manifold::new());
        let mut feats = [FeaturePoint::default(); MAX_FEATURES_PER_PAIR];
        let body = &self.bodies[a];
        let mut run = |shape: &dyn Shape, pose: &Pose, margin: f64| -> (Result<Option<Contact>>, usize) {
            let contact = self.contact_at(a, &pose_a, shape, pose, margin, MAX_QUERY_DISTANCE);
            let mut n = 0;
            if let Ok(Some(c)) = contact.as_ref() {
                n = features::manifold_points(
                    pose,
                    shape,
                    margin,
                    &pose_a,
                    body.shape.as_ref(),
                    body.margin,
                    c,
                    MAX_QUERY_DISTANCE,
                    &mut manifold,
                    &mut feats,
                );
            }
            (contact, n)
        };
        let ((contact, n_feats), margin_b) = match target {
            PairTarget::Body(b) => {
                let other = &self.bodies[b];
                let pose_b = to_pose(&self.body_pose(next, b));
                (run(other.shape.as_ref(), &pose_b, other.margin), other.margin)
            }
            PairTarget::Obstacle(p) => {
                let e = self.entry(p);
                let mut pose = e.pose;
                let v = e.obstacle.velocity * dt;
                pose.translation += PVec::new(v.x, v.y, v.z);
                e.geometry
                    .with_element(&e.obstacle.shape, &pose, element, |shape, pose, margin| {
                        (run(shape, pose, margin), margin)
                    })
            }
        };
        self.manifold = manifold;
        let Some(c) = contact? else {
            return Ok(None);
        };
        let margin_a = self.bodies[a].margin;
        let normal = from_vec(c.normal1);
        let distance = c.dist - margin_a - margin_b;
        let mut pair = PredictedPair {
            distance,
            normal,
            point_robot: from_vec(c.point2) - normal * margin_a,
            point_other: from_vec(c.point1) + normal * margin_b,
            witness_distance: distance,
        };
        if let Some(f) = feats[..n_feats]
            .iter()
            .min_by(|x, y| x.distance.total_cmp(&y.distance))
            .filter(|f| f.distance <= distance + 1e-9)
        {
            pair.point_robot = from_vec(f.point_robot);
            pair.point_other = from_vec(f.point_other);
            pair.witness_distance = f.distance;
        }
        Ok(Some(pair))
    }

    /// A bound on how far any point of any robot body moves between the
    /// kinematics `now` and `next` (m): per body, the displacement of its
    /// frame origin plus the farthest extent of its shape from that origin
    /// times the rotation angle between the two frames; the largest over
    /// the bodies.
    pub fn body_travel(&self, now: &Kinematics, next: &Kinematics) -> f64 {
        let mut travel: f64 = 0.0;
        for s in &self.bodies {
            let (Some(a), Some(b)) = (now.body_frame(s.body), next.body_frame(s.body)) else {
                continue;
            };
            let shift = (b.translation.vector - a.translation.vector).norm();
            let angle = a.rotation.rotation_to(&b.rotation).angle();
            let c = s.sphere.0;
            let extent = s.offset.translation.vector.norm() + Vector3::new(c.x, c.y, c.z).norm() + s.sphere.1;
            travel = travel.max(shift + extent * angle);
        }
        travel
    }

    /// The largest obstacle speed (m/s).
    pub fn max_obstacle_speed(&self) -> f64 {
        self.obstacles().map(|o| o.velocity.norm()).fold(0.0, f64::max)
    }

    /// What the last update's broad and narrow phases did, and the tree
    /// maintenance so far.
    pub fn stats(&self) -> BroadPhaseStats {
        self.stats
    }

    /// World pose of a robot body's shape at the current kinematics.
    fn body_pose(&self, kin: &Kinematics, b: usize) -> Transform {
        let s = &self.bodies[b];
        let frame = kin.body_frame(s.body).copied().unwrap_or_else(Transform::identity);
        frame * s.offset
    }

    /// Body poses and boxes at the kinematics, the obstacles moved since
    /// the last update into the tree, and the candidate pairs.
    fn broad(&mut self, kin: &Kinematics) {
        self.stats.nodes_tested = 0;
        self.stats.exact_queries = 0;
        for b in 0..self.bodies.len() {
            let pose = to_pose(&self.body_pose(kin, b));
            self.body_poses[b] = pose;
            let s = &self.bodies[b];
            self.body_boxes[b] = s.shape.compute_aabb(&pose).loosened(s.margin);
            self.body_spheres[b] = (pose.transform_point(s.sphere.0), s.sphere.1);
            self.body_best[b] = f64::INFINITY;
            self.body_lower[b] = f64::INFINITY;
        }
        // Obstacles moved since the last update: new world poses and boxes.
        let Self {
            dirty,
            slots,
            tree,
            stats,
            ..
        } = self;
        for slot in dirty.drain(..) {
            if let Some(e) = slots[slot as usize].as_mut()
                && e.dirty
            {
                e.dirty = false;
                let p = &e.obstacle.pose;
                if p.rotation == e.rotation {
                    let t = p.translation.vector;
                    e.pose.translation = PVec::new(t.x, t.y, t.z);
                } else {
                    e.pose = to_pose(p);
                    e.rotation = p.rotation;
                }
                if e.in_tree {
                    tree.set(slot, e.world_box());
                }
            }
        }
        tree.maintain(false, stats);
        self.collect_candidates();
    }

    fn collect_candidates(&mut self) {
        self.candidates.clear();
        let nb = self.bodies.len() as u32;
        if self.cutoff >= MAX_QUERY_DISTANCE {
            // Every pair, already in report order.
            for (p, &slot) in self.order.iter().enumerate() {
                let n = self.slots[slot as usize]
                    .as_ref()
                    .map_or(0, |e| e.obstacle.shape.n_elements());
                for element in 0..n as u32 {
                    for body in 0..nb {
                        self.candidates.push(Candidate {
                            position: p as u32,
                            element,
                            body,
                            slot,
                        });
                    }
                }
            }
            return;
        }
        let Self {
            slots,
            tree,
            candidates,
            body_boxes,
            body_lower,
            unbounded,
            stats,
            cutoff,
            ..
        } = self;
        for body in 0..nb {
            let tight = body_boxes[body as usize];
            let query = tight.loosened(*cutoff);
            let (mut lower, mut tested) = (f64::INFINITY, 0);
            let (mut set_lower, mut set_tested) = (f64::INFINITY, 0);
            tree.query(&query, &tight, &mut lower, &mut tested, |slot| {
                let Some(e) = slots[slot as usize].as_ref() else {
                    return;
                };
                let position = e.position as u32;
                match &e.elements {
                    None => candidates.push(Candidate {
                        position,
                        element: 0,
                        body,
                        slot,
                    }),
                    Some(t) => {
                        // The query in the set's frame: the box of the
                        // world box seen from there (larger when rotated,
                        // so still conservative).
                        let inv = e.pose.inverse();
                        let (q, l) = (query.transform_by(&inv), tight.transform_by(&inv));
                        t.query(&q, &l, &mut set_lower, &mut set_tested, |element| {
                            candidates.push(Candidate {
                                position,
                                element,
                                body,
                                slot,
                            })
                        });
                    }
                }
            });
            for &slot in unbounded.iter() {
                if let Some(e) = slots[slot as usize].as_ref() {
                    candidates.push(Candidate {
                        position: e.position as u32,
                        element: 0,
                        body,
                        slot,
                    });
                }
            }
            body_lower[body as usize] = lower.min(set_lower);
            stats.nodes_tested += tested + set_tested;
        }
        candidates.sort_unstable();
    }

    /// Runs the broad phase alone (body boxes, tree refits, traversal) and
    /// returns the number of candidate pairs — for profiling the two phases
    /// apart; [`CollisionWorld::update`] runs it and then the narrow phase.
    /// The reports are left empty.
    pub fn broad_phase(&mut self, kin: &Kinematics) -> usize {
        self.broad(kin);
        self.n_reports = 0;
        self.min_distance = None;
        self.candidates.len() + self.self_pairs.len()
    }

    /// The exact query of robot body `b` against `shape_b` at `pose_b`
    /// (margin `margin_b`), within `prediction` of the dilated surfaces.
    fn contact(
        &self,
        b: usize,
        shape_b: &dyn Shape,
        pose_b: &Pose,
        margin_b: f64,
        prediction: f64,
    ) -> Result<Option<Contact>> {
        self.contact_at(b, &self.body_poses[b], shape_b, pose_b, margin_b, prediction)
    }

    /// As [`CollisionWorld::contact`] with robot body `b` at `pose`.
    fn contact_at(
        &self,
        b: usize,
        pose: &Pose,
        shape_b: &dyn Shape,
        pose_b: &Pose,
        margin_b: f64,
        prediction: f64,
    ) -> Result<Option<Contact>> {
        let body = &self.bodies[b];
        // The other shape goes first: parry 0.31.1's support-map/half-space
        // dispatch passes the relative pose un-inverted when the half-space
        // is the second shape, so a half-space must be shape 1. Then
        // normal1 points from the other shape toward the robot body.
        parry3d_f64::query::contact(
            pose_b,
            shape_b,
            pose,
            body.shape.as_ref(),
            prediction + body.margin + margin_b,
        )
        .map_err(|_| Error::Collision {
            body: body.name.clone(),
            other: String::new(),
            reason: "parry has no distance query for this pair of shapes".into(),
        })
    }

    /// Signed distance, normal and witness points from a contact.
    fn exact(&self, b: usize, margin_b: f64, contact: Option<Contact>) -> Option<Exact> {
        let c = contact?;
        let margin_a = self.bodies[b].margin;
        // Dilations move the surfaces along the normal.
        let normal = from_vec(c.normal1);
        Some(Exact {
            distance: c.dist - margin_a - margin_b,
            normal,
            point_robot: from_vec(c.point2) - normal * margin_a,
            point_other: from_vec(c.point1) + normal * margin_b,
        })
    }

    /// Appends a report (reusing a buffer) with the rate row of the pair.
    #[allow(clippy::too_many_arguments)]
    fn push_report(
        &mut self,
        kin: &Kinematics,
        robot_body: usize,
        target: PairTarget,
        element: usize,
        exact: Option<Exact>,
        other_body: Option<usize>,
        v_o: Vector3<f64>,
    ) -> Result<()> {
        if self.n_reports == self.reports.len() {
            self.reports.push(blank_report(self.n_eta));
        }
        self.n_reports += 1;
        let rep = &mut self.reports[self.n_reports - 1];
        let parts = (&self.bodies[..], &mut self.jp_a, &mut self.jp_b);
        write_report(rep, kin, parts, (robot_body, target, element), exact, other_body, v_o)
    }

    /// Appends a feature (reusing a buffer): a manifold point of a pair
    /// with its own witness points and rate row, the pair's normal.
    #[allow(clippy::too_many_arguments)]
    fn push_feature(
        &mut self,
        kin: &Kinematics,
        robot_body: usize,
        target: PairTarget,
        element: usize,
        f: &FeaturePoint,
        normal: Vector3<f64>,
        other_body: Option<usize>,
        v_o: Vector3<f64>,
    ) -> Result<()> {
        if self.n_features == self.features.len() {
            self.features.push(blank_report(self.n_eta));
        }
        self.n_features += 1;
        let rep = &mut self.features[self.n_features - 1];
        let exact = Exact {
            distance: f.distance,
            normal,
            point_robot: from_vec(f.point_robot),
            point_other: from_vec(f.point_other),
        };
        let parts = (&self.bodies[..], &mut self.jp_a, &mut self.jp_b);
        write_report(
            rep,
            kin,
            parts,
            (robot_body, target, element),
            Some(exact),
            other_body,
            v_o,
        )
    }

    fn name_error(&self, e: Error, b: usize, other: String) -> Error {
        match e {
            Error::Collision { reason, .. } => Error::Collision {
                body: self.bodies[b].name.clone(),
                other,
                reason,
            },
            e => e,
        }
    }

    /// Recomputes the pairs at the kinematics' configuration and the
    /// obstacles' current poses: broad phase, then the exact distance of
    /// each candidate pair (see the module docs). Allocation-free once the
    /// world has held its largest number of reports.
    pub fn update(&mut self, kin: &Kinematics) -> Result<()> {
        self.broad(kin);
        self.n_reports = 0;
        if std::mem::take(&mut self.placeholders) {
            // The placeholders of a large world are not kept as buffers.
            let keep = RESERVED_REPORTS.max(self.candidates.len() + self.self_pairs.len());
            if self.reports.len() > keep {
                self.reports.truncate(keep);
                self.reports.shrink_to_fit();
            }
        }
        let reach = if self.cutoff < MAX_QUERY_DISTANCE {
            self.cutoff
        } else {
            f64::INFINITY
        };
        let mut min = f64::INFINITY;
        self.n_features = 0;
        // Taken out for the pass (an empty manifold allocates nothing) and
        // put back after it, with its point buffer.
        let mut manifold = std::mem::replace(&mut self.manifold, Manifold::new());
        for k in 0..self.self_pairs.len() {
            let (a, b) = self.self_pairs[k];
            let g = gap(&self.body_boxes[a], &self.body_boxes[b]);
            if g > reach && !self.exact_min {
                min = min.min(g);
                continue;
            }
            self.stats.exact_queries += 1;
            let other = &self.bodies[b];
            let contact = self
                .contact(
                    a,
                    other.shape.as_ref(),
                    &self.body_poses[b],
                    other.margin,
                    MAX_QUERY_DISTANCE,
                )
                .map_err(|e| self.name_error(e, a, self.bodies[b].name.clone()))?;
            let mut feats = [FeaturePoint::default(); MAX_FEATURES_PER_PAIR];
            let mut n_feats = 0;
            if let Some(c) = contact.as_ref()
                && c.dist - other.margin - self.bodies[a].margin < self.feature_reach
            {
                n_feats = features::manifold_points(
                    &self.body_poses[b],
                    other.shape.as_ref(),
                    other.margin,
                    &self.body_poses[a],
                    self.bodies[a].shape.as_ref(),
                    self.bodies[a].margin,
                    c,
                    self.feature_reach,
                    &mut manifold,
                    &mut feats,
                );
            }
            let exact = self.exact(a, self.bodies[b].margin, contact);
            let d = exact.as_ref().map_or(MAX_QUERY_DISTANCE, |x| x.distance);
            min = min.min(d);
            if d <= reach {
                let normal = exact.as_ref().map_or(Vector3::z(), |x| x.normal);
                self.push_report(kin, a, PairTarget::Body(b), 0, exact, Some(b), Vector3::zeros())?;
                for f in &feats[..n_feats] {
                    self.push_feature(kin, a, PairTarget::Body(b), 0, f, normal, Some(b), Vector3::zeros())?;
                }
            }
        }
        for k in 0..self.candidates.len() {
            let c = self.candidates[k];
            let (b, element) = (c.body as usize, c.element as usize);
            let e = self.slots[c.slot as usize]
                .as_ref()
                .expect("a candidate's slot holds an obstacle");
            // Bounding spheres more than the cutoff apart: the pair is beyond
            // it (the boxes of the tree query may overlap by their corners
            // only); the gap bounds its distance from below.
            if let Some((centre, radius)) = e.geometry.sphere(&e.obstacle.shape, &e.pose, element) {
                let (cb, rb) = self.body_spheres[b];
                let g = (centre - cb).length() - radius - rb;
                if g > reach {
                    self.body_lower[b] = self.body_lower[b].min(g);
                    continue;
                }
            }
            self.stats.exact_queries += 1;
            let mut feats = [FeaturePoint::default(); MAX_FEATURES_PER_PAIR];
            let (contact, margin_b, n_feats) =
                e.geometry
                    .with_element(&e.obstacle.shape, &e.pose, element, |shape, pose, margin| {
                        let contact = self.contact(b, shape, pose, margin, MAX_QUERY_DISTANCE);
                        let body = &self.bodies[b];
                        let mut n = 0;
                        if let Ok(Some(c)) = contact.as_ref()
                            && c.dist - margin - body.margin < self.feature_reach
                        {
                            n = features::manifold_points(
                                pose,
                                shape,
                                margin,
                                &self.body_poses[b],
                                body.shape.as_ref(),
                                body.margin,
                                c,
                                self.feature_reach,
                                &mut manifold,
                                &mut feats,
                            );
                        }
                        (contact, margin, n)
                    });
            let contact = contact.map_err(|err| self.name_error(err, b, e.obstacle.name.clone()))?;
            let v_o = e.obstacle.velocity;
            let exact = self.exact(b, margin_b, contact);
            let d = exact.as_ref().map_or(MAX_QUERY_DISTANCE, |x| x.distance);
            self.body_best[b] = self.body_best[b].min(d);
            if d <= reach {
                let normal = exact.as_ref().map_or(Vector3::z(), |x| x.normal);
                let target = PairTarget::Obstacle(c.position as usize);
                self.push_report(kin, b, target, element, exact, None, v_o)?;
                for f in &feats[..n_feats] {
                    self.push_feature(kin, b, target, element, f, normal, None, v_o)?;
                }
            }
        }
        self.manifold = manifold;
        for b in 0..self.bodies.len() {
            if self.exact_min && self.body_lower[b] < self.body_best[b] {
                if let Some(d) = self.nearest(b, self.body_best[b]) {
                    self.body_best[b] = d;
                }
                self.body_lower[b] = f64::INFINITY;
            }
            min = min.min(self.body_best[b]).min(self.body_lower[b]);
        }
        self.stats.reports = self.n_reports;
        self.min_distance = (self.n_pairs() > 0).then_some(min);
        Ok(())
    }

    /// The exact distance from body `b` to the nearest obstacle element of
    /// the tree, if below `best` (best-first search: a subtree is skipped
    /// when its box is farther than the best distance found).
    fn nearest(&self, b: usize, best: f64) -> Option<f64> {
        let tight = self.body_boxes[b];
        // A box gap bounds separated distances only: nodes whose box
        // overlaps the body's are always searched (a penetration there may
        // be deeper than the best found).
        let bound = |t: &Aabb, node: &Aabb| {
            let g = gap(t, node);
            if g > 0.0 { g } else { f64::NEG_INFINITY }
        };
        let distance = |e: &Entry, element: usize, best: f64| -> Option<f64> {
            let prediction = if best.is_finite() {
                best.max(0.0)
            } else {
                MAX_QUERY_DISTANCE
            };
            let (contact, margin) =
                e.geometry
                    .with_element(&e.obstacle.shape, &e.pose, element, |shape, pose, margin| {
                        (self.contact(b, shape, pose, margin, prediction), margin)
                    });
            // The same pairs were queried by the candidate pass: a pair
            // parry has no query for has already failed the update there.
            let x = self.exact(b, margin, contact.ok().flatten())?;
            (x.distance < best).then_some(x.distance)
        };
        self.tree
            .nearest(
                best,
                |node| bound(&tight, node),
                |slot, best| {
                    let e = self.slots[slot as usize].as_ref()?;
                    match &e.elements {
                        None => distance(e, 0, best),
                        Some(t) => {
                            let local = tight.transform_by(&e.pose.inverse());
                            t.nearest(
                                best,
                                |node| bound(&local, node),
                                |i, best| distance(e, i as usize, best),
                            )
                            .map(|(_, d)| d)
                        }
                    }
                },
            )
            .map(|(_, d)| d)
    }

    /// Sets the cutoff (m, ≥ 0; `inf` = every pair, the default): the
    /// broad phase looks for pairs within it, the reports hold the pairs at
    /// most this far apart (see the module docs).
    pub fn set_cutoff(&mut self, cutoff: f64) -> Result<()> {
        if cutoff.is_nan() || cutoff < 0.0 {
            return Err(Error::param("collision cutoff", format!("must be ≥ 0, got {cutoff}")));
        }
        self.cutoff = cutoff;
        Ok(())
    }

    /// The cutoff (m).
    pub fn cutoff(&self) -> f64 {
        self.cutoff
    }

    /// With `true`, each update also finds the exact minimum distance of
    /// every body whose pruned pairs might be nearer than its candidates
    /// (a best-first search of the tree, O(log n) per body for a spread
    /// world), so that [`CollisionWorld::min_distance`] is exact at any
    /// distance; the reports are unchanged. Off by default (a control cycle
    /// needs distances below the cutoff only).
    pub fn set_exact_min_distance(&mut self, exact: bool) {
        self.exact_min = exact;
    }
}

/// A shape's bounding sphere in its frame, dilated by `margin`.
fn local_sphere(shape: &SharedShape, margin: f64) -> (PVec, f64) {
    let b = shape.compute_local_bounding_sphere();
    (b.center(), b.radius() + margin)
}

/// The indices `0..n` of the `out.len() = k` smallest `distance(i)`,
/// written to the front of `out` (returns how many): all of them in order
/// when n ≤ k, else the k smallest, nearest first, ties in index order.
fn closest(n: usize, distance: impl Fn(usize) -> f64, out: &mut [usize]) -> usize {
    let k = out.len();
    if k == 0 {
        return 0;
    }
    if n <= k {
        for (i, slot) in out.iter_mut().enumerate().take(n) {
            *slot = i;
        }
        return n;
    }
    let mut filled = 0;
    for i in 0..n {
        let d = distance(i);
        if filled == k && d.partial_cmp(&distance(out[k - 1])) != Some(std::cmp::Ordering::Less) {
            continue;
        }
        let mut j = filled.min(k - 1);
        while j > 0 && d < distance(out[j - 1]) {
            out[j] = out[j - 1];
            j -= 1;
        }
        out[j] = i;
        filled = (filled + 1).min(k);
    }
    filled
}

/// Writes a pair's report: its key, the exact query's distance, witnesses
/// and normal, and the rate row `nᵀ(J̄_pt,robot − J̄_pt,other)` with the
/// offset `−nᵀ v_o` (a zero row beyond [`MAX_QUERY_DISTANCE`]).
fn write_report(
    rep: &mut DistanceReport,
    kin: &Kinematics,
    (bodies, jp_a, jp_b): (&[RobotShape], &mut Matrix3xX<f64>, &mut Matrix3xX<f64>),
    (robot_body, target, element): (usize, PairTarget, usize),
    exact: Option<Exact>,
    other_body: Option<usize>,
    v_o: Vector3<f64>,
) -> Result<()> {
    let n_eta = jp_a.ncols();
    if rep.row.len() != n_eta {
        rep.row.resize(n_eta, 0.0);
    }
    rep.robot_body = robot_body;
    rep.target = target;
    rep.element = element;
    let Some(x) = exact else {
        // Beyond MAX_QUERY_DISTANCE (only reported with an infinite cutoff).
        rep.distance = MAX_QUERY_DISTANCE;
        rep.point_robot = Vector3::zeros();
        rep.point_other = Vector3::zeros();
        rep.normal = Vector3::z();
        rep.row.iter_mut().for_each(|v| *v = 0.0);
        rep.offset = 0.0;
        return Ok(());
    };
    let n = x.normal;
    rep.distance = x.distance;
    rep.normal = n;
    rep.point_robot = x.point_robot;
    rep.point_other = x.point_other;
    rep.offset = -n.dot(&v_o);
    kin.point_jacobian_into(bodies[robot_body].body, &x.point_robot, jp_a)?;
    for (j, r) in rep.row.iter_mut().enumerate() {
        *r = n.dot(&jp_a.column(j).into_owned());
    }
    if let Some(bb) = other_body {
        kin.point_jacobian_into(bodies[bb].body, &x.point_other, jp_b)?;
        for (j, r) in rep.row.iter_mut().enumerate() {
            *r -= n.dot(&jp_b.column(j).into_owned());
        }
    }
    Ok(())
}

/// A report buffer before its first use.
fn blank_report(n_eta: usize) -> DistanceReport {
    DistanceReport {
        robot_body: 0,
        target: PairTarget::Body(0),
        element: 0,
        distance: MAX_QUERY_DISTANCE,
        point_robot: Vector3::zeros(),
        point_other: Vector3::zeros(),
        normal: Vector3::z(),
        row: vec![0.0; n_eta],
        offset: 0.0,
    }
}

/// The error of a bulk replacement aimed at an obstacle of another kind.
fn not_a(o: &Obstacle, kind: &str) -> Error {
    Error::param(format!("obstacle '{}'.shape", o.name), format!("is not {kind}"))
}
