//! Scenario files: every file in problems/ runs (shortened) with a sane
//! summary; bad scenario input gives clear errors; a run that goes non-finite
//! stops with an error and keeps its log; reference trajectories have exact
//! derivatives.

mod common;

use std::path::PathBuf;

use common::*;
use tandem::Error;
use tandem::problem::Scenario;
use tandem::report::run_to_dir;
use tandem::trajectory::{OrientationPath, PositionPath, Reference, TimeLaw};

fn problems() -> PathBuf {
    problems_dir().join("..")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tandem-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// The header comment of a scenario file.
fn header(path: &std::path::Path) -> String {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .take_while(|l| l.starts_with('#'))
        .collect::<Vec<_>>()
        .join("\n")
}

fn near(what: &str, got: f64, want: f64, tol: f64) {
    assert!((got - want).abs() <= tol, "{what}: {got} vs {want} ± {tol}");
}

/// max over t > t0 of ‖p − p_r‖ and |θ − θ_r| for a decomposition run.
fn platform_offsets(s: &Scenario, rows: &[tandem::sim::LogRow], t0: f64) -> (f64, f64) {
    let c = s.decomposed_controller().unwrap();
    rows.iter().filter(|r| r.t > t0).fold((0.0, 0.0), |(dp, dth), r| {
        let (g, _) = c.planner().sample(&s.reference.sample(r.t));
        let p = ((r.q[0] - g.x).powi(2) + (r.q[1] - g.y).powi(2)).sqrt();
        let th = tandem::math::wrap_angle(r.q[2] - g.z).abs();
        (f64::max(dp, p), f64::max(dth, th))
    })
}

/// Runs every shipped scenario to its end and checks the outcome its header
/// states (the numbers the header gives, to the precision it gives them).
#[test]
fn every_scenario_file_reproduces_the_outcome_its_header_states() {
    let mut n = 0;
    for entry in std::fs::read_dir(problems()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let s = Scenario::from_file(&path).unwrap();
        let head = header(&path);
        let rows = common::run_scenario(&s);
        let sum = tandem::sim::Summary::from_rows(&s.name, "x", &s.task, &rows, None);
        let has = |needle: &str| assert!(head.contains(needle), "{}: the header does not state {needle}", s.name);
        let peak = |i: usize| rows.iter().map(|r| r.u[i].abs()).fold(0.0, f64::max);
        let after = sum.tracking_error_max_after_transient.unwrap();
        let after3 = rows
            .iter()
            .filter(|r| r.t > 3.0)
            .map(|r| r.error_norm)
            .fold(0.0, f64::max);
        let d_min = sum.min_obstacle_distance.unwrap_or(f64::NAN);
        let statuses: Vec<&String> = sum.status_counts.keys().collect();
        // No run of a shipped scenario falls back or stops.
        assert!(
            statuses.iter().all(|k| ["exact", "solved"].contains(&k.as_str())),
            "{}: {statuses:?}",
            s.name
        );
        let dev = |i: usize, target: f64| rows.iter().map(|r| (r.q[i] - target).abs()).fold(0.0, f64::max);
        match s.name.as_str() {
            "g0_blackboard" => {
                has("0.5898");
                has("1.0377");
                near("mean w", sum.manipulability_mean, 1.0377, 1e-3);
                near("min w", sum.manipulability_min, 0.5898, 1e-3);
                for (a, b) in sum.final_q.iter().zip([2.268, 0.148, 0.108, 0.344, 0.517]) {
                    near("final q", *a, b, 1e-3);
                }
            }
            "g2_no_criterion" => {
                has("G0's law");
                has("−0.028");
                near("d_min", d_min, -0.028, 1e-3);
                near("mean w", sum.manipulability_mean, 1.0377, 1e-3);
            }
            "g1_joint_centering" | "qp_q0_equivalence" => {
                if s.name == "g1_joint_centering" {
                    has("(0.108, 0.246)");
                } else {
                    has("reproduces G1");
                }
                near("max |q1 − q̄1|", dev(3, std::f64::consts::FRAC_PI_4), 0.108, 2e-3);
                near("max |q2 − q̄2|", dev(4, std::f64::consts::FRAC_PI_2), 0.246, 2e-3);
            }
            "g2_obstacle" => {
                has("0.1075");
                near("d_min", d_min, 0.1075, 5e-4);
            }
            "g3_manipulability" => {
                has("1.556");
                has("0.007");
                near("mean w", sum.manipulability_mean, 1.556, 1e-3);
                near("final q2", sum.final_q[4], 0.007, 1e-3);
                near("min w_a", sum.arm_manipulability_min, 0.0018, 2e-4);
            }
            "g3b_manipulability_product" => {
                has("1.341");
                has("0.232");
                near("mean w", sum.manipulability_mean, 1.341, 1e-3);
                near("mean w_a", sum.arm_manipulability_mean, 0.239, 1e-3);
                near("min w_a", sum.arm_manipulability_min, 0.232, 1e-3);
            }
            "qp_q1_soft" => {
                has("1e−4");
                assert!(
                    sum.tracking_error_final < 1e-6,
                    "{}: final ‖e‖ {}",
                    s.name,
                    sum.tracking_error_final
                );
            }
            "qp_q2_obstacle" => {
                has("0.1018");
                near("d_min", d_min, 0.1018, 1e-4);
                assert!(d_min >= 0.1 && after3 <= 1e-3, "{}: max‖e‖ (t > 3 s) {after3}", s.name);
                // The dampers bind but the line is tracked: never stuck.
                assert_eq!(sum.stuck_steps, 0, "Q2 reported stuck");
            }
            "qp_q2b_dampers_only" => {
                has("0.1001");
                has("4.8e−2");
                near("d_min", d_min, 0.1001, 1e-4);
                near("max‖e‖ (t > 3 s)", after3, 0.048, 1e-3);
            }
            "qp_q3_manipulability" => {
                has("1.522");
                has("0.550");
                near("mean w", sum.manipulability_mean, 1.522, 1e-3);
                let q2_min = rows.iter().map(|r| r.q[4]).fold(f64::INFINITY, f64::min);
                near("min q2", q2_min, 0.550, 1e-3);
                assert!(after3 <= 1e-3);
            }
            "s1_whiteboard_pinv" => {
                has("decays exponentially");
                assert!(after <= 2e-4, "{}: pose error after the transient {after}", s.name);
                assert!(d_min < 0.0, "{}: the platform hits the board", s.name);
            }
            "s1_whiteboard_qp" => {
                has("0.0298");
                has("0.22 m short");
                near("d_min", d_min, 0.0298, 2e-4);
                near("final ‖e‖", sum.tracking_error_final, 0.22, 0.01);
                assert!(sum.min_joint_limit_margin.unwrap() > 0.0, "joint limits hold");
                // The base is trapped: the QP says so, from some time on to
                // the end of the run.
                let since = sum.stuck_since.expect("S1-qp reports stuck");
                assert!(since < s.simulation.duration - 1.0, "stuck since {since} s");
            }
            "s2_omni_circle_pinv" | "s2_omni_circle_qp" => {
                has("10 spheres");
                let (want, tol) = if s.name.ends_with("pinv") {
                    (0.128, 1e-3)
                } else {
                    (0.108, 1e-3)
                };
                near("d_min", d_min, want, tol);
                // The pose error decays: at most 5 % of its initial value
                // after the transient.
                assert!(after <= 0.05 * sum.tracking_error_max, "{}: {after}", s.name);
            }
            "d1_parallel" => {
                has("0.1504");
                has("1e−9");
                assert!(sum.tracking_error_max <= 1e-9);
                let lateral = rows
                    .iter()
                    .map(|r| r.reference_lateral_velocity.unwrap().abs())
                    .fold(0.0, f64::max);
                assert!(lateral < 1e-9, "ν_r,y ≡ 0: {lateral}");
                let (dp, dth) = platform_offsets(&s, &rows, 10.0);
                assert!(dp <= 0.1504 && dth <= 0.04, "{}: {dp} {dth}", s.name);
            }
            "d2_facing" => {
                has("0.62 m/s");
                has("1e−8");
                assert!(sum.tracking_error_max <= 1e-8);
                near("peak |v|", peak(0), 0.62, 0.01);
                near("peak |ω|", peak(1), 1.25, 0.01);
                let (dp, dth) = platform_offsets(&s, &rows, 10.0);
                assert!(dp <= 0.1504 && dth <= 0.3 + 1e-4, "{}: {dp} {dth}", s.name);
                let sin_min = rows.iter().map(|r| r.q[4].sin().abs()).fold(f64::INFINITY, f64::min);
                near("min |sin q2|", sin_min, 0.88, 0.01);
            }
            "d2_scale_a" | "d2_scale_b" => {
                let (bound, v, w) = if s.name.ends_with('a') {
                    (0.1001, 0.93, 1.87)
                } else {
                    (0.0500, 1.87, 3.75)
                };
                has(&format!("({bound:.4} m)"));
                let (dp, _) = platform_offsets(&s, &rows, 10.0);
                assert!(dp <= bound + 1e-4, "{}: ‖p − p_r‖ {dp}", s.name);
                near("peak |v|", peak(0), v, 0.01);
                near("peak |ω|", peak(1), w, 0.01);
            }
            "s1_whiteboard_coordinated" => {
                has("Why it works");
                has("7e−8");
                assert!(
                    sum.tracking_error_final <= 1e-3,
                    "final ‖e‖ {}",
                    sum.tracking_error_final
                );
                assert!(d_min >= 0.03 - 1e-4, "d_min {d_min}");
                assert!(sum.min_joint_limit_margin.unwrap() > 0.0, "joint limits hold");
                assert_eq!(sum.status_counts.get("solved"), Some(&sum.steps));
                assert_eq!(sum.stuck_steps, 0);
            }
            "s1_whiteboard_decomposed" => {
                has("0.014 m");
                assert!(
                    sum.tracking_error_final <= 1e-3,
                    "final ‖e‖ {}",
                    sum.tracking_error_final
                );
                near("d_min", d_min, 0.0142, 2e-4);
            }
            "s3_sideways_decomposed" => {
                has("e^(−2t)");
                assert!(sum.tracking_error_final < 1e-12 && sum.tracking_error_max < 0.021);
                let (dp, _) = platform_offsets(&s, &rows, 10.0);
                assert!(
                    dp <= 0.15 * (1.0f64 + 0.3 * 0.3 / 16.0).sqrt() + 1e-4,
                    "{}: {dp}",
                    s.name
                );
            }
            "s4_cluttered_room_qp" => {
                has("3052 spheres");
                has("0.0500");
                assert_eq!(s.obstacles.len(), 1);
                assert_eq!(s.obstacles[0].shape.n_elements(), 3052);
                near("d_min", d_min, 0.0500, 1e-4);
                assert!(d_min >= 0.05 - 1e-4, "{}: d_min {d_min} below d_s", s.name);
                assert!(
                    sum.tracking_error_final < 1e-5,
                    "{}: {}",
                    s.name,
                    sum.tracking_error_final
                );
            }
            "s5_crowd_qp" => {
                has("112 walking people");
                has("0.0654");
                let moving = s.obstacles.iter().filter(|o| o.velocity != nalgebra::Vector3::zeros());
                assert_eq!(moving.count(), 112);
                near("d_min", d_min, 0.0654, 1e-3);
                assert!(
                    sum.tracking_error_final < 1e-4,
                    "{}: {}",
                    s.name,
                    sum.tracking_error_final
                );
            }
            other => panic!("{other}: a shipped scenario without a stated outcome in this test"),
        }
        assert!(sum.nonholonomic_residual_max < 1e-3, "{}: slip", s.name);
        n += 1;
    }
    assert!(n >= 20, "only {n} scenario files found");
}

#[test]
fn every_scenario_file_runs_and_its_summary_is_sane() {
    let mut n = 0;
    for entry in std::fs::read_dir(problems()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let mut s = Scenario::from_file(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        s.simulation.duration = s.simulation.duration.min(2.0);
        let dir = tmp(&s.name);
        let report = run_to_dir(&s, &dir, false).unwrap();
        let sum = &report.summary;
        assert!(report.outcome.error.is_none(), "{}: {:?}", s.name, report.outcome.error);
        let expected_steps = (s.simulation.duration / s.simulation.dt).round() as usize + 1;
        assert_eq!(sum.steps, expected_steps, "{}", s.name);
        assert!(sum.tracking_error_max.is_finite() && sum.tracking_error_final <= sum.tracking_error_max);
        assert!(sum.manipulability_min > 0.0 && sum.manipulability_mean >= sum.manipulability_min);
        assert!(
            sum.nonholonomic_residual_max < 1e-4,
            "{}: slip {}",
            s.name,
            sum.nonholonomic_residual_max
        );
        assert_eq!(
            sum.min_obstacle_distance.is_some(),
            !s.obstacles.is_empty() || !s.robot.collision().self_pairs.is_empty()
        );
        assert!(sum.cycle_time_us.median > 0.0 && sum.cycle_time_us.p99 >= sum.cycle_time_us.median);
        assert_eq!(sum.status_counts.values().sum::<usize>(), sum.steps);
        // Files: CSV with one row per step and a header, JSON, figures.
        let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
        let mut lines = csv.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        assert!(header.contains(&"t") && header.contains(&"error_norm") && header.contains(&"cycle_us"));
        let data: Vec<&str> = lines.collect();
        assert_eq!(data.len(), sum.steps);
        assert!(data.iter().all(|l| l.split(',').count() == header.len()));
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
        for key in [
            "controller",
            "steps",
            "tracking_error_max",
            "tracking_error_final",
            "tracking_error_max_after_transient",
            "min_obstacle_distance",
            "min_joint_limit_margin",
            "nonholonomic_residual_max",
            "manipulability_mean",
            "manipulability_min",
            "status_counts",
            "cycle_time_us",
        ] {
            assert!(json.get(key).is_some(), "{}: summary lacks {key}", s.name);
        }
        for fig in ["topview.svg", "timeplots.svg"] {
            let svg = std::fs::read_to_string(dir.join(fig)).unwrap();
            assert!(svg.starts_with("<svg") && svg.contains("polyline") && svg.trim_end().ends_with("</svg>"));
        }
        n += 1;
    }
    assert!(n >= 8, "only {n} scenario files found");
}

fn g0_text() -> String {
    std::fs::read_to_string(problems().join("g0_blackboard.toml")).unwrap()
}

fn load(text: &str) -> Result<Scenario, Error> {
    Scenario::from_toml_str(text, &problems(), std::path::Path::new("<test>"), "test")
}

#[test]
fn bad_scenario_input_gives_clear_errors() {
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "unknown key",
            g0_text().replace("[task]\n", "[task]\nspeed = 1.0\n"),
            "unknown field `speed`",
        ),
        (
            "unknown top-level key",
            g0_text().replace("[initial]", "colour = 1\n[initial]"),
            "unknown field `colour`",
        ),
        (
            "zero duration",
            g0_text().replace("duration = 20.0", "duration = 0.0"),
            "trajectory.duration",
        ),
        ("dt = 0", g0_text().replace("dt = 0.01", "dt = 0.0"), "simulation.dt"),
        (
            "negative dt",
            g0_text().replace("dt = 0.01", "dt = -0.01"),
            "simulation.dt",
        ),
        (
            "q length",
            g0_text().replace("q = [0.0, 0.0, 0.0, ", "q = [0.0, 0.0, "),
            "initial.q",
        ),
        (
            "negative radius",
            g0_text() + "\n[[obstacles]]\nshape = \"ball\"\nradius = -0.2\nxyz = [1.0, 1.0, 0.0]\n",
            "radius",
        ),
        (
            "missing radius",
            g0_text() + "\n[[obstacles]]\nshape = \"cylinder\"\nheight = 1.0\n",
            "radius",
        ),
        (
            "negative gain",
            g0_text().replace("gain = 2.0", "gain = -2.0"),
            "task.gain",
        ),
        (
            "unknown controller",
            g0_text().replace("kind = \"pinv\"", "kind = \"magic\""),
            "unknown variant `magic`",
        ),
        (
            "missing robot file",
            g0_text().replace("robots/pmm2r.toml", "robots/nope.toml"),
            "nope.toml",
        ),
        (
            "criterion target length",
            g0_text().replace(
                "kind = \"pinv\"\n",
                "kind = \"pinv\"\n[[controller.criteria]]\nkind = \"joint_centering\"\ngain = 1.0\ntarget = [1.0]\n",
            ),
            "target",
        ),
    ];
    for (what, text, needle) in cases {
        assert_ne!(text, g0_text(), "{what}: replacement did not apply");
        let err = load(&text).err().unwrap_or_else(|| panic!("{what}: accepted"));
        assert!(err.to_string().contains(needle), "{what}: '{err}' lacks '{needle}'");
    }
    // An obstacle criterion without obstacles is valid: the controller's
    // world may be empty (obstacles can be added to it later); the criterion
    // is then zero and the law is G0's.
    let text = g0_text().replace(
        "kind = \"pinv\"\n",
        "kind = \"pinv\"\n[[controller.criteria]]\nkind = \"obstacle\"\ngain = 1.0\ninfluence_distance = 0.5\n",
    );
    assert_ne!(text, g0_text(), "obstacle criterion: replacement did not apply");
    let s = load(&text).unwrap_or_else(|e| panic!("obstacle criterion without obstacles: {e}"));
    let mut c = s.controller().unwrap();
    assert_eq!(c.world().n_obstacles(), 0);
    let target = s.reference.sample(0.0);
    let u = c.step(&s.q0, &target).unwrap().u.clone();
    let plain = load(&g0_text()).unwrap();
    let u0 = plain.controller().unwrap().step(&plain.q0, &target).unwrap().u.clone();
    assert_eq!(u, u0, "obstacle criterion without obstacles");
}

