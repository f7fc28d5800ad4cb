//! The QP controller (docs/qp.md#the-qp-controller, §9 "QP approach", §10.8–9): equivalence with
//! the closed forms T1–T3, persistent vs freshly built solver, constraint
//! satisfaction, the Q2/Q2b/Q3 outcomes and the fallback chain.

mod common;

use common::*;
use nalgebra::{DMatrix, DVector};
use proptest::prelude::{ProptestConfig, Strategy, prop_assert, proptest};
use tandem::collision::{CollisionWorld, Obstacle, ObstacleShape};
use tandem::control::{
    Backend, ControlStatus, Controller, Fallback, ObstacleDamper, PinvController, PinvSettings, QpController,
    QpFailure, QpSettings, SolvedBy, Target,
};
use tandem::criteria::{Criterion, CriterionKind};
use tandem::problem::Scenario;
use tandem::sim::{LogRow, simulate};
use tandem::task::Task;
use tandem::trajectory::{OrientationPath, PositionPath, Reference, TimeLaw};
use tandem::{Measure, TaskRows};

fn criteria(robot: &tandem::MobileManipulator, rows: TaskRows) -> Vec<Criterion> {
    let na = robot.arm().dof();
    vec![
        Criterion {
            kind: CriterionKind::JointCentering {
                target: vec![0.3; na],
                range: vec![1.0; na],
            },
            gain: 0.7,
        },
        Criterion {
            kind: CriterionKind::Manipulability {
                measure: Measure::Whole,
                rows,
            },
            gain: 0.5,
        },
    ]
}

/// QP settings without any inequality and with tight tolerances, solved
/// by `backend`.
fn unconstrained(robot: &tandem::MobileManipulator, backend: Backend) -> QpSettings {
    let mut s = QpSettings::for_robot(robot);
    s.velocity.lower = vec![f64::NEG_INFINITY; robot.n_u()];
    s.velocity.upper = vec![f64::INFINITY; robot.n_u()];
    s.wheel_speed = None;
    s.solver.tol_gap_abs = 1e-10;
    s.solver.tol_gap_rel = 1e-10;
    s.solver.tol_feas = 1e-10;
    s.solver.backend = backend;
    s
}

const BACKENDS: [Backend; 2] = [Backend::ActiveSet, Backend::Clarabel];

const CASES: [(&str, TaskRows); 3] = [
    ("pmm2r.toml", TaskRows::PlanarPosition),
    ("frankie.toml", TaskRows::Pose),
    ("omni_panda.toml", TaskRows::Position),
];

#[test]
fn t1_hard_qp_without_inequalities_is_the_pseudo_inverse_law() {
    for ((file, rows), backend) in CASES.into_iter().flat_map(|c| BACKENDS.map(|b| (c, b))) {
        let robot = robot_file(file);
        let task = Task::new(rows, &[2.0], 2.0).unwrap();
        let settings = unconstrained(&robot, backend);
        let mut qp = QpController::new(&robot, task.clone(), criteria(&robot, rows), vec![], settings).unwrap();
        assert_eq!(qp.n_inequalities(), 0);
        let mut pinv =
            PinvController::new(&robot, task, criteria(&robot, rows), vec![], PinvSettings::default()).unwrap();
        let reference = line_reference();
        let mut rng = Rng::new(81);
        for _ in 0..20 {
            let q = random_q(&robot, &mut rng);
            let t = rng.uniform(0.0, 5.0);
            let target = reference.sample(t);
            let a = qp.control(&q, &target).unwrap().clone();
            let b = pinv.control(&q, &target).unwrap();
            assert_eq!(a.status, ControlStatus::Solved);
            let err = a.u.iter().zip(&b.u).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
            assert!(err <= 1e-7, "{file} {backend:?}: ‖η_QP − η_pinv‖∞ = {err:e}");
            assert_eq!(qp.clarabel_called(), backend == Backend::Clarabel);
        }
    }
}

#[test]
fn t2_weighted_hard_qp_is_the_weighted_pseudo_inverse() {
    for ((file, rows), backend) in CASES.into_iter().flat_map(|c| BACKENDS.map(|b| (c, b))) {
        let robot = robot_file(file);
        let mut rng = Rng::new(82);
        let mut settings = unconstrained(&robot, backend);
        settings.weights = rng.vec(robot.n_u(), 0.2, 5.0);
        let task = Task::new(rows, &[2.0], 2.0).unwrap();
        let mut qp = QpController::new(&robot, task, criteria(&robot, rows), vec![], settings.clone()).unwrap();
        for _ in 0..20 {
            let q = random_q(&robot, &mut rng);
            let eta = DVector::from_column_slice(qp.control(&q, &line_reference().sample(1.0)).unwrap().eta());
            let j = qp.tracking().task_jacobian().clone();
            let b = DVector::from_column_slice(qp.tracking().velocity_reference());
            let c = DVector::from_column_slice(qp.tracking().criterion_gradient());
            let n = j.ncols();
            let qinv = DMatrix::from_diagonal(&DVector::from_iterator(
                n,
                settings.weights[..n].iter().map(|w| 1.0 / w),
            ));
            let g = -&qinv * &c;
            let jq = &qinv * j.transpose() * (&j * &qinv * j.transpose()).try_inverse().unwrap();
            let expected = &jq * &b + (DMatrix::identity(n, n) - &jq * &j) * &g;
            let err = (&eta - &expected).abs().max();
            assert!(err <= 1e-7, "{file} {backend:?}: T2 error {err:e}");
        }
    }
}

#[test]
fn t3_soft_qp_is_damped_least_squares_on_the_residual() {
    for ((file, rows), backend) in CASES.into_iter().flat_map(|c| BACKENDS.map(|b| (c, b))) {
        let robot = robot_file(file);
        for lambda in [1e2, 1e4, 1e6] {
            let mut settings = unconstrained(&robot, backend);
            settings.soft_task = true;
            settings.slack_weight = lambda;
            let task = Task::new(rows, &[2.0], 2.0).unwrap();
            let mut qp = QpController::new(&robot, task, criteria(&robot, rows), vec![], settings).unwrap();
            let mut rng = Rng::new(83);
            for _ in 0..10 {
                let q = random_q(&robot, &mut rng);
                let eta = DVector::from_column_slice(qp.control(&q, &line_reference().sample(2.0)).unwrap().eta());
                let j = qp.tracking().task_jacobian().clone();
                let b = DVector::from_column_slice(qp.tracking().velocity_reference());
                let g = -DVector::from_column_slice(qp.tracking().criterion_gradient());
                let m = j.nrows();
                let inner = (&j * j.transpose() + DMatrix::identity(m, m) / lambda)
                    .try_inverse()
                    .unwrap();
                let expected = &g + j.transpose() * inner * (&b - &j * &g);
                let err = (&eta - &expected).abs().max();
                assert!(err <= 1e-7, "{file} {backend:?} λ = {lambda}: T3 error {err:e}");
            }
        }
    }
}

/// The scenario's QP controller with the given backend and, when given, all
/// Clarabel tolerances set to `tol`.
fn qp_with(s: &Scenario, backend: Backend, tol: Option<f64>) -> QpController {
    let mut settings = s.qp_settings().unwrap();
    // The comparisons call `control` along a driven trajectory without
    // committing: a limit relative to the previous command would hold every
    // command within a·dt of zero. They compare the QP without it (the
    // acceleration limit has its own tests).
    settings.acceleration = None;
    settings.solver.backend = backend;
    if let Some(t) = tol {
        settings.solver.tol_gap_abs = t;
        settings.solver.tol_gap_rel = t;
        settings.solver.tol_feas = t;
    }
    s.qp_controller_with(settings).unwrap()
}

