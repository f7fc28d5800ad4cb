//! The constraint-violation campaign (`tandem stress`): random closed loops
//! on the four shipped robots, every certified cycle checked against rows
//! built independently of the QP, and the checker itself shown to catch a
//! controller that breaks its rows; the box-face family (box platforms
//! against tables, walls, corners and gaps, under tasks that turn them) on
//! the box robots.

mod common;

use common::*;
use tandem::collision::CollisionWorld;
use tandem::control::{Command, ControlStatus, Controller, Target};
use tandem::stress::{
    CampaignOptions, Family, StressReport, StressRobot, case_scenario, check_run, draw_box_face_case, draw_case,
    run_campaign, run_case,
};

/// Runs per robot: 4 × 520 = 2080 closed loops.
const RUNS: usize = 520;

#[test]
fn campaign_of_random_closed_loops_finds_no_violation() {
    let mut reports = Vec::new();
    for name in ["pmm2r", "frankie", "omni_panda", "car_panda"] {
        let robot = StressRobot::load(name).unwrap();
        let opts = CampaignOptions {
            runs: RUNS,
            seed: 2026,
            ..Default::default()
        };
        let report = run_campaign(&robot, &opts).unwrap();
        eprintln!("{}", report.table());
        assert_eq!(report.runs, RUNS);
        assert!(report.panics.is_empty(), "{name}: panics {:?}", report.panics);
        assert!(report.build_errors.is_empty(), "{name}: {:?}", report.build_errors);
        assert!(
            report.violations.is_empty(),
            "{name}: violations {:?}, worst {:#?}",
            report.violations,
            report.worst
        );
        reports.push(report);
    }
    let all = StressReport::merge(reports).unwrap();
    assert_eq!(all.runs, 4 * RUNS);
    assert!(all.clean());
    // The campaign exercises what it claims to: certified QP cycles, the
    // fallbacks, the other laws.
    for status in ["solved", "exact", "fallback_soft_task", "fallback_box_only"] {
        assert!(
            all.status_counts.get(status).copied().unwrap_or(0) > 100,
            "{status}: {:?}",
            all.status_counts
        );
    }
    assert!(
        all.evaluations > all.cycles,
        "RK4 runs evaluate the law four times a step"
    );
    // Every law runs, most runs to the end; the QP, whose commands are
    // bounded, never stops early. The others may: 30 % of the targets are
    // out of reach, and the undamped laws then drive the arm to its
    // singularity, where a run diverges and fails as it should (measured:
    // 19 of 134 decomposed runs at this seed).
    for law in ["pinv", "qp", "decomposed"] {
        let runs = all.runs_by_law.get(law).copied().unwrap_or(0);
        let stopped = all.stopped_by_law.get(law).copied().unwrap_or(0);
        assert!(
            runs >= 100 && stopped * 4 < runs,
            "{law}: {runs} runs, {stopped} stopped early"
        );
    }
    assert_eq!(all.stopped_by_law.get("qp"), None, "{:?}", all.stopped);
}

#[test]
fn drawn_cases_cover_every_kind_of_run() {
    // Over 400 seeds on a unicycle robot, every option of the generator
    // occurs; a case is a deterministic function of its seed.
    let robot = StressRobot::load("frankie").unwrap();
    let descriptions: Vec<String> = (0..400)
        .map(|i| draw_case(&robot, tandem::stress::run_seed(5, i)).unwrap().description)
        .collect();
    for needle in [
        "pinv",
        "qp, hard",
        "qp, soft",
        "decomposed",
        "clarabel",
        "active_set",
        "accel",
        "joint dampers",
        "obstacle dampers",
        "2 closest pairs",
        "rk4",
        "zoh",
        "overlapping",
        "moving",
        "unreachable",
        "outside the joint limits",
    ] {
        let n = descriptions.iter().filter(|d| d.contains(needle)).count();
        assert!(n >= 5, "'{needle}' in {n} of 400 cases");
    }
    let a = draw_case(&robot, 77).unwrap();
    assert_eq!(a, draw_case(&robot, 77).unwrap());
    assert_ne!(a.scenario, draw_case(&robot, 78).unwrap().scenario);
}

/// Labels every command of another law `solved`: its rows break, and the
/// status lies about it.
struct Lying<'a> {
    inner: &'a mut dyn Controller,
    cmd: Option<Command>,
}

