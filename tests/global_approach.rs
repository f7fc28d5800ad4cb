//! The global approach (docs/global-law.md#the-global-approach-pseudo-inverse-law, §9 "Global approach", §10.7): G0–G3b
//! outcomes against the numbers of docs/scenarios.md, the projector properties,
//! internal motion, criterion gradients against finite differences, and the
//! orientation law.

mod common;

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

use common::*;
use nalgebra::DVector;
use tandem::collision::{Obstacle, ObstacleShape};
use tandem::control::{Controller, PinvController, PinvSettings};
use tandem::criteria::{Criteria, Criterion, CriterionKind};
use tandem::sim::{LogRow, simulate};
use tandem::task::Task;
use tandem::trajectory::{OrientationPath, PositionPath, Reference, TimeLaw};
use tandem::{Kinematics, Measure, TaskRows};

fn mean(rows: &[LogRow], f: impl Fn(&LogRow) -> f64) -> f64 {
    rows.iter().map(&f).sum::<f64>() / rows.len() as f64
}

fn min(rows: &[LogRow], f: impl Fn(&LogRow) -> f64) -> f64 {
    rows.iter().map(f).fold(f64::INFINITY, f64::min)
}

fn max_dev(rows: &[LogRow], i: usize, target: f64) -> f64 {
    rows.iter().map(|r| (r.q[i] - target).abs()).fold(0.0, f64::max)
}

