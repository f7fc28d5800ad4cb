//! The `[controller]` table: one typed configuration per controller kind
//! (`kind = "pinv" | "qp" | "decomposed"`), each mapped onto that
//! controller's builder ([`crate::control::PinvBuilder`],
//! [`crate::control::QpBuilder`], [`crate::control::DecomposedBuilder`]).
//! A key of another kind is refused, naming it. The keys, units and
//! defaults are in docs/scenario-format.md.

use serde::Deserialize;

use crate::collision::Obstacle;
use crate::control::{
    Backend, DecomposedBuilder, DecomposedController, HeadingLaw, JointLimitDamper, PinvBuilder, PinvController,
    PinvSettings, PseudoInverse, QpBuilder, QpController, SolverSettings, StuckDetection,
};
use crate::criteria::Criterion;
use crate::error::{Error, MAX_LENGTH, Result, finite, finite_all, length_all, non_negative, positive};
use crate::model::MobileManipulator;
use crate::task::Task;

use super::spec::{CriterionSpec, Gain};

/// Controller kinds of the files.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// The pseudo-inverse law.
    Pinv,
    /// The QP.
    Qp,
    /// Platform tracker + arm compensation.
    Decomposed,
}

impl ControllerKind {
    /// The name used in files and summaries.
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Pinv => "pinv",
            ControllerKind::Qp => "qp",
            ControllerKind::Decomposed => "decomposed",
        }
    }
}

/// `[controller]`: the configuration of one controller kind.
// A configuration is built once per scenario: the size of the variants does
// not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ControllerConfig {
    /// `kind = "pinv"`.
    Pinv(PinvConfig),
    /// `kind = "qp"`.
    Qp(QpConfig),
    /// `kind = "decomposed"`.
    Decomposed(DecomposedConfig),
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

/// `kind = "pinv"`.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct PinvConfig {
    /// Inverse (default exact).
    pub pseudo_inverse: Option<PinvKind>,
    /// μ for `damped`.
    pub damping: Option<f64>,
    /// ε_σ for `adaptive` (default 0.05).
    pub eps_sigma: Option<f64>,
    /// μ_max for `adaptive` (default 0.05).
    pub mu_max: Option<f64>,
    /// Bound on ‖g‖ (default [`PinvSettings::DEFAULT_NULL_SPACE_NORM_MAX`]).
    pub null_space_norm_max: Option<f64>,
    /// Null-space criteria (weighted sum).
    #[serde(default)]
    pub criteria: Vec<CriterionSpec>,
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
    /// Number of obstacle rows (default: one per pair of the initial world).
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

/// `[controller.stuck]` (QP stuck detection, see [`StuckDetection`]).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StuckSpec {
    /// Window, s (default 1 s; rounded to steps of `simulation.dt`).
    pub window: Option<f64>,
    /// Relative decrease of ‖e‖ over the window below which the error is not
    /// decreasing (default 0.01).
    pub min_decrease: Option<f64>,
    /// ‖e‖ at or below which the task counts as reached (default 1e−3).
    pub min_error: Option<f64>,
}

/// Which platform coordinates a platform or planner task constrains.
#[derive(Debug, Clone, Copy, Deserialize, Default, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum PlatformRowsSpec {
    /// (x, y, θ).
    #[default]
    Pose,
    /// (x, y).
    Position,
    /// θ.
    Heading,
}

impl From<PlatformRowsSpec> for crate::control::tasks::PlatformRows {
    fn from(r: PlatformRowsSpec) -> Self {
        use crate::control::tasks::PlatformRows;
        match r {
            PlatformRowsSpec::Pose => PlatformRows::Pose,
            PlatformRowsSpec::Position => PlatformRows::Position,
            PlatformRowsSpec::Heading => PlatformRows::Heading,
        }
    }
}

