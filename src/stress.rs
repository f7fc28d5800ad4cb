//! Constraint-violation campaigns: random closed loops on one robot, every
//! cycle checked against the rows its controller was given (`tandem
//! stress`).
//!
//! Each run is drawn from a seed ([`draw_case`]) as a scenario file, loaded
//! and simulated like any other: a random start (inside the joint limits, or
//! outside them), a straight-line reference to a target that is reachable or
//! far out of reach (quintic or linear time law), 0–4 obstacles (balls,
//! cylinders, boxes) of which some overlap the robot at t = 0 and some move,
//! one of the controllers — pseudo-inverse, QP with a hard or a soft task and
//! either backend, with or without joint dampers, obstacle dampers (all
//! pairs or the k closest) and acceleration limits, or the decomposition
//! (unicycle platforms) — and ZOH or RK4 integration.
//!
//! # Families
//!
//! A campaign draws from one [`Family`] ([`CampaignOptions::family`],
//! `tandem stress --family`):
//!
//! * [`Family::Mixed`] (the default): the runs above ([`draw_case`]);
//! * [`Family::BoxFace`]: the robot's platform against large cuboids
//!   ([`draw_box_face_case`]) — a table next to the base, a wall, a corner
//!   (two walls at a right angle) or two tables with a gap a little wider
//!   than the base (base width + 0.05–0.3 m) that the base is asked to drive
//!   or turn through — placed around the base's start so that the base
//!   starts near or inside the influence distance of a face, often turned
//!   towards it; an EE target beyond the obstacles (a point or a line), a
//!   task that turns the platform (the planner with a constant heading, or a
//!   platform pose or heading, weight 100–1000), sometimes a posture task;
//!   the QP (a soft task, sometimes a hard one; the active set, sometimes
//!   Clarabel) with obstacle dampers (d_i 0.2–0.4 m, d_s 0.02–0.06 m, gain
//!   0.5–1), often joint dampers, ZOH or RK4, runs of 4–6 s at dt = 0.01 s.
//!   Whatever the platform's shape (box, cylinder, none), the draw tests the
//!   one the robot has; the arm starts clear of the obstacles.
//!
//! # What is checked
//!
//! Every evaluation of the law (each RK4 stage too) whose status is `solved`,
//! `feasible_uncertified` or `distance_unproved` is checked against rows built here, independently of the QP's own
//! assembly, from the definitions and the scenario's settings (tolerance
//! [`ROW_TOLERANCE`] on rows normalised to unit norm):
//!
//! * `velocity`: the velocity bounds;
//! * `acceleration`: `|u − u_prev| ≤ a·dt` against the previous *step's*
//!   command;
//! * `wheel_speed`: every wheel's spin rate;
//! * `joint_limits`: the joint (and steering) limit dampers at q;
//! * `obstacles`: the obstacle dampers of the pairs within the influence
//!   distance (the k closest when rows are capped), from a collision world of
//!   this module's own;
//! * `task_equality`: `J̄η = b` for the hard task;
//! * `certificate`: the command's own certificate holds.
//!
//! A fallback's command is checked the same way against the rows it claims
//! to satisfy (its status lists the ones it does not): a broken row it did
//! not report counts as `fallback_unreported`. Every command of every law is
//! checked for finiteness (`non_finite_command`). After each step whose
//! evaluations were all `solved`: `distance_after_step` (the distance fell
//! below `d_s − 1e−3` although the step started at or above `d_s`, or
//! along an unbroken stretch of such steps from one that did) and
//! `joint_limits_after_step` (a joint left its limits although it started
//! inside them), for QPs with the corresponding dampers. Over the whole
//! run, for QPs with obstacle dampers: `distance_after_reached` (once the
//! distance has been at or above `d_s` at some step, a later step whose
//! evaluations were all `solved` ended below `d_s − 1e−3`, whatever the
//! steps in between did — a creep through `distance_unproved` steps
//! included; only a fallback that says its command breaks an obstacle row
//! (`unmet: obstacles`) gives the distance up, until it reaches `d_s`
//! again; a step already counted as `distance_after_step` is not counted
//! again). A step with another status (`distance_unproved`,
//! `feasible_uncertified`, a fallback) is not flagged itself.
//!
//! Runs are independent and run in parallel (rayon); a campaign can be split
//! into shards ([`CampaignOptions::shard`]) whose reports
//! [`StressReport::merge`] combines.

use std::collections::BTreeMap;
use std::path::Path;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::benchmark::{SplitRng, random_configuration, task_rows};
use crate::collision::CollisionWorld;
use crate::control::{Command, ControlStatus, Controller, QpSettings, RowKinds};
use crate::error::{Error, Result};
use crate::kinematics::{Kinematics, TaskRows};
use crate::model::{MobileManipulator, PlatformGeometry};
use crate::problem::{ControllerKind, Scenario};
use crate::sim::{LogRow, Monitor, simulate};
use crate::target::Target;

/// Tolerance of the row checks, in the units of u (rows normalised).
pub const ROW_TOLERANCE: f64 = 1e-7;

/// Allowed loss below the stopping distance over one certified step, m.
pub const DISTANCE_TOLERANCE: f64 = 1e-3;

/// Which robot a campaign draws its runs on.
#[derive(Debug, Clone)]
pub struct StressRobot {
    /// The robot.
    pub robot: MobileManipulator,
    /// How a scenario file names it (`robot = …`): a built-in name, an
    /// absolute path, or an inline table.
    pub value: toml::Value,
    /// The label used in reports.
    pub label: String,
}

impl StressRobot {
    /// A built-in robot by name, a robot file (TOML or URDF robot file), or
    /// the robot of a scenario file.
    pub fn load(spec: &str) -> Result<Self> {
        let path = Path::new(spec);
        if path.is_file() {
            let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
                path: path.to_path_buf(),
                source,
            })?;
            let parsed: toml::Table = toml::from_str(&text).map_err(|e| Error::Parse {
                path: path.to_path_buf(),
                message: e.to_string(),
            })?;
            let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
            if parsed.contains_key("initial") {
                // A scenario file: its robot, named as the file names it.
                let scenario = Scenario::from_file(path)?;
                let value = match parsed.get("robot") {
                    Some(toml::Value::String(p)) if dir.join(p).is_file() => {
                        toml::Value::String(absolute(&dir.join(p)))
                    }
                    Some(v) => v.clone(),
                    None => return Err(Error::param("robot", "the scenario file names no robot")),
                };
                return Ok(StressRobot {
                    label: scenario.robot.name().to_string(),
                    robot: scenario.robot,
                    value,
                });
            }
            let robot = MobileManipulator::from_file(path)?;
            return Ok(StressRobot {
                label: robot.name().to_string(),
                robot,
                value: toml::Value::String(absolute(path)),
            });
        }
        let robot = crate::robot_file::load_robot(spec)?;
        Ok(StressRobot {
            label: spec.to_string(),
            robot,
            value: toml::Value::String(spec.to_string()),
        })
    }
}

fn absolute(p: &Path) -> String {
    std::fs::canonicalize(p)
        .unwrap_or_else(|_| p.to_path_buf())
        .to_string_lossy()
        .into_owned()
}

/// One drawn run: the scenario file text and what was drawn.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Case {
    /// The seed it was drawn from.
    pub seed: u64,
    /// A one-line description (controller, task, integrator, obstacles…).
    pub description: String,
    /// The scenario file (TOML).
    pub scenario: String,
}

/// The seed of run `i` of a campaign seeded with `seed`.
pub fn run_seed(seed: u64, i: usize) -> u64 {
    let mut x = seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    x ^= x >> 33;
    x = x.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    x ^= x >> 33;
    x
}

fn pick<'a, T>(rng: &mut SplitRng, items: &'a [T]) -> &'a T {
    let i = (rng.uniform(0.0, items.len() as f64) as usize).min(items.len() - 1);
    &items[i]
}

fn fmt_vec(v: &[f64]) -> String {
    format!(
        "[{}]",
        v.iter().map(|x| format!("{x:?}")).collect::<Vec<_>>().join(", ")
    )
}

