//! The controllers, their builders, their commands and their worlds of
//! obstacles.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::control::{
    Criterion, Obstacle, Task, heading_arg, joint_damper, limit_box, shape_dict, target_arg, task_box,
};
use crate::convert::{arr1, arr2_rows, bounds, floats, homogeneous, pose, vec3, vector};
use crate::errors::{Kind, core, guarded, internal, invalid, invalid_type, raise, to_py};
use crate::robot::Robot;
use tandem::collision::ObstacleId;
use tandem::control::{
    Backend, Certificate as CoreCertificate, ControlStatus, DecomposedController, Fallback, PinvController as CorePinv,
    Priorities, PseudoInverse, QpController as CoreQp, SolverSettings, StuckDetection,
};

/// A decomposed controller held by the binding (`Send`: platform trackers
/// are `Send`).
pub struct SendDecomposed(pub DecomposedController);

/// One of the three laws.
pub enum AnyController {
    Pinv(CorePinv),
    // Boxed: a QP controller is several kB, the other laws much less.
    Qp(Box<CoreQp>),
    Decomposed(SendDecomposed),
}

impl AnyController {
    fn as_dyn(&mut self) -> &mut dyn tandem::control::Controller {
        match self {
            AnyController::Pinv(c) => c,
            AnyController::Qp(c) => c.as_mut(),
            AnyController::Decomposed(c) => &mut c.0,
        }
    }

    fn as_ref(&self) -> &dyn tandem::control::Controller {
        match self {
            AnyController::Pinv(c) => c,
            AnyController::Qp(c) => c.as_ref(),
            AnyController::Decomposed(c) => &c.0,
        }
    }
}

/// A controller shared by its Python object, its world view and its
/// obstacle handles.
pub struct Shared {
    ctl: Mutex<AnyController>,
    /// Set when a call panicked: the controller's state is then unknown and
    /// every later call is refused.
    broken: AtomicBool,
}

impl Shared {
    fn lock(&self) -> PyResult<MutexGuard<'_, AnyController>> {
        if self.broken.load(Ordering::Relaxed) {
            return Err(raise(
                Kind::Internal,
                "this controller was stopped by an internal error in an earlier call; build a new one",
                None,
                None,
            ));
        }
        self.ctl.lock().map_err(|_| {
            raise(
                Kind::Internal,
                "this controller was stopped by an internal error in an earlier call; build a new one",
                None,
                None,
            )
        })
    }

    /// Runs `f` on the locked controller; a panic marks it broken.
    fn with<T>(&self, what: &str, f: impl FnOnce(&mut AnyController) -> PyResult<T>) -> PyResult<T> {
        let mut g = self.lock()?;
        match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(&mut g))) {
            Ok(r) => r,
            Err(payload) => {
                self.broken.store(true, Ordering::Relaxed);
                Err(internal(what, payload.as_ref()))
            }
        }
    }
}

/// The common interface of the three controllers (``PinvController``,
/// ``QpController``, ``DecomposedController``): one control cycle per call
/// of ``step(q, target)``, obstacles through ``world``.
///
/// * ``step(q, target)``: evaluates the law at the measured configuration
///   q (shape (nq,)) for the target (a ``Target`` or an EE position of
///   shape (3,)) and advances the controller's memory (the previous command
///   of acceleration limits, the progress monitor): one call per control
///   cycle, returning a ``Command``.
/// * ``control(q, target)``: evaluates without changing the memory (RK4
///   stages, what-ifs); ``commit(u)`` then advances it with the command
///   applied.
/// * ``world``: the obstacles the law sees; ``world.add(obstacle)`` returns
///   a handle with ``set_pose``, ``set_velocity`` and ``remove``.
///
/// A cycle's outcome is ``Command.status`` (``exact``, ``damped``,
/// ``solved``, ``feasible_uncertified``, ``distance_unproved``,
/// ``fallback_*``, ``safe_stop``);
/// misuse (wrong shapes, NaN in q or in the target) raises
/// ``tandem.ValidationError``. A controller is not meant to be stepped from
/// two threads at once; each thread should build its own.
#[pyclass(subclass, frozen, module = "tandem")]
pub struct Controller {
    shared: Arc<Shared>,
    robot: Py<Robot>,
    nq: usize,
    n_u: usize,
    n_eta: usize,
}

impl Controller {
    pub fn new(py: Python<'_>, robot: &Arc<tandem::MobileManipulator>, ctl: AnyController) -> PyResult<Self> {
        Ok(Controller {
            shared: Arc::new(Shared {
                ctl: Mutex::new(ctl),
                broken: AtomicBool::new(false),
            }),
            robot: Py::new(py, Robot { inner: robot.clone() })?,
            nq: robot.nq(),
            n_u: robot.n_u(),
            n_eta: robot.n_eta(),
        })
    }

    fn cycle(
        &self,
        py: Python<'_>,
        q: &Bound<'_, PyAny>,
        target: &Bound<'_, PyAny>,
        commit: bool,
    ) -> PyResult<Command> {
        let q = vector(q, "q", self.nq)?;
        let target = target_arg(target)?;
        let n_eta = self.n_eta;
        self.shared.with("Controller.step", |c| {
            let c = c.as_dyn();
            let r = if commit {
                c.step(&q, &target)
            } else {
                c.control(&q, &target)
            };
            match r {
                Ok(cmd) => Ok(Command::new(py, cmd, n_eta)),
                Err(e) => Err(to_py(e)),
            }
        })
    }
}

/// Wraps a built controller in its Python class.
pub fn wrap(py: Python<'_>, robot: &Arc<tandem::MobileManipulator>, ctl: AnyController) -> PyResult<Py<PyAny>> {
    let kind = match &ctl {
        AnyController::Pinv(_) => 0,
        AnyController::Qp(_) => 1,
        AnyController::Decomposed(_) => 2,
    };
    let base = Controller::new(py, robot, ctl)?;
    let shared = base.shared.clone();
    let init = PyClassInitializer::from(base);
    Ok(match kind {
        0 => Py::new(py, init.add_subclass(PinvController { shared }))?.into_any(),
        1 => Py::new(py, init.add_subclass(QpController { shared }))?.into_any(),
        _ => Py::new(py, init.add_subclass(DecomposedController_ { shared }))?.into_any(),
    })
}

#[pymethods]
impl Controller {
    /// One control cycle: evaluates the law at q (shape (nq,)) for the
    /// target (a ``Target``, or an EE position of shape (3,) at rest) and
    /// advances the controller's memory. Returns the ``Command``.
    fn step(&self, py: Python<'_>, q: &Bound<'_, PyAny>, target: &Bound<'_, PyAny>) -> PyResult<Command> {
        self.cycle(py, q, target, true)
    }

    /// Evaluates the law at q for the target without changing the
    /// controller's memory (call ``commit(u)`` with the command applied).
    fn control(&self, py: Python<'_>, q: &Bound<'_, PyAny>, target: &Bound<'_, PyAny>) -> PyResult<Command> {
        self.cycle(py, q, target, false)
    }

    /// Advances the memory by one step with the command u (shape (n_u,))
    /// applied over it.
    fn commit(&self, u: &Bound<'_, PyAny>) -> PyResult<()> {
        let u = vector(u, "u", self.n_u)?;
        self.shared.with("Controller.commit", |c| {
            c.as_dyn().commit(&u);
            Ok(())
        })
    }

    /// The law's name (``pinv``, ``qp``, ``decomposed``).
    #[getter]
    fn name(&self) -> PyResult<String> {
        self.shared
            .with("Controller.name", |c| Ok(c.as_ref().name().to_string()))
    }

    /// The robot.
    #[getter]
    fn robot(&self, py: Python<'_>) -> Py<Robot> {
        self.robot.clone_ref(py)
    }

    /// The internal state integrated with the plant (the decomposition's
    /// transverse-function α; empty for the other laws): shape (k,).
    #[getter]
    fn get_state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let s = self
            .shared
            .with("Controller.state", |c| Ok(c.as_ref().state().to_vec()))?;
        Ok(arr1(py, &s))
    }

    #[setter]
    fn set_state(&self, x: &Bound<'_, PyAny>) -> PyResult<()> {
        let n = self.shared.with("Controller.state", |c| Ok(c.as_ref().state().len()))?;
        let x = vector(x, "state", n)?;
        self.shared.with("Controller.state", |c| {
            c.as_dyn().set_state(&x);
            Ok(())
        })
    }

    /// The obstacles this controller sees (add, move and remove them
    /// between cycles).
    #[getter]
    fn world(&self) -> World {
        World {
            shared: self.shared.clone(),
        }
    }

    fn __repr__(&self) -> PyResult<String> {
        let (name, n) = self.shared.with("Controller.__repr__", |c| {
            Ok((c.as_ref().name().to_string(), c.as_ref().world().n_obstacles()))
        })?;
        Python::attach(|py| {
            Ok(format!(
                "{}Controller(robot='{}', obstacles={n})",
                match name.as_str() {
                    "pinv" => "Pinv",
                    "qp" => "Qp",
                    _ => "Decomposed",
                },
                self.robot.bind(py).get().inner.name()
            ))
        })
    }
}

fn arg_task(task: Option<&Bound<'_, Task>>) -> Option<tandem::task::Task> {
    task.map(|t| t.get().inner.clone())
}

fn criteria_arg(list: &Bound<'_, PyAny>) -> PyResult<Vec<tandem::criteria::Criterion>> {
    let mut v = Vec::new();
    for item in list.try_iter()? {
        let item = item?;
        let c = item
            .cast::<Criterion>()
            .map_err(|_| invalid_type("criteria", "expected a list of tandem.Criterion"))?;
        v.push(c.get().inner.clone());
    }
    Ok(v)
}

