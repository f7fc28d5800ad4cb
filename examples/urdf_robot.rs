//! A robot whose arm comes from a URDF file.
//!
//! Builds a mobile manipulator in code from three parts — the serial chain
//! `base_link → panda_hand_tcp` of `problems/robots/urdf/frankie.urdf`
//! ([`SerialArm::from_urdf_file`]; the wheels, camera mast and fingers are
//! other branches and are ignored), a differential-drive platform and the
//! mount of the arm on it — then prints the joint names and limits, the EE
//! pose at q = 0 and the shape of the whole-system Jacobian J̄, and runs a
//! few control cycles of the pseudo-inverse law ([`PinvController::builder`]).
//!
//! For your own robot, change the URDF path, the two link names and the
//! platform. The same robot can also be written as a robot file
//! (`problems/robots/frankie_urdf.toml`, loaded with
//! `tandem::MobileManipulator::from_file`), which adds collision bodies.
//!
//! Run with: `cargo run --release --example urdf_robot`

use std::path::Path;

use nalgebra::Vector3;
use tandem::control::{Controller, PinvController, Target};
use tandem::{Kinematics, MobileManipulator, Platform, PlatformGeometry, PlatformLimits, SerialArm, Transform};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // The arm: the chain from the platform link to the tool centre point.
    // The URDF's fixed joint `platform_to_arm` already places the arm on the
    // base, so the mount below is the identity; `tool` is an extra transform
    // after the last link (none here).
    let urdf = Path::new(env!("CARGO_MANIFEST_DIR")).join("problems/robots/urdf/frankie.urdf");
    let arm = SerialArm::from_urdf_file(&urdf, "base_link", "panda_hand_tcp", Transform::identity())?;

    // The platform: a differential drive with wheels of radius 0.1 m, 0.25 m
    // from the axle midpoint; η_p = (v, ω) bounded by 1 m/s and 1.5 rad/s.
    // (`PlatformGeometry::Fixed` for an arm on a fixed base.)
    let platform = Platform::new(PlatformGeometry::Unicycle {
        wheel_radius: 0.1,
        half_track: 0.25,
    })?
    .with_limits(PlatformLimits {
        velocity_min: vec![-1.0, -1.5],
        velocity_max: vec![1.0, 1.5],
        ..PlatformLimits::unlimited(2, 0)
    })?;

    // Platform + mount (arm base in the platform frame) + arm. The collision
    // bodies are the defaults (`CollisionGeometry::default_for`); set your
    // own with `MobileManipulator::with_collision`.
    let robot = MobileManipulator::new("frankie_urdf", platform, Transform::identity(), arm);

    println!("robot {}: nq = {}, n_u = {}", robot.name(), robot.nq(), robot.n_u());
    println!("q = ({})", robot.q_names().join(", "));
    println!("arm joints (limits in rad, speed in rad/s):");
    for j in robot.arm().joints() {
        println!(
            "  {:<14} {:?}  [{:+.4}, {:+.4}]  |q̇| ≤ {}",
            j.name, j.kind, j.limits.min, j.limits.max, j.limits.velocity
        );
    }

    // Kinematics at q = 0 (base at the world origin facing +x; note that
    // q = 0 is outside panda_joint4's limits, which kinematics does not mind).
    let mut kin = Kinematics::new(&robot);
    kin.update(&vec![0.0; robot.nq()])?;
    let ee = kin.ee_pose();
    let (p, (roll, pitch, yaw)) = (ee.translation.vector, ee.rotation.euler_angles());
    println!("EE pose at q = 0 (world frame):");
    println!("  position [{:.4}, {:.4}, {:.4}] m", p.x, p.y, p.z);
    println!("  roll, pitch, yaw [{roll:.4}, {pitch:.4}, {yaw:.4}] rad");
    let jac = kin.jacobian();
    println!("whole-system Jacobian J̄ at q = 0: {} × {}", jac.nrows(), jac.ncols());
    println!("  rows: EE twist (vx, vy, vz, ωx, ωy, ωz), world frame");
    println!("  columns: η = ({})", robot.eta_names().join(", "));

    // A few cycles of the pseudo-inverse law (default: position task, gain
    // 1 1/s) from the "ready" posture towards a point 10 cm ahead and 5 cm up,
    // the plant integrated over dt = 10 ms with u held constant.
    let mut pinv = PinvController::builder(&robot).build()?;
    let mut q = vec![0.0, 0.0, 0.0, 0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
    let mut q_next = vec![0.0; robot.nq()];
    kin.update(&q)?;
    let target = Target::at(kin.ee_pose().translation.vector + Vector3::new(0.1, 0.0, 0.05));
    let dt = 0.01;
    println!("pseudo-inverse law, dt = {dt} s:");
    for k in 0..5 {
        let cmd = pinv.step(&q, &target)?;
        println!(
            "  cycle {k}: status {:<6} ‖e‖ = {:.4} m, v = {:+.4} m/s, ω = {:+.4} rad/s",
            cmd.status.name(),
            cmd.diagnostics.error_norm,
            cmd.u[0],
            cmd.u[1]
        );
        robot.integrate(&q, &cmd.u, dt, &mut q_next)?;
        std::mem::swap(&mut q, &mut q_next);
    }
    Ok(())
}