/// Draws run `seed` on a robot (deterministic).
pub fn draw_case(robot: &StressRobot, seed: u64) -> Result<Case> {
    let r = &robot.robot;
    let mut rng = SplitRng::new(seed);
    let rows = task_rows(r);
    let mut q = random_configuration(r, &mut rng);
    let ao = r.arm_offset();
    let outside = rng.uniform(0.0, 1.0) < 0.15;
    if outside {
        // One arm joint beyond a finite limit.
        let finite: Vec<usize> = (0..r.arm().dof())
            .filter(|&j| r.arm().joints()[j].limits.min.is_finite())
            .collect();
        if !finite.is_empty() {
            let j = *pick(&mut rng, &finite);
            q[ao + j] = r.arm().joints()[j].limits.min - rng.uniform(0.02, 0.3);
        }
    }
    let mut kin = Kinematics::new(r);
    kin.update(&q)?;
    let ee = *kin.ee_pose();
    let p0 = ee.translation.vector;
    let planar = rows == TaskRows::PlanarPosition;
    let reachable = rng.uniform(0.0, 1.0) < 0.7;
    let reach = if reachable {
        rng.uniform(0.1, 0.8)
    } else {
        rng.uniform(3.0, 8.0)
    };
    let dir = {
        let a = rng.uniform(-std::f64::consts::PI, std::f64::consts::PI);
        let z = if planar { 0.0 } else { rng.uniform(-0.3, 0.3) };
        nalgebra::Vector3::new(a.cos(), a.sin(), z).normalize()
    };
    let mut target = p0 + reach * dir;
    if planar {
        target.z = 0.0;
    }
    let duration = if reachable {
        rng.uniform(0.5, 3.0)
    } else {
        rng.uniform(0.5, 2.0)
    };
    let time_law = *pick(&mut rng, &["quintic", "linear"]);
    let gain = rng.uniform(0.5, 5.0);
    let dt = 0.01;
    let sim_duration = rng.uniform(0.5, 1.5);
    let integrator = *pick(&mut rng, &["zoh", "rk4"]);
    let unicycle = matches!(r.platform().geometry(), PlatformGeometry::Unicycle { .. });
    let kind_draw = rng.uniform(0.0, 1.0);
    let kind = if kind_draw < 0.15 {
        "pinv"
    } else if kind_draw < 0.3 && unicycle && r.arm().dof() >= rows.dim() {
        "decomposed"
    } else {
        "qp"
    };
    // Obstacles: along the EE path, around the platform, one overlapping the
    // robot at t = 0; some moving.
    let n_obstacles = (rng.uniform(0.0, 5.0) as usize).min(4);
    let mut obstacles = String::new();
    let base = kin.platform_pose().translation.vector;
    let mut described = Vec::new();
    for o in 0..n_obstacles {
        let place = rng.uniform(0.0, 1.0);
        let centre = if place < 0.2 {
            described.push("overlapping");
            base + nalgebra::Vector3::new(rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(0.0, 0.3))
        } else if place < 0.6 {
            let s = rng.uniform(0.2, 1.0).min(1.0 / reach.max(1.0) * 1.5);
            p0 + (target - p0) * s
                + nalgebra::Vector3::new(rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-0.2, 0.2))
        } else {
            let a = rng.uniform(-std::f64::consts::PI, std::f64::consts::PI);
            let d = rng.uniform(0.4, 1.2);
            base + nalgebra::Vector3::new(d * a.cos(), d * a.sin(), rng.uniform(0.0, 1.0))
        };
        let z = if planar { 0.0 } else { centre.z };
        let moving = rng.uniform(0.0, 1.0) < 0.3;
        let velocity = if moving {
            described.push("moving");
            let towards = (base - centre).normalize() * rng.uniform(0.05, 0.3);
            [towards.x, towards.y, if planar { 0.0 } else { towards.z }]
        } else {
            [0.0; 3]
        };
        let shape = *pick(&mut rng, &["ball", "cylinder", "cuboid"]);
        let size = rng.uniform(0.05, 0.25);
        let geometry = match shape {
            "ball" => format!("radius = {size:?}"),
            "cylinder" => format!("radius = {size:?}\nheight = {:?}", rng.uniform(0.2, 2.0)),
            _ => format!(
                "half_extents = {}",
                fmt_vec(&[size, rng.uniform(0.05, 0.25), rng.uniform(0.05, 0.5)])
            ),
        };
        obstacles.push_str(&format!(
            "\n[[obstacles]]\nname = \"o{o}\"\nshape = \"{shape}\"\n{geometry}\nxyz = {}\nvelocity = {}\n",
            fmt_vec(&[centre.x, centre.y, z]),
            fmt_vec(&velocity),
        ));
    }
    let task_kind = match rows {
        TaskRows::PlanarPosition => "planar_position",
        TaskRows::Position => "position",
        TaskRows::Pose => "pose",
        TaskRows::Planar => "planar",
    };
    let orientation = if rows == TaskRows::Pose {
        let (a, b, c) = ee.rotation.euler_angles();
        format!(
            "orientation = {{ kind = \"constant\", rpy = {} }}\n",
            fmt_vec(&[a, b, c])
        )
    } else {
        String::new()
    };
    let mut controller = format!("kind = \"{kind}\"\n");
    let mut summary = vec![kind.to_string()];
    match kind {
        "qp" => {
            let hard = rng.uniform(0.0, 1.0) < 0.4;
            controller.push_str(&format!("task = \"{}\"\n", if hard { "hard" } else { "soft" }));
            summary.push(if hard { "hard" } else { "soft" }.into());
            if rng.uniform(0.0, 1.0) < 0.4 {
                let a = rng.uniform(0.5, 5.0);
                controller.push_str(&format!("acceleration_max = {a:?}\n"));
                summary.push(format!("accel {a:.2}"));
            }
            let backend = if rng.uniform(0.0, 1.0) < 0.25 {
                "clarabel"
            } else {
                "active_set"
            };
            summary.push(backend.into());
            let joint = rng.uniform(0.0, 1.0) < 0.7;
            let influence = rng.uniform(0.15, 0.4);
            let stopping = rng.uniform(0.01, 0.05);
            let with_obstacles = n_obstacles > 0 && rng.uniform(0.0, 1.0) < 0.9;
            let d_i = rng.uniform(0.2, 0.4);
            let d_s = rng.uniform(0.02, 0.1);
            let capped = rng.uniform(0.0, 1.0) < 0.3;
            if joint {
                controller.push_str(&format!(
                    "[controller.joint_limits]\ninfluence = {influence:?}\nstopping = {stopping:?}\ngain = 1.0\n"
                ));
                summary.push("joint dampers".into());
            }
            if with_obstacles {
                controller.push_str(&format!(
                    "[controller.obstacle_dampers]\ninfluence = {d_i:?}\nstopping = {d_s:?}\ngain = 1.0\n"
                ));
                if capped {
                    controller.push_str("max_rows = 2\n");
                    summary.push("2 closest pairs".into());
                }
                summary.push("obstacle dampers".into());
            }
            controller.push_str(&format!("[controller.solver]\nbackend = \"{backend}\"\n"));
        }
        "decomposed" => {
            let arm = &q[ao..];
            controller.push_str(&format!(
                "platform_tracker = \"transverse\"\neps1 = 0.15\neps2 = 0.3\nheading = {{ kind = \"tangent\" }}\npreferred_arm = {}\n",
                fmt_vec(arm)
            ));
        }
        _ => {}
    }
    summary.push(integrator.into());
    summary.push(format!("{n_obstacles} obstacles"));
    summary.extend(described.iter().map(|s| s.to_string()));
    summary.push(if reachable { "reachable" } else { "unreachable" }.into());
    if outside {
        summary.push("start outside the joint limits".into());
    }
    let robot_line = toml::to_string(&toml::Table::from_iter([("robot".to_string(), robot.value.clone())]))
        .map_err(|e| Error::param("robot", e.to_string()))?;
    let scenario = format!(
        "name = \"stress-{seed}\"\ndescription = \"{}\"\n{robot_line}\n[initial]\nq = {}\n\n[task]\nkind = \"{task_kind}\"\ngain = {gain:?}\n\n[trajectory]\nkind = \"line\"\nstart = {}\nend = {}\nduration = {duration:?}\ntime_law = \"{time_law}\"\n{orientation}\n[controller]\n{controller}\n[simulation]\ndt = {dt:?}\nduration = {sim_duration:?}\nintegrator = \"{integrator}\"\n{obstacles}",
        summary.join(", "),
        fmt_vec(&q),
        fmt_vec(&[p0.x, p0.y, if planar { 0.0 } else { p0.z }]),
        fmt_vec(&[target.x, target.y, target.z]),
    );
    Ok(Case {
        seed,
        description: summary.join(", "),
        scenario,
    })
}

