//! Shared set-up of the control-cycle benchmarks (`benches/control_cycle.rs`
//! and `tandem bench`): one robot, a seeded field of spherical obstacles, the
//! pseudo-inverse and QP controllers on the same task, and seeded states.
//!
//! The task is the EE pose (6 rows) when the robot has Δm ≥ 6 and a spatial
//! arm, the position when Δm < 6, and the planar position for a planar robot
//! (whose vz row is identically zero). The QP is the soft variant with the
//! robot's velocity bounds, joint-limit dampers (ρ_i = 0.2, ρ_s = 0.02) and
//! obstacle dampers (d_i = 0.3 m, d_s = 0.05 m, the 8 closest pairs).
//!
//! The state sets ([`StateSet`]):
//! * **tracking** — what a control loop sees: a collision-free nominal
//!   configuration whose EE pose is the reference, obstacles placed 0.08 to
//!   0.5 m from the robot (so that some dampers are active), and states
//!   perturbed from the nominal (±0.05 m, ±0.1 rad) that keep every robot
//!   body at least 0.06 m from every obstacle. Task errors are centimetres.
//! * **saturated** — a stress test: unrelated random configurations and a
//!   reference pose from yet another one (task errors of metres, so the
//!   velocity bounds bind in almost every state), obstacles on a ring of
//!   0.8–2 m around the origin, penetration allowed.
//! * **box_face** — as loop, but against two cuboid tables (0.8 × 1.0 m)
//!   placed by the platform at the nominal configuration, one 0.17 m ahead
//!   of it and turned by 0.2 rad, one 0.1 m beside it, and a reference that
//!   moves the EE 1.5 m towards the nearer and back: a box platform face to
//!   face with a table, the manifold rows and the next-step check at work
//!   (16 obstacle rows).
//! * **loop** — consecutive states of a closed-loop run, replayed in order
//!   with their times: the tracking set's nominal configuration and
//!   obstacles, and a reference that moves the EE 0.5 m towards the obstacle
//!   nearest to it and back (quintic time law, constant orientation) over
//!   the `n_states` steps of dt = [`LOOP_PERIOD`]. The states are those of
//!   the benchmark's own QP controller driving the robot (exact integration
//!   of its commands), so dampers and bounds bind where the EE nears the
//!   obstacle, and consecutive cycles see nearby states, as in a control
//!   loop.
//!
//! # Many obstacles
//!
//! A world of N obstacles is what a robot meets in a large room, not N
//! obstacles piled onto it: the first [`NEAR_OBSTACLES`] are placed as above
//! (0.08–0.5 m from the robot for tracking and loop), the others are spread
//! at a constant density of [`FAR_DENSITY`] per m² over a square centred on
//! the platform whose area grows with N, each at least
//! [`crate::control::EXACT_DISTANCE_REACH`] (the controllers' cutoff) from
//! the robot at the nominal configuration. So N grows and the set of
//! obstacles near the robot does not: the cycle cost against N measures the
//! broad phase. The saturated ring keeps its density instead: its outer
//! radius grows as √N (2 m for 10 obstacles). For N ≤ 10 the worlds are
//! those of the earlier benchmarks, seed for seed.
//!
//! [`CycleBench::move_obstacles`] moves every obstacle of every controller's
//! world (pose and velocity) on a circle of [`MOTION_RADIUS`], one turn per
//! second of [`LOOP_PERIOD`] cycles: the benchmark of a world updated every
//! cycle.

use nalgebra::Vector3;

use crate::collision::{CollisionWorld, Obstacle, ObstacleShape, PairTarget};
use crate::control::{ObstacleDamper, PinvController, PinvSettings, QpController, QpSettings};
use crate::error::{Error, Result};
use crate::kinematics::{Kinematics, TaskRows};
use crate::model::{JointKind, MobileManipulator};
use crate::target::Target;
use crate::task::Task;
use crate::trajectory::{OrientationPath, PositionPath, Reference};

/// Deterministic xorshift64* generator.
#[derive(Debug, Clone)]
pub struct SplitRng(u64);

impl SplitRng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Self {
        SplitRng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        let r = (x.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * r
    }
}

