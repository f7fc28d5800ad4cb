//! Bad input and run integrity: every number validated at load with the
//! file and the field in the message; a failed run is a failure (exit code,
//! `summary.json`'s `error`); no panic whatever the input; outputs that stay
//! inside their folder; bounded defaults; the linear time law's feed-forward
//! at the ends; flat memory of the streamed run.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::*;
use tandem::problem::Scenario;

/// A fresh copy of problems/ (scenarios, robots, URDF) in a temporary
/// folder, so that files can be mutated and relative paths still resolve.
fn problems_copy(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tandem-integrity-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    copy_tree(&problems_dir().join(".."), &d.join("problems"));
    d
}

fn edit(path: &Path, from: &str, to: &str) {
    let text = std::fs::read_to_string(path).unwrap();
    assert!(text.contains(from), "{}: '{from}' not found", path.display());
    std::fs::write(path, text.replacen(from, to, 1)).unwrap();
}

fn tandem_in(cwd: &Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_tandem"))
        .current_dir(cwd)
        .args(args)
        .output()
        .unwrap()
}

/// Every file below `dir`, relative to it.
fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd {
            let p = e.unwrap().path();
            if p.is_dir() {
                out.extend(
                    files_under(&p)
                        .into_iter()
                        .map(|f| Path::new(p.file_name().unwrap()).join(f)),
                );
            } else {
                out.push(PathBuf::from(p.file_name().unwrap()));
            }
        }
    }
    out.sort();
    out
}

type Mutation = (&'static str, &'static str, &'static str, &'static str);