#[test]
fn g0_error_decays_exactly_and_matches_the_prototype() {
    let s = scenario("g0_blackboard.toml");
    let rows = run_scenario(&s);
    assert_eq!(rows.len(), 2401);
    let e0: Vec<f64> = (0..2).map(|i| rows[0].xi_ref[i] - rows[0].xi[i]).collect();
    assert!((e0[0]).abs() < 1e-12 && (e0[1] - 0.092893).abs() < 1e-6);
    let worst = rows
        .iter()
        .map(|r| {
            let decay = (-2.0 * r.t).exp();
            (0..2)
                .map(|i| (r.xi_ref[i] - r.xi[i] - decay * e0[i]).abs())
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max);
    assert!(worst <= 1e-8, "‖e(t) − e^(−2t)e(0)‖ = {worst:e}");
    // First command (docs/scenarios.md#scenarios-and-reference-robots).
    let u0 = &rows[0].u;
    for (a, b) in u0.iter().zip([0.008708, 0.219212, -0.006157, -0.401479]) {
        assert!((a - b).abs() < 1e-6, "η(0) = {u0:?}");
    }
    assert!((mean(&rows, |r| r.manipulability) - 1.0377).abs() < 1e-3);
    assert!((min(&rows, |r| r.manipulability) - 0.5898).abs() < 1e-3);
    let qf = &rows.last().unwrap().q;
    for (a, b) in qf.iter().zip([2.268, 0.148, 0.108, 0.344, 0.517]) {
        assert!((a - b).abs() < 1e-3, "final q = {qf:?}");
    }
    // The platform never slips sideways (RK4 chord residual only).
    assert!(rows.iter().all(|r| r.nonholonomic_residual < 1e-6));
}

#[test]
fn g1_joint_centering_halves_the_joint_excursion() {
    let (g0, g1) = (
        run_scenario(&scenario("g0_blackboard.toml")),
        run_scenario(&scenario("g1_joint_centering.toml")),
    );
    let (a0, b0) = (max_dev(&g0, 3, FRAC_PI_4), max_dev(&g0, 4, FRAC_PI_2));
    let (a1, b1) = (max_dev(&g1, 3, FRAC_PI_4), max_dev(&g1, 4, FRAC_PI_2));
    assert!(
        (a0 - 0.441).abs() < 2e-3 && (b0 - 1.054).abs() < 2e-3,
        "G0 excursion ({a0}, {b0})"
    );
    assert!(
        (a1 - 0.108).abs() < 2e-3 && (b1 - 0.246).abs() < 2e-3,
        "G1 excursion ({a1}, {b1})"
    );
    assert!(a1 <= 0.5 * a0 && b1 <= 0.5 * b0);
    // Same exponential decay as G0: the criterion acts in the null space only.
    for (r0, r1) in g0.iter().zip(&g1) {
        assert!((r0.error_norm - r1.error_norm).abs() < 1e-8);
    }
}

#[test]
fn g2_obstacle_potential_avoids_the_disc() {
    let base = run_scenario(&scenario("g2_no_criterion.toml"));
    let g2 = run_scenario(&scenario("g2_obstacle.toml"));
    let d_base = min(&base, |r| r.min_distance.unwrap());
    let d_g2 = min(&g2, |r| r.min_distance.unwrap());
    assert!(
        (d_base - (-0.028)).abs() < 1e-3,
        "without the criterion d_min = {d_base}"
    );
    assert!(d_g2 >= 0.08 && (d_g2 - 0.1075).abs() < 1e-3, "G2 d_min = {d_g2}");
    for (r0, r1) in base.iter().zip(&g2) {
        assert!((r0.error_norm - r1.error_norm).abs() < 1e-8, "tracking identical to G0");
    }
}

#[test]
fn g3_whole_system_manipulability_drives_the_arm_singular() {
    let g0 = run_scenario(&scenario("g0_blackboard.toml"));
    let g3 = run_scenario(&scenario("g3_manipulability.toml"));
    let w3 = mean(&g3, |r| r.manipulability);
    assert!(
        (w3 - 1.556).abs() < 2e-3 && w3 >= 1.25 * mean(&g0, |r| r.manipulability),
        "mean w = {w3}"
    );
    let q2 = g3.last().unwrap().q[4];
    assert!(q2.abs() < 0.02, "final q2 = {q2}");
    assert!(min(&g3, |r| r.arm_manipulability) < 0.005);
}

#[test]
fn g3b_product_criterion_keeps_the_arm_regular() {
    let g0 = run_scenario(&scenario("g0_blackboard.toml"));
    let g3b = run_scenario(&scenario("g3b_manipulability_product.toml"));
    let w = mean(&g3b, |r| r.manipulability);
    assert!(
        (w - 1.341).abs() < 2e-3 && w >= 1.15 * mean(&g0, |r| r.manipulability),
        "mean w = {w}"
    );
    assert!((mean(&g3b, |r| r.arm_manipulability) - 0.239).abs() < 2e-3);
    let wa = min(&g3b, |r| r.arm_manipulability);
    let wa0 = min(&g0, |r| r.arm_manipulability);
    assert!(
        (wa - 0.232).abs() < 2e-3 && (wa0 - 0.124).abs() < 2e-3 && wa >= 1.5 * wa0,
        "min w_a {wa} vs {wa0}"
    );
}

fn controller_for(
    robot: &tandem::MobileManipulator,
    rows: TaskRows,
    criteria: Vec<Criterion>,
    obstacles: Vec<Obstacle>,
) -> PinvController {
    let task = Task::new(rows, &[2.0], 2.0).unwrap();
    PinvController::new(robot, task, criteria, obstacles, PinvSettings::default()).unwrap()
}

#[test]
fn projector_properties_and_internal_motion() {
    let cases = [
        ("pmm2r.toml", TaskRows::PlanarPosition),
        ("frankie.toml", TaskRows::Pose),
        ("omni_panda.toml", TaskRows::Position),
    ];
    for (file, rows) in cases {
        let robot = robot_file(file);
        let na = robot.arm().dof();
        let criteria = vec![
            Criterion {
                kind: CriterionKind::JointCentering {
                    target: vec![0.3; na],
                    range: vec![1.0; na],
                },
                gain: 0.7,
            },
            Criterion {
                kind: CriterionKind::Manipulability {
                    measure: Measure::Product,
                    rows,
                },
                gain: 0.5,
            },
        ];
        let mut c = controller_for(&robot, rows, criteria, vec![]);
        let reference = line_reference();
        let mut rng = Rng::new(61);
        for _ in 0..20 {
            let q = random_q(&robot, &mut rng);
            let t = rng.uniform(0.0, 5.0);
            let eta = c.control(&q, &reference.sample(t)).unwrap().eta().to_vec();
            let (pinv, n) = c.projector(0.0);
            let j = c.tracking().task_jacobian().clone();
            let m = j.nrows();
            assert!(
                (&j * &pinv - nalgebra::DMatrix::identity(m, m)).abs().max() < 1e-9,
                "J̄J̄⁺ = I"
            );
            assert!((&j * &n).abs().max() < 1e-9, "J̄N = 0");
            assert!(
                (&n * &n - &n).abs().max() < 1e-9 && (&n - n.transpose()).abs().max() < 1e-12,
                "N² = N = Nᵀ"
            );
            // η = J̄⁺b + N g, and g and N g give the same η.
            let b = DVector::from_column_slice(c.tracking().velocity_reference());
            let g = -DVector::from_column_slice(c.tracking().criterion_gradient());
            let with_g = &pinv * &b + &n * &g;
            let with_ng = &pinv * &b + &n * (&n * &g);
            let eta = DVector::from_vec(eta);
            assert!((&eta - &with_g).abs().max() < 1e-9 && (&with_g - &with_ng).abs().max() < 1e-12);
            // Internal motion: Ṗ_int = ∇Pᵀ N g = −‖N∇P‖² ≤ 0.
            let grad = -&g;
            let p_int = grad.dot(&(&n * &g));
            assert!(p_int <= 1e-12 && (p_int + (&n * &grad).norm_squared()).abs() < 1e-9);
            // The task part is untouched by the criterion: J̄η = b.
            assert!((&j * &eta - &b).abs().max() < 1e-9);
        }
    }
}

#[test]
fn criterion_gradients_match_finite_differences() {
    let mut checked = 0;
    for file in ["pmm2r.toml", "frankie.toml", "omni_panda.toml"] {
        let robot = robot_file(file);
        let na = robot.arm().dof();
        let rows = if file == "pmm2r.toml" {
            TaskRows::PlanarPosition
        } else {
            TaskRows::Pose
        };
        let obstacles = vec![
            Obstacle::new(
                "ball",
                ObstacleShape::Ball { radius: 0.1 },
                tandem::math::transform_from_xyz_rpy([0.8, 0.6, 0.3], [0.0; 3]),
            ),
            Obstacle::new(
                "box",
                ObstacleShape::Cuboid {
                    half_extents: [0.2, 0.1, 0.4],
                },
                tandem::math::transform_from_xyz_rpy([-0.6, -0.4, 0.4], [0.0, 0.0, 0.4]),
            ),
        ];
        let world_template = tandem::collision::CollisionWorld::new(&robot, obstacles).unwrap();
        let kinds = [
            CriterionKind::JointCentering {
                target: vec![0.2; na],
                range: vec![1.5; na],
            },
            CriterionKind::Manipulability {
                measure: Measure::Whole,
                rows,
            },
            CriterionKind::Manipulability {
                measure: Measure::Arm,
                rows,
            },
            CriterionKind::Manipulability {
                measure: Measure::Product,
                rows,
            },
            CriterionKind::ObstaclePotential {
                influence_distance: 3.0,
            },
        ];
        let mut rng = Rng::new(62);
        for kind in kinds {
            let mut kin = Kinematics::new(&robot);
            let mut crit = Criteria::new(
                vec![Criterion {
                    kind: kind.clone(),
                    gain: 1.3,
                }],
                &kin,
            )
            .unwrap();
            let mut grad = vec![0.0; robot.n_eta()];
            let mut scratch = vec![0.0; robot.n_eta()];
            for _ in 0..10 {
                let q = random_q(&robot, &mut rng);
                let u = random_eta_u(&robot, &mut rng);
                let mut world = world_template.clone();
                kin.update(&q).unwrap();
                world.update(&kin).unwrap();
                if world.reports().iter().any(|r| r.distance < 0.05) {
                    continue;
                }
                crit.evaluate(&mut kin, Some(&world), &mut grad).unwrap();
                let mut p_at = |s: f64| {
                    kin.update(&step(&robot, &q, &u, s)).unwrap();
                    world.update(&kin).unwrap();
                    crit.evaluate(&mut kin, Some(&world), &mut scratch).unwrap()
                };
                let fd = (p_at(H) - p_at(-H)) / (2.0 * H);
                let analytic: f64 = grad.iter().zip(&u).map(|(a, b)| a * b).sum();
                // Cylinder platforms go through GJK, whose witness normal is
                // accurate to ~1e-3 only (see tests/collision.rs); boxes and
                // capsules are exact.
                let cylinder = matches!(robot.collision().platform, Some(tandem::PlatformShape::Cylinder { .. }));
                let tol = if cylinder && matches!(kind, CriterionKind::ObstaclePotential { .. }) {
                    2e-3
                } else {
                    1e-5
                };
                assert!(
                    close(analytic, fd, tol),
                    "{file} {kind:?}: ∇_η P·η = {analytic} vs FD {fd}"
                );
                checked += 1;
            }
        }
    }
    assert!(checked > 100, "only {checked} checks");
}

#[test]
fn orientation_error_decays_exactly_under_the_pose_law() {
    // A fixed-base Cartesian-spherical arm (3 prismatic + 3 revolute) has an
    // invertible pose Jacobian away from its wrist singularity; with the exact
    // feed-forward R_E R*ᵀ ω* the error log(R* R_Eᵀ) decays as e^{−k t}
    // (docs/conventions.md#error-and-velocity-reference, §10.10) while the reference rotates (slerp).
    use tandem::{JointKind, JointLimits, MdhRow, Platform, PlatformGeometry, SerialArm, Transform};
    let h = FRAC_PI_2;
    let row = |kind, alpha, theta| MdhRow {
        kind,
        alpha,
        d: 0.0,
        theta,
        r: 0.0,
        limits: JointLimits::UNLIMITED,
    };
    let rows = [
        row(JointKind::Prismatic, 0.0, 0.0),
        row(JointKind::Prismatic, -h, -h),
        row(JointKind::Prismatic, -h, -h),
        row(JointKind::Revolute, 0.0, 0.0),
        row(JointKind::Revolute, h, 0.0),
        row(JointKind::Revolute, -h, 0.0),
    ];
    let arm = SerialArm::from_mdh(&rows, Transform::identity()).unwrap();
    let robot = tandem::MobileManipulator::new(
        "wrist",
        Platform::new(PlatformGeometry::Fixed).unwrap(),
        Transform::identity(),
        arm,
    );
    let r0 = *nalgebra::Rotation3::from_euler_angles(0.3, -0.2, 0.5).matrix();
    let r1 = *nalgebra::Rotation3::from_euler_angles(-0.4, 0.3, 1.4).matrix();
    let reference = Reference {
        position: PositionPath::Constant {
            point: nalgebra::Vector3::new(0.2, 0.1, -0.1),
        },
        orientation: OrientationPath::Slerp {
            from: r0,
            to: r1,
            start_time: 0.0,
            duration: 4.0,
            time_law: TimeLaw::Quintic,
        },
    };
    let k = 1.5;
    let task = Task::new(TaskRows::Pose, &[k], k).unwrap();
    let q0 = [0.1, 0.0, -0.1, 0.9, 0.8, -0.6];
    let mut c = PinvController::new(&robot, task.clone(), vec![], vec![], PinvSettings::default()).unwrap();
    let mut m = tandem::sim::Monitor::new(&robot, task, None);
    let settings = tandem::sim::SimSettings {
        dt: 1e-3,
        duration: 3.0,
        integrator: tandem::sim::Integrator::Rk4,
    };
    let mut e0 = None;
    let mut worst: f64 = 0.0;
    let mut kin = Kinematics::new(&robot);
    let out = simulate(&mut c, &mut reference.clone(), &mut m, &q0, &settings, &mut |row| {
        kin.update(&row.q).unwrap();
        let rs = m_ref_rotation(row.t);
        let eo = tandem::math::log_so3(&(rs * kin.ee_pose().rotation.matrix().transpose()));
        let e0v = *e0.get_or_insert(eo);
        worst = worst.max((eo - e0v * (-k * row.t).exp()).norm());
    })
    .unwrap();
    assert!(out.error.is_none());
    let e0 = e0.unwrap();
    assert!(
        e0.norm() > 0.5,
        "the test needs a large initial error, got {}",
        e0.norm()
    );
    assert!(
        worst < 1e-6,
        "orientation error deviates from e^(−kt) e(0) by {worst:e}"
    );

    fn m_ref_rotation(t: f64) -> nalgebra::Matrix3<f64> {
        let r0 = *nalgebra::Rotation3::from_euler_angles(0.3, -0.2, 0.5).matrix();
        let r1 = *nalgebra::Rotation3::from_euler_angles(-0.4, 0.3, 1.4).matrix();
        OrientationPath::Slerp {
            from: r0,
            to: r1,
            start_time: 0.0,
            duration: 4.0,
            time_law: TimeLaw::Quintic,
        }
        .sample(t)
        .0
    }
}
