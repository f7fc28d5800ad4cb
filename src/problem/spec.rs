//! The scenario file's types other than the controller table (serde,
//! unknown keys rejected) and the checks of their numbers.

use std::path::Path;

use nalgebra::{Rotation3, Vector3};
use serde::Deserialize;

use crate::collision::{Obstacle, ObstacleShape};
use crate::error::{Error, MAX_LENGTH, Result, finite, finite_all, length_all, non_negative, positive};
use crate::kinematics::TaskRows;
use crate::math::transform_from_xyz_rpy;
use crate::model::MobileManipulator;
use crate::trajectory::{OrientationPath, TimeLaw};

use super::config::ControllerConfig;

/// A number or a list of numbers.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum Gain {
    /// One value for every row.
    Scalar(f64),
    /// One value per row.
    Vector(Vec<f64>),
}

impl Gain {
    /// The values as written (one, or one per row).
    pub fn values(&self) -> Vec<f64> {
        match self {
            Gain::Scalar(v) => vec![*v],
            Gain::Vector(v) => v.clone(),
        }
    }
}

/// `[initial]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialSpec {
    /// Initial configuration q.
    pub q: Vec<f64>,
}

/// `[task]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// Row selection.
    pub kind: TaskKind,
    /// W (1/s).
    pub gain: Gain,
    /// k_o (1/s); default: the first position gain.
    pub orientation_gain: Option<f64>,
}

/// Task kinds of the files.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum TaskKind {
    /// EE position (3 rows).
    Position,
    /// EE pose (6 rows).
    Pose,
    /// Planar (x, y, φ).
    Planar,
    /// Planar (x, y).
    PlanarPosition,
}

impl TaskKind {
    /// The task rows of this kind.
    pub fn rows(self) -> TaskRows {
        match self {
            TaskKind::Position => TaskRows::Position,
            TaskKind::Pose => TaskRows::Pose,
            TaskKind::Planar => TaskRows::Planar,
            TaskKind::PlanarPosition => TaskRows::PlanarPosition,
        }
    }
}

/// Time laws of the files.
#[derive(Debug, Clone, Copy, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum TimeLawSpec {
    /// Constant velocity.
    #[default]
    Linear,
    /// Quintic polynomial.
    Quintic,
}

impl From<TimeLawSpec> for TimeLaw {
    fn from(t: TimeLawSpec) -> Self {
        match t {
            TimeLawSpec::Linear => TimeLaw::Linear,
            TimeLawSpec::Quintic => TimeLaw::Quintic,
        }
    }
}

/// `orientation = { … }` inside `[trajectory]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum OrientationSpec {
    /// Constant orientation (URDF rpy, rad).
    Constant {
        /// Roll, pitch, yaw.
        rpy: [f64; 3],
    },
    /// Slerp from `from` to `to` (rpy) over `duration` starting at `start_time`.
    Slerp {
        /// Start rpy.
        from: [f64; 3],
        /// End rpy.
        to: [f64; 3],
        /// Duration, s.
        duration: f64,
        /// Start time, s.
        #[serde(default)]
        start_time: f64,
        /// Time law.
        #[serde(default)]
        time_law: TimeLawSpec,
    },
}

/// `[trajectory]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TrajectorySpec {
    /// A fixed point.
    Constant {
        /// The point, m.
        point: [f64; 3],
        /// Orientation law (default: identity).
        orientation: Option<OrientationSpec>,
    },
    /// Straight line.
    Line {
        /// Start, m.
        start: [f64; 3],
        /// End, m.
        end: [f64; 3],
        /// Duration, s.
        duration: f64,
        /// Start time, s.
        #[serde(default)]
        start_time: f64,
        /// Time law.
        #[serde(default)]
        time_law: TimeLawSpec,
        /// Orientation law.
        orientation: Option<OrientationSpec>,
    },
    /// Circle.
    Circle {
        /// Centre, m.
        center: [f64; 3],
        /// Radius, m.
        radius: f64,
        /// Period, s.
        period: f64,
        /// Plane normal (default z).
        normal: Option<[f64; 3]>,
        /// Start angle, rad.
        #[serde(default)]
        phase: f64,
        /// Orientation law.
        orientation: Option<OrientationSpec>,
    },
    /// Piecewise straight segments.
    Waypoints {
        /// Points, m.
        points: Vec<[f64; 3]>,
        /// Times, s.
        times: Vec<f64>,
        /// Time law of each segment.
        #[serde(default)]
        time_law: TimeLawSpec,
        /// Orientation law.
        orientation: Option<OrientationSpec>,
    },
}

