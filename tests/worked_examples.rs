//! docs/models.md#worked-example-planar-2r, §4.3, §4.4, §5.1, §5.2 worked numbers and closed forms for the
//! PMM-2R robot, and the invariance of w under (x, y, θ).

// The numbers below are docs/models.md#worked-example-pmm-2r values as printed there (6 digits), not
// approximations of constants.
#![allow(clippy::approx_constant)]

mod common;

use common::*;
use nalgebra::{DMatrix, Matrix2x4};
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};
use tandem::{Kinematics, Measure, TaskRows};

fn pmm2r() -> tandem::MobileManipulator {
    robot_file("pmm2r.toml")
}

fn planar_xy(kin: &Kinematics) -> DMatrix<f64> {
    let mut j = DMatrix::zeros(2, kin.robot().n_eta());
    kin.task_jacobian_into(TaskRows::PlanarPosition, &mut j).unwrap();
    j
}

#[test]
fn spec_4_4_worked_example() {
    let robot = pmm2r();
    let kin = kin_at(&robot, &[0.0, 0.0, 0.0, FRAC_PI_4, FRAC_PI_2]);
    let p = kin.ee_pose().translation.vector;
    assert!((p.x - 0.2).abs() < 1e-12 && (p.y - 0.70711).abs() < 1e-5 && p.z.abs() < 1e-15);
    let expected = Matrix2x4::new(1.0, -0.707107, -0.707107, -0.353553, 0.0, 0.2, 0.0, -0.353553);
    let j = planar_xy(&kin);
    assert!((&j - expected).abs().max() < 1e-6, "J̄_xy = {j}");
    assert!((kin.manipulability(TaskRows::PlanarPosition) - 0.591908).abs() < 1e-6);
    assert!((kin.manipulability(TaskRows::Planar) - 0.690233).abs() < 1e-6);
    let pinv = j.clone().pseudo_inverse(1e-12).unwrap();
    let expected_pinv = DMatrix::from_row_slice(
        4,
        2,
        &[
            0.470950, 0.046871, -0.323638, 1.179912, -0.333012, -0.033143, -0.183077, -2.160968,
        ],
    );
    assert!((&pinv - expected_pinv).abs().max() < 1e-6, "J̄⁺ = {pinv}");
    let svd = j.svd(false, false);
    let mut s: Vec<f64> = svd.singular_values.iter().copied().collect();
    s.sort_by(|a, b| b.total_cmp(a));
    assert!(
        (s[0] - 1.4578).abs() < 1e-4 && (s[1] - 0.4060).abs() < 1e-4,
        "σ = {s:?}"
    );
}

#[test]
fn spec_5_2_gradient_reference_values() {
    let robot = pmm2r();
    let mut kin = kin_at(&robot, &[0.0, 0.0, 0.0, FRAC_PI_4, FRAC_PI_2]);
    let mut g = vec![0.0; 5];
    kin.manipulability_gradient_into(Measure::Whole, TaskRows::PlanarPosition, &mut g)
        .unwrap();
    assert!((g[3] - (-0.066056)).abs() < 1e-6, "∂w/∂q1 = {}", g[3]);
    assert!((g[4] - 0.036512).abs() < 1e-6, "∂w/∂q2 = {}", g[4]);
    assert!(g[..3].iter().all(|v| v.abs() < 1e-12), "∂w/∂(x, y, θ) = {:?}", &g[..3]);
}

#[test]
fn singular_example_has_zero_manipulability() {
    // a = 0, q_a = (π/2, 0): all columns of J̄_xy parallel to x.
    let text = std::fs::read_to_string(problems_dir().join("pmm2r.toml"))
        .unwrap()
        .replace("xyz = [0.2, 0.0, 0.0]", "xyz = [0.0, 0.0, 0.0]");
    let robot = tandem::MobileManipulator::from_toml_str(&text, &problems_dir()).unwrap();
    let kin = kin_at(&robot, &[0.3, -0.2, 0.0, FRAC_PI_2, 0.0]);
    assert!(kin.manipulability(TaskRows::PlanarPosition) < 1e-7);
    // and the regular robot never loses rank for a ≠ 0 (docs/models.md#worked-example-pmm-2r)
    let kin = kin_at(&pmm2r(), &[0.3, -0.2, 0.0, FRAC_PI_2, 0.0]);
    assert!(kin.manipulability(TaskRows::PlanarPosition) > 0.1);
}

