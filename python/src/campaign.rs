//! Scenario files and the campaigns: `run`, `compare`, `stress` and
//! `merge_stress`. Every campaign runs with the GIL released, so that
//! threads (or the workers of a process pool) run in parallel.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::control::{Obstacle, Target, Task};
use crate::controllers::{AnyController, SendDecomposed, wrap};
use crate::convert::{arr1, arr2_rows, to_py_object};
use crate::errors::{Kind, core, internal, invalid, invalid_type, raise, to_py};
use crate::robot::Robot;
use tandem::problem::{ControllerKind, Scenario as CoreScenario};
use tandem::sim::{Integrator, LogRow, Summary, SummaryAccumulator};

/// A scenario file, loaded and validated: robot, initial state, task,
/// trajectory, controller settings, obstacles and simulation settings
/// (the format of ``problems/*.toml``; unknown keys refused, errors name
/// the file and the field).
///
/// ``Scenario(path)`` loads a file; ``Scenario.builtin("blackboard")``
/// the built-in one. ``controller()`` builds the file's controller (a
/// ``PinvController``, ``QpController`` or ``DecomposedController``),
/// ``target(t)`` samples its trajectory: together they drive a loop of
/// your own that reproduces ``tandem.run``.
#[pyclass(frozen, module = "tandem")]
pub struct Scenario {
    pub inner: Arc<CoreScenario>,
}

#[pymethods]
impl Scenario {
    #[new]
    fn new(path: PathBuf) -> PyResult<Self> {
        core("Scenario", || CoreScenario::from_file(&path)).map(|s| Scenario { inner: Arc::new(s) })
    }

    /// A built-in scenario by name (``blackboard``).
    #[staticmethod]
    fn builtin(name: &str) -> PyResult<Self> {
        core("Scenario.builtin", || CoreScenario::builtin(name)).map(|s| Scenario { inner: Arc::new(s) })
    }

    /// A scenario held in a string; ``base_dir`` resolves relative paths
    /// (the robot file), ``name`` is the default name.
    #[staticmethod]
    #[pyo3(signature = (text, base_dir = None, name = "scenario"))]
    fn from_toml(text: &str, base_dir: Option<PathBuf>, name: &str) -> PyResult<Self> {
        let dir = base_dir.unwrap_or_else(|| PathBuf::from("."));
        core("Scenario.from_toml", || {
            CoreScenario::from_toml_str(text, &dir, Path::new("<string>"), name)
        })
        .map(|s| Scenario { inner: Arc::new(s) })
    }

    /// The scenario's name.
    #[getter]
    fn name(&self) -> &str {
        &self.inner.name
    }

    /// Its description.
    #[getter]
    fn description(&self) -> &str {
        &self.inner.description
    }

    /// The robot.
    #[getter]
    fn robot(&self) -> Robot {
        Robot::new(self.inner.robot.clone())
    }