/// A random configuration inside the joint limits (posture within 1 m).
pub fn random_configuration(robot: &MobileManipulator, rng: &mut SplitRng) -> Vec<f64> {
    let mut q = vec![];
    if robot.platform().posture_dim() == 3 {
        q.extend([rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-3.0, 3.0)]);
    }
    for _ in 0..robot.platform().steerability() {
        q.push(rng.uniform(-0.5, 0.5));
    }
    for j in robot.arm().joints() {
        let (lo, hi) = match (j.limits.min.is_finite() && j.limits.max.is_finite(), j.kind) {
            (true, _) => (j.limits.min, j.limits.max),
            (false, JointKind::Revolute) => (-3.0, 3.0),
            (false, JointKind::Prismatic) => (-0.3, 0.3),
        };
        let margin = 0.25 * (hi - lo) / 2.0;
        q.push(rng.uniform(lo + margin, hi - margin));
    }
    q
}

/// The task rows used for a robot (see the module docs).
pub fn task_rows(robot: &MobileManipulator) -> TaskRows {
    let mut kin = Kinematics::new(robot);
    let q = random_configuration(robot, &mut SplitRng::new(7));
    if kin.update(&q).is_err() || kin.jacobian().row(2).iter().all(|v| v.abs() < 1e-12) {
        return TaskRows::PlanarPosition;
    }
    if robot.n_eta() >= 6 {
        TaskRows::Pose
    } else {
        TaskRows::Position
    }
}

/// Which states a benchmark evaluates (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StateSet {
    /// Small task errors near obstacles, collision-free.
    #[default]
    Tracking,
    /// Large task errors, unrelated configurations.
    Saturated,
    /// Consecutive states of a closed-loop run towards an obstacle.
    Loop,
    /// As [`StateSet::Loop`], against two cuboid tables by the platform.
    BoxFace,
}

/// Control period of the `loop` state set, s.
pub const LOOP_PERIOD: f64 = 0.01;

impl StateSet {
    /// `"tracking"`, `"saturated"` or `"loop"`.
    pub fn name(self) -> &'static str {
        match self {
            StateSet::Tracking => "tracking",
            StateSet::Saturated => "saturated",
            StateSet::Loop => "loop",
            StateSet::BoxFace => "box_face",
        }
    }

    /// The states are consecutive states of a closed-loop run.
    pub fn is_loop(self) -> bool {
        matches!(self, StateSet::Loop | StateSet::BoxFace)
    }
}

/// Obstacles placed near the robot; the others are spread (see the module docs).
pub const NEAR_OBSTACLES: usize = 10;

/// Density of the spread obstacles, per m² of floor.
pub const FAR_DENSITY: f64 = 1.0;

/// Radius of the circle [`CycleBench::move_obstacles`] moves obstacles on, m.
pub const MOTION_RADIUS: f64 = 0.02;

/// Everything one benchmark needs.
#[derive(Debug)]
pub struct CycleBench {
    /// Pseudo-inverse controller.
    pub pinv: PinvController,
    /// QP controller.
    pub qp: QpController,
    /// The same QP with the unconstrained check off: Clarabel every cycle.
    pub qp_every_cycle: QpController,
    /// Seeded states at which all are evaluated.
    pub states: Vec<Vec<f64>>,
    /// The time of each state, s (0 except for the `loop` set).
    pub times: Vec<f64>,
    /// The target of each state (the reference at its time).
    pub targets: Vec<Target>,
    /// The obstacles' poses as placed (the centres of their motion).
    pub obstacle_poses: Vec<crate::Transform>,
}

impl CycleBench {
    /// Moves every obstacle of the three controllers' worlds to its place at
    /// cycle k: its placed pose translated on a horizontal circle of radius
    /// [`MOTION_RADIUS`] (one turn per 100 cycles of [`LOOP_PERIOD`]), with
    /// the matching velocity. What a perception stack does every cycle for
    /// a moving crowd: one `set_pose` and one `set_velocity` per handle.
    pub fn move_obstacles(&mut self, k: usize) -> Result<()> {
        let (offset, velocity) = motion(k);
        for world in [
            crate::control::Controller::world_mut(&mut self.pinv),
            crate::control::Controller::world_mut(&mut self.qp),
            crate::control::Controller::world_mut(&mut self.qp_every_cycle),
        ] {
            move_world(world, &self.obstacle_poses, offset, velocity)?;
        }
        Ok(())
    }
}

/// The displacement from its placed pose and the velocity of every
/// obstacle at cycle k of [`CycleBench::move_obstacles`].
pub fn motion(k: usize) -> (Vector3<f64>, Vector3<f64>) {
    let w = std::f64::consts::TAU;
    let t = k as f64 * LOOP_PERIOD;
    let (c, s) = ((w * t).cos(), (w * t).sin());
    (
        Vector3::new(MOTION_RADIUS * (c - 1.0), MOTION_RADIUS * s, 0.0),
        Vector3::new(-MOTION_RADIUS * w * s, MOTION_RADIUS * w * c, 0.0),
    )
}

