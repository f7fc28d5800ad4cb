//! What a controller is built from and asked each cycle: targets, EE tasks,
//! criteria, obstacles, heading laws, and the tasks and limits of the QP's
//! contract.

use std::sync::{Arc, Mutex, PoisonError};

use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{arr1, arr2, floats, homogeneous, measure, pose, rotation, rows, task_rows, vec3, vector};
use crate::errors::{core, invalid, invalid_type};
use crate::robot::Robot;
use tandem::collision::ObstacleShape;
use tandem::control::contract::{CycleContext, QpLimit, QpTask};
use tandem::control::{HeadingLaw, tasks};

/// What the end effector is asked to do in one cycle (world frame; m,
/// rad, s): the position p* and orientation R* with their feed-forward
/// velocity ṗ*, angular velocity ω* and acceleration p̈* (read only by the
/// decomposition's heading laws).
///
/// The task rows decide what is used: a position task reads p* and ṗ*, a
/// planar task (x*, y*), the yaw of R* and ω*_z, a pose task all of them.
/// ``controller.step(q, target)`` also takes a bare position (shape (3,))
/// for a target at rest with the identity orientation.
///
/// Each field is a property holding a new array on every read; assign a
/// new value to change it (``target.position = p``), e.g. to reuse one
/// target object in a loop.
#[pyclass(module = "tandem")]
#[derive(Clone)]
pub struct Target {
    pub inner: tandem::target::Target,
}

#[pymethods]
impl Target {
    /// A target at ``position`` (shape (3,)); the others default to zero
    /// velocities and the identity orientation (``rotation``: shape (3, 3)).
    #[new]
    #[pyo3(signature = (position, velocity = None, rotation = None, angular_velocity = None, acceleration = None))]
    fn new(
        position: &Bound<'_, PyAny>,
        velocity: Option<&Bound<'_, PyAny>>,
        rotation: Option<&Bound<'_, PyAny>>,
        angular_velocity: Option<&Bound<'_, PyAny>>,
        acceleration: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let mut t = tandem::target::Target::at(vec3(position, "position")?);
        if let Some(v) = velocity {
            t.velocity = vec3(v, "velocity")?;
        }
        if let Some(r) = rotation {
            t.rotation = crate::convert::rotation(r, "rotation")?;
        }
        if let Some(w) = angular_velocity {
            t.angular_velocity = vec3(w, "angular_velocity")?;
        }
        if let Some(a) = acceleration {
            t.acceleration = vec3(a, "acceleration")?;
        }
        Ok(Target { inner: t })
    }

    /// A position at rest, identity orientation.
    #[staticmethod]
    fn at(position: &Bound<'_, PyAny>) -> PyResult<Self> {
        Ok(Target {
            inner: tandem::target::Target::at(vec3(position, "position")?),
        })
    }

    /// A pose at rest: position (3,) and rotation (3, 3).
    #[staticmethod]
    fn pose(position: &Bound<'_, PyAny>, rotation: &Bound<'_, PyAny>) -> PyResult<Self> {
        Ok(Target {
            inner: tandem::target::Target::pose(vec3(position, "position")?, self::rotation(rotation, "rotation")?),
        })
    }

    /// A copy with the feed-forward velocity ṗ* (m/s).
    fn with_velocity(&self, velocity: &Bound<'_, PyAny>) -> PyResult<Self> {
        Ok(Target {
            inner: self.inner.with_velocity(vec3(velocity, "velocity")?),
        })
    }

    /// A copy with the feed-forward angular velocity ω* (rad/s).
    fn with_angular_velocity(&self, angular_velocity: &Bound<'_, PyAny>) -> PyResult<Self> {
        Ok(Target {
            inner: self
                .inner
                .with_angular_velocity(vec3(angular_velocity, "angular_velocity")?),
        })
    }

    /// A copy with the feed-forward acceleration p̈* (m/s²).
    fn with_acceleration(&self, acceleration: &Bound<'_, PyAny>) -> PyResult<Self> {
        Ok(Target {
            inner: self.inner.with_acceleration(vec3(acceleration, "acceleration")?),
        })
    }

    /// p*, world frame, m: shape (3,).
    #[getter]
    fn get_position<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arr1(py, self.inner.position.as_slice())
    }

    #[setter]
    fn set_position(&mut self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        self.inner.position = vec3(v, "position")?;
        Ok(())
    }

    /// ṗ*, world frame, m/s: shape (3,).
    #[getter]
    fn get_velocity<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arr1(py, self.inner.velocity.as_slice())
    }

    #[setter]
    fn set_velocity(&mut self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        self.inner.velocity = vec3(v, "velocity")?;
        Ok(())
    }

    /// R*, world frame: shape (3, 3).
    #[getter]
    fn get_rotation<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        arr2(py, &self.inner.rotation)
    }

    #[setter]
    fn set_rotation(&mut self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        self.inner.rotation = rotation(v, "rotation")?;
        Ok(())
    }

    /// ω*, world frame, rad/s: shape (3,).
    #[getter]
    fn get_angular_velocity<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arr1(py, self.inner.angular_velocity.as_slice())
    }

    #[setter]
    fn set_angular_velocity(&mut self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        self.inner.angular_velocity = vec3(v, "angular_velocity")?;
        Ok(())
    }

    /// p̈*, world frame, m/s²: shape (3,).
    #[getter]
    fn get_acceleration<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arr1(py, self.inner.acceleration.as_slice())
    }

    #[setter]
    fn set_acceleration(&mut self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        self.inner.acceleration = vec3(v, "acceleration")?;
        Ok(())
    }

    fn __repr__(&self) -> String {
        let p = self.inner.position;
        let v = self.inner.velocity;
        format!(
            "Target(position=[{}, {}, {}], velocity=[{}, {}, {}])",
            p.x, p.y, p.z, v.x, v.y, v.z
        )
    }
}

