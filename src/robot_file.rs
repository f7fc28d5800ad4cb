//! Robot files (TOML) and built-in robots.
//!
//! ```toml
//! name = "pmm2r"
//!
//! [platform]                 # type = fixed | omni | unicycle | steered | car | double_steered
//! type = "unicycle"
//! wheel_radius = 0.1         # m
//! half_track = 0.2           # m
//! [platform.limits]          # all optional
//! velocity_max = [0.5, 1.0]  # bounds on η_p, here (v [m/s], ω [rad/s])
//! velocity_min = [-0.5, -1.0]  # default: −velocity_max
//! wheel_speed_max = 10.0     # rad/s
//!
//! [mount]                    # arm base in the platform frame: Trans(xyz)·Rot(rpy)
//! xyz = [0.2, 0.0, 0.0]
//! rpy = [0.0, 0.0, 0.0]
//!
//! [arm]                      # either mdh = [...] or urdf = "..." + base_link + ee_link
//! tool = { xyz = [0.5, 0.0, 0.0] }
//! mdh = [
//!   { sigma = 0, alpha = 0.0, d = 0.0, theta = 0.0, r = 0.0, q_min = -3.1416, q_max = 3.1416, qd_max = 1.5 },
//!   { sigma = 0, alpha = 0.0, d = 0.5, theta = 0.0, r = 0.0 },
//! ]
//! ```
//!
//! Every table rejects unknown keys. A URDF path is resolved relative to the
//! robot file's folder.

use std::path::Path;

use serde::Deserialize;

use crate::error::{Error, MAX_LENGTH, Result, finite, finite_all, length, length_all, positive};
use crate::math::{Transform, transform_from_xyz_rpy};
use crate::model::{
    JointKind, JointLimits, MdhRow, MobileManipulator, Platform, PlatformGeometry, PlatformLimits, SerialArm,
};

/// The top level of a robot file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotFile {
    /// Robot name (defaults to the file stem).
    pub name: Option<String>,
    /// Free-form description.
    pub description: Option<String>,
    /// The `[platform]` table.
    pub platform: PlatformSpec,
    /// The `[mount]` table (identity when absent).
    #[serde(default)]
    pub mount: PoseSpec,
    /// The `[arm]` table.
    pub arm: ArmSpec,
    /// The optional `[collision]` table.
    pub collision: Option<CollisionSpec>,
}

/// Platform collision shape in a robot file.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "shape", rename_all = "snake_case", deny_unknown_fields)]
pub enum PlatformShapeSpec {
    /// Vertical cylinder.
    Cylinder {
        /// Radius, m.
        radius: f64,
        /// Height, m.
        height: f64,
        /// Centre in the platform frame, m (default: standing on z' = 0).
        center: Option<[f64; 3]>,
    },
    /// Axis-aligned box.
    Box {
        /// Half extents, m.
        half_extents: [f64; 3],
        /// Centre in the platform frame, m (default: standing on z' = 0).
        center: Option<[f64; 3]>,
    },
    /// No platform body.
    None {},
}

/// The `[collision]` table: robot bodies for distance queries.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CollisionSpec {
    /// Platform shape (default: cylinder r = 0.3 m, h = 0.3 m).
    pub platform: Option<PlatformShapeSpec>,
    /// Capsule radius of every arm body, m (default 0.05).
    pub link_radius: Option<f64>,
    /// Per-body capsule radii for link0..link{n}, m (overrides `link_radius`).
    pub link_radii: Option<Vec<f64>>,
    /// Self-collision pairs by body name: "platform", "link0" … "link{n}".
    #[serde(default)]
    pub self_collision: Vec<[String; 2]>,
}