/// `[[controller.tasks]]`: a task added to the QP's cost through the
/// contract (gain K in 1/s, weight w relative to ½uᵀQu).
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum QpTaskSpec {
    /// The decomposition's platform reference planned from the EE target.
    Planner {
        /// Heading law (default tangent).
        heading: Option<HeadingSpec>,
        /// Preferred arm posture q_a⁰ (default: the initial one).
        preferred_arm: Option<Vec<f64>>,
        /// Rows (default pose).
        #[serde(default)]
        rows: PlatformRowsSpec,
        /// K, 1/s.
        gain: f64,
        /// w.
        weight: f64,
    },
    /// The planner's platform reference tracked by the Samson/Kanayama
    /// unicycle law, as a platform velocity task.
    TrackedPlanner {
        /// Heading law (default tangent).
        heading: Option<HeadingSpec>,
        /// Preferred arm posture q_a⁰ (default: the initial one).
        preferred_arm: Option<Vec<f64>>,
        /// Tracker gains (k_x, k_y, k_θ) (default 1).
        gain_k: Option<[f64; 3]>,
        /// w.
        weight: f64,
    },
    /// A fixed platform pose (x, y, θ) in the world frame.
    PlatformPose {
        /// (x, y, θ): m, m, rad.
        pose: [f64; 3],
        /// Rows (default pose).
        #[serde(default)]
        rows: PlatformRowsSpec,
        /// K, 1/s.
        gain: f64,
        /// w.
        weight: f64,
    },
    /// The arm posture.
    Posture {
        /// q_a* (default: the initial arm posture).
        target: Option<Vec<f64>>,
        /// K, 1/s.
        gain: f64,
        /// w.
        weight: f64,
    },
}

/// `priorities = …` of a QP with tasks.
#[derive(Debug, Clone, Copy, Deserialize, Default, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum PrioritiesSpec {
    /// One QP, the tasks weighted in the cost.
    #[default]
    Weighted,
    /// Two levels: the EE task, then the tasks.
    Strict,
}

fn heading_law(h: &Option<HeadingSpec>) -> HeadingLaw {
    match h {
        None | Some(HeadingSpec::Tangent {}) => HeadingLaw::Tangent,
        Some(HeadingSpec::Constant { angle }) => HeadingLaw::Constant(*angle),
        Some(HeadingSpec::Facing { point, min_distance }) => HeadingLaw::Facing {
            point: *point,
            min_distance: min_distance.unwrap_or(HeadingLaw::FACING_MIN_DISTANCE),
        },
    }
}

/// `kind = "qp"`. The pseudo-inverse keys set the pseudo-inverse side of
/// `tandem compare`.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct QpConfig {
    /// Hard or soft task (default hard).
    pub task: Option<TaskMode>,
    /// λ_δ (default 1e6).
    pub slack_weight: Option<f64>,
    /// Q = diag(weights), length ΔM (default 1).
    pub weights: Option<Vec<f64>>,
    /// Upper bounds on u (default: the robot's limits); lower = −upper
    /// unless `velocity_min` is given.
    pub velocity_max: Option<Vec<f64>>,
    /// Lower bounds on u.
    pub velocity_min: Option<Vec<f64>>,
    /// Wheel spin-rate limit, rad/s (default: the robot's).
    pub wheel_speed_max: Option<f64>,
    /// Acceleration limits |u − u_prev| ≤ a·dt (one value or ΔM values).
    pub acceleration_max: Option<Gain>,
    /// `true`: the robot's acceleration limits apply (an `acceleration_max`
    /// replaces them); default false.
    pub acceleration_limits: Option<bool>,
    /// Joint-limit dampers.
    pub joint_limits: Option<JointLimitsSpec>,
    /// Obstacle dampers.
    pub obstacle_dampers: Option<ObstacleDampersSpec>,
    /// Solver settings.
    pub solver: Option<SolverSpec>,
    /// Stuck detection.
    pub stuck: Option<StuckSpec>,
    /// Tasks added to the cost (planner, platform pose, posture).
    #[serde(default)]
    pub tasks: Vec<QpTaskSpec>,
    /// How the tasks combine with the EE task (default weighted).
    pub priorities: Option<PrioritiesSpec>,
    /// Linear-cost criteria c = ∇_η P.
    #[serde(default)]
    pub criteria: Vec<CriterionSpec>,
    /// `tandem compare`: inverse of the pseudo-inverse side.
    pub pseudo_inverse: Option<PinvKind>,
    /// `tandem compare`: μ for `damped`.
    pub damping: Option<f64>,
    /// `tandem compare`: ε_σ for `adaptive`.
    pub eps_sigma: Option<f64>,
    /// `tandem compare`: μ_max for `adaptive`.
    pub mu_max: Option<f64>,
    /// `tandem compare`: bound on ‖g‖.
    pub null_space_norm_max: Option<f64>,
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