/// The target of a cycle: a `Target`, or a position (shape (3,)) at rest.
pub fn target_arg(obj: &Bound<'_, PyAny>) -> PyResult<tandem::target::Target> {
    if let Ok(t) = obj.cast::<Target>() {
        return Ok(t.borrow().inner);
    }
    Ok(tandem::target::Target::at(vec3(obj, "target")?))
}

/// An EE tracking task: its rows (``"position"``, ``"pose"``,
/// ``"planar"``, ``"planar_position"``), the gain W of the position rows
/// (1/s: one value, or one per position row) and the gain k_o of the
/// orientation (or planar angle) rows (default: the first position gain).
/// A realised task gives ``ė = −W e``.
#[pyclass(frozen, module = "tandem")]
#[derive(Clone)]
pub struct Task {
    pub inner: tandem::task::Task,
}

#[pymethods]
impl Task {
    #[new]
    #[pyo3(signature = (rows = "position", gain = None, orientation_gain = None))]
    fn new(rows: &str, gain: Option<&Bound<'_, PyAny>>, orientation_gain: Option<f64>) -> PyResult<Self> {
        let r = task_rows(rows, "rows")?;
        let gains: Vec<f64> = match gain {
            None => vec![1.0],
            Some(g) => match g.extract::<f64>() {
                Ok(v) => vec![v],
                Err(_) => floats(g, "gain", true)?.to_vec(),
            },
        };
        let ko = orientation_gain.unwrap_or(gains.first().copied().unwrap_or(1.0));
        core("Task", || tandem::task::Task::new(r, &gains, ko)).map(|inner| Task { inner })
    }

    /// The rows' name.
    #[getter]
    fn rows(&self) -> &'static str {
        self.inner.rows().name()
    }

    /// The task dimension m (number of rows).
    #[getter]
    fn dim(&self) -> usize {
        self.inner.dim()
    }

    /// The smallest and largest position gains, 1/s.
    #[getter]
    fn gain_range(&self) -> (f64, f64) {
        (self.inner.min_gain(), self.inner.max_gain())
    }

    /// The orientation gain k_o, 1/s.
    #[getter]
    fn orientation_gain(&self) -> f64 {
        self.inner.orientation_gain()
    }

    fn __repr__(&self) -> String {
        format!(
            "Task('{}', gain in [{}, {}], orientation_gain={})",
            self.inner.rows().name(),
            self.inner.min_gain(),
            self.inner.max_gain(),
            self.inner.orientation_gain()
        )
    }
}

/// A criterion P of the pseudo-inverse law's null space (and the QP's
/// linear cost term c = ∇_η P), weighted by ``gain``: joint centring,
/// manipulability or an obstacle potential. Build one with
/// ``Criterion.joint_centering``, ``Criterion.manipulability`` or
/// ``Criterion.obstacle``.
#[pyclass(frozen, module = "tandem")]
#[derive(Clone)]
pub struct Criterion {
    pub inner: tandem::criteria::Criterion,
}

#[pymethods]
impl Criterion {
    /// Liégeois joint centring towards the arm posture ``target`` (shape
    /// (n_a,)), normalised by ``range`` (> 0, shape (n_a,)).
    #[staticmethod]
    fn joint_centering(gain: f64, target: &Bound<'_, PyAny>, range: &Bound<'_, PyAny>) -> PyResult<Self> {
        Ok(Criterion {
            inner: tandem::criteria::Criterion {
                gain,
                kind: tandem::criteria::CriterionKind::JointCentering {
                    target: floats(target, "target", true)?.to_vec(),
                    range: floats(range, "range", true)?.to_vec(),
                },
            },
        })
    }

    /// Maximise a manipulability ``measure`` (``"whole"``, ``"arm"``,
    /// ``"product"``) on task ``rows``.
    #[staticmethod]
    #[pyo3(signature = (gain, measure = "whole", rows = "position"))]
    fn manipulability(gain: f64, measure: &str, rows: &str) -> PyResult<Self> {
        Ok(Criterion {
            inner: tandem::criteria::Criterion {
                gain,
                kind: tandem::criteria::CriterionKind::Manipulability {
                    measure: self::measure(measure, "measure")?,
                    rows: task_rows(rows, "rows")?,
                },
            },
        })
    }