fn obstacles_arg(list: &Bound<'_, PyAny>) -> PyResult<Vec<tandem::collision::Obstacle>> {
    let mut v = Vec::new();
    for item in list.try_iter()? {
        let item = item?;
        let o = item
            .cast::<Obstacle>()
            .map_err(|_| invalid_type("obstacles", "expected a list of tandem.Obstacle"))?;
        v.push(o.get().inner.clone());
    }
    Ok(v)
}

// ---------------------------------------------------------------------------
// The pseudo-inverse law.

type PinvOp = Box<dyn for<'r> Fn(tandem::control::PinvBuilder<'r>) -> tandem::control::PinvBuilder<'r> + Send + Sync>;

/// Builder of a ``PinvController`` (``PinvController.builder(robot)``):
/// each method sets one thing on this builder and returns it, ``build()``
/// validates everything and builds the controller (the builder can build
/// again). Defaults: the EE position task of gain 1 1/s (planar position
/// for a planar robot), no criteria, an empty world, the exact
/// pseudo-inverse and ‖g‖ ≤ 10.
#[pyclass(module = "tandem")]
pub struct PinvBuilder {
    robot: Py<Robot>,
    ops: Vec<PinvOp>,
}

#[pymethods]
impl PinvBuilder {
    /// The EE task.
    fn task<'py>(mut slf: PyRefMut<'py, Self>, task: &Bound<'py, Task>) -> PyRefMut<'py, Self> {
        let t = task.get().inner.clone();
        slf.ops.push(Box::new(move |b| b.task(t.clone())));
        slf
    }

    /// The null-space criteria (replaces earlier ones).
    fn criteria<'py>(mut slf: PyRefMut<'py, Self>, criteria: &Bound<'py, PyAny>) -> PyResult<PyRefMut<'py, Self>> {
        let c = criteria_arg(criteria)?;
        slf.ops.push(Box::new(move |b| b.criteria(c.clone())));
        Ok(slf)
    }

    /// Adds one criterion.
    fn criterion<'py>(mut slf: PyRefMut<'py, Self>, criterion: &Bound<'py, Criterion>) -> PyRefMut<'py, Self> {
        let c = criterion.get().inner.clone();
        slf.ops.push(Box::new(move |b| b.criterion(c.clone())));
        slf
    }

    /// The initial obstacles (replaces earlier ones).
    fn obstacles<'py>(mut slf: PyRefMut<'py, Self>, obstacles: &Bound<'py, PyAny>) -> PyResult<PyRefMut<'py, Self>> {
        let o = obstacles_arg(obstacles)?;
        slf.ops.push(Box::new(move |b| b.obstacles(o.clone())));
        Ok(slf)
    }

    /// Adds one initial obstacle.
    fn obstacle<'py>(mut slf: PyRefMut<'py, Self>, obstacle: &Bound<'py, Obstacle>) -> PyRefMut<'py, Self> {
        let o = obstacle.get().inner.clone();
        slf.ops.push(Box::new(move |b| b.obstacle(o.clone())));
        slf
    }

    /// The (pseudo-)inverse: ``"exact"``, ``"damped"`` (constant ``mu``)
    /// or ``"adaptive"`` (``eps_sigma``, ``mu_max``, default 0.05 each).
    #[pyo3(signature = (kind, mu = None, eps_sigma = 0.05, mu_max = 0.05))]
    fn pseudo_inverse<'py>(
        mut slf: PyRefMut<'py, Self>,
        kind: &str,
        mu: Option<f64>,
        eps_sigma: f64,
        mu_max: f64,
    ) -> PyResult<PyRefMut<'py, Self>> {
        let p = pseudo_inverse_arg(kind, mu, eps_sigma, mu_max)?;
        slf.ops.push(Box::new(move |b| b.pseudo_inverse(p)));
        Ok(slf)
    }

    /// Bound on the null-space term ‖g‖ (η units; ``inf`` = none).
    fn null_space_norm_max(mut slf: PyRefMut<'_, Self>, max: f64) -> PyRefMut<'_, Self> {
        slf.ops.push(Box::new(move |b| b.null_space_norm_max(max)));
        slf
    }

    /// Validates everything and builds the controller.
    fn build(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let robot = self.robot.bind(py).get().inner.clone();
        let c = core("PinvBuilder.build", || {
            let mut b = CorePinv::builder(&robot);
            for op in &self.ops {
                b = op(b);
            }
            b.build()
        })?;
        wrap(py, &robot, AnyController::Pinv(c))
    }
}

fn pseudo_inverse_arg(kind: &str, mu: Option<f64>, eps_sigma: f64, mu_max: f64) -> PyResult<PseudoInverse> {
    match kind {
        "exact" => Ok(PseudoInverse::Exact),
        "damped" => Ok(PseudoInverse::Damped {
            mu: mu.ok_or_else(|| invalid("mu", "required with pseudo_inverse = \"damped\""))?,
        }),
        "adaptive" => Ok(PseudoInverse::Adaptive { eps_sigma, mu_max }),
        other => Err(invalid(
            "pseudo_inverse",
            format!("unknown kind '{other}'; expected one of exact, damped, adaptive"),
        )),
    }
}

/// The global pseudo-inverse law with null-space criteria
/// (``η = J̄⁺ b + (I − J̄⁺J̄) g``, ``b = ξ̇* + W e``, ``g = −k ∇_η P``).
///
/// Build it with keywords — ``PinvController(robot, task=Task(...),
/// criteria=[...], obstacles=[...], pseudo_inverse="exact" | "damped" |
/// "adaptive", mu=..., eps_sigma=0.05, mu_max=0.05,
/// null_space_norm_max=10.0)`` — or with ``PinvController.builder(robot)``.
/// Statuses: ``exact``, ``damped`` (damped least squares), ``safe_stop``.
#[pyclass(extends = Controller, frozen, module = "tandem")]
pub struct PinvController {
    #[allow(dead_code)]
    shared: Arc<Shared>,
}

#[pymethods]
impl PinvController {
    #[new]
    #[pyo3(signature = (robot, *, task = None, criteria = None, obstacles = None, pseudo_inverse = "exact", mu = None, eps_sigma = 0.05, mu_max = 0.05, null_space_norm_max = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        robot: &Bound<'_, Robot>,
        task: Option<&Bound<'_, Task>>,
        criteria: Option<&Bound<'_, PyAny>>,
        obstacles: Option<&Bound<'_, PyAny>>,
        pseudo_inverse: &str,
        mu: Option<f64>,
        eps_sigma: f64,
        mu_max: f64,
        null_space_norm_max: Option<f64>,
    ) -> PyResult<PyClassInitializer<Self>> {
        let r = robot.get().inner.clone();
        let task = arg_task(task);
        let criteria = criteria.map(criteria_arg).transpose()?;
        let obstacles = obstacles.map(obstacles_arg).transpose()?;
        let p = pseudo_inverse_arg(pseudo_inverse, mu, eps_sigma, mu_max)?;
        let c = core("PinvController", || {
            let mut b = CorePinv::builder(&r).pseudo_inverse(p);
            if let Some(t) = task {
                b = b.task(t);
            }
            if let Some(c) = criteria {
                b = b.criteria(c);
            }
            if let Some(o) = obstacles {
                b = b.obstacles(o);
            }
            if let Some(m) = null_space_norm_max {
                b = b.null_space_norm_max(m);
            }
            b.build()
        })?;
        let base = Controller::new(py, &r, AnyController::Pinv(c))?;
        let shared = base.shared.clone();
        Ok(PyClassInitializer::from(base).add_subclass(PinvController { shared }))
    }

    /// A builder (see ``PinvBuilder``).
    #[staticmethod]
    fn builder(robot: &Bound<'_, Robot>) -> PinvBuilder {
        PinvBuilder {
            robot: robot.clone().unbind(),
            ops: Vec::new(),
        }
    }
}

// ---------------------------------------------------------------------------
// The QP.

type QpOp =
    Box<dyn for<'r> Fn(tandem::control::QpBuilder<'r>) -> PyResult<tandem::control::QpBuilder<'r>> + Send + Sync>;

/// Builder of a ``QpController`` (``QpController.builder(robot)``), the
/// Rust builder's methods one for one: each sets one thing on this builder
/// and returns it; ``build()`` validates everything (errors name the
/// setting as in scenario files, e.g. ``controller.slack_weight``) and
/// builds the controller.
///
/// Defaults: the EE position task of gain 1 1/s as a hard equality, Q = I,
/// the robot's velocity and steering-rate limits as the velocity box, its
/// wheel-speed limit when finite, no dampers, no acceleration limit, the
/// active-set backend, fallback damping μ = 0.05, the default stuck
/// detection, no criteria, no added tasks or limits, an empty world.
/// ``settings()`` shows the settings as they stand.
#[pyclass(module = "tandem")]
pub struct QpBuilder {
    robot: Py<Robot>,
    ops: Vec<QpOp>,
    /// Tasks and limits of the contract, as Python objects (boxed at build).
    tasks: Vec<Py<PyAny>>,
    limits: Vec<Py<PyAny>>,
}

impl QpBuilder {
    fn push(
        &mut self,
        op: impl for<'r> Fn(tandem::control::QpBuilder<'r>) -> tandem::control::QpBuilder<'r> + Send + Sync + 'static,
    ) {
        self.ops.push(Box::new(move |b| Ok(op(b))));
    }

    fn make<'r>(
        &self,
        py: Python<'_>,
        robot: &'r tandem::MobileManipulator,
    ) -> PyResult<tandem::control::QpBuilder<'r>> {
        let mut b = CoreQp::builder(robot);
        for op in &self.ops {
            b = op(b)?;
        }
        for t in &self.tasks {
            b = b.add_boxed_task(task_box(t.bind(py))?);
        }
        for l in &self.limits {
            b = b.add_boxed_limit(limit_box(l.bind(py))?);
        }
        Ok(b)
    }
}

fn backend_arg(name: &str) -> PyResult<Backend> {
    match name {
        "active_set" => Ok(Backend::ActiveSet),
        "clarabel" => Ok(Backend::Clarabel),
        other => Err(invalid(
            "backend",
            format!("unknown backend '{other}'; expected active_set or clarabel"),
        )),
    }
}