    /// The initial configuration q0: shape (nq,).
    #[getter]
    fn q0<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arr1(py, &self.inner.q0)
    }

    /// The EE task.
    #[getter]
    fn task(&self) -> Task {
        Task {
            inner: self.inner.task.clone(),
        }
    }

    /// The time step dt, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.inner.simulation.dt
    }

    /// The duration, s.
    #[getter]
    fn duration(&self) -> f64 {
        self.inner.simulation.duration
    }

    /// The number of logged steps of a complete run, ``round(duration/dt) + 1``.
    #[getter]
    fn n_steps(&self) -> usize {
        (self.inner.simulation.duration / self.inner.simulation.dt).round() as usize + 1
    }

    /// ``"rk4"`` (the law re-evaluated at each stage) or ``"zoh"`` (u held
    /// over each step, integrated exactly by ``Robot.integrate``).
    #[getter]
    fn integrator(&self) -> &'static str {
        match self.inner.simulation.integrator {
            Integrator::Rk4 => "rk4",
            Integrator::Zoh => "zoh",
        }
    }

    /// The controller kind of the file (``pinv``, ``qp``, ``decomposed``).
    #[getter]
    fn controller_kind(&self) -> &'static str {
        self.inner.controller.kind().name()
    }

    /// What the file asks for that is legal but suspicious.
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.inner.warnings.clone()
    }

    /// The obstacles, at their poses at t = 0 (those with a velocity move
    /// with it during a run).
    #[getter]
    fn obstacles(&self) -> Vec<Obstacle> {
        self.inner
            .obstacles
            .iter()
            .map(|o| Obstacle { inner: o.clone() })
            .collect()
    }

    /// The target of the trajectory at time t (s).
    fn target(&self, t: f64) -> PyResult<Target> {
        if !t.is_finite() {
            return Err(invalid("t", format!("must be finite, got {t}")));
        }
        Ok(Target {
            inner: self.inner.reference.sample(t),
        })
    }

    /// The file's controller, built as ``tandem.run`` builds it.
    fn controller(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let s = &self.inner;
        let c = core("Scenario.controller", || {
            Ok(match s.controller.kind() {
                ControllerKind::Pinv => AnyController::Pinv(s.pinv_controller()?),
                ControllerKind::Qp => AnyController::Qp(Box::new(s.qp_controller()?)),
                ControllerKind::Decomposed => AnyController::Decomposed(SendDecomposed(s.decomposed_controller()?)),
            })
        })?;
        wrap(py, &Arc::new(s.robot.clone()), c)
    }

    /// The pseudo-inverse controller of the scenario (its own for a
    /// ``pinv`` file, the ``tandem compare`` side of a ``qp`` file).
    fn pinv_controller(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let c = core("Scenario.pinv_controller", || self.inner.pinv_controller())?;
        wrap(py, &Arc::new(self.inner.robot.clone()), AnyController::Pinv(c))
    }

    /// The QP controller of the scenario (its own for a ``qp`` file, the
    /// QP defaults with its task, criteria and obstacles otherwise).
    fn qp_controller(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let c = core("Scenario.qp_controller", || self.inner.qp_controller())?;
        wrap(py, &Arc::new(self.inner.robot.clone()), AnyController::Qp(Box::new(c)))
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario('{}', robot='{}', controller='{}', {} steps of {} s)",
            self.inner.name,
            self.inner.robot.name(),
            self.inner.controller.kind().name(),
            self.n_steps(),
            self.inner.simulation.dt
        )
    }
}

/// A scenario argument: a `Scenario`, a path, or the name of a built-in
/// scenario (as `tandem run` reads it).
fn scenario_arg(obj: &Bound<'_, PyAny>) -> PyResult<Arc<CoreScenario>> {
    if let Ok(s) = obj.cast::<Scenario>() {
        return Ok(s.get().inner.clone());
    }
    let path: PathBuf = obj.extract().map_err(|_| {
        invalid_type(
            "scenario",
            "expected a tandem.Scenario, a path or a built-in scenario's name",
        )
    })?;
    let s = if path.exists() {
        core("scenario", || CoreScenario::from_file(&path))?
    } else {
        let name = path.to_string_lossy().into_owned();
        core("scenario", || CoreScenario::builtin(&name)).map_err(|e| {
            raise(
                Kind::File,
                format!("{}: no such file, and {}", path.display(), e.value(obj.py())),
                None,
                Some(&path),
            )
        })?
    };
    Ok(Arc::new(s))
}

