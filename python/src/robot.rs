//! `Robot` (a wheeled mobile manipulator model) and `Kinematics` (its
//! per-cycle kinematics workspace).

use std::path::PathBuf;
use std::sync::Arc;

use nalgebra::{DMatrix, Matrix3xX, Matrix6xX};
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{arr1, arr2, homogeneous, measure, task_rows, vec3, vector};
use crate::errors::{core, invalid};
use tandem::{Body, MobileManipulator};

/// A wheeled mobile manipulator: a platform (fixed, omnidirectional,
/// unicycle, car-like, steered), a constant mount and a serial arm.
///
/// Build one with ``Robot.builtin(name)`` (``tandem.builtin_robots()``
/// lists them), ``Robot.from_file(path)`` (a TOML robot file; its arm may
/// come from a URDF), ``Robot.from_urdf(path, base_link, ee_link, ...)``
/// (a URDF chain on a platform given as a dict) or ``Robot.load(spec)``
/// (a path when it has a folder part or an extension, a built-in name
/// otherwise).
///
/// Layouts (``q_names``, ``eta_names``, ``u_names``):
/// configuration ``q = (x, y, θ, β_s, q_a)`` of length ``nq`` (``q = q_a``
/// for a fixed base), control of mobility ``η = (η_p, q̇_a)`` of length
/// ``n_eta`` = δ_m + n_a, control ``u = (η, ζ)`` of length ``n_u`` = n_eta
/// + δ_s (ζ: steering rates). SI units: m, rad, s.
#[pyclass(frozen, module = "tandem")]
pub struct Robot {
    pub inner: Arc<MobileManipulator>,
}

impl Robot {
    pub fn new(r: MobileManipulator) -> Self {
        Robot { inner: Arc::new(r) }
    }
}

/// A body for frames and point Jacobians: `"platform"`, an arm body index
/// (0 = arm base, i = moved by joint i) or `"link<i>"`.
pub fn body(obj: &Bound<'_, PyAny>, field: &str) -> PyResult<Body> {
    if let Ok(i) = obj.extract::<usize>() {
        return Ok(Body::Link(i));
    }
    if let Ok(s) = obj.extract::<String>() {
        if s == "platform" {
            return Ok(Body::Platform);
        }
        if let Some(i) = s.strip_prefix("link").and_then(|n| n.parse::<usize>().ok()) {
            return Ok(Body::Link(i));
        }
        return Err(invalid(
            field,
            format!("unknown body '{s}'; expected \"platform\", \"link<i>\" or an index i"),
        ));
    }
    Err(crate::errors::invalid_type(
        field,
        "expected \"platform\", \"link<i>\" or an arm body index",
    ))
}

fn toml_value(obj: &Bound<'_, PyAny>, field: &str) -> PyResult<toml::Value> {
    use pyo3::types::{PyBool, PyFloat, PyInt, PyList, PyString, PyTuple};
    if obj.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(obj.extract()?));
    }
    if obj.is_instance_of::<PyInt>() {
        return Ok(toml::Value::Integer(obj.extract()?));
    }
    if obj.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(obj.extract()?));
    }
    if obj.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(obj.extract()?));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, v) in d.iter() {
            let k: String = k
                .extract()
                .map_err(|_| crate::errors::invalid_type(field, "dict keys must be strings"))?;
            let sub = format!("{field}.{k}");
            t.insert(k, toml_value(&v, &sub)?);
        }
        return Ok(toml::Value::Table(t));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() || obj.hasattr("__array__")? {
        let items: Vec<Bound<'_, PyAny>> = if obj.hasattr("tolist")? {
            obj.call_method0("tolist")?.extract()?
        } else {
            obj.extract()?
        };
        return Ok(toml::Value::Array(
            items
                .iter()
                .enumerate()
                .map(|(i, v)| toml_value(v, &format!("{field}[{i}]")))
                .collect::<PyResult<_>>()?,
        ));
    }
    if let Ok(v) = obj.extract::<f64>() {
        return Ok(toml::Value::Float(v));
    }
    Err(crate::errors::invalid_type(
        field,
        format!("cannot be written in a robot file: {}", obj.get_type().name()?),
    ))
}