fn priorities_arg(name: &str) -> PyResult<Priorities> {
    match name {
        "weighted" => Ok(Priorities::Weighted),
        "strict" => Ok(Priorities::Strict),
        other => Err(invalid(
            "priorities",
            format!("unknown priorities '{other}'; expected weighted or strict"),
        )),
    }
}

/// Checks that a dict has only the given keys.
fn dict_keys(d: &Bound<'_, PyDict>, field: &str, allowed: &[&str]) -> PyResult<()> {
    for k in d.keys() {
        let k: String = k.extract().map_err(|_| invalid_type(field, "keys must be strings"))?;
        if !allowed.contains(&k.as_str()) {
            return Err(invalid(
                &format!("{field}.{k}"),
                format!("unknown key; expected one of {}", allowed.join(", ")),
            ));
        }
    }
    Ok(())
}

fn get<'py, T: FromPyObjectOwned<'py>>(d: &Bound<'py, PyDict>, key: &str, field: &str) -> PyResult<Option<T>> {
    match d.get_item(key)? {
        None => Ok(None),
        Some(v) if v.is_none() => Ok(None),
        Some(v) => v.extract::<T>().map(Some).map_err(|e| {
            let e: PyErr = e.into();
            invalid_type(&format!("{field}.{key}"), e.value(d.py()))
        }),
    }
}

fn solver_settings(d: &Bound<'_, PyDict>) -> PyResult<SolverSettings> {
    dict_keys(
        d,
        "solver",
        &[
            "backend",
            "tolerance",
            "max_iter",
            "time_limit",
            "equilibrate",
            "iterative_refinement",
        ],
    )?;
    let mut s = SolverSettings::default();
    if let Some(b) = get::<String>(d, "backend", "solver")? {
        s.backend = backend_arg(&b)?;
    }
    if let Some(t) = get::<f64>(d, "tolerance", "solver")? {
        s.tol_gap_abs = t;
        s.tol_gap_rel = t;
        s.tol_feas = t;
    }
    if let Some(m) = get::<u32>(d, "max_iter", "solver")? {
        s.max_iter = m;
    }
    if let Some(t) = get::<f64>(d, "time_limit", "solver")? {
        s.time_limit = t;
    }
    if let Some(e) = get::<bool>(d, "equilibrate", "solver")? {
        s.equilibrate = e;
    }
    if let Some(r) = get::<bool>(d, "iterative_refinement", "solver")? {
        s.iterative_refinement = r;
    }
    Ok(s)
}

fn stuck_settings(d: &Bound<'_, PyDict>) -> PyResult<StuckDetection> {
    dict_keys(d, "stuck_detection", &["window", "min_decrease", "min_error"])?;
    let mut s = StuckDetection::default();
    if let Some(w) = get::<usize>(d, "window", "stuck_detection")? {
        s.window = w;
    }
    if let Some(v) = get::<f64>(d, "min_decrease", "stuck_detection")? {
        s.min_decrease = v;
    }
    if let Some(v) = get::<f64>(d, "min_error", "stuck_detection")? {
        s.min_error = v;
    }
    Ok(s)
}

/// A damper's (influence, stopping, gain) and the dict it came from, if any.
type Damper<'py> = ((f64, f64, f64), Option<Bound<'py, PyDict>>);

/// `(influence, stopping, gain)` or a dict with those keys and `extra`.
fn damper_triple<'py>(obj: &Bound<'py, PyAny>, field: &str, extra: &[&str]) -> PyResult<Damper<'py>> {
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut keys = vec!["influence", "stopping", "gain"];
        keys.extend_from_slice(extra);
        dict_keys(d, field, &keys)?;
        let need = |k: &str| -> PyResult<f64> {
            get::<f64>(d, k, field)?.ok_or_else(|| invalid(&format!("{field}.{k}"), "required"))
        };
        let gain = get::<f64>(d, "gain", field)?.unwrap_or(1.0);
        return Ok(((need("influence")?, need("stopping")?, gain), Some(d.clone())));
    }
    let t: (f64, f64, f64) = obj
        .extract()
        .map_err(|_| invalid_type(field, "expected (influence, stopping, gain) or a dict with those keys"))?;
    Ok((t, None))
}

#[pymethods]
impl QpBuilder {
    /// The EE task.
    fn task<'py>(mut slf: PyRefMut<'py, Self>, task: &Bound<'py, Task>) -> PyRefMut<'py, Self> {
        let t = task.get().inner.clone();
        slf.push(move |b| b.task(t.clone()));
        slf
    }

    /// The criteria whose gradient is the linear cost c = ∇_η P (replaces
    /// earlier ones).
    fn criteria<'py>(mut slf: PyRefMut<'py, Self>, criteria: &Bound<'py, PyAny>) -> PyResult<PyRefMut<'py, Self>> {
        let c = criteria_arg(criteria)?;
        slf.push(move |b| b.criteria(c.clone()));
        Ok(slf)
    }

    /// Adds one criterion.
    fn criterion<'py>(mut slf: PyRefMut<'py, Self>, criterion: &Bound<'py, Criterion>) -> PyRefMut<'py, Self> {
        let c = criterion.get().inner.clone();
        slf.push(move |b| b.criterion(c.clone()));
        slf
    }

    /// The initial obstacles (replaces earlier ones).
    fn obstacles<'py>(mut slf: PyRefMut<'py, Self>, obstacles: &Bound<'py, PyAny>) -> PyResult<PyRefMut<'py, Self>> {
        let o = obstacles_arg(obstacles)?;
        slf.push(move |b| b.obstacles(o.clone()));
        Ok(slf)
    }

    /// Adds one initial obstacle.
    fn obstacle<'py>(mut slf: PyRefMut<'py, Self>, obstacle: &Bound<'py, Obstacle>) -> PyRefMut<'py, Self> {
        let o = obstacle.get().inner.clone();
        slf.push(move |b| b.obstacle(o.clone()));
        slf
    }

    /// Soft task (``J̄η + δ = b`` with ½λ_δ‖δ‖² in the cost) instead of the
    /// hard equality (default False).
    fn soft_task(mut slf: PyRefMut<'_, Self>, soft: bool) -> PyRefMut<'_, Self> {
        slf.push(move |b| b.soft_task(soft));
        slf
    }

    /// λ_δ of the soft task (> 0; default 1e6).
    fn slack_weight(mut slf: PyRefMut<'_, Self>, weight: f64) -> PyRefMut<'_, Self> {
        slf.push(move |b| b.slack_weight(weight));
        slf
    }

    /// Q = diag(weights), shape (n_u,), > 0 (default 1).
    fn weights<'py>(mut slf: PyRefMut<'py, Self>, weights: &Bound<'py, PyAny>) -> PyResult<PyRefMut<'py, Self>> {
        let w = floats(weights, "weights", true)?.to_vec();
        slf.push(move |b| b.weights(w.clone()));
        Ok(slf)
    }

    /// The velocity box ``lower ≤ u ≤ upper`` (shape (n_u,) each, lower ≤ 0
    /// ≤ upper, ±inf = none).
    fn velocity_bounds<'py>(
        mut slf: PyRefMut<'py, Self>,
        lower: &Bound<'py, PyAny>,
        upper: &Bound<'py, PyAny>,
    ) -> PyResult<PyRefMut<'py, Self>> {
        let n = slf.robot.bind(lower.py()).get().inner.n_u();
        let lo = bounds(lower, "lower", n)?;
        let hi = bounds(upper, "upper", n)?;
        slf.push(move |b| b.velocity_bounds(lo.clone(), hi.clone()));
        Ok(slf)
    }

    /// A symmetric velocity box ``|u_i| ≤ max_i`` (shape (n_u,)).
    fn velocity_max<'py>(mut slf: PyRefMut<'py, Self>, max: &Bound<'py, PyAny>) -> PyResult<PyRefMut<'py, Self>> {
        let n = slf.robot.bind(max.py()).get().inner.n_u();
        let hi = bounds(max, "max", n)?;
        slf.push(move |b| b.velocity_max(hi.clone()));
        Ok(slf)
    }

    /// The wheel spin-rate limit Φ (rad/s), or None (or inf) for no wheel
    /// rows.
    #[pyo3(signature = (max))]
    fn wheel_speed_max(mut slf: PyRefMut<'_, Self>, max: Option<f64>) -> PyRefMut<'_, Self> {
        let m = max.filter(|m| *m != f64::INFINITY);
        slf.push(move |b| b.wheel_speed_max(m));
        slf
    }

    /// Joint (and steering) limit velocity dampers on the robot's limits,
    /// or on ``q_min``/``q_max`` (shape (n_a,), ±inf = none): influence ρ_i,
    /// stopping ρ_s (rad or m), gain ξ_q (1/s).
    #[pyo3(signature = (influence, stopping, gain = 1.0, q_min = None, q_max = None))]
    fn joint_limit_dampers<'py>(
        mut slf: PyRefMut<'py, Self>,
        py: Python<'py>,
        influence: f64,
        stopping: f64,
        gain: f64,
        q_min: Option<&Bound<'py, PyAny>>,
        q_max: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<PyRefMut<'py, Self>> {
        let r = slf.robot.bind(py).get().inner.clone();
        let d = joint_damper(&r, influence, stopping, gain, q_min, q_max)?;
        slf.push(move |b| b.joint_limit_damper(d.clone()));
        Ok(slf)
    }