/// The logged rows of a run, column by column.
#[derive(Default)]
struct Columns {
    nq: usize,
    nu: usize,
    m: usize,
    t: Vec<f64>,
    q: Vec<f64>,
    u: Vec<f64>,
    xi: Vec<f64>,
    xi_ref: Vec<f64>,
    error_norm: Vec<f64>,
    manipulability: Vec<f64>,
    arm_manipulability: Vec<f64>,
    min_distance: Vec<f64>,
    min_joint_margin: Vec<f64>,
    nonholonomic_residual: Vec<f64>,
    reference_lateral_velocity: Vec<f64>,
    status: Vec<&'static str>,
    solver_iterations: Vec<i64>,
    certificate: Vec<f64>,
    fallback_reason: Vec<String>,
    unmet: Vec<String>,
    stuck: Vec<bool>,
    cycle_us: Vec<f64>,
}

impl Columns {
    fn new(nq: usize, nu: usize, m: usize) -> Self {
        Columns {
            nq,
            nu,
            m,
            ..Default::default()
        }
    }

    fn push(&mut self, r: &LogRow) {
        self.t.push(r.t);
        self.q.extend_from_slice(&r.q);
        self.u.extend_from_slice(&r.u);
        self.xi.extend_from_slice(&r.xi);
        self.xi_ref.extend_from_slice(&r.xi_ref);
        self.error_norm.push(r.error_norm);
        self.manipulability.push(r.manipulability);
        self.arm_manipulability.push(r.arm_manipulability);
        self.min_distance.push(r.min_distance.unwrap_or(f64::NAN));
        self.min_joint_margin.push(r.min_joint_margin.unwrap_or(f64::NAN));
        self.nonholonomic_residual.push(r.nonholonomic_residual);
        self.reference_lateral_velocity
            .push(r.reference_lateral_velocity.unwrap_or(f64::NAN));
        self.status.push(r.status);
        self.solver_iterations.push(r.solver_iterations.map_or(-1, i64::from));
        match r.certificate {
            Some(c) => {
                self.certificate
                    .extend_from_slice(&[c.primal, c.equality, c.dual, c.stationarity, c.complementarity])
            }
            None => self.certificate.extend_from_slice(&[f64::NAN; 5]),
        }
        self.fallback_reason
            .push(r.fallback_reason.map(|f| f.to_string()).unwrap_or_default());
        self.unmet.push(r.unmet.names());
        self.stuck.push(r.stuck);
        self.cycle_us.push(r.cycle_us);
    }

    /// A dict of arrays, one entry per logged quantity (see `run`).
    fn into_py(self, py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
        let n = self.t.len();
        let np = py.import("numpy")?;
        let d = PyDict::new(py);
        d.set_item("t", arr1(py, &self.t))?;
        d.set_item("q", arr2_rows(py, n, self.nq, self.q)?)?;
        d.set_item("u", arr2_rows(py, n, self.nu, self.u)?)?;
        d.set_item("xi", arr2_rows(py, n, self.m, self.xi)?)?;
        d.set_item("xi_ref", arr2_rows(py, n, self.m, self.xi_ref)?)?;
        d.set_item("error_norm", arr1(py, &self.error_norm))?;
        d.set_item("manipulability", arr1(py, &self.manipulability))?;
        d.set_item("arm_manipulability", arr1(py, &self.arm_manipulability))?;
        d.set_item("min_distance", arr1(py, &self.min_distance))?;
        d.set_item("min_joint_margin", arr1(py, &self.min_joint_margin))?;
        d.set_item("nonholonomic_residual", arr1(py, &self.nonholonomic_residual))?;
        d.set_item("reference_lateral_velocity", arr1(py, &self.reference_lateral_velocity))?;
        let strings = |v: Vec<String>| -> PyResult<Bound<'_, PyAny>> {
            let list = PyList::new(py, v)?;
            let kwargs = PyDict::new(py);
            kwargs.set_item("dtype", "str")?;
            np.call_method("array", (list,), Some(&kwargs))
        };
        d.set_item("status", strings(self.status.iter().map(|s| s.to_string()).collect())?)?;
        d.set_item(
            "solver_iterations",
            numpy::PyArray1::from_vec(py, self.solver_iterations),
        )?;
        d.set_item("certificate", arr2_rows(py, n, 5, self.certificate)?)?;
        d.set_item("fallback_reason", strings(self.fallback_reason)?)?;
        d.set_item("unmet", strings(self.unmet)?)?;
        d.set_item("stuck", numpy::PyArray1::from_vec(py, self.stuck))?;
        d.set_item("cycle_us", arr1(py, &self.cycle_us))?;
        Ok(d)
    }
}