/// Sets every obstacle of a world (in order) to its placed pose translated
/// by `offset`, with `velocity`.
pub fn move_world(
    world: &mut CollisionWorld,
    placed: &[crate::Transform],
    offset: Vector3<f64>,
    velocity: Vector3<f64>,
) -> Result<()> {
    for (i, p) in placed.iter().enumerate() {
        let Some(id) = world.id(i) else { break };
        let mut pose = *p;
        pose.translation.vector += offset;
        world.set_pose(id, pose)?;
        world.set_velocity(id, velocity)?;
    }
    Ok(())
}

/// Smallest robot–obstacle distance (self-collision pairs left out), exact
/// up to the world's cutoff, infinite beyond.
fn obstacle_clearance(world: &mut CollisionWorld, kin: &mut Kinematics, q: &[f64]) -> Result<f64> {
    kin.update(q)?;
    world.update(kin)?;
    Ok(world
        .reports()
        .iter()
        .filter(|r| matches!(r.target, PairTarget::Obstacle(_)))
        .map(|r| r.distance)
        .fold(f64::INFINITY, f64::min))
}

/// Sphere `i` at `p` with a random radius in [0.05, 0.15) m.
fn sphere(rng: &mut SplitRng, i: usize, p: [f64; 3]) -> Obstacle {
    Obstacle::new(
        format!("sphere{i}"),
        ObstacleShape::Ball {
            radius: rng.uniform(0.05, 0.15),
        },
        crate::math::transform_from_xyz_rpy(p, [0.0; 3]),
    )
}

/// `q` moved by up to ±0.05 m (platform x, y) / ±0.1 (other coordinates,
/// rad or m) and clamped to the joint and steering limits.
fn perturbed(robot: &MobileManipulator, q: &[f64], rng: &mut SplitRng) -> Vec<f64> {
    let mut out = q.to_vec();
    let pd = robot.platform().posture_dim();
    for (i, v) in out.iter_mut().enumerate() {
        let step = if pd == 3 && i < 2 { 0.05 } else { 0.1 };
        *v += rng.uniform(-step, step);
    }
    let (so, l) = (robot.steering_offset(), robot.platform().limits());
    for (s, (lo, hi)) in l.steering_min.iter().zip(&l.steering_max).enumerate() {
        out[so + s] = out[so + s].clamp(*lo, *hi);
    }
    let ao = robot.arm_offset();
    for (j, joint) in robot.arm().joints().iter().enumerate() {
        out[ao + j] = out[ao + j].clamp(joint.limits.min, joint.limits.max);
    }
    out
}