fn parse_body(name: &str, n_links: usize) -> Result<crate::kinematics::Body> {
    if name == "platform" {
        return Ok(crate::kinematics::Body::Platform);
    }
    name.strip_prefix("link")
        .and_then(|s| s.parse::<usize>().ok())
        .filter(|i| *i <= n_links)
        .map(crate::kinematics::Body::Link)
        .ok_or_else(|| {
            Error::param(
                "collision.self_collision",
                format!("unknown body '{name}'; expected \"platform\" or link0 … link{n_links}"),
            )
        })
}

impl CollisionSpec {
    /// Builds the geometry for an arm with `n` joints.
    pub fn build(&self, n: usize, mobile: bool) -> Result<crate::model::CollisionGeometry> {
        use crate::model::{CollisionGeometry, PlatformShape};
        use nalgebra::Vector3;
        let mut g = CollisionGeometry::default_for(n, mobile);
        let pos = |name: &str, v: f64| positive(name, v, Some(MAX_LENGTH));
        let centre = |c: &Option<[f64; 3]>| match c {
            Some(c) => length_all("collision.platform.center", c),
            None => Ok(()),
        };
        match &self.platform {
            None => {}
            Some(PlatformShapeSpec::None {}) => g.platform = None,
            Some(PlatformShapeSpec::Cylinder { radius, height, center }) => {
                centre(center)?;
                let (r, h) = (
                    pos("collision.platform.radius", *radius)?,
                    pos("collision.platform.height", *height)?,
                );
                g.platform = Some(PlatformShape::Cylinder {
                    radius: r,
                    half_height: h / 2.0,
                    center: center.map(Vector3::from).unwrap_or(Vector3::new(0.0, 0.0, h / 2.0)),
                });
            }
            Some(PlatformShapeSpec::Box { half_extents, center }) => {
                centre(center)?;
                for (i, v) in half_extents.iter().enumerate() {
                    pos(&format!("collision.platform.half_extents[{i}]"), *v)?;
                }
                g.platform = Some(PlatformShape::Box {
                    half_extents: Vector3::from(*half_extents),
                    center: center
                        .map(Vector3::from)
                        .unwrap_or(Vector3::new(0.0, 0.0, half_extents[2])),
                });
            }
        }
        if self.link_radius.is_some() && self.link_radii.is_some() {
            return Err(Error::param(
                "collision.link_radii",
                "give either link_radius (every link) or link_radii (one per link), not both",
            ));
        }
        if let Some(r) = self.link_radius {
            if !(r.is_finite() && (0.0..=MAX_LENGTH).contains(&r)) {
                return Err(Error::param(
                    "collision.link_radius",
                    format!("must be in [0, {MAX_LENGTH}] m, got {r}"),
                ));
            }
            g.link_radii = vec![r; n + 1];
        }
        if let Some(r) = &self.link_radii {
            for (i, v) in r.iter().enumerate() {
                if !(v.is_finite() && (0.0..=MAX_LENGTH).contains(v)) {
                    return Err(Error::param(
                        format!("collision.link_radii[{i}]"),
                        format!("must be in [0, {MAX_LENGTH}] m, got {v}"),
                    ));
                }
            }
            g.link_radii = r.clone();
        }
        g.self_pairs = self
            .self_collision
            .iter()
            .map(|[a, b]| Ok((parse_body(a, n)?, parse_body(b, n)?)))
            .collect::<Result<Vec<_>>>()?;
        Ok(g)
    }
}

/// A constant transform `Trans(xyz)·Rot(rpy)`, rpy in rad with
/// `R = Rz(yaw)·Ry(pitch)·Rx(roll)` (URDF convention).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    /// Translation, in m.
    #[serde(default)]
    pub xyz: [f64; 3],
    /// Roll, pitch, yaw, in rad.
    #[serde(default)]
    pub rpy: [f64; 3],
}

impl PoseSpec {
    /// The transform, after checking that every number is finite.
    pub fn transform(&self, what: &str) -> Result<Transform> {
        length_all(&format!("{what}.xyz"), &self.xyz)?;
        finite_all(&format!("{what}.rpy"), &self.rpy)?;
        Ok(transform_from_xyz_rpy(self.xyz, self.rpy))
    }
}

