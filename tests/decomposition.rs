//! The decomposition approach (docs/decomposition.md#the-decomposition-approach, §9 "Decomposition approach",
//! §10.11–13): transverse-function algebra and closed loop (D0), the D1/D2
//! bounds, arm compensation, the D2-scale laws, wrap-around.

mod common;

use std::f64::consts::PI;

use common::*;
use nalgebra::Vector3;
use tandem::control::transverse::{
    PlatformTracker, Pose2, TransverseFunction, TransverseFunctionController, se2_compose, se2_inverse,
};
use tandem::math::wrap_angle;
use tandem::problem::Scenario;
use tandem::sim::LogRow;

/// Closed loop of the unicycle with a transverse-function tracker and an
/// analytic reference, RK4 on (x, y, θ, α); returns (t, z̄(t)) samples.
fn tf_closed_loop(
    tf: TransverseFunction,
    k: [f64; 3],
    reference: impl Fn(f64) -> (Pose2, Vector3<f64>),
    g0: Pose2,
    alpha0: f64,
    dt: f64,
    duration: f64,
) -> Vec<(f64, Pose2, Pose2, f64)> {
    let mut c = TransverseFunctionController::new(tf, k).unwrap();
    let rhs = |c: &mut TransverseFunctionController, s: &[f64; 4], t: f64| {
        let (gr, grd) = reference(t);
        let (sn, cs) = gr.z.sin_cos();
        let nu = Vector3::new(cs * grd.x + sn * grd.y, -sn * grd.x + cs * grd.y, grd.z);
        let o = c.command(&Vector3::new(s[0], s[1], s[2]), &gr, &nu, s[3]);
        [o.v * s[2].cos(), o.v * s[2].sin(), o.omega, o.state_rate]
    };
    let mut s = [g0.x, g0.y, g0.z, alpha0];
    let mut out = vec![];
    let n = (duration / dt).round() as usize;
    for i in 0..=n {
        let t = i as f64 * dt;
        let (gr, _) = reference(t);
        let mut z = se2_compose(&se2_inverse(&gr), &Vector3::new(s[0], s[1], s[2]));
        z.z = wrap_angle(z.z);
        let zb = c.modified_error(&z, s[3]);
        out.push((t, z, zb, s[3]));
        let add = |a: &[f64; 4], b: &[f64; 4], h: f64| std::array::from_fn(|j| a[j] + h * b[j]);
        let k1 = rhs(&mut c, &s, t);
        let k2 = rhs(&mut c, &add(&s, &k1, dt / 2.0), t + dt / 2.0);
        let k3 = rhs(&mut c, &add(&s, &k2, dt / 2.0), t + dt / 2.0);
        let k4 = rhs(&mut c, &add(&s, &k3, dt), t + dt);
        s = std::array::from_fn(|j| s[j] + dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]));
    }
    out
}

#[test]
fn d0_modified_error_decays_exactly() {
    // docs/scenarios.md#scenarios-and-reference-robots D0: p_r = (cos 0.3t + 0.2t, 0.5 sin 0.5t), θ_r = 0.4 sin 0.2t + 0.1t.
    let reference = |t: f64| {
        (
            Vector3::new(
                (0.3 * t).cos() + 0.2 * t,
                0.5 * (0.5 * t).sin(),
                0.4 * (0.2 * t).sin() + 0.1 * t,
            ),
            Vector3::new(
                -0.3 * (0.3 * t).sin() + 0.2,
                0.25 * (0.5 * t).cos(),
                0.08 * (0.2 * t).cos() + 0.1,
            ),
        )
    };
    let tf = TransverseFunction::new(0.2, 0.5).unwrap();
    let k = [1.0, 2.0, 0.5];
    let samples = tf_closed_loop(tf, k, reference, Vector3::new(0.5, -0.4, 1.0), 0.3, 1e-3, 20.0);
    let zb0 = samples[0].2;
    let worst = samples
        .iter()
        .map(|(t, _, zb, _)| {
            let e = Vector3::new(
                zb0.x * (-k[0] * t).exp(),
                zb0.y * (-k[1] * t).exp(),
                zb0.z * (-k[2] * t).exp(),
            );
            (zb - e).abs().max()
        })
        .fold(0.0, f64::max);
    assert!(worst <= 1e-9, "‖z̄(t) − e^(−Kt) z̄(0)‖ = {worst:e}");
    assert!(zb0.norm() > 0.5, "the test needs a large initial error");
    // Final z ≈ f(α).
    let (_, z, _, alpha) = samples.last().unwrap();
    assert!((z - tf.f(*alpha)).norm() < 1e-3, "z = {z}, f(α) = {}", tf.f(*alpha));
}