/// `kind = "decomposed"`.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct DecomposedConfig {
    /// Platform tracker (default transverse).
    pub platform_tracker: Option<TrackerKind>,
    /// ε1, m (required with the transverse tracker).
    pub eps1: Option<f64>,
    /// ε2, rad (required with the transverse tracker).
    pub eps2: Option<f64>,
    /// Tracker gain K (3 values, default 1).
    pub gain_k: Option<[f64; 3]>,
    /// Heading law of the platform reference (default tangent).
    pub heading: Option<HeadingSpec>,
    /// Preferred arm posture q_a⁰ (default: the initial one).
    pub preferred_arm: Option<Vec<f64>>,
    /// Null-space centring gain on q_a⁰ (default 0).
    pub centring_gain: Option<f64>,
    /// α(0) (default 0).
    pub alpha0: Option<f64>,
}

/// The keys of each kind's table (besides `kind`), as in the structs above.
const PINV_KEYS: &[&str] = &[
    "pseudo_inverse",
    "damping",
    "eps_sigma",
    "mu_max",
    "null_space_norm_max",
    "criteria",
];
const QP_KEYS: &[&str] = &[
    "task",
    "slack_weight",
    "weights",
    "velocity_max",
    "velocity_min",
    "wheel_speed_max",
    "acceleration_max",
    "acceleration_limits",
    "joint_limits",
    "obstacle_dampers",
    "solver",
    "stuck",
    "tasks",
    "priorities",
    "criteria",
    "pseudo_inverse",
    "damping",
    "eps_sigma",
    "mu_max",
    "null_space_norm_max",
];
const DECOMPOSED_KEYS: &[&str] = &[
    "platform_tracker",
    "eps1",
    "eps2",
    "gain_k",
    "heading",
    "preferred_arm",
    "centring_gain",
    "alpha0",
];

/// Before the typed parse: a key of `[controller]` that belongs to another
/// controller kind is named with the kinds it applies to (serde would only
/// say "unknown field"). Unknown keys of no kind are left to serde.
pub(crate) fn check_kind_keys(table: &toml::Value) -> Result<()> {
    let Some(t) = table.as_table() else { return Ok(()) };
    let Some(kind) = t.get("kind").and_then(|k| k.as_str()) else {
        return Ok(());
    };
    let own: &[&str] = match kind {
        "pinv" => PINV_KEYS,
        "qp" => QP_KEYS,
        "decomposed" => DECOMPOSED_KEYS,
        _ => return Ok(()),
    };
    for key in t.keys().filter(|k| *k != "kind" && !own.contains(&k.as_str())) {
        let kinds: Vec<&str> = [("pinv", PINV_KEYS), ("qp", QP_KEYS), ("decomposed", DECOMPOSED_KEYS)]
            .iter()
            .filter(|(_, keys)| keys.contains(&key.as_str()))
            .map(|(k, _)| *k)
            .collect();
        if !kinds.is_empty() {
            let with = kinds
                .iter()
                .map(|k| format!("kind = \"{k}\""))
                .collect::<Vec<_>>()
                .join(" or ");
            return Err(Error::param(
                format!("controller.{key}"),
                format!("applies only to {with}, not to kind = \"{kind}\""),
            ));
        }
    }
    Ok(())
}

/// What the builders need besides the configuration: the scenario's parts.
pub(crate) struct Parts<'a> {
    pub robot: &'a MobileManipulator,
    pub task: &'a Task,
    pub criteria: &'a [Criterion],
    pub obstacles: &'a [Obstacle],
    pub q0: &'a [f64],
    pub dt: f64,
}