/// A finished run, before its conversion to Python objects.
struct RunOut {
    summary: Summary,
    columns: Option<Columns>,
    violations: (usize, usize),
}

/// The steps closer than d_s − 1e−3 to an obstacle (or below 0 without
/// obstacle dampers) and outside the joint limits, as `tandem compare`
/// counts them.
fn count_violation(stopping: f64, r: &LogRow, v: &mut (usize, usize)) {
    v.0 += usize::from(r.min_distance.is_some_and(|d| d < stopping - 1e-3));
    v.1 += usize::from(r.min_joint_margin.is_some_and(|m| m < 0.0));
}

/// Runs one controller on a scenario in memory.
fn run_in_memory(
    s: &CoreScenario,
    controller: &mut dyn tandem::control::Controller,
    keep: bool,
    stopping: f64,
) -> tandem::Result<RunOut> {
    let mut monitor = s.monitor()?;
    let m = monitor.task().dim();
    let mut acc = SummaryAccumulator::new(monitor.task());
    let mut columns = keep.then(|| Columns::new(s.robot.nq(), s.robot.n_u(), m));
    let mut violations = (0, 0);
    let outcome = tandem::sim::simulate_streaming(
        controller,
        &mut s.reference.clone(),
        &mut monitor,
        &s.q0,
        &s.simulation,
        &mut |r| {
            acc.push(r);
            count_violation(stopping, r, &mut violations);
            if let Some(c) = columns.as_mut() {
                c.push(r);
            }
        },
    )?;
    let summary = acc.finish(&s.name, controller.name(), outcome.error.as_ref(), s.simulation.dt);
    Ok(RunOut {
        summary,
        columns,
        violations,
    })
}

/// Runs `f` with the GIL released; a panic in it becomes
/// `tandem.InternalError`.
fn detached<T: Send>(py: Python<'_>, what: &str, f: impl FnOnce() -> tandem::Result<T> + Send) -> PyResult<T> {
    let r = py.detach(|| std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)));
    match r {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(to_py(e)),
        Err(payload) => Err(internal(what, payload.as_ref())),
    }
}

fn run_dict<'py>(py: Python<'py>, s: &CoreScenario, out: RunOut, dir: Option<&Path>) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("failed", out.summary.error.is_some())?;
    d.set_item("summary", to_py_object(py, &out.summary)?)?;
    d.set_item(
        "trajectory",
        match out.columns {
            Some(c) => c.into_py(py)?.into_any(),
            None => py.None().into_bound(py),
        },
    )?;
    let columns = PyDict::new(py);
    columns.set_item("q", s.robot.q_names())?;
    columns.set_item("u", s.robot.u_names())?;
    columns.set_item("xi", s.monitor().map_err(to_py)?.xi_names())?;
    columns.set_item(
        "certificate",
        ["primal", "equality", "dual", "stationarity", "complementarity"],
    )?;
    d.set_item("columns", columns)?;
    d.set_item("warnings", s.warnings.clone())?;
    d.set_item("out", dir.map(|p| p.to_string_lossy().into_owned()))?;
    Ok(d)
}