/// (file, from, to, field the message must name).
const MUTATIONS: &[Mutation] = &[
    // Scenario files.
    (
        "g0_blackboard.toml",
        "start = [0.2, 0.8, 0.0]",
        "start = [nan, 0.8, 0.0]",
        "trajectory.start[0]",
    ),
    (
        "g0_blackboard.toml",
        "end = [3.2, 0.8, 0.0]",
        "end = [3.2, inf, 0.0]",
        "trajectory.end[1]",
    ),
    (
        "s2_omni_circle_pinv.toml",
        "phase = ",
        "phase = nan # ",
        "trajectory.phase",
    ),
    (
        "s2_omni_circle_pinv.toml",
        "center = [1.0, 0.0, 0.9]",
        "center = [nan, 0.0, 0.9]",
        "trajectory.center[0]",
    ),
    (
        "s1_whiteboard_pinv.toml",
        "rpy = [0.0, 1.5707963267948966, 0.0]",
        "rpy = [0.0, nan, 0.0]",
        "trajectory.orientation.rpy[1]",
    ),
    (
        "g2_obstacle.toml",
        "xyz = [1.5, -0.25, 0.0]",
        "xyz = [1.5, nan, 0.0]",
        "obstacles[0].xyz[1]",
    ),
    (
        "g2_obstacle.toml",
        "xyz = [1.5, -0.25, 0.0]",
        "xyz = [1.5, -0.25, 0.0]\nrpy = [inf, 0.0, 0.0]",
        "obstacles[0].rpy[0]",
    ),
    (
        "g2_obstacle.toml",
        "radius = 0.1",
        "radius = 1e200",
        "obstacles[0].radius",
    ),
    (
        "g2_obstacle.toml",
        "radius = 0.1",
        "radius = 0.1\nhalf_extents = [1.0, 1.0, 1.0]",
        "obstacles[0].half_extents",
    ),
    (
        "d2_facing.toml",
        "angle = 1.5707963267948966",
        "angle = nan",
        "controller.heading.angle",
    ),
    (
        "d2_facing.toml",
        "heading = { kind = \"constant\", angle = 1.5707963267948966 }",
        "heading = { kind = \"facing\", point = [nan, 1.0] }",
        "controller.heading.point[0]",
    ),
    (
        "d2_facing.toml",
        "eps1 = 0.15",
        "eps1 = 0.15\nslack_weight = 1e6",
        "controller.slack_weight",
    ),
    (
        "d2_facing.toml",
        "eps1 = 0.15",
        "eps1 = 0.15\npseudo_inverse = \"damped\"",
        "controller.pseudo_inverse",
    ),
    (
        "qp_q2_obstacle.toml",
        "kind = \"qp\"",
        "kind = \"qp\"\neps1 = 0.1",
        "controller.eps1",
    ),
    (
        "g0_blackboard.toml",
        "kind = \"pinv\"",
        "kind = \"pinv\"\nslack_weight = 1.0",
        "controller.slack_weight",
    ),
    (
        "g0_blackboard.toml",
        "kind = \"pinv\"",
        "kind = \"pinv\"\nheading = { kind = \"tangent\" }",
        "controller.heading",
    ),
    (
        "qp_q2_obstacle.toml",
        "[controller.obstacle_dampers]",
        "[controller.obstacle_dampers]\nmax_rows = 0",
        "controller.obstacle_dampers.max_rows",
    ),
    (
        "qp_q2_obstacle.toml",
        "stopping = 0.1",
        "stopping = -0.1",
        "controller.obstacle_dampers.stopping",
    ),
    (
        "qp_q3_manipulability.toml",
        "q_min = [-3.141592653589793, 0.5]",
        "q_min = [-3.141592653589793, 3.0]",
        "controller.joint_limits.q_min[1]",
    ),
    (
        "qp_q3_manipulability.toml",
        "q_min = [-3.141592653589793, 0.5]",
        "q_min = [nan, 0.5]",
        "controller.joint_limits.q_min[0]",
    ),
    (
        "qp_q2_obstacle.toml",
        "kind = \"qp\"",
        "kind = \"qp\"\nvelocity_max = [1.0]",
        "controller.velocity_max",
    ),
    ("g0_blackboard.toml", "gain = 2.0", "gain = 300.0", "task.gain"),
    ("g0_blackboard.toml", "dt = 0.01", "dt = 30.0", "simulation.dt"),
    (
        "g0_blackboard.toml",
        "robots/pmm2r.toml",
        "no/such/dir/pmm2r.toml",
        "no/such/dir/pmm2r.toml",
    ),
    ("g0_blackboard.toml", "robots/pmm2r.toml", "not_a_robot", "not_a_robot"),
    // Robot files (reached through the scenario that uses them).
    (
        "robots/pmm2r.toml",
        "velocity_max = [0.5, 1.0]",
        "velocity_max = [0.5]",
        "platform.limits.velocity_max",
    ),
    ("robots/pmm2r.toml", "d = 0.5,", "d = 1e308,", "arm.mdh[1].d"),
    (
        "robots/pmm2r.toml",
        "q_min = -3.141592653589793",
        "q_min = nan",
        "arm.mdh[0].q_min",
    ),
    (
        "robots/pmm2r.toml",
        "q_min = -3.141592653589793, q_max = 3.141592653589793",
        "q_min = 1.0, q_max = -1.0",
        "arm.mdh[0].q_min/q_max",
    ),
    (
        "robots/pmm2r.toml",
        "xyz = [0.2, 0.0, 0.0]",
        "xyz = [0.2, nan, 0.0]",
        "mount.xyz[1]",
    ),
    (
        "robots/frankie.toml",
        "half_extents = [0.35, 0.28, 0.19] }",
        "half_extents = [0.35, 0.28, 0.19], center = [0.0, nan, 0.2] }",
        "collision.platform.center[1]",
    ),
    (
        "robots/omni_panda.toml",
        "wheel_distance = 0.3",
        "wheel_distance = 0.3\nhalf_length = 0.3",
        "platform.half_length",
    ),
    (
        "robots/pmm2r.toml",
        "link_radius = 0.0",
        "link_radius = 0.0\nlink_radii = [0.0, 0.0, 0.0]",
        "collision.link_radii",
    ),
    // URDF (reached through frankie_urdf.toml).
    (
        "robots/urdf/frankie.urdf",
        "<limit lower=\"-2.8973\" upper=\"2.8973\" effort=\"87\" velocity=\"2.175\"/>",
        "",
        "joint 'panda_joint1' (revolute) has no <limit>",
    ),
    (
        "robots/urdf/frankie.urdf",
        "<origin xyz=\"0 0 0.333\"",
        "<origin xyz=\"nan 0 0.333\"",
        "joint 'panda_joint1': <origin",
    ),
    (
        "robots/urdf/frankie.urdf",
        "<origin xyz=\"0 0 0.333\"",
        "<origin xyz=\"0 0 1e308\"",
        "joint 'panda_joint1': <origin",
    ),
    (
        "robots/urdf/frankie.urdf",
        "velocity=\"2.61\"",
        "velocity=\"-2.61\"",
        "must be finite and ≥ 0",
    ),
    (
        "robots/urdf/frankie.urdf",
        "velocity=\"2.61\"",
        "velocity=\"inf\"",
        "must be finite and ≥ 0",
    ),
    (
        "robots/urdf/frankie.urdf",
        "<limit lower=\"-2.8973\" upper=\"2.8973\" effort=\"87\"",
        "<limit lower=\"-inf\" upper=\"2.8973\" effort=\"87\"",
        "needs finite lower < upper",
    ),
    (
        "robots/urdf/frankie.urdf",
        "<limit lower=\"-2.8973\" upper=\"2.8973\" effort=\"87\"",
        "<limit lower=\"-2.8973\" upper=\"2.8973\" effort=\"nan\"",
        "effort=\"NaN\"> must be finite",
    ),
    (
        "robots/urdf/frankie.urdf",
        "name=\"panda_joint2\"",
        "name=\"panda_joint1\"",
        "duplicate joint name 'panda_joint1'",
    ),
];

