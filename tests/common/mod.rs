//! Shared test helpers: a deterministic RNG, random configurations, the
//! robots under test, and central finite differences on the model.
#![allow(dead_code)]

pub mod strategies;

use nalgebra::{DMatrix, Matrix6xX, Vector3, Vector6};
use tandem::math::log_so3;
use tandem::{
    JointKind, JointLimits, Kinematics, MdhRow, MobileManipulator, Platform, PlatformGeometry, SerialArm, Transform,
};

pub const H: f64 = 1e-6;

/// xorshift64* — deterministic, dependency-free.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn next_u64(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
    pub fn vec(&mut self, n: usize, lo: f64, hi: f64) -> Vec<f64> {
        (0..n).map(|_| self.uniform(lo, hi)).collect()
    }
}

/// A random configuration: posture in a 4 m square, steering in (−1, 1) rad,
/// joints inside their limits (or in [−π, π] / [−0.5, 0.5] m when unlimited).
pub fn random_q(robot: &MobileManipulator, rng: &mut Rng) -> Vec<f64> {
    let mut q = Vec::with_capacity(robot.nq());
    if robot.platform().posture_dim() == 3 {
        q.push(rng.uniform(-2.0, 2.0));
        q.push(rng.uniform(-2.0, 2.0));
        q.push(rng.uniform(-3.1, 3.1));
    }
    for _ in 0..robot.platform().steerability() {
        q.push(rng.uniform(-1.0, 1.0));
    }
    for j in robot.arm().joints() {
        let (lo, hi) = match (j.limits.min.is_finite(), j.limits.max.is_finite(), j.kind) {
            (true, true, _) => (j.limits.min, j.limits.max),
            (_, _, JointKind::Revolute) => (-3.1, 3.1),
            (_, _, JointKind::Prismatic) => (-0.5, 0.5),
        };
        q.push(rng.uniform(lo, hi));
    }
    q
}

/// `q + t·S(q0)u` (a straight line in q through q0 along S(q0)u).
pub fn step(robot: &MobileManipulator, q0: &[f64], u: &[f64], t: f64) -> Vec<f64> {
    let mut qd = vec![0.0; robot.nq()];
    robot.qdot_into(q0, u, &mut qd).unwrap();
    q0.iter().zip(&qd).map(|(a, b)| a + t * b).collect()
}

/// `q + t·e_k`.
pub fn bump(q: &[f64], k: usize, t: f64) -> Vec<f64> {
    let mut v = q.to_vec();
    v[k] += t;
    v
}

pub fn kin_at(robot: &MobileManipulator, q: &[f64]) -> Kinematics {
    let mut k = Kinematics::new(robot);
    k.update(q).unwrap();
    k
}

/// Central-difference EE twist along q̇ = S(q)u: (ṗ_E, ω_E) with
/// ω from `log(R(+) R(−)ᵀ) / 2h`.
pub fn ee_twist_fd(robot: &MobileManipulator, q: &[f64], u: &[f64]) -> Vector6<f64> {
    let kp = kin_at(robot, &step(robot, q, u, H));
    let km = kin_at(robot, &step(robot, q, u, -H));
    let v = (kp.ee_pose().translation.vector - km.ee_pose().translation.vector) / (2.0 * H);
    let r = kp.ee_pose().rotation.matrix() * km.ee_pose().rotation.matrix().transpose();
    let w = log_so3(&r) / (2.0 * H);
    Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
}

/// Central-difference ∂J̄_6/∂q_k.
pub fn jacobian_derivative_fd(robot: &MobileManipulator, q: &[f64], k: usize) -> Matrix6xX<f64> {
    let jp = kin_at(robot, &bump(q, k, H)).jacobian().clone();
    let jm = kin_at(robot, &bump(q, k, -H)).jacobian().clone();
    (jp - jm) / (2.0 * H)
}

/// u = (η, ζ) with ζ = 0 so that the state derivative is the ILKM's.
pub fn random_eta_u(robot: &MobileManipulator, rng: &mut Rng) -> Vec<f64> {
    let mut u = rng.vec(robot.n_eta(), -1.0, 1.0);
    u.extend(std::iter::repeat_n(0.0, robot.platform().steerability()));
    u
}

pub fn max_abs(m: &DMatrix<f64>) -> f64 {
    m.iter().fold(0.0, |a, b| a.max(b.abs()))
}

/// Relative-or-absolute closeness: |a − b| ≤ tol · max(1, |b|).
pub fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * b.abs().max(1.0)
}

pub fn problems_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("problems/robots")
}

