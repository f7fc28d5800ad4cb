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
//! Two state sets ([`StateSet`]):
//! * **tracking** — what a control loop sees: a collision-free nominal
//!   configuration whose EE pose is the reference, obstacles placed 0.08 to
//!   0.5 m from the robot (so that some dampers are active), and states
//!   perturbed from the nominal (±0.05 m, ±0.1 rad) that keep every robot
//!   body at least 0.06 m from every obstacle. Task errors are centimetres.
//! * **saturated** — a stress test: unrelated random configurations and a
//!   reference pose from yet another one (task errors of metres, so the
//!   velocity bounds bind in almost every state), obstacles on a ring of
//!   0.8–2 m around the origin, penetration allowed.
//! * **loop** — consecutive states of a closed-loop run, replayed in order
//!   with their times: the tracking set's nominal configuration and
//!   obstacles, and a reference that moves the EE 0.5 m towards the obstacle
//!   nearest to it and back (quintic time law, constant orientation) over
//!   the `n_states` steps of dt = [`LOOP_PERIOD`]. The states are those of
//!   the benchmark's own QP controller driving the robot (exact integration
//!   of its commands), so dampers and bounds bind where the EE nears the
//!   obstacle, and consecutive cycles see nearby states, as in a control
//!   loop.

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
        }
    }
}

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
}

/// Smallest robot–obstacle distance (self-collision pairs left out).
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
            // On a ring of 0.8–2 m around the origin.
            let obstacles: Vec<Obstacle> = (0..n_obstacles)
                .map(|i| {
                    let (r, a) = (rng.uniform(0.8, 2.0), rng.uniform(-3.1, 3.1));
                    let z = if planar { 0.0 } else { rng.uniform(0.2, 1.4) };
                    sphere(&mut rng, i, [r * a.cos(), r * a.sin(), z])
                })
                .collect();
            let states = (0..n_states).map(|_| random_configuration(robot, &mut rng)).collect();
            (nominal, obstacles, states)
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
            let mut obstacles = Vec::with_capacity(n_obstacles);
            let mut attempts = 0;
            while obstacles.len() < n_obstacles {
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
                let d = obstacle_clearance(&mut world, &mut kin, &nominal)?;
                if (0.08..=0.5).contains(&d) {
                    obstacles.push(o);
                }
            }
            let mut world = CollisionWorld::new(robot, obstacles.clone())?;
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
        StateSet::Loop => {
            // Towards the obstacle nearest to the EE (in the plane for a
            // planar robot), 0.5 m, and back.
            let mut dir = obstacles
                .iter()
                .map(|o| o.pose.translation.vector - start)
                .min_by(|a, b| a.norm().total_cmp(&b.norm()))
                .unwrap_or_else(|| Vector3::new(1.0, 0.0, 0.0));
            if planar {
                dir.z = 0.0;
            }
            let dir = dir.try_normalize(1e-9).unwrap_or_else(|| Vector3::new(1.0, 0.0, 0.0));
            let half = 0.5 * n_states.max(2) as f64 * LOOP_PERIOD;
            PositionPath::Waypoints {
                points: vec![start, start + 0.5 * dir, start],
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
    if n_obstacles > 0 {
        settings.obstacles = Some(ObstacleDamper {
            influence: 0.3,
            stopping: 0.05,
            gain: 1.0,
            max_rows: Some(8),
        });
    }
    let mut qp = QpController::new(robot, task.clone(), vec![], obstacles.clone(), settings.clone())?;
    let (states, times) = if set == StateSet::Loop {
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
    Ok(CycleBench {
        pinv,
        qp,
        qp_every_cycle,
        states,
        times,
        targets,
    })
}
