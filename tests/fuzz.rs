//! Fuzzing the loaders and the first cycles: the shipped scenario, robot
//! and URDF files are mutated (numbers replaced by extreme or non-finite
//! values, keys added, dropped or renamed, kinds swapped, lines deleted,
//! duplicated or swapped, files truncated), then loaded, built and run for
//! a few cycles. Errors are expected; a panic is a failure.
//!
//! The suite runs a CI-sized slice (`TANDEM_FUZZ_CASES`, default 1000 cases,
//! about 10 s in release). The dedicated run is the ignored test:
//!
//! ```sh
//! TANDEM_FUZZ_CASES=100000 cargo test --release --test fuzz -- --ignored
//! ```

mod common;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use common::*;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestCaseError, TestRunner};

/// Values a number is replaced with (TOML spelling; URDF uses the same
/// except for the integer that TOML cannot hold).
const VALUES: &[&str] = &[
    "0",
    "-0.0",
    "1",
    "-1",
    "0.5",
    "-3.5",
    "2.5",
    "100",
    "1e3",
    "-1e3",
    "1e308",
    "-1e308",
    "1e-308",
    "1e200",
    "-1e200",
    "3.0e10",
    "nan",
    "inf",
    "-inf",
    "18446744073709551615",
    "1e-12",
    "7",
];

/// Lines inserted into a TOML file (each belongs to some table of some
/// file; most are foreign where they land).
const LINES: &[&str] = &[
    "eps1 = 0.1",
    "eps2 = 0.3",
    "slack_weight = 1e6",
    "task = \"soft\"",
    "max_rows = 0",
    "max_rows = 1",
    "half_extents = [1.0, 1.0, 1.0]",
    "radius = 0.5",
    "height = 1.0",
    "velocity_max = [1.0]",
    "velocity_max = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]",
    "velocity_min = [0.0, 0.0]",
    "weights = [1.0]",
    "null_space_norm_max = 1e-300",
    "pseudo_inverse = \"damped\"",
    "pseudo_inverse = \"adaptive\"",
    "damping = 0.0",
    "heading = { kind = \"facing\", point = [1.2, 0.8] }",
    "heading = { kind = \"tangent\" }",
    "preferred_arm = [0.0]",
    "q_min = [0.0, 0.0]",
    "q_max = [0.0, 0.0]",
    "influence = 0.0",
    "stopping = 1.0",
    "gain = 0.0",
    "gain = [1.0, 2.0]",
    "integrator = \"zoh\"",
    "time_law = \"linear\"",
    "link_radius = 1e3",
    "link_radii = [0.1]",
    "center = [0.0, 0.0, 1e3]",
    "urdf = \"urdf/frankie.urdf\"",
    "base_link = \"panda_link0\"",
    "ee_link = \"panda_hand_tcp\"",
    "robot = \"frankie\"",
    "robot = \"no/such.toml\"",
    "kind = \"qp\"",
    "kind = \"decomposed\"",
    "kind = \"pinv\"",
    "shape = \"convex\"",
    "points = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]",
    "points = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [3.0, 0.0, 0.0]]",
    "points = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]",
    "normal = [0.0, 0.0, 0.0]",
    "normal = [0.0, 0.0, 1.0]",
    "acceleration_max = 0.5",
    "acceleration_max = [0.5]",
    "backend = \"clarabel\"",
    "self_collision = [[\"link1\", \"link2\"]]",
    "self_collision = [[\"platform\", \"platform\"]]",
    "platform_tracker = \"feasible\"",
    "gain_k = [1.0, 1.0, 1.0]",
    "centring_gain = 1.0",
    "alpha0 = 1e308",
    "velocity = [1.0, 0.0, 0.0]",
    "rpy = [0.0, 1.5707963267948966, 0.0]",
    "orientation = { kind = \"slerp\", from = [0.0, 0.0, 0.0], to = [3.0, 0.0, 0.0], duration = 1.0 }",
    "[[obstacles]]\nshape = \"ball\"\nradius = 0.3\nxyz = [0.0, 0.0, 0.0]",
    "[[obstacles]]\nshape = \"half_space\"\nnormal = [0.0, 0.0, 1.0]\nxyz = [0.0, 0.0, -0.1]",
    "[[obstacles]]\nshape = \"cuboid\"\nhalf_extents = [100.0, 100.0, 100.0]",
    "[[controller.criteria]]\nkind = \"obstacle\"\ngain = 1.0\ninfluence_distance = 0.5",
    "[[controller.criteria]]\nkind = \"manipulability\"\ngain = 1e3",
    "[[controller.criteria]]\nkind = \"joint_centering\"\ngain = 1.0",
    "[controller.obstacle_dampers]\ninfluence = 0.3\nstopping = 0.1",
    "[controller.joint_limits]\ninfluence = 0.3\nstopping = 0.05",
    "[collision]\nlink_radius = 0.05",
];

