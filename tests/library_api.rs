//! The library as used inside a control loop: per-cycle targets, the world
//! as an input (obstacle handles), builders with documented defaults and
//! named errors, typed statuses and the stuck report.

#[path = "support/counting_alloc.rs"]
mod counting_alloc;

use nalgebra::Vector3;
use tandem::collision::{CollisionWorld, Obstacle, ObstacleId, ObstacleShape};
use tandem::control::{
    Backend, ControlStatus, Controller, DEFAULT_OBSTACLE_ROWS, DecomposedBuilder, DecomposedController, PinvController,
    PinvSettings, PseudoInverse, QpController, QpSettings, StuckDetection, Target,
};
use tandem::kinematics::TaskRows;
use tandem::problem::Scenario;
use tandem::task::Task;
use tandem::{Error, Kinematics, Transform, load_robot};

fn problems() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("problems")
}

fn at(x: f64, y: f64, z: f64) -> Transform {
    Transform::translation(x, y, z)
}

fn planar_task() -> Task {
    Task::new(TaskRows::PlanarPosition, &[2.0], 2.0).unwrap()
}

/// The invalid parameter's name, or panics.
fn param_name<T: std::fmt::Debug>(r: tandem::Result<T>) -> String {
    match r.unwrap_err() {
        Error::InvalidParameter { name, .. } => name,
        Error::DimensionMismatch { what, .. } => what,
        other => panic!("expected a named parameter error, got {other}"),
    }
}

#[test]
fn a_streamed_target_sequence_gives_the_same_run_as_the_trajectory_follower() {
    // Q2 (QP, dampers, ZOH): the simulator follows the trajectory; a robot
    // loop gets the same targets as a pre-computed stream, one per cycle.
    let s = Scenario::from_file(problems().join("qp_q2_obstacle.toml")).unwrap();
    let mut follower = s.controller().unwrap();
    let mut monitor = s.monitor().unwrap();
    let rows = tandem::sim::simulate(
        follower.as_mut(),
        &mut s.reference.clone(),
        &mut monitor,
        &s.q0,
        &s.simulation,
        &mut |_| {},
    )
    .unwrap()
    .rows;
    let dt = s.simulation.dt;
    let stream: Vec<Target> = (0..rows.len()).map(|k| s.reference.sample(k as f64 * dt)).collect();
    let mut robot_loop = s.controller().unwrap();
    let mut q = s.q0.clone();
    let mut next = q.clone();
    let mut worst: f64 = 0.0;
    for (k, target) in stream.iter().enumerate() {
        worst = worst.max(q.iter().zip(&rows[k].q).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max));
        let cmd = robot_loop.step(&q, target).unwrap();
        let du = cmd
            .u
            .iter()
            .zip(&rows[k].u)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(du <= 1e-12, "step {k}: |Δu| = {du:e}");
        s.robot.integrate(&q, &cmd.u, dt, &mut next).unwrap();
        q.copy_from_slice(&next);
    }
    assert!(rows.len() > 2000, "{} rows", rows.len());
    assert!(worst <= 1e-12, "max |Δq| = {worst:e}");
}

#[test]
fn a_target_that_jumps_gives_a_command_within_the_bounds() {
    let robot = load_robot("pmm2r").unwrap();
    let mut qp = QpController::builder(&robot)
        .task(planar_task())
        .soft_task(true)
        .build()
        .unwrap();
    let bounds = qp.settings().velocity.clone();
    let q = vec![0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_4, std::f64::consts::FRAC_PI_2];
    let mut kin = Kinematics::new(&robot);
    kin.update(&q).unwrap();
    let p = kin.ee_pose().translation.vector;
    for (jump, feed_forward) in [(0.0, 0.0), (1.0, 0.0), (-3.0, 2.0), (50.0, -40.0)] {
        let target =
            Target::at(p + Vector3::new(jump, 0.5 * jump, 0.0)).with_velocity(Vector3::new(feed_forward, 0.0, 0.0));
        let cmd = qp.step(&q, &target).unwrap();
        assert_eq!(cmd.status, ControlStatus::Solved, "jump {jump}");
        for (i, u) in cmd.u.iter().enumerate() {
            assert!(
                *u <= bounds.upper[i] + 1e-9 && *u >= bounds.lower[i] - 1e-9,
                "jump {jump}: u[{i}] = {u} outside [{}, {}]",
                bounds.lower[i],
                bounds.upper[i]
            );
        }
        if jump != 0.0 {
            // The bounds bind: the jump is not followed at once.
            assert!(cmd.u.iter().zip(&bounds.upper).any(|(u, b)| (u.abs() - b).abs() < 1e-6));
        }
    }
    // A non-finite target is misuse: an error, not a command.
    let bad = Target::at(Vector3::new(f64::NAN, 0.0, 0.0));
    assert!(matches!(qp.step(&q, &bad), Err(Error::NonFinite { .. })));
    let mut skew = Target::at(p);
    skew.rotation[(0, 1)] = 0.5;
    assert_eq!(param_name(qp.step(&q, &skew).map(|_| ())), "target.rotation");
}

