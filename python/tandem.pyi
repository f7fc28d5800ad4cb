"""Type stubs of the `tandem` extension module (python/src/*.rs).

Arrays are float64 numpy arrays; array-like inputs (lists, tuples, integer
or float32 arrays) are converted to float64. Shapes are given in the
docstrings: nq = Robot.nq, n_eta = Robot.n_eta (Δm), n_u = Robot.n_u (ΔM),
n_a = Robot.n_joints.
"""

import os
from typing import Any, Literal, Sequence, TypedDict, Union

import numpy as np
import numpy.typing as npt

__version__: str

ArrayLike = npt.ArrayLike
F64Array = npt.NDArray[np.float64]
PathLike = Union[str, os.PathLike[str]]
TaskRowsName = Literal["position", "pose", "planar", "planar_position"]
MeasureName = Literal["whole", "arm", "product"]
BodySpec = Union[int, str]

# ---------------------------------------------------------------------------
# Errors

class Error(Exception):
    """Base class of every exception raised by tandem."""

class ValidationError(Error, ValueError):
    """Bad input: a wrong value, shape, length or key (``field``, ``path``)."""

    field: str | None
    path: str | None

class InvalidTypeError(ValidationError, TypeError):
    """An argument of the wrong type or dtype."""

class ParseError(ValidationError):
    """A robot, scenario or URDF file that is not valid."""

class ModelError(ValidationError):
    """A robot model that cannot be built (links, chain, joints)."""

class FileError(Error, OSError):
    """A file or folder that cannot be read or written."""

    path: str | None

class UnknownObstacleError(Error, LookupError):
    """An obstacle handle that is not in its world."""

class CollisionError(Error):
    """A distance query failed."""

class SolverError(Error):
    """A QP solver could not be set up."""

class RunFailedError(Error):
    """A simulation run failed."""

class InternalError(Error):
    """An internal error of tandem (a caught panic)."""

# ---------------------------------------------------------------------------
# Robots and kinematics

class JointLimits(TypedDict):
    q_min: F64Array
    q_max: F64Array
    qd_max: F64Array

class Robot:
    """A wheeled mobile manipulator: platform, mount and serial arm."""

    @staticmethod
    def builtin(name: str) -> Robot: ...
    @staticmethod
    def from_file(path: PathLike) -> Robot: ...
    @staticmethod
    def load(spec: str) -> Robot: ...
    @staticmethod
    def from_dict(tables: dict[str, Any], base_dir: PathLike | None = None) -> Robot: ...
    @staticmethod
    def from_urdf(
        path: PathLike,
        base_link: str,
        ee_link: str,
        *,
        platform: dict[str, Any] | None = None,
        mount_xyz: ArrayLike | None = None,
        mount_rpy: ArrayLike | None = None,
        tool_xyz: ArrayLike | None = None,
        tool_rpy: ArrayLike | None = None,
        name: str | None = None,
    ) -> Robot: ...
    @property
    def name(self) -> str: ...
    @property
    def nq(self) -> int: ...
    @property
    def n_eta(self) -> int: ...
    @property
    def n_u(self) -> int: ...
    @property
    def n_joints(self) -> int: ...
    @property
    def delta_m(self) -> int: ...
    @property
    def delta_s(self) -> int: ...
    @property
    def platform_class(self) -> str: ...
    @property
    def mobile(self) -> bool: ...
    @property
    def arm_offset(self) -> int: ...
    @property
    def steering_offset(self) -> int: ...
    @property
    def q_names(self) -> list[str]: ...
    @property
    def eta_names(self) -> list[str]: ...
    @property
    def u_names(self) -> list[str]: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def joint_kinds(self) -> list[Literal["revolute", "prismatic"]]: ...
    @property
    def joint_limits(self) -> JointLimits:
        """Arrays of shape (n_a,): q_min, q_max (±inf = none), qd_max."""
    @property
    def platform_limits(self) -> dict[str, Any]: ...
    @property
    def velocity_bounds(self) -> tuple[F64Array, F64Array]:
        """(lower, upper), shape (n_u,) each: a QP's default velocity box."""
    @property
    def links(self) -> tuple[str, str]:
        """(base link, EE link)."""
    @property
    def mount(self) -> F64Array:
        """4 × 4: the arm base in the platform frame."""
    def qdot(self, q: ArrayLike, u: ArrayLike) -> F64Array:
        """q̇ = S(q) u, shape (nq,)."""
    def configuration_map(self, q: ArrayLike) -> F64Array:
        """S(q), shape (nq, n_u)."""
    def integrate(self, q: ArrayLike, u: ArrayLike, dt: float, out: F64Array | None = None) -> F64Array:
        """q after dt with u held (zero-order hold), shape (nq,)."""
    def nonholonomic_residual(self, q: ArrayLike, qdot: ArrayLike) -> float: ...
    def kinematics(self, q: ArrayLike | None = None) -> Kinematics: ...
    def describe(self) -> str: ...