#[test]
fn persistent_solver_equals_a_fresh_one_over_a_trajectory() {
    use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver};
    let s = scenario("qp_q2_obstacle.toml");
    let mut qp = qp_with(&s, Backend::Clarabel, None);
    let mut worst: f64 = 0.0;
    let mut worst_independent: f64 = 0.0;
    let mut binding = 0;
    drive(&s, 2400, 0.01, |k, t, q| {
        let u = qp.control(q, &s.reference.sample(t)).unwrap().u.clone();
        assert!(qp.clarabel_called());
        if k % 20 == 0 {
            // The same QP assembled independently (slack form over (u, δ)).
            let (v, status) = spec_soft_qp(&qp, 1e-8);
            assert_eq!(status, clarabel::solver::SolverStatus::Solved);
            let d = u.iter().zip(&v).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            worst_independent = worst_independent.max(d);
        }
        binding += qp.binding_dampers();
        let cp = qp.clarabel_problem();
        let tol = qp.settings().solver.tol_feas;
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .equilibrate_enable(false)
            .tol_gap_abs(tol)
            .tol_gap_rel(tol)
            .tol_feas(tol)
            .build()
            .unwrap();
        let mut fresh = DefaultSolver::new(&cp.p, &cp.q, &cp.a, &cp.b, &cp.cones, settings).unwrap();
        fresh.solve();
        let d = u
            .iter()
            .zip(&fresh.solution.x)
            .zip(&cp.offset)
            .map(|((x, y), o)| (x - (o + y)).abs())
            .fold(0.0, f64::max);
        worst = worst.max(d);
        u
    });
    assert!(worst <= 1e-7, "persistent vs fresh: {worst:e}");
    assert!(
        worst_independent <= 1e-5,
        "persistent vs independent assembly: {worst_independent:e}"
    );
    assert!(binding > 0, "the trajectory must exercise binding damper rows");
}

/// docs/qp.md#clarabel-standard-form's soft QP built independently: x = (u, δ), P = blockdiag(Q, λI),
/// A = [[J̄ 0 I], [G 0 0]], cones [Zero(m), Nonnegative(n_in)].
fn spec_soft_qp(qp: &QpController, tol: f64) -> (Vec<f64>, clarabel::solver::SolverStatus) {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SupportedConeT};
    let tr = qp.tracking();
    let j = tr.task_jacobian();
    let (g, h) = qp.inequalities();
    let (m, n_eta, n_u) = (j.nrows(), j.ncols(), g.ncols());
    let n_x = n_u + m;
    let mut a = DMatrix::zeros(m + h.len(), n_x);
    a.view_mut((0, 0), (m, n_eta)).copy_from(j);
    a.view_mut((0, n_u), (m, m)).fill_with_identity();
    a.view_mut((m, 0), (h.len(), n_u)).copy_from(&g);
    let rows: Vec<Vec<f64>> = a.row_iter().map(|r| r.iter().copied().collect()).collect();
    let a = CscMatrix::from(&rows);
    let mut pdiag = qp.settings().weights.clone();
    pdiag.extend(vec![qp.settings().slack_weight; m]);
    let p = CscMatrix::new(n_x, n_x, (0..=n_x).collect(), (0..n_x).collect(), pdiag);
    let mut q = vec![0.0; n_x];
    q[..n_eta].copy_from_slice(tr.criterion_gradient());
    let mut b = tr.velocity_reference().to_vec();
    b.extend(&h);
    let mut cones = vec![SupportedConeT::ZeroConeT(m)];
    if !h.is_empty() {
        cones.push(SupportedConeT::NonnegativeConeT(h.len()));
    }
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(tol)
        .tol_gap_rel(tol)
        .tol_feas(tol)
        .build()
        .unwrap();
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).unwrap();
    solver.solve();
    (solver.solution.x[..n_u].to_vec(), solver.solution.status)
}

#[test]
fn condensed_soft_qp_equals_the_spec_slack_form_with_binding_rows() {
    // The controller solves the soft QP with δ eliminated and shifted by the
    // closed form u₀; the docs/qp.md#clarabel-standard-form form with explicit slack columns must give
    // the same u at states where inequality rows bind.
    for file in [
        "qp_q2_obstacle.toml",
        "qp_q3_manipulability.toml",
        "s1_whiteboard_qp.toml",
    ] {
        let s = scenario(file);
        assert!(s.qp_settings().unwrap().soft_task);
        for backend in BACKENDS {
            let mut qp = qp_with(&s, backend, Some(1e-10));
            let (mut worst, mut compared, mut binding): (f64, usize, usize) = (0.0, 0, 0);
            let steps = (s.simulation.duration / s.simulation.dt) as usize;
            drive(&s, steps, s.simulation.dt, |k, t, q| {
                let cmd = qp.control(q, &s.reference.sample(t)).unwrap().clone();
                if k % 10 == 0 && cmd.status == ControlStatus::Solved {
                    // The reference at 1e−12: with the next-step check's rows
                    // next to the obstacle rows of the same corner (nearly
                    // parallel), Clarabel at 1e−10 on the slack form (λ_δ = 1e6)
                    // is off by up to 3e−6 while the controller's command
                    // meets its KKT certificate.
                    let (u, status) = spec_soft_qp(&qp, 1e-12);
                    assert_eq!(status, clarabel::solver::SolverStatus::Solved);
                    let d = u.iter().zip(&cmd.u).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                    worst = worst.max(d);
                    compared += 1;
                    binding += usize::from(qp.max_violation() > -1e-6);
                }
                cmd.u
            });
            assert!(compared > 10, "{file}: {compared} comparisons");
            assert!(binding > 0, "{file}: no comparison with a binding row");
            assert!(worst <= 1e-6, "{file} {backend:?}: condensed vs slack form {worst:e}");
        }
    }
}

/// The QP's cost at u, `½uᵀQu + cᵀη (+ ½λ_δ‖b − J̄η‖² when soft)`, and
/// `½dᵀHd` with its Hessian H (`Q`, or `Q + λ_δJ̄ᵀJ̄` when soft).
fn qp_cost(qp: &QpController, u: &[f64], d: &[f64]) -> (f64, f64) {
    let tr = qp.tracking();
    let (j, b, c) = (tr.task_jacobian(), tr.velocity_reference(), tr.criterion_gradient());
    let st = qp.settings();
    let lambda = if st.soft_task { st.slack_weight } else { 0.0 };
    let mut cost = 0.0;
    let mut curv = 0.0;
    for i in 0..u.len() {
        cost += 0.5 * st.weights[i] * u[i] * u[i];
        curv += 0.5 * st.weights[i] * d[i] * d[i];
    }
    cost += c.iter().zip(u).map(|(a, b)| a * b).sum::<f64>();
    for r in 0..j.nrows() {
        let ju: f64 = (0..j.ncols()).map(|k| j[(r, k)] * u[k]).sum();
        let jd: f64 = (0..j.ncols()).map(|k| j[(r, k)] * d[k]).sum();
        cost += 0.5 * lambda * (b[r] - ju).powi(2);
        curv += 0.5 * lambda * jd * jd;
    }
    (cost, curv)
}

/// `(½ΔᵀHΔ − (f(other) − f(u))) / (1 + |f(u)|)`, Δ = other − u, for the
/// last cycle's QP. If u is the minimiser and `other` is feasible, strong
/// convexity makes this ≤ 0: a positive value beyond the tolerance a test
/// allows for `other`'s own row violations means u is not the minimiser.
fn convexity_margin(qp: &QpController, u: &[f64], other: &[f64]) -> f64 {
    let diff: Vec<f64> = u.iter().zip(other).map(|(a, b)| b - a).collect();
    let (fu, _) = qp_cost(qp, u, &diff);
    let (fo, curv) = qp_cost(qp, other, &diff);
    (curv - (fo - fu)) / (1.0 + fu.abs())
}

