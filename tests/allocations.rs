//! The per-cycle kinematics allocate nothing after construction: a counting
//! global allocator watches a loop of updates, Jacobian derivatives, point
//! Jacobians, manipulability gradients, S(q)u and integration.

mod common;

use common::*;
use nalgebra::{Matrix3xX, Matrix6xX, Vector3};
use tandem::{Body, Kinematics, Measure, TaskRows};

#[path = "support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocations;

#[test]
fn control_cycle_kinematics_do_not_allocate() {
    for robot in all_robots() {
        let mut rng = Rng::new(41);
        let qs: Vec<Vec<f64>> = (0..50).map(|_| random_q(&robot, &mut rng)).collect();
        let us: Vec<Vec<f64>> = (0..50).map(|_| rng.vec(robot.n_u(), -1.0, 1.0)).collect();
        let mut kin = Kinematics::new(&robot);
        let mut grad = vec![0.0; robot.nq()];
        let mut dj = Matrix6xX::zeros(robot.n_eta());
        let mut jp = Matrix3xX::zeros(robot.n_eta());
        let mut qd = vec![0.0; robot.nq()];
        let mut next = vec![0.0; robot.nq()];
        let mut rates = vec![0.0; robot.platform().wheels().len()];
        let local = Vector3::new(0.1, 0.0, 0.05);
        let last = Body::Link(robot.arm().dof());
        let mut sink = 0.0;

        let before = allocations();
        for (q, u) in qs.iter().zip(&us) {
            kin.update(q).unwrap();
            for k in 0..robot.nq() {
                kin.jacobian_derivative_into(k, &mut dj).unwrap();
            }
            let p = kin.body_point(last, &local).unwrap();
            kin.point_jacobian_into(last, &p, &mut jp).unwrap();
            for m in [Measure::Whole, Measure::Arm, Measure::Product] {
                sink += kin
                    .manipulability_gradient_into(m, TaskRows::Position, &mut grad)
                    .unwrap();
            }
            sink += kin.manipulability(TaskRows::Pose) + kin.arm_manipulability(TaskRows::Planar);
            robot.qdot_into(q, u, &mut qd).unwrap();
            robot.integrate(q, u, 0.01, &mut next).unwrap();
            sink += robot.nonholonomic_residual(q, &qd).unwrap();
            let so = robot.steering_offset();
            let beta = &q[so..so + robot.platform().steerability()];
            robot
                .platform()
                .wheel_rates_into(beta, &u[..robot.platform().mobility()], &mut rates);
        }
        let after = allocations();
        assert!(sink.is_finite());
        assert_eq!(
            after - before,
            0,
            "{}: {} allocations in 50 cycles",
            robot.name(),
            after - before
        );
    }
}

#[test]
fn the_counter_sees_allocations() {
    // Guards the test above against a counter that counts nothing.
    let before = allocations();
    let v: Vec<f64> = std::hint::black_box(vec![1.0; 100]);
    let after = allocations();
    assert!(after > before && v.len() == 100);
}

#[test]
fn pseudo_inverse_and_decomposed_control_cycles_do_not_allocate() {
    for file in [
        "d2_facing.toml",
        "s3_sideways_decomposed.toml",
        "g2_obstacle.toml",
        "g3b_manipulability_product.toml",
        "s1_whiteboard_pinv.toml",
        "s2_omni_circle_pinv.toml",
    ] {
        let s = tandem::problem::Scenario::from_file(problems_dir().join("..").join(file)).unwrap();
        let mut c = s.controller().unwrap();
        let mut q = s.q0.clone();
        let mut next = q.clone();
        c.control(&q, &s.reference.sample(0.0)).unwrap();
        let before = allocations();
        for k in 0..200 {
            let t = k as f64 * 0.01;
            let cmd = c.control(&q, &s.reference.sample(t)).unwrap();
            s.robot.integrate(&q, &cmd.u, 0.01, &mut next).unwrap();
            q.copy_from_slice(&next);
        }
        let after = allocations();
        assert_eq!(
            after - before,
            0,
            "{file}: {} allocations in 200 cycles",
            after - before
        );
    }
}