class Kinematics:
    """Frames, EE pose, J̄ (6 × n_eta, world frame, linear rows first),
    derivatives, point Jacobians and manipulability at one configuration."""

    def __init__(self, robot: Robot, q: ArrayLike | None = None) -> None: ...
    def update(self, q: ArrayLike) -> None: ...
    @property
    def robot(self) -> Robot: ...
    @property
    def q(self) -> F64Array: ...
    @property
    def ee_pose(self) -> F64Array:
        """4 × 4 homogeneous, world frame."""
    @property
    def ee_position(self) -> F64Array:
        """(3,), m."""
    @property
    def ee_rotation(self) -> F64Array:
        """(3, 3)."""
    @property
    def platform_pose(self) -> F64Array:
        """4 × 4."""
    @property
    def jacobian(self) -> F64Array:
        """J̄: (6, n_eta), rows (vx, vy, vz, ωx, ωy, ωz), columns in η order."""
    def task_jacobian(self, rows: TaskRowsName) -> F64Array:
        """(m, n_eta)."""
    def jacobian_derivative(self, k: int) -> F64Array:
        """∂J̄/∂q_k: (6, n_eta)."""
    @property
    def platform_velocity_map(self) -> F64Array:
        """R3(θ)Σ(β_s): (3, δ_m)."""
    def body_frame(self, body: BodySpec) -> F64Array:
        """4 × 4; body: "platform", an arm body index or "link<i>"."""
    def body_point(self, body: BodySpec, point: ArrayLike) -> F64Array: ...
    def joint_axis(self, i: int) -> tuple[F64Array, F64Array]: ...
    def point_jacobian(self, body: BodySpec, point: ArrayLike) -> F64Array:
        """(3, n_eta): ṗ = J̄_pt η for a point fixed to body, now at point."""
    def manipulability(self, rows: TaskRowsName = "position", measure: MeasureName = "whole") -> float: ...
    def arm_manipulability(self, rows: TaskRowsName = "position") -> float: ...
    def manipulability_gradient(
        self, rows: TaskRowsName = "position", measure: MeasureName = "whole"
    ) -> tuple[float, F64Array]:
        """(value, ∇_q of shape (nq,))."""

def builtin_robots() -> list[tuple[str, str]]: ...
def rpy_to_matrix(rpy: ArrayLike) -> F64Array: ...

# ---------------------------------------------------------------------------
# What a controller is built from

class Target:
    """The EE target of one cycle (world frame)."""

    def __init__(
        self,
        position: ArrayLike,
        velocity: ArrayLike | None = None,
        rotation: ArrayLike | None = None,
        angular_velocity: ArrayLike | None = None,
        acceleration: ArrayLike | None = None,
    ) -> None: ...
    @staticmethod
    def at(position: ArrayLike) -> Target: ...
    @staticmethod
    def pose(position: ArrayLike, rotation: ArrayLike) -> Target: ...
    def with_velocity(self, velocity: ArrayLike) -> Target: ...
    def with_angular_velocity(self, angular_velocity: ArrayLike) -> Target: ...
    def with_acceleration(self, acceleration: ArrayLike) -> Target: ...
    position: F64Array
    velocity: F64Array
    rotation: F64Array
    angular_velocity: F64Array
    acceleration: F64Array