/// `[[controller.criteria]]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum CriterionSpec {
    /// Joint centring.
    JointCentering {
        /// Weight k.
        gain: f64,
        /// q̄ (default: the initial arm configuration).
        target: Option<Vec<f64>>,
        /// Δ (default 1 for every joint).
        range: Option<Vec<f64>>,
    },
    /// Manipulability.
    Manipulability {
        /// Weight k.
        gain: f64,
        /// whole | arm | product (default whole).
        #[serde(default)]
        measure: MeasureSpec,
        /// Rows (default: the task rows).
        rows: Option<TaskKind>,
    },
    /// Obstacle potential.
    Obstacle {
        /// Weight k.
        gain: f64,
        /// d_0, m.
        influence_distance: f64,
    },
}

/// Manipulability measures of the files.
#[derive(Debug, Clone, Copy, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum MeasureSpec {
    /// w.
    #[default]
    Whole,
    /// w_a.
    Arm,
    /// w·w_a.
    Product,
}

/// `[simulation]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationSpec {
    /// Time step, s.
    pub dt: f64,
    /// Duration, s.
    pub duration: f64,
    /// rk4 | zoh (default rk4).
    #[serde(default)]
    pub integrator: IntegratorSpec,
}

/// Integrators of the files.
#[derive(Debug, Clone, Copy, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum IntegratorSpec {
    /// RK4, continuous feedback.
    #[default]
    Rk4,
    /// Zero-order hold.
    Zoh,
}

/// Obstacle shapes of the files.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ShapeKind {
    /// Sphere (`radius`).
    Ball,
    /// Box (`half_extents`).
    Cuboid,
    /// Capsule along z (`radius`, `height` of the core segment).
    Capsule,
    /// Cylinder along z (`radius`, `height`).
    Cylinder,
    /// Convex hull (`points`).
    Convex,
    /// Half-space `{nᵀx ≤ 0}` (`normal`, outward).
    HalfSpace,
    /// A point cloud as spheres (`radius`, `points` or `points_file`,
    /// optional `voxel` down-sampling).
    Spheres,
    /// An occupancy grid aligned with the obstacle frame: the cells of edge
    /// `cell` that contain a point of `points` or `points_file`, as boxes.
    Grid,
    /// A triangle mesh (`points` as vertices, `triangles`).
    Mesh,
}

/// `[[obstacles]]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSpec {
    /// Name (default `obstacle{i}`).
    pub name: Option<String>,
    /// Shape kind.
    pub shape: ShapeKind,
    /// Radius, m.
    pub radius: Option<f64>,
    /// Full height, m.
    pub height: Option<f64>,
    /// Half extents, m.
    pub half_extents: Option<[f64; 3]>,
    /// Hull points, sphere centres, grid points or mesh vertices, m.
    pub points: Option<Vec<[f64; 3]>>,
    /// A text file of points (one `x y z` per line, relative to the
    /// scenario file), instead of `points`.
    pub points_file: Option<String>,
    /// Voxel edge for down-sampling a point cloud, m.
    pub voxel: Option<f64>,
    /// Grid cell edge, m.
    pub cell: Option<f64>,
    /// Mesh triangles (vertex indices).
    pub triangles: Option<Vec<[u32; 3]>>,
    /// Outward normal.
    pub normal: Option<[f64; 3]>,
    /// Position at t = 0, m.
    #[serde(default)]
    pub xyz: [f64; 3],
    /// Orientation (URDF rpy), rad.
    #[serde(default)]
    pub rpy: [f64; 3],
    /// Constant velocity, m/s.
    #[serde(default)]
    pub velocity: [f64; 3],
}

