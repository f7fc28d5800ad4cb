//! Robot models: serial arms, wheeled platforms, and their assembly.

mod arm;
mod geometry;
mod platform;
mod robot;
mod urdf;

pub use arm::{ChainLink, Joint, JointKind, JointLimits, MdhRow, SerialArm};
pub use geometry::{CollisionGeometry, PlatformShape};
pub use platform::{Platform, PlatformGeometry, PlatformLimits, Wheel, WheelKind};
pub use robot::MobileManipulator;