#[test]
fn transversality_and_error_algebra() {
    for (e1, e2) in [(0.15, 0.3), (0.1, 0.05), (0.2, 1.5), (0.05, 0.01)] {
        let tf = TransverseFunction::new(e1, e2).unwrap();
        let m = tf.min_abs_det();
        assert!(
            m > 0.0 && m >= 0.5 * e1 * e2 * e2.cos() - 1e-12,
            "ε = ({e1}, {e2}): min|D| = {m}"
        );
        if e2 < 0.1 {
            assert!((m - e1 * e2 / 2.0).abs() < 0.01 * e1 * e2, "≈ ε1ε2/2: {m}");
        }
        // det H = −D and z = z̄ f(α).
        let mut rng = Rng::new(91);
        for _ in 0..20 {
            let a = rng.uniform(-PI, PI);
            assert!((tf.h(a).determinant() + tf.d(a)).abs() < 1e-12);
            let c = TransverseFunctionController::new(tf, [1.0; 3]).unwrap();
            let z = Vector3::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-3.0, 3.0));
            let zb = c.modified_error(&z, a);
            let back = se2_compose(&zb, &tf.f(a));
            assert!((back.xy() - z.xy()).norm() < 1e-12 && wrap_angle(back.z - z.z).abs() < 1e-12);
        }
    }
    assert!(TransverseFunction::new(0.1, PI / 2.0).is_err());
    assert!(TransverseFunction::new(0.0, 0.3).is_err());
    assert!(TransverseFunction::new(0.1, -0.3).is_err());
    let text = std::fs::read_to_string(problems_dir().join("../d2_facing.toml"))
        .unwrap()
        .replace("eps2 = 0.3", "eps2 = 2.0");
    let err = Scenario::from_toml_str(&text, &problems_dir().join(".."), std::path::Path::new("<t>"), "t").unwrap_err();
    assert!(err.to_string().contains("eps2"), "{err}");
}

#[test]
fn heading_crossing_pi_gives_no_error_spike() {
    // θ_r = π − 0.5 + 0.2 t crosses ±π at t = 2.5 s.
    let reference = |t: f64| {
        let th = wrap_angle(PI - 0.5 + 0.2 * t);
        (Vector3::new(0.1 * t, 0.05 * t, th), Vector3::new(0.1, 0.05, 0.2))
    };
    let tf = TransverseFunction::new(0.15, 0.3).unwrap();
    let samples = tf_closed_loop(
        tf,
        [1.0; 3],
        reference,
        Vector3::new(0.1, -0.1, PI - 0.3),
        0.0,
        1e-3,
        6.0,
    );
    let zb0 = samples[0].2;
    for (t, _, zb, _) in &samples {
        let e = zb0 * (-t).exp();
        assert!((zb - e).abs().max() < 1e-8, "z̄ deviates at t = {t}: {zb} vs {e}");
    }
}

fn platform_errors(s: &Scenario, rows: &[LogRow]) -> Vec<(f64, f64, f64)> {
    let c = s.decomposed_controller().unwrap();
    rows.iter()
        .map(|r| {
            let (gr, _) = c.planner().sample(&s.reference.sample(r.t));
            let dp = ((r.q[0] - gr.x).powi(2) + (r.q[1] - gr.y).powi(2)).sqrt();
            (r.t, dp, wrap_angle(r.q[2] - gr.z).abs())
        })
        .collect()
}