/// The top level of a scenario file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// Scenario name (default: file stem).
    pub name: Option<String>,
    /// Free-form description.
    pub description: Option<String>,
    /// Robot file path or inline table.
    pub robot: toml::Value,
    /// Initial state.
    pub initial: InitialSpec,
    /// Task.
    pub task: TaskSpec,
    /// Reference.
    pub trajectory: TrajectorySpec,
    /// Controller.
    pub controller: ControllerConfig,
    /// Simulation.
    pub simulation: SimulationSpec,
    /// Obstacles.
    #[serde(default)]
    pub obstacles: Vec<ObstacleSpec>,
}

fn rpy_matrix(rpy: [f64; 3]) -> nalgebra::Matrix3<f64> {
    *Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]).matrix()
}

pub(crate) fn orientation(spec: &Option<OrientationSpec>) -> OrientationPath {
    match spec {
        None => OrientationPath::Constant {
            rotation: nalgebra::Matrix3::identity(),
        },
        Some(OrientationSpec::Constant { rpy }) => OrientationPath::Constant {
            rotation: rpy_matrix(*rpy),
        },
        Some(OrientationSpec::Slerp {
            from,
            to,
            duration,
            start_time,
            time_law,
        }) => OrientationPath::Slerp {
            from: rpy_matrix(*from),
            to: rpy_matrix(*to),
            start_time: *start_time,
            duration: *duration,
            time_law: (*time_law).into(),
        },
    }
}

fn need<T: Clone>(v: &Option<T>, what: &str, i: usize, shape: ShapeKind) -> Result<T> {
    v.clone().ok_or_else(|| {
        Error::param(
            format!("obstacles[{i}].{what}"),
            format!("required for shape {shape:?}"),
        )
    })
}

/// Reads a points file: one point per line, three numbers separated by
/// white space or commas; blank lines and `#` comments are skipped.
pub(crate) fn read_points(path: &Path) -> Result<Vec<[f64; 3]>> {
    let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut points = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let bad = |message: String| Error::Parse {
            path: path.to_path_buf(),
            message: format!("line {}: {message}", n + 1),
        };
        let values: Vec<f64> = line
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|w| !w.is_empty())
            .map(|w| w.parse::<f64>().map_err(|e| bad(format!("'{w}': {e}"))))
            .collect::<Result<_>>()?;
        let p: [f64; 3] = values
            .try_into()
            .map_err(|v: Vec<f64>| bad(format!("expected 3 numbers, got {}", v.len())))?;
        points.push(p);
    }
    Ok(points)
}

/// Largest number of points a scenario obstacle may hold (inline or from
/// its file), before down-sampling.
pub const MAX_OBSTACLE_POINTS: usize = 1_000_000;