/// Optional platform limits (`[platform.limits]`).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitsSpec {
    /// Upper bounds on η_p (length δ_m).
    pub velocity_max: Option<Vec<f64>>,
    /// Lower bounds on η_p (length δ_m); default −velocity_max.
    pub velocity_min: Option<Vec<f64>>,
    /// Wheel spin-rate bound, rad/s.
    pub wheel_speed_max: Option<f64>,
    /// Steering-angle lower limits (length δ_s), rad.
    pub steering_min: Option<Vec<f64>>,
    /// Steering-angle upper limits (length δ_s), rad.
    pub steering_max: Option<Vec<f64>>,
    /// Steering-rate bounds (length δ_s), rad/s.
    pub steering_rate_max: Option<Vec<f64>>,
    /// Acceleration bounds on η_p (length δ_m), units of η_p per s.
    pub acceleration_max: Option<Vec<f64>>,
}

/// Layout of an omnidirectional platform.
#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum OmniLayout {
    /// Three omniwheels at 120° (needs `wheel_distance`).
    #[default]
    ThreeOmniwheels,
    /// Four mecanum wheels (needs `half_length`, `half_width`).
    Mecanum,
}

/// The `[platform]` table, tagged by `type`.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum PlatformSpec {
    /// Fixed base (arm only): q = q_a.
    Fixed {},
    /// (3,0) omnidirectional.
    Omni {
        /// Wheel layout.
        #[serde(default)]
        layout: OmniLayout,
        /// Wheel radius, m.
        wheel_radius: f64,
        /// O' to wheel centre (three omniwheels), m.
        wheel_distance: Option<f64>,
        /// Half distance between axles (mecanum), m.
        half_length: Option<f64>,
        /// Half track (mecanum), m.
        half_width: Option<f64>,
        /// Limits.
        limits: Option<LimitsSpec>,
    },
    /// (2,0) differential drive.
    #[serde(alias = "differential_drive")]
    Unicycle {
        /// Wheel radius r, m.
        wheel_radius: f64,
        /// Half-track b, m.
        half_track: f64,
        /// Limits.
        limits: Option<LimitsSpec>,
    },
    /// (2,1) one steerable centred wheel at O'.
    Steered {
        /// Wheel radius, m.
        wheel_radius: f64,
        /// Limits.
        limits: Option<LimitsSpec>,
    },
    /// (1,1) car-like.
    Car {
        /// Wheel radius, m.
        wheel_radius: f64,
        /// Rear half-track b, m.
        half_track: f64,
        /// Wheelbase L, m.
        wheelbase: f64,
        /// Limits.
        limits: Option<LimitsSpec>,
    },
    /// (1,2) two steerable wheels at (±L, 0).
    DoubleSteered {
        /// Wheel radius, m.
        wheel_radius: f64,
        /// Half wheelbase L, m.
        half_wheelbase: f64,
        /// Limits.
        limits: Option<LimitsSpec>,
    },
}

/// One MDH row of `[arm] mdh = [...]` (docs/models.md#modified-denavit-hartenberg-parameters).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MdhSpec {
    /// σ: 0 revolute, 1 prismatic.
    pub sigma: u8,
    /// α, rad.
    #[serde(default)]
    pub alpha: f64,
    /// d, m.
    #[serde(default)]
    pub d: f64,
    /// θ⁰ offset, rad.
    #[serde(default)]
    pub theta: f64,
    /// r⁰ offset, m.
    #[serde(default)]
    pub r: f64,
    /// Lower joint limit (rad or m); none when absent.
    pub q_min: Option<f64>,
    /// Upper joint limit (rad or m); none when absent.
    pub q_max: Option<f64>,
    /// Joint speed limit (rad/s or m/s); none when absent.
    pub qd_max: Option<f64>,
    /// Joint acceleration limit (rad/s² or m/s²); none when absent.
    pub qdd_max: Option<f64>,
}