/// Builds the controllers with `n_obstacles` seeded spheres and `n_states`
/// seeded states of the given set.
pub fn cycle_bench(
    robot: &MobileManipulator,
    n_obstacles: usize,
    n_states: usize,
    seed: u64,
    set: StateSet,
) -> Result<CycleBench> {
    let mut rng = SplitRng::new(seed);
    let rows = task_rows(robot);
    let planar = rows == TaskRows::PlanarPosition;
    let mut kin = Kinematics::new(robot);
    let (nominal, obstacles, states) = match set {
        StateSet::Saturated => {
            let nominal = random_configuration(robot, &mut rng);
            // On a ring from 0.8 m around the origin, 2 m wide for 10
            // obstacles and growing at constant density.
            let outer = (0.8f64.powi(2) + (n_obstacles.max(NEAR_OBSTACLES) as f64 / 10.0) * (4.0 - 0.64)).sqrt();
            let obstacles: Vec<Obstacle> = (0..n_obstacles)
                .map(|i| {
                    let (r, a) = (rng.uniform(0.8, outer), rng.uniform(-3.1, 3.1));
                    let z = if planar { 0.0 } else { rng.uniform(0.2, 1.4) };
                    sphere(&mut rng, i, [r * a.cos(), r * a.sin(), z])
                })
                .collect();
            let states = (0..n_states).map(|_| random_configuration(robot, &mut rng)).collect();
            (nominal, obstacles, states)
        }
        StateSet::BoxFace => {
            // Two tables by the platform at the nominal configuration: one
            // 0.17 m ahead of it, face to face but turned by 0.2 rad (its
            // near corner about 0.07 m from the platform), one 0.1 m beside
            // it.
            let nominal = random_configuration(robot, &mut rng);
            kin.update(&nominal)?;
            let p = *kin.platform_pose();
            let (hx, hy) = match robot.collision().platform {
                Some(crate::model::PlatformShape::Box { half_extents, .. }) => (half_extents.x, half_extents.y),
                Some(crate::model::PlatformShape::Cylinder { radius, .. }) => (radius, radius),
                None => (0.3, 0.3),
            };
            let yaw = p.rotation.euler_angles().2;
            let table = |name: &str, along: f64, across: f64, turn: f64| {
                let c = p.translation.vector + p.rotation * Vector3::new(along, across, 0.0);
                Obstacle::new(
                    name,
                    ObstacleShape::Cuboid {
                        half_extents: [0.4, 0.5, 0.36],
                    },
                    crate::math::transform_from_xyz_rpy([c.x, c.y, 0.36], [0.0, 0.0, yaw + turn]),
                )
            };
            let obstacles = vec![
                table("table_ahead", hx + 0.17 + 0.4, 0.0, 0.2),
                table("table_beside", 0.0, hy + 0.1 + 0.5, 0.0),
            ];
            (nominal, obstacles, Vec::new())
        }
        StateSet::Tracking | StateSet::Loop => {
            // Obstacles are placed relative to the nominal configuration;
            // only robot–obstacle pairs are checked (self-collision pairs
            // are what they are at the nominal).
            let nominal = random_configuration(robot, &mut rng);
            kin.update(&nominal)?;
            let base = kin
                .body_frame(crate::kinematics::Body::Platform)
                .map_or(Vector3::zeros(), |f| f.translation.vector);
            let reach = crate::control::EXACT_DISTANCE_REACH;
            let mut obstacles = Vec::with_capacity(n_obstacles);
            let mut attempts = 0;
            let near = n_obstacles.min(NEAR_OBSTACLES);
            while obstacles.len() < near {
                attempts += 1;
                if attempts > 10_000 {
                    return Err(Error::param(
                        "benchmark",
                        "could not place the obstacles 0.08–0.5 m from the robot",
                    ));
                }
                // In the box ±1.2 m around the platform, 0.1–1.4 m high.
                let z = if planar { 0.0 } else { rng.uniform(0.1, 1.4) };
                let p = [base.x + rng.uniform(-1.2, 1.2), base.y + rng.uniform(-1.2, 1.2), z];
                let o = sphere(&mut rng, obstacles.len(), p);
                let mut world = CollisionWorld::new(robot, vec![o.clone()])?;
                world.set_cutoff(reach)?;
                let d = obstacle_clearance(&mut world, &mut kin, &nominal)?;
                if (0.08..=0.5).contains(&d) {
                    obstacles.push(o);
                }
            }
            // The others: spread over a square of area (N − 10)/density,
            // none within the cutoff of the robot at the nominal.
            let side = ((n_obstacles - near) as f64 / FAR_DENSITY).sqrt();
            let mut attempts = 0;
            while obstacles.len() < n_obstacles {
                attempts += 1;
                if attempts > 10 * n_obstacles + 10_000 {
                    return Err(Error::param("benchmark", "could not spread the obstacles"));
                }
                let z = if planar { 0.0 } else { rng.uniform(0.1, 1.4) };
                let p = [
                    base.x + side * rng.uniform(-0.5, 0.5),
                    base.y + side * rng.uniform(-0.5, 0.5),
                    z,
                ];
                let o = sphere(&mut rng, obstacles.len(), p);
                let mut world = CollisionWorld::new(robot, vec![o.clone()])?;
                world.set_cutoff(reach)?;
                if obstacle_clearance(&mut world, &mut kin, &nominal)? > reach {
                    obstacles.push(o);
                }
            }
            let mut world = CollisionWorld::new(robot, obstacles.clone())?;
            world.set_cutoff(reach)?;
            let mut states = Vec::with_capacity(n_states);
            let mut attempts = 0;
            // The loop set's states come from the closed-loop run below.
            while set == StateSet::Tracking && states.len() < n_states {
                attempts += 1;
                if attempts > 1000 * n_states.max(1) {
                    return Err(Error::param("benchmark", "could not sample collision-free states"));
                }
                let q = perturbed(robot, &nominal, &mut rng);
                if obstacle_clearance(&mut world, &mut kin, &q)? >= 0.06 {
                    states.push(q);
                }
            }
            (nominal, obstacles, states)
        }
    };
    kin.update(&nominal)?;
    let ee = *kin.ee_pose();
    let start = ee.translation.vector;
    let position = match set {
        StateSet::Loop | StateSet::BoxFace => {
            // Towards the obstacle nearest to the EE among the near ones (in
            // the plane for a planar robot), 0.5 m, and back.
            let mut dir = obstacles
                .iter()
                .take(NEAR_OBSTACLES)
                .map(|o| o.pose.translation.vector - start)
                .min_by(|a, b| a.norm().total_cmp(&b.norm()))
                .unwrap_or_else(|| Vector3::new(1.0, 0.0, 0.0));
            if planar {
                dir.z = 0.0;
            }
            let dir = dir.try_normalize(1e-9).unwrap_or_else(|| Vector3::new(1.0, 0.0, 0.0));
            let half = 0.5 * n_states.max(2) as f64 * LOOP_PERIOD;
            // Against the tables, far enough to bring the platform to them.
            let reach = if set == StateSet::BoxFace { 1.5 } else { 0.5 };
            PositionPath::Waypoints {
                points: vec![start, start + reach * dir, start],
                times: vec![0.0, half, 2.0 * half],
                time_law: crate::trajectory::TimeLaw::Quintic,
            }
        }
        _ => PositionPath::Constant { point: start },
    };
    let reference = Reference {
        position,
        orientation: OrientationPath::Constant {
            rotation: *ee.rotation.matrix(),
        },
    };
    let task = Task::new(rows, &[2.0], 2.0)?;
    let pinv = PinvController::new(robot, task.clone(), vec![], obstacles.clone(), PinvSettings::default())?;
    let mut settings = QpSettings::for_robot(robot);
    settings.soft_task = true;
    settings.joint_limits = Some(QpSettings::joint_damper(robot, 0.2, 0.02, 1.0));
    // The next-step distance check at the loop's period, as a control loop
    // runs it.
    settings.next_step = Some(crate::control::NextStepCheck::new(LOOP_PERIOD));
    if n_obstacles > 0 || set == StateSet::BoxFace {
        settings.obstacles = Some(ObstacleDamper {
            influence: 0.3,
            stopping: 0.05,
            gain: 1.0,
            max_rows: Some(if set == StateSet::BoxFace { 16 } else { 8 }),
        });
    }
    let mut qp = QpController::new(robot, task.clone(), vec![], obstacles.clone(), settings.clone())?;
    let (states, times) = if set.is_loop() {
        // The closed-loop run of the benchmark's QP. (It keeps the last
        // cycle's active set as its first guess; every command it returns
        // is the QP's solution whatever the guess.)
        let mut q = nominal.clone();
        let mut next = q.clone();
        let (mut states, mut times) = (Vec::with_capacity(n_states), Vec::with_capacity(n_states));
        for k in 0..n_states {
            let t = k as f64 * LOOP_PERIOD;
            states.push(q.clone());
            times.push(t);
            let u = &crate::control::Controller::control(&mut qp, &q, &reference.sample(t))?.u;
            robot.integrate(&q, u, LOOP_PERIOD, &mut next)?;
            q.copy_from_slice(&next);
        }
        (states, times)
    } else {
        let n = states.len();
        (states, vec![0.0; n])
    };
    settings.solver.backend = crate::control::Backend::Clarabel;
    let qp_every_cycle = QpController::new(robot, task, vec![], obstacles, settings)?;
    let targets = times.iter().map(|t| reference.sample(*t)).collect();
    let obstacle_poses = crate::control::Controller::world(&qp_every_cycle)
        .obstacles()
        .map(|o| o.pose)
        .collect();
    Ok(CycleBench {
        obstacle_poses,
        pinv,
        qp,
        qp_every_cycle,
        states,
        times,
        targets,
    })
}