/// The platform's footprint in R' (its collision shape seen from above).
struct Footprint {
    /// Centre in R', m.
    centre: nalgebra::Vector2<f64>,
    /// Half extents along x', y' (the radius in both for a cylinder), m.
    half: nalgebra::Vector2<f64>,
    /// A disc (cylinder) rather than a rectangle.
    round: bool,
}

impl Footprint {
    fn of(r: &MobileManipulator) -> Self {
        use crate::model::PlatformShape;
        match r.collision().platform {
            Some(PlatformShape::Box { half_extents, center }) => Footprint {
                centre: center.xy(),
                half: half_extents.xy(),
                round: false,
            },
            Some(PlatformShape::Cylinder { radius, center, .. }) => Footprint {
                centre: center.xy(),
                half: nalgebra::Vector2::new(radius, radius),
                round: true,
            },
            // No platform body: the arm meets the obstacles; lay them out
            // as if around a disc of 0.3 m.
            None => Footprint {
                centre: nalgebra::Vector2::zeros(),
                half: nalgebra::Vector2::new(0.3, 0.3),
                round: true,
            },
        }
    }

    /// The footprint's extent along the world direction `n` (unit) at
    /// heading θ, from its centre, m.
    fn support(&self, theta: f64, n: nalgebra::Vector2<f64>) -> f64 {
        if self.round {
            return self.half.x;
        }
        let (s, c) = theta.sin_cos();
        self.half.x * (n.x * c + n.y * s).abs() + self.half.y * (-n.x * s + n.y * c).abs()
    }

    /// The footprint's centre in the world for the platform at (x, y, θ).
    fn world_centre(&self, x: f64, y: f64, theta: f64) -> nalgebra::Vector2<f64> {
        let (s, c) = theta.sin_cos();
        nalgebra::Vector2::new(
            x + c * self.centre.x - s * self.centre.y,
            y + s * self.centre.x + c * self.centre.y,
        )
    }
}

/// A cuboid standing on the floor (or centred on z = 0 for a planar
/// robot), turned by `yaw` about z.
struct Block {
    name: &'static str,
    half: [f64; 3],
    centre: nalgebra::Vector2<f64>,
    yaw: f64,
    velocity: nalgebra::Vector2<f64>,
}

impl Block {
    fn z(&self, planar: bool) -> f64 {
        if planar { 0.0 } else { self.half[2] }
    }

    fn toml(&self, planar: bool) -> String {
        format!(
            "\n[[obstacles]]\nname = \"{}\"\nshape = \"cuboid\"\nhalf_extents = {}\nxyz = {}\nrpy = {}\nvelocity = {}\n",
            self.name,
            fmt_vec(&self.half),
            fmt_vec(&[self.centre.x, self.centre.y, self.z(planar)]),
            fmt_vec(&[0.0, 0.0, self.yaw]),
            fmt_vec(&[self.velocity.x, self.velocity.y, 0.0]),
        )
    }

    fn obstacle(&self, planar: bool) -> crate::collision::Obstacle {
        let mut o = crate::collision::Obstacle::new(
            self.name,
            crate::collision::ObstacleShape::Cuboid {
                half_extents: self.half,
            },
            crate::math::transform_from_xyz_rpy([self.centre.x, self.centre.y, self.z(planar)], [0.0, 0.0, self.yaw]),
        );
        o.velocity = nalgebra::Vector3::new(self.velocity.x, self.velocity.y, 0.0);
        o
    }
}

/// The unit vector at angle `a` in the plane.
fn unit(a: f64) -> nalgebra::Vector2<f64> {
    nalgebra::Vector2::new(a.cos(), a.sin())
}

/// How far a face starts from the footprint, m: often within the influence
/// distance, sometimes already below d_s, sometimes beyond d_i.
fn draw_clearance(rng: &mut SplitRng, d_s: f64, d_i: f64, described: &mut Vec<String>) -> f64 {
    let u = rng.uniform(0.0, 1.0);
    if u < 0.15 {
        described.push("start below d_s".into());
        rng.uniform(0.5 * d_s, d_s)
    } else if u < 0.8 {
        rng.uniform(d_s, d_i)
    } else {
        described.push("start beyond d_i".into());
        rng.uniform(d_i, d_i + 0.3)
    }
}

