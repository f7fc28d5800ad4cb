//! Scenario files (TOML, unknown keys rejected), validated into a
//! [`Scenario`] that can build its controller and run.
//!
//! ```toml
//! name = "G0"
//! robot = "robots/pmm2r.toml"          # path relative to this file, or an inline [robot] table
//! [initial]
//! q = [0.0, 0.0, 0.0, 0.7853981633974483, 1.5707963267948966]
//! [task]
//! kind = "planar_position"             # position | pose | planar | planar_position
//! gain = 2.0                           # W (1/s): one value or one per position row
//! orientation_gain = 2.0               # k_o (1/s) for pose / planar angle rows
//! [trajectory]
//! kind = "line"                        # line | circle | waypoints | constant
//! start = [0.2, 0.8, 0.0]
//! end = [3.2, 0.8, 0.0]
//! duration = 20.0
//! time_law = "quintic"                 # linear | quintic
//! orientation = { kind = "constant", rpy = [0.0, 0.0, 0.0] }   # or kind = "slerp", from, to, duration
//! [controller]
//! kind = "pinv"
//! pseudo_inverse = "exact"             # exact | damped (damping = μ) | adaptive (eps_sigma, mu_max)
//! [[controller.criteria]]
//! kind = "joint_centering"             # joint_centering | manipulability | obstacle
//! gain = 1.0
//! [simulation]
//! dt = 0.01
//! duration = 24.0
//! integrator = "rk4"                   # rk4 | zoh
//! [[obstacles]]
//! shape = "cylinder"                   # ball | cuboid | capsule | cylinder | convex | half_space
//! radius = 0.1
//! height = 2.0
//! xyz = [1.5, -0.25, 0.0]
//! ```

use std::path::{Path, PathBuf};

use nalgebra::{Rotation3, Vector3};
use serde::Deserialize;

use crate::collision::{CollisionWorld, Obstacle, ObstacleShape};
use crate::control::{
    AccelerationLimit, Controller, DecomposedController, DecomposedSettings, HeadingLaw, ObstacleDamper,
    PinvController, PinvSettings, PseudoInverse, QpController, QpSettings, WheelSpeedLimits,
};
use crate::criteria::{Criterion, CriterionKind};
use crate::error::{Error, MAX_LENGTH, Result, finite, finite_all, length_all, non_negative, positive};
use crate::kinematics::TaskRows;
use crate::manipulability::Measure;
use crate::math::transform_from_xyz_rpy;
use crate::model::MobileManipulator;
use crate::robot_file::RobotFile;
use crate::sim::{Integrator, Monitor, SimSettings};
use crate::task::Task;
use crate::trajectory::{OrientationPath, PositionPath, Reference, TimeLaw};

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
    fn values(&self) -> Vec<f64> {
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
    fn rows(self) -> TaskRows {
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

/// Pseudo-inverse choices of the files.
#[derive(Debug, Clone, Copy, Deserialize, Default, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum PinvKind {
    /// μ = 0.
    #[default]
    Exact,
    /// Constant μ = `damping`.
    Damped,
    /// Variable damping (eps_sigma, mu_max).
    Adaptive,
}

/// Controller kinds of the files.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// The pseudo-inverse law.
    Pinv,
    /// The QP (Clarabel).
    Qp,
    /// Platform tracker + arm compensation (SPEC §8).
    Decomposed,
}

/// Platform trackers of the decomposition approach.
#[derive(Debug, Clone, Copy, Deserialize, Default, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum TrackerKind {
    /// Transverse functions (eps1, eps2, gain_k).
    #[default]
    Transverse,
    /// Plain tracker for admissible references (gain_k = (k_x, k_y, k_θ)).
    Feasible,
}

/// `heading = { … }` of the decomposition approach.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum HeadingSpec {
    /// Constant heading, rad.
    Constant {
        /// θ_r.
        angle: f64,
    },
    /// Along the EE reference velocity.
    Tangent {},
    /// Towards a point (x, y), m.
    Facing {
        /// The point.
        point: [f64; 2],
        /// Radius around the point inside which the heading is undefined
        /// (default [`HeadingLaw::FACING_MIN_DISTANCE`]), m.
        min_distance: Option<f64>,
    },
}

/// Hard or soft task for the QP.
#[derive(Debug, Clone, Copy, Deserialize, Default, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum TaskMode {
    /// `J̄η = b` exactly.
    #[default]
    Hard,
    /// `J̄η + δ = b` with ½λ_δ‖δ‖² in the cost.
    Soft,
}

/// `[controller.joint_limits]` (QP joint-limit dampers).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointLimitsSpec {
    /// ρ_i (rad or m).
    pub influence: f64,
    /// ρ_s (rad or m).
    pub stopping: f64,
    /// ξ_q (1/s, default 1).
    pub gain: Option<f64>,
    /// Override of the robot's lower limits (length n_a).
    pub q_min: Option<Vec<f64>>,
    /// Override of the robot's upper limits (length n_a).
    pub q_max: Option<Vec<f64>>,
}