    /// A repulsive potential from the obstacles closer than
    /// ``influence_distance`` (m).
    #[staticmethod]
    fn obstacle(gain: f64, influence_distance: f64) -> Self {
        Criterion {
            inner: tandem::criteria::Criterion {
                gain,
                kind: tandem::criteria::CriterionKind::ObstaclePotential { influence_distance },
            },
        }
    }

    fn __repr__(&self) -> String {
        format!("Criterion({:?}, gain={})", self.inner.kind, self.inner.gain)
    }
}

/// An obstacle: a shape in its own frame, a pose in the world and a linear
/// velocity (m/s, used in the damper rows' rate offset). A cylinder or
/// capsule has its axis along its frame's z; a half-space ``{x : nᵀx ≤ 0}``
/// is the solid side of the plane through its frame's origin.
///
/// Build one with ``Obstacle.ball``, ``cuboid``, ``capsule``, ``cylinder``,
/// ``convex`` or ``half_space``; every constructor takes ``position`` (3,),
/// ``rotation`` (3, 3) or ``rpy`` (3,), ``velocity`` (3,) and ``name``.
/// Add it to a controller with ``controller.world.add(obstacle)``, which
/// returns a handle to move it.
#[pyclass(frozen, module = "tandem")]
#[derive(Clone)]
pub struct Obstacle {
    pub inner: tandem::collision::Obstacle,
}

fn obstacle(
    name: &str,
    shape: ObstacleShape,
    position: Option<&Bound<'_, PyAny>>,
    rotation: Option<&Bound<'_, PyAny>>,
    rpy: Option<&Bound<'_, PyAny>>,
    velocity: Option<&Bound<'_, PyAny>>,
) -> PyResult<Obstacle> {
    let pose = pose(position, rotation, rpy, "")?;
    let mut o = tandem::collision::Obstacle::new(name, shape, pose);
    if let Some(v) = velocity {
        o.velocity = vec3(v, "velocity")?;
    }
    core("Obstacle", || o.validate())?;
    Ok(Obstacle { inner: o })
}

#[pymethods]
impl Obstacle {
    /// A sphere of ``radius`` (m).
    #[staticmethod]
    #[pyo3(signature = (radius, position = None, *, rotation = None, rpy = None, velocity = None, name = "ball"))]
    fn ball(
        radius: f64,
        position: Option<&Bound<'_, PyAny>>,
        rotation: Option<&Bound<'_, PyAny>>,
        rpy: Option<&Bound<'_, PyAny>>,
        velocity: Option<&Bound<'_, PyAny>>,
        name: &str,
    ) -> PyResult<Self> {
        obstacle(name, ObstacleShape::Ball { radius }, position, rotation, rpy, velocity)
    }

    /// A box of ``half_extents`` (m, shape (3,)) along its frame's axes.
    #[staticmethod]
    #[pyo3(signature = (half_extents, position = None, *, rotation = None, rpy = None, velocity = None, name = "cuboid"))]
    fn cuboid(
        half_extents: &Bound<'_, PyAny>,
        position: Option<&Bound<'_, PyAny>>,
        rotation: Option<&Bound<'_, PyAny>>,
        rpy: Option<&Bound<'_, PyAny>>,
        velocity: Option<&Bound<'_, PyAny>>,
        name: &str,
    ) -> PyResult<Self> {
        let h = vec3(half_extents, "half_extents")?;
        obstacle(
            name,
            ObstacleShape::Cuboid {
                half_extents: [h.x, h.y, h.z],
            },
            position,
            rotation,
            rpy,
            velocity,
        )
    }

    /// A capsule along z: a segment of half length ``half_height`` dilated
    /// by ``radius`` (m).
    #[staticmethod]
    #[pyo3(signature = (half_height, radius, position = None, *, rotation = None, rpy = None, velocity = None, name = "capsule"))]
    #[allow(clippy::too_many_arguments)]
    fn capsule(
        half_height: f64,
        radius: f64,
        position: Option<&Bound<'_, PyAny>>,
        rotation: Option<&Bound<'_, PyAny>>,
        rpy: Option<&Bound<'_, PyAny>>,
        velocity: Option<&Bound<'_, PyAny>>,
        name: &str,
    ) -> PyResult<Self> {
        obstacle(
            name,
            ObstacleShape::Capsule { half_height, radius },
            position,
            rotation,
            rpy,
            velocity,
        )
    }

    /// A cylinder along z of ``half_height`` and ``radius`` (m).
    #[staticmethod]
    #[pyo3(signature = (half_height, radius, position = None, *, rotation = None, rpy = None, velocity = None, name = "cylinder"))]
    #[allow(clippy::too_many_arguments)]
    fn cylinder(
        half_height: f64,
        radius: f64,
        position: Option<&Bound<'_, PyAny>>,
        rotation: Option<&Bound<'_, PyAny>>,
        rpy: Option<&Bound<'_, PyAny>>,
        velocity: Option<&Bound<'_, PyAny>>,
        name: &str,
    ) -> PyResult<Self> {
        obstacle(
            name,
            ObstacleShape::Cylinder { half_height, radius },
            position,
            rotation,
            rpy,
            velocity,
        )
    }