#[test]
fn active_set_and_clarabel_agree_and_every_command_is_certified() {
    // Along each scenario (driven by the active-set controller), the
    // active-set and the Clarabel backends reach the same status; the
    // active-set command carries a certificate that holds, and it is at least
    // as good as Clarabel's by the margin strong convexity gives the
    // minimiser u* over any feasible u: f(u) − f(u*) ≥ ½(u − u*)ᵀH(u − u*).
    // The second field: the file's QP binds rows, so active rows must occur.
    // The last case is Q2 with the hard task (equality rows in the active
    // set; a fallback to the soft task would be reported and checked).
    for (file, binds, hard) in [
        ("qp_q2_obstacle.toml", true, false),
        ("qp_q0_equivalence.toml", false, false),
        ("s2_omni_circle_qp.toml", false, false),
        ("qp_q2b_dampers_only.toml", true, false),
        ("qp_q3_manipulability.toml", true, false),
        ("s1_whiteboard_qp.toml", true, false),
        ("qp_q2_obstacle.toml", true, true),
    ] {
        let s = scenario(file);
        assert_eq!(s.qp_settings().unwrap().solver.backend, Backend::ActiveSet);
        let build = |backend: Backend| {
            let mut settings = s.qp_settings().unwrap();
            settings.solver.backend = backend;
            settings.solver.tol_gap_abs = 1e-9;
            settings.solver.tol_gap_rel = 1e-9;
            settings.solver.tol_feas = 1e-9;
            if hard {
                settings.soft_task = false;
            }
            s.qp_controller_with(settings).unwrap()
        };
        let mut fast = build(Backend::ActiveSet);
        let mut reference = build(Backend::Clarabel);
        let file = if hard {
            format!("{file} (hard)")
        } else {
            file.to_string()
        };
        let (mut worst, mut worst_margin, mut compared) = (0.0_f64, f64::NEG_INFINITY, 0);
        let (mut closed, mut active, mut called, mut fell_back) = (0, 0, 0, 0);
        let steps = (s.simulation.duration / s.simulation.dt) as usize;
        drive(&s, steps, s.simulation.dt, |k, t, q| {
            let target = s.reference.sample(t);
            let a = fast.step(q, &target).unwrap().clone();
            // Both remember the driven command (the acceleration limit is
            // relative to it), so that they answer the same QP.
            let b = reference.control(q, &target).unwrap().clone();
            reference.commit(&a.u);
            assert_eq!(a.status.name(), b.status.name(), "{file} step {k}");
            match fast.solved_by() {
                SolvedBy::ClosedForm => closed += 1,
                SolvedBy::ActiveSet { active: rows, .. } => {
                    assert!(rows > 0);
                    active += 1;
                }
                SolvedBy::Clarabel => called += 1,
                SolvedBy::Fallback => panic!("{file} step {k}: no QP answered"),
            }
            assert_eq!(fast.clarabel_called(), fast.solved_by() == SolvedBy::Clarabel);
            let cert = a.diagnostics.certificate.expect("a QP command has a certificate");
            assert!(cert.certified(), "{file} step {k}: {cert:?}");
            match a.status {
                ControlStatus::Solved => assert!(fast.max_violation() <= 1e-7, "{file} step {k}"),
                ControlStatus::FellBack {
                    fallback: Fallback::SoftTask,
                    reason: QpFailure::Infeasible,
                    ..
                } => {
                    assert!(hard, "{file} step {k}: only the hard task falls back");
                    fell_back += 1;
                }
                other => panic!("{file} step {k}: {other:?}"),
            }
            if a.status == ControlStatus::Solved {
                let d = a.u.iter().zip(&b.u).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
                worst = worst.max(d);
                compared += 1;
                // Clarabel's command may violate rows by ~1e−9, which can put
                // its cost below the minimum by about that much times the
                // multipliers; the tolerance is relative to the cost.
                let margin = convexity_margin(&fast, &a.u, &b.u);
                worst_margin = worst_margin.max(margin);
                assert!(margin <= 1e-9, "{file} step {k}: relative margin {margin:e}");
            }
            a.u
        });
        eprintln!(
            "{file}: {closed} closed form, {active} active set, {called} Clarabel, {fell_back} fallbacks; \
             max |Δu| {worst:e} over {compared}, worst relative margin {worst_margin:e}"
        );
        assert!(closed > 0, "{file}: the closed form never applied");
        assert_eq!(
            called, 0,
            "{file}: the active set certifies every cycle of the shipped scenarios"
        );
        if binds {
            assert!(active > 0, "{file}: no active row");
        }
        // Without binding rows the closed form is T3 and Clarabel is
        // accurate: the commands agree outright. (With binding rows and a
        // cost near 0, Clarabel's absolute gap test stops up to ~1e−5 away
        // in u, inside the feasible set: Q2b.)
        if !binds {
            assert!(worst <= 1e-7, "{file}: active set vs Clarabel {worst:e}");
        }
    }
}

fn run(s: &Scenario) -> (Vec<LogRow>, usize, usize, f64) {
    // Runs with the scenario's QP controller, recording damper activity and
    // the worst row violation of the cycles labelled `solved`, measured
    // again on the rows the controller exposes.
    let mut qp = s.qp_controller().unwrap();
    let mut monitor = s.monitor().unwrap();
    let mut active = 0;
    let mut binding = 0;
    let mut worst = f64::NEG_INFINITY;
    struct Probe<'a> {
        qp: &'a mut QpController,
        active: &'a mut usize,
        binding: &'a mut usize,
        worst: &'a mut f64,
    }
    impl Controller for Probe<'_> {
        fn name(&self) -> &str {
            "qp"
        }
        fn robot(&self) -> &tandem::MobileManipulator {
            self.qp.robot()
        }
        fn control(&mut self, q: &[f64], target: &Target) -> tandem::Result<&tandem::control::Command> {
            self.qp.control(q, target)?;
            *self.active += self.qp.active_dampers();
            *self.binding += usize::from(self.qp.binding_dampers() > 0);
            let cmd = self.qp.last_command();
            assert_eq!(cmd.status, ControlStatus::Solved, "target p* = {}", target.position);
            let (g, h) = self.qp.inequalities();
            let lhs = &g * DVector::from_column_slice(&cmd.u);
            let violation = lhs.iter().zip(&h).map(|(l, h)| l - h).fold(f64::NEG_INFINITY, f64::max);
            *self.worst = self.worst.max(violation);
            Ok(self.qp.last_command())
        }
        fn commit(&mut self, u: &[f64]) {
            self.qp.commit(u);
        }
        fn step(&mut self, q: &[f64], target: &Target) -> tandem::Result<&tandem::control::Command> {
            let u = self.control(q, target)?.u.clone();
            self.commit(&u);
            Ok(self.qp.last_command())
        }
        fn world(&self) -> &CollisionWorld {
            self.qp.world()
        }
        fn world_mut(&mut self) -> &mut CollisionWorld {
            self.qp.world_mut()
        }
    }
    let mut probe = Probe {
        qp: &mut qp,
        active: &mut active,
        binding: &mut binding,
        worst: &mut worst,
    };
    let out = simulate(
        &mut probe,
        &mut s.reference.clone(),
        &mut monitor,
        &s.q0,
        &s.simulation,
        &mut |_| {},
    )
    .unwrap();
    assert!(out.error.is_none());
    (out.rows, active, binding, worst)
}

fn max_error_after(rows: &[LogRow], t0: f64) -> f64 {
    rows.iter()
        .filter(|r| r.t > t0)
        .map(|r| r.error_norm)
        .fold(0.0, f64::max)
}

#[test]
fn q2_dampers_keep_the_robot_clear_and_track() {
    let (rows, active, binding, worst) = run(&scenario("qp_q2_obstacle.toml"));
    let d = rows.iter().filter_map(|r| r.min_distance).fold(f64::INFINITY, f64::min);
    assert!(d >= 0.1 - 1e-3 && (d - 0.1018).abs() < 1e-3, "Q2 d_min = {d}");
    assert!(
        active > 100 && binding > 0,
        "damper rows active {active}, binding steps {binding}"
    );
    assert!(worst <= 1e-6, "max row violation {worst:e}");
    let e = max_error_after(&rows, 3.0);
    assert!(e <= 1e-3, "max‖e‖ (t > 3 s) = {e:e}");
    assert!(rows.iter().all(|r| r.status == "solved"));
    // Joint limits hold after integration: q2 ≥ 0.3 + ρ_s − tol.
    assert!(rows.iter().all(|r| r.q[4] >= 0.35 - 1e-3));
}