/// A controller that behaves until t = 1 s, then commands 1e308 on every
/// component (a user controller gone wrong), so that the state overflows.
/// A cycle has no clock: "after t = 1 s" is "the target is past x_runaway",
/// where the reference is at t = 1 s (its x grows strictly along the line).
struct Runaway {
    inner: Box<dyn tandem::control::Controller>,
    cmd: tandem::control::Command,
    x_runaway: f64,
}

impl tandem::control::Controller for Runaway {
    fn name(&self) -> &str {
        "runaway"
    }
    fn robot(&self) -> &tandem::MobileManipulator {
        self.inner.robot()
    }
    fn control(&mut self, q: &[f64], target: &tandem::control::Target) -> tandem::Result<&tandem::control::Command> {
        let c = self.inner.control(q, target)?.clone();
        self.cmd = c;
        if target.position.x > self.x_runaway {
            self.cmd.u.iter_mut().for_each(|v| *v = 1e308);
        }
        Ok(&self.cmd)
    }
    fn commit(&mut self, u: &[f64]) {
        self.inner.commit(u);
    }
    fn step(&mut self, q: &[f64], target: &tandem::control::Target) -> tandem::Result<&tandem::control::Command> {
        let u = self.control(q, target)?.u.clone();
        self.commit(&u);
        Ok(&self.cmd)
    }
    fn world(&self) -> &tandem::collision::CollisionWorld {
        self.inner.world()
    }
    fn world_mut(&mut self) -> &mut tandem::collision::CollisionWorld {
        self.inner.world_mut()
    }
}