    /// Obstacle velocity dampers: influence d_i and stopping d_s (m), gain
    /// ξ (1/s).
    #[pyo3(signature = (influence, stopping, gain = 1.0))]
    fn obstacle_dampers(mut slf: PyRefMut<'_, Self>, influence: f64, stopping: f64, gain: f64) -> PyRefMut<'_, Self> {
        slf.push(move |b| b.obstacle_dampers(influence, stopping, gain));
        slf
    }

    /// The number k ≥ 1 of obstacle rows, fixed for the controller's life
    /// (the k closest pairs each cycle; default: the initial world's
    /// pairs, 16 for an empty world). Needs ``obstacle_dampers``.
    fn obstacle_rows(mut slf: PyRefMut<'_, Self>, k: usize) -> PyRefMut<'_, Self> {
        slf.push(move |b| b.obstacle_rows(k));
        slf
    }

    /// Acceleration limits ``|u_i − u_i,prev| ≤ a_i · period`` (``max``: a
    /// number or shape (n_u,), units of u per second; ``period``: the
    /// control period, s).
    fn acceleration_limit<'py>(
        mut slf: PyRefMut<'py, Self>,
        max: &Bound<'py, PyAny>,
        period: f64,
    ) -> PyResult<PyRefMut<'py, Self>> {
        let n = slf.robot.bind(max.py()).get().inner.n_u();
        let a = match max.extract::<f64>() {
            Ok(v) => vec![v; n],
            Err(_) => vector(max, "acceleration_limit.max", n)?.to_vec(),
        };
        slf.push(move |b| b.acceleration_limit(a.clone(), period));
        Ok(slf)
    }

    /// Which solver answers the QP: ``"active_set"`` (default; Clarabel for
    /// what it cannot certify) or ``"clarabel"`` (every cycle).
    fn backend<'py>(mut slf: PyRefMut<'py, Self>, backend: &str) -> PyResult<PyRefMut<'py, Self>> {
        let b = backend_arg(backend)?;
        slf.push(move |x| x.backend(b));
        Ok(slf)
    }

    /// Clarabel's settings and the backend, as keywords: ``backend``,
    /// ``tolerance`` (default 1e−10), ``max_iter`` (100), ``time_limit`` (s,
    /// inf), ``equilibrate`` (False), ``iterative_refinement`` (False).
    #[pyo3(signature = (**settings))]
    fn solver<'py>(
        mut slf: PyRefMut<'py, Self>,
        py: Python<'py>,
        settings: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<PyRefMut<'py, Self>> {
        let d = settings.cloned().unwrap_or_else(|| PyDict::new(py));
        let s = solver_settings(&d)?;
        slf.push(move |b| b.solver(s));
        Ok(slf)
    }

    /// Damping μ of the pseudo-inverse fallback (> 0; default 0.05).
    fn fallback_damping(mut slf: PyRefMut<'_, Self>, mu: f64) -> PyRefMut<'_, Self> {
        slf.push(move |b| b.fallback_damping(mu));
        slf
    }

    /// When the controller reports ``stuck``: over the last ``window``
    /// committed steps some row bound at every step and ‖e‖ fell by less
    /// than ``min_decrease`` (relative) while above ``min_error``.
    #[pyo3(signature = (window = 100, min_decrease = 0.01, min_error = 1e-3))]
    fn stuck_detection(
        mut slf: PyRefMut<'_, Self>,
        window: usize,
        min_decrease: f64,
        min_error: f64,
    ) -> PyRefMut<'_, Self> {
        let s = StuckDetection {
            window,
            min_decrease,
            min_error,
        };
        slf.push(move |b| b.stuck_detection(s));
        slf
    }

    /// Adds a task to the cost through the contract: a
    /// ``PlatformPoseTask``, ``PostureTask``, ``PlannerTask``,
    /// ``TrackedPlannerTask`` or ``EeTask``. The task object stays live:
    /// changing its target changes the controller's next cycle.
    fn add_task<'py>(mut slf: PyRefMut<'py, Self>, task: &Bound<'py, PyAny>) -> PyResult<PyRefMut<'py, Self>> {
        task_box(task)?;
        slf.tasks.push(task.clone().unbind());
        Ok(slf)
    }

    /// Adds a ``Limit``: its rows ``G u ≤ h`` join the QP's (and its
    /// certificate).
    fn add_limit<'py>(mut slf: PyRefMut<'py, Self>, limit: &Bound<'py, PyAny>) -> PyResult<PyRefMut<'py, Self>> {
        limit_box(limit)?;
        slf.limits.push(limit.clone().unbind());
        Ok(slf)
    }

    /// How the added tasks combine with the EE task: ``"weighted"``
    /// (default: one QP, the tasks' terms in the cost) or ``"strict"`` (two
    /// levels: the EE task with every limit, then the tasks subject to the
    /// EE velocity of level 1).
    fn priorities<'py>(mut slf: PyRefMut<'py, Self>, priorities: &str) -> PyResult<PyRefMut<'py, Self>> {
        let p = priorities_arg(priorities)?;
        slf.push(move |b| b.priorities(p));
        Ok(slf)
    }

    /// The settings as they stand (a dict; see ``QpController.settings``).
    fn settings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let robot = self.robot.bind(py).get().inner.clone();
        let b = guarded("QpBuilder.settings", || self.make(py, &robot))?;
        settings_dict(py, b.current_settings())
    }

    /// Validates everything and builds the controller and its solvers.
    fn build(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let robot = self.robot.bind(py).get().inner.clone();
        let b = guarded("QpBuilder.build", || self.make(py, &robot))?;
        let c = core("QpBuilder.build", || b.build())?;
        wrap(py, &robot, AnyController::Qp(Box::new(c)))
    }
}

fn settings_dict<'py>(py: Python<'py>, s: &tandem::control::QpSettings) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("soft_task", s.soft_task)?;
    d.set_item("slack_weight", s.slack_weight)?;
    d.set_item("weights", arr1(py, &s.weights))?;
    d.set_item("velocity_lower", arr1(py, &s.velocity.lower))?;
    d.set_item("velocity_upper", arr1(py, &s.velocity.upper))?;
    d.set_item("wheel_speed_max", s.wheel_speed.map(|w| w.max))?;
    match &s.joint_limits {
        Some(j) => {
            let jd = PyDict::new(py);
            jd.set_item("influence", j.influence)?;
            jd.set_item("stopping", j.stopping)?;
            jd.set_item("gain", j.gain)?;
            jd.set_item("q_min", arr1(py, &j.min))?;
            jd.set_item("q_max", arr1(py, &j.max))?;
            d.set_item("joint_limit_dampers", jd)?;
        }
        None => d.set_item("joint_limit_dampers", py.None())?,
    }
    match &s.obstacles {
        Some(o) => {
            let od = PyDict::new(py);
            od.set_item("influence", o.influence)?;
            od.set_item("stopping", o.stopping)?;
            od.set_item("gain", o.gain)?;
            od.set_item("rows", o.max_rows)?;
            d.set_item("obstacle_dampers", od)?;
        }
        None => d.set_item("obstacle_dampers", py.None())?,
    }
    match &s.acceleration {
        Some(a) => {
            let ad = PyDict::new(py);
            ad.set_item("max", arr1(py, &a.max))?;
            ad.set_item("period", a.period)?;
            d.set_item("acceleration_limit", ad)?;
        }
        None => d.set_item("acceleration_limit", py.None())?,
    }
    let sv = PyDict::new(py);
    sv.set_item(
        "backend",
        match s.solver.backend {
            Backend::ActiveSet => "active_set",
            Backend::Clarabel => "clarabel",
        },
    )?;
    sv.set_item("tol_gap_abs", s.solver.tol_gap_abs)?;
    sv.set_item("tol_gap_rel", s.solver.tol_gap_rel)?;
    sv.set_item("tol_feas", s.solver.tol_feas)?;
    sv.set_item("max_iter", s.solver.max_iter)?;
    sv.set_item("time_limit", s.solver.time_limit)?;
    sv.set_item("equilibrate", s.solver.equilibrate)?;
    sv.set_item("iterative_refinement", s.solver.iterative_refinement)?;
    d.set_item("solver", sv)?;
    d.set_item("fallback_damping", s.fallback_damping)?;
    let st = PyDict::new(py);
    st.set_item("window", s.stuck.window)?;
    st.set_item("min_decrease", s.stuck.min_decrease)?;
    st.set_item("min_error", s.stuck.min_error)?;
    d.set_item("stuck_detection", st)?;
    d.set_item(
        "priorities",
        match s.priorities {
            Priorities::Weighted => "weighted",
            Priorities::Strict => "strict",
        },
    )?;
    Ok(d)
}

/// The pseudo-inverse law recast as a QP and certified:
/// ``min ½uᵀQu + cᵀη + ½λ_δ‖δ‖²  s.t.  J̄η + δ = b,  Gu ≤ h`` with the
/// velocity box, wheel speeds, joint- and steering-limit dampers, obstacle
/// dampers on the k closest pairs, optional acceleration limits, plus the
/// tasks and limits added through the contract. A command is ``solved``
/// only if it satisfies every row it was given (its KKT certificate is in
/// ``Command.certificate``); an infeasible cycle falls back along a
/// documented chain (``fallback_soft_task``, ``fallback_no_acceleration_limit``,
/// ``fallback_relaxed_dampers``, ``fallback_box_only``,
/// ``fallback_damped_pinv``, ``fallback_safe_stop``) whose status says
/// what it gives up (``Command.unmet``).
///
/// Build it with keywords::
///
///     qp = tandem.QpController(
///         robot,
///         task=tandem.Task("planar_position", gain=2.0),
///         soft_task=True,                       # slack_weight=1e6
///         joint_limit_dampers=(0.3, 0.05, 1.0), # ρ_i, ρ_s (rad), ξ_q (1/s)
///         obstacle_dampers=(0.3, 0.1, 1.0),     # d_i, d_s (m), ξ (1/s)
///     )
///
/// (also ``criteria``, ``obstacles``, ``weights``, ``velocity_bounds``
/// (lower, upper), ``velocity_max``, ``wheel_speed_max``,
/// ``obstacle_rows``, ``acceleration_limit`` (max, period), ``backend``,
/// ``solver`` (dict), ``fallback_damping``, ``stuck_detection`` (dict),
/// ``tasks``, ``limits``, ``priorities``; dampers also as dicts with
/// ``q_min``/``q_max`` or ``rows``), or with ``QpController.builder(robot)``
/// whose methods mirror the Rust builder's. Then, each cycle::
///
///     cmd = qp.step(q, target)      # cmd.u, cmd.status, cmd.certificate
///
/// Obstacles come and go through ``qp.world`` (``add`` returns a handle
/// with ``set_pose``, ``set_velocity``, ``remove``); the QP keeps a fixed
/// number of obstacle rows, so its pattern never changes.
#[pyclass(extends = Controller, frozen, module = "tandem")]
pub struct QpController {
    shared: Arc<Shared>,
}