/// Draws run `seed` of the box-face family on a robot (deterministic; module
/// docs, "Families"): the robot's platform, whatever its collision shape,
/// next to a table, a wall, a corner or a gap between two tables, with an EE
/// target beyond them and a task that turns the platform.
pub fn draw_box_face_case(robot: &StressRobot, seed: u64) -> Result<Case> {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};
    let r = &robot.robot;
    let mut rng = SplitRng::new(seed ^ 0xB0C5_FACE_5EED_0001);
    let planar = task_rows(r) == TaskRows::PlanarPosition;
    let mobile = r.platform().posture_dim() == 3;
    let foot = Footprint::of(r);
    let ao = r.arm_offset();
    let mut q = random_configuration(r, &mut rng);
    let (x0, y0) = if mobile { (q[0], q[1]) } else { (0.0, 0.0) };
    let d_i = rng.uniform(0.2, 0.4);
    let d_s = rng.uniform(0.02, 0.06);
    let xi = rng.uniform(0.5, 1.0);
    let mut described: Vec<String> = Vec::new();
    // The layout, around the face normal n (from the obstacle to the base).
    let layout = *pick(&mut rng, &["table", "wall", "corner", "gap"]);
    let phi = rng.uniform(-PI, PI);
    let n = unit(phi);
    let tangent = unit(phi + FRAC_PI_2);
    let mut blocks: Vec<Block> = Vec::new();
    let (theta, target_xy): (f64, nalgebra::Vector2<f64>);
    // The headings the platform tasks turn towards, relative to θ0.
    let turn = {
        let a = rng.uniform(PI / 6.0, PI);
        if rng.uniform(0.0, 1.0) < 0.5 { a } else { -a }
    };
    // Where a platform pose task with position rows drives O'.
    let pose_goal: nalgebra::Vector2<f64>;
    if layout == "gap" {
        // Two tables either side of a passage along p = n rotated, gap =
        // base width + 0.05–0.3 m; the base starts before the entrance.
        let p = n;
        let across = tangent;
        let narrow_x = foot.half.x <= foot.half.y;
        let aligned = phi + if narrow_x { FRAC_PI_2 } else { 0.0 };
        let width = 2.0 * foot.half.x.min(foot.half.y);
        let gap = width + rng.uniform(0.05, 0.3);
        let h = rng.uniform(0.0, 1.0);
        theta = if h < 0.6 {
            described.push("aligned with the gap".into());
            aligned + rng.uniform(-0.1, 0.1) + if rng.uniform(0.0, 1.0) < 0.2 { PI } else { 0.0 }
        } else if h < 0.8 {
            described.push("across the gap".into());
            aligned + FRAC_PI_2 + rng.uniform(-0.1, 0.1)
        } else {
            described.push("random heading".into());
            rng.uniform(-PI, PI)
        };
        let fc = foot.world_centre(x0, y0, theta);
        let clearance = draw_clearance(&mut rng, d_s, d_i, &mut described);
        let entrance = foot.support(theta, p) + clearance;
        let a = rng.uniform(0.3, 0.6);
        let height = rng.uniform(0.3, 0.6);
        let offset = rng.uniform(-0.05, 0.05);
        for (name, side) in [("table_a", 1.0), ("table_b", -1.0)] {
            let b = rng.uniform(0.3, 0.6);
            blocks.push(Block {
                name,
                half: [a, b, height],
                centre: fc + (entrance + a) * p + (side * (gap / 2.0 + b) + offset) * across,
                yaw: phi,
                velocity: nalgebra::Vector2::zeros(),
            });
        }
        let beyond = entrance + 2.0 * a;
        target_xy = fc + (beyond + rng.uniform(0.3, 1.0)) * p + rng.uniform(-0.2, 0.2) * across;
        let through =
            nalgebra::Vector2::new(x0, y0) + (beyond + foot.half.x.max(foot.half.y) + rng.uniform(0.1, 0.6)) * p;
        pose_goal = through;
        described.push(format!("gap {:.2} m over base width {width:.2} m", gap));
    } else {
        // A face with normal n in front of, beside or at an angle to the
        // base.
        let h = rng.uniform(0.0, 1.0);
        theta = if h < 0.35 {
            described.push("facing the face".into());
            phi + PI + rng.uniform(-0.15, 0.15)
        } else if h < 0.55 {
            described.push("side to the face".into());
            phi + if rng.uniform(0.0, 1.0) < 0.5 {
                FRAC_PI_2
            } else {
                -FRAC_PI_2
            } + rng.uniform(-0.15, 0.15)
        } else if h < 0.7 {
            described.push("corner to the face".into());
            phi + PI
                + if rng.uniform(0.0, 1.0) < 0.5 {
                    FRAC_PI_4
                } else {
                    -FRAC_PI_4
                }
        } else {
            described.push("random heading".into());
            rng.uniform(-PI, PI)
        };
        let fc = foot.world_centre(x0, y0, theta);
        let clearance = draw_clearance(&mut rng, d_s, d_i, &mut described);
        // The face line: points f with nᵀ(f − fc) = −(support + clearance).
        let face = fc - (foot.support(theta, n) + clearance) * n;
        let moving = rng.uniform(0.0, 1.0) < 0.1;
        let velocity = if moving {
            described.push("moving".into());
            // Towards the base.
            rng.uniform(0.02, 0.1) * n
        } else {
            nalgebra::Vector2::zeros()
        };
        match layout {
            "table" => {
                let half = [rng.uniform(0.3, 0.6), rng.uniform(0.3, 0.6), rng.uniform(0.3, 0.6)];
                let lateral = rng.uniform(-0.8, 0.8) * half[1];
                blocks.push(Block {
                    name: "table",
                    half,
                    centre: face - half[0] * n + lateral * tangent,
                    yaw: phi,
                    velocity,
                });
                target_xy = face - (2.0 * half[0] + rng.uniform(0.1, 0.8)) * n + rng.uniform(-0.5, 0.5) * tangent;
            }
            "wall" => {
                let half = [rng.uniform(0.04, 0.08), rng.uniform(1.2, 2.0), rng.uniform(0.4, 0.6)];
                blocks.push(Block {
                    name: "wall",
                    half,
                    centre: face - half[0] * n + rng.uniform(-0.5, 0.5) * tangent,
                    yaw: phi,
                    velocity,
                });
                target_xy = face - (2.0 * half[0] + rng.uniform(0.1, 0.8)) * n + rng.uniform(-0.5, 0.5) * tangent;
            }
            _ => {
                // A second wall at a right angle, on either side.
                let m = if rng.uniform(0.0, 1.0) < 0.5 { tangent } else { -tangent };
                let mut second = Vec::new();
                let clearance2 = draw_clearance(&mut rng, d_s, d_i, &mut second);
                described.extend(second.into_iter().map(|s| format!("second wall: {s}")));
                let corner = face - (foot.support(theta, m) + clearance2) * m;
                let (t1, t2) = (rng.uniform(0.04, 0.08), rng.uniform(0.04, 0.08));
                let (l1, l2) = (rng.uniform(1.2, 2.0), rng.uniform(1.2, 2.0));
                let height = rng.uniform(0.4, 0.6);
                // The base is on the +n side of wall a and the +m side of
                // wall b (local x along their normals, long along local y):
                // each runs from the corner (closed: they overlap there)
                // past the base.
                blocks.push(Block {
                    name: "wall_a",
                    half: [t1, l1, height],
                    centre: corner - t1 * n + (l1 - 2.0 * t2) * m,
                    yaw: phi,
                    velocity,
                });
                let phi_m = m.y.atan2(m.x);
                blocks.push(Block {
                    name: "wall_b",
                    half: [t2, l2, height],
                    centre: corner - t2 * m + (l2 - 2.0 * t1) * n,
                    yaw: phi_m,
                    velocity: nalgebra::Vector2::zeros(),
                });
                target_xy = corner - rng.uniform(0.1, 0.6) * n - rng.uniform(0.1, 0.6) * m;
            }
        }
        // A pose task with position rows drives the base into the face.
        pose_goal = nalgebra::Vector2::new(x0, y0) - (clearance + rng.uniform(0.0, 0.3)) * n;
    }
    if mobile {
        q[2] = crate::math::wrap_angle(theta);
    }
    described.insert(0, layout.to_string());
    // A start whose arm keeps d_s + 1 cm from every obstacle and from the
    // platform (the platform's own clearance is the one drawn): arm
    // postures are drawn again until one does (at most 30 times).
    let world_obstacles: Vec<_> = blocks.iter().map(|b| b.obstacle(planar)).collect();
    let mut world = CollisionWorld::new(r, world_obstacles)?;
    let mut kin = Kinematics::new(r);
    for _ in 0..30 {
        kin.update(&q)?;
        world.update(&kin)?;
        let bodies = world.bodies();
        let arm_clear = world.reports().iter().all(|rep| {
            let platform_vs_obstacle = bodies[rep.robot_body].body == crate::kinematics::Body::Platform
                && matches!(rep.target, crate::collision::PairTarget::Obstacle(_));
            platform_vs_obstacle || rep.distance >= d_s + 0.01
        });
        if arm_clear {
            break;
        }
        let other = random_configuration(r, &mut rng);
        q[ao..].copy_from_slice(&other[ao..]);
    }
    kin.update(&q)?;
    let p0 = kin.ee_pose().translation.vector;
    let target_z = if planar { 0.0 } else { rng.uniform(0.2, 1.3) };
    let target = nalgebra::Vector3::new(target_xy.x, target_xy.y, target_z);
    let task_kind = if planar { "planar_position" } else { "position" };
    let gain = rng.uniform(0.5, 3.0);
    let trajectory = if rng.uniform(0.0, 1.0) < 0.6 {
        described.push("point".into());
        format!(
            "kind = \"constant\"\npoint = {}\n",
            fmt_vec(&[target.x, target.y, target.z])
        )
    } else {
        described.push("line".into());
        let time_law = *pick(&mut rng, &["quintic", "linear"]);
        format!(
            "kind = \"line\"\nstart = {}\nend = {}\nduration = {:?}\ntime_law = \"{time_law}\"\n",
            fmt_vec(&[p0.x, p0.y, if planar { 0.0 } else { p0.z }]),
            fmt_vec(&[target.x, target.y, target.z]),
            rng.uniform(1.0, 3.0),
        )
    };
    let hard = rng.uniform(0.0, 1.0) < 0.1;
    // Clarabel every cycle costs several times the active set: 8 % of the
    // runs.
    let backend = if rng.uniform(0.0, 1.0) < 0.08 {
        "clarabel"
    } else {
        "active_set"
    };
    let mut summary = vec![
        "qp".to_string(),
        if hard { "hard" } else { "soft" }.to_string(),
        backend.to_string(),
        "box-face".to_string(),
    ];
    let mut controller = format!("kind = \"qp\"\ntask = \"{}\"\n", if hard { "hard" } else { "soft" });
    if rng.uniform(0.0, 1.0) < 0.8 {
        controller.push_str("[controller.joint_limits]\ninfluence = 0.2\nstopping = 0.02\ngain = 1.0\n");
        summary.push("joint dampers".into());
    }
    controller.push_str(&format!(
        "[controller.obstacle_dampers]\ninfluence = {d_i:?}\nstopping = {d_s:?}\ngain = {xi:?}\n"
    ));
    summary.push(format!("d_i {d_i:.3}, d_s {d_s:.3}, gain {xi:.2}"));
    controller.push_str(&format!("[controller.solver]\nbackend = \"{backend}\"\n"));
    // A task that turns the platform.
    let theta0 = q.get(2).copied().filter(|_| mobile).unwrap_or(0.0);
    let goal_heading = crate::math::wrap_angle(theta0 + turn);
    let weight = rng.uniform(100.0, 1000.0);
    if mobile {
        if rng.uniform(0.0, 1.0) < 0.5 {
            let rows = if rng.uniform(0.0, 1.0) < 0.7 { "pose" } else { "heading" };
            let preferred = if rng.uniform(0.0, 1.0) < 0.6 {
                q[ao..].to_vec()
            } else {
                random_configuration(r, &mut rng)[ao..].to_vec()
            };
            controller.push_str(&format!(
                "[[controller.tasks]]\nkind = \"planner\"\nheading = {{ kind = \"constant\", angle = {goal_heading:?} }}\npreferred_arm = {}\nrows = \"{rows}\"\ngain = {:?}\nweight = {weight:?}\n",
                fmt_vec(&preferred),
                rng.uniform(1.0, 3.0),
            ));
            summary.push(format!("planner ({rows}) turning {turn:.2} rad"));
        } else {
            let rows = if rng.uniform(0.0, 1.0) < 0.7 { "heading" } else { "pose" };
            controller.push_str(&format!(
                "[[controller.tasks]]\nkind = \"platform_pose\"\npose = {}\nrows = \"{rows}\"\ngain = {:?}\nweight = {weight:?}\n",
                fmt_vec(&[pose_goal.x, pose_goal.y, goal_heading]),
                rng.uniform(1.0, 6.0),
            ));
            summary.push(format!("platform_pose ({rows}) turning {turn:.2} rad"));
        }
    }
    if rng.uniform(0.0, 1.0) < 0.5 {
        let posture = random_configuration(r, &mut rng)[ao..].to_vec();
        controller.push_str(&format!(
            "[[controller.tasks]]\nkind = \"posture\"\ntarget = {}\ngain = 1.0\nweight = 1.0\n",
            fmt_vec(&posture)
        ));
        summary.push("posture".into());
    }
    // RK4 evaluates the law four times a step: 30 % of the runs.
    let integrator = if rng.uniform(0.0, 1.0) < 0.3 { "rk4" } else { "zoh" };
    let sim_duration = rng.uniform(4.0, 6.0);
    summary.push(integrator.into());
    summary.extend(described);
    let robot_line = toml::to_string(&toml::Table::from_iter([("robot".to_string(), robot.value.clone())]))
        .map_err(|e| Error::param("robot", e.to_string()))?;
    let obstacles: String = blocks.iter().map(|b| b.toml(planar)).collect();
    let description = summary.join(", ");
    let scenario = format!(
        "name = \"stress-box-face-{seed}\"\ndescription = \"{description}\"\n{robot_line}\n[initial]\nq = {}\n\n[task]\nkind = \"{task_kind}\"\ngain = {gain:?}\n\n[trajectory]\n{trajectory}\n[controller]\n{controller}\n[simulation]\ndt = 0.01\nduration = {sim_duration:?}\nintegrator = \"{integrator}\"\n{obstacles}",
        fmt_vec(&q),
    );
    Ok(Case {
        seed,
        description,
        scenario,
    })
}

