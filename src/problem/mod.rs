//! Scenario files (TOML, unknown keys rejected), validated into a
//! [`Scenario`] that can build its controller and run. The format is
//! described key by key in docs/scenario-format.md.
//!
//! * [`spec`]: the file's types (task, trajectory, obstacles, simulation);
//! * [`config`]: the `[controller]` table, one typed configuration per
//!   controller kind, mapped onto the controllers' builders;
//! * this module: loading, the checks that need the whole scenario, and the
//!   scenario's controllers, monitor and target source.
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
//! kind = "pinv"                        # pinv | qp | decomposed: each kind has its own keys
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

pub mod config;
pub mod spec;

use std::path::{Path, PathBuf};

use nalgebra::Vector3;

use crate::collision::{CollisionWorld, Obstacle};
use crate::control::{Controller, DecomposedController, PinvController, QpBuilder, QpController, QpSettings};
use crate::criteria::{Criterion, CriterionKind};
use crate::error::{Error, Result, positive};
use crate::kinematics::TaskRows;
use crate::manipulability::Measure;
use crate::model::MobileManipulator;
use crate::robot_file::RobotFile;
use crate::sim::{Integrator, Monitor, SimSettings};
use crate::task::Task;
use crate::trajectory::{PositionPath, Reference};

use config::Parts;
pub use config::{
    BackendSpec, ControllerConfig, ControllerKind, DecomposedConfig, HeadingSpec, JointLimitsSpec, ObstacleDampersSpec,
    PinvConfig, PinvKind, PlatformRowsSpec, PrioritiesSpec, QpConfig, QpTaskSpec, SolverSpec, StuckSpec, TaskMode,
    TrackerKind,
};
pub use spec::{
    CriterionSpec, Gain, InitialSpec, IntegratorSpec, MAX_OBSTACLE_SIZE, MeasureSpec, ObstacleSpec, OrientationSpec,
    ScenarioFile, ShapeKind, SimulationSpec, TaskKind, TaskSpec, TimeLawSpec, TrajectorySpec,
};
use spec::{check_file, orientation};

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
    /// The reference trajectory: the scenario's source of targets.
    pub reference: Reference,
    /// The controller configuration as written.
    pub controller: ControllerConfig,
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
pub const BUILTIN_SCENARIOS: &[(&str, &str)] = &[("blackboard", include_str!("../../problems/g0_blackboard.toml"))];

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
        if let Some(k) = self.controller.tracker_gain() {
            gains.push(("controller.gain_k", k));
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
        if let Ok(value) = text.parse::<toml::Table>()
            && let Some(c) = value.get("controller")
        {
            config::check_kind_keys(c)?;
        }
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
            .criteria()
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
            .map(|(i, o)| o.build(i, dir))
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

    fn parts(&self) -> Parts<'_> {
        Parts {
            robot: &self.robot,
            task: &self.task,
            criteria: &self.criteria,
            obstacles: &self.obstacles,
            q0: &self.q0,
            dt: self.simulation.dt,
        }
    }

    /// Builds the scenario's controller (through its kind's builder).
    pub fn controller(&self) -> Result<Box<dyn Controller>> {
        self.controller.build(&self.parts())
    }

    /// The decomposed controller of a `decomposed` scenario.
    pub fn decomposed_controller(&self) -> Result<DecomposedController> {
        match &self.controller {
            ControllerConfig::Decomposed(c) => c.builder(&self.parts())?.build(),
            other => Err(Error::param(
                "controller.kind",
                format!(
                    "a decomposed controller needs kind = \"decomposed\", not \"{}\"",
                    other.kind().name()
                ),
            )),
        }
    }

    /// The QP builder of this scenario: its task, criteria and obstacles with
    /// the `[controller]` settings of a `qp` file, or the QP defaults for the
    /// other kinds (so that a pseudo-inverse scenario can be compared with
    /// the QP).
    pub fn qp_builder(&self) -> Result<QpBuilder<'_>> {
        let parts = self.parts();
        match &self.controller {
            ControllerConfig::Qp(c) => c.builder(&parts),
            _ => QpConfig::default().builder(&parts),
        }
    }

    /// The QP settings of [`Scenario::qp_builder`].
    pub fn qp_settings(&self) -> Result<QpSettings> {
        Ok(self.qp_builder()?.current_settings().clone())
    }

    /// The QP controller of [`Scenario::qp_builder`].
    pub fn qp_controller(&self) -> Result<QpController> {
        self.qp_builder()?.build()
    }

    /// The QP controller of this scenario's task, criteria and obstacles
    /// with the given settings (e.g. [`Scenario::qp_settings`] edited).
    pub fn qp_controller_with(&self, settings: QpSettings) -> Result<QpController> {
        self.qp_builder()?.settings(settings).build()
    }

    /// The pseudo-inverse controller of this scenario's task, criteria and
    /// obstacles: the file's own for `pinv`, the compare side of a `qp` file,
    /// the exact law otherwise.
    pub fn pinv_controller(&self) -> Result<PinvController> {
        let parts = self.parts();
        match &self.controller {
            ControllerConfig::Pinv(c) => c.builder(&parts)?.build(),
            ControllerConfig::Qp(c) => c.pinv_builder(&parts)?.build(),
            ControllerConfig::Decomposed(_) => PinvConfig::default().builder(&parts)?.build(),
        }
    }

    /// A monitor (independent evaluation of logged quantities) for this scenario.
    pub fn monitor(&self) -> Result<Monitor> {
        let world = if self.obstacles.is_empty() && self.robot.collision().self_pairs.is_empty() {
            None
        } else {
            // Only the minimum distance is logged: exact at any distance by a
            // best-first search of the obstacle tree; the reports (needed by
            // no one here) are the touching pairs only.
            let mut w = CollisionWorld::new(&self.robot, self.obstacles.clone())?;
            w.set_cutoff(0.0)?;
            w.set_exact_min_distance(true);
            Some(w)
        };
        Ok(Monitor::new(&self.robot, self.task.clone(), world))
    }
}
