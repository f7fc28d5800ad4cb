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
        (
            "obstacle criterion without obstacles",
            g0_text().replace(
                "kind = \"pinv\"\n",
                "kind = \"pinv\"\n[[controller.criteria]]\nkind = \"obstacle\"\ngain = 1.0\ninfluence_distance = 0.5\n",
            ),
            "obstacle",
        ),
    ];
    for (what, text, needle) in cases {
        assert_ne!(text, g0_text(), "{what}: replacement did not apply");
        let err = load(&text).err().unwrap_or_else(|| panic!("{what}: accepted"));
        assert!(err.to_string().contains(needle), "{what}: '{err}' lacks '{needle}'");
    }
}

/// A controller that behaves until t = 1 s, then commands 1e308 on every
/// component (a user controller gone wrong), so that the state overflows.
struct Runaway {
    inner: Box<dyn tandem::control::Controller>,
    cmd: tandem::control::Command,
}

impl tandem::control::Controller for Runaway {
    fn name(&self) -> &str {
        "runaway"
    }
    fn robot(&self) -> &tandem::MobileManipulator {
        self.inner.robot()
    }
    fn control(&mut self, q: &[f64], t: f64) -> tandem::Result<&tandem::control::Command> {
        let c = self.inner.control(q, t)?.clone();
        self.cmd = c;
        if t > 1.0 {
            self.cmd.u.iter_mut().for_each(|v| *v = 1e308);
        }
        Ok(&self.cmd)
    }
}

#[test]
fn a_run_that_goes_non_finite_stops_and_keeps_its_log() {
    let s = load(&g0_text()).unwrap();
    let inner = s.controller().unwrap();
    let cmd = tandem::control::Command::zeros(&s.robot, 0);
    let mut c = Runaway { inner, cmd };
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
    let mut m = s.monitor().unwrap();
    let mut settings = s.simulation;
    settings.duration = 0.05;
    let out = tandem::sim::simulate(c.as_mut(), &mut m, &s.q0, &settings, &mut |_| {}).unwrap();
    assert!(out.rows.iter().any(|r| r.status == "safe_stop"));
    assert!(out.rows.iter().all(|r| r.u.iter().all(|v| v.is_finite())));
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