    /// The convex hull of ``points`` (shape (k, 3), k ≥ 4, not coplanar),
    /// in the obstacle's frame.
    #[staticmethod]
    #[pyo3(signature = (points, position = None, *, rotation = None, rpy = None, velocity = None, name = "convex"))]
    fn convex(
        points: &Bound<'_, PyAny>,
        position: Option<&Bound<'_, PyAny>>,
        rotation: Option<&Bound<'_, PyAny>>,
        rpy: Option<&Bound<'_, PyAny>>,
        velocity: Option<&Bound<'_, PyAny>>,
        name: &str,
    ) -> PyResult<Self> {
        let pts = rows(points, "points", 3)?
            .into_iter()
            .map(|p| [p[0], p[1], p[2]])
            .collect();
        obstacle(
            name,
            ObstacleShape::ConvexPolyhedron { points: pts },
            position,
            rotation,
            rpy,
            velocity,
        )
    }

    /// The half-space ``{x : nᵀx ≤ 0}`` of outward ``normal`` (shape (3,),
    /// need not be unit) in the obstacle's frame.
    #[staticmethod]
    #[pyo3(signature = (normal, position = None, *, rotation = None, rpy = None, velocity = None, name = "half_space"))]
    fn half_space(
        normal: &Bound<'_, PyAny>,
        position: Option<&Bound<'_, PyAny>>,
        rotation: Option<&Bound<'_, PyAny>>,
        rpy: Option<&Bound<'_, PyAny>>,
        velocity: Option<&Bound<'_, PyAny>>,
        name: &str,
    ) -> PyResult<Self> {
        let n = vec3(normal, "normal")?;
        obstacle(
            name,
            ObstacleShape::HalfSpace {
                normal: [n.x, n.y, n.z],
            },
            position,
            rotation,
            rpy,
            velocity,
        )
    }

    /// The name.
    #[getter]
    fn name(&self) -> &str {
        &self.inner.name
    }

    /// The shape's kind and sizes, e.g. ``{"shape": "ball", "radius": 0.1}``.
    #[getter]
    fn shape<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        shape_dict(py, &self.inner.shape)
    }

    /// The pose (4 × 4, world frame).
    #[getter]
    fn pose<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        homogeneous(py, &self.inner.pose)
    }

    /// The position of the frame's origin, m: shape (3,).
    #[getter]
    fn position<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arr1(py, self.inner.pose.translation.vector.as_slice())
    }

    /// The linear velocity, m/s: shape (3,).
    #[getter]
    fn velocity<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arr1(py, self.inner.velocity.as_slice())
    }

    fn __repr__(&self) -> String {
        let p = self.inner.pose.translation.vector;
        format!(
            "Obstacle('{}', {:?}, position=[{}, {}, {}])",
            self.inner.name, self.inner.shape, p.x, p.y, p.z
        )
    }
}

pub fn shape_dict<'py>(py: Python<'py>, shape: &ObstacleShape) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    match shape {
        ObstacleShape::Ball { radius } => {
            d.set_item("shape", "ball")?;
            d.set_item("radius", radius)?;
        }
        ObstacleShape::Cuboid { half_extents } => {
            d.set_item("shape", "cuboid")?;
            d.set_item("half_extents", half_extents.to_vec())?;
        }
        ObstacleShape::Capsule { half_height, radius } => {
            d.set_item("shape", "capsule")?;
            d.set_item("half_height", half_height)?;
            d.set_item("radius", radius)?;
        }
        ObstacleShape::Cylinder { half_height, radius } => {
            d.set_item("shape", "cylinder")?;
            d.set_item("half_height", half_height)?;
            d.set_item("radius", radius)?;
        }
        ObstacleShape::ConvexPolyhedron { points } => {
            d.set_item("shape", "convex")?;
            d.set_item("points", points.iter().map(|p| p.to_vec()).collect::<Vec<_>>())?;
        }
        ObstacleShape::HalfSpace { normal } => {
            d.set_item("shape", "half_space")?;
            d.set_item("normal", normal.to_vec())?;
        }
        ObstacleShape::Spheres { radius, centres } => {
            d.set_item("shape", "spheres")?;
            d.set_item("radius", radius)?;
            d.set_item("centres", centres.iter().map(|p| p.to_vec()).collect::<Vec<_>>())?;
        }
        ObstacleShape::Boxes { half_extents, centres } => {
            d.set_item("shape", "boxes")?;
            d.set_item("half_extents", half_extents.to_vec())?;
            d.set_item("centres", centres.iter().map(|p| p.to_vec()).collect::<Vec<_>>())?;
        }
        ObstacleShape::TriangleMesh { vertices, triangles } => {
            d.set_item("shape", "mesh")?;
            d.set_item("vertices", vertices.iter().map(|p| p.to_vec()).collect::<Vec<_>>())?;
            d.set_item("triangles", triangles.iter().map(|t| t.to_vec()).collect::<Vec<_>>())?;
        }
        ObstacleShape::ConvexHulls { hulls } => {
            d.set_item("shape", "convex_hulls")?;
            d.set_item(
                "hulls",
                hulls
                    .iter()
                    .map(|h| h.iter().map(|p| p.to_vec()).collect::<Vec<_>>())
                    .collect::<Vec<_>>(),
            )?;
        }
    }
    Ok(d)
}