/// Strings swapped for one another where they appear as values.
const KINDS: &[&str] = &[
    "\"pinv\"",
    "\"qp\"",
    "\"decomposed\"",
    "\"ball\"",
    "\"cuboid\"",
    "\"capsule\"",
    "\"cylinder\"",
    "\"convex\"",
    "\"half_space\"",
    "\"unicycle\"",
    "\"omni\"",
    "\"car\"",
    "\"steered\"",
    "\"double_steered\"",
    "\"fixed\"",
    "\"line\"",
    "\"circle\"",
    "\"waypoints\"",
    "\"constant\"",
    "\"pose\"",
    "\"position\"",
    "\"planar\"",
    "\"planar_position\"",
    "\"hard\"",
    "\"soft\"",
    "\"rk4\"",
    "\"zoh\"",
    "\"quintic\"",
    "\"linear\"",
    "\"revolute\"",
    "\"prismatic\"",
    "\"continuous\"",
    "\"fixed\"",
    "\"floating\"",
];

/// Byte ranges of the number literals of a text (outside comments; in a
/// URDF, inside attribute values).
fn numbers(text: &str, urdf: bool) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let (mut i, mut in_str, mut in_comment) = (0, false, false);
    while i < b.len() {
        let c = b[i];
        if c == b'\n' {
            in_comment = false;
            if !urdf {
                in_str = false;
            }
        }
        if in_comment {
            i += 1;
            continue;
        }
        if c == b'"' {
            in_str = !in_str;
            i += 1;
            continue;
        }
        if !urdf && c == b'#' && !in_str {
            in_comment = true;
            i += 1;
            continue;
        }
        let inside = if urdf { in_str } else { !in_str };
        let starts = c.is_ascii_digit()
            || ((c == b'-' || c == b'+' || c == b'.') && i + 1 < b.len() && b[i + 1].is_ascii_digit());
        let boundary = i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_');
        if inside && starts && boundary {
            let mut j = i + 1;
            while j < b.len() && (b[j].is_ascii_digit() || matches!(b[j], b'.' | b'e' | b'E' | b'-' | b'+' | b'_')) {
                j += 1;
            }
            if j >= b.len() || !(b[j].is_ascii_alphabetic() || b[j] == b'_') {
                out.push((i, j));
            }
            i = j;
            continue;
        }
        i += 1;
    }
    out
}

/// One mutation, chosen by `kind` and placed by `at` and `pick`.
fn mutate(text: &str, urdf: bool, kind: u8, at: u32, pick: u32) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let n_lines = lines.len().max(1);
    let line = at as usize % n_lines;
    let join = |v: Vec<&str>| v.join("\n") + "\n";
    match kind % 8 {
        // A number replaced by an extreme or non-finite value.
        0 | 1 => {
            let nums = numbers(text, urdf);
            if nums.is_empty() {
                return text.to_string();
            }
            let (a, b) = nums[at as usize % nums.len()];
            let v = VALUES[pick as usize % VALUES.len()];
            format!("{}{v}{}", &text[..a], &text[b..])
        }
        // A key added (a line of another table or file).
        2 if !urdf => {
            let mut v = lines.clone();
            v.insert(line.min(v.len()), LINES[pick as usize % LINES.len()]);
            join(v)
        }
        // A key renamed (unknown key) or a value kind swapped.
        3 => {
            let mut v: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
            if v.is_empty() {
                return text.to_string();
            }
            if let Some(k) = KINDS.iter().find(|k| v[line].contains(*k)) {
                v[line] = v[line].replacen(k, KINDS[pick as usize % KINDS.len()], 1);
            } else if let Some(eq) = v[line].find(if urdf { "=\"" } else { " =" }) {
                v[line].insert(eq, 'x');
            }
            v.join("\n") + "\n"
        }
        // A line deleted.
        4 => {
            let mut v = lines.clone();
            if !v.is_empty() {
                v.remove(line);
            }
            join(v)
        }
        // A line duplicated.
        5 => {
            let mut v = lines.clone();
            if !v.is_empty() {
                v.insert(line, lines[line]);
            }
            join(v)
        }
        // Two lines swapped.
        6 => {
            let mut v = lines.clone();
            let other = pick as usize % n_lines;
            if !v.is_empty() {
                v.swap(line, other);
            }
            join(v)
        }
        // The file truncated.
        _ => {
            let cut = (at as usize) % (text.len() + 1);
            let cut = (0..=cut).rev().find(|c| text.is_char_boundary(*c)).unwrap_or(0);
            text[..cut].to_string()
        }
    }
}

struct Corpus {
    root: PathBuf,
    scenarios: Vec<PathBuf>,
    originals: std::collections::HashMap<PathBuf, String>,
}

