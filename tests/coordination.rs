//! The task and limit contract of the QP: user tasks and rows, platform,
//! heading, posture and planner tasks, strict priorities, and the shipped QP
//! scenarios expressed through the contract.

use nalgebra::Vector3;
use tandem::control::contract::{CycleContext, Priorities, QpLimit, QpTask};
use tandem::control::limits::{JointDamperLimit, ObstacleDamperLimit, VelocityBoxLimit, WheelSpeedLimit};
use tandem::control::tasks::{PlatformPoseTask, PlatformRows, PostureTask};
use tandem::control::{ControlStatus, Controller, QpController, Target, VelocityBounds};
use tandem::kinematics::TaskRows;
use tandem::problem::Scenario;
use tandem::task::Task;
use tandem::{Kinematics, load_robot};

fn problems() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("problems")
}

const Q_PMM2R: [f64; 5] = [0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_4, std::f64::consts::FRAC_PI_2];

fn ee(robot: &tandem::MobileManipulator, q: &[f64]) -> Vector3<f64> {
    let mut kin = Kinematics::new(robot);
    kin.update(q).unwrap();
    kin.ee_pose().translation.vector
}

/// A user task: the first arm joint's rate towards a set value (rad/s).
#[derive(Debug)]
struct JointRate {
    rate: f64,
}

impl QpTask for JointRate {
    fn name(&self) -> &str {
        "joint_rate"
    }
    fn dim(&self) -> usize {
        1
    }
    fn gain(&self) -> f64 {
        0.0
    }
    fn weight(&self) -> f64 {
        1e3
    }
    fn evaluate(&mut self, ctx: &CycleContext, _e: &mut [f64], j: &mut [f64], v: &mut [f64]) -> tandem::Result<()> {
        j[ctx.robot.platform().mobility()] = 1.0;
        v[0] = self.rate;
        Ok(())
    }
}

/// A user limit: the platform's forward speed at most `max` (m/s), and a
/// row that never applies.
#[derive(Debug)]
struct SpeedCap {
    max: f64,
}

impl QpLimit for SpeedCap {
    fn name(&self) -> &str {
        "speed_cap"
    }
    fn rows(&self) -> usize {
        2
    }
    fn fill(&mut self, _ctx: &CycleContext, g: &mut [f64], h: &mut [f64]) -> tandem::Result<()> {
        g.iter_mut().for_each(|v| *v = 0.0);
        g[0] = 1.0;
        h[0] = self.max;
        h[1] = f64::INFINITY;
        Ok(())
    }
}

#[test]
fn a_user_task_changes_the_command_and_is_met_where_the_redundancy_allows() {
    let robot = load_robot("pmm2r").unwrap();
    let task = || Task::new(TaskRows::PlanarPosition, &[2.0], 2.0).unwrap();
    let p = ee(&robot, &Q_PMM2R);
    let target = Target::at(p + Vector3::new(0.05, 0.0, 0.0)).with_velocity(Vector3::new(0.05, 0.0, 0.0));
    let mut plain = QpController::builder(&robot).task(task()).build().unwrap();
    let mut with = QpController::builder(&robot)
        .task(task())
        .add_task(JointRate { rate: 0.3 })
        .build()
        .unwrap();
    let a = plain.step(&Q_PMM2R, &target).unwrap().clone();
    let b = with.step(&Q_PMM2R, &target).unwrap().clone();
    assert_eq!(b.status, ControlStatus::Solved);
    // The hard EE task still holds: the same EE velocity.
    let jt = with.tracking().task_jacobian().clone();
    for i in 0..2 {
        let va: f64 = (0..4).map(|c| jt[(i, c)] * a.u[c]).sum();
        let vb: f64 = (0..4).map(|c| jt[(i, c)] * b.u[c]).sum();
        assert!((va - vb).abs() < 1e-9, "EE row {i}: {va} vs {vb}");
    }
    // q̇1 follows the user task (weight 1e3 against Q = I), plain does not.
    assert!((b.u[2] - 0.3).abs() < 1e-2, "q̇1 = {}", b.u[2]);
    assert!((a.u[2] - 0.3).abs() > 0.1, "plain q̇1 = {}", a.u[2]);
    assert_eq!(b.task_errors.len(), 1);
}