#[test]
fn q2b_dampers_alone_brake_but_do_not_steer() {
    let (rows, _, binding, worst) = run(&scenario("qp_q2b_dampers_only.toml"));
    let d = rows.iter().filter_map(|r| r.min_distance).fold(f64::INFINITY, f64::min);
    assert!(d >= 0.1 - 1e-3 && (d - 0.1001).abs() < 1e-3, "Q2b d_min = {d}");
    let e = max_error_after(&rows, 3.0);
    assert!((e - 4.8e-2).abs() < 5e-3, "max‖e‖ (t > 3 s) = {e:e}");
    assert!(binding > 0 && worst <= 1e-6);
}

#[test]
fn q3_joint_damper_prevents_the_g3_pathology() {
    let (rows, _, binding, _) = run(&scenario("qp_q3_manipulability.toml"));
    let w = rows.iter().map(|r| r.manipulability).sum::<f64>() / rows.len() as f64;
    assert!((w - 1.522).abs() < 2e-3 && w > 1.038, "mean w = {w}");
    let q2 = rows.iter().map(|r| r.q[4]).fold(f64::INFINITY, f64::min);
    // Under ZOH the damper row −q̇2 ≤ ξ(q2 − q_min − ρ_s)/(ρ_i − ρ_s) gives
    // q2(k+1) − 0.55 ≥ (1 − dt ξ/(ρ_i − ρ_s))(q2(k) − 0.55): q2 never goes
    // below q_min + ρ_s = 0.55 (up to the rows' tolerance times dt).
    assert!(q2 >= 0.55 - 1e-8, "min q2 = {q2}");
    assert!((q2 - 0.550).abs() < 1e-3, "min q2 = {q2}");
    assert!(max_error_after(&rows, 3.0) <= 1e-3 && binding > 0);
}

#[test]
fn an_obstacle_on_the_path_with_the_hard_task_falls_back() {
    // The blackboard reference passes through a ball: the hard task and the
    // damper conflict once the EE approaches it.
    let robot = robot_file("pmm2r.toml");
    let task = Task::new(TaskRows::PlanarPosition, &[2.0], 2.0).unwrap();
    let reference = Reference {
        position: PositionPath::Line {
            start: nalgebra::Vector3::new(0.2, 0.8, 0.0),
            end: nalgebra::Vector3::new(3.2, 0.8, 0.0),
            start_time: 0.0,
            duration: 10.0,
            time_law: TimeLaw::Linear,
        },
        orientation: OrientationPath::Constant {
            rotation: nalgebra::Matrix3::identity(),
        },
    };
    let ball = Obstacle::new(
        "ball",
        ObstacleShape::Ball { radius: 0.1 },
        tandem::math::transform_from_xyz_rpy([1.5, 0.8, 0.0], [0.0; 3]),
    );
    let mut settings = QpSettings::for_robot(&robot);
    settings.obstacles = Some(ObstacleDamper {
        influence: 0.3,
        stopping: 0.1,
        gain: 1.0,
        max_rows: None,
    });
    for backend in BACKENDS {
        let mut settings = settings.clone();
        settings.solver.backend = backend;
        let mut qp = QpController::new(&robot, task.clone(), vec![], vec![ball.clone()], settings).unwrap();
        let mut q = vec![0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_4, std::f64::consts::FRAC_PI_2];
        let mut next = q.clone();
        let (mut fell_back, mut solved, mut d_min) = (0, 0, f64::INFINITY);
        for k in 0..1000 {
            let cmd = qp.step(&q, &reference.sample(k as f64 * 0.01)).unwrap().clone();
            assert!(cmd.u.iter().all(|v| v.is_finite()));
            d_min = d_min.min(qp.tracking().world().min_distance().unwrap());
            match cmd.status {
                ControlStatus::FellBack {
                    fallback,
                    reason,
                    unmet,
                } => {
                    assert_eq!(fallback, Fallback::SoftTask, "{backend:?} step {k}: {reason}");
                    assert_eq!(reason, QpFailure::Infeasible, "{backend:?} step {k}");
                    assert!(unmet.none(), "{backend:?} step {k}: the soft task keeps every row");
                    fell_back += 1;
                }
                ControlStatus::Solved => {
                    // Every row and the task equality J̄η = b, checked on
                    // the data the cycle exposes.
                    solved += 1;
                    let (g, h) = qp.inequalities();
                    let u = DVector::from_column_slice(&cmd.u);
                    let worst = (&g * &u)
                        .iter()
                        .zip(&h)
                        .map(|(l, h)| l - h)
                        .fold(f64::NEG_INFINITY, f64::max);
                    assert!(worst <= 1e-7, "{backend:?} step {k}: row violated by {worst:e}");
                    let tr = qp.tracking();
                    let j = tr.task_jacobian();
                    let eta = DVector::from_column_slice(cmd.eta());
                    let b = DVector::from_column_slice(tr.velocity_reference());
                    let eq = (j * eta - &b).abs().max();
                    assert!(
                        eq <= 1e-7 * (1.0 + b.abs().max()),
                        "{backend:?} step {k}: ‖J̄η − b‖ = {eq:e}"
                    );
                }
                other => panic!("{backend:?} step {k}: {other:?}"),
            }
            robot.integrate(&q, &cmd.u, 0.01, &mut next).unwrap();
            q.copy_from_slice(&next);
        }
        assert!(
            fell_back > 0 && solved > 0,
            "{backend:?}: {fell_back} fallbacks, {solved} solved"
        );
        // The dampers' stopping distance holds along the whole run (ZOH).
        assert!(d_min >= 0.1 - 1e-3, "{backend:?}: d_min = {d_min}");
    }
}

#[test]
fn conflicting_inequalities_fall_back_to_the_relaxed_dampers_within_bounds() {
    // q2 starts below its lower limit: the damper demands q̇2 ≥ 3 rad/s while
    // the velocity bound allows 1.5 rad/s — no u satisfies both, even with a
    // soft task.
    let s = scenario("qp_q3_manipulability.toml");
    let mut qp = s.qp_controller().unwrap();
    let q = [0.0, 0.0, 0.0, 0.785, -1.0];
    let cmd = qp.control(&q, &s.reference.sample(0.0)).unwrap().clone();
    match cmd.status {
        ControlStatus::FellBack {
            fallback: Fallback::RelaxedDampers,
            reason: QpFailure::Infeasible,
            unmet,
        } => assert!(unmet.joint_limits && !unmet.velocity && !unmet.obstacles, "{unmet:?}"),
        other => panic!("expected the relaxed-damper fallback, got {other:?}"),
    }
    // The relaxed QP is certified for its own rows, and it drives q2 back
    // towards its range about as fast as the bound allows (σ is minimised
    // together with a 1e−6-weighted tracking cost, so it is minimal up to
    // that trade-off).
    assert!(cmd.diagnostics.certificate.unwrap().certified());
    assert!((cmd.u[3] - 1.5).abs() < 1e-4, "q̇2 = {}", cmd.u[3]);
    let (lo, hi) = (&qp.settings().velocity.lower, &qp.settings().velocity.upper);
    assert!(
        cmd.u
            .iter()
            .zip(lo.iter().zip(hi))
            .all(|(u, (l, h))| *u >= l - 1e-12 && *u <= h + 1e-12)
    );
    assert!(cmd.u.iter().any(|u| u.abs() > 1e-6), "the fallback still moves");
}