/// The mode keys of a pseudo-inverse: each only with its mode; values in
/// range.
fn check_pinv_keys(
    kind: Option<PinvKind>,
    damping: Option<f64>,
    eps_sigma: Option<f64>,
    mu_max: Option<f64>,
    null_space_norm_max: Option<f64>,
) -> Result<()> {
    let inverse = kind.unwrap_or_default();
    for (name, set, mode, want) in [
        ("damping", damping.is_some(), PinvKind::Damped, "damped"),
        ("eps_sigma", eps_sigma.is_some(), PinvKind::Adaptive, "adaptive"),
        ("mu_max", mu_max.is_some(), PinvKind::Adaptive, "adaptive"),
    ] {
        if set && inverse != mode {
            return Err(Error::param(
                format!("controller.{name}"),
                format!("applies only with pseudo_inverse = \"{want}\""),
            ));
        }
    }
    for (name, v) in [("damping", damping), ("mu_max", mu_max)] {
        if let Some(v) = v {
            non_negative(&format!("controller.{name}"), v)?;
        }
    }
    if let Some(v) = eps_sigma {
        positive("controller.eps_sigma", v, None)?;
    }
    if let Some(v) = null_space_norm_max
        && (v.is_nan() || v <= 0.0)
    {
        return Err(Error::param(
            "controller.null_space_norm_max",
            format!("must be > 0 (inf = no bound), got {v}"),
        ));
    }
    Ok(())
}

impl ControllerConfig {
    /// The kind.
    pub fn kind(&self) -> ControllerKind {
        match self {
            ControllerConfig::Pinv(_) => ControllerKind::Pinv,
            ControllerConfig::Qp(_) => ControllerKind::Qp,
            ControllerConfig::Decomposed(_) => ControllerKind::Decomposed,
        }
    }

    /// The QP configuration, when the kind is `qp`.
    pub fn qp(&self) -> Option<&QpConfig> {
        match self {
            ControllerConfig::Qp(c) => Some(c),
            _ => None,
        }
    }

    /// The QP configuration, when the kind is `qp`, to edit.
    pub fn qp_mut(&mut self) -> Option<&mut QpConfig> {
        match self {
            ControllerConfig::Qp(c) => Some(c),
            _ => None,
        }
    }

    /// The decomposition's configuration, when the kind is `decomposed`.
    pub fn decomposed(&self) -> Option<&DecomposedConfig> {
        match self {
            ControllerConfig::Decomposed(c) => Some(c),
            _ => None,
        }
    }

    /// The criteria of the table (none for `decomposed`).
    pub fn criteria(&self) -> &[CriterionSpec] {
        match self {
            ControllerConfig::Pinv(c) => &c.criteria,
            ControllerConfig::Qp(c) => &c.criteria,
            ControllerConfig::Decomposed(_) => &[],
        }
    }

    /// The largest tracker gain of a decomposed controller (for the
    /// stability check of gain × dt).
    pub fn tracker_gain(&self) -> Option<f64> {
        self.decomposed()
            .map(|d| d.gain_k.unwrap_or([1.0; 3]).iter().copied().fold(0.0, f64::max))
    }

    /// Checks every key against the robot (lengths, ranges, modes).
    pub fn validate(&self, robot: &MobileManipulator) -> Result<()> {
        match self {
            ControllerConfig::Pinv(c) => check_pinv_keys(
                c.pseudo_inverse,
                c.damping,
                c.eps_sigma,
                c.mu_max,
                c.null_space_norm_max,
            ),
            ControllerConfig::Qp(c) => {
                check_pinv_keys(
                    c.pseudo_inverse,
                    c.damping,
                    c.eps_sigma,
                    c.mu_max,
                    c.null_space_norm_max,
                )?;
                c.validate(robot)
            }
            ControllerConfig::Decomposed(c) => c.validate(robot),
        }
    }

    /// Builds the controller of this configuration.
    pub(crate) fn build(&self, parts: &Parts) -> Result<Box<dyn crate::control::Controller>> {
        Ok(match self {
            ControllerConfig::Pinv(c) => Box::new(c.builder(parts)?.build()?),
            ControllerConfig::Qp(c) => Box::new(c.builder(parts)?.build()?),
            ControllerConfig::Decomposed(c) => Box::new(c.builder(parts)?.build()?),
        })
    }
}

