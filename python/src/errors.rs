//! The `tandem.Error` hierarchy, the mapping of the core's errors onto it,
//! and the guard that turns a panic of the core into an exception instead
//! of letting it cross the FFI boundary.

use std::panic::{AssertUnwindSafe, catch_unwind};

use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyType};

/// The classes, defined in Python so that they can inherit from both
/// `tandem.Error` and the matching built-in exception.
const HIERARCHY: &std::ffi::CStr = cr#"
class Error(Exception):
    """Base class of every exception raised by tandem.

    Control outcomes are not exceptions: a cycle that falls back or stops
    reports it in ``Command.status``. Exceptions are for misuse (bad input,
    unknown handles), files that cannot be read or written, and internal
    errors.
    """


class ValidationError(Error, ValueError):
    """Bad input: a wrong value, shape, length or key.

    ``field`` names the argument or the file field (``"q"``,
    ``"controller.slack_weight"``, ``"obstacles[2].radius"``); ``path`` is
    the file it was found in, when there is one.
    """

    field = None
    path = None


class InvalidTypeError(ValidationError, TypeError):
    """An argument of the wrong type or dtype (e.g. a complex or string
    array where real numbers are expected). Integer arrays are converted to
    float64, never refused."""


class ParseError(ValidationError):
    """A robot, scenario or URDF file that is not valid (syntax, unknown or
    missing keys, wrong types)."""


class ModelError(ValidationError):
    """A robot model that cannot be built: an unknown link, no chain from
    the base link to the EE link, an unsupported or mimic joint."""


class FileError(Error, OSError):
    """A file or folder that cannot be read or written (``path``)."""

    path = None


class UnknownObstacleError(Error, LookupError):
    """An obstacle handle that is not in the controller's world (removed,
    or never added)."""


class CollisionError(Error):
    """A distance query between a robot body and an obstacle failed."""


class SolverError(Error):
    """A QP solver could not be set up. A QP that runs and does not solve
    is a status of the cycle, never this error."""


class RunFailedError(Error):
    """A simulation run failed (returned by ``run`` in the summary's
    ``error``; raised only where a run has no summary to carry it)."""


class InternalError(Error):
    """An internal error of tandem (a bug): the operation was stopped
    instead of crashing the interpreter. Please report it with the
    message."""
"#;

/// The exception classes, created once per interpreter.
struct Classes {
    error: Py<PyType>,
    validation: Py<PyType>,
    invalid_type: Py<PyType>,
    parse: Py<PyType>,
    model: Py<PyType>,
    file: Py<PyType>,
    unknown_obstacle: Py<PyType>,
    collision: Py<PyType>,
    solver: Py<PyType>,
    run_failed: Py<PyType>,
    internal: Py<PyType>,
}

static CLASSES: PyOnceLock<Classes> = PyOnceLock::new();

fn create(py: Python<'_>) -> PyResult<Classes> {
    let globals = PyDict::new(py);
    globals.set_item("__name__", "tandem")?;
    py.run(HIERARCHY, Some(&globals), None)?;
    let get = |name: &str| -> PyResult<Py<PyType>> {
        let item = globals
            .get_item(name)?
            .ok_or_else(|| pyo3::exceptions::PySystemError::new_err(format!("tandem.{name} was not defined")))?;
        Ok(item.cast_into::<PyType>()?.unbind())
    };
    Ok(Classes {
        error: get("Error")?,
        validation: get("ValidationError")?,
        invalid_type: get("InvalidTypeError")?,
        parse: get("ParseError")?,
        model: get("ModelError")?,
        file: get("FileError")?,
        unknown_obstacle: get("UnknownObstacleError")?,
        collision: get("CollisionError")?,
        solver: get("SolverError")?,
        run_failed: get("RunFailedError")?,
        internal: get("InternalError")?,
    })
}

fn classes(py: Python<'_>) -> &Classes {
    // The source above is fixed and valid: creating the classes cannot fail
    // except on an interpreter out of memory, where there is nothing better
    // to do than to stop.
    CLASSES.get_or_init(py, || create(py).expect("the tandem exception classes are defined"))
}

/// Panics inside the guard of calls into the core, to check from the test
/// suite that a panic becomes `tandem.InternalError` (not a crash).
#[pyfunction]
fn _panic_for_tests(message: &str) -> PyResult<()> {
    core("_panic_for_tests", || -> tandem::Result<()> { panic!("{message}") })
}

/// Adds the classes to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(_panic_for_tests, m)?)?;
    let py = m.py();
    let c = CLASSES.get_or_try_init(py, || create(py))?;
    for (name, ty) in [
        ("Error", &c.error),
        ("ValidationError", &c.validation),
        ("InvalidTypeError", &c.invalid_type),
        ("ParseError", &c.parse),
        ("ModelError", &c.model),
        ("FileError", &c.file),
        ("UnknownObstacleError", &c.unknown_obstacle),
        ("CollisionError", &c.collision),
        ("SolverError", &c.solver),
        ("RunFailedError", &c.run_failed),
        ("InternalError", &c.internal),
    ] {
        m.add(name, ty.clone_ref(py))?;
    }
    Ok(())
}