impl QpController {
    fn qp<T>(&self, what: &str, f: impl FnOnce(&mut CoreQp) -> T) -> PyResult<T> {
        self.shared.with(what, |c| match c {
            AnyController::Qp(q) => Ok(f(q)),
            _ => Err(raise(Kind::Internal, "not a QP controller", None, None)),
        })
    }
}

#[pymethods]
impl QpController {
    #[new]
    #[pyo3(signature = (robot, *, task = None, criteria = None, obstacles = None, soft_task = None, slack_weight = None, weights = None, velocity_bounds = None, velocity_max = None, wheel_speed_max = None, joint_limit_dampers = None, obstacle_dampers = None, obstacle_rows = None, acceleration_limit = None, backend = None, solver = None, fallback_damping = None, stuck_detection = None, tasks = None, limits = None, priorities = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        robot: &Bound<'_, Robot>,
        task: Option<&Bound<'_, Task>>,
        criteria: Option<&Bound<'_, PyAny>>,
        obstacles: Option<&Bound<'_, PyAny>>,
        soft_task: Option<bool>,
        slack_weight: Option<f64>,
        weights: Option<&Bound<'_, PyAny>>,
        velocity_bounds: Option<&Bound<'_, PyAny>>,
        velocity_max: Option<&Bound<'_, PyAny>>,
        wheel_speed_max: Option<f64>,
        joint_limit_dampers: Option<&Bound<'_, PyAny>>,
        obstacle_dampers: Option<&Bound<'_, PyAny>>,
        obstacle_rows: Option<usize>,
        acceleration_limit: Option<&Bound<'_, PyAny>>,
        backend: Option<&str>,
        solver: Option<&Bound<'_, PyDict>>,
        fallback_damping: Option<f64>,
        stuck_detection: Option<&Bound<'_, PyDict>>,
        tasks: Option<&Bound<'_, PyAny>>,
        limits: Option<&Bound<'_, PyAny>>,
        priorities: Option<&str>,
    ) -> PyResult<PyClassInitializer<Self>> {
        let b = Bound::new(py, Self::builder(robot))?;
        {
            let mut s = b.borrow_mut();
            if let Some(t) = task {
                s = QpBuilder::task(s, t);
            }
            if let Some(c) = criteria {
                s = QpBuilder::criteria(s, c)?;
            }
            if let Some(o) = obstacles {
                s = QpBuilder::obstacles(s, o)?;
            }
            if let Some(v) = soft_task {
                s = QpBuilder::soft_task(s, v);
            }
            if let Some(v) = slack_weight {
                s = QpBuilder::slack_weight(s, v);
            }
            if let Some(w) = weights {
                s = QpBuilder::weights(s, w)?;
            }
            if let Some(v) = velocity_bounds {
                let (lo, hi): (Bound<'_, PyAny>, Bound<'_, PyAny>) = v
                    .extract()
                    .map_err(|_| invalid_type("velocity_bounds", "expected (lower, upper)"))?;
                s = QpBuilder::velocity_bounds(s, &lo, &hi)?;
            }
            if let Some(v) = velocity_max {
                s = QpBuilder::velocity_max(s, v)?;
            }
            if let Some(v) = wheel_speed_max {
                s = QpBuilder::wheel_speed_max(s, Some(v));
            }
            if let Some(j) = joint_limit_dampers {
                let ((i, st, g), d) = damper_triple(j, "joint_limit_dampers", &["q_min", "q_max"])?;
                let lo = d.as_ref().map(|d| d.get_item("q_min")).transpose()?.flatten();
                let hi = d.as_ref().map(|d| d.get_item("q_max")).transpose()?.flatten();
                s = QpBuilder::joint_limit_dampers(s, py, i, st, g, lo.as_ref(), hi.as_ref())?;
            }
            if let Some(o) = obstacle_dampers {
                let ((i, st, g), d) = damper_triple(o, "obstacle_dampers", &["rows"])?;
                s = QpBuilder::obstacle_dampers(s, i, st, g);
                if let Some(k) = d
                    .as_ref()
                    .map(|d| get::<usize>(d, "rows", "obstacle_dampers"))
                    .transpose()?
                    .flatten()
                {
                    s = QpBuilder::obstacle_rows(s, k);
                }
            }
            if let Some(k) = obstacle_rows {
                s = QpBuilder::obstacle_rows(s, k);
            }
            if let Some(a) = acceleration_limit {
                let (max, period): (Bound<'_, PyAny>, f64) = a
                    .extract()
                    .map_err(|_| invalid_type("acceleration_limit", "expected (max, period)"))?;
                s = QpBuilder::acceleration_limit(s, &max, period)?;
            }
            if let Some(d) = solver {
                // The backend keyword wins over a backend in the dict.
                s = QpBuilder::solver(s, py, Some(d))?;
            }
            if let Some(bk) = backend {
                s = QpBuilder::backend(s, bk)?;
            }
            if let Some(mu) = fallback_damping {
                s = QpBuilder::fallback_damping(s, mu);
            }
            if let Some(d) = stuck_detection {
                let st = stuck_settings(d)?;
                s = QpBuilder::stuck_detection(s, st.window, st.min_decrease, st.min_error);
            }
            if let Some(ts) = tasks {
                for t in ts.try_iter()? {
                    s = QpBuilder::add_task(s, &t?)?;
                }
            }
            if let Some(ls) = limits {
                for l in ls.try_iter()? {
                    s = QpBuilder::add_limit(s, &l?)?;
                }
            }
            if let Some(p) = priorities {
                s = QpBuilder::priorities(s, p)?;
            }
            drop(s);
        }
        let builder = b.borrow();
        let r = robot.get().inner.clone();
        let qb = guarded("QpController", || builder.make(py, &r))?;
        let c = core("QpController", || qb.build())?;
        let base = Controller::new(py, &r, AnyController::Qp(Box::new(c)))?;
        let shared = base.shared.clone();
        Ok(PyClassInitializer::from(base).add_subclass(QpController { shared }))
    }

    /// A builder (see ``QpBuilder``).
    #[staticmethod]
    fn builder(robot: &Bound<'_, Robot>) -> QpBuilder {
        QpBuilder {
            robot: robot.clone().unbind(),
            ops: Vec::new(),
            tasks: Vec::new(),
            limits: Vec::new(),
        }
    }

    /// The settings (a dict: soft_task, slack_weight, weights, velocity
    /// bounds, wheel_speed_max, the dampers, acceleration_limit, solver,
    /// fallback_damping, stuck_detection, priorities).
    #[getter]
    fn settings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.qp("QpController.settings", |q| q.settings().clone())?;
        settings_dict(py, &s)
    }

    /// The number of inequality rows (fixed for the controller's life).
    #[getter]
    fn n_inequalities(&self) -> PyResult<usize> {
        self.qp("QpController.n_inequalities", |q| q.n_inequalities())
    }

    /// ``(G, h)`` of the last cycle: G of shape (n_in, n_u), h of shape
    /// (n_in,); a row that does not apply is ``0 ≤ 1``.
    fn inequalities<'py>(&self, py: Python<'py>) -> PyResult<crate::convert::MatrixVector<'py>> {
        let (g, h) = self.qp("QpController.inequalities", |q| q.inequalities())?;
        Ok((crate::convert::arr2(py, &g), arr1(py, &h)))
    }

    /// The certificate of the last command against the QP it answers.
    #[getter]
    fn certificate(&self) -> PyResult<Certificate> {
        self.qp("QpController.certificate", |q| Certificate { inner: q.certificate() })
    }

    /// Evaluates the last command's certificate again (its cost is the
    /// certificate's share of a cycle).
    fn recertify(&self) -> PyResult<Certificate> {
        self.qp("QpController.recertify", |q| Certificate { inner: q.recertify() })
    }

    /// Which solver produced the last command: ``closed_form`` (no row
    /// active), ``active_set``, ``clarabel`` or ``fallback``.
    #[getter]
    fn solved_by(&self) -> PyResult<&'static str> {
        self.qp("QpController.solved_by", |q| match q.solved_by() {
            tandem::control::SolvedBy::ClosedForm => "closed_form",
            tandem::control::SolvedBy::ActiveSet { .. } => "active_set",
            tandem::control::SolvedBy::Clarabel => "clarabel",
            tandem::control::SolvedBy::Fallback => "fallback",
        })
    }

    /// Whether the last cycle called Clarabel.
    #[getter]
    fn clarabel_called(&self) -> PyResult<bool> {
        self.qp("QpController.clarabel_called", |q| q.clarabel_called())
    }

    /// ``max_r (G_r u − h_r)`` for the last command (≤ 0 when every row
    /// holds).
    #[getter]
    fn max_violation(&self) -> PyResult<f64> {
        self.qp("QpController.max_violation", |q| q.max_violation())
    }

    /// Dampers (joint, steering, obstacle) active at the last cycle.
    #[getter]
    fn active_dampers(&self) -> PyResult<usize> {
        self.qp("QpController.active_dampers", |q| q.active_dampers())
    }

    /// Damper rows holding with equality at the last command.
    #[getter]
    fn binding_dampers(&self) -> PyResult<usize> {
        self.qp("QpController.binding_dampers", |q| q.binding_dampers())
    }
}

// ---------------------------------------------------------------------------
// The decomposition.