#[test]
fn a_run_that_goes_non_finite_stops_and_keeps_its_log() {
    let s = load(&g0_text()).unwrap();
    let inner = s.controller().unwrap();
    let cmd = tandem::control::Command::zeros(&s.robot, 0);
    let (x0, x1) = (s.reference.sample(0.99).position.x, s.reference.sample(1.0).position.x);
    assert!(x1 > x0, "the reference's x grows around t = 1 s");
    let mut c = Runaway {
        inner,
        cmd,
        x_runaway: x1,
    };
    let dir = tmp("nonfinite");
    let report = tandem::report::run_controller_to_dir(&s, &mut c, &dir, false).unwrap();
    let err = report.outcome.error.as_ref().expect("the run must stop");
    assert!(err.to_string().contains("not finite"), "{err}");
    let n = report.summary.steps;
    assert!(n > 100 && n < 120, "stopped after {n} rows");
    // The step that could not be completed, and its time.
    assert_eq!(report.summary.error_step, Some(n));
    assert!((report.summary.error_time.unwrap() - n as f64 * 0.01).abs() < 1e-9);
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    assert_eq!(csv.lines().count(), n + 1, "the log written so far is kept");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert!(json["error"].as_str().unwrap().contains("not finite"));
    assert_eq!(json["error_step"].as_u64().unwrap() as usize, n);
    assert_eq!(json["steps"].as_u64().unwrap() as usize, n);
}