impl Controller for Lying<'_> {
    fn name(&self) -> &str {
        "qp"
    }
    fn robot(&self) -> &tandem::MobileManipulator {
        self.inner.robot()
    }
    fn control(&mut self, q: &[f64], target: &Target) -> tandem::Result<&Command> {
        let mut cmd = self.inner.control(q, target)?.clone();
        cmd.status = ControlStatus::Solved;
        Ok(self.cmd.insert(cmd))
    }
    fn commit(&mut self, u: &[f64]) {
        self.inner.commit(u);
    }
    fn step(&mut self, q: &[f64], target: &Target) -> tandem::Result<&Command> {
        let u = self.control(q, target)?.u.clone();
        self.commit(&u);
        Ok(self.cmd.as_ref().expect("control sets the command"))
    }
    fn world(&self) -> &CollisionWorld {
        self.inner.world()
    }
    fn world_mut(&mut self) -> &mut CollisionWorld {
        self.inner.world_mut()
    }
}

#[test]
fn the_checks_catch_a_controller_that_breaks_its_rows() {
    // S1: the QP keeps clear of the table; the pseudo-inverse law, whose
    // commands are here passed off as the QP's, drives the base into it.
    // With an acceleration limit added, its command changes break that too.
    let mut s = scenario("s1_whiteboard_qp.toml");
    s.controller.qp_mut().unwrap().acceleration_max = Some(tandem::problem::Gain::Scalar(2.0));
    let mut honest = s.qp_controller().unwrap();
    let clean = check_run(&s, &mut honest, None).unwrap();
    assert!(clean.violations.is_empty(), "{:?}", clean.violations.first());
    let mut pinv = s.pinv_controller().unwrap();
    let mut lying = Lying {
        inner: &mut pinv,
        cmd: None,
    };
    let found = check_run(&s, &mut lying, None).unwrap();
    let mut kinds: Vec<&str> = found.violations.iter().map(|v| v.kind.as_str()).collect();
    kinds.sort_unstable();
    kinds.dedup();
    for kind in ["acceleration", "obstacles", "distance_after_step"] {
        assert!(kinds.contains(&kind), "{kind} not caught (caught: {kinds:?})");
    }
}

