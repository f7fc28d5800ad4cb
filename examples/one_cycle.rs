//! One control cycle of the certified QP on the built-in `frankie` robot
//! (a Franka Panda on a differential-drive base).
//!
//! Shows the smallest complete use of the library: load a robot, build a
//! [`QpController`] with its builder (soft pose task, joint-limit dampers,
//! obstacle dampers), add an obstacle through the controller's world handle,
//! and evaluate one cycle with [`Controller::step`] for a pose target 5 cm in
//! front of the current end effector. Prints the command u with its names,
//! the status, the KKT certificate residuals and the minimum distance.
//!
//! Run with: `cargo run --release --example one_cycle`

use nalgebra::Vector3;
use tandem::collision::{Obstacle, ObstacleShape};
use tandem::control::{Certificate, ControlStatus, Controller, QpController, Target};
use tandem::kinematics::TaskRows;
use tandem::task::Task;
use tandem::{Kinematics, Transform};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let robot = tandem::load_robot("frankie")?;

    // q = (x, y, θ, q1..q7): the base at the world origin facing +x, the arm
    // in the Panda's "ready" posture (m and rad).
    let q = [0.0, 0.0, 0.0, 0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

    // The current EE pose, and a target 5 cm further along world +x with the
    // same orientation.
    let mut kin = Kinematics::new(&robot);
    kin.update(&q)?;
    let ee = *kin.ee_pose();
    let p_target = ee.translation.vector + Vector3::new(0.05, 0.0, 0.0);
    let target = Target::pose(p_target, *ee.rotation.matrix());

    let mut qp = QpController::builder(&robot)
        .task(Task::new(TaskRows::Pose, &[2.0], 2.0)?) // gains 2 1/s
        .soft_task(true)
        .joint_limit_dampers(0.2, 0.02, 1.0) // influence, stopping (rad), gain (1/s)
        .obstacle_dampers(0.25, 0.03, 1.0) // influence, stopping (m), gain (1/s)
        .build()?;

    // A ball of radius 10 cm beside the arm, 30 cm to the left of the EE.
    let c = ee.translation.vector + Vector3::new(0.0, 0.3, 0.0);
    let ball = Obstacle::new(
        "ball",
        ObstacleShape::Ball { radius: 0.1 },
        Transform::translation(c.x, c.y, c.z),
    );
    let id = qp.world_mut().add(ball)?;

    let cmd = qp.step(&q, &target)?;

    let p = ee.translation.vector;
    println!("EE position (world, m):     [{:.4}, {:.4}, {:.4}]", p.x, p.y, p.z);
    println!(
        "target position (world, m): [{:.4}, {:.4}, {:.4}]",
        p_target.x, p_target.y, p_target.z
    );
    println!("ball ({id}) centre (world, m): [{:.4}, {:.4}, {:.4}]", c.x, c.y, c.z);
    println!();

    // u = (η, ζ): η = (v [m/s], ω [rad/s], q̇1..q̇7 [rad/s]); Frankie has no
    // steering, so ζ is empty.
    let names = robot.u_names();
    println!("command u (v in m/s; omega and q̇_i in rad/s):");
    for (name, value) in names.iter().zip(&cmd.u) {
        println!("  {name:>10} = {value:+.6}");
    }
    println!();

    println!("status: {}", cmd.status.name());
    println!("task error ‖e‖ (m and rad): {:.6}", cmd.diagnostics.error_norm);
    if let Some(cert) = cmd.diagnostics.certificate {
        // Normalised KKT residuals of the command (see `Certificate`).
        println!("certificate (certified: {}):", cert.certified());
        for (name, value, tolerance) in [
            ("primal", cert.primal, Certificate::PRIMAL_TOLERANCE),
            ("equality", cert.equality, Certificate::PRIMAL_TOLERANCE),
            ("dual", cert.dual, Certificate::DUAL_TOLERANCE),
            ("stationarity", cert.stationarity, Certificate::STATIONARITY_TOLERANCE),
            (
                "complementarity",
                cert.complementarity,
                Certificate::COMPLEMENTARITY_TOLERANCE,
            ),
        ] {
            println!("  {name:<15} {value:.2e} (tolerance {tolerance:.0e})");
        }
    }
    match cmd.diagnostics.min_distance {
        // Over every robot–obstacle and self-collision pair (signed, m).
        Some(d) => println!("minimum distance: {d:.4} m"),
        None => println!("minimum distance: none computed"),
    }

    if cmd.status != ControlStatus::Solved {
        return Err(format!("expected status `solved`, got `{}`", cmd.status.name()).into());
    }
    Ok(())
}