type DecOp =
    Box<dyn for<'r> Fn(tandem::control::DecomposedBuilder<'r>) -> tandem::control::DecomposedBuilder<'r> + Send + Sync>;

/// Builder of a ``DecomposedController`` (``DecomposedController.builder(robot)``):
/// each method sets one thing and returns the builder; ``build()``
/// validates and builds. Defaults: the EE position task of gain 1 1/s, the
/// transverse-function tracker with ε1 = 0.15 m, ε2 = 0.3 rad and K = (1,
/// 1, 1), the tangent heading, q_a⁰ = 0 (clamped into the limits), no
/// centring, α(0) = 0, an empty world.
#[pyclass(module = "tandem")]
pub struct DecomposedBuilder {
    robot: Py<Robot>,
    ops: Vec<DecOp>,
}

fn gain3(obj: &Bound<'_, PyAny>, field: &str) -> PyResult<[f64; 3]> {
    let v = vector(obj, field, 3)?;
    Ok([v[0], v[1], v[2]])
}

#[pymethods]
impl DecomposedBuilder {
    /// The EE task (at most as many rows as arm joints).
    fn task<'py>(mut slf: PyRefMut<'py, Self>, task: &Bound<'py, Task>) -> PyRefMut<'py, Self> {
        let t = task.get().inner.clone();
        slf.ops.push(Box::new(move |b| b.task(t.clone())));
        slf
    }

    /// The obstacles (distances are reported; the law has no obstacle term).
    fn obstacles<'py>(mut slf: PyRefMut<'py, Self>, obstacles: &Bound<'py, PyAny>) -> PyResult<PyRefMut<'py, Self>> {
        let o = obstacles_arg(obstacles)?;
        slf.ops.push(Box::new(move |b| b.obstacles(o.clone())));
        Ok(slf)
    }

    /// The transverse-function tracker: ε1 (m), ε2 (rad, in (0, π/2)) and
    /// the gain K (shape (3,), 1/s, > 0).
    #[pyo3(signature = (eps1, eps2, gain = None))]
    fn transverse<'py>(
        mut slf: PyRefMut<'py, Self>,
        eps1: f64,
        eps2: f64,
        gain: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<PyRefMut<'py, Self>> {
        let k = gain.map(|g| gain3(g, "gain")).transpose()?.unwrap_or([1.0; 3]);
        slf.ops.push(Box::new(move |b| b.transverse(eps1, eps2, k)));
        Ok(slf)
    }

    /// The plain tracker for admissible references, gains (k_x, k_y, k_θ).
    fn feasible_tracker<'py>(mut slf: PyRefMut<'py, Self>, gain: &Bound<'py, PyAny>) -> PyResult<PyRefMut<'py, Self>> {
        let k = gain3(gain, "gain")?;
        slf.ops.push(Box::new(move |b| b.feasible_tracker(k)));
        Ok(slf)
    }

    /// The heading law of the platform reference (a ``Heading``,
    /// ``"tangent"`` or a constant angle).
    fn heading<'py>(mut slf: PyRefMut<'py, Self>, heading: &Bound<'py, PyAny>) -> PyResult<PyRefMut<'py, Self>> {
        let h = heading_arg(heading)?;
        slf.ops.push(Box::new(move |b| b.heading(h)));
        Ok(slf)
    }

    /// The preferred arm posture q_a⁰ (shape (n_a,)).
    fn preferred_arm<'py>(mut slf: PyRefMut<'py, Self>, q_a: &Bound<'py, PyAny>) -> PyResult<PyRefMut<'py, Self>> {
        let v = floats(q_a, "preferred_arm", true)?.to_vec();
        slf.ops.push(Box::new(move |b| b.preferred_arm(v.clone())));
        Ok(slf)
    }

    /// The null-space centring gain k_c on q_a⁰ (≥ 0, 1/s).
    fn centring_gain(mut slf: PyRefMut<'_, Self>, k_c: f64) -> PyRefMut<'_, Self> {
        slf.ops.push(Box::new(move |b| b.centring_gain(k_c)));
        slf
    }

    /// The tracker's initial state α(0).
    fn alpha0(mut slf: PyRefMut<'_, Self>, alpha0: f64) -> PyRefMut<'_, Self> {
        slf.ops.push(Box::new(move |b| b.alpha0(alpha0)));
        slf
    }

    /// Validates everything and builds the controller.
    fn build(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let robot = self.robot.bind(py).get().inner.clone();
        let c = core("DecomposedBuilder.build", || {
            let mut b = DecomposedController::builder(&robot);
            for op in &self.ops {
                b = op(b);
            }
            b.build()
        })?;
        wrap(py, &robot, AnyController::Decomposed(SendDecomposed(c)))
    }
}

/// The decomposition approach (unicycle platforms): a platform reference
/// planned from the EE target (the pose from which the arm at its
/// preferred posture reaches it, with a heading law), tracked with
/// Morin–Samson transverse functions even when it is not admissible, and
/// an arm that compensates the rest.
///
/// Build it with keywords — ``DecomposedController(robot, task=...,
/// obstacles=[...], eps1=0.15, eps2=0.3, gain_k=(1, 1, 1),
/// tracker="transverse" | "feasible", heading="tangent" | angle |
/// Heading.facing(...), preferred_arm=..., centring_gain=0.0,
/// alpha0=0.0)`` — or with ``DecomposedController.builder(robot)``. Its
/// internal state α is ``state``; a loop that integrates the plant itself
/// integrates ``state`` with ``Command.state_rate``.
#[pyclass(extends = Controller, frozen, module = "tandem", name = "DecomposedController")]
pub struct DecomposedController_ {
    shared: Arc<Shared>,
}

#[pymethods]
impl DecomposedController_ {
    #[new]
    #[pyo3(signature = (robot, *, task = None, obstacles = None, tracker = "transverse", eps1 = 0.15, eps2 = 0.3, gain_k = None, heading = None, preferred_arm = None, centring_gain = 0.0, alpha0 = 0.0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        robot: &Bound<'_, Robot>,
        task: Option<&Bound<'_, Task>>,
        obstacles: Option<&Bound<'_, PyAny>>,
        tracker: &str,
        eps1: f64,
        eps2: f64,
        gain_k: Option<&Bound<'_, PyAny>>,
        heading: Option<&Bound<'_, PyAny>>,
        preferred_arm: Option<&Bound<'_, PyAny>>,
        centring_gain: f64,
        alpha0: f64,
    ) -> PyResult<PyClassInitializer<Self>> {
        let r = robot.get().inner.clone();
        let task = arg_task(task);
        let obstacles = obstacles.map(obstacles_arg).transpose()?;
        let k = gain_k.map(|g| gain3(g, "gain_k")).transpose()?.unwrap_or([1.0; 3]);
        let h = heading.map(heading_arg).transpose()?;
        let qa = preferred_arm
            .map(|q| vector(q, "preferred_arm", r.arm().dof()).map(|v| v.to_vec()))
            .transpose()?;
        let feasible = match tracker {
            "transverse" => false,
            "feasible" => true,
            other => {
                return Err(invalid(
                    "tracker",
                    format!("unknown tracker '{other}'; expected transverse or feasible"),
                ));
            }
        };
        let c = core("DecomposedController", || {
            let mut b = DecomposedController::builder(&r)
                .centring_gain(centring_gain)
                .alpha0(alpha0);
            b = if feasible {
                b.feasible_tracker(k)
            } else {
                b.transverse(eps1, eps2, k)
            };
            if let Some(t) = task {
                b = b.task(t);
            }
            if let Some(o) = obstacles {
                b = b.obstacles(o);
            }
            if let Some(h) = h {
                b = b.heading(h);
            }
            if let Some(qa) = qa {
                b = b.preferred_arm(qa);
            }
            b.build()
        })?;
        let base = Controller::new(py, &r, AnyController::Decomposed(SendDecomposed(c)))?;
        let shared = base.shared.clone();
        Ok(PyClassInitializer::from(base).add_subclass(DecomposedController_ { shared }))
    }

    /// A builder (see ``DecomposedBuilder``).
    #[staticmethod]
    fn builder(robot: &Bound<'_, Robot>) -> DecomposedBuilder {
        DecomposedBuilder {
            robot: robot.clone().unbind(),
            ops: Vec::new(),
        }
    }

    /// The platform reference (x_r, y_r, θ_r) of the last cycle: shape (3,).
    #[getter]
    fn platform_reference<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let g = self
            .shared
            .with("DecomposedController.platform_reference", |c| match c {
                AnyController::Decomposed(d) => Ok(*d.0.platform_reference()),
                _ => Err(raise(Kind::Internal, "not a decomposed controller", None, None)),
            })?;
        Ok(arr1(py, g.as_slice()))
    }

    /// The lateral body velocity ν_{r,y} of the last platform reference
    /// (m/s; 0 iff it is admissible for a unicycle).
    #[getter]
    fn lateral_reference_velocity(&self) -> PyResult<f64> {
        self.shared
            .with("DecomposedController.lateral_reference_velocity", |c| match c {
                AnyController::Decomposed(d) => Ok(d.0.lateral_reference_velocity()),
                _ => Err(raise(Kind::Internal, "not a decomposed controller", None, None)),
            })
    }
}

// ---------------------------------------------------------------------------
// Commands.

/// The KKT certificate of a QP command: the worst normalised residual of
/// each condition (primal feasibility of the inequality rows, the task
/// equality, dual feasibility, stationarity, complementarity). A command is
/// ``solved`` only if ``certified()``.
#[pyclass(frozen, module = "tandem")]
#[derive(Clone, Copy)]
pub struct Certificate {
    inner: CoreCertificate,
}