#[test]
fn stress_command_shards_merge_and_replay() {
    let dir = std::env::temp_dir().join(format!("tandem-stress-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let tandem = env!("CARGO_BIN_EXE_tandem");
    let run = |args: &[&str]| std::process::Command::new(tandem).args(args).output().unwrap();
    let mut files = Vec::new();
    for k in 0..2 {
        let out_dir = dir.join(format!("shard{k}"));
        let shard = format!("{k}/2");
        let out = run(&[
            "stress",
            "pmm2r",
            "--runs",
            "30",
            "--seed",
            "9",
            "--jobs",
            "1",
            "--shard",
            &shard,
            "--out",
            out_dir.to_str().unwrap(),
        ]);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
        assert!(
            stdout.contains("violations by kind") && stdout.contains("solved"),
            "{stdout}"
        );
        files.push(out_dir.join("stress.json"));
    }
    let merged_dir = dir.join("merged");
    let out = run(&[
        "stress",
        "--merge",
        files[0].to_str().unwrap(),
        files[1].to_str().unwrap(),
        "--out",
        merged_dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // The same shard twice would count its runs twice.
    let twice = run(&[
        "stress",
        "--merge",
        files[0].to_str().unwrap(),
        files[0].to_str().unwrap(),
    ]);
    assert!(!twice.status.success() && String::from_utf8_lossy(&twice.stderr).contains("twice"));
    let merged: StressReport =
        serde_json::from_str(&std::fs::read_to_string(merged_dir.join("stress.json")).unwrap()).unwrap();
    // The two shards are the 30-run campaign, run in one piece here.
    let whole = run_campaign(
        &StressRobot::load("pmm2r").unwrap(),
        &CampaignOptions {
            runs: 30,
            seed: 9,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(merged.runs, 30);
    assert_eq!(merged.cycles, whole.cycles);
    assert_eq!(merged.status_counts, whole.status_counts);
    // Replay one seed: its folder holds a scenario that `tandem run` takes.
    let seed = merged.status_seeds["solved"].to_string();
    let replay_dir = dir.join("replay");
    let out = run(&[
        "stress",
        "pmm2r",
        "--replay",
        &seed,
        "--out",
        replay_dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for f in [
        "scenario.toml",
        "trajectory.csv",
        "summary.json",
        "violations.json",
        "topview.svg",
    ] {
        assert!(replay_dir.join(f).exists(), "{f}");
    }
    let again = run(&[
        "run",
        replay_dir.join("scenario.toml").to_str().unwrap(),
        "--out",
        dir.join("rerun").to_str().unwrap(),
        "--quiet",
    ]);
    assert!(again.status.success(), "{}", String::from_utf8_lossy(&again.stderr));
    // Bad arguments fail with a message.
    for args in [
        &["stress", "pmm2r", "--shard", "2/2"][..],
        &["stress", "pmm2r", "--runs", "0"][..],
        &["stress"][..],
        &["stress", "no-such-robot"][..],
    ] {
        let out = run(args);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(!out.stderr.is_empty(), "{args:?}: no message");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The robots with a box platform: Frankie (built in, and from its URDF) and
/// the Panda on an omnidirectional box base.
const BOX_ROBOTS: [&str; 3] = [
    "frankie",
    "problems/robots/frankie_urdf.toml",
    "problems/robots/omni_box.toml",
];

/// Box-face runs per robot: 3 × 680 = 2040 closed loops, of 4 s each here
/// (drawn 4–6 s long) to keep the test's time bounded.
const BOX_FACE_RUNS: usize = 680;

fn box_robot(spec: &str) -> StressRobot {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(spec);
    let spec = if path.is_file() {
        path.to_string_lossy().into_owned()
    } else {
        spec.to_string()
    };
    StressRobot::load(&spec).unwrap()
}

#[test]
fn box_face_campaign_keeps_the_distance() {
    // The situations in which a box platform turning or sliding against a
    // large cuboid used to sink into it with every step labelled `solved`:
    // no certified step may lose the stopping distance, however slowly.
    let started = std::time::Instant::now();
    let mut reports = Vec::new();
    // A seed of its own per robot: Frankie and its URDF twin would
    // otherwise run the same cases.
    for (seed, name) in (2027..).zip(BOX_ROBOTS) {
        let robot = box_robot(name);
        let opts = CampaignOptions {
            runs: BOX_FACE_RUNS,
            seed,
            family: Family::BoxFace,
            max_duration: Some(4.0),
            ..Default::default()
        };
        let report = run_campaign(&robot, &opts).unwrap();
        eprintln!("{}", report.table());
        assert_eq!(report.runs, BOX_FACE_RUNS);
        reports.push(report);
    }
    let all = StressReport::merge(reports).unwrap();
    eprintln!("box-face campaign: {:.1} s", started.elapsed().as_secs_f64());
    assert_eq!(all.runs, 3 * BOX_FACE_RUNS);
    assert!(all.panics.is_empty(), "panics {:?}", all.panics);
    assert!(all.build_errors.is_empty(), "build errors {:?}", all.build_errors);
    assert!(all.violations.is_empty(), "{}", all.table());
    assert!(all.clean());
    assert_eq!(all.families, ["box-face"]);
    // Every run is a QP run of at least 4 s that goes to its end, most of
    // its cycles certified.
    assert_eq!(all.runs_by_law.get("qp"), Some(&all.runs));
    assert_eq!(all.cycles, all.runs * 401);
    assert!(all.stopped.is_empty(), "{:?}", all.stopped);
    let solved = all.status_counts.get("solved").copied().unwrap_or(0);
    assert!(2 * solved > all.cycles, "{:?}", all.status_counts);
}

#[test]
fn box_face_draws_are_deterministic_and_their_cases_run() {
    // Every robot takes the family (a cylinder platform, a car, a planar
    // arm too: the draw tests the shape the robot has); a case is a
    // deterministic function of its seed, loads, and starts its platform
    // near a face: outside the obstacles, mostly within the influence
    // distance.
    let mut descriptions = Vec::new();
    for name in BOX_ROBOTS.iter().chain(&["pmm2r", "car_panda", "omni_panda"]) {
        let robot = box_robot(name);
        let mut near = 0;
        for i in 0..60 {
            let seed = tandem::stress::run_seed(5, i);
            let case = draw_box_face_case(&robot, seed).unwrap();
            assert_eq!(case, draw_box_face_case(&robot, seed).unwrap());
            assert_eq!(case, Family::BoxFace.draw(&robot, seed).unwrap());
            let s = case_scenario(&case).unwrap_or_else(|e| panic!("{name} seed {seed}: {e}\n{}", case.scenario));
            assert!(s.simulation.duration >= 4.0 && s.simulation.duration <= 6.0);
            assert!(!s.obstacles.is_empty());
            let o = s.qp_settings().unwrap().obstacles.expect("obstacle dampers");
            assert!((0.2..=0.4).contains(&o.influence) && (0.02..=0.06).contains(&o.stopping));
            let mut world = CollisionWorld::new(&s.robot, s.obstacles.clone()).unwrap();
            let mut kin = tandem::Kinematics::new(&s.robot);
            kin.update(&s.q0).unwrap();
            world.update(&kin).unwrap();
            // Every obstacle (both walls of a corner, both tables of a
            // gap) starts near the platform, none overlaps it.
            let mut platform = f64::INFINITY;
            for k in 0..s.obstacles.len() {
                let d = world
                    .reports()
                    .iter()
                    .filter(|r| {
                        world.bodies()[r.robot_body].body == tandem::kinematics::Body::Platform
                            && r.target == tandem::collision::PairTarget::Obstacle(k)
                    })
                    .map(|r| r.distance)
                    .fold(f64::INFINITY, f64::min);
                assert!(
                    d > 0.0 && d < o.influence + 0.4,
                    "{name} seed {seed}: the platform starts {d} m from obstacle {k}\n{}",
                    case.scenario
                );
                platform = platform.min(d);
            }
            near += usize::from(platform < o.influence);
            descriptions.push(case.description);
        }
        assert!(near >= 30, "{name}: {near} of 60 platforms start within d_i");
        assert_ne!(
            draw_box_face_case(&robot, 1).unwrap().scenario,
            draw_box_face_case(&robot, 2).unwrap().scenario
        );
        // The mixed family is the one of draw_case, seed for seed.
        assert_eq!(draw_case(&robot, 77).unwrap(), Family::Mixed.draw(&robot, 77).unwrap());
        // A few cases run to their end.
        for seed in [3, 4] {
            let case = draw_box_face_case(&robot, seed).unwrap();
            let r = run_case(&robot, &case);
            assert!(
                r.panicked.is_none() && r.build_error.is_none(),
                "{name} seed {seed}: {r:?}"
            );
            assert!(r.cycles >= 401 && r.stopped.is_none(), "{name} seed {seed}: {r:?}");
        }
    }
    for needle in [
        "table",
        "wall",
        "corner",
        "gap",
        "facing the face",
        "side to the face",
        "corner to the face",
        "aligned with the gap",
        "across the gap",
        "start below d_s",
        "start beyond d_i",
        "planner (pose)",
        "planner (heading)",
        "platform_pose (heading)",
        "platform_pose (pose)",
        "posture",
        "moving",
        "point",
        "line",
        "soft",
        "hard",
        "clarabel",
        "active_set",
        "rk4",
        "zoh",
    ] {
        let n = descriptions.iter().filter(|d| d.contains(needle)).count();
        assert!(n >= 5, "'{needle}' in {n} of {} cases", descriptions.len());
    }
}

#[test]
fn stress_command_takes_the_box_face_family() {
    let dir = std::env::temp_dir().join(format!("tandem-stress-box-face-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let tandem = env!("CARGO_BIN_EXE_tandem");
    let run = |args: &[&str]| std::process::Command::new(tandem).args(args).output().unwrap();
    let help = run(&["stress", "--help"]);
    let text = String::from_utf8_lossy(&help.stdout);
    assert!(
        help.status.success() && text.contains("--family") && text.contains("box-face"),
        "{text}"
    );
    let out = run(&[
        "stress",
        "frankie",
        "--family",
        "box-face",
        "--runs",
        "4",
        "--seed",
        "3",
        "--out",
        dir.join("campaign").to_str().unwrap(),
    ]);
    // (Exit status 1 only for violations, which the campaign test reports.)
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success() || stderr.contains("violations"),
        "{stdout}{stderr}"
    );
    assert!(stdout.contains("family box-face"), "{stdout}");
    let report: StressReport =
        serde_json::from_str(&std::fs::read_to_string(dir.join("campaign/stress.json")).unwrap()).unwrap();
    assert_eq!(report.families, ["box-face"]);
    // The replay of a box-face seed is that run, which `tandem run` takes.
    let seed = report.status_seeds["solved"];
    let replay_dir = dir.join("replay");
    let out = run(&[
        "stress",
        "frankie",
        "--family",
        "box-face",
        "--replay",
        &seed.to_string(),
        "--out",
        replay_dir.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success() || stderr.contains("violations"), "{stderr}");
    let scenario = std::fs::read_to_string(replay_dir.join("scenario.toml")).unwrap();
    let robot = StressRobot::load("frankie").unwrap();
    assert_eq!(scenario, draw_box_face_case(&robot, seed).unwrap().scenario);
    let again = run(&[
        "run",
        replay_dir.join("scenario.toml").to_str().unwrap(),
        "--out",
        dir.join("rerun").to_str().unwrap(),
        "--quiet",
    ]);
    assert!(again.status.success(), "{}", String::from_utf8_lossy(&again.stderr));
    // A mixed and a box-face campaign of the same robot and seed merge.
    let mixed = run(&[
        "stress",
        "frankie",
        "--runs",
        "4",
        "--seed",
        "3",
        "--out",
        dir.join("mixed").to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&mixed.stderr);
    assert!(mixed.status.success() || stderr.contains("violations"), "{stderr}");
    let merged = run(&[
        "stress",
        "--merge",
        dir.join("campaign/stress.json").to_str().unwrap(),
        dir.join("mixed/stress.json").to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&merged.stderr);
    assert!(merged.status.success() || stderr.contains("violations"), "{stderr}");
    assert!(String::from_utf8_lossy(&merged.stdout).contains("family box-face, mixed"));
    let bad = run(&["stress", "frankie", "--family", "no-such-family"]);
    assert!(!bad.status.success() && !bad.stderr.is_empty());
    let _ = std::fs::remove_dir_all(&dir);
}