pub fn robot_file(name: &str) -> MobileManipulator {
    MobileManipulator::from_file(problems_dir().join(name)).unwrap()
}

fn revolute(alpha: f64, d: f64, theta: f64, r: f64) -> MdhRow {
    MdhRow {
        kind: JointKind::Revolute,
        alpha,
        d,
        theta,
        r,
        limits: JointLimits::UNLIMITED,
    }
}

/// A 4-joint spatial arm with a prismatic joint, used on the extra platforms.
pub fn rprr_arm() -> SerialArm {
    let mut rows = vec![
        revolute(0.0, 0.0, 0.3, 0.4),
        revolute(-std::f64::consts::FRAC_PI_2, 0.1, -0.2, 0.0),
        revolute(std::f64::consts::FRAC_PI_2, 0.05, 0.0, 0.3),
        revolute(0.4, 0.2, 0.1, -0.05),
    ];
    rows[2].kind = JointKind::Prismatic;
    let tool = tandem::math::transform_from_xyz_rpy([0.05, -0.02, 0.12], [0.2, -0.1, 0.3]);
    SerialArm::from_mdh(&rows, tool).unwrap()
}

/// A URDF arm with tilted axes and a prismatic joint, on a fixed base.
pub const TILTED_URDF: &str = r#"<?xml version="1.0"?>
<robot name="tilted">
  <link name="world"/><link name="a"/><link name="b"/><link name="c"/><link name="d"/><link name="tip"/>
  <link name="side"/>
  <joint name="j1" type="revolute"><origin xyz="0.1 0 0.2" rpy="0.1 0.2 0.3"/><parent link="world"/><child link="a"/>
    <axis xyz="0 1 1"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="j2" type="prismatic"><origin xyz="0 0.3 0" rpy="0 0 0.5"/><parent link="a"/><child link="b"/>
    <axis xyz="1 0 0"/><limit lower="-0.4" upper="0.4" effort="1" velocity="1"/></joint>
  <joint name="fixed_bc" type="fixed"><origin xyz="0 0 0.15" rpy="0.3 0 0"/><parent link="b"/><child link="c"/></joint>
  <joint name="j3" type="continuous"><origin xyz="0.2 0 0" rpy="0 -0.4 0"/><parent link="c"/><child link="d"/>
    <axis xyz="-1 2 0.5"/></joint>
  <joint name="tipj" type="fixed"><origin xyz="0 0.1 0.05"/><parent link="d"/><child link="tip"/></joint>
  <joint name="sidej" type="revolute"><origin xyz="0 0 0"/><parent link="a"/><child link="side"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>"#;

/// Every robot the Jacobian tests run on: the shipped files plus one robot of
/// each remaining platform class and a fixed-base URDF arm with tilted axes.
pub fn all_robots() -> Vec<MobileManipulator> {
    let mut v: Vec<MobileManipulator> = [
        "pmm2r.toml",
        "frankie.toml",
        "frankie_urdf.toml",
        "omni_panda.toml",
        "car_panda.toml",
    ]
    .iter()
    .map(|f| robot_file(f))
    .collect();
    let mount = tandem::math::transform_from_xyz_rpy([0.1, -0.05, 0.3], [0.0, 0.0, 0.2]);
    for (name, g) in [
        ("steered", PlatformGeometry::SteeredCentred { wheel_radius: 0.1 }),
        (
            "double_steered",
            PlatformGeometry::DoubleSteered {
                wheel_radius: 0.1,
                half_wheelbase: 0.4,
            },
        ),
        (
            "mecanum",
            PlatformGeometry::Mecanum {
                wheel_radius: 0.05,
                half_length: 0.3,
                half_width: 0.25,
            },
        ),
        (
            "unicycle_rprr",
            PlatformGeometry::Unicycle {
                wheel_radius: 0.1,
                half_track: 0.2,
            },
        ),
    ] {
        v.push(MobileManipulator::new(
            name,
            Platform::new(g).unwrap(),
            mount,
            rprr_arm(),
        ));
    }
    let tilted = SerialArm::from_urdf_str(TILTED_URDF, "world", "tip", Transform::identity()).unwrap();
    v.push(MobileManipulator::new(
        "fixed_tilted",
        Platform::new(PlatformGeometry::Fixed).unwrap(),
        Transform::identity(),
        tilted,
    ));
    v
}

pub fn v3(v: &[f64]) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2])
}

/// A shipped scenario file by name.
pub fn scenario(name: &str) -> tandem::problem::Scenario {
    tandem::problem::Scenario::from_file(problems_dir().join("..").join(name)).unwrap()
}