/// One world size of the scaling benchmark (`tandem bench --obstacles
/// N1,N2,…`): medians in µs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScalingRow {
    /// Number of obstacles.
    pub obstacles: usize,
    /// Every obstacle moved before each cycle (inside the timed cycle).
    pub moving: bool,
    /// QP cycle.
    pub qp_us: f64,
    /// Pseudo-inverse cycle.
    pub pinv_us: f64,
    /// The QP's world update alone (broad and narrow phases).
    pub update_us: f64,
    /// Its broad phase alone.
    pub broad_phase_us: f64,
}

/// A log–log SVG plot of the scaling rows: cycle and world-update medians
/// against the obstacle count (static worlds as lines, moved worlds as
/// separate markers).
pub fn scaling_svg(robot: &str, rows: &[ScalingRow]) -> String {
    use std::fmt::Write as _;
    let (x0, y0, w, h) = (80.0, 50.0, 600.0, 330.0);
    let fin = |v: f64| v.is_finite() && v > 0.0;
    let xs: Vec<f64> = rows.iter().map(|r| (r.obstacles.max(1) as f64).log10()).collect();
    let ys: Vec<f64> = rows
        .iter()
        .flat_map(|r| [r.qp_us, r.pinv_us, r.update_us, r.broad_phase_us])
        .filter(|v| fin(*v))
        .map(f64::log10)
        .collect();
    let span = |v: &[f64], pad: f64| {
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if lo.is_finite() {
            (lo - pad, hi + pad)
        } else {
            (0.0, 1.0)
        }
    };
    let (xa, xb) = span(&xs, 0.15);
    let (ya, yb) = span(&ys, 0.0);
    let (ya, yb) = (ya.floor(), yb.ceil().max(ya.floor() + 1.0));
    let map = |lx: f64, ly: f64| (x0 + (lx - xa) / (xb - xa) * w, y0 + h - (ly - ya) / (yb - ya) * h);
    let mut svg = String::new();
    let _ = writeln!(
        svg,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{:.0}\" height=\"{:.0}\" font-family=\"sans-serif\">",
        x0 + w + 30.0,
        y0 + h + 118.0
    );
    let _ = writeln!(
        svg,
        "<rect x=\"{x0}\" y=\"{y0}\" width=\"{w}\" height=\"{h}\" fill=\"white\" stroke=\"black\"/>"
    );
    let _ = writeln!(
        svg,
        "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"14\" font-weight=\"bold\" text-anchor=\"middle\">{robot}: control cycle against the number of obstacles (medians)</text>",
        x0 + w / 2.0,
        y0 - 18.0
    );
    // Decade ticks with 2 and 5 between them.
    let mut e = xa.floor() as i32;
    while (e as f64) <= xb {
        for m in [1.0, 2.0, 5.0] {
            let lx = (e as f64) + f64::log10(m);
            if lx < xa || lx > xb {
                continue;
            }
            let (x, _) = map(lx, ya);
            let _ = writeln!(
                svg,
                "<line x1=\"{x:.1}\" y1=\"{y0}\" x2=\"{x:.1}\" y2=\"{:.1}\" stroke=\"#e4e4e4\"/><text x=\"{x:.1}\" y=\"{:.1}\" font-size=\"11\" text-anchor=\"middle\">{}</text>",
                y0 + h,
                y0 + h + 15.0,
                (m * 10f64.powi(e)).round()
            );
        }
        e += 1;
    }
    let mut e = ya as i32;
    while (e as f64) <= yb {
        for m in [1.0, 2.0, 5.0] {
            let ly = (e as f64) + f64::log10(m);
            if ly > yb + 1e-9 {
                continue;
            }
            let (_, y) = map(xa, ly);
            let label = m * 10f64.powi(e);
            let _ = writeln!(
                svg,
                "<line x1=\"{x0}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"#e4e4e4\"/><text x=\"{:.1}\" y=\"{:.1}\" font-size=\"11\" text-anchor=\"end\">{}</text>",
                x0 + w,
                x0 - 5.0,
                y + 4.0,
                if label >= 1.0 {
                    format!("{label:.0}")
                } else {
                    format!("{label}")
                }
            );
        }
        e += 1;
    }
    let _ = writeln!(
        svg,
        "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"12\" text-anchor=\"middle\">obstacles (log scale)</text>",
        x0 + w / 2.0,
        y0 + h + 38.0
    );
    let (cx, cy) = (x0 - 48.0, y0 + h / 2.0);
    let _ = writeln!(
        svg,
        "<text x=\"{cx}\" y=\"{cy}\" font-size=\"12\" text-anchor=\"middle\" transform=\"rotate(-90 {cx} {cy})\">µs per cycle (log scale)</text>"
    );
    // (label, colour, dashed, value)
    type Series = (&'static str, &'static str, bool, fn(&ScalingRow) -> f64);
    let series: [Series; 4] = [
        ("QP cycle", "#1f77b4", false, |r| r.qp_us),
        ("pseudo-inverse cycle", "#ff7f0e", false, |r| r.pinv_us),
        ("world update (broad + narrow phase)", "#2ca02c", false, |r| r.update_us),
        ("broad phase alone", "#7f7f7f", true, |r| r.broad_phase_us),
    ];
    let mut legend = Vec::new();
    for (label, color, dash, value) in series {
        let mut pts: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| !r.moving && fin(value(r)))
            .map(|r| map((r.obstacles.max(1) as f64).log10(), value(r).log10()))
            .collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        if pts.is_empty() {
            continue;
        }
        let d: String = pts.iter().map(|(x, y)| format!("{x:.1},{y:.1} ")).collect();
        let dash_attr = if dash { " stroke-dasharray=\"6,4\"" } else { "" };
        let _ = writeln!(
            svg,
            "<polyline points=\"{d}\" fill=\"none\" stroke=\"{color}\" stroke-width=\"2\"{dash_attr}/>"
        );
        for (x, y) in &pts {
            let _ = writeln!(svg, "<circle cx=\"{x:.1}\" cy=\"{y:.1}\" r=\"3.5\" fill=\"{color}\"/>");
        }
        legend.push((label, color, dash, false));
    }
    let moved: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r.moving && fin(r.qp_us))
        .map(|r| map((r.obstacles.max(1) as f64).log10(), r.qp_us.log10()))
        .collect();
    for (x, y) in &moved {
        let _ = writeln!(
            svg,
            "<path d=\"M {:.1} {:.1} L {:.1} {:.1} L {:.1} {:.1} Z\" fill=\"#d62728\"/>",
            x,
            y - 6.0,
            x - 5.5,
            y + 4.0,
            x + 5.5,
            y + 4.0
        );
    }
    if !moved.is_empty() {
        legend.push(("QP cycle, every obstacle moved each cycle", "#d62728", false, true));
    }
    for (i, (label, color, dash, marker)) in legend.iter().enumerate() {
        // Below the axis label, two columns.
        let (x, y) = (x0 + 300.0 * (i % 2) as f64, y0 + h + 62.0 + 17.0 * (i / 2) as f64);
        if *marker {
            let _ = writeln!(
                svg,
                "<path d=\"M {:.1} {:.1} L {:.1} {:.1} L {:.1} {:.1} Z\" fill=\"{color}\"/>",
                x + 12.0,
                y - 6.0,
                x + 6.5,
                y + 4.0,
                x + 17.5,
                y + 4.0
            );
        } else {
            let dash_attr = if *dash { " stroke-dasharray=\"6,4\"" } else { "" };
            let _ = writeln!(
                svg,
                "<line x1=\"{x}\" y1=\"{y}\" x2=\"{}\" y2=\"{y}\" stroke=\"{color}\" stroke-width=\"2\"{dash_attr}/>",
                x + 24.0
            );
        }
        let _ = writeln!(
            svg,
            "<text x=\"{}\" y=\"{}\" font-size=\"11\">{label}</text>",
            x + 30.0,
            y + 4.0
        );
    }
    svg.push_str("</svg>\n");
    svg
}

