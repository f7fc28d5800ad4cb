//! The distance promise (docs/qp.md#the-next-step-distance-check): box
//! platforms face to face with tables, walls and corners keep the stopping
//! distance on every step labelled `solved`, and one `solved` step never
//! loses more than the check's tolerance against a brute-force distance of
//! the configuration it leads to.

mod common;

use common::{problems_dir, robot_file};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use tandem::collision::{Obstacle, ObstacleShape};
use tandem::control::tasks::{PlatformPoseTask, PlatformRows};
use tandem::control::{ControlStatus, Controller, NextStepCheck, QpController};
use tandem::kinematics::Kinematics;
use tandem::kinematics::TaskRows;
use tandem::model::{MobileManipulator, PlatformShape};
use tandem::problem::Scenario;
use tandem::target::Target;
use tandem::task::Task;

/// Allowed loss below d_s once it was reached, m (as the outside checks).
const LOSS: f64 = 1e-3;

/// Runs a saved case and returns (d_s, rows).
fn run(name: &str) -> (f64, Vec<tandem::sim::LogRow>) {
    let s = Scenario::from_file(problems_dir().join("..").join("distance").join(name)).unwrap();
    let d_s = s.qp_settings().unwrap().obstacles.unwrap().stopping;
    (d_s, common::run_scenario(&s))
}

/// Every `solved` step after the minimum distance first reached d_s keeps
/// it to within [`LOSS`]; returns the worst min distance − d_s after it was
/// reached.
fn check_kept(name: &str) -> f64 {
    let (d_s, rows) = run(name);
    let mut reached = false;
    let mut worst = f64::INFINITY;
    let mut solved = 0;
    for r in &rows {
        let d = r.min_distance.expect("the cases have obstacles");
        reached |= d >= d_s;
        if !reached {
            continue;
        }
        worst = worst.min(d - d_s);
        if r.status == "solved" {
            solved += 1;
            assert!(
                d >= d_s - LOSS,
                "{name}: t = {} s, solved with d = {d} < d_s − 1 mm (d_s = {d_s})",
                r.t
            );
        }
    }
    assert!(reached, "{name}: never at d_s");
    assert!(solved > rows.len() / 2, "{name}: only {solved} solved steps");
    // The dampers bind: the case does test the promise.
    assert!(worst < 0.01, "{name}: never within 1 cm of d_s (worst {worst})");
    worst
}

#[test]
fn the_saved_box_face_cases_keep_the_stopping_distance() {
    // Before the manifold rows and the next-step check these sank 6.6 and
    // 12.4 cm into a table, every step solved.
    for name in ["box_face_frankie.toml", "box_face_omni.toml"] {
        let worst = check_kept(name);
        assert!(worst > -2e-4, "{name}: worst {worst}");
    }
}

#[test]
fn box_platforms_keep_the_stopping_distance_in_a_gap_a_corner_and_against_a_wall() {
    for name in [
        "box_gap_frankie.toml",
        "box_corner_frankie.toml",
        "box_wall_frankie_urdf.toml",
    ] {
        check_kept(name);
    }
}

/// The exact distance between two boxes (half extents, poses) by brute
/// force over their features: vertex–box distances both ways and every
/// edge–edge pair. Exact for separated boxes (the closest points of two
/// convex polyhedra lie on a vertex–face or an edge–edge pair); 0 or less
/// when they touch.
fn box_box_distance(ha: Vector3<f64>, pa: &Isometry3<f64>, hb: Vector3<f64>, pb: &Isometry3<f64>) -> f64 {
    let corners = |h: Vector3<f64>, p: &Isometry3<f64>| -> Vec<Point3<f64>> {
        let mut v = Vec::new();
        for sx in [-1.0, 1.0] {
            for sy in [-1.0, 1.0] {
                for sz in [-1.0, 1.0] {
                    v.push(p * Point3::new(sx * h.x, sy * h.y, sz * h.z));
                }
            }
        }
        v
    };
    let point_box = |x: &Point3<f64>, h: Vector3<f64>, p: &Isometry3<f64>| -> f64 {
        let l = p.inverse_transform_point(x);
        let d = Vector3::new(
            (l.x.abs() - h.x).max(0.0),
            (l.y.abs() - h.y).max(0.0),
            (l.z.abs() - h.z).max(0.0),
        );
        d.norm()
    };
    let edges = |c: &[Point3<f64>]| -> Vec<(Point3<f64>, Point3<f64>)> {
        let mut e = Vec::new();
        for i in 0..8_usize {
            for j in i + 1..8 {
                // Corners differ in exactly one sign bit along an edge.
                if (i ^ j).count_ones() == 1 {
                    e.push((c[i], c[j]));
                }
            }
        }
        e
    };
    let segment_segment = |(p1, q1): (Point3<f64>, Point3<f64>), (p2, q2): (Point3<f64>, Point3<f64>)| -> f64 {
        // Sampled finely, then refined by a closed form on the best sample:
        // a plain dense search keeps this independent of any library.
        let n = 64;
        let mut best = f64::INFINITY;
        for i in 0..=n {
            let a = p1 + (q1 - p1) * (i as f64 / n as f64);
            // Closest point of segment 2 to a: a projection, clamped.
            let d2 = q2 - p2;
            let t = ((a - p2).dot(&d2) / d2.norm_squared()).clamp(0.0, 1.0);
            best = best.min((a - (p2 + d2 * t)).norm());
        }
        // Golden-section refinement along segment 1 (the distance from a
        // point of segment 1 to segment 2 is convex in its parameter).
        let f = |s: f64| {
            let a = p1 + (q1 - p1) * s;
            let d2 = q2 - p2;
            let t = ((a - p2).dot(&d2) / d2.norm_squared()).clamp(0.0, 1.0);
            (a - (p2 + d2 * t)).norm()
        };
        let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
        for _ in 0..100 {
            let m1 = lo + (hi - lo) * 0.381_966;
            let m2 = lo + (hi - lo) * 0.618_034;
            if f(m1) < f(m2) {
                hi = m2;
            } else {
                lo = m1;
            }
        }
        best.min(f(0.5 * (lo + hi)))
    };
    let (ca, cb) = (corners(ha, pa), corners(hb, pb));
    let mut d = f64::INFINITY;
    for c in &ca {
        d = d.min(point_box(c, hb, pb));
    }
    for c in &cb {
        d = d.min(point_box(c, ha, pa));
    }
    for ea in edges(&ca) {
        for eb in edges(&cb) {
            d = d.min(segment_segment(ea, eb));
        }
    }
    d
}