#[test]
fn an_overflowing_law_falls_back_to_a_safe_stop() {
    // A gain of 1e300 makes b overflow after one step: the pseudo-inverse
    // controller then commands u = 0 with status safe_stop instead of NaN.
    // Such a gain is refused in a file (gain × dt beyond the stability
    // limit); the library still accepts it.
    let err = load(&g0_text().replace("gain = 2.0", "gain = 1e300")).unwrap_err();
    assert!(
        err.to_string().contains("task.gain") && err.to_string().contains("stability"),
        "{err}"
    );
    let mut s = load(&g0_text()).unwrap();
    s.task = tandem::task::Task::new(s.task.rows(), &[1e300], 1e300).unwrap();
    let mut c = s.controller().unwrap();
    // The simulator stops such a run at its first command (|u| > 1e3 is a
    // divergence, below); at a state whose error makes b = W·e overflow the
    // law itself gives a safe stop, u = 0, not NaN.
    let q_far = [1e300, -1e300, 0.0, 0.785, 1.57];
    let cmd = c.control(&q_far, &s.reference.sample(0.0)).unwrap();
    assert_eq!(cmd.status.name(), "safe_stop");
    assert!(cmd.u.iter().all(|v| *v == 0.0), "{:?}", cmd.u);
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
    assert!(out.error.unwrap().to_string().contains("command"));
}

