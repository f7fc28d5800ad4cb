//! Every Jacobian against central finite differences (docs/testing.md#2-jacobians-by-finite-differences, §10.5):
//! arm J, J̄ for every platform class, point Jacobians, ∂J̄/∂q, ∇w, ∇w_a,
//! ∇(w·w_a); 20 seeded random configurations per robot.

mod common;

use common::*;
use nalgebra::{Matrix3xX, Matrix6xX, Vector3};
use tandem::{Body, Kinematics, Measure, TaskRows};

const CONFIGS: usize = 20;
const TOL: f64 = 1e-6;

#[test]
fn whole_system_jacobian_matches_finite_differences() {
    for robot in all_robots() {
        let mut rng = Rng::new(1);
        let mut kin = Kinematics::new(&robot);
        for _ in 0..CONFIGS {
            let q = random_q(&robot, &mut rng);
            let u = random_eta_u(&robot, &mut rng);
            kin.update(&q).unwrap();
            let eta = nalgebra::DVector::from_column_slice(&u[..robot.n_eta()]);
            let analytic = kin.jacobian() * eta;
            let fd = ee_twist_fd(&robot, &q, &u);
            let err = (analytic - fd).abs().max();
            assert!(err < TOL, "{}: J̄η vs FD error {err:e} at q = {q:?}", robot.name());
        }
    }
}

#[test]
fn arm_jacobian_columns_match_finite_differences_per_joint() {
    for robot in all_robots() {
        let mut rng = Rng::new(2);
        let dm = robot.platform().mobility();
        let ao = robot.arm_offset();
        for _ in 0..CONFIGS {
            let q = random_q(&robot, &mut rng);
            let kin = kin_at(&robot, &q);
            for i in 0..robot.arm().dof() {
                // q̇ = e_i for arm joint i: u has a single 1 at η index dm + i.
                let mut u = vec![0.0; robot.n_u()];
                u[dm + i] = 1.0;
                let fd = ee_twist_fd(&robot, &q, &u);
                let col = kin.jacobian().column(dm + i).into_owned();
                let err = (col - fd).abs().max();
                assert!(err < TOL, "{} joint {i}: column error {err:e}", robot.name());
                // The arm coordinate in q is at ao + i.
                assert!((step(&robot, &q, &u, 1.0)[ao + i] - q[ao + i] - 1.0).abs() < 1e-12);
            }
        }
    }
}

#[test]
fn jacobian_derivative_matches_finite_differences() {
    for robot in all_robots() {
        let mut rng = Rng::new(3);
        let mut out = Matrix6xX::zeros(robot.n_eta());
        for _ in 0..CONFIGS {
            let q = random_q(&robot, &mut rng);
            let mut kin = kin_at(&robot, &q);
            for k in 0..robot.nq() {
                kin.jacobian_derivative_into(k, &mut out).unwrap();
                let fd = jacobian_derivative_fd(&robot, &q, k);
                let err = (&out - fd).abs().max();
                assert!(err < TOL, "{}: ∂J̄/∂q_{k} error {err:e}", robot.name());
            }
        }
    }
}

#[test]
fn point_jacobians_match_finite_differences() {
    for robot in all_robots() {
        let mut rng = Rng::new(4);
        let mut jp = Matrix3xX::zeros(robot.n_eta());
        for _ in 0..CONFIGS {
            let q = random_q(&robot, &mut rng);
            let u = random_eta_u(&robot, &mut rng);
            let kin = kin_at(&robot, &q);
            let (kp, km) = (
                kin_at(&robot, &step(&robot, &q, &u, H)),
                kin_at(&robot, &step(&robot, &q, &u, -H)),
            );
            let eta = nalgebra::DVector::from_column_slice(&u[..robot.n_eta()]);
            let bodies = std::iter::once(Body::Platform).chain((0..=robot.arm().dof()).map(Body::Link));
            for body in bodies {
                let local = Vector3::new(rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3));
                let p = kin.body_point(body, &local).unwrap();
                kin.point_jacobian_into(body, &p, &mut jp).unwrap();
                let fd = (kp.body_point(body, &local).unwrap() - km.body_point(body, &local).unwrap()) / (2.0 * H);
                let err = (&jp * &eta - fd).abs().max();
                assert!(err < TOL, "{} {body:?}: point Jacobian error {err:e}", robot.name());
            }
            // The point Jacobian of the EE origin on the last body equals the
            // linear rows of J̄.
            let last = Body::Link(robot.arm().dof());
            kin.point_jacobian_into(last, &kin.ee_pose().translation.vector, &mut jp)
                .unwrap();
            let err = (&jp - kin.jacobian().fixed_rows::<3>(0)).abs().max();
            assert!(err < 1e-12, "{}: EE point Jacobian vs J̄ rows {err:e}", robot.name());
        }
    }
}

fn gradient_fd(robot: &tandem::MobileManipulator, q: &[f64], measure: Measure, rows: TaskRows) -> Vec<f64> {
    (0..robot.nq())
        .map(|k| {
            let wp = kin_at(robot, &bump(q, k, H)).measure(measure, rows);
            let wm = kin_at(robot, &bump(q, k, -H)).measure(measure, rows);
            (wp - wm) / (2.0 * H)
        })
        .collect()
}

/// The row selections with full rank for each robot (planar robots only have
/// planar rows).
fn regular_rows(robot: &tandem::MobileManipulator) -> Vec<TaskRows> {
    if robot.name() == "pmm2r" {
        vec![TaskRows::PlanarPosition, TaskRows::Planar]
    } else if robot.arm().dof() + robot.platform().mobility() >= 6 {
        vec![TaskRows::Position, TaskRows::Pose, TaskRows::Planar]
    } else {
        vec![TaskRows::Position, TaskRows::PlanarPosition]
    }
}

#[test]
fn manipulability_gradients_match_finite_differences() {
    let mut checked = 0;
    for robot in all_robots() {
        let mut rng = Rng::new(5);
        let mut grad = vec![0.0; robot.nq()];
        for _ in 0..CONFIGS {
            let q = random_q(&robot, &mut rng);
            let mut kin = kin_at(&robot, &q);
            for rows in regular_rows(&robot) {
                for measure in [Measure::Whole, Measure::Arm, Measure::Product] {
                    let value = kin.manipulability_gradient_into(measure, rows, &mut grad).unwrap();
                    assert!((value - kin.measure(measure, rows)).abs() < 1e-12);
                    if value < 1e-4 {
                        continue; // w is not differentiable at a singularity
                    }
                    let fd = gradient_fd(&robot, &q, measure, rows);
                    for (k, (a, b)) in grad.iter().zip(&fd).enumerate() {
                        assert!(
                            close(*a, *b, TOL),
                            "{} {measure:?} {rows:?}: ∂/∂q_{k} analytic {a} vs FD {b}",
                            robot.name()
                        );
                    }
                    checked += 1;
                }
            }
        }
    }
    assert!(checked > 500, "only {checked} gradients were checked");
}