#[pymethods]
impl Certificate {
    /// Tolerance on ``primal`` (a distance in u-space) and ``equality``.
    #[classattr]
    const PRIMAL_TOLERANCE: f64 = CoreCertificate::PRIMAL_TOLERANCE;
    /// Tolerance on ``dual``.
    #[classattr]
    const DUAL_TOLERANCE: f64 = CoreCertificate::DUAL_TOLERANCE;
    /// Tolerance on ``stationarity``.
    #[classattr]
    const STATIONARITY_TOLERANCE: f64 = CoreCertificate::STATIONARITY_TOLERANCE;
    /// Tolerance on ``complementarity``.
    #[classattr]
    const COMPLEMENTARITY_TOLERANCE: f64 = CoreCertificate::COMPLEMENTARITY_TOLERANCE;

    /// Largest inequality-row violation (a distance in u-space, ≥ 0).
    #[getter]
    fn primal(&self) -> f64 {
        self.inner.primal
    }

    /// Relative residual of the equality rows (hard task; 0 without).
    #[getter]
    fn equality(&self) -> f64 {
        self.inner.equality
    }

    /// Largest negative multiplier, relative.
    #[getter]
    fn dual(&self) -> f64 {
        self.inner.dual
    }

    /// Relative stationarity residual.
    #[getter]
    fn stationarity(&self) -> f64 {
        self.inner.stationarity
    }

    /// Largest multiplier × slack product, relative.
    #[getter]
    fn complementarity(&self) -> f64 {
        self.inner.complementarity
    }

    /// Every row holds.
    fn feasible(&self) -> bool {
        self.inner.feasible()
    }

    /// Feasible and optimal: the command is the QP's minimiser.
    fn certified(&self) -> bool {
        self.inner.certified()
    }

    /// The residuals as a dict.
    fn as_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("primal", self.inner.primal)?;
        d.set_item("equality", self.inner.equality)?;
        d.set_item("dual", self.inner.dual)?;
        d.set_item("stationarity", self.inner.stationarity)?;
        d.set_item("complementarity", self.inner.complementarity)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        let c = &self.inner;
        format!(
            "Certificate(primal={:e}, equality={:e}, dual={:e}, stationarity={:e}, complementarity={:e})",
            c.primal, c.equality, c.dual, c.stationarity, c.complementarity
        )
    }
}

/// The output of one control cycle: the command ``u`` (float64, shape
/// (n_u,), u = (η, ζ)), how it was obtained (``status``) and the cycle's
/// diagnostics.
///
/// ``status`` is ``exact`` or ``damped`` (pseudo-inverse law), ``solved``
/// (QP, certified), ``feasible_uncertified`` (QP: every row holds,
/// optimality unproved), ``distance_unproved`` (QP: every row holds, but
/// the next-step check could not prove the distance after the step),
/// ``fallback_soft_task``,
/// ``fallback_no_acceleration_limit``, ``fallback_relaxed_dampers``,
/// ``fallback_box_only``, ``fallback_damped_pinv``, ``fallback_safe_stop``
/// (the QP fell back; ``fallback_reason`` says why and ``unmet`` which row
/// kinds the command does not satisfy) or ``safe_stop`` (u = 0).
#[pyclass(frozen, module = "tandem")]
pub struct Command {
    u: Py<PyArray1<f64>>,
    n_eta: usize,
    status: ControlStatus,
    diagnostics: tandem::control::Diagnostics,
    task_errors: Vec<f64>,
    state_rate: Vec<f64>,
}

impl Command {
    fn new(py: Python<'_>, c: &tandem::control::Command, n_eta: usize) -> Self {
        Command {
            u: arr1(py, &c.u).unbind(),
            n_eta,
            status: c.status,
            diagnostics: c.diagnostics,
            task_errors: c.task_errors.clone(),
            state_rate: c.state_rate.clone(),
        }
    }
}

fn fallback_name(f: Fallback) -> &'static str {
    match f {
        Fallback::SoftTask => "soft_task",
        Fallback::NoAccelerationLimit => "no_acceleration_limit",
        Fallback::RelaxedDampers => "relaxed_dampers",
        Fallback::BoxOnly => "box_only",
        Fallback::DampedPseudoInverse => "damped_pinv",
        Fallback::SafeStop => "safe_stop",
    }
}

#[pymethods]
impl Command {
    /// u = (η, ζ): shape (n_u,). The same array on every read.
    #[getter]
    fn u(&self, py: Python<'_>) -> Py<PyArray1<f64>> {
        self.u.clone_ref(py)
    }

    /// η = (η_p, q̇_a): a copy of the first n_eta components of u.
    #[getter]
    fn eta<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let u = self.u.bind(py).try_readonly().map_err(|e| invalid("u", e))?;
        Ok(arr1(py, &u.as_slice()?[..self.n_eta]))
    }

    /// ζ, the steering rates: a copy of the last δ_s components of u.
    #[getter]
    fn zeta<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let u = self.u.bind(py).try_readonly().map_err(|e| invalid("u", e))?;
        Ok(arr1(py, &u.as_slice()?[self.n_eta..]))
    }

    /// The status's short name (see the class docs).
    #[getter]
    fn status(&self) -> &'static str {
        self.status.name()
    }

    /// The status with its details, e.g.
    /// ``fallback_box_only (infeasible; unmet: obstacles)``.
    #[getter]
    fn status_detail(&self) -> String {
        self.status.to_string()
    }

    /// Whether u = 0 because no law gave a usable command.
    #[getter]
    fn is_safe_stop(&self) -> bool {
        self.status.is_safe_stop()
    }

    /// The fallback that produced the command (``soft_task``,
    /// ``no_acceleration_limit``, ``relaxed_dampers``, ``box_only``,
    /// ``damped_pinv``, ``safe_stop``), or None.
    #[getter]
    fn fallback(&self) -> Option<&'static str> {
        match self.status {
            ControlStatus::FellBack { fallback, .. } => Some(fallback_name(fallback)),
            _ => None,
        }
    }

    /// Why the QP before the fallback chain failed, or None.
    #[getter]
    fn fallback_reason(&self) -> Option<String> {
        match self.status {
            ControlStatus::FellBack { reason, .. } => Some(reason.to_string()),
            _ => None,
        }
    }

    /// The kinds of the primary QP's rows the command does not satisfy
    /// (``velocity``, ``acceleration``, ``wheel_speed``, ``joint_limits``,
    /// ``obstacles``, ``user``); empty unless the QP fell back.
    #[getter]
    fn unmet(&self) -> Vec<String> {
        match self.status {
            ControlStatus::FellBack { unmet, .. } if !unmet.none() => {
                unmet.names().split('+').map(String::from).collect()
            }
            _ => Vec::new(),
        }
    }

    /// μ² of a ``damped`` cycle, or None.
    #[getter]
    fn damping(&self) -> Option<f64> {
        match self.status {
            ControlStatus::Damped { mu2 } => Some(mu2),
            _ => None,
        }
    }

    /// ‖e‖ of the task error (m, or m and rad for pose tasks).
    #[getter]
    fn error_norm(&self) -> f64 {
        self.diagnostics.error_norm
    }

    /// Whole-system manipulability w on the task rows.
    #[getter]
    fn manipulability(&self) -> f64 {
        self.diagnostics.manipulability
    }

    /// Arm-only manipulability w_a on the task rows.
    #[getter]
    fn arm_manipulability(&self) -> f64 {
        self.diagnostics.arm_manipulability
    }

    /// Smallest signed distance over the world's pairs (m), or None
    /// without pairs.
    #[getter]
    fn min_distance(&self) -> Option<f64> {
        self.diagnostics.min_distance
    }

    /// The value of the criterion P.
    #[getter]
    fn criterion(&self) -> f64 {
        self.diagnostics.criterion
    }

    /// Decomposition: lateral body velocity of the platform reference (m/s).
    #[getter]
    fn reference_lateral_velocity(&self) -> Option<f64> {
        self.diagnostics.reference_lateral_velocity
    }

    /// QP: Clarabel's iterations when the cycle called it, else None.
    #[getter]
    fn solver_iterations(&self) -> Option<u32> {
        self.diagnostics.solver_iterations
    }

    /// QP: the command's certificate against the QP it answers, or None
    /// (other laws, non-QP fallbacks).
    #[getter]
    fn certificate(&self) -> Option<Certificate> {
        self.diagnostics.certificate.map(|inner| Certificate { inner })
    }

    /// QP: the task error has stopped decreasing while constraints bind.
    #[getter]
    fn stuck(&self) -> bool {
        self.diagnostics.stuck
    }

    /// QP: ‖e‖ of each task added through the contract, in the order they
    /// were added: shape (k,).
    #[getter]
    fn task_errors<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arr1(py, &self.task_errors)
    }

    /// Time derivative of the controller's internal state (the
    /// decomposition's α̇; empty otherwise).
    #[getter]
    fn state_rate<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arr1(py, &self.state_rate)
    }

    /// The diagnostics as a dict (``certificate`` as a dict or None).
    fn diagnostics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let g = &self.diagnostics;
        d.set_item("error_norm", g.error_norm)?;
        d.set_item("manipulability", g.manipulability)?;
        d.set_item("arm_manipulability", g.arm_manipulability)?;
        d.set_item("min_distance", g.min_distance)?;
        d.set_item("criterion", g.criterion)?;
        d.set_item("reference_lateral_velocity", g.reference_lateral_velocity)?;
        d.set_item("solver_iterations", g.solver_iterations)?;
        d.set_item(
            "certificate",
            match g.certificate {
                Some(c) => Certificate { inner: c }.as_dict(py)?.into_any(),
                None => py.None().into_bound(py),
            },
        )?;
        d.set_item("stuck", g.stuck)?;
        Ok(d)
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let u = self.u.bind(py).try_readonly().map_err(|e| invalid("u", e))?;
        Ok(format!(
            "Command(status='{}', u={:?}, error_norm={:e})",
            self.status,
            u.as_slice()?,
            self.diagnostics.error_norm
        ))
    }
}

// ---------------------------------------------------------------------------
// Worlds and handles.