/// The platform box of a robot at q: half extents and world pose.
fn platform_box(robot: &MobileManipulator, q: &[f64]) -> (Vector3<f64>, Isometry3<f64>) {
    let Some(PlatformShape::Box { half_extents, center }) = robot.collision().platform else {
        panic!("a box platform");
    };
    let mut kin = Kinematics::new(robot);
    kin.update(q).unwrap();
    let p = kin.platform_pose();
    let pose = Isometry3::from_parts(
        Translation3::from(p.translation.vector + p.rotation * center),
        UnitQuaternion::from_rotation_matrix(&p.rotation),
    );
    (half_extents, pose)
}

/// A QP on a box platform with only the platform as a collision body
/// against one table (cuboid), a position task towards a point behind
/// the table, and the next-step check at dt.
fn table_qp(robot: &MobileManipulator, table: &Obstacle, d_i: f64, d_s: f64, dt: f64, heading: f64) -> QpController {
    QpController::builder(robot)
        .task(position_task())
        .obstacles(vec![table.clone()])
        .soft_task(true)
        .obstacle_dampers(d_i, d_s, 1.0)
        .add_task(
            PlatformPoseTask::new(
                robot,
                PlatformRows::Heading,
                Vector3::new(0.0, 0.0, heading),
                8.0,
                500.0,
            )
            .unwrap(),
        )
        .control_period(dt)
        .build()
        .unwrap()
}

fn position_task() -> Task {
    Task::new(TaskRows::Position, &[2.0], 2.0).unwrap()
}

