#![doc = include_str!("../README.md")]
#![warn(missing_docs)]
//!
//! # Crate layout
//!
//! * [`model`]: [`SerialArm`] (MDH and URDF), [`Platform`] (Campion classes),
//!   [`MobileManipulator`] (platform + mount + arm; layouts of q, η, u);
//! * [`kinematics`]: the per-cycle [`Kinematics`] workspace — frames, EE pose,
//!   the whole-system Jacobian J̄, its derivatives and point Jacobians;
//! * [`manipulability`]: w, w_a, w·w_a and their analytic gradients;
//! * [`robot_file`]: the TOML robot-file format and the built-in robots;
//! * [`collision`]: the world of obstacles (handles), distances and rate
//!   rows — the only module that talks to parry;
//! * [`target`], [`task`], [`trajectory`], [`criteria`]: what a cycle is
//!   asked to do (a [`target::Target`] each cycle, trajectories that produce
//!   them) and the task error and criteria built from it;
//! * [`control`]: the [`control::Controller`] trait and the three laws —
//!   [`control::PinvController`], [`control::QpController`] (certified QP),
//!   [`control::DecomposedController`] — with their builders;
//! * [`problem`]: scenario files, typed and validated, mapped onto the
//!   builders; [`sim`]: closed-loop simulation, logs and summaries;
//! * [`math`]: rigid-body helpers; [`error`]: the [`Error`] type.
//!
//! The data flow of a cycle: q → [`Kinematics`] → task error, J̄, distances
//! → rows and costs → solver → command.
//!
//! With the default `cli` feature the crate also holds the command-line
//! tool's parts: `report` (run and compare outputs), `plot` (SVG figures),
//! `replay` (the 3D replay page, `replay.html`),
//! `benchmark` (the cycle benchmark set-up) and `stress` (random closed-loop
//! campaigns). `cargo build --no-default-features --lib` builds the core
//! alone, without clap, rayon or libc.
//!
//! The mathematics, conventions and file formats are described in the
//! repository's `docs/` folder.

#[cfg(feature = "cli")]
pub mod benchmark;
pub mod collision;
pub mod control;
pub mod criteria;
pub mod error;
pub mod kinematics;
pub mod manipulability;
pub mod math;
pub mod model;
#[cfg(feature = "cli")]
pub mod plot;
pub mod problem;
#[cfg(feature = "cli")]
pub mod replay;
#[cfg(feature = "cli")]
pub mod report;
pub mod robot_file;
pub mod sim;
#[cfg(feature = "cli")]
pub mod stress;
pub mod target;
pub mod task;
pub mod trajectory;

pub use error::{Error, Result};
pub use kinematics::{Body, Kinematics, TaskRows};
pub use manipulability::Measure;
pub use math::Transform;
pub use model::{
    ChainLink, CollisionGeometry, Joint, JointKind, JointLimits, MdhRow, MobileManipulator, Platform, PlatformGeometry,
    PlatformLimits, PlatformShape, SerialArm, Wheel, WheelKind,
};
pub use robot_file::{BUILTIN_ROBOTS, load_robot};