/// The heading law of the decomposition's platform reference:
/// ``Heading.tangent()`` (along the EE target's velocity),
/// ``Heading.constant(angle)`` (rad) or ``Heading.facing(point,
/// min_distance=0.1)`` (towards a point of the plane; a safe stop while the
/// EE target is closer than ``min_distance`` to it). Where a heading is
/// expected, the string ``"tangent"`` and a number (a constant angle) are
/// accepted too.
#[pyclass(frozen, module = "tandem")]
#[derive(Clone)]
pub struct Heading {
    pub inner: HeadingLaw,
}

#[pymethods]
impl Heading {
    /// Along the EE target's velocity.
    #[staticmethod]
    fn tangent() -> Self {
        Heading {
            inner: HeadingLaw::Tangent,
        }
    }

    /// A constant heading (rad).
    #[staticmethod]
    fn constant(angle: f64) -> PyResult<Self> {
        if !angle.is_finite() {
            return Err(invalid("angle", format!("must be finite, got {angle}")));
        }
        Ok(Heading {
            inner: HeadingLaw::Constant(angle),
        })
    }

    /// Towards ``point`` (x, y), m.
    #[staticmethod]
    #[pyo3(signature = (point, min_distance = HeadingLaw::FACING_MIN_DISTANCE))]
    fn facing(point: &Bound<'_, PyAny>, min_distance: f64) -> PyResult<Self> {
        let p = vector(point, "point", 2)?;
        if !(min_distance.is_finite() && min_distance > 0.0) {
            return Err(invalid("min_distance", format!("must be positive, got {min_distance}")));
        }
        Ok(Heading {
            inner: HeadingLaw::Facing {
                point: [p[0], p[1]],
                min_distance,
            },
        })
    }

    fn __repr__(&self) -> String {
        format!("Heading({:?})", self.inner)
    }
}

/// A heading argument: a `Heading`, `"tangent"` or a constant angle.
pub fn heading_arg(obj: &Bound<'_, PyAny>) -> PyResult<HeadingLaw> {
    if let Ok(h) = obj.cast::<Heading>() {
        return Ok(h.get().inner);
    }
    if let Ok(s) = obj.extract::<String>() {
        return match s.as_str() {
            "tangent" => Ok(HeadingLaw::Tangent),
            other => Err(invalid(
                "heading",
                format!("unknown heading '{other}'; use \"tangent\", an angle, Heading.constant or Heading.facing"),
            )),
        };
    }
    if let Ok(a) = obj.extract::<f64>() {
        return Heading::constant(a).map(|h| h.inner);
    }
    Err(invalid_type("heading", "expected a Heading, \"tangent\" or an angle"))
}

fn platform_rows(name: &str) -> PyResult<tasks::PlatformRows> {
    match name {
        "pose" => Ok(tasks::PlatformRows::Pose),
        "position" => Ok(tasks::PlatformRows::Position),
        "heading" => Ok(tasks::PlatformRows::Heading),
        other => Err(invalid(
            "rows",
            format!("unknown platform rows '{other}'; expected one of pose, position, heading"),
        )),
    }
}

/// A task of the contract shared between its Python object and the
/// controllers it was added to: changing its target from Python (e.g.
/// `PlatformPoseTask.set_target`) is seen by the next cycle.
#[derive(Debug)]
pub struct SharedTask<T: QpTask> {
    name: String,
    dim: usize,
    gain: f64,
    weight: f64,
    inner: Arc<Mutex<T>>,
}

impl<T: QpTask> SharedTask<T> {
    pub fn new(inner: &Arc<Mutex<T>>) -> Self {
        let t = inner.lock().unwrap_or_else(PoisonError::into_inner);
        SharedTask {
            name: t.name().to_string(),
            dim: t.dim(),
            gain: t.gain(),
            weight: t.weight(),
            inner: inner.clone(),
        }
    }
}

impl<T: QpTask> QpTask for SharedTask<T> {
    fn name(&self) -> &str {
        &self.name
    }

    fn dim(&self) -> usize {
        self.dim
    }

    fn gain(&self) -> f64 {
        self.gain
    }

    fn weight(&self) -> f64 {
        self.weight
    }

    fn evaluate(&mut self, ctx: &CycleContext, e: &mut [f64], j: &mut [f64], v: &mut [f64]) -> tandem::Result<()> {
        self.inner
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .evaluate(ctx, e, j, v)
    }
}

fn locked<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