#[test]
fn bad_qp_settings_are_rejected() {
    let robot = robot_file("pmm2r.toml");
    let task = Task::new(TaskRows::PlanarPosition, &[2.0], 2.0).unwrap();
    let mut cases: Vec<(&str, QpSettings)> = vec![];
    let base = QpSettings::for_robot(&robot);
    let mut s = base.clone();
    s.weights = vec![1.0; 3];
    cases.push(("weights length", s));
    let mut s = base.clone();
    s.weights[0] = 0.0;
    cases.push(("zero weight", s));
    let mut s = base.clone();
    s.slack_weight = -1.0;
    cases.push(("slack weight", s));
    let mut s = base.clone();
    s.solver.max_iter = 0;
    cases.push(("max_iter", s));
    let mut s = base.clone();
    s.velocity.lower[0] = 0.1;
    cases.push(("bounds exclude zero", s));
    let mut s = base.clone();
    s.joint_limits = Some(QpSettings::joint_damper(&robot, 0.1, 0.2, 1.0));
    cases.push(("stopping ≥ influence", s));
    // Obstacle dampers without obstacles are valid: the world is an input
    // that may be empty at construction (obstacles come later).
    let mut dampers_only = base;
    dampers_only.obstacles = Some(ObstacleDamper {
        influence: 0.3,
        stopping: 0.1,
        gain: 1.0,
        max_rows: None,
    });
    let ball = || {
        vec![Obstacle::new(
            "ball",
            ObstacleShape::Ball { radius: 0.1 },
            tandem::math::transform_from_xyz_rpy([2.0, 0.0, 0.0], [0.0; 3]),
        )]
    };
    let mut with_obstacles: Vec<(&str, QpSettings, &str)> = vec![];
    let damper = ObstacleDamper {
        influence: 0.3,
        stopping: 0.1,
        gain: 1.0,
        max_rows: None,
    };
    let mut s = QpSettings::for_robot(&robot);
    s.obstacles = Some(ObstacleDamper {
        max_rows: Some(0),
        ..damper
    });
    with_obstacles.push(("no obstacle rows", s, "max_rows"));
    let mut s = QpSettings::for_robot(&robot);
    s.obstacles = Some(ObstacleDamper {
        stopping: -0.1,
        ..damper
    });
    with_obstacles.push(("negative stopping distance", s, "obstacle_dampers"));
    let mut s = QpSettings::for_robot(&robot);
    let mut j = QpSettings::joint_damper(&robot, 0.3, 0.05, 1.0);
    j.min[1] = 2.9;
    j.max[1] = 2.8;
    s.joint_limits = Some(j.clone());
    with_obstacles.push(("q_min > q_max", s, "q_min[1]"));
    let mut s = QpSettings::for_robot(&robot);
    j.min[1] = f64::NAN;
    s.joint_limits = Some(j);
    with_obstacles.push(("NaN limit", s, "q_min[1]"));
    for (what, s) in cases {
        let err = QpController::new(&robot, task.clone(), vec![], vec![], s).err();
        assert!(err.is_some(), "{what}: accepted");
    }
    for (what, s, field) in with_obstacles {
        let err = QpController::new(&robot, task.clone(), vec![], ball(), s).unwrap_err();
        assert!(err.to_string().contains(field), "{what}: {err}");
    }
    let mut qp = QpController::new(&robot, task.clone(), vec![], vec![], dampers_only)
        .unwrap_or_else(|e| panic!("dampers without obstacles: {e}"));
    assert_eq!(qp.tracking().world().n_obstacles(), 0);
    let q = [0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_4, std::f64::consts::FRAC_PI_2];
    let target = Target::at(nalgebra::Vector3::new(0.5, 0.8, 0.0));
    let cmd = qp.step(&q, &target).unwrap();
    assert_eq!(cmd.status, ControlStatus::Solved, "dampers without obstacles");
}

/// A PMM-2R-like robot with random geometry and a disc placed right next to
/// the platform's path, so that the dampers must act.
fn random_case() -> impl Strategy<Value = (f64, f64, f64, f64, f64, f64)> {
    (
        0.1..0.3f64,
        0.4..0.6f64,
        0.4..0.6f64,
        0.6..1.8f64,
        0.0..0.08f64,
        0.05..0.15f64,
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(10))]

    #[test]
    fn constraints_hold_at_every_step_and_after_integration((a, l1, l2, x_obs, gap, r_obs) in random_case()) {
        let text = std::fs::read_to_string(problems_dir().join("pmm2r.toml")).unwrap()
            .replace("xyz = [0.2, 0.0, 0.0]", &format!("xyz = [{a}, 0.0, 0.0]"))
            .replace("d = 0.5,", &format!("d = {l1},"))
            .replace("tool = { xyz = [0.5, 0.0, 0.0] }", &format!("tool = {{ xyz = [{l2}, 0.0, 0.0] }}"));
        let robot = tandem::MobileManipulator::from_toml_str(&text, &problems_dir()).unwrap();
        let task = Task::new(TaskRows::PlanarPosition, &[2.0], 2.0).unwrap();
        let reference = Reference {
            position: PositionPath::Line {
                start: nalgebra::Vector3::new(a, l1 + 0.3, 0.0),
                end: nalgebra::Vector3::new(a + 2.5, l1 + 0.3, 0.0),
                start_time: 0.0,
                duration: 10.0,
                time_law: TimeLaw::Quintic,
            },
            orientation: OrientationPath::Constant { rotation: nalgebra::Matrix3::identity() },
        };
        // Free run (no dampers) to find where the platform goes; the disc is
        // then put across that path at x_obs, overlapping the platform by
        // `gap`, so that the dampers must act.
        let q_start = vec![0.0, 0.0, 0.0, 0.3, 1.2];
        let path_y = {
            let mut free = QpController::new(&robot, task.clone(), vec![], vec![], QpSettings::for_robot(&robot)).unwrap();
            let (mut q, mut next) = (q_start.clone(), q_start.clone());
            let mut best = (f64::INFINITY, 0.0);
            for k in 0..1100 {
                let u = free.control(&q, &reference.sample(k as f64 * 0.01)).unwrap().u.clone();
                robot.integrate(&q, &u, 0.01, &mut next).unwrap();
                q.copy_from_slice(&next);
                if (q[0] - x_obs).abs() < best.0 {
                    best = ((q[0] - x_obs).abs(), q[1]);
                }
            }
            best.1
        };
        let y_obs = path_y - (0.25 + r_obs) + gap;
        let disc = Obstacle::new("disc", ObstacleShape::Cylinder { half_height: 1.0, radius: r_obs },
            tandem::math::transform_from_xyz_rpy([x_obs, y_obs, 0.0], [0.0; 3]));
        let mut settings = QpSettings::for_robot(&robot);
        settings.soft_task = true;
        settings.obstacles = Some(ObstacleDamper { influence: 0.3, stopping: 0.1, gain: 1.0, max_rows: None });
        let mut jl = QpSettings::joint_damper(&robot, 0.3, 0.05, 1.0);
        jl.min[1] = 0.3;
        jl.max[1] = 2.8;
        settings.joint_limits = Some(jl);
        let mut world = tandem::collision::CollisionWorld::new(&robot, vec![disc.clone()]).unwrap();
        let mut kin = tandem::Kinematics::new(&robot);
        let mut qp = QpController::new(&robot, task, vec![], vec![disc], settings).unwrap();
        let mut q = q_start.clone();
        let mut next = q.clone();
        let mut probe = q.clone();
        let mut binding = 0;
        let mut dmin = f64::INFINITY;
        let distance = |world: &mut tandem::collision::CollisionWorld, kin: &mut tandem::Kinematics, q: &[f64]| {
            kin.update(q).unwrap();
            world.update(kin).unwrap();
            world.min_distance().unwrap()
        };
        for k in 0..1100 {
            let cmd = qp.step(&q, &reference.sample(k as f64 * 0.01)).unwrap().clone();
            prop_assert!(cmd.status == ControlStatus::Solved, "status {:?}", cmd.status);
            let u = &cmd.u;
            // The rows built independently, from their definitions:
            // velocity bounds |v| ≤ 0.5, |ω| ≤ 1, |q̇| ≤ 1.5 (the robot's);
            let bounds = [0.5, 1.0, 1.5, 1.5];
            for (i, b) in bounds.iter().enumerate() {
                prop_assert!(u[i].abs() <= b + 1e-7, "u[{i}] = {} beyond {b}", u[i]);
            }
            // the joint damper on q2 ∈ [0.3, 2.8], ρ_i = 0.3, ρ_s = 0.05, ξ = 1;
            if q[4] - 0.3 < 0.3 {
                prop_assert!(-u[3] <= (q[4] - 0.3 - 0.05) / 0.25 + 1e-7, "lower damper of q2");
            }
            if 2.8 - q[4] < 0.3 {
                prop_assert!(u[3] <= (2.8 - q[4] - 0.05) / 0.25 + 1e-7, "upper damper of q2");
            }
            // the obstacle damper ḋ ≥ −ξ(d − d_s)/(d_i − d_s), ḋ by a central
            // finite difference of parry's distance along S(q)u (at the
            // platform's scale the distance is smooth away from contact).
            let d = distance(&mut world, &mut kin, &q);
            if d < 0.3 {
                let h = 1e-6;
                probe.copy_from_slice(&step(&robot, &q, u, h));
                let dp = distance(&mut world, &mut kin, &probe);
                probe.copy_from_slice(&step(&robot, &q, u, -h));
                let dm = distance(&mut world, &mut kin, &probe);
                let ddot = (dp - dm) / (2.0 * h);
                prop_assert!(ddot >= -(d - 0.1) / 0.2 - 1e-5, "ḋ = {ddot} at d = {d}");
            }
            binding += usize::from(qp.binding_dampers() > 0);
            robot.integrate(&q, u, 0.01, &mut next).unwrap();
            q.copy_from_slice(&next);
            dmin = dmin.min(qp.tracking().world().min_distance().unwrap());
            // Under ZOH the damper keeps q2 at least ρ_s inside its limits.
            prop_assert!(q[4] >= 0.35 - 1e-8 && q[4] <= 2.75 + 1e-8, "q2 = {} left its limits", q[4]);
        }
        prop_assert!(dmin >= 0.1 - 1e-3, "closer than d_s: {dmin}");
        prop_assert!(binding > 0, "no damper row was binding: the case proves nothing");
    }
}