impl ObstacleSpec {
    pub(crate) fn build(&self, i: usize, dir: &Path) -> Result<Obstacle> {
        let unused = |what: &str, present: bool| {
            if present {
                Err(Error::param(
                    format!("obstacles[{i}].{what}"),
                    format!("does not apply to shape {:?}", self.shape),
                ))
            } else {
                Ok(())
            }
        };
        let s = self.shape;
        let keys: &[&str] = match s {
            ShapeKind::Ball => &["radius"],
            ShapeKind::Cuboid => &["half_extents"],
            ShapeKind::Capsule | ShapeKind::Cylinder => &["radius", "height"],
            ShapeKind::Convex => &["points"],
            ShapeKind::HalfSpace => &["normal"],
            ShapeKind::Spheres => &["radius", "points", "points_file", "voxel"],
            ShapeKind::Grid => &["cell", "points", "points_file"],
            ShapeKind::Mesh => &["points", "points_file", "triangles"],
        };
        for (key, present) in [
            ("radius", self.radius.is_some()),
            ("height", self.height.is_some()),
            ("half_extents", self.half_extents.is_some()),
            ("points", self.points.is_some()),
            ("points_file", self.points_file.is_some()),
            ("voxel", self.voxel.is_some()),
            ("cell", self.cell.is_some()),
            ("triangles", self.triangles.is_some()),
            ("normal", self.normal.is_some()),
        ] {
            if !keys.contains(&key) {
                unused(key, present)?;
            }
        }
        let f = |key: &str| format!("obstacles[{i}].{key}");
        let size = |key: &str, v: Option<f64>| -> Result<()> {
            match v {
                Some(v) => positive(&f(key), v, Some(MAX_OBSTACLE_SIZE)).map(|_| ()),
                None => Ok(()),
            }
        };
        size("radius", self.radius)?;
        size("height", self.height)?;
        size("voxel", self.voxel)?;
        size("cell", self.cell)?;
        if let Some(h) = &self.half_extents {
            for (k, v) in h.iter().enumerate() {
                positive(&f(&format!("half_extents[{k}]")), *v, Some(MAX_OBSTACLE_SIZE))?;
            }
        }
        // The points of a set come inline or from a file, not both.
        let from_file = match (&self.points, &self.points_file) {
            (Some(_), Some(_)) => {
                return Err(Error::param(
                    f("points_file"),
                    "give either points or points_file, not both",
                ));
            }
            (None, Some(file)) => Some(read_points(&dir.join(file)).map_err(|e| match e {
                Error::Io { path, source } => {
                    Error::param(f("points_file"), format!("cannot read {}: {source}", path.display()))
                }
                e => e,
            })?),
            _ => None,
        };
        let points = from_file.as_ref().or(self.points.as_ref());
        if let Some(points) = points {
            if points.len() > MAX_OBSTACLE_POINTS {
                return Err(Error::param(
                    f("points"),
                    format!("at most {MAX_OBSTACLE_POINTS} points, got {}", points.len()),
                ));
            }
            for (k, p) in points.iter().enumerate() {
                length_all(&f(&format!("points[{k}]")), p)?;
            }
        }
        let need_points = || -> Result<Vec<[f64; 3]>> {
            points
                .cloned()
                .ok_or_else(|| Error::param(f("points"), format!("points or points_file required for shape {s:?}")))
        };
        if let Some(n) = &self.normal {
            finite_all(&f("normal"), n)?;
        }
        length_all(&f("xyz"), &self.xyz)?;
        finite_all(&f("rpy"), &self.rpy)?;
        finite_all(&f("velocity"), &self.velocity)?;
        let shape = match s {
            ShapeKind::Ball => ObstacleShape::Ball {
                radius: need(&self.radius, "radius", i, s)?,
            },
            ShapeKind::Cuboid => ObstacleShape::Cuboid {
                half_extents: need(&self.half_extents, "half_extents", i, s)?,
            },
            ShapeKind::Capsule => ObstacleShape::Capsule {
                half_height: need(&self.height, "height", i, s)? / 2.0,
                radius: need(&self.radius, "radius", i, s)?,
            },
            ShapeKind::Cylinder => ObstacleShape::Cylinder {
                half_height: need(&self.height, "height", i, s)? / 2.0,
                radius: need(&self.radius, "radius", i, s)?,
            },
            ShapeKind::Convex => ObstacleShape::ConvexPolyhedron {
                points: need(&self.points, "points", i, s)?,
            },
            ShapeKind::HalfSpace => ObstacleShape::HalfSpace {
                normal: need(&self.normal, "normal", i, s)?,
            },
            ShapeKind::Spheres => {
                ObstacleShape::point_cloud(&need_points()?, need(&self.radius, "radius", i, s)?, self.voxel)?
            }
            ShapeKind::Grid => {
                // One box per cell of the frame-aligned grid that holds a
                // point: the voxel keys of the points, at the cell centres.
                let cell = need(&self.cell, "cell", i, s)?;
                let mut keys: Vec<[i64; 3]> = need_points()?
                    .iter()
                    .map(|p| p.map(|v| (v / cell).floor() as i64))
                    .collect();
                keys.sort_unstable();
                keys.dedup();
                ObstacleShape::Boxes {
                    half_extents: [0.5 * cell; 3],
                    centres: keys.iter().map(|k| k.map(|c| (c as f64 + 0.5) * cell)).collect(),
                }
            }
            ShapeKind::Mesh => ObstacleShape::TriangleMesh {
                vertices: need_points()?,
                triangles: need(&self.triangles, "triangles", i, s)?,
            },
        };
        let mut o = Obstacle::new(
            self.name.clone().unwrap_or_else(|| format!("obstacle{i}")),
            shape,
            transform_from_xyz_rpy(self.xyz, self.rpy),
        );
        o.velocity = Vector3::from(self.velocity);
        o.validate()?;
        Ok(o)
    }
}