TargetLike = Union[Target, ArrayLike]

class Task:
    """An EE task: rows and gains (1/s)."""

    def __init__(
        self,
        rows: TaskRowsName = "position",
        gain: float | ArrayLike | None = None,
        orientation_gain: float | None = None,
    ) -> None: ...
    @property
    def rows(self) -> str: ...
    @property
    def dim(self) -> int: ...
    @property
    def gain_range(self) -> tuple[float, float]: ...
    @property
    def orientation_gain(self) -> float: ...

class Criterion:
    @staticmethod
    def joint_centering(gain: float, target: ArrayLike, range: ArrayLike) -> Criterion: ...
    @staticmethod
    def manipulability(gain: float, measure: MeasureName = "whole", rows: TaskRowsName = "position") -> Criterion: ...
    @staticmethod
    def obstacle(gain: float, influence_distance: float) -> Criterion: ...

class Obstacle:
    @staticmethod
    def ball(
        radius: float,
        position: ArrayLike | None = None,
        *,
        rotation: ArrayLike | None = None,
        rpy: ArrayLike | None = None,
        velocity: ArrayLike | None = None,
        name: str = "ball",
    ) -> Obstacle: ...
    @staticmethod
    def cuboid(
        half_extents: ArrayLike,
        position: ArrayLike | None = None,
        *,
        rotation: ArrayLike | None = None,
        rpy: ArrayLike | None = None,
        velocity: ArrayLike | None = None,
        name: str = "cuboid",
    ) -> Obstacle: ...
    @staticmethod
    def capsule(
        half_height: float,
        radius: float,
        position: ArrayLike | None = None,
        *,
        rotation: ArrayLike | None = None,
        rpy: ArrayLike | None = None,
        velocity: ArrayLike | None = None,
        name: str = "capsule",
    ) -> Obstacle: ...
    @staticmethod
    def cylinder(
        half_height: float,
        radius: float,
        position: ArrayLike | None = None,
        *,
        rotation: ArrayLike | None = None,
        rpy: ArrayLike | None = None,
        velocity: ArrayLike | None = None,
        name: str = "cylinder",
    ) -> Obstacle: ...
    @staticmethod
    def convex(
        points: ArrayLike,
        position: ArrayLike | None = None,
        *,
        rotation: ArrayLike | None = None,
        rpy: ArrayLike | None = None,
        velocity: ArrayLike | None = None,
        name: str = "convex",
    ) -> Obstacle: ...
    @staticmethod
    def half_space(
        normal: ArrayLike,
        position: ArrayLike | None = None,
        *,
        rotation: ArrayLike | None = None,
        rpy: ArrayLike | None = None,
        velocity: ArrayLike | None = None,
        name: str = "half_space",
    ) -> Obstacle: ...
    @property
    def name(self) -> str: ...
    @property
    def shape(self) -> dict[str, Any]: ...
    @property
    def pose(self) -> F64Array: ...
    @property
    def position(self) -> F64Array: ...
    @property
    def velocity(self) -> F64Array: ...

class Heading:
    @staticmethod
    def tangent() -> Heading: ...
    @staticmethod
    def constant(angle: float) -> Heading: ...
    @staticmethod
    def facing(point: ArrayLike, min_distance: float = 0.1) -> Heading: ...

HeadingLike = Union[Heading, Literal["tangent"], float]

class _ContractTask:
    @property
    def name(self) -> str: ...
    @property
    def dim(self) -> int: ...
    @property
    def gain(self) -> float: ...
    @property
    def weight(self) -> float: ...