#[test]
fn s1_qp_keeps_clear_of_the_table_where_the_pseudo_inverse_does_not() {
    let run_min = |file: &str| {
        let s = scenario(file);
        let mut c = s.controller().unwrap();
        let mut m = s.monitor().unwrap();
        let out = simulate(
            c.as_mut(),
            &mut s.reference.clone(),
            &mut m,
            &s.q0,
            &s.simulation,
            &mut |_| {},
        )
        .unwrap();
        assert!(out.error.is_none());
        let d = out
            .rows
            .iter()
            .filter_map(|r| r.min_distance)
            .fold(f64::INFINITY, f64::min);
        let joints = out
            .rows
            .iter()
            .filter_map(|r| r.min_joint_margin)
            .fold(f64::INFINITY, f64::min);
        let slip = out.rows.iter().map(|r| r.nonholonomic_residual).fold(0.0, f64::max);
        (d, joints, slip, out.rows)
    };
    let (d_pinv, _, _, _) = run_min("s1_whiteboard_pinv.toml");
    let (d_qp, joints_qp, slip_qp, rows) = run_min("s1_whiteboard_qp.toml");
    // u ≡ 0 would keep clear too: the QP must also track. Up to t = 10 s
    // (before the base is trapped between the table and the board) the pen
    // follows the line to 1 mm, and it covers more than 1 m of it.
    let e = rows
        .iter()
        .filter(|r| r.t > 1.0 && r.t <= 10.0)
        .map(|r| r.error_norm)
        .fold(0.0, f64::max);
    assert!(e <= 1e-3, "S1-qp tracking error up to 10 s: {e}");
    let y0 = rows[0].xi[1];
    let travelled = rows.iter().map(|r| r.xi[1] - y0).fold(0.0, f64::max);
    assert!(travelled >= 1.0, "the pen moved {travelled} m along the line");
    assert!(rows.iter().all(|r| r.status == "solved"));
    assert!(
        d_pinv < 0.0,
        "the pseudo-inverse variant should hit the table: d_min = {d_pinv}"
    );
    assert!(d_qp >= 0.03 - 1e-3, "QP d_min = {d_qp} below d_s");
    assert!(joints_qp > 0.0 && slip_qp < 1e-9);
}

#[test]
fn solver_table_sets_the_backend() {
    // `[controller.solver]` keys reach the settings: with backend =
    // "clarabel" every Q3 cycle calls Clarabel; with the default active-set
    // backend none does (every Q3 cycle is certified without it).
    let path = problems_dir().join("..").join("qp_q3_manipulability.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let text = format!("{text}\n[controller.solver]\nbackend = \"clarabel\"\ntolerance = 1e-9\n");
    let s = Scenario::from_toml_str(&text, &problems_dir().join(".."), &path, "q3").unwrap();
    let solver = s.qp_settings().unwrap().solver;
    assert_eq!(solver.backend, Backend::Clarabel);
    assert!(solver.tol_feas == 1e-9);
    let count = |s: &Scenario| {
        let mut qp = s.qp_controller().unwrap();
        let mut called = 0;
        drive(s, 600, s.simulation.dt, |_, t, q| {
            let u = qp.step(q, &s.reference.sample(t)).unwrap().u.clone();
            called += usize::from(qp.clarabel_called());
            u
        });
        called
    };
    assert_eq!(count(&s), 600);
    assert_eq!(count(&scenario("qp_q3_manipulability.toml")), 0);
    let bad = text.replace("backend = \"clarabel\"", "backend = \"simplex\"");
    let err = Scenario::from_toml_str(&bad, &problems_dir().join(".."), &path, "q3").unwrap_err();
    assert!(err.to_string().contains("simplex"), "{err}");
    let bad = text.replace("backend = \"clarabel\"", "working_set_guesses = 3");
    let err = Scenario::from_toml_str(&bad, &problems_dir().join(".."), &path, "q3").unwrap_err();
    assert!(err.to_string().contains("working_set_guesses"), "{err}");
}

#[test]
fn loop_state_set_replays_a_closed_loop_run_with_binding_rows() {
    use tandem::benchmark::{LOOP_PERIOD, StateSet, cycle_bench};
    let robot = robot_file("frankie.toml");
    let mut b = cycle_bench(&robot, 10, 400, 42, StateSet::Loop).unwrap();
    assert_eq!(b.states.len(), 400);
    // Consecutive states of one run: q_{k+1} = integrate(q_k, u_k, dt) with
    // the command of the benchmark's QP, replayed here.
    let mut active = 0;
    let mut next = b.states[0].clone();
    for k in 0..399 {
        assert!((b.times[k] - k as f64 * LOOP_PERIOD).abs() < 1e-12);
        let (q, target) = (b.states[k].clone(), b.targets[k]);
        let u = b.qp.control(&q, &target).unwrap().u.clone();
        let forced = b.qp_every_cycle.control(&q, &target).unwrap().u.clone();
        active += usize::from(matches!(b.qp.solved_by(), SolvedBy::ActiveSet { .. }));
        assert_eq!(b.qp.last_command().status, ControlStatus::Solved);
        robot.integrate(&q, &u, LOOP_PERIOD, &mut next).unwrap();
        let step = next
            .iter()
            .zip(&b.states[k + 1])
            .map(|(a, c)| (a - c).abs())
            .fold(0.0, f64::max);
        assert!(step <= 1e-12, "state {} is not the integrated command: {step:e}", k + 1);
        // The active-set command is feasible and, against Clarabel's
        // (default tolerances), at least as good by the strong-convexity
        // margin (see `active_set_and_clarabel_agree_and_every_command_is_certified`).
        assert!(b.qp.max_violation() <= 1e-9);
        let margin = convexity_margin(&b.qp, &u, &forced);
        assert!(margin <= 1e-8, "step {k}: relative margin {margin:e}");
    }
    assert!(active >= 40, "only {active} cycles with binding rows");
}