/// A violation found in a run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Violation {
    /// The seed of the run (`tandem stress … --replay SEED`).
    pub seed: u64,
    /// Robot label.
    pub robot: String,
    /// Kind (see the module docs).
    pub kind: String,
    /// By how much (m/s, rad/s, m or relative, by kind).
    pub amount: f64,
    /// Time of the evaluation, s.
    pub t: f64,
    /// Status of the command.
    pub status: String,
    /// The run's description.
    pub description: String,
}

/// The outcome of one run.
#[derive(Debug, Clone, Default)]
pub struct RunResult {
    /// The law of the run (`pinv`, `qp`, `decomposed`; empty when unknown).
    pub law: String,
    /// Evaluations of the law (RK4 counts four per step).
    pub evaluations: usize,
    /// Logged cycles (steps).
    pub cycles: usize,
    /// Logged cycles per status.
    pub status_counts: BTreeMap<String, usize>,
    /// Violations found.
    pub violations: Vec<Violation>,
    /// The run stopped early (controller error or non-finite state).
    pub stopped: Option<String>,
    /// The scenario did not load or its controller did not build.
    pub build_error: Option<String>,
    /// The run panicked.
    pub panicked: Option<String>,
}

/// The independent checks of module docs, around a controller.
struct Checked<'a> {
    inner: &'a mut dyn Controller,
    qp: Option<QpSettings>,
    hard: bool,
    kin: Kinematics,
    world: Option<CollisionWorld>,
    task: crate::task::Task,
    /// The time of the target last asked of the run's target source (the
    /// time of the evaluation in progress), s.
    clock: &'a std::cell::Cell<f64>,
    /// The obstacles of the scenario with their pose at t = 0 and velocity,
    /// placed independently of the controller at each evaluation.
    obstacles: Vec<crate::collision::Obstacle>,
    e: Vec<f64>,
    b: Vec<f64>,
    jt: nalgebra::DMatrix<f64>,
    u_prev: Vec<f64>,
    wheel: Vec<f64>,
    step_certified: bool,
    /// Every pair within the influence distance had a row at the step's
    /// first evaluation (false when rows are capped and more pairs are near).
    step_covered: Option<bool>,
    /// A fallback of the step in progress said its command breaks an
    /// obstacle row.
    step_gave_up: bool,
    /// Per committed step: were all its evaluations `solved`, were all
    /// near pairs rows, and did a fallback of the step say it breaks an
    /// obstacle row?
    certified_steps: Vec<(bool, bool, bool)>,
    evaluations: usize,
    found: Vec<(String, f64, f64, String)>,
    last: Option<Command>,
}

impl Checked<'_> {
    fn report(&mut self, kind: &str, amount: f64, t: f64, status: &str) {
        self.found.push((kind.to_string(), amount, t, status.to_string()));
    }

    /// Broken rows of the command at (q, t), by kind, with the worst amount.
    fn check(&mut self, q: &[f64], target: &Target, t: f64, cmd: &Command) -> Result<Vec<(&'static str, f64)>> {
        let mut out: Vec<(&'static str, f64)> = Vec::new();
        let mut add = |kind: &'static str, v: f64| {
            if v > ROW_TOLERANCE || v.is_nan() {
                match out.iter_mut().find(|(k, _)| *k == kind) {
                    Some((_, w)) => *w = w.max(v),
                    None => out.push((kind, v)),
                }
            }
        };
        let Some(s) = self.qp.as_ref() else {
            return Ok(out);
        };
        let u = &cmd.u;
        let robot = self.kin.robot().clone();
        for (i, ui) in u.iter().enumerate() {
            add("velocity", ui - s.velocity.upper[i]);
            add("velocity", s.velocity.lower[i] - ui);
            if let Some(a) = &s.acceleration {
                add("acceleration", (ui - self.u_prev[i]).abs() - a.max[i] * a.period);
            }
        }
        let dm = robot.platform().mobility();
        let so = robot.steering_offset();
        let ds = robot.platform().steerability();
        if let Some(w) = s.wheel_speed {
            // Each wheel's rate is linear in η_p: normalise by its row norm.
            let beta = &q[so..so + ds];
            robot.platform().wheel_rates_into(beta, &u[..dm], &mut self.wheel);
            let rates = self.wheel.clone();
            for (k, rate) in rates.iter().enumerate() {
                let mut norm2 = 0.0;
                let mut unit = vec![0.0; dm];
                for c in 0..dm {
                    unit.iter_mut().for_each(|v| *v = 0.0);
                    unit[c] = 1.0;
                    robot.platform().wheel_rates_into(beta, &unit, &mut self.wheel);
                    norm2 += self.wheel[k] * self.wheel[k];
                }
                add("wheel_speed", (rate.abs() - w.max) / norm2.sqrt().max(1e-300));
            }
        }
        if let Some(j) = &s.joint_limits {
            let ao = robot.arm_offset();
            let n_eta = robot.n_eta();
            let mut limit = |k: usize, ui: f64, lo: f64, hi: f64| {
                let scale = j.gain / (j.influence - j.stopping);
                if lo.is_finite() && q[k] - lo < j.influence {
                    add("joint_limits", -ui - scale * (q[k] - lo - j.stopping));
                }
                if hi.is_finite() && hi - q[k] < j.influence {
                    add("joint_limits", ui - scale * (hi - q[k] - j.stopping));
                }
            };
            for a in 0..robot.arm().dof() {
                limit(ao + a, u[dm + a], j.min[a], j.max[a]);
            }
            let l = robot.platform().limits();
            for st in 0..ds {
                limit(so + st, u[n_eta + st], l.steering_min[st], l.steering_max[st]);
            }
        }
        self.kin.update(q)?;
        if let (Some(o), Some(world)) = (&s.obstacles, self.world.as_mut()) {
            for (k, obstacle) in self.obstacles.iter().enumerate() {
                if let Some(id) = world.id(k) {
                    world.set_pose(id, obstacle.pose_at(t))?;
                }
            }
            world.update(&self.kin)?;
            let mut near: Vec<&crate::collision::DistanceReport> = world
                .reports()
                .iter()
                .chain(world.features())
                .filter(|r| r.distance < o.influence)
                .collect();
            near.sort_by(|a, b| a.distance.total_cmp(&b.distance));
            // The QP's rows: the k nearest row candidates.
            let k = o.max_rows.unwrap_or(crate::control::DEFAULT_OBSTACLE_ROWS);
            let covered = near.len() <= k;
            self.step_covered.get_or_insert(covered);
            near.truncate(k);
            for rep in near {
                let norm = rep.row.iter().map(|v| v * v).sum::<f64>().sqrt();
                if norm == 0.0 {
                    continue;
                }
                let ddot: f64 = rep.row.iter().zip(u).map(|(a, b)| a * b).sum::<f64>() + rep.offset;
                let floor = -o.gain * (rep.distance - o.stopping) / (o.influence - o.stopping);
                add("obstacles", (floor - ddot) / norm);
            }
        }
        if self.hard {
            self.task.evaluate(&self.kin, target, &mut self.e, &mut self.b);
            self.kin.task_jacobian_into(self.task.rows(), &mut self.jt)?;
            let scale = 1.0 + self.b.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
            for i in 0..self.b.len() {
                let ju: f64 = (0..self.jt.ncols()).map(|c| self.jt[(i, c)] * u[c]).sum();
                add("task_equality", (ju - self.b[i]).abs() / scale);
            }
        }
        Ok(out)
    }
}