/// A synthetic point cloud of a cluttered room, as a registered depth
/// sensor sweep would give it (seeded; coordinates rounded to the
/// millimetre, world frame, m): the room `x ∈ [−1, 6.5]`, `y ∈ [−1.5, 1.5]`,
/// 1.8 m high (four walls, no floor or ceiling), a table (top at 0.72 m,
/// `x ∈ [1.9, 3.1]`, `y ∈ [0.55, 1.25]`) with a box and a bottle on it, a
/// shelf against the right wall (`x ∈ [3.7, 4.7]`), a crate on the floor
/// (`x ∈ [4.2, 4.7]`, `y ∈ [0.5, 0.95]`), a chair, a bin, and 30 small
/// objects along the walls; each surface sampled uniformly at 100 points
/// per m². The free corridor along y = 0 is what `problems/cluttered_room_qp.toml`
/// drives through; `examples/cluttered_room.rs` prints this cloud.
pub fn cluttered_room(seed: u64) -> Vec<[f64; 3]> {
    let mut c = Cloud {
        rng: SplitRng::new(seed),
        pts: Vec::new(),
    };
    // Walls.
    let (x0, x1, y0, y1, h) = (-1.0, 6.5, -1.5, 1.5, 1.8);
    c.quad([x0, y1, 0.0], [x1 - x0, 0.0, 0.0], [0.0, 0.0, h]);
    c.quad([x0, y0, 0.0], [x1 - x0, 0.0, 0.0], [0.0, 0.0, h]);
    c.quad([x0, y0, 0.0], [0.0, y1 - y0, 0.0], [0.0, 0.0, h]);
    c.quad([x1, y0, 0.0], [0.0, y1 - y0, 0.0], [0.0, 0.0, h]);
    // The table, its legs, a box and a bottle on it.
    c.cuboid([1.9, 0.55, 0.69], [3.1, 1.25, 0.72], true);
    for (x, y) in [(1.92, 0.57), (3.05, 0.57), (1.92, 1.2), (3.05, 1.2)] {
        c.cuboid([x, y, 0.0], [x + 0.04, y + 0.04, 0.69], false);
    }
    c.cuboid([2.3, 0.62, 0.72], [2.5, 0.77, 0.92], false);
    c.cylinder([2.75, 0.65], 0.04, 0.72, 1.02);
    // The shelf against the right wall: side panels and four boards.
    c.cuboid([3.7, -1.5, 0.0], [3.72, -1.15, 1.6], false);
    c.cuboid([4.68, -1.5, 0.0], [4.7, -1.15, 1.6], false);
    for z in [0.3, 0.7, 1.1, 1.5] {
        c.cuboid([3.72, -1.5, z], [4.68, -1.15, z + 0.02], true);
    }
    // A crate on the floor, a chair, a bin.
    c.cuboid([4.2, 0.5, 0.0], [4.7, 0.95, 0.45], false);
    c.cuboid([0.9, -1.0, 0.42], [1.35, -0.55, 0.45], true);
    c.cuboid([0.9, -1.0, 0.45], [0.93, -0.55, 0.9], false);
    for (x, y) in [(0.9, -1.0), (1.31, -1.0), (0.9, -0.59), (1.31, -0.59)] {
        c.cuboid([x, y, 0.0], [x + 0.04, y + 0.04, 0.42], false);
    }
    c.cylinder([5.5, -0.6], 0.18, 0.0, 0.5);
    // Small objects on the floor along the walls.
    for _ in 0..30 {
        let side = if c.rng.uniform(0.0, 1.0) < 0.5 { -1.0 } else { 1.0 };
        let (cx, cy) = (c.rng.uniform(-0.5, 6.0), side * c.rng.uniform(1.1, 1.4));
        let r = c.rng.uniform(0.05, 0.1);
        let n = (4.0 * std::f64::consts::PI * r * r * Cloud::DENSITY).ceil() as usize + 4;
        for _ in 0..n {
            // A uniform direction: z uniform in [−1, 1], azimuth uniform.
            let (z, a) = (c.rng.uniform(-1.0, 1.0), c.rng.uniform(0.0, std::f64::consts::TAU));
            let s = (1.0 - z * z).sqrt();
            c.pts.push([cx + r * s * a.cos(), cy + r * s * a.sin(), r + r * z]);
        }
    }
    c.pts.iter().map(|p| p.map(|v| (v * 1000.0).round() / 1000.0)).collect()
}