fn box_only(robot: &MobileManipulator) -> MobileManipulator {
    let mut geo = robot.collision().clone();
    geo.link_radii.iter_mut().for_each(|r| *r = 0.0);
    geo.self_pairs.clear();
    robot.clone().with_collision(geo).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, .. ProptestConfig::default() })]

    /// Random box-platform poses near a random table, a feed-forward
    /// through the table and a heading task that turns the platform by up
    /// to 2 rad: a `solved` command's step never
    /// ends more than the tolerance below min(d_s, d), measured by the
    /// brute-force box–box distance; parry's distance equals it now.
    #[test]
    fn a_solved_step_keeps_its_distance_against_a_brute_force_distance(
        omni in any::<bool>(),
        gap in 0.0_f64..0.2,
        bearing in -3.1_f64..3.1,
        heading in -3.1_f64..3.1,
        table_yaw in -1.6_f64..1.6,
        hx in 0.3_f64..0.6,
        hy in 0.3_f64..0.6,
        push in 0.5_f64..4.0,
        spin in -2.0_f64..2.0,
        dt in 0.01_f64..0.08,
    ) {
        let robot = box_only(&if omni {
            robot_file("omni_box.toml")
        } else {
            robot_file("frankie.toml")
        });
        let (d_i, d_s) = (0.3, 0.04);
        let tol = NextStepCheck::DEFAULT_TOLERANCE;
        let h = Vector3::new(hx, hy, 0.36);
        // The table's centre at the bearing from the platform, moved out
        // until the distance is d_s + gap.
        let mut q = vec![0.0; robot.nq()];
        q[2] = heading;
        let ao = robot.arm_offset();
        q[ao..].copy_from_slice(&[0.0, -0.5, 0.0, -2.0, 0.0, 1.6, 0.8]);
        let dir = Vector3::new(bearing.cos(), bearing.sin(), 0.0);
        let (hp, pp) = platform_box(&robot, &q);
        let table_at = |r: f64| {
            Isometry3::from_parts(
                Translation3::from(dir * r + Vector3::new(0.0, 0.0, h.z)),
                UnitQuaternion::from_euler_angles(0.0, 0.0, table_yaw),
            )
        };
        let (mut lo, mut hi) = (0.0, 5.0);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if box_box_distance(hp, &pp, h, &table_at(mid)) < d_s + gap { lo = mid } else { hi = mid }
        }
        let pose = table_at(hi);
        let table = Obstacle::new(
            "table",
            ObstacleShape::Cuboid { half_extents: [h.x, h.y, h.z] },
            nalgebra::IsometryMatrix3::from_parts(pose.translation, pose.rotation.to_rotation_matrix()),
        );
        let mut qp = table_qp(&robot, &table, d_i, d_s, dt, heading + spin);
        // A target through the table, with a spinning feed-forward.
        let mut kin = Kinematics::new(&robot);
        kin.update(&q).unwrap();
        let p0 = kin.ee_pose().translation.vector;
        let target = Target::at(p0 + dir * 1.5).with_velocity(dir * push);
        let cmd = qp.control(&q, &target).unwrap().clone();
        let d_now = box_box_distance(hp, &pp, h, &pose);
        let w = qp.world();
        let platform = w.bodies().iter().position(|b| b.name == "platform").unwrap();
        let reported = w
            .reports()
            .iter()
            .find(|r| r.robot_body == platform)
            .map(|r| r.distance)
            .unwrap();
        prop_assert!((reported - d_now).abs() < 1e-6, "parry {reported} vs brute force {d_now}");
        if cmd.status == ControlStatus::Solved {
            let mut q1 = q.clone();
            robot.integrate(&q, &cmd.u, dt, &mut q1).unwrap();
            let (_, p1) = platform_box(&robot, &q1);
            let d1 = box_box_distance(hp, &p1, h, &pose);
            let required = (d_s - tol).min(d_now);
            prop_assert!(
                d1 >= required - 1e-6,
                "solved step ends at {d1} < {required} (d now {d_now}, u {:?})", cmd.u
            );
        }
    }
}

#[test]
fn without_the_check_a_first_order_row_can_lose_distance_that_the_check_keeps() {
    // A box platform turning fast next to a table face: the rows are first
    // order, the step is an arc. The same state with and without the check.
    let robot = box_only(&robot_file("omni_box.toml"));
    let (d_i, d_s, dt) = (0.3, 0.04, 0.05);
    let table = Obstacle::new(
        "table",
        ObstacleShape::Cuboid {
            half_extents: [0.4, 0.4, 0.36],
        },
        nalgebra::IsometryMatrix3::translation(0.35 + d_s + 0.4 + 0.001, 0.0, 0.36),
    );
    let mut q = vec![0.0; robot.nq()];
    let ao = robot.arm_offset();
    q[ao..].copy_from_slice(&[0.0, -0.5, 0.0, -2.0, 0.0, 1.6, 0.8]);
    let mut kin = Kinematics::new(&robot);
    kin.update(&q).unwrap();
    let p0 = kin.ee_pose().translation.vector;
    let target = Target::at(p0 + Vector3::new(1.5, 0.0, 0.0)).with_velocity(Vector3::new(2.0, 0.0, 0.0));
    let worst = |check: bool| -> (f64, ControlStatus) {
        let mut b = QpController::builder(&robot)
            .task(position_task())
            .obstacles(vec![table.clone()])
            .soft_task(true)
            .obstacle_dampers(d_i, d_s, 1.0)
            .add_task(
                PlatformPoseTask::new(&robot, PlatformRows::Heading, Vector3::new(0.0, 0.0, 1.5), 20.0, 500.0).unwrap(),
            );
        if check {
            b = b.control_period(dt);
        }
        let mut qp = b.build().unwrap();
        let cmd = qp.control(&q, &target).unwrap().clone();
        let mut q1 = q.clone();
        robot.integrate(&q, &cmd.u, dt, &mut q1).unwrap();
        let (hp, p1) = platform_box(&robot, &q1);
        let pose = Isometry3::from_parts(
            Translation3::new(0.35 + d_s + 0.4 + 0.001, 0.0, 0.36),
            UnitQuaternion::identity(),
        );
        (
            box_box_distance(hp, &p1, Vector3::new(0.4, 0.4, 0.36), &pose),
            cmd.status,
        )
    };
    let (unchecked, s0) = worst(false);
    let (checked, s1) = worst(true);
    assert_eq!(s0, ControlStatus::Solved);
    assert!(
        matches!(s1, ControlStatus::Solved | ControlStatus::DistanceUnproved { .. }),
        "{s1:?}"
    );
    if s1 == ControlStatus::Solved {
        assert!(
            checked >= d_s - NextStepCheck::DEFAULT_TOLERANCE - 1e-9,
            "checked step ends at {checked}"
        );
    }
    assert!(
        checked >= unchecked - 1e-12,
        "the check made it worse: {checked} < {unchecked}"
    );
}