#[test]
fn a_user_limit_row_holds_binds_and_is_certified() {
    let robot = load_robot("pmm2r").unwrap();
    let task = || Task::new(TaskRows::PlanarPosition, &[2.0], 2.0).unwrap();
    let p = ee(&robot, &Q_PMM2R);
    // A fast target straight ahead: the platform wants to drive forward.
    let target = Target::at(p + Vector3::new(0.3, 0.0, 0.0)).with_velocity(Vector3::new(0.4, 0.0, 0.0));
    let mut plain = QpController::builder(&robot)
        .task(task())
        .soft_task(true)
        .build()
        .unwrap();
    let v_free = plain.step(&Q_PMM2R, &target).unwrap().u[0];
    assert!(v_free > 0.1, "v = {v_free}");
    let mut capped = QpController::builder(&robot)
        .task(task())
        .soft_task(true)
        .add_limit(SpeedCap { max: 0.05 })
        .build()
        .unwrap();
    assert_eq!(capped.n_inequalities(), plain.n_inequalities() + 2);
    let cmd = capped.step(&Q_PMM2R, &target).unwrap().clone();
    assert_eq!(cmd.status, ControlStatus::Solved);
    assert!((cmd.u[0] - 0.05).abs() < 1e-9, "the cap binds: v = {}", cmd.u[0]);
    let cert = cmd.diagnostics.certificate.unwrap();
    assert!(cert.certified(), "{cert:?}");
    // The row is in the QP the certificate checked.
    let (g, h) = capped.inequalities();
    let n = h.len();
    assert_eq!((g[(n - 2, 0)], h[n - 2]), (1.0, 0.05));
    assert_eq!((g.row(n - 1).iter().all(|v| *v == 0.0), h[n - 1]), (true, 1.0));
    // A limit that writes NaN is an error naming it, not a command.
    #[derive(Debug)]
    struct Broken;
    impl QpLimit for Broken {
        fn name(&self) -> &str {
            "broken"
        }
        fn rows(&self) -> usize {
            1
        }
        fn fill(&mut self, _: &CycleContext, _: &mut [f64], h: &mut [f64]) -> tandem::Result<()> {
            h[0] = f64::NAN;
            Ok(())
        }
    }
    let mut broken = QpController::builder(&robot)
        .task(task())
        .add_limit(Broken)
        .build()
        .unwrap();
    let err = broken.step(&Q_PMM2R, &target).unwrap_err().to_string();
    assert!(err.contains("broken"), "{err}");
}

#[test]
fn a_heading_task_on_a_unicycle_commands_only_admissible_twists_and_turns_the_base() {
    let robot = load_robot("pmm2r").unwrap();
    let p = ee(&robot, &Q_PMM2R);
    let heading = PlatformPoseTask::new(&robot, PlatformRows::Heading, Vector3::new(0.0, 0.0, 0.6), 1.0, 10.0).unwrap();
    let mut qp = QpController::builder(&robot)
        .task(Task::new(TaskRows::PlanarPosition, &[2.0], 2.0).unwrap())
        .add_task(heading)
        .build()
        .unwrap();
    let target = Target::at(p);
    let (mut q, mut next) = (Q_PMM2R.to_vec(), Q_PMM2R.to_vec());
    let mut qdot = vec![0.0; robot.nq()];
    for _ in 0..600 {
        let u = qp.step(&q, &target).unwrap().u.clone();
        robot.qdot_into(&q, &u, &mut qdot).unwrap();
        let slip = robot.nonholonomic_residual(&q, &qdot).unwrap();
        assert!(slip <= 1e-12, "lateral velocity {slip}");
        robot.integrate(&q, &u, 0.01, &mut next).unwrap();
        q.copy_from_slice(&next);
    }
    assert!((q[2] - 0.6).abs() < 1e-2, "θ = {}", q[2]);
    assert!((ee(&robot, &q) - p).xy().norm() < 1e-6, "the EE stays");
}