/// Surface sampling for [`cluttered_room`].
struct Cloud {
    rng: SplitRng,
    pts: Vec<[f64; 3]>,
}

impl Cloud {
    /// Points per m² of surface.
    const DENSITY: f64 = 100.0;

    /// The parallelogram `o + a u + b v`, a, b ∈ [0, 1].
    fn quad(&mut self, o: [f64; 3], u: [f64; 3], v: [f64; 3]) {
        let n = Vector3::from(u).cross(&Vector3::from(v)).norm();
        for _ in 0..(n * Self::DENSITY).ceil() as usize {
            let (a, b) = (self.rng.uniform(0.0, 1.0), self.rng.uniform(0.0, 1.0));
            self.pts.push([0, 1, 2].map(|k| o[k] + a * u[k] + b * v[k]));
        }
    }

    /// The faces of the box [lo, hi], the bottom one when `bottom`.
    fn cuboid(&mut self, lo: [f64; 3], hi: [f64; 3], bottom: bool) {
        let d = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
        let (x, y, z) = ([d[0], 0.0, 0.0], [0.0, d[1], 0.0], [0.0, 0.0, d[2]]);
        self.quad([lo[0], lo[1], hi[2]], x, y);
        if bottom {
            self.quad(lo, x, y);
        }
        self.quad(lo, x, z);
        self.quad([lo[0], hi[1], lo[2]], x, z);
        self.quad(lo, y, z);
        self.quad([hi[0], lo[1], lo[2]], y, z);
    }

    /// The side of the vertical cylinder of axis c, radius r, z ∈ [z0, z1].
    fn cylinder(&mut self, c: [f64; 2], r: f64, z0: f64, z1: f64) {
        let n = (std::f64::consts::TAU * r * (z1 - z0) * Self::DENSITY).ceil() as usize;
        for _ in 0..n {
            let (a, z) = (self.rng.uniform(0.0, std::f64::consts::TAU), self.rng.uniform(z0, z1));
            self.pts.push([c[0] + r * a.cos(), c[1] + r * a.sin(), z]);
        }
    }
}