fn corpus(tag: &str) -> Corpus {
    let root = std::env::temp_dir().join(format!("tandem-fuzz-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    copy_tree(&problems_dir().join(".."), &root);
    // A scenario for the URDF robot, so that URDF mutations are reached.
    std::fs::write(
        root.join("zz_urdf_frankie.toml"),
        std::fs::read_to_string(root.join("s1_whiteboard_pinv.toml"))
            .unwrap()
            .replace("robots/frankie.toml", "robots/frankie_urdf.toml"),
    )
    .unwrap();
    let mut scenarios: Vec<PathBuf> = std::fs::read_dir(&root)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    scenarios.sort();
    let mut originals = std::collections::HashMap::new();
    for dir in [root.clone(), root.join("robots"), root.join("robots/urdf")] {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_file() {
                let text = std::fs::read_to_string(&p).unwrap();
                originals.insert(p, text);
            }
        }
    }
    Corpus {
        root,
        scenarios,
        originals,
    }
}

/// The robot file a scenario text names, if it names one.
fn robot_of(text: &str) -> Option<String> {
    text.lines()
        .find_map(|l| l.strip_prefix("robot = \""))
        .and_then(|r| r.split('"').next())
        .map(String::from)
}

/// Loads, builds and runs a few cycles; any error is fine, a panic is not.
/// Cases run, and cases whose files loaded (and so were built and run).
static CASES: AtomicUsize = AtomicUsize::new(0);
static LOADED: AtomicUsize = AtomicUsize::new(0);

fn exercise(scenario: &Path) {
    CASES.fetch_add(1, Ordering::Relaxed);
    let Ok(mut s) = tandem::problem::Scenario::from_file(scenario) else {
        return;
    };
    LOADED.fetch_add(1, Ordering::Relaxed);
    s.simulation.duration = s.simulation.duration.min(4.0 * s.simulation.dt);
    if let Ok(mut c) = s.controller()
        && let Ok(mut m) = s.monitor()
    {
        let _ = tandem::sim::simulate(
            c.as_mut(),
            &mut s.reference.clone(),
            &mut m,
            &s.q0,
            &s.simulation,
            &mut |_| {},
        );
    }
    if s.controller.kind() != tandem::problem::ControllerKind::Decomposed {
        let _ = s.pinv_controller();
        let _ = s.qp_controller();
    }
}

type Edit = (u8, u8, u32, u32);

fn run_cases(cases: u32, tag: &str) {
    let c = corpus(tag);
    let mut runner = TestRunner::new(Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    });
    // One case in five on the URDF robot, so that URDF mutations are frequent.
    let urdf = c
        .scenarios
        .iter()
        .position(|p| p.ends_with("zz_urdf_frankie.toml"))
        .unwrap();
    let pick = prop_oneof![4 => 0..c.scenarios.len(), 1 => Just(urdf)];
    let strategy = (
        pick,
        prop::collection::vec((0u8..3, any::<u8>(), any::<u32>(), any::<u32>()), 1..4),
    );
    let result = runner.run(&strategy, |(si, edits): (usize, Vec<Edit>)| {
        let scenario = &c.scenarios[si];
        let text = std::fs::read_to_string(scenario).unwrap();
        let robot = robot_of(&text).map(|r| c.root.join(r));
        let mut touched = Vec::new();
        for (target, kind, at, pick) in &edits {
            let (path, urdf) = match (target, &robot) {
                (1, Some(r)) if r.is_file() => (r.clone(), false),
                (2, Some(r)) if r.ends_with("frankie_urdf.toml") => (c.root.join("robots/urdf/frankie.urdf"), true),
                _ => (scenario.clone(), false),
            };
            let before = std::fs::read_to_string(&path).unwrap_or_default();
            std::fs::write(&path, mutate(&before, urdf, *kind, *at, *pick)).unwrap();
            touched.push(path);
        }
        let outcome = std::panic::catch_unwind(|| exercise(scenario));
        for p in touched {
            std::fs::write(&p, &c.originals[&p]).unwrap();
        }
        outcome.map_err(|_| TestCaseError::fail(format!("panic on {} with {edits:?}", scenario.display())))
    });
    eprintln!(
        "fuzz ({tag}): {} cases, {} loaded, built and ran a few cycles, 0 panics",
        CASES.load(Ordering::Relaxed),
        LOADED.load(Ordering::Relaxed)
    );
    if let Err(e) = result {
        panic!("{e}");
    }
}

fn cases_from_env(default: u32) -> u32 {
    std::env::var("TANDEM_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

#[test]
fn mutated_files_never_panic() {
    run_cases(cases_from_env(1000), "ci");
}

/// The dedicated run: ≥ 10⁵ cases (`TANDEM_FUZZ_CASES` overrides).
#[test]
#[ignore]
fn mutated_files_never_panic_dedicated() {
    run_cases(cases_from_env(100_000), "dedicated");
}

#[test]
fn the_mutations_reach_every_part() {
    let toml = "a = 1.5 # 2.0\nb = [\"x\", -3e2]\n";
    let n = numbers(toml, false);
    assert_eq!(
        n.iter().map(|(a, b)| &toml[*a..*b]).collect::<Vec<_>>(),
        ["1.5", "-3e2"]
    );
    let urdf = "<origin xyz=\"0 -0.1 2e-3\" rpy=\"0 0 0\"/><link name=\"l2\"/>";
    assert_eq!(numbers(urdf, true).len(), 6);
    assert_ne!(mutate(toml, false, 0, 0, 16), toml);
    assert!(mutate(toml, false, 0, 0, 16).starts_with("a = nan"));
}