/// Allocations of one bare persistent Clarabel solve (its internal
/// timers), which tandem cannot avoid.
fn clarabel_allocations_per_solve() -> usize {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SupportedConeT};
    let p = CscMatrix::new(2, 2, vec![0, 1, 2], vec![0, 1], vec![1.0, 1.0]);
    let a = CscMatrix::new(1, 2, vec![0, 1, 2], vec![0, 0], vec![1.0, 1.0]);
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .build()
        .unwrap();
    let mut bare = DefaultSolver::new(
        &p,
        &[0.0, 0.0],
        &a,
        &[1.0],
        &[SupportedConeT::NonnegativeConeT(1)],
        settings,
    )
    .unwrap();
    bare.solve();
    let b0 = allocations();
    for _ in 0..100 {
        bare.solve();
    }
    (allocations() - b0) / 100
}

#[test]
fn qp_control_cycle_allocations() {
    use tandem::control::{Backend, ControlStatus, Controller};
    use tandem::problem::Scenario;
    let per_solve = clarabel_allocations_per_solve();
    assert!(per_solve <= 2, "a bare Clarabel solve allocates {per_solve} times");
    let dir = problems_dir().join("..");
    let q2 = Scenario::from_file(dir.join("qp_q2_obstacle.toml")).unwrap();
    // A box platform face to face with a table: manifold rows and the
    // next-step check's re-solves in many cycles.
    let box_face = Scenario::from_file(dir.join("distance/box_face_frankie.toml")).unwrap();
    // The saturated hard task (its hard QP is infeasible most of the run),
    // with an acceleration limit.
    let mut saturated = inline_scenario(HARD_SATURATED);
    saturated.controller.qp_mut().unwrap().acceleration_max = Some(tandem::problem::Gain::Scalar(3.0));
    // (allocations, Clarabel solves, fallback cycles) over a run that
    // evaluates the law `stages` times per step (4: as RK4 does) and commits
    // once per step.
    let run = |s: &Scenario, backend: Backend, stages: usize, q_start: Option<&[f64]>| {
        let mut settings = s.qp_settings().unwrap();
        settings.solver.backend = backend;
        let mut c = s.qp_controller_with(settings).unwrap();
        let mut q = q_start.map_or_else(|| s.q0.clone(), <[f64]>::to_vec);
        let mut next = q.clone();
        let mut u = vec![0.0; s.robot.n_u()];
        c.control(&q, &s.reference.sample(0.0)).unwrap();
        let (mut solves, mut fallbacks) = (0, 0);
        let before = allocations();
        for k in 0..400 {
            let t = k as f64 * 0.01;
            for stage in 0..stages {
                let cmd = c.control(&q, &s.reference.sample(t + 0.0025 * stage as f64)).unwrap();
                if stage == 0 {
                    u.copy_from_slice(&cmd.u);
                    fallbacks += usize::from(matches!(cmd.status, ControlStatus::FellBack { .. }));
                }
                solves += c.clarabel_solves() as usize;
            }
            c.commit(&u);
            s.robot.integrate(&q, &u, 0.01, &mut next).unwrap();
            q.copy_from_slice(&next);
        }
        (allocations() - before, solves, fallbacks)
    };
    for (what, s, backend, stages, start, expect_fallbacks) in [
        ("Q2, active set", &q2, Backend::ActiveSet, 1, None, false),
        ("Q2, Clarabel", &q2, Backend::Clarabel, 1, None, false),
        ("Q2, active set, 4 stages", &q2, Backend::ActiveSet, 4, None, false),
        (
            "box face, active set, 4 stages",
            &box_face,
            Backend::ActiveSet,
            4,
            None,
            false,
        ),
        (
            "hard saturated, active set, 4 stages",
            &saturated,
            Backend::ActiveSet,
            4,
            None,
            true,
        ),
        (
            "hard saturated, Clarabel, 4 stages",
            &saturated,
            Backend::Clarabel,
            4,
            None,
            true,
        ),
        // q2 far below its limit: the damper demands q̇2 ≥ 2.2 rad/s against
        // the bound 1.5, the box-only QP answers. (A start inside an
        // obstacle would add parry's own allocations: its penetration depth
        // algorithm allocates.)
        (
            "Q2 from an infeasible start, active set",
            &q2,
            Backend::ActiveSet,
            1,
            Some(&[0.0, 0.0, 0.0, 0.785, -0.2][..]),
            true,
        ),
    ] {
        let (allocated, solves, fallbacks) = run(s, backend, stages, start);
        assert_eq!(
            allocated,
            solves * per_solve,
            "{what}: {allocated} allocations, {solves} Clarabel solves of {per_solve} each"
        );
        assert_eq!(fallbacks > 0, expect_fallbacks, "{what}: {fallbacks} fallback steps");
        if backend == Backend::Clarabel {
            assert!(solves >= 400 * stages, "{what}: {solves} solves");
        }
    }
}
