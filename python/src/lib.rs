//! The Python module `tandem`: the Rust library's models, kinematics,
//! controllers and campaigns with numpy arrays in and out.
//!
//! * [`errors`]: the `tandem.Error` hierarchy and the mapping of the core's
//!   `Error` values (and of caught panics) onto it;
//! * [`convert`]: array-likes in (shapes, dtypes and finiteness checked,
//!   with the argument's name in every message) and numpy arrays out;
//! * [`robot`]: `Robot` and `Kinematics`;
//! * [`control`]: targets, tasks, criteria, obstacles, the three controllers,
//!   their builders, commands and obstacle handles;
//! * [`campaign`]: scenario files, `run`, `compare` and `stress`, which
//!   release the GIL while they run.

use pyo3::prelude::*;

mod campaign;
mod control;
mod controllers;
mod convert;
mod errors;
mod robot;

/// Kinematic whole-body control of wheeled mobile manipulators.
///
/// A robot (``Robot.builtin("pmm2r")``, ``Robot.from_file(path)``), its
/// kinematics (``Kinematics``: EE pose, the whole-system Jacobian J̄, point
/// Jacobians, manipulability and gradients as float64 numpy arrays), three
/// controllers (``PinvController``, ``QpController`` — the certified QP —
/// and ``DecomposedController``) built once and called once per control
/// cycle with ``step(q, target)``, and scenario campaigns (``run``,
/// ``compare``, ``stress``) that release the GIL.
///
/// Conventions: world frame z up, SI units (m, rad, s); configuration
/// ``q = (x, y, θ, β_s, q_a)``, control ``u = (η_p, q̇_a, ζ)``; twists and
/// Jacobians in the world frame, linear rows first, reference point the EE
/// origin. Bad input raises ``tandem.ValidationError`` (a ``ValueError``)
/// naming the argument; every error tandem raises derives from
/// ``tandem.Error``.
#[pymodule]
#[pyo3(name = "tandem")]
fn tandem_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    robot::register(m)?;
    control::register(m)?;
    campaign::register(m)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