#[pymethods]
impl Robot {
    /// A built-in robot by name (``pmm2r``, ``frankie``, ``omni_panda``,
    /// ``car_panda``; see ``tandem.builtin_robots()``).
    #[staticmethod]
    fn builtin(name: &str) -> PyResult<Self> {
        core("Robot.builtin", || tandem::robot_file::load_robot_builtin(name)).map(Robot::new)
    }

    /// A robot file (TOML, unknown keys refused; a URDF path inside it is
    /// resolved relative to the file's folder).
    #[staticmethod]
    fn from_file(path: PathBuf) -> PyResult<Self> {
        if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("urdf")) {
            return Err(invalid(
                "path",
                "a URDF describes the arm only: use Robot.from_urdf(path, base_link, ee_link, platform=...)",
            ));
        }
        core("Robot.from_file", || MobileManipulator::from_file(&path)).map(Robot::new)
    }

    /// A robot file's path, or a built-in robot's name when ``spec`` has no
    /// folder part and no extension (as the command-line tool reads it).
    #[staticmethod]
    fn load(spec: &str) -> PyResult<Self> {
        core("Robot.load", || tandem::load_robot(spec)).map(Robot::new)
    }

    /// A robot from the tables of a robot file given as a dict
    /// (``{"name": ..., "platform": {...}, "mount": {...}, "arm": {...},
    /// "collision": {...}}``, the robot-file format); ``base_dir`` resolves
    /// a URDF path in ``arm``.
    #[staticmethod]
    #[pyo3(signature = (tables, base_dir = None))]
    fn from_dict(tables: &Bound<'_, PyDict>, base_dir: Option<PathBuf>) -> PyResult<Self> {
        let value = toml_value(tables.as_any(), "robot")?;
        let text = toml::to_string(&value).map_err(|e| invalid("robot", e))?;
        let dir = base_dir.unwrap_or_else(|| PathBuf::from("."));
        core("Robot.from_dict", || MobileManipulator::from_toml_str(&text, &dir)).map(Robot::new)
    }

    /// A robot whose arm is the URDF chain from ``base_link`` to
    /// ``ee_link`` (revolute, continuous, prismatic and fixed joints; other
    /// branches ignored), on a platform given as the robot file's
    /// ``[platform]`` table (default ``{"type": "fixed"}``), mounted at
    /// ``mount_xyz``/``mount_rpy`` in the platform frame, with an optional
    /// tool offset after the EE link.
    #[staticmethod]
    #[pyo3(signature = (path, base_link, ee_link, *, platform = None, mount_xyz = None, mount_rpy = None, tool_xyz = None, tool_rpy = None, name = None))]
    #[allow(clippy::too_many_arguments)]
    fn from_urdf(
        py: Python<'_>,
        path: PathBuf,
        base_link: &str,
        ee_link: &str,
        platform: Option<&Bound<'_, PyDict>>,
        mount_xyz: Option<&Bound<'_, PyAny>>,
        mount_rpy: Option<&Bound<'_, PyAny>>,
        tool_xyz: Option<&Bound<'_, PyAny>>,
        tool_rpy: Option<&Bound<'_, PyAny>>,
        name: Option<String>,
    ) -> PyResult<Self> {
        let tables = PyDict::new(py);
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned());
        tables.set_item("name", name.or(stem).unwrap_or_else(|| "robot".into()))?;
        match platform {
            Some(p) => tables.set_item("platform", p)?,
            None => {
                let p = PyDict::new(py);
                p.set_item("type", "fixed")?;
                tables.set_item("platform", p)?;
            }
        }
        let pose = |xyz: Option<&Bound<'_, PyAny>>, rpy: Option<&Bound<'_, PyAny>>, what: &str| -> PyResult<_> {
            let d = PyDict::new(py);
            if let Some(x) = xyz {
                d.set_item("xyz", vec3(x, &format!("{what}_xyz"))?.as_slice().to_vec())?;
            }
            if let Some(r) = rpy {
                d.set_item("rpy", vec3(r, &format!("{what}_rpy"))?.as_slice().to_vec())?;
            }
            Ok(d)
        };
        tables.set_item("mount", pose(mount_xyz, mount_rpy, "mount")?)?;
        let arm = PyDict::new(py);
        let absolute = std::path::absolute(&path).unwrap_or(path.clone());
        arm.set_item("urdf", absolute.to_string_lossy().into_owned())?;
        arm.set_item("base_link", base_link)?;
        arm.set_item("ee_link", ee_link)?;
        if tool_xyz.is_some() || tool_rpy.is_some() {
            arm.set_item("tool", pose(tool_xyz, tool_rpy, "tool")?)?;
        }
        tables.set_item("arm", arm)?;
        Self::from_dict(&tables, None)
    }

    /// The robot's name.
    #[getter]
    fn name(&self) -> &str {
        self.inner.name()
    }

    /// Dimension of the configuration q.
    #[getter]
    fn nq(&self) -> usize {
        self.inner.nq()
    }

    /// Dimension of η = (η_p, q̇_a): the degree of mobility Δm = δ_m + n_a
    /// (the number of columns of J̄).
    #[getter]
    fn n_eta(&self) -> usize {
        self.inner.n_eta()
    }

    /// Dimension of the command u = (η, ζ): ΔM = Δm + δ_s.
    #[getter]
    fn n_u(&self) -> usize {
        self.inner.n_u()
    }

    /// Number of arm joints n_a.
    #[getter]
    fn n_joints(&self) -> usize {
        self.inner.arm().dof()
    }

    /// Degree of mobility of the platform δ_m (dimension of η_p).
    #[getter]
    fn delta_m(&self) -> usize {
        self.inner.platform().mobility()
    }

    /// Degree of steerability of the platform δ_s (steering angles β_s).
    #[getter]
    fn delta_s(&self) -> usize {
        self.inner.platform().steerability()
    }

    /// The platform's class, e.g. ``"(2,0) unicycle / differential drive"``.
    #[getter]
    fn platform_class(&self) -> &'static str {
        self.inner.platform().class_name()
    }

    /// Whether the platform moves (q starts with x, y, θ).
    #[getter]
    fn mobile(&self) -> bool {
        self.inner.platform().posture_dim() == 3
    }

    /// Index in q of the first arm joint.
    #[getter]
    fn arm_offset(&self) -> usize {
        self.inner.arm_offset()
    }

    /// Index in q of the first steering angle β_s.
    #[getter]
    fn steering_offset(&self) -> usize {
        self.inner.steering_offset()
    }

    /// Names of the components of q.
    #[getter]
    fn q_names(&self) -> Vec<String> {
        self.inner.q_names()
    }

    /// Names of the components of η.
    #[getter]
    fn eta_names(&self) -> Vec<String> {
        self.inner.eta_names()
    }

    /// Names of the components of u.
    #[getter]
    fn u_names(&self) -> Vec<String> {
        self.inner.u_names()
    }

    /// Names of the arm joints, in chain order.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.inner.arm().joints().iter().map(|j| j.name.clone()).collect()
    }

    /// Kinds of the arm joints (``"revolute"`` or ``"prismatic"``).
    #[getter]
    fn joint_kinds(&self) -> Vec<&'static str> {
        self.inner
            .arm()
            .joints()
            .iter()
            .map(|j| match j.kind {
                tandem::JointKind::Revolute => "revolute",
                tandem::JointKind::Prismatic => "prismatic",
            })
            .collect()
    }

    /// Arm joint limits as a dict of arrays of shape (n_a,): ``q_min``,
    /// ``q_max`` (rad or m, ±inf = none) and ``qd_max`` (rad/s or m/s,
    /// inf = none).
    #[getter]
    fn joint_limits<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let j = self.inner.arm().joints();
        let d = PyDict::new(py);
        d.set_item("q_min", arr1(py, &j.iter().map(|j| j.limits.min).collect::<Vec<_>>()))?;
        d.set_item("q_max", arr1(py, &j.iter().map(|j| j.limits.max).collect::<Vec<_>>()))?;
        d.set_item(
            "qd_max",
            arr1(py, &j.iter().map(|j| j.limits.velocity).collect::<Vec<_>>()),
        )?;
        Ok(d)
    }

    /// The platform's limits as a dict: ``velocity_min``/``velocity_max``
    /// (bounds on η_p, shape (δ_m,)), ``wheel_speed_max`` (rad/s, inf =
    /// none), ``steering_min``/``steering_max``/``steering_rate_max``
    /// (shape (δ_s,)).
    #[getter]
    fn platform_limits<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let l = self.inner.platform().limits();
        let d = PyDict::new(py);
        d.set_item("velocity_min", arr1(py, &l.velocity_min))?;
        d.set_item("velocity_max", arr1(py, &l.velocity_max))?;
        d.set_item("wheel_speed_max", l.wheel_speed_max)?;
        d.set_item("steering_min", arr1(py, &l.steering_min))?;
        d.set_item("steering_max", arr1(py, &l.steering_max))?;
        d.set_item("steering_rate_max", arr1(py, &l.steering_rate_max))?;
        Ok(d)
    }

    /// The default velocity box of a QP on this robot: ``(lower, upper)``,
    /// each of shape (n_u,) — the platform's velocity limits, the joints'
    /// ±qd_max and the steering-rate limits (±inf = none).
    #[getter]
    fn velocity_bounds<'py>(&self, py: Python<'py>) -> (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>) {
        let v = tandem::control::QpSettings::for_robot(&self.inner).velocity;
        (arr1(py, &v.lower), arr1(py, &v.upper))
    }

    /// The arm's base link and EE link names.
    #[getter]
    fn links(&self) -> (String, String) {
        (
            self.inner.arm().base_link().to_string(),
            self.inner.arm().ee_link().to_string(),
        )
    }

    /// The mount ``^{R'}T_0``: the arm base in the platform frame (4 × 4).
    #[getter]
    fn mount<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        homogeneous(py, self.inner.mount())
    }

    /// ``q̇ = S(q) u``, shape (nq,).
    fn qdot<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q = vector(q, "q", self.inner.nq())?;
        let u = vector(u, "u", self.inner.n_u())?;
        let mut out = vec![0.0; self.inner.nq()];
        core("Robot.qdot", || self.inner.qdot_into(&q, &u, &mut out))?;
        Ok(arr1(py, &out))
    }

    /// The configuration map S(q) of ``q̇ = S(q) u``, shape (nq, n_u).
    fn configuration_map<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = vector(q, "q", self.inner.nq())?;
        let mut s = DMatrix::zeros(self.inner.nq(), self.inner.n_u());
        core("Robot.configuration_map", || {
            self.inner.configuration_map_into(&q, &mut s)
        })?;
        Ok(arr2(py, &s))
    }

    /// q after ``dt`` seconds of the command u held constant (zero-order
    /// hold), shape (nq,): exact on SE(2) without steering, RK4 with
    /// sub-steps for steered platforms. ``out`` (a float64 array of shape
    /// (nq,)) receives the result in place and is returned.
    #[pyo3(signature = (q, u, dt, out = None))]
    fn integrate<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
        dt: f64,
        out: Option<Bound<'py, PyArray1<f64>>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let nq = self.inner.nq();
        let q = vector(q, "q", nq)?;
        let u = vector(u, "u", self.inner.n_u())?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(invalid("dt", format!("must be positive and finite, got {dt}")));
        }
        match out {
            Some(o) => {
                let mut w = o.try_readwrite().map_err(|e| invalid("out", e))?;
                let s = w
                    .as_slice_mut()
                    .map_err(|_| invalid("out", "must be a C-contiguous float64 array"))?;
                if s.len() != nq {
                    return Err(invalid("out", format!("expected shape ({nq},), got ({},)", s.len())));
                }
                core("Robot.integrate", || self.inner.integrate(&q, &u, dt, s))?;
                drop(w);
                Ok(o)
            }
            None => {
                let mut next = vec![0.0; nq];
                core("Robot.integrate", || self.inner.integrate(&q, &u, dt, &mut next))?;
                Ok(arr1(py, &next))
            }
        }
    }

    /// Largest violation of the platform's non-slip constraints by a
    /// configuration rate q̇ (m/s); 0 for every ``q̇ = S(q) u``.
    fn nonholonomic_residual(&self, q: &Bound<'_, PyAny>, qdot: &Bound<'_, PyAny>) -> PyResult<f64> {
        let q = vector(q, "q", self.inner.nq())?;
        let qd = vector(qdot, "qdot", self.inner.nq())?;
        core("Robot.nonholonomic_residual", || {
            self.inner.nonholonomic_residual(&q, &qd)
        })
    }

    /// A ``Kinematics`` workspace for this robot (updated at q when given).
    #[pyo3(signature = (q = None))]
    fn kinematics(slf: &Bound<'_, Self>, q: Option<&Bound<'_, PyAny>>) -> PyResult<Kinematics> {
        Kinematics::new(slf, q)
    }

    /// A description: platform class, limits, joints and layouts (as
    /// ``tandem inspect``).
    fn describe(&self) -> String {
        let r = &self.inner;
        let p = r.platform();
        let mut s = format!(
            "robot: {}\nplatform: {}  (δ_m = {}, δ_s = {})\n",
            r.name(),
            p.class_name(),
            p.mobility(),
            p.steerability()
        );
        let l = p.limits();
        for (i, name) in p.eta_names().iter().enumerate() {
            s += &format!("  η_p[{i}] {name:8} ∈ [{}, {}]\n", l.velocity_min[i], l.velocity_max[i]);
        }
        if l.wheel_speed_max.is_finite() {
            s += &format!("  wheel speed |φ̇| ≤ {} rad/s\n", l.wheel_speed_max);
        }
        let a = r.arm();
        s += &format!(
            "arm: {} joints, base link '{}', EE link '{}'\n",
            a.dof(),
            a.base_link(),
            a.ee_link()
        );
        for (i, j) in a.joints().iter().enumerate() {
            s += &format!(
                "  {:>2}  {:18} [{}, {}], |q̇| ≤ {}\n",
                i + 1,
                j.name,
                j.limits.min,
                j.limits.max,
                j.limits.velocity
            );
        }
        s += &format!("dimensions: nq = {}, Δm = {}, ΔM = {}\n", r.nq(), r.n_eta(), r.n_u());
        s += &format!(
            "  q = ({})\n  u = ({})\n",
            r.q_names().join(", "),
            r.u_names().join(", ")
        );
        s
    }

    fn __repr__(&self) -> String {
        format!(
            "Robot('{}', {}, nq={}, n_eta={}, n_u={})",
            self.inner.name(),
            self.inner.platform().class_name(),
            self.inner.nq(),
            self.inner.n_eta(),
            self.inner.n_u()
        )
    }
}

