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
//! * [`math`]: rigid-body helpers; [`error`]: the [`Error`] type.

pub mod benchmark;
pub mod collision;
pub mod control;
pub mod criteria;
pub mod error;
pub mod kinematics;
pub mod manipulability;
pub mod math;
pub mod model;
pub mod plot;
pub mod problem;
pub mod report;
pub mod robot_file;
pub mod sim;
pub mod stress;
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