class PlatformPoseTask(_ContractTask):
    def __init__(
        self,
        robot: Robot,
        pose: ArrayLike,
        gain: float,
        weight: float,
        rows: Literal["pose", "position", "heading"] = "pose",
    ) -> None: ...
    def set_target(self, pose: ArrayLike, rate: ArrayLike | None = None) -> None: ...
    pose: F64Array
    rate: F64Array

class PostureTask(_ContractTask):
    def __init__(self, robot: Robot, posture: ArrayLike, gain: float, weight: float) -> None: ...
    posture: F64Array

class PlannerTask(_ContractTask):
    def __init__(
        self,
        robot: Robot,
        preferred_arm: ArrayLike,
        gain: float,
        weight: float,
        heading: HeadingLike | None = None,
        rows: Literal["pose", "position", "heading"] = "pose",
    ) -> None: ...

class TrackedPlannerTask(_ContractTask):
    def __init__(
        self,
        robot: Robot,
        preferred_arm: ArrayLike,
        weight: float,
        gain_k: ArrayLike | None = None,
        heading: HeadingLike | None = None,
    ) -> None: ...

class EeTask(_ContractTask):
    def __init__(self, robot: Robot, task: Task, weight: float) -> None: ...

ContractTask = Union[PlatformPoseTask, PostureTask, PlannerTask, TrackedPlannerTask, EeTask]

class Limit:
    @staticmethod
    def velocity_box(robot: Robot, lower: ArrayLike, upper: ArrayLike) -> Limit: ...
    @staticmethod
    def wheel_speed(robot: Robot, max: float) -> Limit: ...
    @staticmethod
    def joint_dampers(
        robot: Robot,
        influence: float,
        stopping: float,
        gain: float,
        q_min: ArrayLike | None = None,
        q_max: ArrayLike | None = None,
    ) -> Limit: ...
    @staticmethod
    def obstacle_dampers(influence: float, stopping: float, gain: float, rows: int) -> Limit: ...
    @property
    def rows(self) -> int: ...
    @property
    def name(self) -> str: ...

# ---------------------------------------------------------------------------
# Controllers

class Certificate:
    PRIMAL_TOLERANCE: float
    DUAL_TOLERANCE: float
    STATIONARITY_TOLERANCE: float
    COMPLEMENTARITY_TOLERANCE: float
    @property
    def primal(self) -> float: ...
    @property
    def equality(self) -> float: ...
    @property
    def dual(self) -> float: ...
    @property
    def stationarity(self) -> float: ...
    @property
    def complementarity(self) -> float: ...
    def feasible(self) -> bool: ...
    def certified(self) -> bool: ...
    def as_dict(self) -> dict[str, float]: ...

StatusName = Literal[
    "exact",
    "damped",
    "safe_stop",
    "solved",
    "feasible_uncertified",
    "fallback_soft_task",
    "fallback_no_acceleration_limit",
    "fallback_relaxed_dampers",
    "fallback_box_only",
    "fallback_damped_pinv",
    "fallback_safe_stop",
]

class Command:
    """The output of one control cycle."""

    @property
    def u(self) -> F64Array:
        """u = (η, ζ): (n_u,)."""
    @property
    def eta(self) -> F64Array: ...
    @property
    def zeta(self) -> F64Array: ...
    @property
    def status(self) -> StatusName: ...
    @property
    def status_detail(self) -> str: ...
    @property
    def is_safe_stop(self) -> bool: ...
    @property
    def fallback(self) -> str | None: ...
    @property
    def fallback_reason(self) -> str | None: ...
    @property
    def unmet(self) -> list[str]: ...
    @property
    def damping(self) -> float | None: ...
    @property
    def error_norm(self) -> float: ...
    @property
    def manipulability(self) -> float: ...
    @property
    def arm_manipulability(self) -> float: ...
    @property
    def min_distance(self) -> float | None: ...
    @property
    def criterion(self) -> float: ...
    @property
    def reference_lateral_velocity(self) -> float | None: ...
    @property
    def solver_iterations(self) -> int | None: ...
    @property
    def certificate(self) -> Certificate | None: ...
    @property
    def stuck(self) -> bool: ...
    @property
    def task_errors(self) -> F64Array: ...
    @property
    def state_rate(self) -> F64Array: ...
    def diagnostics(self) -> dict[str, Any]: ...