/// Runs a scenario with its own controller; the run must complete.
pub fn run_scenario(s: &tandem::problem::Scenario) -> Vec<tandem::sim::LogRow> {
    let mut c = s.controller().unwrap();
    let mut m = s.monitor().unwrap();
    let out = tandem::sim::simulate(
        c.as_mut(),
        &mut s.reference.clone(),
        &mut m,
        &s.q0,
        &s.simulation,
        &mut |_| {},
    )
    .unwrap();
    assert!(out.error.is_none(), "{}: {:?}", s.name, out.error);
    out.rows
}

/// A 5 s quintic line from (0.5, 0.5, 0.8) to (1.5, −0.5, 1.0) with the
/// identity orientation.
pub fn line_reference() -> tandem::trajectory::Reference {
    use tandem::trajectory::{OrientationPath, PositionPath, Reference, TimeLaw};
    Reference {
        position: PositionPath::Line {
            start: Vector3::new(0.5, 0.5, 0.8),
            end: Vector3::new(1.5, -0.5, 1.0),
            start_time: 0.0,
            duration: 5.0,
            time_law: TimeLaw::Quintic,
        },
        orientation: OrientationPath::Constant {
            rotation: nalgebra::Matrix3::identity(),
        },
    }
}

/// Drives the scenario's robot in closed loop from q0 for `steps` steps of
/// `dt` (exact ZOH integration): `step(k, t, q)` returns the command at
/// (q, t = k dt).
pub fn drive(
    s: &tandem::problem::Scenario,
    steps: usize,
    dt: f64,
    mut step: impl FnMut(usize, f64, &[f64]) -> Vec<f64>,
) {
    let mut q = s.q0.clone();
    let mut next = q.clone();
    for k in 0..steps {
        let u = step(k, k as f64 * dt, &q);
        s.robot.integrate(&q, &u, dt, &mut next).unwrap();
        q.copy_from_slice(&next);
    }
}

/// The paper's blackboard line over 2 s instead of 20 s with the hard task
/// and the velocity bounds only: the bounds make the hard QP infeasible.
pub const HARD_SATURATED: &str = r#"
name = "hard_saturated"
robot = "robots/pmm2r.toml"
[initial]
q = [0.0, 0.0, 0.0, 0.7853981633974483, 1.5707963267948966]
[task]
kind = "planar_position"
gain = 2.0
[trajectory]
kind = "line"
start = [0.2, 0.8, 0.0]
end = [3.2, 0.8, 0.0]
duration = 2.0
time_law = "quintic"
[controller]
kind = "qp"
task = "hard"
[simulation]
dt = 0.01
duration = 4.0
integrator = "zoh"
"#;

/// A soft planar task whose start overlaps an obstacle (the platform disc
/// of radius 0.25 m around a post of radius 0.1 m at 0.15 m), with joint
/// and obstacle dampers.
pub const OVERLAPPING_START: &str = r#"
name = "overlapping_start"
robot = "robots/pmm2r.toml"
[initial]
q = [0.0, 0.0, 0.0, 0.7853981633974483, 1.5707963267948966]
[task]
kind = "planar_position"
gain = 2.0
[trajectory]
kind = "line"
start = [0.2, 0.8, 0.0]
end = [3.2, 0.8, 0.0]
duration = 20.0
time_law = "quintic"
[controller]
kind = "qp"
# The push-out at the speed bound from the first step: no acceleration limit.
acceleration_limits = false
task = "soft"
[controller.joint_limits]
influence = 0.3
stopping = 0.05
gain = 1.0
q_min = [-3.141592653589793, 0.3]
q_max = [3.141592653589793, 2.8]
[controller.obstacle_dampers]
influence = 0.3
stopping = 0.1
gain = 1.0
[simulation]
dt = 0.01
duration = 6.0
integrator = "zoh"
[[obstacles]]
name = "post"
shape = "cylinder"
radius = 0.1
height = 1.0
xyz = [0.15, -0.1, 0.0]
"#;

/// A scenario from TOML text, with paths relative to `problems/`.
pub fn inline_scenario(text: &str) -> tandem::problem::Scenario {
    let dir = problems_dir().join("..");
    tandem::problem::Scenario::from_toml_str(text, &dir, &dir.join("inline.toml"), "inline").unwrap()
}

/// Copies a folder tree (files and sub-folders) to `to`, creating it.
pub fn copy_tree(from: &std::path::Path, to: &std::path::Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let dest = to.join(p.file_name().unwrap());
        if p.is_dir() {
            copy_tree(&p, &dest);
        } else {
            std::fs::copy(&p, &dest).unwrap();
        }
    }
}
