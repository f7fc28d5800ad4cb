//! The crate's single error type.
//!
//! Misuse and bad input (malformed files, unknown links, wrong dimensions,
//! non-finite states) are reported as [`Error`] values carrying the offending
//! name and, where there is a finite set of valid choices, the alternatives.
//! Nothing in the library panics on user input.

use std::path::PathBuf;

/// Result alias used throughout tandem.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong when building or evaluating a model.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file could not be read.
    #[error("cannot read '{}': {source}", path.display())]
    Io {
        /// The file that was being read.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },

    /// A file or folder could not be written (or created, or cleared).
    #[error("cannot write '{}': {source}", path.display())]
    Write {
        /// The file or folder that was being written.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },

    /// An error found while loading a file, with that file's path (the
    /// inner error names the field).
    #[error("in '{}': {source}", path.display())]
    InFile {
        /// The robot, scenario or URDF file.
        path: PathBuf,
        /// What is wrong in it.
        #[source]
        source: Box<Error>,
    },

    /// A simulation run failed: a state or the task error became
    /// non-finite, the run diverged, or it ended in a persistent safe stop.
    #[error("run failed at step {step} (t = {time} s): {reason}")]
    RunFailed {
        /// The step at which the failure was detected.
        step: usize,
        /// Its time, s.
        time: f64,
        /// What went wrong.
        reason: String,
    },

    /// A robot or scenario file is not valid TOML or does not match the schema
    /// (unknown keys, missing keys, wrong types).
    #[error("invalid file '{}': {message}", path.display())]
    Parse {
        /// The file (or a pseudo-path such as `<builtin:pmm2r>`).
        path: PathBuf,
        /// The parser's message, with line and column.
        message: String,
    },

    /// A URDF document could not be parsed.
    #[error("invalid URDF '{}': {message}", path.display())]
    Urdf {
        /// The URDF file.
        path: PathBuf,
        /// What the URDF parser reported.
        message: String,
    },

    /// A named link (frame) does not exist.
    #[error("link '{name}' not found; available links: {}", available.join(", "))]
    FrameNotFound {
        /// The requested link name.
        name: String,
        /// All link names of the model.
        available: Vec<String>,
    },

    /// The end-effector link is not a descendant of the base link.
    #[error("no kinematic chain from '{base}' to '{ee}': {reason}")]
    NoChain {
        /// Base link name.
        base: String,
        /// End-effector link name.
        ee: String,
        /// Why the chain could not be built.
        reason: String,
    },

    /// A joint of a kind that a serial velocity-level model cannot represent
    /// (floating, planar, spherical) lies in the chain.
    #[error(
        "joint '{joint}' of type {kind} in the chain is not supported (only revolute, continuous, prismatic and fixed joints are)"
    )]
    UnsupportedJoint {
        /// Joint name.
        joint: String,
        /// The URDF joint type.
        kind: String,
    },

    /// A mimic joint lies in the chain; its coordinate would not be independent.
    #[error(
        "joint '{joint}' in the chain mimics '{mimics}'; mimic joints inside the controlled chain are not supported"
    )]
    MimicJoint {
        /// The mimic joint.
        joint: String,
        /// The joint it follows.
        mimics: String,
    },

    /// A vector or matrix has the wrong length or shape.
    #[error("{what}: expected length {expected}, got {got}")]
    DimensionMismatch {
        /// What was being checked, e.g. "configuration q".
        what: String,
        /// The required length.
        expected: usize,
        /// The length that was given.
        got: usize,
    },

    /// A value that must be finite is NaN or infinite.
    #[error("{what}: component {index} is not finite ({value})")]
    NonFinite {
        /// What was being checked.
        what: String,
        /// Index of the first offending component.
        index: usize,
        /// The offending value.
        value: f64,
    },

    /// A model or controller parameter is out of its valid range.
    #[error("invalid parameter '{name}': {reason}")]
    InvalidParameter {
        /// Parameter name, as in the files.
        name: String,
        /// What is wrong and what is expected.
        reason: String,
    },

    /// An obstacle handle that the collision world does not hold (never
    /// added, or removed).
    #[error("unknown obstacle #{id}: not in the world (removed, or never added)")]
    UnknownObstacle {
        /// The handle's number.
        id: u64,
    },

    /// A distance query between a robot body and another shape failed.
    #[error("distance query between '{body}' and '{other}' failed: {reason}")]
    Collision {
        /// The robot body (`platform`, `link{i}`).
        body: String,
        /// The obstacle's name, or the other robot body.
        other: String,
        /// What went wrong.
        reason: String,
    },

    /// A QP solver could not be set up (its settings or the problem's
    /// pattern were refused). A QP that runs but does not solve is a status
    /// of the cycle, never this error.
    #[error("QP solver set-up failed: {reason}")]
    SolverSetup {
        /// What the solver reported.
        reason: String,
    },

    /// A steering configuration at which the platform's Σ(β_s) loses rank
    /// (docs/models.md#mobility-basis-per-platform-type, type (1,2) with both wheels rolling along y').
    #[error("degenerate steering configuration β_s = {beta:?}: Σ(β_s) loses rank")]
    DegenerateSteering {
        /// The offending steering angles, in rad.
        beta: Vec<f64>,
    },
}