/// The kinematics of a robot at one configuration: frames, the EE pose,
/// the whole-system Jacobian J̄, its derivatives, point Jacobians and
/// manipulability. Build it once (``Kinematics(robot)`` or
/// ``robot.kinematics()``), then call ``update(q)`` each cycle and read
/// what you need.
///
/// Every array is a new float64 array. Frames: world, z up. J̄ (shape
/// (6, n_eta)) maps η to the EE twist ``(ṗ_E, ω_E)`` in the world frame,
/// linear rows first, reference point the EE origin, columns in η order
/// (``robot.eta_names``). Task rows: ``"position"`` (vx, vy, vz),
/// ``"pose"`` (all six), ``"planar"`` (vx, vy, ωz), ``"planar_position"``
/// (vx, vy).
#[pyclass(module = "tandem")]
pub struct Kinematics {
    robot: Py<Robot>,
    kin: tandem::Kinematics,
    jp: Matrix3xX<f64>,
    dj: Matrix6xX<f64>,
    grad: Vec<f64>,
}

impl Kinematics {
    fn new(robot: &Bound<'_, Robot>, q: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let r = &robot.get().inner;
        let mut k = Kinematics {
            robot: robot.clone().unbind(),
            kin: tandem::Kinematics::new(r),
            jp: Matrix3xX::zeros(r.n_eta()),
            dj: Matrix6xX::zeros(r.n_eta()),
            grad: vec![0.0; r.nq()],
        };
        if let Some(q) = q {
            k.update(q)?;
        }
        Ok(k)
    }