/// The `[arm]` table.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmSpec {
    /// MDH rows.
    pub mdh: Option<Vec<MdhSpec>>,
    /// URDF path, relative to the robot file.
    pub urdf: Option<String>,
    /// URDF base link of the chain.
    pub base_link: Option<String>,
    /// URDF end-effector link.
    pub ee_link: Option<String>,
    /// Constant tool transform after the last joint frame (MDH) or after
    /// `ee_link` (URDF).
    pub tool: Option<PoseSpec>,
    /// Joint acceleration limits, one per joint (rad/s² or m/s²): for a
    /// URDF arm (URDF has none), or instead of the MDH rows' `qdd_max`.
    pub qdd_max: Option<Vec<f64>>,
}

fn limits_from(spec: Option<&LimitsSpec>, dm: usize, ds: usize) -> Result<PlatformLimits> {
    let mut l = PlatformLimits::unlimited(dm, ds);
    let Some(s) = spec else { return Ok(l) };
    // Lengths and NaN first, so that the message names the key as written.
    for (name, v, n) in [
        ("velocity_max", &s.velocity_max, dm),
        ("velocity_min", &s.velocity_min, dm),
        ("steering_min", &s.steering_min, ds),
        ("steering_max", &s.steering_max, ds),
        ("steering_rate_max", &s.steering_rate_max, ds),
        ("acceleration_max", &s.acceleration_max, dm),
    ] {
        let Some(v) = v else { continue };
        if v.len() != n {
            return Err(Error::DimensionMismatch {
                what: format!("platform.limits.{name}"),
                expected: n,
                got: v.len(),
            });
        }
        if let Some(i) = v.iter().position(|x| x.is_nan()) {
            return Err(Error::param(format!("platform.limits.{name}[{i}]"), "is NaN"));
        }
    }
    if let Some(v) = &s.velocity_max
        && let Some(i) = v.iter().position(|x| *x <= 0.0)
    {
        return Err(Error::param(
            format!("platform.limits.velocity_max[{i}]"),
            format!("must be positive, got {}", v[i]),
        ));
    }
    if let Some(v) = &s.velocity_min
        && let Some(i) = v.iter().position(|x| *x > 0.0)
    {
        return Err(Error::param(
            format!("platform.limits.velocity_min[{i}]"),
            format!("must be ≤ 0, got {}", v[i]),
        ));
    }
    if let Some(w) = s.wheel_speed_max {
        positive("platform.limits.wheel_speed_max", w, None)?;
    }
    if let Some(v) = &s.acceleration_max {
        for (i, a) in v.iter().enumerate() {
            if *a <= 0.0 {
                return Err(Error::param(
                    format!("platform.limits.acceleration_max[{i}]"),
                    format!("must be positive (inf = none), got {a}"),
                ));
            }
        }
        l.acceleration_max = v.clone();
    }
    if let Some(v) = &s.velocity_max {
        l.velocity_max = v.clone();
        l.velocity_min = v.iter().map(|x| -x).collect();
    }
    if let Some(v) = &s.velocity_min {
        l.velocity_min = v.clone();
    }
    if let Some(v) = s.wheel_speed_max {
        l.wheel_speed_max = v;
    }
    if let Some(v) = &s.steering_min {
        l.steering_min = v.clone();
    }
    if let Some(v) = &s.steering_max {
        l.steering_max = v.clone();
    }
    if let Some(v) = &s.steering_rate_max {
        l.steering_rate_max = v.clone();
    }
    Ok(l)
}