/// Which class an error is raised as.
#[derive(Debug, Clone, Copy)]
pub enum Kind {
    Error,
    Validation,
    InvalidType,
    Parse,
    Model,
    File,
    UnknownObstacle,
    Collision,
    Solver,
    RunFailed,
    Internal,
}

/// An exception of a kind, with its `field` and `path` attributes when given.
pub fn raise(kind: Kind, message: impl Into<String>, field: Option<&str>, path: Option<&std::path::Path>) -> PyErr {
    Python::attach(|py| {
        let c = classes(py);
        let ty = match kind {
            Kind::Error => &c.error,
            Kind::Validation => &c.validation,
            Kind::InvalidType => &c.invalid_type,
            Kind::Parse => &c.parse,
            Kind::Model => &c.model,
            Kind::File => &c.file,
            Kind::UnknownObstacle => &c.unknown_obstacle,
            Kind::Collision => &c.collision,
            Kind::Solver => &c.solver,
            Kind::RunFailed => &c.run_failed,
            Kind::Internal => &c.internal,
        };
        let err = PyErr::from_type(ty.bind(py).clone(), message.into());
        let value = err.value(py);
        // Setting an attribute on a fresh exception instance cannot fail in
        // practice; if it did, the exception is still raised without it.
        if let Some(f) = field {
            let _ = value.setattr("field", f);
        }
        if let Some(p) = path {
            let _ = value.setattr("path", p.to_string_lossy().into_owned());
        }
        err
    })
}

/// A `tandem.ValidationError` naming a field.
pub fn invalid(field: &str, message: impl std::fmt::Display) -> PyErr {
    raise(Kind::Validation, format!("{field}: {message}"), Some(field), None)
}

/// A `tandem.InvalidTypeError` naming a field.
pub fn invalid_type(field: &str, message: impl std::fmt::Display) -> PyErr {
    raise(Kind::InvalidType, format!("{field}: {message}"), Some(field), None)
}

/// The core's error as a Python exception: the message is the core's
/// (it names the file and the field), the class follows the kind of error.
pub fn to_py(e: tandem::Error) -> PyErr {
    use tandem::Error as E;
    let message = e.to_string();
    let path = match &e {
        E::InFile { path, .. } | E::Io { path, .. } | E::Write { path, .. } | E::Parse { path, .. } => {
            Some(path.clone())
        }
        E::Urdf { path, .. } => Some(path.clone()),
        _ => None,
    };
    let path = path.as_deref();
    match e.root() {
        E::InvalidParameter { name, .. } => raise(Kind::Validation, message, Some(name), path),
        E::DimensionMismatch { what, .. } => raise(Kind::Validation, message, Some(what), path),
        E::NonFinite { what, .. } => raise(Kind::Validation, message, Some(what), path),
        E::DegenerateSteering { .. } => raise(Kind::Validation, message, Some("q"), path),
        E::Parse { path: p, .. } | E::Urdf { path: p, .. } => raise(Kind::Parse, message, None, Some(p)),
        E::Io { path: p, .. } | E::Write { path: p, .. } => raise(Kind::File, message, None, Some(p)),
        E::FrameNotFound { .. } | E::NoChain { .. } | E::UnsupportedJoint { .. } | E::MimicJoint { .. } => {
            raise(Kind::Model, message, None, path)
        }
        E::UnknownObstacle { .. } => raise(Kind::UnknownObstacle, message, None, None),
        E::Collision { .. } => raise(Kind::Collision, message, None, None),
        E::SolverSetup { .. } => raise(Kind::Solver, message, None, None),
        E::RunFailed { .. } => raise(Kind::RunFailed, message, None, None),
        _ => raise(Kind::Error, message, None, path),
    }
}

/// The text of a panic's payload.
pub fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "(no message)".to_string()
    }
}

/// A `tandem.InternalError` for a caught panic.
pub fn internal(what: &str, payload: &(dyn std::any::Any + Send)) -> PyErr {
    raise(
        Kind::Internal,
        format!(
            "internal error in {what} (a bug in tandem; please report it): {}",
            panic_message(payload)
        ),
        None,
        None,
    )
}

/// Runs a call into the core: its `Err` becomes the matching exception and
/// a panic becomes `tandem.InternalError`, so that nothing unwinds into the
/// interpreter.
pub fn core<T>(what: &str, f: impl FnOnce() -> tandem::Result<T>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(to_py(e)),
        Err(payload) => Err(internal(what, payload.as_ref())),
    }
}

/// As [`core`] for a closure that already returns a `PyResult`.
pub fn guarded<T>(what: &str, f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) => Err(internal(what, payload.as_ref())),
    }
}