#[test]
fn d1_admissible_reference_is_tracked_with_a_trailing_offset() {
    let s = scenario("d1_parallel.toml");
    let c = s.decomposed_controller().unwrap();
    assert!((0..100).all(|i| c.planner().lateral_velocity(&s.reference.sample(i as f64 * 0.4)).abs() < 1e-9));
    let rows = run_scenario(&s);
    let after: Vec<_> = platform_errors(&s, &rows)
        .into_iter()
        .filter(|(t, _, _)| *t > 10.0)
        .collect();
    let dp = after.iter().map(|x| x.1).fold(0.0, f64::max);
    let dth = after.iter().map(|x| x.2).fold(0.0, f64::max);
    assert!(dp <= 0.1504 + 1e-4 && dp > 0.1, "‖p − p_r‖ max {dp}");
    assert!(dth <= 0.04, "|θ − θ_r| max {dth}");
    assert!(rows.iter().all(|r| r.error_norm <= 1e-9), "EE error");
    assert!(rows.iter().all(|r| r.nonholonomic_residual < 1e-8), "no sideways slip");
}

#[test]
fn d2_non_admissible_reference_stays_in_the_bound_and_the_ee_is_exact() {
    let s = scenario("d2_facing.toml");
    let c = s.decomposed_controller().unwrap();
    assert!(
        c.planner().lateral_velocity(&s.reference.sample(20.0)).abs() > 0.05,
        "the reference is sideways"
    );
    let rows = run_scenario(&s);
    let after: Vec<_> = platform_errors(&s, &rows)
        .into_iter()
        .filter(|(t, _, _)| *t > 10.0)
        .collect();
    let dp = after.iter().map(|x| x.1).fold(0.0, f64::max);
    let dth = after.iter().map(|x| x.2).fold(0.0, f64::max);
    assert!(dp <= 0.1504 + 1e-4, "‖p − p_r‖ max {dp}");
    assert!(dth <= 0.3 + 1e-4 && dth > 0.25, "|θ − θ_r| max {dth}");
    let peak = |i: usize| rows.iter().map(|r| r.u[i].abs()).fold(0.0, f64::max);
    assert!(
        (peak(0) - 0.62).abs() < 0.02 && (peak(1) - 1.25).abs() < 0.02,
        "peaks v {} ω {}",
        peak(0),
        peak(1)
    );
    let sin_q2 = rows.iter().map(|r| r.q[4].sin().abs()).fold(f64::INFINITY, f64::min);
    assert!((sin_q2 - 0.88).abs() < 0.01, "min |sin q2| = {sin_q2}");
    // The comparison the issue asks for: the decomposition keeps the EE error
    // ≤ 1e−6 while the arm stays regular — and the run's summary says so.
    let task = s.task.clone();
    let sum = tandem::sim::Summary::from_rows(&s.name, "decomposed", &task, &rows, None);
    assert!(sum.tracking_error_max <= 1e-8, "EE error {}", sum.tracking_error_max);
    assert!(
        sum.arm_manipulability_min > 0.2,
        "arm w_a min {}",
        sum.arm_manipulability_min
    );
    // The residual measures the RK4 chord against the mid-step heading; with
    // |ω| up to 1.25 rad/s and dt = 5 ms it is O(dt²·|v||ω|), not slip.
    assert!(
        sum.nonholonomic_residual_max < 1e-5,
        "{}",
        sum.nonholonomic_residual_max
    );
}

#[test]
fn ee_error_decays_exponentially_from_a_perturbed_start() {
    for (file, at2) in [("d1_parallel.toml", 1.6e-3), ("d2_facing.toml", 2.6e-3)] {
        let mut s = scenario(file);
        s.q0[0] += 0.1;
        s.q0[1] -= 0.1;
        s.q0[2] += 0.2;
        s.simulation.duration = 6.0;
        let rows = run_scenario(&s);
        let e0: Vec<f64> = (0..2).map(|i| rows[0].xi_ref[i] - rows[0].xi[i]).collect();
        let worst = rows
            .iter()
            .map(|r| {
                (0..2)
                    .map(|i| (r.xi_ref[i] - r.xi[i] - (-2.0 * r.t).exp() * e0[i]).abs())
                    .fold(0.0, f64::max)
            })
            .fold(0.0, f64::max);
        assert!(worst <= 1e-6, "{file}: ė ≠ −K_a e, deviation {worst:e}");
        let r2 = rows.iter().find(|r| (r.t - 2.0).abs() < 1e-9).unwrap();
        assert!(
            (r2.error_norm - at2).abs() < 0.1 * at2,
            "{file}: ‖e(2)‖ = {}",
            r2.error_norm
        );
    }
}

