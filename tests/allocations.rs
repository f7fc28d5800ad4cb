//! The per-cycle kinematics allocate nothing after construction: a counting
//! global allocator watches a loop of updates, Jacobian derivatives, point
//! Jacobians, manipulability gradients, S(q)u and integration.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use common::*;
use nalgebra::{Matrix3xX, Matrix6xX, Vector3};
use tandem::{Body, Kinematics, Measure, TaskRows};

struct Counting;

thread_local! {
    // Per thread, so that tests running in parallel do not see each other's
    // allocations. A const-initialised Cell needs no allocation itself.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn allocations() -> usize {
    ALLOCATIONS.with(|c| c.get())
}

fn count() {
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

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
        c.control(&q, 0.0).unwrap();
        let before = allocations();
        for k in 0..200 {
            let t = k as f64 * 0.01;
            let cmd = c.control(&q, t).unwrap();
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

#[test]
fn qp_control_cycle_allocations() {
    let s = tandem::problem::Scenario::from_file(problems_dir().join("..").join("qp_q2_obstacle.toml")).unwrap();
    use tandem::control::Controller;
    // (allocations, cycles that called Clarabel, cycles solved by the
    // working-set check) over the whole 24 s run.
    let run = |check: bool, guesses: u32| {
        let mut settings = s.qp_settings().unwrap();
        settings.solver.unconstrained_check = check;
        settings.solver.working_set_guesses = guesses;
        let mut c = s.qp_controller_with(settings).unwrap();
        let mut q = s.q0.clone();
        let mut next = q.clone();
        c.control(&q, 0.0).unwrap();
        let (mut called, mut working) = (0, 0);
        let before = allocations();
        for k in 0..2400 {
            let cmd = c.control(&q, k as f64 * 0.01).unwrap();
            s.robot.integrate(&q, &cmd.u, 0.01, &mut next).unwrap();
            q.copy_from_slice(&next);
            called += usize::from(c.clarabel_called());
            working += usize::from(matches!(c.solved_by(), tandem::control::SolvedBy::WorkingSet { .. }));
        }
        (allocations() - before, called, working)
    };
    let (checks, called_checks, working) = run(true, 20);
    assert!(working > 0, "the working-set check never applied");
    let (with_check, called, _) = run(true, 0);
    let (always, called_always, _) = run(false, 0);
    assert_eq!(called_always, 2400);
    assert!(called > 0 && called < 2400, "{called} of 2400 cycles called Clarabel");
    // Clarabel's own per-solve allocations (its internal timers), measured on
    // a bare persistent solver: tandem's code must add none.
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
    let per_solve = (allocations() - b0) / 100;
    assert!(per_solve <= 2, "a bare Clarabel solve allocates {per_solve} times");
    assert_eq!(
        always,
        2400 * per_solve,
        "2400 QP cycles (one solve each) allocated {always} times; Clarabel alone {per_solve} per solve"
    );
    assert_eq!(
        with_check,
        called * per_solve,
        "2400 QP cycles ({called} solves) allocated {with_check} times; Clarabel alone {per_solve} per solve"
    );
    assert_eq!(
        checks,
        called_checks * per_solve,
        "with the working-set check: {checks} allocations, {called_checks} Clarabel calls"
    );
}