class ObstacleHandle:
    def set_pose(self, position: ArrayLike, rotation: ArrayLike | None = None, rpy: ArrayLike | None = None) -> None: ...
    def set_velocity(self, velocity: ArrayLike) -> None: ...
    def remove(self) -> None: ...
    @property
    def obstacle(self) -> Obstacle: ...
    @property
    def pose(self) -> F64Array: ...
    @property
    def alive(self) -> bool: ...
    @property
    def id(self) -> int: ...
    @property
    def name(self) -> str: ...
    @property
    def shape(self) -> dict[str, Any]: ...

class World:
    def add(self, obstacle: Obstacle) -> ObstacleHandle: ...
    def remove(self, handle: ObstacleHandle) -> None: ...
    def clear(self) -> None: ...
    def handles(self) -> list[ObstacleHandle]: ...
    def obstacles(self) -> list[Obstacle]: ...
    @property
    def min_distance(self) -> float | None: ...
    def distances(self) -> list[dict[str, Any]]: ...
    def __len__(self) -> int: ...

class Controller:
    """Base class of the three controllers (not constructible)."""

    def step(self, q: ArrayLike, target: TargetLike) -> Command: ...
    def control(self, q: ArrayLike, target: TargetLike) -> Command: ...
    def commit(self, u: ArrayLike) -> None: ...
    @property
    def name(self) -> str: ...
    @property
    def robot(self) -> Robot: ...
    state: F64Array
    @property
    def world(self) -> World: ...

class PinvBuilder:
    def task(self, task: Task) -> PinvBuilder: ...
    def criteria(self, criteria: Sequence[Criterion]) -> PinvBuilder: ...
    def criterion(self, criterion: Criterion) -> PinvBuilder: ...
    def obstacles(self, obstacles: Sequence[Obstacle]) -> PinvBuilder: ...
    def obstacle(self, obstacle: Obstacle) -> PinvBuilder: ...
    def pseudo_inverse(
        self,
        kind: Literal["exact", "damped", "adaptive"],
        mu: float | None = None,
        eps_sigma: float = 0.05,
        mu_max: float = 0.05,
    ) -> PinvBuilder: ...
    def null_space_norm_max(self, max: float) -> PinvBuilder: ...
    def build(self) -> PinvController: ...

class PinvController(Controller):
    def __init__(
        self,
        robot: Robot,
        *,
        task: Task | None = None,
        criteria: Sequence[Criterion] | None = None,
        obstacles: Sequence[Obstacle] | None = None,
        pseudo_inverse: Literal["exact", "damped", "adaptive"] = "exact",
        mu: float | None = None,
        eps_sigma: float = 0.05,
        mu_max: float = 0.05,
        null_space_norm_max: float | None = None,
    ) -> None: ...
    @staticmethod
    def builder(robot: Robot) -> PinvBuilder: ...

DamperSpec = Union[tuple[float, float, float], dict[str, Any]]