/// Runs a scenario (a path, a ``Scenario`` or the name of a built-in
/// scenario) in closed loop, as ``tandem run`` does, with the GIL released.
///
/// With ``out`` (a folder), writes ``trajectory.csv``, ``summary.json``,
/// ``topview.svg`` and ``timeplots.svg`` there (a folder that exists and is
/// not empty is refused unless ``force``). Returns a dict:
///
/// * ``summary``: the ``summary.json`` fields (tracking errors, minimum
///   distance and joint margin, manipulability, status counts, cycle
///   times, ``error``/``error_step``/``error_time`` for a failed run);
/// * ``failed``: whether the run failed (the reason is
///   ``summary["error"]``; a failed run is a result, not an exception);
/// * ``trajectory`` (None with ``trajectory=False``): a dict of arrays,
///   one row per logged step — ``t`` (N,), ``q`` (N, nq), ``u`` (N, n_u),
///   ``xi`` and ``xi_ref`` (N, m), ``error_norm``, ``manipulability``,
///   ``arm_manipulability``, ``min_distance`` and ``min_joint_margin``
///   (NaN where there is none), ``nonholonomic_residual``,
///   ``reference_lateral_velocity``, ``status`` (str), ``solver_iterations``
///   (int, −1 when Clarabel was not called), ``certificate`` (N, 5; NaN
///   without), ``fallback_reason``, ``unmet`` (str), ``stuck`` (bool),
///   ``cycle_us``;
/// * ``columns``: the names of the columns of ``q``, ``u``, ``xi`` and
///   ``certificate``; ``warnings``; ``out``.
#[pyfunction]
#[pyo3(signature = (scenario, out = None, *, force = false, trajectory = true))]
fn run<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    out: Option<PathBuf>,
    force: bool,
    trajectory: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let s = scenario_arg(scenario)?;
    let result = detached(py, "run", || -> tandem::Result<RunOut> {
        let mut controller = s.controller()?;
        match &out {
            None => run_in_memory(&s, controller.as_mut(), trajectory, 0.0),
            Some(dir) => {
                tandem::report::prepare_out_dir(dir, tandem::report::RUN_FILES, force)?;
                let mut columns = trajectory.then(|| Columns::new(s.robot.nq(), s.robot.n_u(), s.task.dim()));
                let report =
                    tandem::report::run_controller_to_dir_with(&s, controller.as_mut(), dir, false, &mut |r| {
                        if let Some(c) = columns.as_mut() {
                            c.push(r);
                        }
                    })?;
                Ok(RunOut {
                    summary: report.summary,
                    columns,
                    violations: (0, 0),
                })
            }
        }
    })?;
    run_dict(py, &s, result, out.as_deref())
}