#[test]
fn cli_run_writes_every_output() {
    let dir = tmp("cli-run");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_tandem"))
        .args([
            "run",
            problems().join("g2_obstacle.toml").to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
            "--quiet",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("min obstacle distance: 0.107"), "{text}");
    for f in ["trajectory.csv", "summary.json", "topview.svg", "timeplots.svg"] {
        assert!(dir.join(f).exists(), "{f}");
    }
    // No arguments: the built-in blackboard scenario, written to ./out/blackboard.
    let cwd = tmp("cli-default");
    std::fs::create_dir_all(&cwd).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_tandem"))
        .current_dir(&cwd)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cwd.join("out/blackboard/summary.json")).unwrap()).unwrap();
    assert_eq!(summary["steps"], 2401);
    assert!((summary["manipulability_mean"].as_f64().unwrap() - 1.0377).abs() < 1e-3);
    let help = String::from_utf8(
        std::process::Command::new(env!("CARGO_BIN_EXE_tandem"))
            .args(["run", "--help"])
            .output()
            .unwrap()
            .stdout,
    )
    .unwrap();
    assert!(help.contains("--out") && help.contains("trajectory.csv"), "{help}");
}

#[test]
fn trajectories_have_exact_derivatives() {
    let r0 = *nalgebra::Rotation3::from_euler_angles(0.1, 0.5, -0.3).matrix();
    let r1 = *nalgebra::Rotation3::from_euler_angles(1.0, -0.4, 2.0).matrix();
    let v = |x: f64, y: f64, z: f64| nalgebra::Vector3::new(x, y, z);
    let paths = vec![
        PositionPath::Line {
            start: v(0.0, 1.0, 2.0),
            end: v(3.0, -1.0, 0.5),
            start_time: 0.5,
            duration: 4.0,
            time_law: TimeLaw::Quintic,
        },
        PositionPath::Line {
            start: v(0.0, 1.0, 2.0),
            end: v(3.0, -1.0, 0.5),
            start_time: 0.0,
            duration: 4.0,
            time_law: TimeLaw::Linear,
        },
        PositionPath::circle(v(1.0, 0.0, 0.9), 0.3, v(0.2, 0.1, 1.0), 10.0, 0.4).unwrap(),
        PositionPath::Waypoints {
            points: vec![v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0), v(1.0, 2.0, 0.5)],
            times: vec![0.0, 1.5, 4.0],
            time_law: TimeLaw::Quintic,
        },
    ];
    let mut rng = Rng::new(71);
    for position in paths {
        let r = Reference {
            position: position.clone(),
            orientation: OrientationPath::Slerp {
                from: r0,
                to: r1,
                start_time: 0.2,
                duration: 3.0,
                time_law: TimeLaw::Quintic,
            },
        };
        r.validate().unwrap();
        for _ in 0..50 {
            let t = rng.uniform(0.01, 4.4);
            let (sp, sm, s) = (r.sample(t + H), r.sample(t - H), r.sample(t));
            let dv = (sp.position - sm.position) / (2.0 * H) - s.velocity;
            assert!(dv.norm() < 1e-6, "{position:?} at t = {t}: ṗ error {}", dv.norm());
            let w = tandem::math::log_so3(&(sp.rotation * sm.rotation.transpose())) / (2.0 * H);
            assert!((w - s.angular_velocity).norm() < 1e-6, "ω* error at t = {t}");
        }
    }
    // Waypoints pass through their points at their times; the line ends at its end.
    let wp = PositionPath::Waypoints {
        points: vec![v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0), v(1.0, 2.0, 0.5)],
        times: vec![0.0, 1.5, 4.0],
        time_law: TimeLaw::Linear,
    };
    assert!(
        (wp.sample(1.5).0 - v(1.0, 0.0, 0.0)).norm() < 1e-12 && (wp.sample(9.0).0 - v(1.0, 2.0, 0.5)).norm() < 1e-12
    );
    assert_eq!(wp.sample(9.0).1, v(0.0, 0.0, 0.0));
    // Validation.
    let bad = PositionPath::Waypoints {
        points: vec![v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0)],
        times: vec![1.0, 1.0],
        time_law: TimeLaw::Linear,
    };
    assert!(bad.validate().is_err());
    assert!(PositionPath::circle(v(0.0, 0.0, 0.0), 0.0, v(0.0, 0.0, 1.0), 1.0, 0.0).is_err());
}