class QpBuilder:
    def task(self, task: Task) -> QpBuilder: ...
    def criteria(self, criteria: Sequence[Criterion]) -> QpBuilder: ...
    def criterion(self, criterion: Criterion) -> QpBuilder: ...
    def obstacles(self, obstacles: Sequence[Obstacle]) -> QpBuilder: ...
    def obstacle(self, obstacle: Obstacle) -> QpBuilder: ...
    def soft_task(self, soft: bool) -> QpBuilder: ...
    def slack_weight(self, weight: float) -> QpBuilder: ...
    def weights(self, weights: ArrayLike) -> QpBuilder: ...
    def velocity_bounds(self, lower: ArrayLike, upper: ArrayLike) -> QpBuilder: ...
    def velocity_max(self, max: ArrayLike) -> QpBuilder: ...
    def wheel_speed_max(self, max: float | None) -> QpBuilder: ...
    def joint_limit_dampers(
        self,
        influence: float,
        stopping: float,
        gain: float = 1.0,
        q_min: ArrayLike | None = None,
        q_max: ArrayLike | None = None,
    ) -> QpBuilder: ...
    def obstacle_dampers(self, influence: float, stopping: float, gain: float = 1.0) -> QpBuilder: ...
    def obstacle_rows(self, k: int) -> QpBuilder: ...
    def acceleration_limit(self, max: float | ArrayLike, period: float) -> QpBuilder: ...
    def backend(self, backend: Literal["active_set", "clarabel"]) -> QpBuilder: ...
    def solver(
        self,
        *,
        backend: Literal["active_set", "clarabel"] = ...,
        tolerance: float = ...,
        max_iter: int = ...,
        time_limit: float = ...,
        equilibrate: bool = ...,
        iterative_refinement: bool = ...,
    ) -> QpBuilder: ...
    def fallback_damping(self, mu: float) -> QpBuilder: ...
    def stuck_detection(self, window: int = 100, min_decrease: float = 0.01, min_error: float = 1e-3) -> QpBuilder: ...
    def add_task(self, task: ContractTask) -> QpBuilder: ...
    def add_limit(self, limit: Limit) -> QpBuilder: ...
    def priorities(self, priorities: Literal["weighted", "strict"]) -> QpBuilder: ...
    def settings(self) -> dict[str, Any]: ...
    def build(self) -> QpController: ...

class QpController(Controller):
    """The certified QP (see help(tandem.QpController))."""

    def __init__(
        self,
        robot: Robot,
        *,
        task: Task | None = None,
        criteria: Sequence[Criterion] | None = None,
        obstacles: Sequence[Obstacle] | None = None,
        soft_task: bool | None = None,
        slack_weight: float | None = None,
        weights: ArrayLike | None = None,
        velocity_bounds: tuple[ArrayLike, ArrayLike] | None = None,
        velocity_max: ArrayLike | None = None,
        wheel_speed_max: float | None = None,
        joint_limit_dampers: DamperSpec | None = None,
        obstacle_dampers: DamperSpec | None = None,
        obstacle_rows: int | None = None,
        acceleration_limit: tuple[float | ArrayLike, float] | None = None,
        backend: Literal["active_set", "clarabel"] | None = None,
        solver: dict[str, Any] | None = None,
        fallback_damping: float | None = None,
        stuck_detection: dict[str, Any] | None = None,
        tasks: Sequence[ContractTask] | None = None,
        limits: Sequence[Limit] | None = None,
        priorities: Literal["weighted", "strict"] | None = None,
    ) -> None: ...
    @staticmethod
    def builder(robot: Robot) -> QpBuilder: ...
    @property
    def settings(self) -> dict[str, Any]: ...
    @property
    def n_inequalities(self) -> int: ...
    def inequalities(self) -> tuple[F64Array, F64Array]:
        """(G of shape (n_in, n_u), h of shape (n_in,)) of the last cycle."""
    @property
    def certificate(self) -> Certificate: ...
    def recertify(self) -> Certificate: ...
    @property
    def solved_by(self) -> Literal["closed_form", "active_set", "clarabel", "fallback"]: ...
    @property
    def clarabel_called(self) -> bool: ...
    @property
    def max_violation(self) -> float: ...
    @property
    def active_dampers(self) -> int: ...
    @property
    def binding_dampers(self) -> int: ...