macro_rules! task_class {
    ($ty:ident { $($extra:tt)* }) => {
        #[pymethods]
        impl $ty {
            $($extra)*

            /// The task's name (used in diagnostics).
            #[getter]
            fn name(&self) -> String {
                locked(&self.inner).name().to_string()
            }

            /// Its dimension d.
            #[getter]
            fn dim(&self) -> usize {
                locked(&self.inner).dim()
            }

            /// Its gain K (1/s).
            #[getter]
            fn gain(&self) -> f64 {
                locked(&self.inner).gain()
            }

            /// Its weight w in the cost.
            #[getter]
            fn weight(&self) -> f64 {
                locked(&self.inner).weight()
            }

            fn __repr__(&self) -> String {
                let t = locked(&self.inner);
                format!(
                    "{}(dim={}, gain={}, weight={})",
                    stringify!($ty),
                    t.dim(),
                    t.gain(),
                    t.weight()
                )
            }
        }
    };
}

/// A QP task on the platform pose (or its position, or its heading) in the
/// world frame: ``e = (x*, y*, θ*) − (x, y, θ)`` (θ wrapped), feed-forward
/// ``(ẋ*, ẏ*, θ̇*)``, J = the platform rows of S(q). ``rows``:
/// ``"pose"``, ``"position"`` or ``"heading"``. Change the target between
/// cycles with ``set_target`` (or the ``pose`` property): the controllers
/// it was added to see it at their next cycle.
#[pyclass(frozen, module = "tandem")]
pub struct PlatformPoseTask {
    pub inner: Arc<Mutex<tasks::PlatformPoseTask>>,
}

task_class!(PlatformPoseTask {
    #[new]
    #[pyo3(signature = (robot, pose, gain, weight, rows = "pose"))]
    fn new(robot: &Bound<'_, Robot>, pose: &Bound<'_, PyAny>, gain: f64, weight: f64, rows: &str) -> PyResult<Self> {
        let r = platform_rows(rows)?;
        let p = vec3(pose, "pose")?;
        let t = core("PlatformPoseTask", || {
            tasks::PlatformPoseTask::new(&robot.get().inner, r, p, gain, weight)
        })?;
        Ok(PlatformPoseTask {
            inner: Arc::new(Mutex::new(t)),
        })
    }

    /// Sets the target pose (x*, y*, θ*) and its rate (default zero).
    #[pyo3(signature = (pose, rate = None))]
    fn set_target(&self, pose: &Bound<'_, PyAny>, rate: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        let p = vec3(pose, "pose")?;
        let r = match rate {
            Some(r) => vec3(r, "rate")?,
            None => nalgebra::Vector3::zeros(),
        };
        locked(&self.inner).set_target(p, r);
        Ok(())
    }

    /// The target pose (x*, y*, θ*): m, m, rad.
    #[getter]
    fn get_pose<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arr1(py, locked(&self.inner).pose.as_slice())
    }

    #[setter]
    fn set_pose(&self, pose: &Bound<'_, PyAny>) -> PyResult<()> {
        locked(&self.inner).pose = vec3(pose, "pose")?;
        Ok(())
    }

    /// The feed-forward rate (ẋ*, ẏ*, θ̇*).
    #[getter]
    fn get_rate<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arr1(py, locked(&self.inner).rate.as_slice())
    }

    #[setter]
    fn set_rate(&self, rate: &Bound<'_, PyAny>) -> PyResult<()> {
        locked(&self.inner).rate = vec3(rate, "rate")?;
        Ok(())
    }
});

/// A QP task on the arm posture: ``e = q_a* − q_a``, J selects the arm
/// joints' columns of u. The ``posture`` property can be changed between
/// cycles.
#[pyclass(frozen, module = "tandem")]
pub struct PostureTask {
    pub inner: Arc<Mutex<tasks::PostureTask>>,
    n: usize,
}

task_class!(PostureTask {
    #[new]
    fn new(robot: &Bound<'_, Robot>, posture: &Bound<'_, PyAny>, gain: f64, weight: f64) -> PyResult<Self> {
        let r = &robot.get().inner;
        let n = r.arm().dof();
        let p = vector(posture, "posture", n)?.to_vec();
        let t = core("PostureTask", || tasks::PostureTask::new(r, p, gain, weight))?;
        Ok(PostureTask {
            inner: Arc::new(Mutex::new(t)),
            n,
        })
    }

    /// The target posture q_a*: shape (n_a,).
    #[getter]
    fn get_posture<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arr1(py, &locked(&self.inner).posture)
    }

    #[setter]
    fn set_posture(&self, posture: &Bound<'_, PyAny>) -> PyResult<()> {
        let p = vector(posture, "posture", self.n)?.to_vec();
        locked(&self.inner).posture = p;
        Ok(())
    }
});

/// The decomposition's platform reference as a QP task: each cycle the
/// planner turns the EE target into the platform pose from which the arm
/// at its preferred posture q_a⁰ (``preferred_arm``, shape (n_a,)) reaches
/// it, with the ``heading`` law, and the task pulls the platform pose
/// towards it (least squares: a unicycle has no lateral column).
#[pyclass(frozen, module = "tandem")]
pub struct PlannerTask {
    pub inner: Arc<Mutex<tasks::PlannerTask>>,
}

