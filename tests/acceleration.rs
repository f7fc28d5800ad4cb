//! Commands a robot can take: robot files carry acceleration limits, the QP
//! applies them when asked (`acceleration_limits = true`,
//! `QpBuilder::robot_acceleration_limits`), and no command component of a
//! shipped scenario with limits switches between its bounds from one step
//! to the next.

mod common;

use common::problems_dir;
use tandem::control::QpController;
use tandem::model::MobileManipulator;
use tandem::problem::{ControllerKind, Scenario};

const PANDA: [f64; 7] = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0];

#[test]
fn robot_files_carry_acceleration_limits() {
    let frankie = tandem::load_robot("frankie").unwrap();
    let mut want = vec![1.0, 2.0];
    want.extend(PANDA);
    assert_eq!(frankie.acceleration_bounds(), want);
    // The URDF has none: the robot file gives them.
    let urdf = MobileManipulator::from_file(problems_dir().join("frankie_urdf.toml")).unwrap();
    assert_eq!(urdf.acceleration_bounds(), want);
    let omni = MobileManipulator::from_file(problems_dir().join("omni_box.toml")).unwrap();
    let mut want = vec![1.0, 1.0, 2.0];
    want.extend(PANDA);
    assert_eq!(omni.acceleration_bounds(), want);
    // The car's steering rate has none.
    let car = tandem::load_robot("car_panda").unwrap();
    let a = car.acceleration_bounds();
    assert_eq!(a.len(), car.n_u());
    assert_eq!(a[0], 1.0);
    assert_eq!(*a.last().unwrap(), f64::INFINITY);
    assert_eq!(
        tandem::load_robot("pmm2r").unwrap().acceleration_bounds(),
        vec![1.0, 2.0, 5.0, 5.0]
    );
}

#[test]
fn a_bad_acceleration_limit_is_refused_with_its_key() {
    let base = std::fs::read_to_string(problems_dir().join("frankie.toml")).unwrap();
    for (bad, key) in [
        (
            "qdd_max = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]",
            "qdd_max = [15.0, 7.5]",
        ),
        (
            "qdd_max = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]",
            "qdd_max = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, -1.0]",
        ),
        ("acceleration_max = [1.0, 2.0]", "acceleration_max = [1.0, nan]"),
        ("acceleration_max = [1.0, 2.0]", "acceleration_max = [1.0]"),
    ] {
        let text = base.replacen(bad, key, 1);
        assert_ne!(text, base);
        let e = MobileManipulator::from_toml_str(&text, &problems_dir())
            .unwrap_err()
            .to_string();
        let name = key.split(' ').next().unwrap();
        assert!(e.contains(name), "{key}: {e}");
    }
}

#[test]
fn the_qp_applies_the_robots_acceleration_limits_when_asked() {
    let robot = tandem::load_robot("frankie").unwrap();
    let plain = QpController::builder(&robot).control_period(0.01).build().unwrap();
    assert!(plain.settings().acceleration.is_none(), "not asked, no limit");
    let with = QpController::builder(&robot)
        .robot_acceleration_limits(0.01)
        .build()
        .unwrap();
    let a = with.settings().acceleration.as_ref().unwrap();
    assert_eq!((a.max.clone(), a.period), (robot.acceleration_bounds(), 0.01));
    let off = QpController::builder(&robot)
        .robot_acceleration_limits(0.01)
        .no_acceleration_limit()
        .build()
        .unwrap();
    assert!(off.settings().acceleration.is_none());
    // In scenario files: `acceleration_limits = true` asks for them, at
    // simulation.dt.
    let s1 = Scenario::from_file(problems_dir().join("../s1_whiteboard_qp.toml")).unwrap();
    let a = s1.qp_settings().unwrap().acceleration.unwrap();
    assert_eq!((a.max, a.period), (robot.acceleration_bounds(), s1.simulation.dt));
    let q0 = Scenario::from_file(problems_dir().join("../qp_q0_equivalence.toml")).unwrap();
    assert!(q0.qp_settings().unwrap().acceleration.is_none());
}

#[test]
fn no_command_component_switches_between_its_bounds_on_consecutive_steps() {
    let mut checked = 0;
    let mut entries: Vec<_> = std::fs::read_dir(problems_dir().join(".."))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    entries.sort();
    for path in entries {
        let s = Scenario::from_file(&path).unwrap();
        if s.controller.kind() != ControllerKind::Qp {
            continue;
        }
        let settings = s.qp_settings().unwrap();
        let Some(acc) = settings.acceleration.clone() else {
            continue;
        };
        let rows = common::run_scenario(&s);
        let (lo, hi) = (&settings.velocity.lower, &settings.velocity.upper);
        for w in rows.windows(2) {
            for i in 0..lo.len() {
                let (a, b) = (w[0].u[i], w[1].u[i]);
                let at = |v: f64, bound: f64| bound.is_finite() && (v - bound).abs() <= 1e-6 * (1.0 + bound.abs());
                assert!(
                    !(at(a, hi[i]) && at(b, lo[i]) || at(a, lo[i]) && at(b, hi[i])),
                    "{}: u[{i}] switches between its bounds at t = {} s",
                    s.name,
                    w[1].t
                );
                // And the limit holds between committed steps whose command
                // keeps it (a fallback says when it does not).
                let keeps = matches!(w[1].status, "solved" | "feasible_uncertified" | "distance_unproved");
                assert!(
                    !keeps || (b - a).abs() <= acc.max[i] * acc.period * (1.0 + 1e-9) + 1e-9,
                    "{}: |Δu[{i}]| = {} > a·dt at t = {} s",
                    s.name,
                    (b - a).abs(),
                    w[1].t
                );
            }
        }
        checked += 1;
    }
    assert!(checked >= 1, "no scenario with acceleration limits");
}