class DecomposedBuilder:
    def task(self, task: Task) -> DecomposedBuilder: ...
    def obstacles(self, obstacles: Sequence[Obstacle]) -> DecomposedBuilder: ...
    def transverse(self, eps1: float, eps2: float, gain: ArrayLike | None = None) -> DecomposedBuilder: ...
    def feasible_tracker(self, gain: ArrayLike) -> DecomposedBuilder: ...
    def heading(self, heading: HeadingLike) -> DecomposedBuilder: ...
    def preferred_arm(self, q_a: ArrayLike) -> DecomposedBuilder: ...
    def centring_gain(self, k_c: float) -> DecomposedBuilder: ...
    def alpha0(self, alpha0: float) -> DecomposedBuilder: ...
    def build(self) -> DecomposedController: ...

class DecomposedController(Controller):
    def __init__(
        self,
        robot: Robot,
        *,
        task: Task | None = None,
        obstacles: Sequence[Obstacle] | None = None,
        tracker: Literal["transverse", "feasible"] = "transverse",
        eps1: float = 0.15,
        eps2: float = 0.3,
        gain_k: ArrayLike | None = None,
        heading: HeadingLike | None = None,
        preferred_arm: ArrayLike | None = None,
        centring_gain: float = 0.0,
        alpha0: float = 0.0,
    ) -> None: ...
    @staticmethod
    def builder(robot: Robot) -> DecomposedBuilder: ...
    @property
    def platform_reference(self) -> F64Array: ...
    @property
    def lateral_reference_velocity(self) -> float: ...

# ---------------------------------------------------------------------------
# Scenarios and campaigns

class Scenario:
    def __init__(self, path: PathLike) -> None: ...
    @staticmethod
    def builtin(name: str) -> Scenario: ...
    @staticmethod
    def from_toml(text: str, base_dir: PathLike | None = None, name: str = "scenario") -> Scenario: ...
    @property
    def name(self) -> str: ...
    @property
    def description(self) -> str: ...
    @property
    def robot(self) -> Robot: ...
    @property
    def q0(self) -> F64Array: ...
    @property
    def task(self) -> Task: ...
    @property
    def dt(self) -> float: ...
    @property
    def duration(self) -> float: ...
    @property
    def n_steps(self) -> int: ...
    @property
    def integrator(self) -> Literal["rk4", "zoh"]: ...
    @property
    def controller_kind(self) -> Literal["pinv", "qp", "decomposed"]: ...
    @property
    def warnings(self) -> list[str]: ...
    @property
    def obstacles(self) -> list[Obstacle]: ...
    def target(self, t: float) -> Target: ...
    def controller(self) -> PinvController | QpController | DecomposedController: ...
    def pinv_controller(self) -> PinvController: ...
    def qp_controller(self) -> QpController: ...

ScenarioLike = Union[Scenario, PathLike]

class RunResult(TypedDict):
    summary: dict[str, Any]
    failed: bool
    trajectory: dict[str, npt.NDArray[Any]] | None
    columns: dict[str, list[str]]
    warnings: list[str]
    out: str | None

def run(
    scenario: ScenarioLike, out: PathLike | None = None, *, force: bool = False, trajectory: bool = True
) -> RunResult:
    """Runs a scenario with the GIL released; see help(tandem.run)."""

def compare(
    scenarios: ScenarioLike | Sequence[ScenarioLike],
    out: PathLike | None = None,
    *,
    force: bool = False,
    trajectory: bool = True,
) -> dict[str, Any]:
    """{"runs": {label: RunResult + violations, scenario}, "table", "out"}."""

def stress(
    robot: str,
    runs: int = 200,
    seed: int = 1,
    *,
    shard: tuple[int, int] | str | None = None,
    jobs: int = 0,
    out: PathLike | None = None,
    force: bool = False,
) -> dict[str, Any]: ...
def merge_stress(
    reports: Sequence[dict[str, Any] | PathLike], out: PathLike | None = None, *, force: bool = False
) -> dict[str, Any]: ...
def stress_replay(robot: str, seed: int) -> dict[str, Any]: ...
def _rust_step_times(controller: Controller, qs: ArrayLike, targets: ArrayLike) -> F64Array: ...
def _panic_for_tests(message: str) -> None: ...