/// The closest distance of the robot at q to one ball, by a world of its own.
fn independent_distance(robot: &tandem::MobileManipulator, q: &[f64], ball: &Obstacle) -> f64 {
    let mut world = CollisionWorld::new(robot, vec![ball.clone()]).unwrap();
    let mut kin = Kinematics::new(robot);
    kin.update(q).unwrap();
    world.update(&kin).unwrap();
    world
        .reports()
        .iter()
        .filter(|r| matches!(r.target, tandem::collision::PairTarget::Obstacle(_)))
        .map(|r| r.distance)
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn obstacles_added_moved_and_removed_during_a_run_are_followed_with_a_fixed_pattern_and_no_allocation() {
    let s = Scenario::from_file(problems().join("qp_q2_obstacle.toml")).unwrap();
    let robot = &s.robot;
    // Dampers and an empty world: valid, with the default number of rows.
    let mut qp = QpController::builder(robot)
        .task(s.task.clone())
        .soft_task(true)
        .obstacle_dampers(0.3, 0.1, 1.0)
        .build()
        .unwrap();
    assert_eq!(qp.world().n_obstacles(), 0);
    let n_rows = qp.n_inequalities();
    let self_pairs = qp.world().n_pairs();
    let dt = s.simulation.dt;
    let mut q = s.q0.clone();
    let mut next = q.clone();
    let mut id: Option<ObstacleId> = None;
    let mut ball = Obstacle::new("seen", ObstacleShape::Ball { radius: 0.1 }, at(0.0, 0.0, 0.0));
    let (mut moved_cycles, mut moved_allocations, mut near_cycles) = (0, 0, 0);
    let mut d_min = f64::INFINITY;
    let mut protected = false;
    for k in 0..700 {
        let t = k as f64 * dt;
        let target = s.reference.sample(t);
        // "Perception": a ball appears at step 100 ahead of the EE, drifts
        // towards the path while the robot passes, and is lost at step 600.
        let seen = (100..600).contains(&k);
        let pose = at(0.6, 0.3 + 0.0004 * (k as f64 - 100.0), 0.0);
        let allocations = counting_alloc::allocations();
        if seen {
            ball.pose = pose;
            match id {
                None => id = Some(qp.world_mut().add(ball.clone()).unwrap()),
                Some(h) => {
                    qp.world_mut().set_pose(h, pose).unwrap();
                    qp.world_mut().set_velocity(h, Vector3::new(0.0, 0.04, 0.0)).unwrap();
                }
            }
        } else if let Some(h) = id.take() {
            let removed = qp.world_mut().remove(h).unwrap();
            assert_eq!(removed.name, "seen");
            assert!(matches!(
                qp.world_mut().set_pose(h, pose),
                Err(Error::UnknownObstacle { .. })
            ));
        }
        let status = qp.step(&q, &target).unwrap().status;
        // Cycles that only move the obstacle allocate nothing (adding it
        // builds its shape and pair reports).
        if seen && k > 100 {
            moved_cycles += 1;
            moved_allocations += counting_alloc::allocations() - allocations;
        }
        let u = qp.last_command().u.clone();
        assert_eq!(qp.n_inequalities(), n_rows, "the row pattern is fixed (step {k})");
        assert!(matches!(status, ControlStatus::Solved), "step {k}: {status}");
        if seen {
            assert_eq!(qp.world().n_pairs(), self_pairs + qp.world().bodies().len());
            let d = independent_distance(robot, &q, &ball);
            let mine = qp
                .world()
                .reports()
                .iter()
                .filter(|r| matches!(r.target, tandem::collision::PairTarget::Obstacle(_)))
                .map(|r| r.distance)
                .fold(f64::INFINITY, f64::min);
            // The reports hold the pairs within the broad-phase cutoff,
            // exactly; the minimum distance is exact below the cutoff and a
            // lower bound above it.
            let cutoff = qp.world().cutoff();
            assert!(cutoff >= tandem::control::EXACT_DISTANCE_REACH);
            if d <= cutoff {
                assert!((d - mine).abs() <= 1e-12, "step {k}: {mine} vs {d}");
                assert!((qp.world().min_distance().unwrap() - d).abs() <= 1e-12);
            } else {
                assert!(mine == f64::INFINITY, "step {k}: a report at {mine} beyond the cutoff");
                assert!(
                    qp.world().min_distance().unwrap() <= d + 1e-12,
                    "step {k}: {mine} vs {d}"
                );
            }
            // From the first cycle at or beyond d_s on, the dampers keep the
            // distance there (a ball that appears closer is left first).
            protected |= d >= 0.1;
            if protected {
                d_min = d_min.min(d);
            }
            if d < 0.3 {
                near_cycles += 1;
                assert!(qp.active_dampers() > 0, "step {k}: d = {d} < d_i and no active row");
            }
        } else {
            assert_eq!(qp.world().n_pairs(), self_pairs);
            assert!(qp.world().reports().len() <= self_pairs);
            assert_eq!(qp.world().n_obstacles(), 0);
        }
        s.robot.integrate(&q, &u, dt, &mut next).unwrap();
        q.copy_from_slice(&next);
    }
    assert!(
        near_cycles > 20,
        "the ball must come within the influence distance ({near_cycles} cycles)"
    );
    assert!(protected && d_min >= 0.1 - 1e-3, "d_min = {d_min} below d_s");
    assert!(moved_cycles > 400);
    assert_eq!(
        moved_allocations, 0,
        "allocations over {moved_cycles} cycles that moved the obstacle"
    );
    assert_eq!(n_rows, qp.n_inequalities());
    let _ = DEFAULT_OBSTACLE_ROWS;
}

#[test]
fn the_number_of_obstacle_rows_does_not_depend_on_the_world_at_build() {
    let robot = load_robot("pmm2r").unwrap();
    let plain = QpController::builder(&robot).task(planar_task()).build().unwrap();
    let with = QpController::builder(&robot)
        .task(planar_task())
        .obstacle_dampers(0.3, 0.1, 1.0)
        .build()
        .unwrap();
    assert_eq!(with.n_inequalities(), plain.n_inequalities() + DEFAULT_OBSTACLE_ROWS);
    let capped = QpController::builder(&robot)
        .task(planar_task())
        .obstacle_dampers(0.3, 0.1, 1.0)
        .obstacle_rows(3)
        .build()
        .unwrap();
    assert_eq!(capped.n_inequalities(), plain.n_inequalities() + 3);
    // With the next-step check, its correction rows follow.
    let checked = QpController::builder(&robot)
        .task(planar_task())
        .obstacle_dampers(0.3, 0.1, 1.0)
        .control_period(0.01)
        .build()
        .unwrap();
    assert_eq!(
        checked.n_inequalities(),
        plain.n_inequalities() + DEFAULT_OBSTACLE_ROWS + tandem::control::PREDICTION_ROWS
    );
    // Few or many pairs at construction: the same k rows.
    let balls = |n: usize| -> Vec<Obstacle> {
        (0..n)
            .map(|i| {
                Obstacle::new(
                    format!("b{i}"),
                    ObstacleShape::Ball { radius: 0.05 },
                    at(2.0 + 0.2 * i as f64, 3.0, 0.0),
                )
            })
            .collect()
    };
    for n in [2, 40] {
        let qp = QpController::builder(&robot)
            .task(planar_task())
            .obstacles(balls(n))
            .obstacle_dampers(0.3, 0.1, 1.0)
            .build()
            .unwrap();
        assert_eq!(
            qp.n_inequalities(),
            plain.n_inequalities() + DEFAULT_OBSTACLE_ROWS,
            "{n} balls"
        );
    }
}

#[test]
fn with_more_pairs_than_rows_the_rows_hold_the_closest_pairs() {
    let robot = load_robot("pmm2r").unwrap();
    let q = vec![0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_4, std::f64::consts::FRAC_PI_2];
    let balls: Vec<Obstacle> = (0..6)
        .map(|i| {
            let a = i as f64;
            Obstacle::new(
                format!("b{i}"),
                ObstacleShape::Ball { radius: 0.05 },
                at(0.3 + 0.1 * a, 0.35 + 0.03 * a, 0.0),
            )
        })
        .collect();
    let mut qp = QpController::builder(&robot)
        .task(planar_task())
        .obstacles(balls)
        .obstacle_dampers(2.0, 0.01, 1.0)
        .obstacle_rows(2)
        .build()
        .unwrap();
    let mut kin = Kinematics::new(&robot);
    kin.update(&q).unwrap();
    let target = Target::at(kin.ee_pose().translation.vector);
    qp.step(&q, &target).unwrap();
    let (g, h) = qp.inequalities();
    let mut d: Vec<f64> = qp.world().reports().iter().map(|r| r.distance).collect();
    d.sort_by(f64::total_cmp);
    // The last two rows are the obstacle rows: h = ξ(d − d_s)/(d_i − d_s) + offset.
    let n = h.len();
    for (slot, want) in d.iter().take(2).enumerate() {
        let h_want = (want - 0.01) / (2.0 - 0.01);
        assert!(
            (h[n - 2 + slot] - h_want).abs() < 1e-12,
            "row {slot}: {} vs {h_want}",
            h[n - 2 + slot]
        );
        assert!(g.row(n - 2 + slot).iter().any(|v| *v != 0.0));
    }
}

#[test]
fn the_qp_builder_defaults_are_the_documented_ones() {
    for name in ["pmm2r", "frankie", "omni_panda", "car_panda"] {
        let robot = load_robot(name).unwrap();
        let b = QpController::builder(&robot);
        let s = b.current_settings().clone();
        assert_eq!(s, QpSettings::for_robot(&robot), "{name}");
        assert!(!s.soft_task);
        assert_eq!(s.slack_weight, 1e6);
        assert!(s.weights.iter().all(|w| *w == 1.0));
        let (lo, hi) = robot.eta_bounds();
        assert_eq!(&s.velocity.lower[..lo.len()], &lo[..]);
        assert_eq!(&s.velocity.upper[..hi.len()], &hi[..]);
        assert!(s.joint_limits.is_none() && s.obstacles.is_none() && s.acceleration.is_none());
        assert_eq!(s.solver.backend, Backend::ActiveSet);
        assert_eq!(
            (s.solver.tol_gap_abs, s.solver.tol_gap_rel, s.solver.tol_feas),
            (1e-10, 1e-10, 1e-10)
        );
        assert_eq!(s.solver.max_iter, 100);
        assert_eq!(s.fallback_damping, 0.05);
        assert_eq!(
            s.stuck,
            StuckDetection {
                window: 100,
                min_decrease: 0.01,
                min_error: 1e-3
            }
        );
        let qp = b.build().unwrap();
        // The default task: the EE position, gain 1 1/s (planar for pmm2r).
        let rows = qp.tracking().task().rows();
        let want = if name == "pmm2r" {
            TaskRows::PlanarPosition
        } else {
            TaskRows::Position
        };
        assert_eq!(rows, want, "{name}");
        assert_eq!(qp.tracking().task().min_gain(), 1.0);
        assert_eq!(qp.tracking().task().max_gain(), 1.0);
    }
}

#[test]
fn the_pinv_and_decomposed_builder_defaults_are_the_documented_ones() {
    let robot = load_robot("frankie").unwrap();
    let pinv = PinvController::builder(&robot).build().unwrap();
    assert_eq!(pinv.tracking().task().rows(), TaskRows::Position);
    assert_eq!(pinv.world().n_obstacles(), 0);
    let explicit = PinvController::builder(&robot)
        .pseudo_inverse(PseudoInverse::Exact)
        .null_space_norm_max(PinvSettings::DEFAULT_NULL_SPACE_NORM_MAX)
        .build()
        .unwrap();
    let q = vec![0.0; robot.nq()];
    let mut a = pinv;
    let mut b = explicit;
    let target = Target::at(Vector3::new(0.5, 0.1, 0.8));
    assert_eq!(a.step(&q, &target).unwrap().u, b.step(&q, &target).unwrap().u);

    let d = DecomposedController::builder(&robot).build().unwrap();
    let tf = d.tracker();
    assert_eq!(tf.name(), "transverse");
    assert_eq!(d.planner().heading, tandem::control::HeadingLaw::Tangent);
    assert_eq!(d.state(), &[0.0]);
    let explicit = DecomposedController::builder(&robot)
        .transverse(
            DecomposedBuilder::DEFAULT_EPS1,
            DecomposedBuilder::DEFAULT_EPS2,
            [1.0; 3],
        )
        .preferred_arm(
            robot
                .arm()
                .joints()
                .iter()
                .map(|j| 0.0f64.clamp(j.limits.min, j.limits.max))
                .collect(),
        )
        .centring_gain(0.0)
        .alpha0(0.0)
        .build()
        .unwrap();
    assert_eq!(d.planner().r0, explicit.planner().r0);
    let mut d = d;
    let mut e = explicit;
    assert_eq!(d.step(&q, &target).unwrap().u, e.step(&q, &target).unwrap().u);
}

#[test]
fn every_invalid_builder_value_is_an_error_naming_it() {
    let robot = load_robot("frankie").unwrap();
    let nu = robot.n_u();
    let qp = || QpController::builder(&robot);
    let cases: Vec<(&str, tandem::Result<QpController>)> = vec![
        ("controller.slack_weight", qp().slack_weight(-1.0).build()),
        ("controller.slack_weight", qp().slack_weight(f64::NAN).build()),
        ("controller.weights", qp().weights(vec![1.0; nu - 1]).build()),
        ("controller.weights", qp().weights(vec![0.0; nu]).build()),
        (
            "controller.velocity[0]",
            qp().velocity_bounds(vec![0.1; nu], vec![1.0; nu]).build(),
        ),
        (
            "controller.velocity lower bounds",
            qp().velocity_bounds(vec![-1.0; 2], vec![1.0; nu]).build(),
        ),
        ("controller.wheel_speed_max", qp().wheel_speed_max(Some(0.0)).build()),
        (
            "controller.joint_limits",
            qp().joint_limit_dampers(0.1, 0.2, 1.0).build(),
        ),
        (
            "controller.joint_limits.gain",
            qp().joint_limit_dampers(0.3, 0.1, -1.0).build(),
        ),
        (
            "controller.obstacle_dampers",
            qp().obstacle_dampers(0.1, 0.2, 1.0).build(),
        ),
        (
            "controller.obstacle_dampers.gain",
            qp().obstacle_dampers(0.3, 0.1, 0.0).build(),
        ),
        (
            "controller.obstacle_dampers.max_rows",
            qp().obstacle_dampers(0.3, 0.1, 1.0).obstacle_rows(0).build(),
        ),
        ("controller.obstacle_dampers", qp().obstacle_rows(4).build()),
        (
            "controller.acceleration_max",
            qp().acceleration_limit(vec![1.0; nu + 1], 0.01).build(),
        ),
        (
            "controller.acceleration_max",
            qp().acceleration_limit(vec![-1.0; nu], 0.01).build(),
        ),
        (
            "controller.acceleration period",
            qp().acceleration_limit(vec![1.0; nu], 0.0).build(),
        ),
        (
            "controller.fallback_damping",
            qp().fallback_damping(f64::INFINITY).build(),
        ),
        (
            "controller.solver.max_iter",
            qp().solver(tandem::control::SolverSettings {
                max_iter: 0,
                ..Default::default()
            })
            .build(),
        ),
        (
            "controller.solver.tol_feas",
            qp().solver(tandem::control::SolverSettings {
                tol_feas: -1.0,
                ..Default::default()
            })
            .build(),
        ),
        (
            "controller.stuck.window",
            qp().stuck_detection(StuckDetection {
                window: 0,
                ..Default::default()
            })
            .build(),
        ),
        (
            "controller.stuck.min_decrease",
            qp().stuck_detection(StuckDetection {
                min_decrease: 1.0,
                ..Default::default()
            })
            .build(),
        ),
        (
            "controller.stuck.min_error",
            qp().stuck_detection(StuckDetection {
                min_error: f64::NAN,
                ..Default::default()
            })
            .build(),
        ),
    ];
    for (want, r) in cases {
        assert_eq!(param_name(r), want);
    }
    let pmm2r = load_robot("pmm2r").unwrap();
    assert_eq!(
        param_name(
            QpController::builder(&pmm2r)
                .task(Task::new(TaskRows::Pose, &[1.0], 1.0).unwrap())
                .build()
        ),
        "task"
    );
    // The pseudo-inverse law.
    assert_eq!(
        param_name(PinvController::builder(&robot).null_space_norm_max(0.0).build()),
        "controller.null_space_norm_max"
    );
    assert_eq!(
        param_name(
            PinvController::builder(&robot)
                .pseudo_inverse(PseudoInverse::Damped { mu: -1.0 })
                .build()
        ),
        "controller.pseudo_inverse"
    );
    // The decomposition.
    let dec = || DecomposedController::builder(&robot);
    assert_eq!(
        param_name(dec().transverse(0.0, 0.3, [1.0; 3]).build()),
        "controller.eps1"
    );
    assert_eq!(
        param_name(dec().transverse(0.1, 2.0, [1.0; 3]).build()),
        "controller.eps2"
    );
    assert_eq!(
        param_name(dec().transverse(0.1, 0.3, [1.0, 0.0, 1.0]).build()),
        "controller.gain_k"
    );
    assert_eq!(
        param_name(dec().feasible_tracker([1.0, -1.0, 1.0]).build()),
        "controller.gain_k[1]"
    );
    assert_eq!(
        param_name(dec().centring_gain(-1.0).build()),
        "controller.centring_gain"
    );
    assert_eq!(param_name(dec().alpha0(f64::NAN).build()), "controller.alpha0");
    assert_eq!(
        param_name(dec().preferred_arm(vec![0.0; 3]).build()),
        "controller.preferred_arm"
    );
    assert_eq!(
        param_name(
            dec()
                .heading(tandem::control::HeadingLaw::Facing {
                    point: [1.0, 0.0],
                    min_distance: 0.0
                })
                .build()
        ),
        "controller.heading.min_distance"
    );
    let omni = load_robot("omni_panda").unwrap();
    assert_eq!(
        param_name(DecomposedController::builder(&omni).build()),
        "controller.kind"
    );
}

#[test]
fn a_qp_blocked_by_an_obstacle_reports_stuck_and_a_free_one_does_not() {
    let robot = load_robot("pmm2r").unwrap();
    let q0 = vec![0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_4, std::f64::consts::FRAC_PI_2];
    let mut kin = Kinematics::new(&robot);
    kin.update(&q0).unwrap();
    let p = kin.ee_pose().translation.vector;
    // A target 1.5 m ahead along x; a wall between the robot and it.
    let target = Target::at(p + Vector3::new(1.5, 0.0, 0.0));
    let wall = Obstacle::new(
        "wall",
        ObstacleShape::Cuboid {
            half_extents: [0.05, 3.0, 1.0],
        },
        at(p.x + 0.6, 0.0, 0.0),
    );
    let run = |obstacles: Vec<Obstacle>| {
        let mut qp = QpController::builder(&robot)
            .task(planar_task())
            .soft_task(true)
            .obstacles(obstacles)
            .obstacle_dampers(0.3, 0.05, 1.0)
            .build()
            .unwrap();
        let (mut q, mut next) = (q0.clone(), q0.clone());
        let mut first_stuck = None;
        let mut last = false;
        for k in 0..800 {
            let cmd = qp.step(&q, &target).unwrap();
            last = cmd.diagnostics.stuck;
            if last && first_stuck.is_none() {
                first_stuck = Some(k);
            }
            let u = cmd.u.clone();
            robot.integrate(&q, &u, 0.01, &mut next).unwrap();
            q.copy_from_slice(&next);
        }
        (first_stuck, last, qp.last_command().diagnostics.error_norm)
    };
    let (first, last, e) = run(vec![wall]);
    assert!(last, "blocked: not stuck at the end (‖e‖ = {e})");
    // Not before a whole window (100 steps) of history exists.
    assert!(first.unwrap() >= 100, "{first:?}");
    assert!(e > 0.3, "the wall keeps the EE away: ‖e‖ = {e}");
    let (first, last, e) = run(vec![]);
    assert!(
        first.is_none() && !last,
        "free: reported stuck at {first:?} (‖e‖ = {e})"
    );
    assert!(e < 1e-3);
}

#[test]
fn statuses_are_typed_values_that_display_their_names() {
    assert_eq!(ControlStatus::Solved.to_string(), "solved");
    assert_eq!(ControlStatus::Feasible.to_string(), "feasible_uncertified");
    let s = ControlStatus::FellBack {
        fallback: tandem::control::Fallback::BoxOnly,
        reason: tandem::control::QpFailure::Solver(tandem::control::SolverFailure::MaxIterations),
        unmet: tandem::control::RowKinds {
            obstacles: true,
            ..Default::default()
        },
    };
    assert_eq!(
        s.to_string(),
        "fallback_box_only (Clarabel: MaxIterations; unmet: obstacles)"
    );
    let copy = s;
    assert_eq!(copy, s);
}