/// Compares controllers on one problem, with the GIL released.
///
/// One scenario (``pinv`` or ``qp``): the pseudo-inverse law against the
/// QP on it, as ``tandem compare PROBLEM``; runs labelled ``pinv`` and
/// ``qp``. Several scenarios (a list): one run per file, each with its own
/// controller, on the problem they share (same robot, start, task,
/// trajectory, obstacles, dt and duration; checked), labelled by their
/// names. With ``out``, writes the command-line tool's files there
/// (``comparison.md``, ``comparison.json``, ``comparison.svg`` and one
/// folder per run).
///
/// Returns ``{"runs": {label: run}, "table": str | None, "out": ...}``
/// where each run is as ``run`` returns it, plus ``violations``
/// (``distance_steps``: steps closer than the stopping distance d_s − 1
/// mm, ``joint_steps``: steps outside the joint limits) and ``scenario``.
/// ``table`` is the Markdown table (with ``out`` only).
#[pyfunction]
#[pyo3(signature = (scenarios, out = None, *, force = false, trajectory = true))]
fn compare<'py>(
    py: Python<'py>,
    scenarios: &Bound<'py, PyAny>,
    out: Option<PathBuf>,
    force: bool,
    trajectory: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let list: Vec<Arc<CoreScenario>> =
        if scenarios.cast::<PyList>().is_ok() || scenarios.cast::<pyo3::types::PyTuple>().is_ok() {
            scenarios
                .try_iter()?
                .map(|x| scenario_arg(&x?))
                .collect::<PyResult<_>>()?
        } else {
            vec![scenario_arg(scenarios)?]
        };
    if list.is_empty() {
        return Err(invalid("scenarios", "give at least one scenario"));
    }
    type Runs = Vec<(String, Arc<CoreScenario>, RunOut)>;
    let (runs, table): (Runs, Option<String>) = detached(py, "compare", || {
        let owned: Vec<CoreScenario> = list.iter().map(|s| (**s).clone()).collect();
        let single = owned.len() == 1;
        // The labels and the stopping distance of the table's violation rows.
        let (labels, sides): (Vec<String>, Vec<Arc<CoreScenario>>) = if single {
            tandem::report::check_comparable(&owned[0])?;
            (vec!["pinv".into(), "qp".into()], vec![list[0].clone(), list[0].clone()])
        } else {
            tandem::report::check_same_problem(&owned)?;
            (tandem::report::run_labels(&owned), list.clone())
        };
        let stopping = if single {
            owned[0].qp_settings()?.obstacles.map_or(0.0, |o| o.stopping)
        } else {
            owned
                .iter()
                .filter_map(|s| {
                    s.controller
                        .qp()
                        .and_then(|c| c.obstacle_dampers.as_ref())
                        .map(|o| o.stopping)
                })
                .fold(0.0, f64::max)
        };
        match &out {
            None => {
                let mut runs = Vec::new();
                for (i, (label, s)) in labels.iter().zip(&sides).enumerate() {
                    let mut c: Box<dyn tandem::control::Controller> = if single {
                        if i == 0 {
                            Box::new(s.pinv_controller()?)
                        } else {
                            Box::new(s.qp_controller()?)
                        }
                    } else {
                        s.controller()?
                    };
                    runs.push((
                        label.clone(),
                        s.clone(),
                        run_in_memory(s, c.as_mut(), trajectory, stopping)?,
                    ));
                }
                Ok((runs, None))
            }
            Some(dir) => {
                let mut columns: Vec<Option<Columns>> = sides
                    .iter()
                    .map(|s| trajectory.then(|| Columns::new(s.robot.nq(), s.robot.n_u(), s.task.dim())))
                    .collect();
                let mut violations = vec![(0usize, 0usize); labels.len()];
                let mut on_row = |label: &str, r: &LogRow| {
                    if let Some(i) = labels.iter().position(|l| l == label) {
                        count_violation(stopping, r, &mut violations[i]);
                        if let Some(c) = columns[i].as_mut() {
                            c.push(r);
                        }
                    }
                };
                let (summaries, table) = if single {
                    tandem::report::prepare_out_dir(dir, tandem::report::COMPARE_FILES, force)?;
                    let c = tandem::report::compare_to_dir_with(&owned[0], dir, &mut on_row)?;
                    (vec![c.pinv.summary, c.qp.summary], c.table)
                } else {
                    let mut files: Vec<&str> = labels.iter().map(String::as_str).collect();
                    files.extend(["comparison.md", "comparison.json", "comparison.svg"]);
                    tandem::report::prepare_out_dir(dir, &files, force)?;
                    let c = tandem::report::compare_many_to_dir_with(&owned, dir, &mut on_row)?;
                    (c.runs.into_iter().map(|(_, r)| r.summary).collect(), c.table)
                };
                let runs = labels
                    .iter()
                    .zip(sides)
                    .zip(summaries)
                    .zip(columns)
                    .zip(violations)
                    .map(|((((l, s), summary), columns), violations)| {
                        (
                            l.clone(),
                            s,
                            RunOut {
                                summary,
                                columns,
                                violations,
                            },
                        )
                    })
                    .collect();
                Ok((runs, Some(table)))
            }
        }
    })?;
    let d = PyDict::new(py);
    let rd = PyDict::new(py);
    for (label, s, r) in runs {
        let v = r.violations;
        let x = run_dict(py, &s, r, out.as_ref().map(|p| p.join(&label)).as_deref())?;
        let vd = PyDict::new(py);
        vd.set_item("distance_steps", v.0)?;
        vd.set_item("joint_steps", v.1)?;
        x.set_item("violations", vd)?;
        x.set_item("scenario", s.name.clone())?;
        rd.set_item(label, x)?;
    }
    d.set_item("runs", rd)?;
    d.set_item("table", table)?;
    d.set_item("out", out.map(|p| p.to_string_lossy().into_owned()))?;
    Ok(d)
}