/// The obstacles a controller sees (``controller.world``): add, move and
/// remove them between cycles. Moving an obstacle allocates nothing; its
/// next cycle sees the new pose.
#[pyclass(frozen, module = "tandem")]
pub struct World {
    shared: Arc<Shared>,
}

#[pymethods]
impl World {
    /// Adds an obstacle (validated first) and returns its handle.
    fn add(&self, obstacle: &Bound<'_, Obstacle>) -> PyResult<ObstacleHandle> {
        let o = obstacle.get().inner.clone();
        let name = o.name.clone();
        let id = self
            .shared
            .with("World.add", |c| c.as_dyn().world_mut().add(o).map_err(to_py))?;
        Ok(ObstacleHandle {
            shared: self.shared.clone(),
            id,
            name,
        })
    }

    /// Removes the obstacle of a handle.
    fn remove(&self, handle: &Bound<'_, ObstacleHandle>) -> PyResult<()> {
        handle.get().remove()
    }

    /// Removes every obstacle (the self-collision pairs stay).
    fn clear(&self) -> PyResult<()> {
        self.shared.with("World.clear", |c| {
            c.as_dyn().world_mut().clear();
            Ok(())
        })
    }

    /// The handles of the obstacles, in order.
    fn handles(&self) -> PyResult<Vec<ObstacleHandle>> {
        let items = self.shared.with("World.handles", |c| {
            let w = c.as_ref().world();
            Ok(w.ids()
                .iter()
                .zip(w.obstacles())
                .map(|(id, o)| (*id, o.name.clone()))
                .collect::<Vec<_>>())
        })?;
        Ok(items
            .into_iter()
            .map(|(id, name)| ObstacleHandle {
                shared: self.shared.clone(),
                id,
                name,
            })
            .collect())
    }

    /// Copies of the obstacles at their current poses.
    fn obstacles(&self) -> PyResult<Vec<Obstacle>> {
        self.shared.with("World.obstacles", |c| {
            Ok(c.as_ref()
                .world()
                .obstacles()
                .map(|o| Obstacle { inner: o.clone() })
                .collect())
        })
    }

    /// The smallest signed distance of the last cycle over all pairs (m),
    /// or None without pairs.
    #[getter]
    fn min_distance(&self) -> PyResult<Option<f64>> {
        self.shared
            .with("World.min_distance", |c| Ok(c.as_ref().world().min_distance()))
    }

    /// The distance reports of the last cycle, one dict per pair:
    /// ``body`` (the robot body), ``other`` (an obstacle's name or another
    /// body), ``distance`` (m, negative = penetration), ``point_robot``,
    /// ``point_other``, ``normal`` (from the other shape to the robot) and
    /// ``exact``.
    fn distances<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        type Row = (String, String, f64, [f64; 3], [f64; 3], [f64; 3], usize);
        let rows: Vec<Row> = self.shared.with("World.distances", |c| {
            let w = c.as_ref().world();
            let names: Vec<String> = w.obstacles().map(|o| o.name.clone()).collect();
            let bodies = w.bodies();
            Ok(w.reports()
                .iter()
                .map(|r| {
                    let other = match r.target {
                        tandem::collision::PairTarget::Obstacle(i) => names.get(i).cloned().unwrap_or_default(),
                        tandem::collision::PairTarget::Body(b) => {
                            bodies.get(b).map(|s| s.name.clone()).unwrap_or_default()
                        }
                    };
                    (
                        bodies.get(r.robot_body).map(|s| s.name.clone()).unwrap_or_default(),
                        other,
                        r.distance,
                        r.point_robot.into(),
                        r.point_other.into(),
                        r.normal.into(),
                        r.element,
                    )
                })
                .collect())
        })?;
        rows.into_iter()
            .map(|(body, other, d, pr, po, n, element)| {
                let x = PyDict::new(py);
                x.set_item("body", body)?;
                x.set_item("other", other)?;
                x.set_item("distance", d)?;
                x.set_item("point_robot", arr1(py, &pr))?;
                x.set_item("point_other", arr1(py, &po))?;
                x.set_item("normal", arr1(py, &n))?;
                // Reports are kept for the pairs within the cutoff only, and
                // those are exact.
                x.set_item("exact", true)?;
                x.set_item("element", element)?;
                Ok(x)
            })
            .collect()
    }

    fn __len__(&self) -> PyResult<usize> {
        self.shared
            .with("World.__len__", |c| Ok(c.as_ref().world().n_obstacles()))
    }

    fn __repr__(&self) -> PyResult<String> {
        Ok(format!("World(obstacles={})", self.__len__()?))
    }
}

/// The handle of an obstacle in a controller's world (``world.add``): move
/// it with ``set_pose`` and ``set_velocity`` between cycles, take it out
/// with ``remove``. Using a removed handle raises
/// ``tandem.UnknownObstacleError``.
#[pyclass(frozen, module = "tandem")]
pub struct ObstacleHandle {
    shared: Arc<Shared>,
    id: ObstacleId,
    name: String,
}

#[pymethods]
impl ObstacleHandle {
    /// Sets the pose: ``position`` (3,) and ``rotation`` (3, 3) or ``rpy``
    /// (3,) (identity when neither is given). Allocation-free.
    #[pyo3(signature = (position, rotation = None, rpy = None))]
    fn set_pose(
        &self,
        position: &Bound<'_, PyAny>,
        rotation: Option<&Bound<'_, PyAny>>,
        rpy: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let p = pose(Some(position), rotation, rpy, "")?;
        self.shared.with("ObstacleHandle.set_pose", |c| {
            c.as_dyn().world_mut().set_pose(self.id, p).map_err(to_py)
        })
    }

    /// Sets the linear velocity (m/s, shape (3,)), used in the damper rows'
    /// rate offset.
    fn set_velocity(&self, velocity: &Bound<'_, PyAny>) -> PyResult<()> {
        let v = vec3(velocity, "velocity")?;
        self.shared.with("ObstacleHandle.set_velocity", |c| {
            c.as_dyn().world_mut().set_velocity(self.id, v).map_err(to_py)
        })
    }

    /// Removes the obstacle from its world.
    fn remove(&self) -> PyResult<()> {
        self.shared.with("ObstacleHandle.remove", |c| {
            c.as_dyn().world_mut().remove(self.id).map(|_| ()).map_err(to_py)
        })
    }

    /// The obstacle as it stands (a copy).
    #[getter]
    fn obstacle(&self) -> PyResult<Obstacle> {
        self.shared.with("ObstacleHandle.obstacle", |c| {
            c.as_ref()
                .world()
                .obstacle(self.id)
                .map(|o| Obstacle { inner: o.clone() })
                .map_err(to_py)
        })
    }

    /// The current pose (4 × 4).
    #[getter]
    fn pose<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let t = self.shared.with("ObstacleHandle.pose", |c| {
            c.as_ref().world().obstacle(self.id).map(|o| o.pose).map_err(to_py)
        })?;
        Ok(homogeneous(py, &t))
    }

    /// Whether the obstacle is still in its world.
    #[getter]
    fn alive(&self) -> PyResult<bool> {
        self.shared.with("ObstacleHandle.alive", |c| {
            Ok(c.as_ref().world().index(self.id).is_ok())
        })
    }

    /// The handle's number (unique in its world, never reused).
    #[getter]
    fn id(&self) -> u64 {
        self.id.0
    }

    /// The obstacle's name.
    #[getter]
    fn name(&self) -> &str {
        &self.name
    }

    /// The shape as a dict.
    #[getter]
    fn shape<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.shared.with("ObstacleHandle.shape", |c| {
            c.as_ref()
                .world()
                .obstacle(self.id)
                .map(|o| o.shape.clone())
                .map_err(to_py)
        })?;
        shape_dict(py, &s)
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<ObstacleHandle>()
            .is_ok_and(|o| Arc::ptr_eq(&o.get().shared, &self.shared) && o.get().id == self.id)
    }

    fn __hash__(&self) -> u64 {
        (Arc::as_ptr(&self.shared) as u64) ^ self.id.0.rotate_left(32)
    }

    fn __repr__(&self) -> String {
        format!("ObstacleHandle(#{}, '{}')", self.id.0, self.name)
    }
}

/// Times the Rust cycle alone: `controller.step` at each state and target
/// in order, each timed inside Rust. Returns the times in µs (used by
/// python/bench/step_overhead.py to compare with the Python call).
#[pyfunction]
fn _rust_step_times<'py>(
    py: Python<'py>,
    controller: &Bound<'py, Controller>,
    qs: &Bound<'py, PyAny>,
    targets: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let c = controller.get();
    let qs = crate::convert::rows(qs, "qs", c.nq)?;
    let ts = crate::convert::rows(targets, "targets", 3)?;
    if qs.len() != ts.len() {
        return Err(invalid("targets", "need one target per state"));
    }
    let times = c.shared.with("_rust_step_times", |ctl| {
        let ctl = ctl.as_dyn();
        let mut times = Vec::with_capacity(qs.len());
        for (q, p) in qs.iter().zip(&ts) {
            let target = tandem::target::Target::at(nalgebra::Vector3::new(p[0], p[1], p[2]));
            let t0 = std::time::Instant::now();
            let cmd = ctl.step(q, &target).map_err(to_py)?;
            std::hint::black_box(cmd.u[0]);
            times.push(t0.elapsed().as_secs_f64() * 1e6);
        }
        Ok(times)
    })?;
    Ok(arr1(py, &times))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Controller>()?;
    m.add_class::<PinvController>()?;
    m.add_class::<PinvBuilder>()?;
    m.add_class::<QpController>()?;
    m.add_class::<QpBuilder>()?;
    m.add_class::<DecomposedController_>()?;
    m.add_class::<DecomposedBuilder>()?;
    m.add_class::<Command>()?;
    m.add_class::<Certificate>()?;
    m.add_class::<World>()?;
    m.add_class::<ObstacleHandle>()?;
    m.add_function(wrap_pyfunction!(_rust_step_times, m)?)?;
    let _ = arr2_rows;
    Ok(())
}