#[test]
fn d2_scale_bounds_shrink_and_velocities_grow() {
    let mut results = vec![];
    for (file, eps1, eps2, v, w) in [
        ("d2_facing.toml", 0.15, 0.3, 0.62, 1.25),
        ("d2_scale_a.toml", 0.1, 0.2, 0.93, 1.88),
        ("d2_scale_b.toml", 0.05, 0.1, 1.87, 3.75),
    ] {
        let s = scenario(file);
        let rows = run_scenario(&s);
        let bound = eps1 * (1.0 + eps2 * eps2 / 16.0f64).sqrt();
        let dp = platform_errors(&s, &rows)
            .into_iter()
            .filter(|(t, _, _)| *t > 10.0)
            .map(|x| x.1)
            .fold(0.0, f64::max);
        assert!(dp <= bound + 1e-4, "{file}: ‖p − p_r‖ {dp} > {bound}");
        let pv = rows.iter().map(|r| r.u[0].abs()).fold(0.0, f64::max);
        let pw = rows.iter().map(|r| r.u[1].abs()).fold(0.0, f64::max);
        assert!(
            (pv - v).abs() < 0.03 * v && (pw - w).abs() < 0.03 * w,
            "{file}: peaks v {pv}, ω {pw}"
        );
        results.push((dp, pv, pw));
    }
    assert!(
        results[0].0 > results[1].0 && results[1].0 > results[2].0,
        "bounds shrink with ε"
    );
}

#[test]
fn a_tangent_heading_has_a_finite_rate_where_the_line_starts_and_ends() {
    // A linear time law moves at full speed from t = 0 and rests before it:
    // the tangent heading (here π/2, the line runs along +y) must not be
    // differentiated across that edge, where it jumps from 0 to π/2 (a
    // central difference gave θ̇_r ≈ 8e4 rad/s and a platform command to
    // match). Same at the end of the line.
    let text = std::fs::read_to_string(problems_dir().join("../d1_parallel.toml"))
        .unwrap()
        .replace(
            "heading = { kind = \"constant\", angle = 0.0 }",
            "heading = { kind = \"tangent\" }",
        )
        .replace("end = [2.2, 0.8, 0.0]", "end = [0.2, 2.8, 0.0]")
        .replace("time_law = \"quintic\"", "time_law = \"linear\"")
        .replace("duration = 40.0", "duration = 4.0")
        .replace("duration = 50.0", "duration = 5.0");
    assert!(text.contains("tangent") && text.contains("linear"));
    let dir = problems_dir().join("..");
    let s = Scenario::from_toml_str(&text, &dir, &dir.join("tangent.toml"), "tangent").unwrap();
    let rows = run_scenario(&s);
    let (t_worst, worst) = rows
        .iter()
        .map(|r| (r.t, r.u.iter().fold(0.0_f64, |m, v| m.max(v.abs()))))
        .fold((0.0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
    // The platform starts at heading 0 against a reference at π/2: the
    // transverse-function transient peaks at ≈ 26 (m/s or rad/s) in the
    // first steps; the differentiated jump gave ~1e4.
    assert!(worst < 100.0, "largest command {worst} at t = {t_worst}");
    // The reference heading's rate at t = 0 and at the end is the path's
    // (zero: a straight line), not the jump.
    let planner = s.decomposed_controller().unwrap().planner().clone();
    for t in [0.0, 4.0] {
        let (_, rate) = planner.sample(&s.reference.sample(t));
        assert!(rate.z.abs() < 1e-6, "θ̇_r({t}) = {}", rate.z);
    }
}