impl Controller for Checked<'_> {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn robot(&self) -> &MobileManipulator {
        self.inner.robot()
    }

    fn control(&mut self, q: &[f64], target: &Target) -> Result<&Command> {
        self.evaluations += 1;
        let t = self.clock.get();
        let cmd = self.inner.control(q, target)?.clone();
        let status = cmd.status.name();
        if cmd.u.iter().any(|v| !v.is_finite()) {
            self.report("non_finite_command", f64::INFINITY, t, status);
        }
        let broken = self.check(q, target, t, &cmd)?;
        match cmd.status {
            // `feasible_uncertified` and `distance_unproved` promise the
            // rows too (not optimality, not the distance after the step).
            ControlStatus::Solved | ControlStatus::Feasible | ControlStatus::DistanceUnproved { .. } => {
                for (kind, v) in broken {
                    self.report(kind, v, t, status);
                }
                if let Some(c) = cmd.diagnostics.certificate
                    && cmd.status == ControlStatus::Solved
                    && !c.certified()
                {
                    self.report("certificate", c.primal.max(c.stationarity), t, status);
                }
            }
            ControlStatus::FellBack { unmet, .. } => {
                for (kind, v) in broken {
                    if !claimed(&unmet, kind) {
                        self.report("fallback_unreported", v, t, &format!("{status} ({kind})"));
                    }
                }
            }
            _ => {}
        }
        if cmd.status != ControlStatus::Solved {
            self.step_certified = false;
        }
        if let ControlStatus::FellBack { unmet, .. } = &cmd.status
            && unmet.obstacles
        {
            self.step_gave_up = true;
        }
        Ok(self.last.insert(cmd))
    }

    fn step(&mut self, q: &[f64], target: &Target) -> Result<&Command> {
        let u = self.control(q, target)?.u.clone();
        self.commit(&u);
        Ok(self.last.as_ref().expect("control stored the command"))
    }

    fn world(&self) -> &CollisionWorld {
        self.inner.world()
    }

    fn world_mut(&mut self) -> &mut CollisionWorld {
        self.inner.world_mut()
    }

    fn commit(&mut self, u: &[f64]) {
        self.u_prev.copy_from_slice(u);
        self.certified_steps.push((
            self.step_certified,
            self.step_covered.take().unwrap_or(true),
            self.step_gave_up,
        ));
        self.step_certified = true;
        self.step_gave_up = false;
        self.inner.commit(u);
    }

    fn state(&self) -> &[f64] {
        self.inner.state()
    }

    fn set_state(&mut self, x: &[f64]) {
        self.inner.set_state(x);
    }
}

/// Whether a fallback status says that rows of this kind may not hold.
fn claimed(unmet: &RowKinds, kind: &str) -> bool {
    match kind {
        "velocity" => unmet.velocity,
        "acceleration" => unmet.acceleration,
        "wheel_speed" => unmet.wheel_speed,
        "joint_limits" => unmet.joint_limits,
        "obstacles" => unmet.obstacles,
        // The fallbacks give up the hard task.
        "task_equality" => true,
        _ => false,
    }
}

/// Runs one case and checks it.
pub fn run_case(robot: &StressRobot, case: &Case) -> RunResult {
    let mut result = RunResult::default();
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run_checked(robot, case, None)));
    match outcome {
        Ok(Ok(r)) => r,
        Ok(Err(e)) => {
            result.build_error = Some(e.to_string());
            result
        }
        Err(p) => {
            result.panicked = Some(
                p.downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_else(|| "panic".into()),
            );
            result
        }
    }
}

/// Loads a case's scenario (with the robot's directory for relative paths).
pub fn case_scenario(case: &Case) -> Result<Scenario> {
    let dir = std::env::current_dir().unwrap_or_else(|_| ".".into());
    Scenario::from_toml_str(
        &case.scenario,
        &dir,
        Path::new(&format!("<stress case {}>", case.seed)),
        "stress",
    )
}

fn run_checked(robot: &StressRobot, case: &Case, rows_out: Option<&mut Vec<LogRow>>) -> Result<RunResult> {
    let scenario = case_scenario(case)?;
    let mut controller = scenario.controller()?;
    let mut result = check_run(&scenario, controller.as_mut(), rows_out)?;
    result.law = case.description.split(',').next().unwrap_or_default().to_string();
    for v in &mut result.violations {
        v.seed = case.seed;
        v.robot = robot.label.clone();
        v.description = case.description.clone();
    }
    Ok(result)
}