fn shard_arg(obj: Option<&Bound<'_, PyAny>>) -> PyResult<(usize, usize)> {
    let Some(obj) = obj else { return Ok((0, 1)) };
    let (k, n) = if let Ok(s) = obj.extract::<String>() {
        s.split_once('/')
            .and_then(|(k, n)| Some((k.trim().parse::<usize>().ok()?, n.trim().parse::<usize>().ok()?)))
            .ok_or_else(|| invalid("shard", format!("expected \"K/N\" or (K, N), got '{s}'")))?
    } else {
        obj.extract::<(usize, usize)>()
            .map_err(|_| invalid_type("shard", "expected \"K/N\" or (K, N)"))?
    };
    if n == 0 || k >= n {
        return Err(invalid("shard", format!("need 0 ≤ K < N, got {k}/{n}")));
    }
    Ok((k, n))
}

fn report_dict<'py>(py: Python<'py>, r: &tandem::stress::StressReport) -> PyResult<Bound<'py, PyAny>> {
    let d = to_py_object(py, r)?;
    d.set_item("clean", r.clean())?;
    d.set_item("table", r.table())?;
    Ok(d)
}

/// Most runs one campaign takes (as the command-line tool).
const MAX_STRESS_RUNS: usize = 10_000_000;

/// A constraint-violation campaign (``tandem stress``) of random closed
/// loops on a robot (a built-in name, a robot file or a scenario file),
/// every cycle checked against the rows its controller was given; runs
/// with the GIL released.
///
/// ``shard=(k, n)`` (or ``"k/n"``) runs only the runs ``i`` with
/// ``i mod n = k``: shards run in different processes or threads and
/// ``merge_stress`` combines their reports into the campaign's.
/// ``jobs`` is the number of threads inside this call (0: all cores); a
/// worker of a process pool should use ``jobs=1``. With ``out``, writes
/// ``stress.json`` there.
///
/// Returns the report as a dict (``runs``, ``cycles``, ``status_counts``,
/// ``violations`` by kind, ``worst``, ``panics``, ``build_errors``,
/// ``stopped``, per-law counts, ``robots``, ``seeds``, ``shards``) plus
/// ``clean`` (no violation, panic or build error) and ``table`` (the
/// command-line tool's text). A campaign that finds violations returns
/// them: check ``clean``.
#[pyfunction]
#[pyo3(signature = (robot, runs = 200, seed = 1, *, shard = None, jobs = 0, out = None, force = false))]
#[allow(clippy::too_many_arguments)]
fn stress<'py>(
    py: Python<'py>,
    robot: &str,
    runs: usize,
    seed: u64,
    shard: Option<&Bound<'py, PyAny>>,
    jobs: usize,
    out: Option<PathBuf>,
    force: bool,
) -> PyResult<Bound<'py, PyAny>> {
    if runs == 0 || runs > MAX_STRESS_RUNS {
        return Err(invalid(
            "runs",
            format!("must be between 1 and {MAX_STRESS_RUNS}, got {runs}"),
        ));
    }
    let shard = shard_arg(shard)?;
    let spec = robot.to_string();
    let report = detached(py, "stress", || {
        let robot = tandem::stress::StressRobot::load(&spec)?;
        let opts = tandem::stress::CampaignOptions {
            runs,
            seed,
            shard,
            jobs,
            ..Default::default()
        };
        let report = tandem::stress::run_campaign(&robot, &opts)?;
        if let Some(dir) = &out {
            write_report(dir, &report, force)?;
        }
        Ok(report)
    })?;
    report_dict(py, &report)
}