impl Error {
    /// The error without the [`Error::InFile`] wrappers that say which file
    /// it was found in.
    pub fn root(&self) -> &Error {
        match self {
            Error::InFile { source, .. } => source.root(),
            other => other,
        }
    }

    /// Attaches the file in which the error was found, unless the error
    /// already names a file.
    pub(crate) fn in_file(self, path: &std::path::Path) -> Error {
        let own = match &self {
            Error::Io { path, .. }
            | Error::Write { path, .. }
            | Error::Parse { path, .. }
            | Error::Urdf { path, .. }
            | Error::InFile { path, .. } => Some(path.as_path()),
            _ => None,
        };
        if own == Some(path) {
            return self;
        }
        Error::InFile {
            path: path.to_path_buf(),
            source: Box::new(self),
        }
    }

    /// Shorthand for [`Error::InvalidParameter`].
    pub(crate) fn param(name: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::InvalidParameter {
            name: name.into(),
            reason: reason.into(),
        }
    }
}

/// Largest length (m) accepted for a distance, a size or a coordinate in a
/// robot or scenario file (1 km): larger values are typing errors, and they
/// overflow the Gram matrices or make the distance queries fail.
pub const MAX_LENGTH: f64 = 1e3;

/// Checks that a number is finite.
pub(crate) fn finite(name: &str, v: f64) -> Result<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(Error::param(name, format!("must be finite, got {v}")))
    }
}

/// Checks that every component is finite; the message names the component.
pub(crate) fn finite_all(name: &str, v: &[f64]) -> Result<()> {
    for (i, x) in v.iter().enumerate() {
        if !x.is_finite() {
            return Err(Error::param(format!("{name}[{i}]"), format!("must be finite, got {x}")));
        }
    }
    Ok(())
}

/// Checks that a length or coordinate is finite and within ±[`MAX_LENGTH`].
pub(crate) fn length(name: &str, v: f64) -> Result<f64> {
    finite(name, v)?;
    if v.abs() > MAX_LENGTH {
        return Err(Error::param(name, format!("must be within ±{MAX_LENGTH} m, got {v}")));
    }
    Ok(v)
}

/// Checks that every component is finite and within ±[`MAX_LENGTH`].
pub(crate) fn length_all(name: &str, v: &[f64]) -> Result<()> {
    finite_all(name, v)?;
    for (i, x) in v.iter().enumerate() {
        if x.abs() > MAX_LENGTH {
            return Err(Error::param(
                format!("{name}[{i}]"),
                format!("must be within ±{MAX_LENGTH} m, got {x}"),
            ));
        }
    }
    Ok(())
}

/// Checks `0 < v` (finite), and `v ≤ max` when a bound is given.
pub(crate) fn positive(name: &str, v: f64, max: Option<f64>) -> Result<f64> {
    if !(v.is_finite() && v > 0.0) {
        return Err(Error::param(name, format!("must be positive and finite, got {v}")));
    }
    if let Some(m) = max
        && v > m
    {
        return Err(Error::param(name, format!("must be at most {m}, got {v}")));
    }
    Ok(v)
}

/// Checks `0 ≤ v` (finite).
pub(crate) fn non_negative(name: &str, v: f64) -> Result<f64> {
    if !(v.is_finite() && v >= 0.0) {
        return Err(Error::param(name, format!("must be ≥ 0 and finite, got {v}")));
    }
    Ok(v)
}

/// Checks that `values` has length `expected` (components may be ±inf).
pub(crate) fn check_vector_len(what: &str, values: &[f64], expected: usize) -> Result<()> {
    if values.len() != expected {
        return Err(Error::DimensionMismatch {
            what: what.to_string(),
            expected,
            got: values.len(),
        });
    }
    Ok(())
}

/// Checks that `values` has length `expected` and only finite components.
pub(crate) fn check_vector(what: &str, values: &[f64], expected: usize) -> Result<()> {
    if values.len() != expected {
        return Err(Error::DimensionMismatch {
            what: what.to_string(),
            expected,
            got: values.len(),
        });
    }
    if let Some((index, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(Error::NonFinite {
            what: what.to_string(),
            index,
            value,
        });
    }
    Ok(())
}

/// Reads a text file; returns its text, its folder (for resolving relative
/// paths inside it) and its file stem (a default name).
pub(crate) fn read_text_file(path: &std::path::Path) -> Result<(String, PathBuf, String)> {
    let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let dir = path
        .parent()
        .map(std::path::Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."));
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    Ok((text, dir, stem))
}
