//! The URDF constructor of [`SerialArm`] (through `urdf-rs`).
//!
//! The chain is the unique path of joints from a named base link to a named
//! end-effector link. Revolute, continuous and prismatic joints become arm
//! joints; fixed joints are folded into the next joint's origin (or into the
//! tool transform after the last movable joint). Branches off the path
//! (wheels, head, fingers) are ignored. Joint origins (`xyz`, `rpy` with
//! `R = Rz(y)Ry(p)Rx(r)`) and axes are honoured; axes are normalised.

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{Unit, Vector3};

use super::arm::{ChainLink, Joint, JointKind, JointLimits, SerialArm};
use crate::error::{Error, Result};
use crate::math::{Transform, transform_from_xyz_rpy};

impl SerialArm {
    /// Reads a URDF file and extracts the chain `base_link → ee_link`.
    /// `tool` is an extra constant transform applied after `ee_link`.
    pub fn from_urdf_file(path: &Path, base_link: &str, ee_link: &str, tool: Transform) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_urdf_str_named(&text, path, base_link, ee_link, tool).map_err(|e| e.in_file(path))
    }

    /// Parses a URDF document held in memory and extracts `base_link → ee_link`.
    pub fn from_urdf_str(urdf: &str, base_link: &str, ee_link: &str, tool: Transform) -> Result<Self> {
        Self::from_urdf_str_named(urdf, Path::new("<string>"), base_link, ee_link, tool)
    }

    fn from_urdf_str_named(text: &str, path: &Path, base_link: &str, ee_link: &str, tool: Transform) -> Result<Self> {
        let robot = urdf_rs::read_from_string(text).map_err(|e| Error::Urdf {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        from_urdf_robot(&robot, path, base_link, ee_link, tool)
    }
}

fn from_urdf_robot(
    robot: &urdf_rs::Robot,
    file: &Path,
    base_link: &str,
    ee_link: &str,
    tool: Transform,
) -> Result<SerialArm> {
    let urdf_err = |message: String| Error::Urdf {
        path: file.to_path_buf(),
        message,
    };
    let mut seen = std::collections::HashSet::new();
    for j in &robot.joints {
        if !seen.insert(j.name.as_str()) {
            return Err(urdf_err(format!("duplicate joint name '{}'", j.name)));
        }
    }
    let mut seen = std::collections::HashSet::new();
    for l in &robot.links {
        if !seen.insert(l.name.as_str()) {
            return Err(urdf_err(format!("duplicate link name '{}'", l.name)));
        }
    }
    let available = || robot.links.iter().map(|l| l.name.clone()).collect::<Vec<_>>();
    for name in [base_link, ee_link] {
        if !robot.links.iter().any(|l| l.name == name) {
            return Err(Error::FrameNotFound {
                name: name.to_string(),
                available: available(),
            });
        }
    }
    // child link -> joint
    let mut parent_joint: HashMap<&str, &urdf_rs::Joint> = HashMap::new();
    for j in &robot.joints {
        if parent_joint.insert(j.child.link.as_str(), j).is_some() {
            return Err(urdf_err(format!(
                "link '{}' is the child of more than one joint",
                j.child.link
            )));
        }
    }
    // Walk up from the EE to the base.
    let mut path: Vec<&urdf_rs::Joint> = Vec::new();
    let mut link = ee_link;
    while link != base_link {
        let Some(j) = parent_joint.get(link) else {
            return Err(Error::NoChain {
                base: base_link.into(),
                ee: ee_link.into(),
                reason: format!(
                    "'{ee_link}' is not a descendant of '{base_link}' (walking up reached root link '{link}')"
                ),
            });
        };
        path.push(j);
        link = j.parent.link.as_str();
        if path.len() > robot.joints.len() {
            return Err(Error::NoChain {
                base: base_link.into(),
                ee: ee_link.into(),
                reason: "the joint graph contains a cycle".into(),
            });
        }
    }
    path.reverse();

    let mut joints = Vec::new();
    let mut links = vec![ChainLink {
        name: base_link.to_string(),
        body: 0,
        offset: Transform::identity(),
    }];
    // Fixed transform accumulated since the last movable joint's frame.
    let mut pending = Transform::identity();
    for j in path {
        let (xyz, rpy) = (j.origin.xyz.0, j.origin.rpy.0);
        if xyz.iter().any(|v| !v.is_finite() || v.abs() > crate::error::MAX_LENGTH)
            || rpy.iter().any(|v| !v.is_finite())
        {
            return Err(urdf_err(format!(
                "joint '{}': <origin xyz=\"{} {} {}\" rpy=\"{} {} {}\"> must be finite (|xyz| ≤ {} m)",
                j.name,
                xyz[0],
                xyz[1],
                xyz[2],
                rpy[0],
                rpy[1],
                rpy[2],
                crate::error::MAX_LENGTH
            )));
        }
        let origin = transform_from_xyz_rpy(xyz, rpy);
        let kind = match j.joint_type {
            urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => Some(JointKind::Revolute),
            urdf_rs::JointType::Prismatic => Some(JointKind::Prismatic),
            urdf_rs::JointType::Fixed => None,
            ref other => {
                return Err(Error::UnsupportedJoint {
                    joint: j.name.clone(),
                    kind: format!("{other:?}").to_lowercase(),
                });
            }
        };
        let Some(kind) = kind else {
            pending *= origin;
            links.push(ChainLink {
                name: j.child.link.clone(),
                body: joints.len(),
                offset: pending,
            });
            continue;
        };
        if let Some(m) = &j.mimic {
            return Err(Error::MimicJoint {
                joint: j.name.clone(),
                mimics: m.joint.clone(),
            });
        }
        let axis = Vector3::from(j.axis.xyz.0);
        if axis.iter().any(|v| !v.is_finite()) || axis.norm() <= 1e-12 {
            return Err(Error::param(
                format!("{}.axis", j.name),
                format!("axis must be a non-zero finite vector, got {axis:?}"),
            ));
        }
        let continuous = j.joint_type == urdf_rs::JointType::Continuous;
        let lim = &j.limit;
        // urdf-rs fills a missing <limit> with zeros; the URDF specification
        // requires it on revolute and prismatic joints.
        if !continuous && *lim == urdf_rs::JointLimit::default() {
            return Err(urdf_err(format!(
                "joint '{}' ({}) has no <limit> (or an all-zero one); revolute and prismatic joints need \
                 <limit lower upper effort velocity>",
                j.name,
                format!("{:?}", j.joint_type).to_lowercase()
            )));
        }
        // URDF limits are numbers: a limit is unbounded only by leaving it
        // out of a continuous joint or writing velocity = 0, never inf/NaN.
        if !(lim.velocity.is_finite() && lim.velocity >= 0.0) {
            return Err(urdf_err(format!(
                "joint '{}': <limit velocity=\"{}\"> must be finite and ≥ 0",
                j.name, lim.velocity
            )));
        }
        if !lim.effort.is_finite() {
            return Err(urdf_err(format!(
                "joint '{}': <limit effort=\"{}\"> must be finite",
                j.name, lim.effort
            )));
        }
        let ordered = lim.lower.is_finite() && lim.upper.is_finite() && lim.lower < lim.upper;
        if !continuous && !ordered {
            return Err(urdf_err(format!(
                "joint '{}': <limit lower=\"{}\" upper=\"{}\"> needs finite lower < upper",
                j.name, lim.lower, lim.upper
            )));
        }
        let velocity = if lim.velocity > 0.0 {
            lim.velocity
        } else {
            f64::INFINITY
        };
        let limits = if continuous {
            JointLimits {
                velocity,
                ..JointLimits::UNLIMITED
            }
        } else {
            JointLimits {
                min: lim.lower,
                max: lim.upper,
                velocity,
                acceleration: f64::INFINITY,
            }
        };
        joints.push(Joint {
            name: j.name.clone(),
            kind,
            origin: pending * origin,
            axis: Unit::new_normalize(axis),
            limits,
        });
        pending = Transform::identity();
        links.push(ChainLink {
            name: j.child.link.clone(),
            body: joints.len(),
            offset: Transform::identity(),
        });
    }
    let full_tool = pending * tool;
    let ee_name = ee_link.to_string();
    if tool != Transform::identity() {
        links.push(ChainLink {
            name: format!("{ee_link}+tool"),
            body: joints.len(),
            offset: full_tool,
        });
    }
    SerialArm::from_parts(joints, full_tool, links, base_link.to_string(), ee_name)
}