task_class!(PlannerTask {
    #[new]
    #[pyo3(signature = (robot, preferred_arm, gain, weight, heading = None, rows = "pose"))]
    fn new(
        robot: &Bound<'_, Robot>,
        preferred_arm: &Bound<'_, PyAny>,
        gain: f64,
        weight: f64,
        heading: Option<&Bound<'_, PyAny>>,
        rows: &str,
    ) -> PyResult<Self> {
        let r = &robot.get().inner;
        let qa = vector(preferred_arm, "preferred_arm", r.arm().dof())?;
        let h = heading.map(heading_arg).transpose()?.unwrap_or(HeadingLaw::Tangent);
        let rows = platform_rows(rows)?;
        let t = core("PlannerTask", || tasks::PlannerTask::new(r, h, &qa, rows, gain, weight))?;
        Ok(PlannerTask {
            inner: Arc::new(Mutex::new(t)),
        })
    }
});

/// The decomposition's platform reference tracked by the Samson/Kanayama
/// unicycle law (gains ``gain_k`` = (k_x, k_y, k_θ) > 0) as a QP velocity
/// task on (v, ω) — the task of the coordinated S1 scenario. Unicycle
/// platforms only.
#[pyclass(frozen, module = "tandem")]
pub struct TrackedPlannerTask {
    pub inner: Arc<Mutex<tasks::TrackedPlannerTask>>,
}

task_class!(TrackedPlannerTask {
    #[new]
    #[pyo3(signature = (robot, preferred_arm, weight, gain_k = None, heading = None))]
    fn new(
        robot: &Bound<'_, Robot>,
        preferred_arm: &Bound<'_, PyAny>,
        weight: f64,
        gain_k: Option<&Bound<'_, PyAny>>,
        heading: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let r = &robot.get().inner;
        let qa = vector(preferred_arm, "preferred_arm", r.arm().dof())?;
        let k = match gain_k {
            Some(g) => {
                let v = vector(g, "gain_k", 3)?;
                [v[0], v[1], v[2]]
            }
            None => [1.0; 3],
        };
        let h = heading.map(heading_arg).transpose()?.unwrap_or(HeadingLaw::Tangent);
        let t = core("TrackedPlannerTask", || tasks::TrackedPlannerTask::new(r, h, &qa, k, weight))?;
        Ok(TrackedPlannerTask {
            inner: Arc::new(Mutex::new(t)),
        })
    }
});

/// A second EE task (a ``Task``) as a QP cost term of weight w, e.g. in a
/// lower-priority slot.
#[pyclass(frozen, module = "tandem")]
pub struct EeTask {
    pub inner: Arc<Mutex<tasks::EeTask>>,
}

task_class!(EeTask {
    #[new]
    fn new(robot: &Bound<'_, Robot>, task: &Bound<'_, Task>, weight: f64) -> PyResult<Self> {
        let t = core("EeTask", || {
            tasks::EeTask::new(&robot.get().inner, task.get().inner.clone(), weight)
        })?;
        Ok(EeTask {
            inner: Arc::new(Mutex::new(t)),
        })
    }
});

/// A contract task argument, boxed for a builder.
pub fn task_box(obj: &Bound<'_, PyAny>) -> PyResult<Box<dyn QpTask>> {
    if let Ok(t) = obj.cast::<PlatformPoseTask>() {
        return Ok(Box::new(SharedTask::new(&t.get().inner)));
    }
    if let Ok(t) = obj.cast::<PostureTask>() {
        return Ok(Box::new(SharedTask::new(&t.get().inner)));
    }
    if let Ok(t) = obj.cast::<PlannerTask>() {
        return Ok(Box::new(SharedTask::new(&t.get().inner)));
    }
    if let Ok(t) = obj.cast::<TrackedPlannerTask>() {
        return Ok(Box::new(SharedTask::new(&t.get().inner)));
    }
    if let Ok(t) = obj.cast::<EeTask>() {
        return Ok(Box::new(SharedTask::new(&t.get().inner)));
    }
    Err(invalid_type(
        "task",
        format!(
            "expected PlatformPoseTask, PostureTask, PlannerTask, TrackedPlannerTask or EeTask, got {}",
            obj.get_type().name()?
        ),
    ))
}

/// A limit of the QP's contract: a fixed number of rows ``G u ≤ h`` added
/// to the QP (and to its certificate). Build one with
/// ``Limit.velocity_box(robot, lower, upper)``, ``Limit.wheel_speed(robot,
/// max)``, ``Limit.joint_dampers(robot, influence, stopping, gain, q_min,
/// q_max)`` or ``Limit.obstacle_dampers(influence, stopping, gain, rows)``.
#[pyclass(frozen, module = "tandem")]
pub struct Limit {
    make: LimitKind,
}

#[derive(Clone)]
enum LimitKind {
    Velocity(tandem::control::limits::VelocityBoxLimit),
    Wheel(tandem::control::limits::WheelSpeedLimit),
    Joint(tandem::control::limits::JointDamperLimit),
    Obstacle(tandem::control::limits::ObstacleDamperLimit),
}

impl Limit {
    pub fn boxed(&self) -> Box<dyn QpLimit> {
        match &self.make {
            LimitKind::Velocity(l) => Box::new(l.clone()),
            LimitKind::Wheel(l) => Box::new(l.clone()),
            LimitKind::Joint(l) => Box::new(l.clone()),
            LimitKind::Obstacle(l) => Box::new(l.clone()),
        }
    }
}