/// `[controller.obstacle_dampers]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleDampersSpec {
    /// d_i, m.
    pub influence: f64,
    /// d_s, m.
    pub stopping: f64,
    /// ξ, 1/s (default 1).
    pub gain: Option<f64>,
    /// Cap on the number of obstacle rows (default: one per pair).
    pub max_rows: Option<usize>,
}

/// `[controller.solver] backend`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BackendSpec {
    /// The dual active-set method, Clarabel for what it cannot certify.
    ActiveSet,
    /// Clarabel every cycle.
    Clarabel,
}

/// `[controller.solver]` (QP solver settings).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverSpec {
    /// `"active_set"` (default) or `"clarabel"` (Clarabel every cycle).
    pub backend: Option<BackendSpec>,
    /// Clarabel's gap and feasibility tolerance (default 1e−10).
    pub tolerance: Option<f64>,
    /// Iteration cap (default 100).
    pub max_iter: Option<u32>,
    /// Time limit per solve, s.
    pub time_limit: Option<f64>,
    /// Ruiz equilibration (default false).
    pub equilibrate: Option<bool>,
    /// Iterative refinement of the KKT solves (default false).
    pub iterative_refinement: Option<bool>,
}

/// `[controller]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSpec {
    /// Which controller.
    pub kind: ControllerKind,
    /// Inverse used by `pinv` (default exact).
    pub pseudo_inverse: Option<PinvKind>,
    /// μ for `damped`.
    pub damping: Option<f64>,
    /// ε_σ for `adaptive` (default 0.05).
    pub eps_sigma: Option<f64>,
    /// μ_max for `adaptive` (default 0.05).
    pub mu_max: Option<f64>,
    /// Bound on ‖g‖ for `pinv` (default: none); in a `qp` file, used by the
    /// pseudo-inverse side of `tandem compare`.
    pub null_space_norm_max: Option<f64>,
    /// QP: hard or soft task.
    pub task: Option<TaskMode>,
    /// QP: λ_δ (default 1e6).
    pub slack_weight: Option<f64>,
    /// QP: Q = diag(weights), length ΔM (default 1).
    pub weights: Option<Vec<f64>>,
    /// QP: upper bounds on u (default: the robot's limits); lower = −upper
    /// unless `velocity_min` is given.
    pub velocity_max: Option<Vec<f64>>,
    /// QP: lower bounds on u.
    pub velocity_min: Option<Vec<f64>>,
    /// QP: wheel spin-rate limit, rad/s (default: the robot's).
    pub wheel_speed_max: Option<f64>,
    /// QP: acceleration limits |u − u_prev| ≤ a·dt (one value or ΔM values).
    pub acceleration_max: Option<Gain>,
    /// QP: joint-limit dampers.
    pub joint_limits: Option<JointLimitsSpec>,
    /// QP: obstacle dampers.
    pub obstacle_dampers: Option<ObstacleDampersSpec>,
    /// QP: Clarabel settings.
    pub solver: Option<SolverSpec>,
    /// Decomposed: platform tracker (default transverse).
    pub platform_tracker: Option<TrackerKind>,
    /// Decomposed: ε1, m.
    pub eps1: Option<f64>,
    /// Decomposed: ε2, rad.
    pub eps2: Option<f64>,
    /// Decomposed: tracker gain K (3 values, default 1).
    pub gain_k: Option<[f64; 3]>,
    /// Decomposed: heading law of the platform reference (default tangent).
    pub heading: Option<HeadingSpec>,
    /// Decomposed: preferred arm posture q_a⁰ (default: the initial one).
    pub preferred_arm: Option<Vec<f64>>,
    /// Decomposed: null-space centring gain on q_a⁰ (default 0).
    pub centring_gain: Option<f64>,
    /// Decomposed: α(0) (default 0).
    pub alpha0: Option<f64>,
    /// Null-space criteria (weighted sum).
    #[serde(default)]
    pub criteria: Vec<CriterionSpec>,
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
    /// Hull points, m.
    pub points: Option<Vec<[f64; 3]>>,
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
    pub controller: ControllerSpec,
    /// Simulation.
    pub simulation: SimulationSpec,
    /// Obstacles.
    #[serde(default)]
    pub obstacles: Vec<ObstacleSpec>,
}

/// A validated scenario.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Name.
    pub name: String,
    /// Description.
    pub description: String,
    /// The robot.
    pub robot: MobileManipulator,
    /// Initial configuration.
    pub q0: Vec<f64>,
    /// The task.
    pub task: Task,
    /// The reference.
    pub reference: Reference,
    /// Controller settings as written.
    pub controller: ControllerSpec,
    /// Criteria, resolved.
    pub criteria: Vec<Criterion>,
    /// Simulation settings.
    pub simulation: SimSettings,
    /// Obstacles.
    pub obstacles: Vec<Obstacle>,
    /// What the file asks for that is legal but suspicious (e.g. an initial
    /// configuration outside the joint limits); `tandem run` prints each on
    /// stderr as `warning: …`.
    pub warnings: Vec<String>,
}

/// Scenarios compiled into the binary: `(name, TOML text)`.
pub const BUILTIN_SCENARIOS: &[(&str, &str)] = &[("blackboard", include_str!("../problems/g0_blackboard.toml"))];