fn write_report(dir: &Path, report: &tandem::stress::StressReport, force: bool) -> tandem::Result<()> {
    tandem::report::prepare_out_dir(dir, &["stress.json"], force)?;
    let path = dir.join("stress.json");
    let text = serde_json::to_string_pretty(report).map_err(|e| tandem::Error::InvalidParameter {
        name: "stress".into(),
        reason: e.to_string(),
    })?;
    std::fs::write(&path, text + "\n").map_err(|source| tandem::Error::Write { path, source })
}

/// Combines shard reports (dicts as ``stress`` returns them, or paths of
/// ``stress.json`` files) into one report, as ``tandem stress --merge``.
/// The same shard of the same campaign given twice is an error.
#[pyfunction]
#[pyo3(signature = (reports, out = None, *, force = false))]
fn merge_stress<'py>(
    py: Python<'py>,
    reports: &Bound<'py, PyAny>,
    out: Option<PathBuf>,
    force: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let json = py.import("json")?;
    let mut parsed = Vec::new();
    for (i, r) in reports.try_iter()?.enumerate() {
        let r = r?;
        let field = format!("reports[{i}]");
        let text: String = if r.cast::<PyDict>().is_ok() {
            let d = r.cast::<PyDict>()?.copy()?;
            // The fields `stress` adds are not part of the report.
            for k in ["clean", "table"] {
                if d.contains(k)? {
                    d.del_item(k)?;
                }
            }
            json.call_method1("dumps", (d,))?.extract()?
        } else {
            let path: PathBuf = r
                .extract()
                .map_err(|_| invalid_type(&field, "expected a report dict or the path of a stress.json"))?;
            std::fs::read_to_string(&path).map_err(|source| to_py(tandem::Error::Io { path, source }))?
        };
        let report: tandem::stress::StressReport =
            serde_json::from_str(&text).map_err(|e| invalid(&field, format!("not a stress report: {e}")))?;
        parsed.push(report);
    }
    let merged = detached(py, "merge_stress", || {
        let m = tandem::stress::StressReport::merge(parsed)?;
        if let Some(dir) = &out {
            write_report(dir, &m, force)?;
        }
        Ok(m)
    })?;
    report_dict(py, &merged)
}

/// Runs the case of one seed of a stress campaign again (``tandem stress
/// --replay SEED``): returns ``{"seed", "description", "scenario"`` (the
/// scenario file's text: rerun it with ``Scenario.from_toml``)``,
/// "violations", "stopped", "trajectory"}`` (the trajectory as in
/// ``run``).
#[pyfunction]
fn stress_replay<'py>(py: Python<'py>, robot: &str, seed: u64) -> PyResult<Bound<'py, PyDict>> {
    let spec = robot.to_string();
    let (case, scenario, result, rows) = detached(py, "stress_replay", || {
        let robot = tandem::stress::StressRobot::load(&spec)?;
        tandem::stress::replay(&robot, seed)
    })?;
    let m = scenario.task.dim();
    let mut c = Columns::new(scenario.robot.nq(), scenario.robot.n_u(), m);
    for r in &rows {
        c.push(r);
    }
    let d = PyDict::new(py);
    d.set_item("seed", case.seed)?;
    d.set_item("description", case.description)?;
    d.set_item("scenario", case.scenario)?;
    d.set_item("violations", to_py_object(py, &result.violations)?)?;
    d.set_item("stopped", result.stopped)?;
    d.set_item("trajectory", c.into_py(py)?)?;
    Ok(d)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Scenario>()?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(compare, m)?)?;
    m.add_function(wrap_pyfunction!(stress, m)?)?;
    m.add_function(wrap_pyfunction!(merge_stress, m)?)?;
    m.add_function(wrap_pyfunction!(stress_replay, m)?)?;
    Ok(())
}