#[test]
fn planar_closed_forms_at_random_configurations() {
    let robot = pmm2r();
    let (a, l1, l2) = (0.2, 0.5, 0.5);
    let mut rng = Rng::new(11);
    for _ in 0..50 {
        let q = random_q(&robot, &mut rng);
        let (x, y, th, q1, q2) = (q[0], q[1], q[2], q[3], q[4]);
        let kin = kin_at(&robot, &q);
        // FK closed form (docs/models.md#worked-example-planar-2r with mount and platform pose).
        let (c1, s1, c12, s12) = (q1.cos(), q1.sin(), (q1 + q2).cos(), (q1 + q2).sin());
        let (rx, ry) = (a + l1 * c1 + l2 * c12, l1 * s1 + l2 * s12);
        let p = kin.ee_pose().translation.vector;
        let (ct, st) = (th.cos(), th.sin());
        assert!((p.x - (x + ct * rx - st * ry)).abs() < 1e-12 && (p.y - (y + st * rx + ct * ry)).abs() < 1e-12);
        // J̄_xy = R(θ) [[1, −r_y, −r_y, −l2 s12], [0, r_x, l1c1 + l2c12, l2 c12]] (docs/models.md#whole-system-jacobian).
        let local = Matrix2x4::new(1.0, -ry, -ry, -l2 * s12, 0.0, rx, l1 * c1 + l2 * c12, l2 * c12);
        let expected = tandem::math::rot2(th) * local;
        assert!((planar_xy(&kin) - expected).abs().max() < 1e-12);
        // The φ row: [0, 1, 1, 1].
        let j = kin.jacobian();
        assert!((j[(5, 0)]).abs() < 1e-15 && (j[(5, 1)] - 1.0).abs() < 1e-15 && (j[(5, 2)] - 1.0).abs() < 1e-15);
        // w² by Cauchy–Binet (docs/models.md#definition-and-properties).
        let s2 = q2.sin();
        let w2 = rx.powi(2)
            + (l1 * c1 + l2 * c12).powi(2)
            + (l2 * c12).powi(2)
            + a * a * ry * ry
            + l2 * l2 * (a * s12 + l1 * s2).powi(2)
            + (l1 * l2 * s2).powi(2);
        assert!((kin.manipulability(TaskRows::PlanarPosition) - w2.sqrt()).abs() < 1e-12);
        // Arm-only: w_a = l1 l2 |sin q2|.
        assert!((kin.arm_manipulability(TaskRows::PlanarPosition) - l1 * l2 * s2.abs()).abs() < 1e-12);
    }
}

#[test]
fn manipulability_is_independent_of_platform_pose() {
    let mut rng = Rng::new(12);
    for robot in all_robots().into_iter().filter(|r| r.platform().posture_dim() == 3) {
        for _ in 0..10 {
            let q = random_q(&robot, &mut rng);
            let mut q2 = q.clone();
            q2[0] = rng.uniform(-10.0, 10.0);
            q2[1] = rng.uniform(-10.0, 10.0);
            q2[2] = rng.uniform(-3.1, 3.1);
            let (k1, k2) = (kin_at(&robot, &q), kin_at(&robot, &q2));
            for rows in [
                TaskRows::Position,
                TaskRows::Pose,
                TaskRows::Planar,
                TaskRows::PlanarPosition,
            ] {
                for m in [Measure::Whole, Measure::Arm] {
                    let (a, b) = (k1.measure(m, rows), k2.measure(m, rows));
                    if a < 1e-6 && b < 1e-6 {
                        continue; // rank-deficient selection (e.g. pose rows with Δm < 6)
                    }
                    assert!(
                        (a - b).abs() < 1e-12 * a.max(1.0),
                        "{} {rows:?} {m:?}: {a} vs {b}",
                        robot.name()
                    );
                }
            }
        }
    }
}