fn rpy_matrix(rpy: [f64; 3]) -> nalgebra::Matrix3<f64> {
    *Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]).matrix()
}

fn orientation(spec: &Option<OrientationSpec>) -> OrientationPath {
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

impl ObstacleSpec {
    fn build(&self, i: usize) -> Result<Obstacle> {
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
        };
        for (key, present) in [
            ("radius", self.radius.is_some()),
            ("height", self.height.is_some()),
            ("half_extents", self.half_extents.is_some()),
            ("points", self.points.is_some()),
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
        if let Some(h) = &self.half_extents {
            for (k, v) in h.iter().enumerate() {
                positive(&f(&format!("half_extents[{k}]")), *v, Some(MAX_OBSTACLE_SIZE))?;
            }
        }
        if let Some(points) = &self.points {
            for (k, p) in points.iter().enumerate() {
                length_all(&f(&format!("points[{k}]")), p)?;
            }
        }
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

/// Whether `robot = "…"` names a file (it has a folder part or a `.toml`
/// extension) rather than a built-in robot.
fn is_path(p: &str) -> bool {
    let path = Path::new(p);
    path.components().count() > 1 || path.extension().is_some() || p.contains('/') || p.contains('\\')
}

fn load_robot_value(value: &toml::Value, dir: &Path, builtin: bool) -> Result<MobileManipulator> {
    match value {
        toml::Value::String(p) => {
            if !is_path(p) {
                // A name is a built-in robot's name.
                return crate::robot_file::load_robot_builtin(p);
            }
            let path = dir.join(p);
            if builtin && !path.exists() {
                // A scenario compiled into the binary, run away from the
                // source tree: its robot file is compiled in too.
                let stem = Path::new(p)
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default();
                return crate::robot_file::load_robot_builtin(&stem);
            }
            MobileManipulator::from_file(&path)
        }
        toml::Value::Table(_) => {
            let file: RobotFile = value.clone().try_into().map_err(|e: toml::de::Error| Error::Parse {
                path: "<scenario [robot] table>".into(),
                message: e.to_string(),
            })?;
            MobileManipulator::from_robot_file(&file, dir, "robot")
        }
        other => Err(Error::param(
            "robot",
            format!("must be a path or a table, got {}", other.type_str()),
        )),
    }
}

/// The `[controller]` keys that belong to one controller kind only. The
/// pseudo-inverse keys are also accepted under `kind = "qp"`, where they set
/// the pseudo-inverse side of `tandem compare`.
fn check_controller_keys(c: &ControllerSpec) -> Result<()> {
    let pinv = [
        ("pseudo_inverse", c.pseudo_inverse.is_some()),
        ("damping", c.damping.is_some()),
        ("eps_sigma", c.eps_sigma.is_some()),
        ("mu_max", c.mu_max.is_some()),
        ("null_space_norm_max", c.null_space_norm_max.is_some()),
    ];
    let qp = [
        ("task", c.task.is_some()),
        ("slack_weight", c.slack_weight.is_some()),
        ("weights", c.weights.is_some()),
        ("velocity_max", c.velocity_max.is_some()),
        ("velocity_min", c.velocity_min.is_some()),
        ("wheel_speed_max", c.wheel_speed_max.is_some()),
        ("acceleration_max", c.acceleration_max.is_some()),
        ("joint_limits", c.joint_limits.is_some()),
        ("obstacle_dampers", c.obstacle_dampers.is_some()),
        ("solver", c.solver.is_some()),
    ];
    let decomposed = [
        ("platform_tracker", c.platform_tracker.is_some()),
        ("eps1", c.eps1.is_some()),
        ("eps2", c.eps2.is_some()),
        ("gain_k", c.gain_k.is_some()),
        ("heading", c.heading.is_some()),
        ("preferred_arm", c.preferred_arm.is_some()),
        ("centring_gain", c.centring_gain.is_some()),
        ("alpha0", c.alpha0.is_some()),
    ];
    let kind = match c.kind {
        ControllerKind::Pinv => "pinv",
        ControllerKind::Qp => "qp",
        ControllerKind::Decomposed => "decomposed",
    };
    type Keys<'a> = &'a [(&'a str, bool)];
    let groups: [(Keys, &str, bool); 3] = [
        (
            &pinv,
            "applies only to kind = \"pinv\" (and to the pseudo-inverse side of a \"qp\" file)",
            matches!(c.kind, ControllerKind::Decomposed),
        ),
        (
            &qp,
            "applies only to kind = \"qp\"",
            !matches!(c.kind, ControllerKind::Qp),
        ),
        (
            &decomposed,
            "applies only to kind = \"decomposed\"",
            !matches!(c.kind, ControllerKind::Decomposed),
        ),
    ];
    for (keys, why, foreign) in groups {
        if !foreign {
            continue;
        }
        if let Some((name, _)) = keys.iter().find(|(_, set)| *set) {
            return Err(Error::param(
                format!("controller.{name}"),
                format!("{why}, not to kind = \"{kind}\""),
            ));
        }
    }
    // Keys that a mode of the same kind ignores.
    let inverse = c.pseudo_inverse.unwrap_or_default();
    let modes: [(&str, bool, &str); 5] = [
        (
            "damping",
            c.damping.is_some() && inverse != PinvKind::Damped,
            "applies only with pseudo_inverse = \"damped\"",
        ),
        (
            "eps_sigma",
            c.eps_sigma.is_some() && inverse != PinvKind::Adaptive,
            "applies only with pseudo_inverse = \"adaptive\"",
        ),
        (
            "mu_max",
            c.mu_max.is_some() && inverse != PinvKind::Adaptive,
            "applies only with pseudo_inverse = \"adaptive\"",
        ),
        (
            "eps1",
            c.eps1.is_some() && c.platform_tracker.unwrap_or_default() != TrackerKind::Transverse,
            "applies only with platform_tracker = \"transverse\"",
        ),
        (
            "eps2",
            c.eps2.is_some() && c.platform_tracker.unwrap_or_default() != TrackerKind::Transverse,
            "applies only with platform_tracker = \"transverse\"",
        ),
    ];
    if let Some((name, _, why)) = modes.iter().find(|(_, bad, _)| *bad) {
        return Err(Error::param(format!("controller.{name}"), *why));
    }
    if let Some(t) = c.solver.as_ref().and_then(|s| s.tolerance)
        && !(t.is_finite() && t > 0.0)
    {
        return Err(Error::param(
            "controller.solver.tolerance",
            format!("must be positive and finite, got {t}"),
        ));
    }
    Ok(())
}

/// Stability limit of `gain·dt` for the linear error dynamics ė = −k e under
/// the integrator: RK4 with the law re-evaluated at every stage is stable for
/// k·dt < 2.785 (the real-axis bound of its stability region), a zero-order
/// hold for k·dt < 2 (e_{k+1} = (1 − k·dt) e_k).
pub fn gain_dt_limit(integrator: Integrator) -> f64 {
    match integrator {
        Integrator::Rk4 => 2.785,
        Integrator::Zoh => 2.0,
    }
}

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
fn check_file(file: &ScenarioFile, robot: &MobileManipulator) -> Result<()> {
    let (nu, na) = (robot.n_u(), robot.arm().dof());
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
    let c = &file.controller;
    check_controller_keys(c)?;
    for (name, v) in [
        ("damping", c.damping),
        ("mu_max", c.mu_max),
        ("centring_gain", c.centring_gain),
    ] {
        if let Some(v) = v {
            non_negative(&format!("controller.{name}"), v)?;
        }
    }
    if let Some(v) = c.null_space_norm_max
        && (v.is_nan() || v <= 0.0)
    {
        return Err(Error::param(
            "controller.null_space_norm_max",
            format!("must be > 0 (inf = no bound), got {v}"),
        ));
    }
    for (name, v) in [
        ("eps_sigma", c.eps_sigma),
        ("slack_weight", c.slack_weight),
        ("wheel_speed_max", c.wheel_speed_max),
        ("eps1", c.eps1),
        ("eps2", c.eps2),
    ] {
        if let Some(v) = v {
            positive(&format!("controller.{name}"), v, None)?;
        }
    }
    if let Some(a) = c.alpha0 {
        finite("controller.alpha0", a)?;
    }
    if let Some(k) = &c.gain_k {
        for (i, v) in k.iter().enumerate() {
            positive(&format!("controller.gain_k[{i}]"), *v, None)?;
        }
    }
    if let Some(p) = &c.preferred_arm {
        if p.len() != na {
            return Err(Error::DimensionMismatch {
                what: "controller.preferred_arm".into(),
                expected: na,
                got: p.len(),
            });
        }
        finite_all("controller.preferred_arm", p)?;
    }
    match &c.heading {
        Some(HeadingSpec::Constant { angle }) => {
            finite("controller.heading.angle", *angle)?;
        }
        Some(HeadingSpec::Facing { point, min_distance }) => {
            length_all("controller.heading.point", point)?;
            if let Some(d) = min_distance {
                positive("controller.heading.min_distance", *d, Some(MAX_LENGTH))?;
            }
        }
        _ => {}
    }
    if let Some(w) = &c.weights {
        if w.len() != nu {
            return Err(Error::DimensionMismatch {
                what: "controller.weights".into(),
                expected: nu,
                got: w.len(),
            });
        }
        for (i, v) in w.iter().enumerate() {
            positive(&format!("controller.weights[{i}]"), *v, None)?;
        }
    }
    for (name, v) in [("velocity_max", &c.velocity_max), ("velocity_min", &c.velocity_min)] {
        let Some(v) = v else { continue };
        if v.len() != nu {
            return Err(Error::DimensionMismatch {
                what: format!("controller.{name} (one per component of u)"),
                expected: nu,
                got: v.len(),
            });
        }
        if let Some(i) = v.iter().position(|x| x.is_nan()) {
            return Err(Error::param(format!("controller.{name}[{i}]"), "is NaN"));
        }
    }
    if let Some(v) = &c.velocity_max
        && let Some(i) = v.iter().position(|x| *x < 0.0)
    {
        return Err(Error::param(
            format!("controller.velocity_max[{i}]"),
            format!("must be ≥ 0, got {}", v[i]),
        ));
    }
    if let Some(v) = &c.velocity_min
        && let Some(i) = v.iter().position(|x| *x > 0.0)
    {
        return Err(Error::param(
            format!("controller.velocity_min[{i}]"),
            format!("must be ≤ 0, got {}", v[i]),
        ));
    }
    if let Some(a) = &c.acceleration_max {
        let v = a.values();
        if v.len() != 1 && v.len() != nu {
            return Err(Error::DimensionMismatch {
                what: "controller.acceleration_max (1 value or one per component of u)".into(),
                expected: nu,
                got: v.len(),
            });
        }
        for (i, x) in v.iter().enumerate() {
            positive(&format!("controller.acceleration_max[{i}]"), *x, None)?;
        }
    }
    if let Some(j) = &c.joint_limits {
        let w = |k: &str| format!("controller.joint_limits.{k}");
        non_negative(&w("stopping"), j.stopping)?;
        finite(&w("influence"), j.influence)?;
        if j.influence <= j.stopping {
            return Err(Error::param(
                w("influence"),
                format!("must exceed stopping = {}, got {}", j.stopping, j.influence),
            ));
        }
        if let Some(g) = j.gain {
            positive(&w("gain"), g, None)?;
        }
        let lims = robot.arm().joints();
        for (key, v) in [("q_min", &j.q_min), ("q_max", &j.q_max)] {
            let Some(v) = v else { continue };
            if v.len() != na {
                return Err(Error::DimensionMismatch {
                    what: w(key),
                    expected: na,
                    got: v.len(),
                });
            }
            if let Some(i) = v.iter().position(|x| x.is_nan()) {
                return Err(Error::param(format!("{}[{i}]", w(key)), "is NaN"));
            }
        }
        for i in 0..na {
            let lo = j.q_min.as_ref().map_or(lims[i].limits.min, |v| v[i]);
            let hi = j.q_max.as_ref().map_or(lims[i].limits.max, |v| v[i]);
            if lo >= hi {
                return Err(Error::param(
                    format!("{}[{i}]", w("q_min")),
                    format!("need q_min < q_max, got q_min = {lo} ≥ q_max = {hi}"),
                ));
            }
        }
    }
    if let Some(o) = &c.obstacle_dampers {
        let w = |k: &str| format!("controller.obstacle_dampers.{k}");
        non_negative(&w("stopping"), o.stopping)?;
        finite(&w("influence"), o.influence)?;
        if o.influence <= o.stopping {
            return Err(Error::param(
                w("influence"),
                format!("must exceed stopping = {}, got {}", o.stopping, o.influence),
            ));
        }
        if let Some(g) = o.gain {
            positive(&w("gain"), g, None)?;
        }
        if o.max_rows == Some(0) {
            return Err(Error::param(
                w("max_rows"),
                "must be ≥ 1 (leave it out for one row per pair)",
            ));
        }
    }
    for (i, cr) in c.criteria.iter().enumerate() {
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

impl Scenario {
    /// Checks that need the built scenario: gain × dt within the
    /// integrator's stability limit (an error), and an initial state inside
    /// the joint and steering limits (a warning).
    fn check_consistency(&self) -> Result<Vec<String>> {
        let dt = self.simulation.dt;
        let limit = gain_dt_limit(self.simulation.integrator);
        let integrator = match self.simulation.integrator {
            Integrator::Rk4 => "RK4",
            Integrator::Zoh => "ZOH",
        };
        let mut gains: Vec<(&str, f64)> = vec![("task.gain", self.task.max_gain())];
        if matches!(self.task.rows(), TaskRows::Pose | TaskRows::Planar) {
            gains.push(("task.orientation_gain", self.task.orientation_gain()));
        }
        if self.controller.kind == ControllerKind::Decomposed {
            let k = self.controller.gain_k.unwrap_or([1.0; 3]);
            gains.push(("controller.gain_k", k.iter().copied().fold(0.0, f64::max)));
        }
        for (name, k) in gains {
            if k * dt >= limit {
                return Err(Error::param(
                    name,
                    format!(
                        "{k} 1/s × simulation.dt = {dt} s = {:.4} is beyond the {integrator} stability limit {limit} \
                         (the error would grow each step): lower the gain or dt",
                        k * dt
                    ),
                ));
            }
        }
        let mut warnings = Vec::new();
        let names = self.robot.q_names();
        let ao = self.robot.arm_offset();
        for (i, j) in self.robot.arm().joints().iter().enumerate() {
            let q = self.q0[ao + i];
            if q < j.limits.min || q > j.limits.max {
                warnings.push(format!(
                    "initial.q: {} = {q} is outside its joint limits [{}, {}]",
                    names[ao + i],
                    j.limits.min,
                    j.limits.max
                ));
            }
        }
        let so = self.robot.steering_offset();
        let l = self.robot.platform().limits();
        for i in 0..self.robot.platform().steerability() {
            let q = self.q0[so + i];
            if q < l.steering_min[i] || q > l.steering_max[i] {
                warnings.push(format!(
                    "initial.q: {} = {q} is outside its steering limits [{}, {}]",
                    names[so + i],
                    l.steering_min[i],
                    l.steering_max[i]
                ));
            }
        }
        Ok(warnings)
    }

    /// Loads and validates a scenario file.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let (text, dir, stem) = crate::error::read_text_file(path)?;
        Self::from_toml_str(&text, &dir, path, &stem)
    }

    fn parse(text: &str, dir: &Path, display: &Path, default_name: &str, builtin: bool) -> Result<Self> {
        Self::parse_inner(text, dir, display, default_name, builtin).map_err(|e| e.in_file(display))
    }

    /// Loads a built-in scenario by name (see [`BUILTIN_SCENARIOS`]).
    pub fn builtin(name: &str) -> Result<Self> {
        let (_, text) = BUILTIN_SCENARIOS.iter().find(|(n, _)| *n == name).ok_or_else(|| {
            Error::param(
                "scenario",
                format!(
                    "no built-in scenario '{name}' (built-ins: {})",
                    BUILTIN_SCENARIOS.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")
                ),
            )
        })?;
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("problems");
        let dir = if dir.exists() { dir } else { PathBuf::from(".") };
        Self::parse(text, &dir, Path::new(&format!("<builtin:{name}>")), name, true)
    }

    /// Parses a scenario held in memory; `dir` resolves relative paths,
    /// `display` names the file in messages.
    pub fn from_toml_str(text: &str, dir: &Path, display: &Path, default_name: &str) -> Result<Self> {
        Self::parse(text, dir, display, default_name, false)
    }

    fn parse_inner(text: &str, dir: &Path, display: &Path, default_name: &str, builtin: bool) -> Result<Self> {
        let file: ScenarioFile = toml::from_str(text).map_err(|e| Error::Parse {
            path: display.to_path_buf(),
            message: e.to_string(),
        })?;
        let robot = load_robot_value(&file.robot, dir, builtin)?;
        check_file(&file, &robot)?;
        robot.check_q(&file.initial.q).map_err(|e| match e {
            Error::DimensionMismatch { expected, got, .. } => Error::DimensionMismatch {
                what: format!("initial.q (layout: {})", robot.q_names().join(", ")),
                expected,
                got,
            },
            other => other,
        })?;
        let gains = file.task.gain.values();
        if let Some(ko) = file.task.orientation_gain {
            positive("task.orientation_gain", ko, None)?;
        }
        let ko = file
            .task
            .orientation_gain
            .unwrap_or(gains.first().copied().unwrap_or(1.0));
        let task = Task::new(file.task.kind.rows(), &gains, ko)?;
        let reference = match &file.trajectory {
            TrajectorySpec::Constant { point, orientation: o } => Reference {
                position: PositionPath::Constant {
                    point: Vector3::from(*point),
                },
                orientation: orientation(o),
            },
            TrajectorySpec::Line {
                start,
                end,
                duration,
                start_time,
                time_law,
                orientation: o,
            } => Reference {
                position: PositionPath::Line {
                    start: Vector3::from(*start),
                    end: Vector3::from(*end),
                    start_time: *start_time,
                    duration: *duration,
                    time_law: (*time_law).into(),
                },
                orientation: orientation(o),
            },
            TrajectorySpec::Circle {
                center,
                radius,
                period,
                normal,
                phase,
                orientation: o,
            } => Reference {
                position: PositionPath::circle(
                    Vector3::from(*center),
                    *radius,
                    Vector3::from(normal.unwrap_or([0.0, 0.0, 1.0])),
                    *period,
                    *phase,
                )?,
                orientation: orientation(o),
            },
            TrajectorySpec::Waypoints {
                points,
                times,
                time_law,
                orientation: o,
            } => Reference {
                position: PositionPath::Waypoints {
                    points: points.iter().map(|p| Vector3::from(*p)).collect(),
                    times: times.clone(),
                    time_law: (*time_law).into(),
                },
                orientation: orientation(o),
            },
        };
        reference.validate()?;
        let na = robot.arm().dof();
        let ao = robot.arm_offset();
        let criteria = file
            .controller
            .criteria
            .iter()
            .map(|c| match c {
                CriterionSpec::JointCentering { gain, target, range } => Ok(Criterion {
                    gain: *gain,
                    kind: CriterionKind::JointCentering {
                        target: target.clone().unwrap_or_else(|| file.initial.q[ao..].to_vec()),
                        range: range.clone().unwrap_or_else(|| vec![1.0; na]),
                    },
                }),
                CriterionSpec::Manipulability { gain, measure, rows } => Ok(Criterion {
                    gain: *gain,
                    kind: CriterionKind::Manipulability {
                        measure: match measure {
                            MeasureSpec::Whole => Measure::Whole,
                            MeasureSpec::Arm => Measure::Arm,
                            MeasureSpec::Product => Measure::Product,
                        },
                        rows: rows.map(TaskKind::rows).unwrap_or(task.rows()),
                    },
                }),
                CriterionSpec::Obstacle {
                    gain,
                    influence_distance,
                } => Ok(Criterion {
                    gain: *gain,
                    kind: CriterionKind::ObstaclePotential {
                        influence_distance: *influence_distance,
                    },
                }),
            })
            .collect::<Result<Vec<_>>>()?;
        let simulation = SimSettings {
            dt: file.simulation.dt,
            duration: file.simulation.duration,
            integrator: match file.simulation.integrator {
                IntegratorSpec::Rk4 => Integrator::Rk4,
                IntegratorSpec::Zoh => Integrator::Zoh,
            },
        };
        simulation.validate()?;
        let obstacles = file
            .obstacles
            .iter()
            .enumerate()
            .map(|(i, o)| o.build(i))
            .collect::<Result<Vec<_>>>()?;
        let scenario = Scenario {
            name: file.name.clone().unwrap_or_else(|| default_name.to_string()),
            description: file.description.clone().unwrap_or_default(),
            robot,
            q0: file.initial.q.clone(),
            task,
            reference,
            controller: file.controller.clone(),
            criteria,
            simulation,
            obstacles,
            warnings: Vec::new(),
        };
        let mut scenario = scenario;
        scenario.warnings = scenario.check_consistency()?;
        // Build once so that every controller-level error surfaces at load time.
        scenario.controller()?;
        Ok(scenario)
    }

    /// Builds the scenario's controller.
    pub fn controller(&self) -> Result<Box<dyn Controller>> {
        match self.controller.kind {
            ControllerKind::Pinv => {
                let c = &self.controller;
                check_controller_keys(c)?;
                let pseudo_inverse = match c.pseudo_inverse.unwrap_or_default() {
                    PinvKind::Exact => PseudoInverse::Exact,
                    PinvKind::Damped => PseudoInverse::Damped {
                        mu: c.damping.ok_or_else(|| {
                            Error::param("controller.damping", "required with pseudo_inverse = \"damped\"")
                        })?,
                    },
                    PinvKind::Adaptive => PseudoInverse::Adaptive {
                        eps_sigma: c.eps_sigma.unwrap_or(0.05),
                        mu_max: c.mu_max.unwrap_or(0.05),
                    },
                };
                Ok(Box::new(PinvController::new(
                    &self.robot,
                    self.task.clone(),
                    self.reference.clone(),
                    self.criteria.clone(),
                    self.obstacles.clone(),
                    PinvSettings {
                        pseudo_inverse,
                        null_space_norm_max: c
                            .null_space_norm_max
                            .unwrap_or(PinvSettings::default().null_space_norm_max),
                    },
                )?))
            }
            ControllerKind::Qp => Ok(Box::new(self.qp_controller()?)),
            ControllerKind::Decomposed => Ok(Box::new(self.decomposed_controller()?)),
        }
    }

    /// The decomposed controller described by the `[controller]` table.
    pub fn decomposed_controller(&self) -> Result<DecomposedController> {
        use crate::control::transverse::{FeasibleTracker, TransverseFunction, TransverseFunctionController};
        let c = &self.controller;
        if !self.criteria.is_empty() {
            return Err(Error::param(
                "controller.criteria",
                "the decomposed controller takes no criteria (use centring_gain)",
            ));
        }
        let gain = c.gain_k.unwrap_or([1.0; 3]);
        let tracker: Box<dyn crate::control::transverse::PlatformTracker> = match c.platform_tracker.unwrap_or_default()
        {
            TrackerKind::Transverse => {
                let eps1 = c
                    .eps1
                    .ok_or_else(|| Error::param("controller.eps1", "required with the transverse tracker"))?;
                let eps2 = c
                    .eps2
                    .ok_or_else(|| Error::param("controller.eps2", "required with the transverse tracker"))?;
                Box::new(TransverseFunctionController::new(
                    TransverseFunction::new(eps1, eps2)?,
                    gain,
                )?)
            }
            TrackerKind::Feasible => {
                if gain.iter().any(|k| !(k.is_finite() && *k > 0.0)) {
                    return Err(Error::param("controller.gain_k", "must be positive"));
                }
                Box::new(FeasibleTracker { gain })
            }
        };
        let heading = match &c.heading {
            None | Some(HeadingSpec::Tangent {}) => HeadingLaw::Tangent,
            Some(HeadingSpec::Constant { angle }) => HeadingLaw::Constant(*angle),
            Some(HeadingSpec::Facing { point, min_distance }) => HeadingLaw::Facing {
                point: *point,
                min_distance: min_distance.unwrap_or(HeadingLaw::FACING_MIN_DISTANCE),
            },
        };
        let ao = self.robot.arm_offset();
        DecomposedController::new(
            &self.robot,
            self.task.clone(),
            self.reference.clone(),
            self.obstacles.clone(),
            DecomposedSettings {
                tracker,
                heading,
                preferred_arm: c.preferred_arm.clone().unwrap_or_else(|| self.q0[ao..].to_vec()),
                centring_gain: c.centring_gain.unwrap_or(0.0),
                alpha0: c.alpha0.unwrap_or(0.0),
            },
        )
    }

    /// The QP settings described by the `[controller]` table (for any kind,
    /// so that a pseudo-inverse scenario can be compared with the QP).
    pub fn qp_settings(&self) -> Result<QpSettings> {
        let c = &self.controller;
        let robot = &self.robot;
        let mut s = QpSettings::for_robot(robot);
        s.soft_task = c.task.unwrap_or_default() == TaskMode::Soft;
        if let Some(w) = c.slack_weight {
            s.slack_weight = w;
        }
        if let Some(w) = &c.weights {
            s.weights = w.clone();
        }
        if let Some(v) = &c.velocity_max {
            s.velocity.upper = v.clone();
            s.velocity.lower = v.iter().map(|x| -x).collect();
        }
        if let Some(v) = &c.velocity_min {
            s.velocity.lower = v.clone();
        }
        if let Some(w) = c.wheel_speed_max {
            s.wheel_speed = Some(WheelSpeedLimits { max: w });
        }
        if let Some(a) = &c.acceleration_max {
            let v = a.values();
            let max = if v.len() == 1 { vec![v[0]; robot.n_u()] } else { v };
            s.acceleration = Some(AccelerationLimit {
                max,
                period: self.simulation.dt,
            });
        }
        if let Some(j) = &c.joint_limits {
            let mut d = QpSettings::joint_damper(robot, j.influence, j.stopping, j.gain.unwrap_or(1.0));
            if let Some(v) = &j.q_min {
                d.min = v.clone();
            }
            if let Some(v) = &j.q_max {
                d.max = v.clone();
            }
            s.joint_limits = Some(d);
        }
        if let Some(o) = &c.obstacle_dampers {
            s.obstacles = Some(ObstacleDamper {
                influence: o.influence,
                stopping: o.stopping,
                gain: o.gain.unwrap_or(1.0),
                max_rows: o.max_rows,
            });
        }
        if let Some(sv) = &c.solver {
            if let Some(t) = sv.tolerance {
                s.solver.tol_gap_abs = t;
                s.solver.tol_gap_rel = t;
                s.solver.tol_feas = t;
            }
            if let Some(m) = sv.max_iter {
                s.solver.max_iter = m;
            }
            if let Some(t) = sv.time_limit {
                s.solver.time_limit = t;
            }
            if let Some(e) = sv.equilibrate {
                s.solver.equilibrate = e;
            }
            if let Some(r) = sv.iterative_refinement {
                s.solver.iterative_refinement = r;
            }
            if let Some(b) = sv.backend {
                s.solver.backend = match b {
                    BackendSpec::ActiveSet => crate::control::Backend::ActiveSet,
                    BackendSpec::Clarabel => crate::control::Backend::Clarabel,
                };
            }
        }
        Ok(s)
    }

    /// The QP controller of this scenario's task, reference, criteria and
    /// obstacles with [`Scenario::qp_settings`].
    pub fn qp_controller(&self) -> Result<QpController> {
        self.qp_controller_with(self.qp_settings()?)
    }

    /// The QP controller of this scenario's task, reference, criteria and
    /// obstacles with the given settings (e.g. [`Scenario::qp_settings`]
    /// edited).
    pub fn qp_controller_with(&self, settings: QpSettings) -> Result<QpController> {
        QpController::new(
            &self.robot,
            self.task.clone(),
            self.reference.clone(),
            self.criteria.clone(),
            self.obstacles.clone(),
            settings,
        )
    }

    /// The pseudo-inverse controller of this scenario's task, reference,
    /// criteria and obstacles (exact inverse unless the file says otherwise;
    /// QP-only settings are ignored).
    pub fn pinv_controller(&self) -> Result<PinvController> {
        let c = &self.controller;
        let pseudo_inverse = match c.pseudo_inverse.unwrap_or_default() {
            PinvKind::Exact => PseudoInverse::Exact,
            PinvKind::Damped => PseudoInverse::Damped {
                mu: c.damping.unwrap_or(crate::control::pinv_fallback_mu()),
            },
            PinvKind::Adaptive => PseudoInverse::Adaptive {
                eps_sigma: c.eps_sigma.unwrap_or(0.05),
                mu_max: c.mu_max.unwrap_or(0.05),
            },
        };
        PinvController::new(
            &self.robot,
            self.task.clone(),
            self.reference.clone(),
            self.criteria.clone(),
            self.obstacles.clone(),
            PinvSettings {
                pseudo_inverse,
                null_space_norm_max: c
                    .null_space_norm_max
                    .unwrap_or(PinvSettings::default().null_space_norm_max),
            },
        )
    }

    /// A monitor (independent evaluation of logged quantities) for this scenario.
    pub fn monitor(&self) -> Result<Monitor> {
        let world = if self.obstacles.is_empty() && self.robot.collision().self_pairs.is_empty() {
            None
        } else {
            Some(CollisionWorld::new(&self.robot, self.obstacles.clone())?)
        };
        Ok(Monitor::new(
            &self.robot,
            self.task.clone(),
            self.reference.clone(),
            world,
        ))
    }
}