#[test]
fn capped_obstacle_rows_take_the_closest_pairs() {
    let robot = robot_file("frankie.toml");
    let mut b = tandem::benchmark::cycle_bench(&robot, 10, 16, 5, tandem::benchmark::StateSet::Saturated).unwrap();
    // 18 box rows and 8 obstacle rows, whatever the number of pairs, then
    // the next-step check's rows.
    assert_eq!(b.qp.n_inequalities(), 18 + 8 + tandem::control::PREDICTION_ROWS);
    assert!(b.qp.tracking().world().n_pairs() > 8);
    for (q, target) in b.states.clone().into_iter().zip(b.targets.clone()) {
        b.qp.control(&q, &target).unwrap();
        let (g, h) = b.qp.inequalities();
        // The row candidates: the pairs' closest points and their manifold
        // points.
        let world = b.qp.tracking().world();
        let mut d: Vec<f64> = world
            .reports()
            .iter()
            .chain(world.features())
            .map(|r| r.distance)
            .collect();
        d.sort_by(f64::total_cmp);
        // The rows that are active (h ≠ 1, the inactive value) correspond to
        // the candidates within d_i = 0.3 m, up to 8 of them. (An active row may
        // have zero coefficients: two bodies rigid with each other.)
        let active = (18..26).filter(|&r| h[r] != 1.0).count();
        assert!(
            (18..26)
                .filter(|&r| h[r] == 1.0)
                .all(|r| g.row(r).iter().all(|v| *v == 0.0))
        );
        let within = d.iter().filter(|x| **x < 0.3).count().min(8);
        assert_eq!(active, within, "h = {h:?}");
        // The rows are those of the k smallest distances: each active row's
        // h = ξ(d − d_s)/(d_i − d_s) (static obstacles) gives its distance
        // back, and the sorted row distances are the smallest ones.
        let o = b.qp.settings().obstacles.unwrap();
        let mut from_rows: Vec<f64> = (18..26)
            .filter(|&r| h[r] != 1.0)
            .map(|r| o.stopping + h[r] * (o.influence - o.stopping) / o.gain)
            .collect();
        from_rows.sort_by(f64::total_cmp);
        for (x, y) in from_rows.iter().zip(&d) {
            assert!(
                (x - y).abs() <= 1e-12,
                "row distances {from_rows:?} vs smallest {:?}",
                &d[..8]
            );
        }
    }
}

#[test]
fn compare_and_bench_commands() {
    let dir = std::env::temp_dir().join(format!("tandem-compare-{}", std::process::id()));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_tandem"))
        .args([
            "compare",
            problems_dir().join("../qp_q2_obstacle.toml").to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let table = std::fs::read_to_string(dir.join("comparison.md")).unwrap();
    assert!(
        table.contains("| min obstacle distance [m] |") && table.contains("cycle time median"),
        "{table}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("comparison.json")).unwrap()).unwrap();
    assert_eq!(json["qp"]["controller"], "qp");
    assert_eq!(json["pinv"]["controller"], "pinv");
    assert!(json["qp"]["min_obstacle_distance"].as_f64().unwrap() >= 0.099);
    for f in ["pinv/trajectory.csv", "qp/summary.json", "comparison.svg"] {
        assert!(dir.join(f).exists(), "{f}");
    }
    for states in ["tracking", "saturated", "loop"] {
        // The loop set is 400 consecutive states; its damper binds after 1 s.
        let cycles = if states == "loop" { "400" } else { "50" };
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_tandem"))
            .args([
                "bench",
                "pmm2r",
                "--obstacles",
                "3",
                "--cycles",
                cycles,
                "--states",
                states,
            ])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["states"], states);
        for key in ["pinv_cycle_us", "qp_cycle_us", "qp_every_cycle_us"] {
            for s in ["median", "p99", "max"] {
                assert!(v[key][s].as_f64().unwrap() > 0.0, "{key}.{s}");
            }
        }
        assert!(v["ratio_median"].as_f64().unwrap() > 0.0 && v["ratio_every_cycle_median"].as_f64().unwrap() > 0.0);
        // The forced controller calls Clarabel every cycle.
        assert!(v["qp_iterations_median"].as_f64().unwrap() >= 1.0);
        let fraction = v["qp_solver_fraction"].as_f64().unwrap();
        let working = v["qp_active_set_fraction"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&fraction) && (0.0..=1.0).contains(&working));
        assert!(fraction + working <= 1.0);
        assert!(v["qp_certificate_us"]["median"].as_f64().unwrap() > 0.0);
        let statuses = v["qp_status_counts"].as_object().unwrap();
        let counted: u64 = statuses.values().map(|n| n.as_u64().unwrap()).sum();
        assert_eq!(counted, cycles.parse::<u64>().unwrap());
        if states == "saturated" {
            // Task errors of metres: the velocity bounds bind, so the closed
            // form is not the solution; the active set (or Clarabel) is.
            assert!(fraction + working > 0.5, "{fraction} + {working}");
        }
        if states == "loop" {
            assert!(working > 0.1, "the loop's dampers must bind: {working}");
        }
        for c in ["pinv", "qp", "qp_every_cycle"] {
            assert!(v["allocations_per_cycle"][c].is_number());
        }
        if states == "tracking" {
            // Collision-free states (no EPA): Clarabel allocates once per
            // solve, tandem adds nothing.
            assert_eq!(v["allocations_per_cycle"]["qp_every_cycle"].as_f64().unwrap(), 1.0);
            assert_eq!(v["allocations_per_cycle"]["pinv"].as_f64().unwrap(), 0.0);
        }
    }
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_tandem"))
        .args(["bench", "pmm2r", "--states", "nowhere"])
        .output()
        .unwrap();
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("tracking"));
}

#[test]
fn acceleration_limits_hold_step_to_step_under_both_integrators() {
    // The limit is relative to the previous *step's* command: RK4 stage
    // evaluations must not advance it. Checked on the logged commands of
    // every pair of consecutive certified steps.
    for (integrator, limit) in [
        (tandem::sim::Integrator::Zoh, 2.0),
        (tandem::sim::Integrator::Rk4, 2.0),
        (tandem::sim::Integrator::Zoh, 0.5),
        (tandem::sim::Integrator::Rk4, 0.5),
    ] {
        let mut s = scenario("qp_q2_obstacle.toml");
        s.controller.qp_mut().unwrap().acceleration_max = Some(tandem::problem::Gain::Scalar(limit));
        s.simulation.integrator = integrator;
        s.simulation.duration = 12.0;
        let mut qp = s.qp_controller().unwrap();
        let mut m = s.monitor().unwrap();
        let out = simulate(
            &mut qp,
            &mut s.reference.clone(),
            &mut m,
            &s.q0,
            &s.simulation,
            &mut |_| {},
        )
        .unwrap();
        assert!(out.error.is_none());
        let dt = s.simulation.dt;
        let (mut limited, mut pairs, mut worst) = (0, 0, 0.0_f64);
        for w in out.rows.windows(2) {
            if w[0].status != "solved" || w[1].status != "solved" {
                continue;
            }
            pairs += 1;
            for (a, b) in w[1].u.iter().zip(&w[0].u) {
                let rate = (a - b).abs() / dt;
                worst = worst.max(rate);
                assert!(rate <= limit + 1e-5, "{integrator:?} t = {}: |Δu|/dt = {rate}", w[1].t);
                limited += usize::from(rate > limit - 1e-5);
            }
        }
        assert!(
            pairs > out.rows.len() / 2,
            "{integrator:?} {limit}: {pairs} certified pairs"
        );
        assert!(
            limited > 0,
            "{integrator:?} {limit}: the limit never acted (worst {worst})"
        );
    }
}