#[test]
fn on_an_omnidirectional_base_the_heading_and_ee_tasks_are_met_together() {
    let robot = load_robot("omni_panda").unwrap();
    let mut q = vec![0.0; robot.nq()];
    // A bent arm away from its limits.
    for (i, v) in [0.0, -0.5, 0.0, -2.0, 0.0, 1.6, 0.8].iter().enumerate() {
        q[robot.arm_offset() + i] = *v;
    }
    let p = ee(&robot, &q);
    let goal = p + Vector3::new(0.4, 0.2, 0.0);
    let heading =
        PlatformPoseTask::new(&robot, PlatformRows::Heading, Vector3::new(0.0, 0.0, -0.8), 2.0, 10.0).unwrap();
    let mut qp = QpController::builder(&robot)
        .task(Task::new(TaskRows::Position, &[2.0], 2.0).unwrap())
        .soft_task(true)
        .add_task(heading)
        .build()
        .unwrap();
    let target = Target::at(goal);
    let mut next = q.clone();
    for _ in 0..800 {
        let u = qp.step(&q, &target).unwrap().u.clone();
        robot.integrate(&q, &u, 0.01, &mut next).unwrap();
        q.copy_from_slice(&next);
    }
    let e = (ee(&robot, &q) - goal).norm();
    assert!(e < 1e-3, "EE error {e}");
    assert!((q[2] + 0.8).abs() < 1e-3, "θ = {}", q[2]);
    assert!(qp.last_command().task_errors[0] < 1e-3);
}

#[test]
fn strict_priorities_keep_the_first_level_error_of_the_first_level_alone() {
    let robot = load_robot("pmm2r").unwrap();
    let p = ee(&robot, &Q_PMM2R);
    let task = || Task::new(TaskRows::PlanarPosition, &[2.0], 2.0).unwrap();
    // A moving target the EE can follow.
    let target = Target::at(p + Vector3::new(0.2, -0.1, 0.0)).with_velocity(Vector3::new(0.1, -0.05, 0.0));
    // A posture task, weighted like the EE task's slack, that conflicts
    // with what the EE task needs.
    let posture = || PostureTask::new(&robot, vec![-1.5, 2.5], 5.0, 1e6).unwrap();
    let mut alone = QpController::builder(&robot)
        .task(task())
        .soft_task(true)
        .build()
        .unwrap();
    let mut strict = QpController::builder(&robot)
        .task(task())
        .soft_task(true)
        .add_task(posture())
        .priorities(Priorities::Strict)
        .build()
        .unwrap();
    let mut weighted = QpController::builder(&robot)
        .task(task())
        .soft_task(true)
        .add_task(posture())
        .build()
        .unwrap();
    let (mut q, mut next) = (Q_PMM2R.to_vec(), Q_PMM2R.to_vec());
    let mut differs = 0;
    for k in 0..100 {
        let a = alone.step(&q, &target).unwrap().clone();
        let s = strict.step(&q, &target).unwrap().clone();
        let w = weighted.step(&q, &target).unwrap().clone();
        assert_eq!(s.status, ControlStatus::Solved, "step {k}");
        let jt = alone.tracking().task_jacobian().clone();
        let ee_rate = |u: &[f64]| [0, 1].map(|i| (0..4).map(|c| jt[(i, c)] * u[c]).sum::<f64>());
        let (ra, rs, rw) = (ee_rate(&a.u), ee_rate(&s.u), ee_rate(&w.u));
        for i in 0..2 {
            assert!((ra[i] - rs[i]).abs() < 1e-9, "step {k} row {i}: {} vs {}", ra[i], rs[i]);
        }
        if (ra[0] - rw[0]).abs() + (ra[1] - rw[1]).abs() > 1e-3 {
            differs += 1;
        }
        // Level 2 acts: the posture moves away from what level 1 alone does.
        if k == 0 {
            assert!((s.u[2] - a.u[2]).abs() + (s.u[3] - a.u[3]).abs() > 1e-3);
        }
        robot.integrate(&q, &a.u, 0.01, &mut next).unwrap();
        q.copy_from_slice(&next);
    }
    assert!(
        differs > 50,
        "the weighted tasks must conflict with the EE task ({differs} steps)"
    );
}