impl PinvConfig {
    /// The pseudo-inverse builder of this configuration.
    pub(crate) fn builder<'r>(&self, parts: &Parts<'r>) -> Result<PinvBuilder<'r>> {
        Ok(PinvController::builder(parts.robot)
            .task(parts.task.clone())
            .criteria(parts.criteria.to_vec())
            .obstacles(parts.obstacles.to_vec())
            .pseudo_inverse(match self.pseudo_inverse.unwrap_or_default() {
                PinvKind::Exact => PseudoInverse::Exact,
                PinvKind::Damped => PseudoInverse::Damped {
                    mu: self.damping.ok_or_else(|| {
                        Error::param("controller.damping", "required with pseudo_inverse = \"damped\"")
                    })?,
                },
                PinvKind::Adaptive => PseudoInverse::Adaptive {
                    eps_sigma: self.eps_sigma.unwrap_or(0.05),
                    mu_max: self.mu_max.unwrap_or(0.05),
                },
            })
            .null_space_norm_max(
                self.null_space_norm_max
                    .unwrap_or(PinvSettings::DEFAULT_NULL_SPACE_NORM_MAX),
            ))
    }
}

impl QpConfig {
    /// The pseudo-inverse side of `tandem compare` (damped without a
    /// `damping` uses μ = 0.05).
    pub(crate) fn pinv_builder<'r>(&self, parts: &Parts<'r>) -> Result<PinvBuilder<'r>> {
        let damped = self.pseudo_inverse == Some(PinvKind::Damped);
        PinvConfig {
            pseudo_inverse: self.pseudo_inverse,
            damping: self.damping.or(damped.then(crate::control::pinv_fallback_mu)),
            eps_sigma: self.eps_sigma,
            mu_max: self.mu_max,
            null_space_norm_max: self.null_space_norm_max,
            criteria: Vec::new(),
        }
        .builder(parts)
    }

    /// The QP builder of this configuration (`simulation.dt` is the period
    /// of the acceleration limit and the unit of the stuck window).
    pub(crate) fn builder<'r>(&self, parts: &Parts<'r>) -> Result<QpBuilder<'r>> {
        let robot = parts.robot;
        let mut b = QpController::builder(robot)
            .task(parts.task.clone())
            .criteria(parts.criteria.to_vec())
            .obstacles(parts.obstacles.to_vec())
            .soft_task(self.task.unwrap_or_default() == TaskMode::Soft)
            // simulation.dt is the control period: the next-step distance
            // check integrates each command over it.
            .control_period(parts.dt);
        if let Some(w) = self.slack_weight {
            b = b.slack_weight(w);
        }
        if let Some(w) = &self.weights {
            b = b.weights(w.clone());
        }
        if self.velocity_max.is_some() || self.velocity_min.is_some() {
            let v = &b.current_settings().velocity;
            let upper = self.velocity_max.clone().unwrap_or_else(|| v.upper.clone());
            let lower = match (&self.velocity_min, &self.velocity_max) {
                (Some(lo), _) => lo.clone(),
                (None, Some(hi)) => hi.iter().map(|x| -x).collect(),
                (None, None) => v.lower.clone(),
            };
            b = b.velocity_bounds(lower, upper);
        }
        if let Some(w) = self.wheel_speed_max {
            b = b.wheel_speed_max(Some(w));
        }
        if self.acceleration_limits == Some(true) {
            b = b.robot_acceleration_limits(parts.dt);
        }
        if let Some(a) = &self.acceleration_max {
            let v = a.values();
            let max = if v.len() == 1 { vec![v[0]; robot.n_u()] } else { v };
            b = b.acceleration_limit(max, parts.dt);
        }
        if let Some(j) = &self.joint_limits {
            let own = crate::control::QpSettings::joint_damper(robot, j.influence, j.stopping, j.gain.unwrap_or(1.0));
            b = b.joint_limit_damper(JointLimitDamper {
                min: j.q_min.clone().unwrap_or(own.min.clone()),
                max: j.q_max.clone().unwrap_or(own.max.clone()),
                ..own
            });
        }
        if let Some(o) = &self.obstacle_dampers {
            b = b.obstacle_dampers(o.influence, o.stopping, o.gain.unwrap_or(1.0));
            if let Some(k) = o.max_rows {
                b = b.obstacle_rows(k);
            }
        }
        if let Some(sv) = &self.solver {
            let mut s: SolverSettings = b.current_settings().solver;
            if let Some(t) = sv.tolerance {
                s.tol_gap_abs = t;
                s.tol_gap_rel = t;
                s.tol_feas = t;
            }
            if let Some(m) = sv.max_iter {
                s.max_iter = m;
            }
            if let Some(t) = sv.time_limit {
                s.time_limit = t;
            }
            if let Some(e) = sv.equilibrate {
                s.equilibrate = e;
            }
            if let Some(r) = sv.iterative_refinement {
                s.iterative_refinement = r;
            }
            if let Some(bk) = sv.backend {
                s.backend = match bk {
                    BackendSpec::ActiveSet => Backend::ActiveSet,
                    BackendSpec::Clarabel => Backend::Clarabel,
                };
            }
            b = b.solver(s);
        }
        let mut stuck = StuckDetection {
            window: ((1.0 / parts.dt).round() as usize).max(1),
            ..StuckDetection::default()
        };
        if let Some(st) = &self.stuck {
            if let Some(w) = st.window {
                positive("controller.stuck.window", w, None)?;
                stuck.window = ((w / parts.dt).round() as usize).max(1);
            }
            if let Some(v) = st.min_decrease {
                stuck.min_decrease = v;
            }
            if let Some(v) = st.min_error {
                stuck.min_error = v;
            }
        }
        let ao = robot.arm_offset();
        for t in &self.tasks {
            let task: Box<dyn crate::control::QpTask> = match t {
                QpTaskSpec::Planner {
                    heading,
                    preferred_arm,
                    rows,
                    gain,
                    weight,
                } => {
                    let qa0 = preferred_arm.clone().unwrap_or_else(|| parts.q0[ao..].to_vec());
                    Box::new(crate::control::tasks::PlannerTask::new(
                        robot,
                        heading_law(heading),
                        &qa0,
                        (*rows).into(),
                        *gain,
                        *weight,
                    )?)
                }
                QpTaskSpec::TrackedPlanner {
                    heading,
                    preferred_arm,
                    gain_k,
                    weight,
                } => {
                    let qa0 = preferred_arm.clone().unwrap_or_else(|| parts.q0[ao..].to_vec());
                    Box::new(crate::control::tasks::TrackedPlannerTask::new(
                        robot,
                        heading_law(heading),
                        &qa0,
                        gain_k.unwrap_or([1.0; 3]),
                        *weight,
                    )?)
                }
                QpTaskSpec::PlatformPose {
                    pose,
                    rows,
                    gain,
                    weight,
                } => Box::new(crate::control::tasks::PlatformPoseTask::new(
                    robot,
                    (*rows).into(),
                    nalgebra::Vector3::from(*pose),
                    *gain,
                    *weight,
                )?),
                QpTaskSpec::Posture { target, gain, weight } => Box::new(crate::control::tasks::PostureTask::new(
                    robot,
                    target.clone().unwrap_or_else(|| parts.q0[ao..].to_vec()),
                    *gain,
                    *weight,
                )?),
            };
            b = b.add_boxed_task(task);
        }
        if self.priorities == Some(PrioritiesSpec::Strict) {
            b = b.priorities(crate::control::Priorities::Strict);
        }
        Ok(b.stuck_detection(stuck))
    }

    fn validate(&self, robot: &MobileManipulator) -> Result<()> {
        let (nu, na) = (robot.n_u(), robot.arm().dof());
        if let Some(v) = self.slack_weight {
            positive("controller.slack_weight", v, None)?;
        }
        if let Some(v) = self.wheel_speed_max {
            positive("controller.wheel_speed_max", v, None)?;
        }
        if let Some(w) = &self.weights {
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
        for (name, v) in [
            ("velocity_max", &self.velocity_max),
            ("velocity_min", &self.velocity_min),
        ] {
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
        if let Some(v) = &self.velocity_max
            && let Some(i) = v.iter().position(|x| *x < 0.0)
        {
            return Err(Error::param(
                format!("controller.velocity_max[{i}]"),
                format!("must be ≥ 0, got {}", v[i]),
            ));
        }
        if let Some(v) = &self.velocity_min
            && let Some(i) = v.iter().position(|x| *x > 0.0)
        {
            return Err(Error::param(
                format!("controller.velocity_min[{i}]"),
                format!("must be ≤ 0, got {}", v[i]),
            ));
        }
        if let Some(a) = &self.acceleration_max {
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
        if let Some(j) = &self.joint_limits {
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
        if let Some(o) = &self.obstacle_dampers {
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
        if let Some(t) = self.solver.as_ref().and_then(|s| s.tolerance)
            && !(t.is_finite() && t > 0.0)
        {
            return Err(Error::param(
                "controller.solver.tolerance",
                format!("must be positive and finite, got {t}"),
            ));
        }
        if let Some(st) = &self.stuck {
            if let Some(w) = st.window {
                positive("controller.stuck.window", w, None)?;
            }
            if let Some(v) = st.min_decrease
                && !(v.is_finite() && (0.0..1.0).contains(&v))
            {
                return Err(Error::param(
                    "controller.stuck.min_decrease",
                    format!("must be in [0, 1), got {v}"),
                ));
            }
            if let Some(v) = st.min_error {
                non_negative("controller.stuck.min_error", v)?;
            }
        }
        Ok(())
    }
}

impl DecomposedConfig {
    /// The decomposed builder of this configuration (q_a⁰ defaults to the
    /// initial arm posture).
    pub(crate) fn builder<'r>(&self, parts: &Parts<'r>) -> Result<DecomposedBuilder<'r>> {
        let gain = self.gain_k.unwrap_or([1.0; 3]);
        let mut b = DecomposedController::builder(parts.robot)
            .task(parts.task.clone())
            .obstacles(parts.obstacles.to_vec());
        b = match self.platform_tracker.unwrap_or_default() {
            TrackerKind::Transverse => {
                let eps1 = self
                    .eps1
                    .ok_or_else(|| Error::param("controller.eps1", "required with the transverse tracker"))?;
                let eps2 = self
                    .eps2
                    .ok_or_else(|| Error::param("controller.eps2", "required with the transverse tracker"))?;
                b.transverse(eps1, eps2, gain)
            }
            TrackerKind::Feasible => b.feasible_tracker(gain),
        };
        let heading = heading_law(&self.heading);
        let ao = parts.robot.arm_offset();
        Ok(b.heading(heading)
            .preferred_arm(self.preferred_arm.clone().unwrap_or_else(|| parts.q0[ao..].to_vec()))
            .centring_gain(self.centring_gain.unwrap_or(0.0))
            .alpha0(self.alpha0.unwrap_or(0.0)))
    }

    fn validate(&self, robot: &MobileManipulator) -> Result<()> {
        let na = robot.arm().dof();
        let transverse = self.platform_tracker.unwrap_or_default() == TrackerKind::Transverse;
        for (name, v) in [("eps1", self.eps1), ("eps2", self.eps2)] {
            if v.is_some() && !transverse {
                return Err(Error::param(
                    format!("controller.{name}"),
                    "applies only with platform_tracker = \"transverse\"",
                ));
            }
            if let Some(v) = v {
                positive(&format!("controller.{name}"), v, None)?;
            }
        }
        if let Some(v) = self.centring_gain {
            non_negative("controller.centring_gain", v)?;
        }
        if let Some(a) = self.alpha0 {
            finite("controller.alpha0", a)?;
        }
        if let Some(k) = &self.gain_k {
            for (i, v) in k.iter().enumerate() {
                positive(&format!("controller.gain_k[{i}]"), *v, None)?;
            }
        }
        if let Some(p) = &self.preferred_arm {
            if p.len() != na {
                return Err(Error::DimensionMismatch {
                    what: "controller.preferred_arm".into(),
                    expected: na,
                    got: p.len(),
                });
            }
            finite_all("controller.preferred_arm", p)?;
        }
        match &self.heading {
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
        Ok(())
    }
}