/// Runs a scenario with a controller of its kind (e.g. the scenario's own,
/// or one of yours wrapping it) and checks every cycle as the module docs
/// say; the rows the controller claims are those of the scenario's
/// `[controller]` settings. Violations carry seed 0 and the scenario name.
pub fn check_run(
    scenario: &Scenario,
    controller: &mut dyn Controller,
    rows_out: Option<&mut Vec<LogRow>>,
) -> Result<RunResult> {
    let qp = (scenario.controller.kind() == ControllerKind::Qp)
        .then(|| scenario.qp_settings())
        .transpose()?;
    let hard = qp.as_ref().is_some_and(|s| !s.soft_task);
    let r = &scenario.robot;
    let world = if scenario.obstacles.is_empty() && r.collision().self_pairs.is_empty() {
        None
    } else {
        let mut w = CollisionWorld::new(r, scenario.obstacles.clone())?;
        if let Some(o) = qp.as_ref().and_then(|s| s.obstacles) {
            // The QP's row candidates: closest points and manifold points.
            w.set_feature_reach(o.influence)?;
        }
        Some(w)
    };
    let m = scenario.task.dim();
    let clock = std::cell::Cell::new(0.0);
    let mut checked = Checked {
        inner: controller,
        qp: qp.clone(),
        hard,
        kin: Kinematics::new(r),
        world,
        task: scenario.task.clone(),
        clock: &clock,
        obstacles: scenario.obstacles.clone(),
        e: vec![0.0; m],
        b: vec![0.0; m],
        jt: nalgebra::DMatrix::zeros(m, r.n_eta()),
        u_prev: vec![0.0; r.n_u()],
        wheel: vec![0.0; r.platform().wheels().len()],
        step_certified: true,
        step_covered: None,
        step_gave_up: false,
        certified_steps: Vec::new(),
        evaluations: 0,
        found: Vec::new(),
        last: None,
    };
    let mut monitor: Monitor = scenario.monitor()?;
    let reference = scenario.reference.clone();
    let mut targets = |t: f64| {
        clock.set(t);
        reference.sample(t)
    };
    let out = simulate(
        &mut checked,
        &mut targets,
        &mut monitor,
        &scenario.q0,
        &scenario.simulation,
        &mut |_| {},
    )?;
    let mut result = RunResult {
        evaluations: checked.evaluations,
        cycles: out.rows.len(),
        stopped: out.error.as_ref().map(|e| e.to_string()),
        ..Default::default()
    };
    for row in &out.rows {
        *result.status_counts.entry(row.status.to_string()).or_insert(0) += 1;
    }
    // After-step checks on the monitor's exact values. A run is
    // "protected" from a step at which the distance (joint margin) is at or
    // above d_s (0) on, for as long as every step is certified (and, with
    // capped rows, every near pair has a row); a protected run must never go
    // below d_s − 1e−3 (−1e−6), however slowly it creeps there. Once the
    // distance has reached d_s, no certified step may end below d_s − 1e−3
    // (`distance_after_reached`), whatever the steps between did — unless
    // one of them was a fallback that said it breaks an obstacle row: the
    // distance then has to reach d_s again.
    if let Some(s) = &qp {
        let (mut dist_protected, mut joint_protected) = (false, false);
        let mut reached = false;
        for (k, w) in out.rows.windows(2).enumerate() {
            let Some(&(certified, covered, gave_up)) = checked.certified_steps.get(k) else {
                continue;
            };
            if let (Some(o), Some(d0), Some(d1)) = (&s.obstacles, w[0].min_distance, w[1].min_distance) {
                reached = !gave_up && (reached || d0 >= o.stopping);
                dist_protected = certified && covered && (dist_protected || d0 >= o.stopping);
                if dist_protected && d1 < o.stopping - DISTANCE_TOLERANCE {
                    checked.report("distance_after_step", o.stopping - d1, w[1].t, w[0].status);
                    dist_protected = false;
                } else if reached && certified && d1 < o.stopping - DISTANCE_TOLERANCE {
                    checked.report("distance_after_reached", o.stopping - d1, w[1].t, w[0].status);
                }
            }
            if s.joint_limits.is_some()
                && let (Some(m0), Some(m1)) = (w[0].min_joint_margin, w[1].min_joint_margin)
            {
                joint_protected = certified && (joint_protected || m0 >= 0.0);
                if joint_protected && m1 < -1e-6 {
                    checked.report("joint_limits_after_step", -m1, w[1].t, w[0].status);
                    joint_protected = false;
                }
            }
        }
    }
    result.violations = checked
        .found
        .into_iter()
        .map(|(kind, amount, t, status)| Violation {
            seed: 0,
            robot: r.name().to_string(),
            kind,
            amount,
            t,
            status,
            description: scenario.name.clone(),
        })
        .collect();
    if let Some(rows) = rows_out {
        *rows = out.rows;
    }
    Ok(result)
}

/// Which situations a campaign draws (module docs, "Families").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Family {
    /// Random starts, targets, obstacles and laws ([`draw_case`]).
    #[default]
    Mixed,
    /// The platform against large cuboids — a table, a wall, a corner, two
    /// tables with a gap — under tasks that turn it
    /// ([`draw_box_face_case`]).
    BoxFace,
}

impl Family {
    /// The name of the family (`mixed`, `box-face`), as `--family` takes it.
    pub fn name(self) -> &'static str {
        match self {
            Family::Mixed => "mixed",
            Family::BoxFace => "box-face",
        }
    }

    /// Draws run `seed` of this family on a robot (deterministic).
    pub fn draw(self, robot: &StressRobot, seed: u64) -> Result<Case> {
        match self {
            Family::Mixed => draw_case(robot, seed),
            Family::BoxFace => draw_box_face_case(robot, seed),
        }
    }
}

/// How a campaign is run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CampaignOptions {
    /// Number of runs in the whole campaign (all shards).
    pub runs: usize,
    /// Campaign seed.
    pub seed: u64,
    /// `(k, n)`: run only the runs `i` with `i mod n = k` (0 ≤ k < n).
    pub shard: (usize, usize),
    /// Worker threads (0: all cores; at most the number of runs and 4 per
    /// core).
    pub jobs: usize,
    /// What the runs draw (default [`Family::Mixed`]).
    pub family: Family,
    /// Caps every run's simulated time, s (`None`: the drawn one). A capped
    /// run is the first part of the uncapped one: `--replay` of its seed
    /// shows the same steps, and more.
    pub max_duration: Option<f64>,
}

impl Default for CampaignOptions {
    fn default() -> Self {
        CampaignOptions {
            runs: 200,
            seed: 1,
            shard: (0, 1),
            jobs: 0,
            family: Family::Mixed,
            max_duration: None,
        }
    }
}

/// The case with its simulated time capped at `max` s (see
/// [`CampaignOptions::max_duration`]).
fn capped(mut case: Case, max: f64) -> Result<Case> {
    let head = "\n[simulation]\ndt = ";
    let at = case
        .scenario
        .find(head)
        .ok_or_else(|| Error::param("max_duration", "the case has no [simulation] table"))?;
    let rest = &case.scenario[at + head.len()..];
    let line = rest
        .find("\nduration = ")
        .map(|i| at + head.len() + i + 1)
        .ok_or_else(|| Error::param("max_duration", "the case's [simulation] has no duration"))?;
    let end = case.scenario[line..]
        .find('\n')
        .map_or(case.scenario.len(), |i| line + i);
    let drawn: f64 = case.scenario[line + "duration = ".len()..end]
        .trim()
        .parse()
        .map_err(|_| Error::param("max_duration", "the case's duration is not a number"))?;
    if drawn > max {
        case.scenario.replace_range(line..end, &format!("duration = {max:?}"));
    }
    Ok(case)
}

/// Violations kept per kind in a report (the worst ones).
pub const WORST_KEPT: usize = 5;

/// The result of a campaign (or of a shard, or merged shards).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct StressReport {
    /// Robots of the runs.
    pub robots: Vec<String>,
    /// Families of the runs ([`Family::name`]; empty in reports written
    /// before families existed, whose runs are `mixed`).
    #[serde(default)]
    pub families: Vec<String>,
    /// Campaign seed(s).
    pub seeds: Vec<u64>,
    /// Shards included, as `k/n`.
    pub shards: Vec<String>,
    /// Runs.
    pub runs: usize,
    /// Logged cycles (steps).
    pub cycles: usize,
    /// Evaluations of the law (RK4 counts four per step).
    pub evaluations: usize,
    /// Logged cycles per status.
    pub status_counts: BTreeMap<String, usize>,
    /// Per status, the smallest seed of a run that logged it (to replay).
    pub status_seeds: BTreeMap<String, u64>,
    /// Violations by kind (each counted once per evaluation or step).
    pub violations: BTreeMap<String, usize>,
    /// The worst violations of each kind, with the seed that reproduces them.
    pub worst: Vec<Violation>,
    /// Runs that panicked, with the seed and message.
    pub panics: Vec<(u64, String)>,
    /// Runs whose scenario did not load or whose controller did not build.
    pub build_errors: Vec<(u64, String)>,
    /// Runs that stopped early (a controller error, a non-finite state, a
    /// diverging run: see the simulator's failure rules).
    pub stopped: Vec<(u64, String)>,
    /// Runs per law.
    pub runs_by_law: BTreeMap<String, usize>,
    /// Cycles per law.
    pub cycles_by_law: BTreeMap<String, usize>,
    /// Runs that stopped early, per law.
    pub stopped_by_law: BTreeMap<String, usize>,
}

impl StressReport {
    /// Adds one run.
    pub fn add(&mut self, seed: u64, r: RunResult) {
        self.runs += 1;
        if !r.law.is_empty() {
            *self.runs_by_law.entry(r.law.clone()).or_insert(0) += 1;
            *self.cycles_by_law.entry(r.law.clone()).or_insert(0) += r.cycles;
            if r.stopped.is_some() {
                *self.stopped_by_law.entry(r.law.clone()).or_insert(0) += 1;
            }
        }
        self.cycles += r.cycles;
        self.evaluations += r.evaluations;
        for (k, v) in r.status_counts {
            let s = self.status_seeds.entry(k.clone()).or_insert(seed);
            *s = (*s).min(seed);
            *self.status_counts.entry(k).or_insert(0) += v;
        }
        for v in r.violations {
            *self.violations.entry(v.kind.clone()).or_insert(0) += 1;
            self.worst.push(v);
        }
        self.prune();
        if let Some(p) = r.panicked {
            self.panics.push((seed, p));
        }
        if let Some(e) = r.build_error {
            self.build_errors.push((seed, e));
        }
        if let Some(e) = r.stopped {
            self.stopped.push((seed, e));
        }
    }