/// The scenario that loads the mutated file.
fn scenario_for(file: &str) -> &'static str {
    match file {
        "robots/pmm2r.toml" => "g0_blackboard.toml",
        "robots/frankie.toml" => "s1_whiteboard_pinv.toml",
        "robots/omni_panda.toml" => "s2_omni_circle_pinv.toml",
        "robots/urdf/frankie.urdf" => "urdf_frankie.toml",
        f => Box::leak(f.to_string().into_boxed_str()),
    }
}

#[test]
fn validation_at_load_names_the_file_and_the_field() {
    let root = problems_copy("validation");
    let p = root.join("problems");
    // A scenario for the URDF robot.
    std::fs::write(
        p.join("urdf_frankie.toml"),
        std::fs::read_to_string(p.join("s1_whiteboard_pinv.toml"))
            .unwrap()
            .replace("robots/frankie.toml", "robots/frankie_urdf.toml"),
    )
    .unwrap();
    Scenario::from_file(p.join("urdf_frankie.toml")).unwrap();
    for (i, (file, from, to, field)) in MUTATIONS.iter().enumerate() {
        let original = std::fs::read_to_string(p.join(file)).unwrap();
        edit(&p.join(file), from, to);
        let scenario = p.join(scenario_for(file));
        let err = Scenario::from_file(&scenario)
            .err()
            .unwrap_or_else(|| panic!("case {i} ({file}: {to}): accepted"));
        let msg = err.to_string();
        assert!(
            msg.contains(field),
            "case {i} ({file}: {to}): '{msg}' does not name '{field}'"
        );
        let named = Path::new(file).file_name().unwrap().to_str().unwrap();
        assert!(msg.contains(named), "case {i}: '{msg}' does not name the file {named}");
        std::fs::write(p.join(file), original).unwrap();
    }
    // The CLI: exit code 1, the message on stderr, nothing written anywhere.
    let cwd = root.join("cwd");
    std::fs::create_dir_all(&cwd).unwrap();
    edit(
        &p.join("g0_blackboard.toml"),
        "start = [0.2, 0.8, 0.0]",
        "start = [nan, 0.8, 0.0]",
    );
    let out = tandem_in(
        &cwd,
        &["run", p.join("g0_blackboard.toml").to_str().unwrap(), "--quiet"],
    );
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("trajectory.start[0]") && stderr.contains("g0_blackboard.toml"),
        "{stderr}"
    );
    assert!(files_under(&cwd).is_empty(), "{:?}", files_under(&cwd));
    // `tandem kinematics` with a NaN is an error, not nulls.
    let out = tandem_in(&cwd, &["kinematics", "pmm2r", "--q", "nan,0,0,0,0"]);
    assert_eq!(out.status.code(), Some(1), "{}", String::from_utf8_lossy(&out.stdout));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--q"));
}

#[test]
fn suspicious_but_legal_settings_are_warnings() {
    let root = problems_copy("warnings");
    let p = root.join("problems");
    edit(
        &p.join("g0_blackboard.toml"),
        "q = [0.0, 0.0, 0.0, 0.7853981633974483, 1.5707963267948966]",
        "q = [0.0, 0.0, 0.0, 0.7853981633974483, 4.0]",
    );
    edit(&p.join("g0_blackboard.toml"), "duration = 24.0", "duration = 0.5");
    let s = Scenario::from_file(p.join("g0_blackboard.toml")).unwrap();
    assert_eq!(s.warnings.len(), 1, "{:?}", s.warnings);
    assert!(
        s.warnings[0].contains("initial.q") && s.warnings[0].contains("q2"),
        "{:?}",
        s.warnings
    );
    let cwd = root.join("cwd");
    std::fs::create_dir_all(&cwd).unwrap();
    let out = tandem_in(
        &cwd,
        &["run", p.join("g0_blackboard.toml").to_str().unwrap(), "--quiet"],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("warning: initial.q"), "{stderr}");
}