/// The scenario's QP rebuilt with its rows given as limits through the
/// contract (velocity box, wheel speeds, joint dampers, obstacle dampers),
/// no built-in rows.
fn through_the_contract(s: &Scenario) -> QpController {
    let settings = s.qp_settings().unwrap();
    let robot = &s.robot;
    let n_u = robot.n_u();
    let mut b = s
        .qp_builder()
        .unwrap()
        .velocity_bounds(vec![f64::NEG_INFINITY; n_u], vec![f64::INFINITY; n_u])
        .wheel_speed_max(None);
    let mut plain = settings.clone();
    plain.velocity = VelocityBounds {
        lower: vec![f64::NEG_INFINITY; n_u],
        upper: vec![f64::INFINITY; n_u],
    };
    plain.wheel_speed = None;
    plain.joint_limits = None;
    plain.obstacles = None;
    plain.acceleration = None;
    b = b.settings(plain);
    b = b.add_limit(VelocityBoxLimit::new(robot, settings.velocity.clone()).unwrap());
    if let Some(w) = settings.wheel_speed {
        b = b.add_limit(WheelSpeedLimit::new(robot, w.max).unwrap());
    }
    if let Some(j) = settings.joint_limits.clone() {
        b = b.add_limit(JointDamperLimit::new(robot, j).unwrap());
    }
    if let Some(o) = settings.obstacles {
        let k = o.max_rows.unwrap_or(tandem::control::DEFAULT_OBSTACLE_ROWS);
        b = b.add_limit(ObstacleDamperLimit::new(o, k).unwrap());
    }
    let mut qp = b.build().unwrap();
    if let Some(o) = settings.obstacles {
        // The manifold points as row candidates, as the built-in rows have.
        qp.world_mut().set_feature_reach(o.influence).unwrap();
    }
    qp
}

#[test]
fn the_shipped_qp_scenarios_have_the_same_outcome_through_the_contract() {
    for name in [
        "qp_q0_equivalence",
        "qp_q1_soft",
        "qp_q2_obstacle",
        "qp_q2b_dampers_only",
        "qp_q3_manipulability",
        "s2_omni_circle_qp",
    ] {
        let s = Scenario::from_file(problems().join(format!("{name}.toml"))).unwrap();
        let run = |c: &mut dyn Controller| {
            let mut m = s.monitor().unwrap();
            tandem::sim::simulate(c, &mut s.reference.clone(), &mut m, &s.q0, &s.simulation, &mut |_| {})
                .unwrap()
                .rows
        };
        // The next-step check and the acceleration limit are the built-in
        // rows' (the check's correction rows and the box tightened around
        // the previous command are not limits of the contract yet): both
        // sides without them.
        let mut settings = s.qp_settings().unwrap();
        settings.next_step = None;
        settings.acceleration = None;
        let built_in = run(&mut s.qp_controller_with(settings).unwrap());
        let contract = run(&mut through_the_contract(&s));
        assert_eq!(built_in.len(), contract.len(), "{name}");
        let mut du: f64 = 0.0;
        let mut dq: f64 = 0.0;
        for (a, b) in built_in.iter().zip(&contract) {
            assert_eq!(a.status, b.status, "{name} at t = {}", a.t);
            du = du.max(a.u.iter().zip(&b.u).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max));
            dq = dq.max(a.q.iter().zip(&b.q).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max));
        }
        assert!(du < 1e-7 && dq < 1e-7, "{name}: max |Δu| = {du:e}, max |Δq| = {dq:e}");
    }
}

/// Smallest robot–obstacle distance (self-collision pairs left out) along
/// logged configurations, by an independent world.
fn obstacle_clearance(s: &Scenario, rows: &[tandem::sim::LogRow]) -> f64 {
    let mut world = tandem::collision::CollisionWorld::new(&s.robot, s.obstacles.clone()).unwrap();
    let mut kin = Kinematics::new(&s.robot);
    let mut d = f64::INFINITY;
    for r in rows {
        kin.update(&r.q).unwrap();
        world.update(&kin).unwrap();
        for rep in world.reports() {
            if matches!(rep.target, tandem::collision::PairTarget::Obstacle(_)) {
                d = d.min(rep.distance);
            }
        }
    }
    d
}