impl PlatformSpec {
    /// Builds the platform model.
    pub fn build(&self) -> Result<Platform> {
        let need = |name: &str, v: Option<f64>| {
            v.ok_or_else(|| Error::param(name, "required for this omni layout".to_string()))
        };
        let (geometry, limits) = match self {
            PlatformSpec::Fixed {} => (PlatformGeometry::Fixed, None),
            PlatformSpec::Omni {
                layout,
                wheel_radius,
                wheel_distance,
                half_length,
                half_width,
                limits,
            } => {
                // A key of the other layout would be ignored: refuse it.
                let foreign = match layout {
                    OmniLayout::ThreeOmniwheels => [
                        ("half_length", half_length.is_some()),
                        ("half_width", half_width.is_some()),
                    ],
                    OmniLayout::Mecanum => [("wheel_distance", wheel_distance.is_some()), ("", false)],
                };
                if let Some((key, _)) = foreign.iter().find(|(_, set)| *set) {
                    return Err(Error::param(
                        format!("platform.{key}"),
                        format!(
                            "does not apply to layout = \"{}\"",
                            match layout {
                                OmniLayout::ThreeOmniwheels => "three_omniwheels",
                                OmniLayout::Mecanum => "mecanum",
                            }
                        ),
                    ));
                }
                let g = match layout {
                    OmniLayout::ThreeOmniwheels => PlatformGeometry::ThreeOmniwheels {
                        wheel_radius: *wheel_radius,
                        wheel_distance: need("platform.wheel_distance", *wheel_distance)?,
                    },
                    OmniLayout::Mecanum => PlatformGeometry::Mecanum {
                        wheel_radius: *wheel_radius,
                        half_length: need("platform.half_length", *half_length)?,
                        half_width: need("platform.half_width", *half_width)?,
                    },
                };
                (g, limits.as_ref())
            }
            PlatformSpec::Unicycle {
                wheel_radius,
                half_track,
                limits,
            } => (
                PlatformGeometry::Unicycle {
                    wheel_radius: *wheel_radius,
                    half_track: *half_track,
                },
                limits.as_ref(),
            ),
            PlatformSpec::Steered { wheel_radius, limits } => (
                PlatformGeometry::SteeredCentred {
                    wheel_radius: *wheel_radius,
                },
                limits.as_ref(),
            ),
            PlatformSpec::Car {
                wheel_radius,
                half_track,
                wheelbase,
                limits,
            } => (
                PlatformGeometry::CarLike {
                    wheel_radius: *wheel_radius,
                    half_track: *half_track,
                    wheelbase: *wheelbase,
                },
                limits.as_ref(),
            ),
            PlatformSpec::DoubleSteered {
                wheel_radius,
                half_wheelbase,
                limits,
            } => (
                PlatformGeometry::DoubleSteered {
                    wheel_radius: *wheel_radius,
                    half_wheelbase: *half_wheelbase,
                },
                limits.as_ref(),
            ),
        };
        let dims: &[(&str, f64)] = match &geometry {
            PlatformGeometry::Fixed => &[],
            PlatformGeometry::ThreeOmniwheels {
                wheel_radius,
                wheel_distance,
            } => &[("wheel_radius", *wheel_radius), ("wheel_distance", *wheel_distance)],
            PlatformGeometry::Mecanum {
                wheel_radius,
                half_length,
                half_width,
            } => &[
                ("wheel_radius", *wheel_radius),
                ("half_length", *half_length),
                ("half_width", *half_width),
            ],
            PlatformGeometry::Unicycle {
                wheel_radius,
                half_track,
            } => &[("wheel_radius", *wheel_radius), ("half_track", *half_track)],
            PlatformGeometry::SteeredCentred { wheel_radius } => &[("wheel_radius", *wheel_radius)],
            PlatformGeometry::CarLike {
                wheel_radius,
                half_track,
                wheelbase,
            } => &[
                ("wheel_radius", *wheel_radius),
                ("half_track", *half_track),
                ("wheelbase", *wheelbase),
            ],
            PlatformGeometry::DoubleSteered {
                wheel_radius,
                half_wheelbase,
            } => &[("wheel_radius", *wheel_radius), ("half_wheelbase", *half_wheelbase)],
        };
        for (name, v) in dims {
            positive(&format!("platform.{name}"), *v, Some(MAX_LENGTH))?;
        }
        let p = Platform::new(geometry)?;
        let l = limits_from(limits, p.mobility(), p.steerability())?;
        p.with_limits(l)
    }
}

