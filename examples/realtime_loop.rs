//! A 1 kHz control loop: the QP controller on the built-in `frankie` robot,
//! run for 2 s of simulated time (2000 cycles of 1 ms).
//!
//! Each cycle the loop
//!
//! 1. reads the pose and velocity of a ball from a "perception" stub and
//!    moves the obstacle with [`CollisionWorld::set_pose`] and
//!    [`CollisionWorld::set_velocity`] (the ball drifts slowly towards the
//!    path of the end effector);
//! 2. builds the [`Target`] of the cycle: a point on a circle of radius
//!    10 cm in front of the robot, with its feed-forward velocity;
//! 3. calls [`Controller::step`] (timed with [`Instant`]);
//! 4. applies the command to the plant for one period, here a zero-order
//!    hold integrated by [`MobileManipulator::integrate`].
//!
//! It prints the cycle-time percentiles (wall clock, µs: they depend on the
//! machine and its load), the final tracking error, the minimum distance
//! reached and how many cycles ended with each status. It fails (non-zero
//! exit) if a command is not finite or a cycle ends in a safe stop.
//!
//! Run with: `cargo run --release --example realtime_loop`
//!
//! [`CollisionWorld::set_pose`]: tandem::collision::CollisionWorld::set_pose
//! [`CollisionWorld::set_velocity`]: tandem::collision::CollisionWorld::set_velocity
//! [`MobileManipulator::integrate`]: tandem::MobileManipulator::integrate

use std::collections::BTreeMap;
use std::f64::consts::PI;
use std::time::Instant;

use nalgebra::Vector3;
use tandem::collision::{Obstacle, ObstacleShape};
use tandem::control::{Controller, QpController, Target};
use tandem::kinematics::TaskRows;
use tandem::sim::percentile;
use tandem::task::Task;
use tandem::{Kinematics, Transform};

/// Control period, s.
const DT: f64 = 1e-3;
/// Number of cycles: 2 s of simulated time.
const CYCLES: usize = 2000;
/// Radius (m) and period (s) of the target circle.
const RADIUS: f64 = 0.1;
const PERIOD: f64 = 2.0;
/// Radius of the ball, m.
const BALL_RADIUS: f64 = 0.05;

/// The target at time t: a circle in the vertical plane x = p0.x, through
/// the initial EE position p0 (world frame, m and m/s).
fn circle_target(p0: &Vector3<f64>, t: f64) -> Target {
    let w = 2.0 * PI / PERIOD;
    let (s, c) = (w * t).sin_cos();
    let centre = p0 + Vector3::new(0.0, 0.0, RADIUS);
    let position = centre + RADIUS * Vector3::new(0.0, s, -c);
    let velocity = RADIUS * w * Vector3::new(0.0, c, s);
    Target::at(position).with_velocity(velocity)
}

/// Stand-in for a perception stack: the measured centre of the ball (world,
/// m) and its velocity (world, m/s) at time t. The ball starts level with the
/// circle's centre, 30 cm to its left (+y), and drifts towards it at 8 cm/s.
fn perceive_ball(p0: &Vector3<f64>, t: f64) -> (Vector3<f64>, Vector3<f64>) {
    let velocity = Vector3::new(0.0, -0.08, 0.0);
    let start = p0 + Vector3::new(0.0, 0.3, RADIUS);
    (start + velocity * t, velocity)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let robot = tandem::load_robot("frankie")?;
    // q = (x, y, θ, q1..q7), m and rad: the Panda's "ready" posture.
    let mut q = vec![0.0, 0.0, 0.0, 0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
    let mut q_next = vec![0.0; robot.nq()];

    let mut kin = Kinematics::new(&robot);
    kin.update(&q)?;
    let p0 = kin.ee_pose().translation.vector;

    let stopping = 0.03; // m
    let mut qp = QpController::builder(&robot)
        .task(Task::new(TaskRows::Position, &[5.0], 5.0)?) // gain 5 1/s
        .soft_task(true)
        .joint_limit_dampers(0.2, 0.02, 1.0) // rad, rad, 1/s
        .obstacle_dampers(0.25, stopping, 1.0) // m, m, 1/s
        .build()?;

    let (c, v) = perceive_ball(&p0, 0.0);
    let ball = Obstacle::new(
        "ball",
        ObstacleShape::Ball { radius: BALL_RADIUS },
        Transform::translation(c.x, c.y, c.z),
    )
    .with_velocity(v);
    let ball = qp.world_mut().add(ball)?;

    let mut cycle_us = Vec::with_capacity(CYCLES);
    let mut status_counts: BTreeMap<&'static str, usize> = BTreeMap::new();
    let mut min_distance = f64::INFINITY;
    let mut max_error: f64 = 0.0;

    for k in 0..CYCLES {
        let t = k as f64 * DT;

        // 1. Obstacles from perception.
        let (c, v) = perceive_ball(&p0, t);
        let world = qp.world_mut();
        world.set_pose(ball, Transform::translation(c.x, c.y, c.z))?;
        world.set_velocity(ball, v)?;

        // 2. The target of this cycle.
        let target = circle_target(&p0, t);

        // 3. One control cycle: evaluate and commit.
        let start = Instant::now();
        let cmd = qp.step(&q, &target)?;
        cycle_us.push(start.elapsed().as_secs_f64() * 1e6);

        if let Some(i) = cmd.u.iter().position(|u| !u.is_finite()) {
            return Err(format!("t = {t:.3} s: u[{i}] = {} is not finite", cmd.u[i]).into());
        }
        if cmd.status.is_safe_stop() {
            return Err(format!("t = {t:.3} s: safe stop ({})", cmd.status.name()).into());
        }
        *status_counts.entry(cmd.status.name()).or_default() += 1;
        max_error = max_error.max(cmd.diagnostics.error_norm);
        if let Some(d) = cmd.diagnostics.min_distance {
            min_distance = min_distance.min(d);
        }

        // 4. The plant: u held over the period (zero-order hold).
        robot.integrate(&q, &cmd.u, DT, &mut q_next)?;
        std::mem::swap(&mut q, &mut q_next);
    }

    // Tracking error at the end, against the target of the next cycle.
    kin.update(&q)?;
    let t_end = CYCLES as f64 * DT;
    let error = (kin.ee_pose().translation.vector - circle_target(&p0, t_end).position).norm();

    println!("{CYCLES} cycles of {} ms ({t_end} s simulated)", DT * 1e3);
    println!(
        "cycle time (wall clock, µs): p50 {:.1}, p90 {:.1}, p99 {:.1}, max {:.1}",
        percentile(&mut cycle_us, 0.5),
        percentile(&mut cycle_us, 0.9),
        percentile(&mut cycle_us, 0.99),
        cycle_us[cycle_us.len() - 1]
    );
    // While the ball is within the dampers' influence distance they slow the
    // links that approach it, and the soft task lets the hand lag the circle.
    println!(
        "tracking error ‖p_E − p*‖: max {:.3} mm, final {:.3} mm",
        max_error * 1e3,
        error * 1e3
    );
    println!("minimum distance (all pairs): {min_distance:.4} m (dampers' stopping distance {stopping} m)");
    println!("status counts:");
    for (status, n) in &status_counts {
        println!("  {status:<24} {n}");
    }
    Ok(())
}