#[test]
fn s1_coordinated_writes_the_whole_line_in_the_shipped_and_in_moved_rooms() {
    let text = std::fs::read_to_string(problems().join("s1_whiteboard_coordinated.toml")).unwrap();
    let table = "xyz = [0.3, 0.1, 0.375]";
    assert!(text.contains(table));
    for (dx, dy) in [
        (0.0, 0.0),
        (0.03, 0.0),
        (-0.03, 0.0),
        (0.0, 0.03),
        (0.0, -0.03),
        (0.03, 0.03),
        (-0.03, -0.03),
    ] {
        let moved = text.replace(table, &format!("xyz = [{}, {}, 0.375]", 0.3 + dx, 0.1 + dy));
        let s = Scenario::from_toml_str(&moved, &problems(), std::path::Path::new("s1_moved.toml"), "s1").unwrap();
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
        assert!(out.error.is_none(), "table moved ({dx}, {dy}): {:?}", out.error);
        let rows = out.rows;
        let last = rows.last().unwrap();
        assert!(
            last.error_norm <= 1e-3,
            "table moved ({dx}, {dy}): final ‖e‖ = {}",
            last.error_norm
        );
        // The whole line: the pen ends at its end point.
        assert!((last.xi[1] - 0.75).abs() < 1e-3, "pen y = {}", last.xi[1]);
        let d = obstacle_clearance(&s, &rows);
        // d_s = 0.03 m, up to the discrete step (1e−4 m).
        assert!(d >= 0.03 - 1e-4, "table moved ({dx}, {dy}): d_min = {d}");
        assert!(rows.iter().all(|r| r.status == "solved"), "table moved ({dx}, {dy})");
        assert!(rows.iter().all(|r| r.min_joint_margin.unwrap() > 0.0));
        assert!(rows.iter().all(|r| r.nonholonomic_residual < 1e-9));
        assert!(rows.iter().all(|r| !r.stuck));
    }
    // The plain QP from the same start is trapped (s1_whiteboard_qp.toml).
    let plain = Scenario::from_file(problems().join("s1_whiteboard_qp.toml")).unwrap();
    assert_eq!(
        plain.q0,
        Scenario::from_file(problems().join("s1_whiteboard_coordinated.toml"))
            .unwrap()
            .q0
    );
}

#[test]
fn a_least_squares_planner_task_cannot_steer_the_unicycle_into_the_corridor() {
    // The same file with the pose-error planner task instead of the tracked
    // one: the base turns in place beside the path and is trapped.
    let text = std::fs::read_to_string(problems().join("s1_whiteboard_coordinated.toml")).unwrap();
    let a = text.find("kind = \"tracked_planner\"").unwrap();
    let b = text[a..].find("[[controller.tasks]]").unwrap() + a;
    let planner = "kind = \"planner\"\nheading = { kind = \"constant\", angle = 1.5707963267948966 }\n\
                   preferred_arm = [-0.6731, -1.2138, 0.1271, -2.745, -1.4253, 2.1943, -0.8305]\n\
                   gain = 1.0\nweight = 10.0\n\n";
    let changed = format!("{}{planner}{}", &text[..a], &text[b..]);
    let s = Scenario::from_toml_str(&changed, &problems(), std::path::Path::new("s1_lsq.toml"), "s1").unwrap();
    let mut c = s.controller().unwrap();
    let mut m = s.monitor().unwrap();
    let rows = tandem::sim::simulate(
        c.as_mut(),
        &mut s.reference.clone(),
        &mut m,
        &s.q0,
        &s.simulation,
        &mut |_| {},
    )
    .unwrap()
    .rows;
    let last = rows.last().unwrap();
    assert!(last.error_norm > 0.1, "final ‖e‖ = {}", last.error_norm);
    assert!(last.stuck, "the QP reports it");
}