impl ArmSpec {
    /// Builds the arm; `base_dir` resolves a relative URDF path.
    pub fn build(&self, base_dir: &Path) -> Result<SerialArm> {
        let mut arm = self.build_chain(base_dir)?;
        if let Some(a) = &self.qdd_max {
            if let Some(i) = a.iter().position(|v| v.is_nan() || *v <= 0.0) {
                return Err(Error::param(
                    format!("arm.qdd_max[{i}]"),
                    format!("must be positive (inf = none), got {}", a[i]),
                ));
            }
            arm.set_acceleration_limits(a).map_err(|e| match e {
                Error::DimensionMismatch { expected, got, .. } => Error::DimensionMismatch {
                    what: "arm.qdd_max (one per joint)".into(),
                    expected,
                    got,
                },
                e => e,
            })?;
        }
        Ok(arm)
    }

    fn build_chain(&self, base_dir: &Path) -> Result<SerialArm> {
        let tool = match &self.tool {
            Some(t) => t.transform("arm.tool")?,
            None => Transform::identity(),
        };
        match (&self.mdh, &self.urdf) {
            (Some(_), Some(_)) => Err(Error::param("arm", "give either `mdh` or `urdf`, not both")),
            (None, None) => Err(Error::param("arm", "missing `mdh = [...]` rows or `urdf = \"path\"`")),
            (Some(rows), None) => {
                if self.base_link.is_some() || self.ee_link.is_some() {
                    return Err(Error::param("arm", "`base_link`/`ee_link` only apply to a URDF arm"));
                }
                let rows = rows
                    .iter()
                    .enumerate()
                    .map(|(i, r)| {
                        let kind = match r.sigma {
                            0 => JointKind::Revolute,
                            1 => JointKind::Prismatic,
                            s => {
                                return Err(Error::param(
                                    format!("arm.mdh[{i}].sigma"),
                                    format!("must be 0 (revolute) or 1 (prismatic), got {s}"),
                                ));
                            }
                        };
                        let f = |name: &str| format!("arm.mdh[{i}].{name}");
                        finite(&f("alpha"), r.alpha)?;
                        finite(&f("theta"), r.theta)?;
                        length(&f("d"), r.d)?;
                        length(&f("r"), r.r)?;
                        if let Some(v) = r.q_min {
                            finite(&f("q_min"), v)?;
                        }
                        if let Some(v) = r.q_max {
                            finite(&f("q_max"), v)?;
                        }
                        if let (Some(lo), Some(hi)) = (r.q_min, r.q_max)
                            && lo >= hi
                        {
                            return Err(Error::param(
                                format!("arm.mdh[{i}].q_min/q_max"),
                                format!("need q_min < q_max, got [{lo}, {hi}]"),
                            ));
                        }
                        if let Some(v) = r.qd_max {
                            positive(&f("qd_max"), v, None)?;
                        }
                        if let Some(v) = r.qdd_max {
                            positive(&f("qdd_max"), v, None)?;
                        }
                        Ok(MdhRow {
                            kind,
                            alpha: r.alpha,
                            d: r.d,
                            theta: r.theta,
                            r: r.r,
                            limits: JointLimits {
                                min: r.q_min.unwrap_or(f64::NEG_INFINITY),
                                max: r.q_max.unwrap_or(f64::INFINITY),
                                velocity: r.qd_max.unwrap_or(f64::INFINITY),
                                acceleration: r.qdd_max.unwrap_or(f64::INFINITY),
                            },
                        })
                    })
                    .collect::<Result<Vec<_>>>()?;
                SerialArm::from_mdh(&rows, tool)
            }
            (None, Some(urdf)) => {
                let base = self
                    .base_link
                    .as_deref()
                    .ok_or_else(|| Error::param("arm.base_link", "required with `urdf`"))?;
                let ee = self
                    .ee_link
                    .as_deref()
                    .ok_or_else(|| Error::param("arm.ee_link", "required with `urdf`"))?;
                let path = base_dir.join(urdf);
                SerialArm::from_urdf_file(&path, base, ee, tool)
            }
        }
    }
}