    fn valid(&self) -> PyResult<()> {
        if self.kin.is_valid() {
            Ok(())
        } else {
            Err(crate::errors::raise(
                crate::errors::Kind::Error,
                "no configuration yet: call update(q) first",
                None,
                None,
            ))
        }
    }
}

#[pymethods]
impl Kinematics {
    #[new]
    #[pyo3(signature = (robot, q = None))]
    fn py_new(robot: &Bound<'_, Robot>, q: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        Kinematics::new(robot, q)
    }

    /// Recomputes every frame, the EE pose and J̄ at configuration q (shape
    /// (nq,)). On error the previous state is kept.
    fn update(&mut self, q: &Bound<'_, PyAny>) -> PyResult<()> {
        let q = vector(q, "q", self.kin.robot().nq())?;
        core("Kinematics.update", || self.kin.update(&q))
    }

    /// The robot.
    #[getter]
    fn robot(&self, py: Python<'_>) -> Py<Robot> {
        self.robot.clone_ref(py)
    }

    /// The configuration of the last update, shape (nq,).
    #[getter]
    fn q<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        self.valid()?;
        Ok(arr1(py, self.kin.q()))
    }

    /// The EE pose ``^wT_E`` (4 × 4 homogeneous, world frame).
    #[getter]
    fn ee_pose<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        self.valid()?;
        Ok(homogeneous(py, self.kin.ee_pose()))
    }

    /// The EE position, world frame, m: shape (3,).
    #[getter]
    fn ee_position<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        self.valid()?;
        Ok(arr1(py, self.kin.ee_pose().translation.vector.as_slice()))
    }

    /// The EE orientation, world frame: shape (3, 3).
    #[getter]
    fn ee_rotation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        self.valid()?;
        Ok(arr2(py, self.kin.ee_pose().rotation.matrix()))
    }

    /// The platform frame R' in the world, ``Trans(x, y, 0)·Rz(θ)``
    /// (identity for a fixed base): 4 × 4.
    #[getter]
    fn platform_pose<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        self.valid()?;
        Ok(homogeneous(py, self.kin.platform_pose()))
    }

    /// J̄, the whole-system twist Jacobian: shape (6, n_eta), world frame,
    /// rows (vx, vy, vz, ωx, ωy, ωz), columns in η order.
    #[getter]
    fn jacobian<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        self.valid()?;
        Ok(arr2(py, self.kin.jacobian()))
    }

    /// The rows of J̄ of a task: shape (m, n_eta) (``"position"``: 3,
    /// ``"pose"``: 6, ``"planar"``: 3, ``"planar_position"``: 2).
    fn task_jacobian<'py>(&self, py: Python<'py>, rows: &str) -> PyResult<Bound<'py, PyArray2<f64>>> {
        self.valid()?;
        let r = task_rows(rows, "rows")?;
        let mut out = DMatrix::zeros(r.dim(), self.kin.robot().n_eta());
        core("Kinematics.task_jacobian", || self.kin.task_jacobian_into(r, &mut out))?;
        Ok(arr2(py, &out))
    }

    /// ``∂J̄/∂q_k``: shape (6, n_eta).
    fn jacobian_derivative<'py>(&mut self, py: Python<'py>, k: usize) -> PyResult<Bound<'py, PyArray2<f64>>> {
        self.valid()?;
        let nq = self.kin.robot().nq();
        if k >= nq {
            return Err(invalid("k", format!("must be < nq = {nq}, got {k}")));
        }
        let Kinematics { kin, dj, .. } = self;
        core("Kinematics.jacobian_derivative", || kin.jacobian_derivative_into(k, dj))?;
        Ok(arr2(py, &self.dj))
    }

    /// ``R3(θ) Σ(β_s)``: maps η_p to the platform's world rates
    /// ``(ẋ, ẏ, θ̇)``: shape (3, δ_m).
    #[getter]
    fn platform_velocity_map<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        self.valid()?;
        Ok(arr2(py, self.kin.platform_velocity_map()))
    }

    /// The world frame of a body (``"platform"``, an arm body index: 0 =
    /// arm base, i = the body moved by joint i, or ``"link<i>"``): 4 × 4.
    fn body_frame<'py>(&self, py: Python<'py>, body: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        self.valid()?;
        let b = self::body(body, "body")?;
        let f = self
            .kin
            .body_frame(b)
            .ok_or_else(|| invalid("body", format!("arm bodies are 0..={}", self.kin.robot().arm().dof())))?;
        Ok(homogeneous(py, f))
    }

    /// The world position of a point given in a body's frame: shape (3,).
    fn body_point<'py>(
        &self,
        py: Python<'py>,
        body: &Bound<'py, PyAny>,
        point: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        self.valid()?;
        let b = self::body(body, "body")?;
        let p = vec3(point, "point")?;
        let w = core("Kinematics.body_point", || self.kin.body_point(b, &p))?;
        Ok(arr1(py, w.as_slice()))
    }

    /// The world axis z_i and a point O_i on it of arm joint i (0-based):
    /// two arrays of shape (3,).
    fn joint_axis<'py>(&self, py: Python<'py>, i: usize) -> PyResult<crate::convert::TwoVectors<'py>> {
        self.valid()?;
        let (z, o) = self
            .kin
            .joint_axis(i)
            .ok_or_else(|| invalid("i", format!("joints are 0..{}", self.kin.robot().arm().dof())))?;
        Ok((arr1(py, z.as_slice()), arr1(py, o.as_slice())))
    }

    /// The point Jacobian ``J̄_pt`` of a point rigidly attached to a body
    /// and currently at ``point`` (world frame): ``ṗ = J̄_pt η``, shape
    /// (3, n_eta).
    fn point_jacobian<'py>(
        &mut self,
        py: Python<'py>,
        body: &Bound<'py, PyAny>,
        point: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        self.valid()?;
        let b = self::body(body, "body")?;
        let p = vec3(point, "point")?;
        let Kinematics { kin, jp, .. } = self;
        core("Kinematics.point_jacobian", || kin.point_jacobian_into(b, &p, jp))?;
        Ok(arr2(py, &self.jp))
    }

    /// A manipulability measure on task rows: ``"whole"`` w = √det(J̄J̄ᵀ),
    /// ``"arm"`` w_a (arm columns only) or ``"product"`` w·w_a; 0 at a
    /// singular configuration.
    #[pyo3(signature = (rows = "position", measure = "whole"))]
    fn manipulability(&self, rows: &str, measure: &str) -> PyResult<f64> {
        self.valid()?;
        let r = task_rows(rows, "rows")?;
        let m = self::measure(measure, "measure")?;
        Ok(self.kin.measure(m, r))
    }

    /// The arm-only manipulability w_a on task rows.
    #[pyo3(signature = (rows = "position"))]
    fn arm_manipulability(&self, rows: &str) -> PyResult<f64> {
        self.manipulability(rows, "arm")
    }

    /// A measure and its gradient with respect to q: ``(value, grad)``,
    /// grad of shape (nq,) (zero at a singular configuration; the x, y, θ
    /// components are zero up to rounding).
    #[pyo3(signature = (rows = "position", measure = "whole"))]
    fn manipulability_gradient<'py>(
        &mut self,
        py: Python<'py>,
        rows: &str,
        measure: &str,
    ) -> PyResult<(f64, Bound<'py, PyArray1<f64>>)> {
        self.valid()?;
        let r = task_rows(rows, "rows")?;
        let m = self::measure(measure, "measure")?;
        let Kinematics { kin, grad, .. } = self;
        let w = core("Kinematics.manipulability_gradient", || {
            kin.manipulability_gradient_into(m, r, grad)
        })?;
        Ok((w, arr1(py, &self.grad)))
    }

    fn __repr__(&self) -> String {
        let robot = self.kin.robot().name().to_string();
        if self.kin.is_valid() {
            format!("Kinematics('{robot}', q={:?})", self.kin.q())
        } else {
            format!("Kinematics('{robot}', not updated)")
        }
    }
}

/// The built-in robots: their names and one-line descriptions.
#[pyfunction]
fn builtin_robots() -> Vec<(&'static str, String)> {
    tandem::BUILTIN_ROBOTS
        .iter()
        .map(|(name, text)| {
            let desc = text
                .lines()
                .find_map(|l| l.strip_prefix("description = "))
                .unwrap_or("\"\"")
                .trim_matches('"')
                .to_string();
            (*name, desc)
        })
        .collect()
}

/// The rotation matrix of roll, pitch, yaw (URDF convention:
/// ``Rz(yaw)·Ry(pitch)·Rx(roll)``), shape (3, 3).
#[pyfunction]
fn rpy_to_matrix<'py>(py: Python<'py>, rpy: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let a = vec3(rpy, "rpy")?;
    let t = tandem::math::transform_from_xyz_rpy([0.0; 3], [a.x, a.y, a.z]);
    Ok(arr2(py, t.rotation.matrix()))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Robot>()?;
    m.add_class::<Kinematics>()?;
    m.add_function(wrap_pyfunction!(builtin_robots, m)?)?;
    m.add_function(wrap_pyfunction!(rpy_to_matrix, m)?)?;
    Ok(())
}