#[test]
fn steering_limits_damp_the_steering_rate() {
    // Car-like base with β close to its upper limit 0.6 rad: the steering
    // damper row caps ζ ≤ ξ (β_max − β − ρ_s)/(ρ_i − ρ_s); the steering
    // rate bound |ζ| ≤ 1 rad/s also holds.
    let robot = robot_file("car_panda.toml");
    let task = Task::new(TaskRows::Position, &[2.0], 2.0).unwrap();
    let mut settings = QpSettings::for_robot(&robot);
    settings.soft_task = true;
    settings.joint_limits = Some(QpSettings::joint_damper(&robot, 0.2, 0.02, 1.0));
    let mut qp = QpController::new(&robot, task, vec![], vec![], settings).unwrap();
    let mut q = random_q(&robot, &mut Rng::new(5));
    q[3] = 0.55;
    qp.control(&q, &line_reference().sample(0.0)).unwrap();
    let (g, h) = qp.inequalities();
    let zeta = robot.n_eta();
    let row = (0..g.nrows()).find(|&r| g[(r, zeta)] > 0.5).expect("an upper row on ζ");
    let expected = (0.6 - 0.55 - 0.02) / (0.2 - 0.02);
    assert!((h[row] - expected).abs() < 1e-12, "h = {} vs {expected}", h[row]);
    let cmd = qp.last_command();
    assert!(cmd.u[zeta] <= expected + 1e-6 && cmd.u[zeta].abs() <= 1.0 + 1e-6);
}

#[test]
fn time_limit_applies_per_solve_not_to_the_solver_lifetime() {
    // 4800 Clarabel solves take far longer than 50 ms in all; if Clarabel
    // added up the time of earlier solves (it adds its setup time, once),
    // nearly every later cycle would stop with MaxTime and fall back. Up to
    // 1 % are tolerated: a single solve can be preempted for longer than the
    // limit on a shared, loaded machine.
    let s = scenario("qp_q2_obstacle.toml");
    let mut settings = s.qp_settings().unwrap();
    settings.solver.backend = Backend::Clarabel;
    settings.solver.time_limit = 0.05;
    let mut qp = s.qp_controller_with(settings).unwrap();
    let started = std::time::Instant::now();
    let mut not_solved = 0;
    drive(&s, 4800, 0.01, |_, t, q| {
        let cmd = qp.control(q, &s.reference.sample(t)).unwrap().clone();
        assert!(qp.clarabel_called());
        not_solved += usize::from(cmd.status != ControlStatus::Solved);
        cmd.u
    });
    assert!(
        started.elapsed().as_secs_f64() > 0.05,
        "the run must outlast one time limit"
    );
    assert!(not_solved <= 48, "{not_solved} of 4800 cycles not solved");
}

#[test]
fn logs_and_summaries_count_the_cycles_that_call_clarabel() {
    let s = scenario("qp_q2_obstacle.toml");
    let task = s.task.clone();
    let run = |c: &mut dyn Controller| {
        let mut m = s.monitor().unwrap();
        let out = simulate(c, &mut s.reference.clone(), &mut m, &s.q0, &s.simulation, &mut |_| {}).unwrap();
        let summary = tandem::sim::Summary::from_rows(&s.name, c.name(), &task, &out.rows, None);
        (out.rows, summary)
    };
    // The active set certifies every Q2 cycle: no Clarabel call, and every
    // row carries a certificate that holds.
    let (rows, summary) = run(&mut s.qp_controller().unwrap());
    assert!(rows.iter().all(|r| r.solver_iterations.is_none()));
    assert_eq!((summary.solver_cycles, summary.solver_cycle_time_us.clone()), (0, None));
    assert!(rows.iter().all(|r| r.certificate.is_some_and(|c| c.certified())));
    let worst = summary.certificate_worst.unwrap();
    assert!(worst.certified() && worst.primal <= 1e-7, "{worst:?}");
    let (rows, summary) = run(&mut qp_with(&s, Backend::Clarabel, None));
    assert!(rows.iter().all(|r| r.solver_iterations.is_some_and(|n| n >= 1)));
    assert_eq!(summary.solver_cycles, rows.len());
    assert!(summary.solver_cycle_time_us.is_some());
    let (rows, summary) = run(&mut s.pinv_controller().unwrap());
    assert!(
        rows.iter()
            .all(|r| r.solver_iterations.is_none() && r.certificate.is_none())
    );
    assert_eq!((summary.solver_cycles, summary.solver_cycle_time_us), (0, None));
    assert!(summary.certificate_worst.is_none());
}

#[test]
fn a_saturated_hard_task_falls_back_to_the_soft_task_and_no_solved_cycle_breaks_a_row() {
    for integrator in [tandem::sim::Integrator::Zoh, tandem::sim::Integrator::Rk4] {
        let mut s = inline_scenario(HARD_SATURATED);
        s.simulation.integrator = integrator;
        let mut qp = s.qp_controller().unwrap();
        let mut rows = Vec::new();
        let checked = tandem::stress::check_run(&s, &mut qp, Some(&mut rows)).unwrap();
        assert!(
            checked.violations.is_empty(),
            "{integrator:?}: {:?}",
            checked.violations.first()
        );
        let solved = rows.iter().filter(|r| r.status == "solved").count();
        let soft = rows.iter().filter(|r| r.status == "fallback_soft_task").count();
        assert!(
            soft > 100 && solved > 10,
            "{integrator:?}: {solved} solved, {soft} soft fallbacks"
        );
        assert_eq!(solved + soft, rows.len(), "{integrator:?}: other statuses");
        // |q̇| ≤ 1.5, |v| ≤ 0.5, |ω| ≤ 1 on every logged command.
        for r in &rows {
            for (u, b) in r.u.iter().zip([0.5, 1.0, 1.5, 1.5]) {
                assert!(u.abs() <= b + 1e-7, "{integrator:?} t = {}: {u} beyond {b}", r.t);
            }
        }
    }
}

#[test]
fn a_start_inside_an_obstacle_is_pushed_out_within_bounds_and_recovers() {
    let s = inline_scenario(OVERLAPPING_START);
    let mut qp = s.qp_controller().unwrap();
    let mut rows = Vec::new();
    let checked = tandem::stress::check_run(&s, &mut qp, Some(&mut rows)).unwrap();
    assert!(checked.violations.is_empty(), "{:?}", checked.violations.first());
    assert!(rows[0].min_distance.unwrap() < 0.0, "the start overlaps the post");
    // While the dampers cannot hold, the QP with the dampers relaxed by the
    // least uniform amount answers and says so: it pushes the platform out
    // at the speed bound.
    let first = &rows[0];
    assert_eq!(first.status, "fallback_relaxed_dampers");
    assert!(first.unmet.obstacles && !first.unmet.velocity, "{:?}", first.unmet);
    assert!(
        (first.u[0] + 0.5).abs() < 1e-7,
        "v = {} (the post is ahead of the platform)",
        first.u[0]
    );
    let escaping: Vec<f64> = rows
        .iter()
        .take_while(|r| r.status != "solved")
        .map(|r| r.min_distance.unwrap())
        .collect();
    assert!(
        escaping.windows(2).all(|w| w[1] > w[0]),
        "the distance grows while the dampers are relaxed"
    );
    for r in &rows {
        for (u, b) in r.u.iter().zip([0.5, 1.0, 1.5, 1.5]) {
            assert!(u.abs() <= b + 1e-7, "t = {}: {u} beyond {b} ({})", r.t, r.status);
        }
        // q2 ∈ [0.3, 2.8] and its damper's margin ρ_s hold after every step.
        assert!(
            r.q[4] >= 0.35 - 1e-8 && r.q[4] <= 2.75 + 1e-8,
            "t = {}: q2 = {}",
            r.t,
            r.q[4]
        );
    }
    // Once clear of the stopping distance the QP is solved again and the
    // distance stays above it.
    let clear = rows
        .iter()
        .position(|r| r.min_distance.unwrap() >= 0.1 - 1e-3)
        .expect("the robot gets clear");
    assert!(rows[clear..].iter().all(|r| r.min_distance.unwrap() >= 0.1 - 1e-3));
    assert!(rows[clear..].iter().filter(|r| r.status == "solved").count() > rows.len() / 2);
}
