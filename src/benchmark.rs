//! Shared set-up of the control-cycle benchmarks (`benches/control_cycle.rs`
//! and `tandem bench`): one robot, a seeded field of spherical obstacles, and
//! the pseudo-inverse and QP controllers on the same task.
//!
//! The task is the EE pose (6 rows) when the robot has Δm ≥ 6 and a spatial
//! arm, the position when Δm < 6, and the planar position for a planar robot
//! (whose vz row is identically zero). The reference holds the EE pose of a
//! random configuration. The QP is the soft variant with the robot's velocity
//! bounds, joint-limit dampers (ρ_i = 0.2, ρ_s = 0.02) and obstacle dampers
//! (d_i = 0.3 m, d_s = 0.05 m).

use crate::collision::{Obstacle, ObstacleShape};
use crate::control::{ObstacleDamper, PinvController, PinvSettings, QpController, QpSettings};
use crate::error::Result;
use crate::kinematics::{Kinematics, TaskRows};
use crate::model::{JointKind, MobileManipulator};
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

/// Everything one benchmark needs.
#[derive(Debug)]
pub struct CycleBench {
    /// Pseudo-inverse controller.
    pub pinv: PinvController,
    /// QP controller.
    pub qp: QpController,
    /// Seeded states at which both are evaluated.
    pub states: Vec<Vec<f64>>,
}

/// Builds both controllers with `n_obstacles` seeded spheres and `n_states`
/// seeded states.
pub fn cycle_bench(robot: &MobileManipulator, n_obstacles: usize, n_states: usize, seed: u64) -> Result<CycleBench> {
    let mut rng = SplitRng::new(seed);
    let rows = task_rows(robot);
    let mut kin = Kinematics::new(robot);
    kin.update(&random_configuration(robot, &mut rng))?;
    let ee = *kin.ee_pose();
    let reference = Reference {
        position: PositionPath::Constant {
            point: ee.translation.vector,
        },
        orientation: OrientationPath::Constant {
            rotation: *ee.rotation.matrix(),
        },
    };
    let task = Task::new(rows, &[2.0], 2.0)?;
    let obstacles: Vec<Obstacle> = (0..n_obstacles)
        .map(|i| {
            let (r, a) = (rng.uniform(0.8, 2.0), rng.uniform(-3.1, 3.1));
            let z = if rows == TaskRows::PlanarPosition {
                0.0
            } else {
                rng.uniform(0.2, 1.4)
            };
            Obstacle::new(
                format!("sphere{i}"),
                ObstacleShape::Ball {
                    radius: rng.uniform(0.05, 0.15),
                },
                crate::math::transform_from_xyz_rpy([r * a.cos(), r * a.sin(), z], [0.0; 3]),
            )
        })
        .collect();
    let pinv = PinvController::new(
        robot,
        task.clone(),
        reference.clone(),
        vec![],
        obstacles.clone(),
        PinvSettings::default(),
    )?;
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
    let qp = QpController::new(robot, task, reference, vec![], obstacles, settings)?;
    let states = (0..n_states).map(|_| random_configuration(robot, &mut rng)).collect();
    Ok(CycleBench { pinv, qp, states })
}