fn summary_json(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn a_failed_run_is_a_failure() {
    let root = problems_copy("failed-run");
    let p = root.join("problems");
    let cwd = root.join("cwd");
    std::fs::create_dir_all(&cwd).unwrap();

    // Divergence (library): G0 with W = 300 1/s at dt = 0.01 s (a file
    // refuses it: gain × dt beyond the RK4 limit).
    let mut s = Scenario::from_file(p.join("g0_blackboard.toml")).unwrap();
    s.task = tandem::task::Task::new(s.task.rows(), &[300.0], 300.0).unwrap();
    let dir = root.join("diverging");
    let report = tandem::report::run_to_dir(&s, &dir, false).unwrap();
    let err = report
        .outcome
        .error
        .as_ref()
        .expect("a diverging run fails")
        .to_string();
    assert!(err.contains("diverging") && err.contains("step"), "{err}");
    let json = summary_json(&dir);
    assert!(json["error"].as_str().unwrap().contains("diverging"));
    let step = json["error_step"].as_u64().unwrap() as usize;
    assert!(step > 0 && step < 50, "caught early: step {step}");
    assert!((json["error_time"].as_f64().unwrap() - step as f64 * 0.01).abs() < 1e-9);
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    assert_eq!(csv.lines().count(), step + 2, "every row up to the failing one is kept");
    // Caught by the first of the divergence rules that trips: the command
    // (|u| > 1e3) or the error (‖e‖ > 10 × max(‖e(0)‖, 1)).
    let e_max = json["tracking_error_max"].as_f64().unwrap();
    assert!(
        e_max > 10.0 || json["error"].as_str().unwrap().contains("command"),
        "{json}"
    );

    // The facing heading's singular point on the path: the EE reference of
    // D2 crosses the point (1.2, 0.8) at t = 20 s. Inside the excluded disc
    // the cycles are safe stops; the command stays bounded (it was 5e5 m/s).
    let d2 = std::fs::read_to_string(p.join("d2_facing.toml")).unwrap();
    let crossing = p.join("d2_crossing.toml");
    std::fs::write(
        &crossing,
        d2.replace(
            "heading = { kind = \"constant\", angle = 1.5707963267948966 }",
            "heading = { kind = \"facing\", point = [1.2, 0.8] }",
        ),
    )
    .unwrap();
    let s = Scenario::from_file(&crossing).unwrap();
    let rows = run_scenario(&s);
    let stops: Vec<f64> = rows.iter().filter(|r| r.status == "safe_stop").map(|r| r.t).collect();
    assert!(
        !stops.is_empty() && stops.iter().all(|t| (18.0..22.0).contains(t)),
        "{stops:?}"
    );
    let vmax = rows.iter().map(|r| r.u[0].abs()).fold(0.0, f64::max);
    assert!(vmax < 20.0, "peak |v| = {vmax}");

    // A run that ends in a persistent safe stop (CLI): facing the end point
    // of its own line, the reference ends inside the excluded disc.
    std::fs::write(
        p.join("d2_facing.toml"),
        d2.replace(
            "heading = { kind = \"constant\", angle = 1.5707963267948966 }",
            "heading = { kind = \"facing\", point = [2.2, 0.8] }",
        )
        .replace("duration = 50.0", "duration = 42.0"),
    )
    .unwrap();
    let out = tandem_in(&cwd, &["run", p.join("d2_facing.toml").to_str().unwrap(), "--quiet"]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("persistent safe stop"), "{stderr}");
    let json = summary_json(&cwd.join("out/d2_facing"));
    assert!(json["error"].as_str().unwrap().contains("persistent safe stop"));
    assert!(json["error_time"].as_f64().unwrap() < 41.0);
    assert_eq!(
        files_under(&cwd.join("out")).len(),
        tandem::report::RUN_FILES.len(),
        "{:?}",
        files_under(&cwd)
    );
    assert_eq!(
        std::fs::read_dir(&cwd).unwrap().count(),
        1,
        "only out/ in the working folder"
    );

    // `tandem compare`: the QP side (velocity bounds) cannot follow a 10 m/s
    // line and diverges; the pseudo-inverse side completes. Exit code 1, the
    // table says which side failed.
    edit(
        &p.join("g0_blackboard.toml"),
        "end = [3.2, 0.8, 0.0]",
        "end = [100.2, 0.8, 0.0]",
    );
    edit(&p.join("g0_blackboard.toml"), "duration = 20.0", "duration = 10.0");
    edit(&p.join("g0_blackboard.toml"), "duration = 24.0", "duration = 12.0");
    let out = tandem_in(&cwd, &["compare", p.join("g0_blackboard.toml").to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let table = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("qp: ") && stderr.contains("diverging"), "{stderr}");
    let run_line = table.lines().find(|l| l.starts_with("| run |")).unwrap();
    assert!(
        run_line.contains("completed") && run_line.contains("**failed**"),
        "{table}"
    );
    let md = std::fs::read_to_string(cwd.join("out/g0_blackboard-compare/comparison.md")).unwrap();
    assert!(md.contains("**failed**"));
}

#[test]
fn summaries_are_nan_aware_and_online_equals_offline() {
    use tandem::sim::{Summary, SummaryAccumulator};
    let s = scenario("g2_obstacle.toml");
    let rows = run_scenario(&s);
    let offline = Summary::from_rows(&s.name, "pinv", &s.task, &rows, None);
    let mut acc = SummaryAccumulator::new(&s.task);
    rows.iter().for_each(|r| acc.push(r));
    assert_eq!(acc.finish(&s.name, "pinv", None, s.simulation.dt), offline);
    // Percentiles to 0.1 % of the exact order statistics, maxima exact.
    let mut t: Vec<f64> = rows.iter().map(|r| r.cycle_us).collect();
    t.sort_by(f64::total_cmp);
    let exact = t[((t.len() - 1) as f64 * 0.5).round() as usize];
    assert!((offline.cycle_time_us.median / exact - 1.0).abs() < 1e-3);
    assert_eq!(offline.cycle_time_us.max, *t.last().unwrap());
    // A NaN error is reported as NaN, not as 0.
    let mut bad = rows[..10].to_vec();
    bad[3].error_norm = f64::NAN;
    let sum = Summary::from_rows(&s.name, "pinv", &s.task, &bad, None);
    assert!(sum.tracking_error_max.is_nan());
    let json = serde_json::to_value(&sum).unwrap();
    assert!(
        json["tracking_error_max"].is_null(),
        "NaN is written as null, never as 0"
    );
}

#[test]
fn outputs_stay_in_their_folder_and_are_not_overwritten_silently() {
    assert_eq!(tandem::report::sanitize_name("../x"), "_x");
    assert_eq!(tandem::report::sanitize_name("/tmp/x"), "_tmp_x");
    assert_eq!(tandem::report::sanitize_name(".."), "scenario");
    let root = problems_copy("outputs");
    let p = root.join("problems");
    let cwd = root.join("cwd");
    std::fs::create_dir_all(&cwd).unwrap();
    let g0 = p.join("g0_blackboard.toml");
    edit(&g0, "duration = 24.0", "duration = 0.5");
    let escape = root.join("escaped");
    for (i, name) in ["../x", escape.to_str().unwrap(), "a/../../y"].iter().enumerate() {
        let file = p.join(format!("named{i}.toml"));
        std::fs::write(
            &file,
            std::fs::read_to_string(&g0)
                .unwrap()
                .replace("name = \"g0_blackboard\"", &format!("name = {name:?}")),
        )
        .unwrap();
        let out = tandem_in(&cwd, &["run", file.to_str().unwrap(), "--quiet"]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    }
    // Everything went under cwd/out/, one sanitised folder per name.
    let mut dirs: Vec<String> = std::fs::read_dir(cwd.join("out"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    dirs.sort();
    assert_eq!(dirs.len(), 3, "{dirs:?}");
    assert!(
        dirs.contains(&"_x".to_string()) && dirs.iter().all(|d| !d.starts_with('.')),
        "{dirs:?}"
    );
    assert_eq!(
        std::fs::read_dir(&cwd).unwrap().count(),
        1,
        "only out/ in the working folder"
    );
    assert!(!root.join("x").exists() && !escape.exists() && !root.join("y").exists());

    // An existing non-empty folder is refused; --force rewrites the run's
    // files and leaves the others.
    let dir = cwd.join("out/g0_blackboard");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("trajectory.csv"), "stale\n").unwrap();
    std::fs::write(dir.join("notes.txt"), "mine\n").unwrap();
    let out = tandem_in(&cwd, &["run", g0.to_str().unwrap(), "--quiet"]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("cannot write") && stderr.contains("--force"),
        "{stderr}"
    );
    assert_eq!(std::fs::read_to_string(dir.join("trajectory.csv")).unwrap(), "stale\n");
    let out = tandem_in(&cwd, &["run", g0.to_str().unwrap(), "--quiet", "--force"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        std::fs::read_to_string(dir.join("trajectory.csv"))
            .unwrap()
            .starts_with("t,")
    );
    assert_eq!(std::fs::read_to_string(dir.join("notes.txt")).unwrap(), "mine\n");
    let out = tandem_in(&cwd, &["compare", g0.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = tandem_in(&cwd, &["compare", g0.to_str().unwrap()]);
    assert_eq!(
        out.status.code(),
        Some(1),
        "a second compare into the same folder is refused"
    );
    let out = tandem_in(&cwd, &["compare", g0.to_str().unwrap(), "--force"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));

    // A folder that cannot be created: "cannot write", exit 1.
    let blocker = cwd.join("blocker");
    std::fs::write(&blocker, "a file").unwrap();
    let target = blocker.join("sub");
    let out = tandem_in(
        &cwd,
        &[
            "run",
            g0.to_str().unwrap(),
            "--quiet",
            "--out",
            target.to_str().unwrap(),
        ],
    );
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("cannot write") && stderr.contains("blocker"),
        "{stderr}"
    );

    // A robot path that does not exist is an error, never the built-in robot
    // of the same stem.
    edit(&g0, "robots/pmm2r.toml", "no/such/dir/frankie.toml");
    let out = tandem_in(&cwd, &["run", g0.to_str().unwrap(), "--quiet", "--force"]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("no/such/dir/frankie.toml") && stderr.contains("cannot read"),
        "{stderr}"
    );
    let out = tandem_in(&cwd, &["inspect", "no/such/dir/frankie.toml"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(tandem_in(&cwd, &["inspect", "frankie"]).status.success());
}

#[test]
fn no_panic_whatever_the_input() {
    let root = problems_copy("no-panic");
    let p = root.join("problems");
    let cwd = root.join("cwd");
    std::fs::create_dir_all(&cwd).unwrap();
    // Sizes that make parry's penetration query panic are refused at load
    // (exit 1, not a panic's 101).
    edit(&p.join("g2_obstacle.toml"), "radius = 0.1", "radius = 1e200");
    let out = tandem_in(&cwd, &["run", p.join("g2_obstacle.toml").to_str().unwrap(), "--quiet"]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("obstacles[0].radius") && stderr.contains("at most 100"),
        "{stderr}"
    );
    assert!(files_under(&cwd).is_empty());
    // Every shape at the largest accepted size, on the robot and beside it,
    // runs.
    let g2 = std::fs::read_to_string(problems_dir().join("../g2_obstacle.toml")).unwrap();
    let m = tandem::problem::MAX_OBSTACLE_SIZE;
    for shape in [
        format!("shape = \"ball\"\nradius = {m:.1}"),
        format!("shape = \"cuboid\"\nhalf_extents = [{m:.1}, {m:.1}, {m:.1}]"),
        format!("shape = \"capsule\"\nradius = {m:.1}\nheight = {m:.1}"),
        format!("shape = \"cylinder\"\nradius = {m:.1}\nheight = {m:.1}"),
    ] {
        for xyz in ["[0.0, 0.0, 0.0]", "[0.3, 0.0, 0.1]", "[1000.0, -1000.0, 1000.0]"] {
            let text = g2
                .replace("shape = \"cylinder\"\nradius = 0.1\nheight = 2.0", &shape)
                .replace("xyz = [1.5, -0.25, 0.0]", &format!("xyz = {xyz}"))
                .replace("duration = 24.0", "duration = 0.1");
            let s = Scenario::from_toml_str(&text, &problems_dir().join(".."), Path::new("<t>"), "t").unwrap();
            let mut c = s.controller().unwrap();
            let mut mon = s.monitor().unwrap();
            tandem::sim::simulate(
                c.as_mut(),
                &mut s.reference.clone(),
                &mut mon,
                &s.q0,
                &s.simulation,
                &mut |_| {},
            )
            .unwrap();
        }
    }
    // `tandem bench` sizes are checked before anything is allocated.
    for args in [
        ["bench", "pmm2r", "--obstacles", "18446744073709551615"],
        ["bench", "pmm2r", "--cycles", "1000000000000"],
    ] {
        let out = tandem_in(&cwd, &args);
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(args[2]) && stderr.contains("at most"), "{stderr}");
    }
}

#[test]
fn default_bounds_keep_commands_finite_and_small() {
    // The G2 disc moved onto the robot's start: the obstacle potential's
    // gradient is huge, the default bound on ‖g‖ (10) keeps every step small
    // (without it the robot moved 84 km in one RK4 step).
    let text = std::fs::read_to_string(problems_dir().join("../g2_obstacle.toml"))
        .unwrap()
        .replace("xyz = [1.5, -0.25, 0.0]", "xyz = [0.0, 0.0, 0.0]");
    let s = Scenario::from_toml_str(&text, &problems_dir().join(".."), Path::new("<t>"), "t").unwrap();
    assert_eq!(
        tandem::control::PinvSettings::default().null_space_norm_max,
        tandem::control::PinvSettings::DEFAULT_NULL_SPACE_NORM_MAX
    );
    let rows = run_scenario(&s);
    let step = rows
        .windows(2)
        .map(|w| ((w[1].q[0] - w[0].q[0]).powi(2) + (w[1].q[1] - w[0].q[1]).powi(2)).sqrt())
        .fold(0.0, f64::max);
    assert!(step < 0.1, "largest platform step {step} m");
    let umax = rows
        .iter()
        .flat_map(|r| r.u.iter().map(|v| v.abs()))
        .fold(0.0, f64::max);
    assert!(umax < 20.0, "largest command {umax}");
    // `null_space_norm_max = inf` still removes the bound.
    let unbounded = text.replace("kind = \"pinv\"", "kind = \"pinv\"\nnull_space_norm_max = inf");
    let s = Scenario::from_toml_str(&unbounded, &problems_dir().join(".."), Path::new("<t>"), "t").unwrap();
    assert!(s.pinv_controller().is_ok());
}

/// G0 with the linear time law: the line starts at t = 0 with its full
/// velocity.
fn g0_linear(integrator: &str, dt: f64) -> Scenario {
    let text = std::fs::read_to_string(problems_dir().join("../g0_blackboard.toml"))
        .unwrap()
        .replace("time_law = \"quintic\"", "time_law = \"linear\"")
        .replace("integrator = \"rk4\"", &format!("integrator = \"{integrator}\""))
        .replace("dt = 0.01", &format!("dt = {dt}"))
        .replace("duration = 24.0", "duration = 5.0");
    Scenario::from_toml_str(&text, &problems_dir().join(".."), Path::new("<g0-linear>"), "g0").unwrap()
}

fn task_errors(rows: &[tandem::sim::LogRow]) -> Vec<[f64; 2]> {
    rows.iter()
        .map(|r| [r.xi_ref[0] - r.xi[0], r.xi_ref[1] - r.xi[1]])
        .collect()
}

#[test]
fn the_linear_time_law_has_its_velocity_at_both_ends() {
    use tandem::trajectory::TimeLaw;
    assert_eq!(TimeLaw::Linear.eval(0.0), (0.0, 1.0));
    assert_eq!(TimeLaw::Linear.eval(1.0), (1.0, 1.0));
    assert_eq!(TimeLaw::Linear.eval(-1e-12), (0.0, 0.0));
    assert_eq!(TimeLaw::Linear.eval(1.0 + 1e-12), (1.0, 0.0));
    assert_eq!(TimeLaw::Quintic.eval(0.0), (0.0, 0.0));
    assert_eq!(TimeLaw::Quintic.eval(1.0), (1.0, 0.0));

    // RK4 (law re-evaluated at every stage): e(t) = e^{−Wt} e(0) to 1e−9
    // from the first step on.
    let s = g0_linear("rk4", 0.01);
    let rows = run_scenario(&s);
    let e = task_errors(&rows);
    assert!(e[0][1].abs() > 0.09, "G0 starts with an error");
    for (r, ek) in rows.iter().zip(&e) {
        let decay = (-2.0 * r.t).exp();
        let dev = (0..2).map(|i| (ek[i] - decay * e[0][i]).abs()).fold(0.0, f64::max);
        assert!(dev <= 1e-9, "t = {}: ‖e − e^(−2t)e(0)‖ = {dev:e}", r.t);
    }

    // ZOH: the command held over a step is the one at its start, so the
    // error follows e^{−Wt} only to the hold's O(W dt) (2e−5 m here). The
    // first instant must already carry the line's feed-forward: the run is
    // the same as with a line that started 1 s earlier and passes through
    // the same points at the same times.
    for integrator in ["zoh", "rk4"] {
        let s = g0_linear(integrator, 0.01);
        let rows = run_scenario(&s);
        let mut earlier = s.clone();
        let v = nalgebra::Vector3::new(3.0 / 20.0, 0.0, 0.0);
        earlier.reference.position = tandem::trajectory::PositionPath::Line {
            start: nalgebra::Vector3::new(0.2, 0.8, 0.0) - v,
            end: nalgebra::Vector3::new(3.2, 0.8, 0.0),
            start_time: -1.0,
            duration: 21.0,
            time_law: TimeLaw::Linear,
        };
        let shifted = run_scenario(&earlier);
        let dev = rows
            .iter()
            .zip(&shifted)
            .flat_map(|(a, b)| a.q.iter().zip(&b.q).map(|(x, y)| (x - y).abs()))
            .fold(0.0, f64::max);
        assert!(
            dev < 1e-12,
            "{integrator}: the run differs by {dev:e} from the earlier-started line"
        );
        let (e, e1) = (task_errors(&rows), rows[1].t);
        let first = (e[1][1] - (-2.0 * e1).exp() * e[0][1]).abs();
        assert!(first < 2e-5, "{integrator}: first step deviates by {first:e}");
    }
}

#[test]
fn a_long_run_is_streamed_in_bounded_memory() {
    // 10⁵ steps of G0 (ZOH): every row reaches the CSV, none is kept in
    // memory, the figures are drawn from a bounded, evenly spaced subset.
    let text = std::fs::read_to_string(problems_dir().join("../g0_blackboard.toml"))
        .unwrap()
        .replace("duration = 24.0", "duration = 1000.0")
        .replace("integrator = \"rk4\"", "integrator = \"zoh\"");
    let s = Scenario::from_toml_str(&text, &problems_dir().join(".."), Path::new("<t>"), "t").unwrap();
    let dir = std::env::temp_dir().join(format!("tandem-integrity-{}-long", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let report = tandem::report::run_to_dir(&s, &dir, false).unwrap();
    assert!(report.outcome.error.is_none());
    assert_eq!(report.summary.steps, 100_001);
    assert!(report.outcome.rows.is_empty());
    let kept = &report.figure_rows;
    let cap = tandem::report::Decimator::CAP;
    assert!(
        kept.len() >= cap && kept.len() <= 2 * cap + 1,
        "{} figure rows",
        kept.len()
    );
    assert_eq!(kept.last().unwrap().t, 1000.0);
    let gaps: Vec<f64> = kept.windows(2).map(|w| w[1].t - w[0].t).collect();
    assert!(
        gaps[..gaps.len() - 1].windows(2).all(|g| (g[0] - g[1]).abs() < 1e-9),
        "evenly spaced"
    );
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    assert_eq!(csv.lines().count(), 100_002);
    for fig in ["topview.svg", "timeplots.svg"] {
        let n = std::fs::metadata(dir.join(fig)).unwrap().len();
        assert!(n < 1_000_000, "{fig}: {n} bytes");
    }
    // The same summary as from every row in memory.
    let mut c = s.controller().unwrap();
    let mut m = s.monitor().unwrap();
    let rows = tandem::sim::simulate(
        c.as_mut(),
        &mut s.reference.clone(),
        &mut m,
        &s.q0,
        &s.simulation,
        &mut |_| {},
    )
    .unwrap()
    .rows;
    let offline = tandem::sim::Summary::from_rows(&s.name, "pinv", &s.task, &rows, None);
    let (mut a, mut b) = (offline, report.summary.clone());
    // Wall-clock times differ from run to run.
    a.cycle_time_us = b.cycle_time_us.clone();
    a.solver_cycle_time_us = b.solver_cycle_time_us.clone();
    b.controller = a.controller.clone();
    assert_eq!(a, b);
}