    fn prune(&mut self) {
        self.worst.sort_by(|a, b| {
            a.kind
                .cmp(&b.kind)
                .then(b.amount.total_cmp(&a.amount))
                .then(a.seed.cmp(&b.seed))
        });
        let mut kept: Vec<Violation> = Vec::new();
        for v in self.worst.drain(..) {
            if kept.iter().filter(|k| k.kind == v.kind).count() < WORST_KEPT {
                kept.push(v);
            }
        }
        self.worst = kept;
    }

    /// Combines shard reports (of the same or of different campaigns). The
    /// same shard of the same campaign (robot, family, seed, `k/n`) twice is an
    /// error: its runs would count twice.
    pub fn merge(reports: impl IntoIterator<Item = StressReport>) -> Result<StressReport> {
        let mut out = StressReport::default();
        /// Robots, families, seeds and `k/n` of a shard.
        type Shard = (Vec<String>, Vec<String>, Vec<u64>, String);
        let mut seen: Vec<Shard> = Vec::new();
        for r in reports {
            let families = if r.families.is_empty() {
                vec![Family::Mixed.name().to_string()]
            } else {
                r.families.clone()
            };
            for shard in &r.shards {
                let key = (r.robots.clone(), families.clone(), r.seeds.clone(), shard.clone());
                if seen.contains(&key) {
                    return Err(Error::param(
                        "--merge",
                        format!(
                            "shard {shard} of the campaign with seed {:?} on {} is given twice",
                            r.seeds,
                            r.robots.join(", ")
                        ),
                    ));
                }
                seen.push(key);
            }
            for x in r.robots {
                if !out.robots.contains(&x) {
                    out.robots.push(x);
                }
            }
            for x in families {
                if !out.families.contains(&x) {
                    out.families.push(x);
                }
            }
            for s in r.seeds {
                if !out.seeds.contains(&s) {
                    out.seeds.push(s);
                }
            }
            out.shards.extend(r.shards);
            out.runs += r.runs;
            out.cycles += r.cycles;
            out.evaluations += r.evaluations;
            for (k, v) in r.status_counts {
                *out.status_counts.entry(k).or_insert(0) += v;
            }
            for (k, seed) in r.status_seeds {
                let s = out.status_seeds.entry(k).or_insert(seed);
                *s = (*s).min(seed);
            }
            for (k, v) in r.violations {
                *out.violations.entry(k).or_insert(0) += v;
            }
            out.worst.extend(r.worst);
            for (k, v) in r.runs_by_law {
                *out.runs_by_law.entry(k).or_insert(0) += v;
            }
            for (k, v) in r.cycles_by_law {
                *out.cycles_by_law.entry(k).or_insert(0) += v;
            }
            for (k, v) in r.stopped_by_law {
                *out.stopped_by_law.entry(k).or_insert(0) += v;
            }
            out.panics.extend(r.panics);
            out.build_errors.extend(r.build_errors);
            out.stopped.extend(r.stopped);
        }
        out.prune();
        Ok(out)
    }

    /// No violation, panic, build error or non-finite command.
    pub fn clean(&self) -> bool {
        self.violations.values().all(|v| *v == 0) && self.panics.is_empty() && self.build_errors.is_empty()
    }

    /// A plain-text table of the report.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let families = if self.families.is_empty() {
            Family::Mixed.name().to_string()
        } else {
            self.families.join(", ")
        };
        s.push_str(&format!(
            "robots {}, family {families}, {} runs, {} cycles ({} evaluations), shards {}\n",
            self.robots.join(", "),
            self.runs,
            self.cycles,
            self.evaluations,
            self.shards.join(" ")
        ));
        s.push_str("\nstatus                            cycles   e.g. seed\n");
        for (k, v) in &self.status_counts {
            let seed = self.status_seeds.get(k).map_or(String::new(), |s| s.to_string());
            s.push_str(&format!("  {k:<32}{v:>8}   {seed}\n"));
        }
        s.push_str("\nviolations by kind                count\n");
        if self.violations.is_empty() {
            s.push_str("  none\n");
        }
        for (k, v) in &self.violations {
            s.push_str(&format!("  {k:<32}{v:>8}\n"));
        }
        if !self.worst.is_empty() {
            let family = match self.families.as_slice() {
                [f] if f != Family::Mixed.name() => format!("--family {f} "),
                _ => String::new(),
            };
            s.push_str(&format!("\nworst cases (replay with {family}--replay SEED)\n"));
            for v in &self.worst {
                s.push_str(&format!(
                    "  {:<24} {:>10.3e}  seed {:<20} t = {:.2} s  {}  [{}: {}]\n",
                    v.kind, v.amount, v.seed, v.t, v.status, v.robot, v.description
                ));
            }
        }
        s.push_str("\nlaw                              runs   cycles   early stops\n");
        for (law, runs) in &self.runs_by_law {
            s.push_str(&format!(
                "  {law:<30}{runs:>6} {:>8} {:>13}\n",
                self.cycles_by_law.get(law).copied().unwrap_or(0),
                self.stopped_by_law.get(law).copied().unwrap_or(0)
            ));
        }
        s.push_str(&format!(
            "\npanics {}, build errors {}, early stops {}\n",
            self.panics.len(),
            self.build_errors.len(),
            self.stopped.len()
        ));
        for (seed, p) in self.panics.iter().chain(&self.build_errors).take(10) {
            s.push_str(&format!("  seed {seed}: {p}\n"));
        }
        s
    }
}

/// Runs a campaign (or one shard of it) on a robot.
pub fn run_campaign(robot: &StressRobot, opts: &CampaignOptions) -> Result<StressReport> {
    let (k, n) = opts.shard;
    if n == 0 || k >= n {
        return Err(Error::param("--shard", format!("need K/N with 0 ≤ K < N, got {k}/{n}")));
    }
    if let Some(max) = opts.max_duration
        && !(max.is_finite() && max > 0.0)
    {
        return Err(Error::param(
            "max_duration",
            format!("must be positive and finite, got {max}"),
        ));
    }
    let indices: Vec<usize> = (0..opts.runs).filter(|i| i % n == k).collect();
    let work = || -> Vec<(u64, RunResult)> {
        indices
            .par_iter()
            .map(|&i| {
                let seed = run_seed(opts.seed, i);
                let drawn = opts.family.draw(robot, seed);
                let drawn = match opts.max_duration {
                    Some(max) => drawn.and_then(|c| capped(c, max)),
                    None => drawn,
                };
                let result = match drawn {
                    Ok(case) => run_case(robot, &case),
                    Err(e) => RunResult {
                        build_error: Some(e.to_string()),
                        ..Default::default()
                    },
                };
                (seed, result)
            })
            .collect()
    };
    // More threads than runs, or than a few per core, only cost memory.
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let jobs = opts.jobs.min(indices.len().max(1)).min(4 * cores);
    let results = if opts.jobs == 0 {
        work()
    } else {
        rayon::ThreadPoolBuilder::new()
            .num_threads(jobs)
            .build()
            .map_err(|e| Error::param("--jobs", e.to_string()))?
            .install(work)
    };
    let mut report = StressReport {
        robots: vec![robot.label.clone()],
        families: vec![opts.family.name().to_string()],
        seeds: vec![opts.seed],
        shards: vec![format!("{k}/{n}")],
        ..Default::default()
    };
    for (seed, r) in results {
        report.add(seed, r);
    }
    Ok(report)
}

/// Runs one case of the [`Family::Mixed`] family again and returns its
/// scenario and logged rows (for `--replay`, which writes them as a run
/// folder).
pub fn replay(robot: &StressRobot, seed: u64) -> Result<(Case, Scenario, RunResult, Vec<LogRow>)> {
    replay_family(robot, Family::Mixed, seed)
}

/// Runs one case of a family again and returns its scenario and logged
/// rows (`tandem stress --family … --replay SEED`).
pub fn replay_family(
    robot: &StressRobot,
    family: Family,
    seed: u64,
) -> Result<(Case, Scenario, RunResult, Vec<LogRow>)> {
    let case = family.draw(robot, seed)?;
    let scenario = case_scenario(&case)?;
    let mut rows = Vec::new();
    let result = run_checked(robot, &case, Some(&mut rows))?;
    Ok((case, scenario, result, rows))
}