#[pymethods]
impl Limit {
    /// ``lower ≤ u ≤ upper`` (shape (n_u,) each, lower ≤ 0 ≤ upper, ±inf =
    /// none): 2·n_u rows.
    #[staticmethod]
    fn velocity_box(robot: &Bound<'_, Robot>, lower: &Bound<'_, PyAny>, upper: &Bound<'_, PyAny>) -> PyResult<Self> {
        let r = &robot.get().inner;
        let n = r.n_u();
        let b = tandem::control::VelocityBounds {
            lower: crate::convert::bounds(lower, "lower", n)?,
            upper: crate::convert::bounds(upper, "upper", n)?,
        };
        let l = core("Limit.velocity_box", || {
            tandem::control::limits::VelocityBoxLimit::new(r, b)
        })?;
        Ok(Limit {
            make: LimitKind::Velocity(l),
        })
    }

    /// Every wheel's spin rate ``|φ̇| ≤ max`` (rad/s).
    #[staticmethod]
    fn wheel_speed(robot: &Bound<'_, Robot>, max: f64) -> PyResult<Self> {
        let l = core("Limit.wheel_speed", || {
            tandem::control::limits::WheelSpeedLimit::new(&robot.get().inner, max)
        })?;
        Ok(Limit {
            make: LimitKind::Wheel(l),
        })
    }

    /// Joint-limit velocity dampers: influence ρ_i, stopping ρ_s (rad or
    /// m), gain ξ_q (1/s), on the robot's limits or on ``q_min``/``q_max``
    /// (shape (n_a,)).
    #[staticmethod]
    #[pyo3(signature = (robot, influence, stopping, gain, q_min = None, q_max = None))]
    fn joint_dampers(
        robot: &Bound<'_, Robot>,
        influence: f64,
        stopping: f64,
        gain: f64,
        q_min: Option<&Bound<'_, PyAny>>,
        q_max: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let r = &robot.get().inner;
        let d = joint_damper(r, influence, stopping, gain, q_min, q_max)?;
        let l = core("Limit.joint_dampers", || {
            tandem::control::limits::JointDamperLimit::new(r, d)
        })?;
        Ok(Limit {
            make: LimitKind::Joint(l),
        })
    }

    /// Obstacle velocity dampers on the ``rows`` closest pairs: influence
    /// d_i, stopping d_s (m), gain ξ (1/s).
    #[staticmethod]
    fn obstacle_dampers(influence: f64, stopping: f64, gain: f64, rows: usize) -> PyResult<Self> {
        let d = tandem::control::ObstacleDamper {
            influence,
            stopping,
            gain,
            max_rows: Some(rows),
        };
        let l = core("Limit.obstacle_dampers", || {
            tandem::control::limits::ObstacleDamperLimit::new(d, rows)
        })?;
        Ok(Limit {
            make: LimitKind::Obstacle(l),
        })
    }

    /// The number of rows.
    #[getter]
    fn rows(&self) -> usize {
        self.boxed().rows()
    }

    /// The name (``velocity``, ``wheel_speed``, ``joint_limits``,
    /// ``obstacles``).
    #[getter]
    fn name(&self) -> String {
        self.boxed().name().to_string()
    }

    fn __repr__(&self) -> String {
        let b = self.boxed();
        format!("Limit('{}', rows={})", b.name(), b.rows())
    }
}

/// Joint dampers on the robot's own limits, or on explicit ones.
pub fn joint_damper(
    robot: &tandem::MobileManipulator,
    influence: f64,
    stopping: f64,
    gain: f64,
    q_min: Option<&Bound<'_, PyAny>>,
    q_max: Option<&Bound<'_, PyAny>>,
) -> PyResult<tandem::control::JointLimitDamper> {
    let mut d = tandem::control::QpSettings::joint_damper(robot, influence, stopping, gain);
    let n = robot.arm().dof();
    if let Some(lo) = q_min {
        d.min = crate::convert::bounds(lo, "q_min", n)?;
    }
    if let Some(hi) = q_max {
        d.max = crate::convert::bounds(hi, "q_max", n)?;
    }
    Ok(d)
}

/// A contract limit argument, boxed for a builder.
pub fn limit_box(obj: &Bound<'_, PyAny>) -> PyResult<Box<dyn QpLimit>> {
    match obj.cast::<Limit>() {
        Ok(l) => Ok(l.get().boxed()),
        Err(_) => Err(invalid_type(
            "limit",
            format!("expected a tandem.Limit, got {}", obj.get_type().name()?),
        )),
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Target>()?;
    m.add_class::<Task>()?;
    m.add_class::<Criterion>()?;
    m.add_class::<Obstacle>()?;
    m.add_class::<Heading>()?;
    m.add_class::<PlatformPoseTask>()?;
    m.add_class::<PostureTask>()?;
    m.add_class::<PlannerTask>()?;
    m.add_class::<TrackedPlannerTask>()?;
    m.add_class::<EeTask>()?;
    m.add_class::<Limit>()?;
    crate::controllers::register(m)
}