impl MobileManipulator {
    /// Loads a robot file; a URDF path inside it is resolved relative to the
    /// file's folder.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let (text, dir, stem) = crate::error::read_text_file(path)?;
        Self::from_toml_str_named(&text, &dir, path, &stem).map_err(|e| e.in_file(path))
    }

    /// Parses a robot file held in memory; `base_dir` resolves URDF paths.
    pub fn from_toml_str(text: &str, base_dir: &Path) -> Result<Self> {
        Self::from_toml_str_named(text, base_dir, Path::new("<string>"), "robot")
    }

    fn from_toml_str_named(text: &str, base_dir: &Path, display: &Path, default_name: &str) -> Result<Self> {
        let file: RobotFile = toml::from_str(text).map_err(|e| Error::Parse {
            path: display.to_path_buf(),
            message: e.to_string(),
        })?;
        Self::from_robot_file(&file, base_dir, default_name)
    }

    /// Builds a robot from a parsed robot file (e.g. a `[robot]` table inlined
    /// in a scenario); `base_dir` resolves URDF paths.
    pub fn from_robot_file(file: &RobotFile, base_dir: &Path, default_name: &str) -> Result<Self> {
        let platform = file.platform.build()?;
        let mount = file.mount.transform("mount")?;
        let arm = file.arm.build(base_dir)?;
        let collision = match &file.collision {
            Some(c) => Some(c.build(arm.dof(), platform.posture_dim() == 3)?),
            None => None,
        };
        let robot = MobileManipulator::new(
            file.name.clone().unwrap_or_else(|| default_name.to_string()),
            platform,
            mount,
            arm,
        );
        match collision {
            Some(c) => robot.with_collision(c),
            None => Ok(robot),
        }
    }
}

/// Robots compiled into the binary, by name: `(name, TOML text)`.
pub const BUILTIN_ROBOTS: &[(&str, &str)] = &[
    ("pmm2r", include_str!("../problems/robots/pmm2r.toml")),
    ("frankie", include_str!("../problems/robots/frankie.toml")),
    ("omni_panda", include_str!("../problems/robots/omni_panda.toml")),
    ("car_panda", include_str!("../problems/robots/car_panda.toml")),
];

/// Loads a robot: `path_or_name` is a file path when it has a folder part
/// or an extension (`robots/pmm2r.toml`, `my.toml`), and the name of a
/// built-in robot (see [`BUILTIN_ROBOTS`]) otherwise. A path that does not
/// exist is an error, never a built-in robot of the same stem.
pub fn load_robot(path_or_name: &str) -> Result<MobileManipulator> {
    let path = Path::new(path_or_name);
    let is_path = path.components().count() > 1 || path.extension().is_some();
    if is_path || (path.is_file() && !BUILTIN_ROBOTS.iter().any(|(n, _)| *n == path_or_name)) {
        return MobileManipulator::from_file(path);
    }
    load_robot_builtin(path_or_name)
}

/// Loads a built-in robot by name; the error lists the built-ins.
pub fn load_robot_builtin(name: &str) -> Result<MobileManipulator> {
    if let Some((name, text)) = BUILTIN_ROBOTS.iter().find(|(n, _)| *n == name) {
        return MobileManipulator::from_toml_str_named(
            text,
            Path::new("."),
            Path::new(&format!("<builtin:{name}>")),
            name,
        );
    }
    Err(Error::param(
        "robot",
        format!(
            "'{name}' is not a built-in robot (built-ins: {}; a robot file is given by its path, e.g. robots/{name}.toml)",
            BUILTIN_ROBOTS.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")
        ),
    ))
}