/// Largest obstacle dimension (radius, height, half extent) accepted in a
/// scenario file, m: far larger shapes make parry's penetration query fail.
pub const MAX_OBSTACLE_SIZE: f64 = 100.0;

fn orientation_numbers(o: &Option<OrientationSpec>) -> Result<()> {
    match o {
        None => Ok(()),
        Some(OrientationSpec::Constant { rpy }) => finite_all("trajectory.orientation.rpy", rpy),
        Some(OrientationSpec::Slerp {
            from,
            to,
            duration,
            start_time,
            ..
        }) => {
            finite_all("trajectory.orientation.from", from)?;
            finite_all("trajectory.orientation.to", to)?;
            positive("trajectory.orientation.duration", *duration, None)?;
            finite("trajectory.orientation.start_time", *start_time).map(|_| ())
        }
    }
}

/// Every number of a scenario file that the builders below do not check:
/// finite, in range, of the right length for `robot`.
pub(crate) fn check_file(file: &ScenarioFile, robot: &MobileManipulator) -> Result<()> {
    match &file.trajectory {
        TrajectorySpec::Constant { point, orientation } => {
            length_all("trajectory.point", point)?;
            orientation_numbers(orientation)?;
        }
        TrajectorySpec::Line {
            start,
            end,
            duration,
            start_time,
            orientation,
            ..
        } => {
            length_all("trajectory.start", start)?;
            length_all("trajectory.end", end)?;
            positive("trajectory.duration", *duration, None)?;
            finite("trajectory.start_time", *start_time)?;
            orientation_numbers(orientation)?;
        }
        TrajectorySpec::Circle {
            center,
            radius,
            period,
            normal,
            phase,
            orientation,
        } => {
            length_all("trajectory.center", center)?;
            positive("trajectory.radius", *radius, Some(MAX_LENGTH))?;
            positive("trajectory.period", *period, None)?;
            if let Some(n) = normal {
                finite_all("trajectory.normal", n)?;
            }
            finite("trajectory.phase", *phase)?;
            orientation_numbers(orientation)?;
        }
        TrajectorySpec::Waypoints {
            points,
            times,
            orientation,
            ..
        } => {
            for (i, p) in points.iter().enumerate() {
                length_all(&format!("trajectory.points[{i}]"), p)?;
            }
            finite_all("trajectory.times", times)?;
            orientation_numbers(orientation)?;
        }
    }
    for (i, v) in file.initial.q.iter().enumerate() {
        if !(v.is_finite() && v.abs() <= crate::sim::DIVERGENCE_Q_MAX) {
            return Err(Error::param(
                format!("initial.q[{i}]"),
                format!("must be finite and within ±{:e}, got {v}", crate::sim::DIVERGENCE_Q_MAX),
            ));
        }
    }
    if let Gain::Vector(v) = &file.task.gain {
        finite_all("task.gain", v)?;
    }
    file.controller.validate(robot)?;
    for (i, cr) in file.controller.criteria().iter().enumerate() {
        let w = |k: &str| format!("controller.criteria[{i}].{k}");
        match cr {
            CriterionSpec::JointCentering { gain, target, range } => {
                non_negative(&w("gain"), *gain)?;
                if let Some(t) = target {
                    finite_all(&w("target"), t)?;
                }
                if let Some(r) = range {
                    for (k, v) in r.iter().enumerate() {
                        positive(&format!("{}[{k}]", w("range")), *v, None)?;
                    }
                }
            }
            CriterionSpec::Manipulability { gain, .. } => {
                non_negative(&w("gain"), *gain)?;
            }
            CriterionSpec::Obstacle {
                gain,
                influence_distance,
            } => {
                non_negative(&w("gain"), *gain)?;
                positive(&w("influence_distance"), *influence_distance, Some(MAX_LENGTH))?;
            }
        }
    }
    let sim = &file.simulation;
    positive("simulation.dt", sim.dt, None)?;
    positive("simulation.duration", sim.duration, None)?;
    if sim.dt > sim.duration {
        return Err(Error::param(
            "simulation.dt",
            format!(
                "must not exceed simulation.duration = {} s, got {} s",
                sim.duration, sim.dt
            ),
        ));
    }
    Ok(())
}
