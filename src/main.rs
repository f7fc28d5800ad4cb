//! The `tandem` command-line tool: a thin layer over the library.

use std::alloc::{GlobalAlloc, Layout, System};
use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Counts heap allocations, for `tandem bench`'s allocations_per_cycle.
struct CountingAllocator;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

use clap::{Parser, Subcommand, ValueEnum};
use serde_json::json;
use tandem::{Kinematics, Measure, MobileManipulator, TaskRows, WheelKind, load_robot};

/// Kinematic whole-body control of wheeled mobile manipulators.
///
/// With no subcommand, runs the built-in default scenario (the paper's
/// blackboard line, pseudo-inverse law on the pmm2r robot) and writes its
/// output to out/blackboard/.
#[derive(Parser)]
#[command(name = "tandem", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario file: closed-loop simulation, then write
    /// DIR/trajectory.csv (one row per step), DIR/summary.json, the
    /// figures DIR/topview.svg and DIR/timeplots.svg, and DIR/replay.html
    /// (a 3D replay with linked plots, one self-contained file to open in a
    /// browser; replay.html#t=SECONDS opens it at that time).
    Run {
        /// Scenario file (TOML), or the name of a built-in scenario (blackboard).
        problem: String,
        /// Output folder (default: out/<scenario name>, the name made safe:
        /// characters other than letters, digits, '-', '_' and '.' become '_').
        #[arg(long)]
        out: Option<std::path::PathBuf>,
        /// Do not draw the progress bar.
        #[arg(long)]
        quiet: bool,
        /// Use an output folder that is not empty: its trajectory.csv,
        /// summary.json, topview.svg, timeplots.svg and replay.html are
        /// removed first (without --force such a folder is refused).
        #[arg(long)]
        force: bool,
    },
    /// Print a robot's platform class (δ_m, δ_s), dimensions, joints with
    /// limits and EE link.
    Inspect {
        /// Robot file (TOML), or the name of a built-in robot
        /// (pmm2r, frankie, omni_panda, car_panda).
        robot: String,
    },
    /// Evaluate the kinematics at one configuration and print one JSON object:
    /// q, ee_position [m], ee_rotation (3×3, rows), jacobian (6 rows of Δm:
    /// linear velocity rows first, world axes, columns in η order) and
    /// manipulability (w for the position rows, the pose rows and more).
    Kinematics {
        /// Robot file (TOML), or the name of a built-in robot.
        robot: String,
        /// Configuration q as comma-separated numbers in the layout
        /// (x, y, θ, β_s…, q_a…) — see `tandem inspect`. Example:
        /// --q 0,0,0,0.785398,1.570796
        #[arg(long, allow_hyphen_values = true, value_delimiter = ',', required = true)]
        q: Vec<String>,
    },
    /// List the built-in robots.
    Robots,
    /// Run the pseudo-inverse and the QP controllers on the same scenario and
    /// write DIR/pinv/*, DIR/qp/*, DIR/comparison.md (side-by-side table),
    /// DIR/comparison.json, DIR/comparison.svg (overlaid time plots) and
    /// DIR/replay.html (both runs in 3D on one time axis).
    Compare {
        /// Scenario file(s) (TOML). One file: its [controller] table gives the
        /// QP settings (kind = "qp") or the pseudo-inverse settings (kind =
        /// "pinv"); the other controller uses its defaults on the same task
        /// and criteria, and pinv/ and qp/ are written. Several files: each
        /// runs with its own controller (pinv, qp, decomposed, a QP with
        /// tasks, …); they must pose the same problem (robot, initial state,
        /// task, trajectory, obstacles, simulation) and one folder per
        /// scenario name is written, with one table and one overlaid figure.
        #[arg(required = true)]
        problem: Vec<String>,
        /// Output folder (default: out/<scenario name>-compare, the name made safe).
        #[arg(long)]
        out: Option<std::path::PathBuf>,
        /// Use an output folder that is not empty: its pinv/, qp/,
        /// comparison.* and replay.html are removed first (without --force
        /// it is refused).
        #[arg(long)]
        force: bool,
    },
    /// Time the control cycles of the pseudo-inverse law, the QP, the QP
    /// with Clarabel forced every cycle and the coordinated QP (the QP with
    /// the planner and posture tasks of the coordinated S1), on the same
    /// seeded states, interleaved, in one process; print one JSON object
    /// (medians, p99 and maxima in µs, QP/pseudo-inverse and coordinated/QP
    /// median ratios, Clarabel iterations,
    /// the fractions of QP cycles that called Clarabel, that the working-set
    /// check solved and that had an active damper, heap allocations per cycle
    /// counted by the binary's global allocator).
    ///
    /// With several obstacle counts (`--obstacles 10,100,1000,10000`),
    /// `--moving` or `--plot`, times instead the QP and pseudo-inverse cycles
    /// of each world size interleaved in one process (the obstacles beyond
    /// the first 10 spread at constant density away from the robot, see
    /// `tandem::benchmark`), with the world update and its broad phase
    /// alone, and prints each size's medians and the ratios to the smallest.
    Bench {
        /// Robot file or built-in robot (default frankie).
        #[arg(default_value = "frankie")]
        robot: String,
        /// Number of seeded spherical obstacles; several, comma-separated,
        /// for the scaling benchmark.
        #[arg(long, value_delimiter = ',', default_value = "10")]
        obstacles: Vec<usize>,
        /// Scaling benchmark: also time these obstacle counts with every
        /// obstacle moved before each cycle (a `set_pose` and a
        /// `set_velocity` per obstacle, inside the timed cycle).
        #[arg(long, value_delimiter = ',')]
        moving: Vec<usize>,
        /// Scaling benchmark: write an SVG plot of the cycle medians against
        /// the obstacle count to this file.
        #[arg(long)]
        plot: Option<std::path::PathBuf>,
        /// Number of control cycles per controller.
        #[arg(long, default_value_t = 2000)]
        cycles: usize,
        /// State set: `tracking` (centimetre task errors, collision-free
        /// states near obstacles, some dampers active), `saturated` (task
        /// errors of metres: the velocity bounds bind in almost every state)
        /// or `loop` (400 consecutive states of the QP's own closed-loop run
        /// moving the EE 0.5 m towards an obstacle and back, replayed in
        /// order: dampers bind, and each cycle follows the previous one).
        #[arg(long, value_enum, default_value_t = StatesArg::Tracking)]
        states: StatesArg,
    },
    /// Constraint-violation campaign: random closed loops on a robot, every
    /// cycle checked against the rows its controller was given.
    ///
    /// Each run is a scenario drawn from its seed: a random start (inside or
    /// outside the joint limits), a line to a reachable or unreachable
    /// target, 0–4 obstacles (some overlapping the robot, some moving), the
    /// pseudo-inverse law, the QP (hard or soft task, active-set or Clarabel
    /// backend, joint and obstacle dampers, acceleration limits on or off)
    /// or the decomposition, under ZOH or RK4. Every `solved` evaluation is
    /// checked against velocity, acceleration, wheel-speed, joint-damper,
    /// obstacle-damper and task-equality rows built independently of the
    /// QP; fallbacks against the rows they claim to keep; every command for
    /// finiteness; certified steps for the distance and the joint limits
    /// after integration. Prints a table (status counts, violations by
    /// kind, the worst cases with their seeds) and exits with status 1 when
    /// any violation, panic or build error was found.
    ///
    /// `--family box-face` draws instead the platform against large
    /// cuboids (a table, a wall, a corner, two tables with a gap a little
    /// wider than the base) under tasks that turn it, for 4–6 s runs.
    Stress {
        /// Robot: a built-in name, a robot file, or a scenario file (its
        /// robot is used). Not needed with --merge.
        robot: Option<String>,
        /// What the runs draw (give the same family with --replay).
        #[arg(long, value_enum, default_value_t = FamilyArg::Mixed)]
        family: FamilyArg,
        /// Number of runs of the whole campaign (every shard).
        #[arg(long, default_value_t = 200)]
        runs: usize,
        /// Campaign seed (run i uses a seed derived from it and i).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Worker threads (0 = all cores).
        #[arg(long, default_value_t = 0)]
        jobs: usize,
        /// Run only shard K of N (`K/N`, 0 ≤ K < N): the runs i with
        /// i mod N = K. Merge the shards' JSON outputs with --merge.
        #[arg(long)]
        shard: Option<String>,
        /// Folder for stress.json (the report), or for the replayed run.
        #[arg(long)]
        out: Option<std::path::PathBuf>,
        /// Run the case of this seed again (a seed from the worst-cases
        /// table) and write its folder: scenario.toml (rerun it with `tandem
        /// run`), trajectory.csv, summary.json, figures and violations.json.
        #[arg(long)]
        replay: Option<u64>,
        /// Merge these stress.json files (shards) into one report.
        #[arg(long, num_args = 1..)]
        merge: Vec<std::path::PathBuf>,
        /// Replace the files this command writes in an existing, non-empty
        /// output folder (without --force such a folder is refused).
        #[arg(long)]
        force: bool,
    },
}

fn main() -> ExitCode {
    // A closed stdout (`tandem robots | head -1`) ends the process quietly,
    // as for other command-line tools, instead of a panic in println!.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any
    // thread is started; no handler is installed.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    let result = match cli.command {
        None => {
            println!("tandem: no subcommand given; running the built-in default scenario 'blackboard'.");
            println!("(run `tandem --help` for the commands)\n");
            // The quick-start run rewrites its own folder each time.
            run(
                "blackboard",
                Some(std::path::Path::new("out").join("blackboard")),
                false,
                true,
            )
        }
        Some(Command::Run {
            problem,
            out,
            quiet,
            force,
        }) => run(&problem, out, quiet, force),
        Some(Command::Inspect { robot }) => inspect(&robot),
        Some(Command::Kinematics { robot, q }) => kinematics(&robot, &q),
        Some(Command::Compare { problem, out, force }) => compare(&problem, out, force),
        Some(Command::Bench {
            states,
            robot,
            obstacles,
            moving,
            plot,
            cycles,
        }) => {
            if obstacles.len() == 1 && moving.is_empty() && plot.is_none() {
                bench(&robot, obstacles[0], cycles, states)
            } else {
                bench_scaling(&robot, &obstacles, &moving, cycles, states, plot.as_deref())
            }
        }
        Some(Command::Stress {
            robot,
            family,
            runs,
            seed,
            jobs,
            shard,
            out,
            replay,
            merge,
            force,
        }) => stress(
            robot.as_deref(),
            family.into(),
            runs,
            seed,
            jobs,
            shard.as_deref(),
            out,
            replay,
            &merge,
            force,
        ),
        Some(Command::Robots) => {
            for (name, text) in tandem::BUILTIN_ROBOTS {
                let desc = text
                    .lines()
                    .find_map(|l| l.strip_prefix("description = "))
                    .unwrap_or("\"\"")
                    .trim_matches('"');
                println!("{name:12} {desc}");
            }
            Ok(())
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Most runs one `tandem stress` campaign takes.
const MAX_STRESS_RUNS: usize = 10_000_000;

/// `--family` of `tandem stress`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum FamilyArg {
    /// Random starts, targets (in or out of reach), 0–4 small obstacles
    /// (balls, cylinders, boxes, some overlapping or moving) and laws
    /// (pseudo-inverse, QP, decomposition), runs of 0.5–1.5 s.
    Mixed,
    /// The platform against large cuboids (a table, a wall, a corner, two
    /// tables with a gap a little wider than the base), starting near or
    /// inside the dampers' influence distance, an EE target beyond them and
    /// a task that turns the platform (planner heading or platform pose);
    /// QP with obstacle dampers, runs of 4–6 s.
    BoxFace,
}

impl From<FamilyArg> for tandem::stress::Family {
    fn from(f: FamilyArg) -> Self {
        match f {
            FamilyArg::Mixed => tandem::stress::Family::Mixed,
            FamilyArg::BoxFace => tandem::stress::Family::BoxFace,
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn stress(
    robot: Option<&str>,
    family: tandem::stress::Family,
    runs: usize,
    seed: u64,
    jobs: usize,
    shard: Option<&str>,
    out: Option<std::path::PathBuf>,
    replay: Option<u64>,
    merge: &[std::path::PathBuf],
    force: bool,
) -> Result<(), Box<dyn std::error::Error>> {
    use tandem::stress::{CampaignOptions, StressReport, StressRobot};
    const REPLAY_FILES: &[&str] = &[
        "scenario.toml",
        "trajectory.csv",
        "summary.json",
        "violations.json",
        "topview.svg",
        "timeplots.svg",
    ];
    let write_report =
        |report: &StressReport, out: &Option<std::path::PathBuf>| -> Result<(), Box<dyn std::error::Error>> {
            if let Some(dir) = out {
                tandem::report::prepare_out_dir(dir, &["stress.json"], force)?;
                let path = dir.join("stress.json");
                std::fs::write(&path, serde_json::to_string_pretty(report)? + "\n")
                    .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
                println!("wrote {}", path.display());
            }
            Ok(())
        };
    let verdict = |report: &StressReport| -> Result<(), Box<dyn std::error::Error>> {
        if report.clean() {
            Ok(())
        } else {
            Err(format!(
                "{} violations, {} panics, {} build errors",
                report.violations.values().sum::<usize>(),
                report.panics.len(),
                report.build_errors.len()
            )
            .into())
        }
    };
    if !merge.is_empty() {
        let mut reports = Vec::new();
        for p in merge {
            let text = std::fs::read_to_string(p).map_err(|e| format!("cannot read {}: {e}", p.display()))?;
            let r: StressReport =
                serde_json::from_str(&text).map_err(|e| format!("{}: not a stress report: {e}", p.display()))?;
            reports.push(r);
        }
        let report = StressReport::merge(reports)?;
        print!("{}", report.table());
        write_report(&report, &out)?;
        return verdict(&report);
    }
    let Some(robot) = robot else {
        return Err("give a robot (a built-in name, a robot file or a scenario file), or --merge FILES".into());
    };
    let robot = StressRobot::load(robot)?;
    if let Some(seed) = replay {
        let (case, scenario, result, rows) = tandem::stress::replay_family(&robot, family, seed)?;
        let dir = out.unwrap_or_else(|| std::path::Path::new("out").join(format!("stress-{seed}")));
        tandem::report::prepare_out_dir(&dir, REPLAY_FILES, force)?;
        let write = |name: &str, text: String| -> Result<(), Box<dyn std::error::Error>> {
            let path = dir.join(name);
            std::fs::write(&path, text).map_err(|e| format!("cannot write {}: {e}", path.display()).into())
        };
        write("scenario.toml", case.scenario.clone())?;
        let xi_names = scenario.monitor()?.xi_names();
        let mut csv = tandem::report::csv_header(&scenario, &xi_names) + "\n";
        for r in &rows {
            csv.push_str(&tandem::report::csv_line(r));
            csv.push('\n');
        }
        write("trajectory.csv", csv)?;
        let mut summary = tandem::sim::Summary::from_rows(&scenario.name, "stress", &scenario.task, &rows, None);
        // A run that stopped early says why, as `tandem run` does.
        summary.error = result.stopped.clone();
        write("summary.json", serde_json::to_string_pretty(&summary)? + "\n")?;
        write(
            "violations.json",
            serde_json::to_string_pretty(&result.violations)? + "\n",
        )?;
        tandem::plot::write_figures(&scenario, &rows, &dir)?;
        println!("seed {seed}: {}", case.description);
        println!("  {} cycles, {} violations", result.cycles, result.violations.len());
        for v in result.violations.iter().take(20) {
            println!(
                "  {:<24} {:>10.3e} at t = {:.2} s ({})",
                v.kind, v.amount, v.t, v.status
            );
        }
        println!(
            "  wrote {}/{{scenario.toml, trajectory.csv, summary.json, violations.json, topview.svg, timeplots.svg}}",
            dir.display()
        );
        return if result.violations.is_empty() {
            Ok(())
        } else {
            Err(format!("seed {seed}: {} violations", result.violations.len()).into())
        };
    }
    if runs == 0 || runs > MAX_STRESS_RUNS {
        return Err(format!("--runs must be between 1 and {MAX_STRESS_RUNS}, got {runs}").into());
    }
    let shard = match shard {
        None => (0, 1),
        Some(text) => {
            let parsed = text
                .split_once('/')
                .and_then(|(k, n)| Some((k.trim().parse::<usize>().ok()?, n.trim().parse::<usize>().ok()?)));
            match parsed {
                Some((k, n)) if n > 0 && k < n => (k, n),
                _ => return Err(format!("--shard takes K/N with 0 ≤ K < N, got '{text}'").into()),
            }
        }
    };
    let opts = CampaignOptions {
        runs,
        seed,
        shard,
        jobs,
        family,
        ..Default::default()
    };
    let started = std::time::Instant::now();
    let report = tandem::stress::run_campaign(&robot, &opts)?;
    print!("{}", report.table());
    println!("({:.1} s)", started.elapsed().as_secs_f64());
    write_report(&report, &out)?;
    verdict(&report)
}

fn run(
    problem: &str,
    out: Option<std::path::PathBuf>,
    quiet: bool,
    force: bool,
) -> Result<(), Box<dyn std::error::Error>> {
    let scenario = if std::path::Path::new(problem).exists() {
        tandem::problem::Scenario::from_file(problem)?
    } else {
        tandem::problem::Scenario::builtin(problem).map_err(|e| format!("{problem}: no such file, and {e}"))?
    };
    for w in &scenario.warnings {
        eprintln!("warning: {w}");
    }
    let dir = out.unwrap_or_else(|| tandem::report::default_out_dir(&scenario.name, ""));
    tandem::report::prepare_out_dir(&dir, tandem::report::RUN_FILES, force)?;
    let report = tandem::report::run_to_dir(&scenario, &dir, !quiet)?;
    let s = &report.summary;
    println!(
        "scenario {} ({}), controller {}: {} steps",
        s.scenario, scenario.description, s.controller, s.steps
    );
    println!(
        "  tracking error: max {:.3e}, after {:.2} s {}, final {:.3e}",
        s.tracking_error_max,
        s.transient_time,
        s.tracking_error_max_after_transient
            .map_or("n/a".into(), |v| format!("{v:.3e}")),
        s.tracking_error_final
    );
    println!(
        "  manipulability: mean {:.4}, min {:.4}",
        s.manipulability_mean, s.manipulability_min
    );
    if let Some(d) = s.min_obstacle_distance {
        println!("  min obstacle distance: {d:.4} m");
    }
    if let Some(t) = s.stuck_since {
        println!(
            "  stuck: from t = {t:.2} s to the end the task error stopped decreasing while constraints bind \
             (final error {:.3e})",
            s.tracking_error_final
        );
    }
    if s.rowless_steps > 0 {
        eprintln!(
            "  warning: at {} steps, pairs within the influence distance went without an obstacle row (up to {} \
             row candidates): raise controller.obstacle_dampers.max_rows",
            s.rowless_steps, s.rowless_max
        );
    }
    if let Some(n) = s.status_counts.get("distance_unproved") {
        println!("  distance_unproved: {n} steps whose next-step distance check failed (docs/qp.md)");
    }
    println!(
        "  control cycle: median {:.1} µs, p99 {:.1} µs",
        s.cycle_time_us.median, s.cycle_time_us.p99
    );
    println!(
        "  wrote {}/{{trajectory.csv, summary.json, topview.svg, timeplots.svg, replay.html}}",
        dir.display()
    );
    if let Some(e) = &report.outcome.error {
        return Err(format!(
            "the run failed at step {} (t = {:.3} s): {e}",
            s.error_step.unwrap_or(s.steps),
            s.error_time.unwrap_or(s.time_reached)
        )
        .into());
    }
    Ok(())
}

/// `--states` of `tandem bench`.
#[derive(Debug, Clone, Copy, ValueEnum)]
enum StatesArg {
    /// Small task errors near obstacles, collision-free.
    Tracking,
    /// Large task errors, unrelated configurations.
    Saturated,
    /// Consecutive states of a closed-loop run towards an obstacle, in order.
    Loop,
    /// As loop, against two cuboid tables by the platform (a box platform
    /// face to face: manifold rows and the next-step check at work).
    BoxFace,
}

fn stats(mut v: Vec<f64>) -> serde_json::Value {
    use tandem::sim::percentile;
    json!({ "median": percentile(&mut v, 0.5), "p99": percentile(&mut v, 0.99), "max": percentile(&mut v, 1.0) })
}

/// Sizes that the timing buffers and the seeded world are allocated for.
fn check_bench_sizes(obstacles: &[usize], cycles: usize) -> Result<(), Box<dyn std::error::Error>> {
    const MAX_CYCLES: usize = 10_000_000;
    const MAX_OBSTACLES: usize = 100_000;
    if cycles > MAX_CYCLES {
        return Err(format!("--cycles must be at most {MAX_CYCLES}, got {cycles}").into());
    }
    if let Some(n) = obstacles.iter().find(|n| **n > MAX_OBSTACLES) {
        return Err(format!("--obstacles must be at most {MAX_OBSTACLES}, got {n}").into());
    }
    Ok(())
}

fn state_set(states: StatesArg) -> tandem::benchmark::StateSet {
    use tandem::benchmark::StateSet;
    match states {
        StatesArg::Tracking => StateSet::Tracking,
        StatesArg::Saturated => StateSet::Saturated,
        StatesArg::Loop => StateSet::Loop,
        StatesArg::BoxFace => StateSet::BoxFace,
    }
}

/// One world of the scaling benchmark and its timings.
struct ScalingVariant {
    n: usize,
    moving: bool,
    b: tandem::benchmark::CycleBench,
    kin: Kinematics,
    qp: Vec<f64>,
    pinv: Vec<f64>,
    update: Vec<f64>,
    broad: Vec<f64>,
    exact_queries: Vec<f64>,
    reports: Vec<f64>,
    nodes: Vec<f64>,
    allocations: [usize; 2],
}

/// `tandem bench` with several obstacle counts, `--moving` or `--plot`.
fn bench_scaling(
    robot: &str,
    sizes: &[usize],
    moving: &[usize],
    cycles: usize,
    states: StatesArg,
    plot: Option<&std::path::Path>,
) -> Result<(), Box<dyn std::error::Error>> {
    use tandem::benchmark::{motion, move_world};
    use tandem::control::Controller;
    if cycles == 0 {
        return Err("--cycles must be at least 1".into());
    }
    let all: Vec<usize> = sizes.iter().chain(moving).copied().collect();
    check_bench_sizes(&all, cycles)?;
    let set = state_set(states);
    let r = load_robot(robot)?;
    let n_states = if set.is_loop() { 400 } else { 256 };
    let mut variants = Vec::new();
    for (n, is_moving) in sizes
        .iter()
        .map(|n| (*n, false))
        .chain(moving.iter().map(|n| (*n, true)))
    {
        let b = tandem::benchmark::cycle_bench(&r, n, n_states, 42, set)?;
        variants.push(ScalingVariant {
            n,
            moving: is_moving,
            b,
            kin: Kinematics::new(&r),
            qp: Vec::with_capacity(cycles),
            pinv: Vec::with_capacity(cycles),
            update: Vec::with_capacity(cycles),
            broad: Vec::with_capacity(cycles),
            exact_queries: Vec::with_capacity(cycles),
            reports: Vec::with_capacity(cycles),
            nodes: Vec::with_capacity(cycles),
            allocations: [0; 2],
        });
    }
    // Warm-up (the trees' first build, the report buffers), then the timed
    // cycles, every variant in turn within each cycle.
    let warm = 16;
    for k in 0..warm + cycles {
        for v in &mut variants {
            let i = k % v.b.states.len();
            let (q, target) = (&v.b.states[i], v.b.targets[i]);
            let (offset, velocity) = motion(k);
            let timed = k >= warm;
            for law in 0..2 {
                let a0 = ALLOCATIONS.load(Ordering::Relaxed);
                let t0 = std::time::Instant::now();
                let c: &mut dyn Controller = if law == 0 { &mut v.b.qp } else { &mut v.b.pinv };
                if v.moving {
                    move_world(c.world_mut(), &v.b.obstacle_poses, offset, velocity)?;
                }
                std::hint::black_box(c.control(q, &target)?.u[0]);
                let dt = t0.elapsed().as_secs_f64() * 1e6;
                if timed {
                    v.allocations[law] += ALLOCATIONS.load(Ordering::Relaxed) - a0;
                    if law == 0 { &mut v.qp } else { &mut v.pinv }.push(dt);
                }
            }
            if !timed {
                continue;
            }
            let st = v.b.qp.world().stats();
            v.exact_queries.push(st.exact_queries as f64);
            v.reports.push(st.reports as f64);
            v.nodes.push(st.nodes_tested as f64);
            // The QP's world alone at the same state: the whole update, then
            // the broad phase by itself.
            v.kin.update(q)?;
            let world = v.b.qp.world_mut();
            let t0 = std::time::Instant::now();
            world.update(&v.kin)?;
            v.update.push(t0.elapsed().as_secs_f64() * 1e6);
            let t0 = std::time::Instant::now();
            std::hint::black_box(world.broad_phase(&v.kin));
            v.broad.push(t0.elapsed().as_secs_f64() * 1e6);
        }
    }
    let median = |v: &mut Vec<f64>| tandem::sim::percentile(v, 0.5);
    let base = variants.iter().filter(|v| !v.moving).min_by_key(|v| v.n).map(|v| {
        (
            v.n,
            tandem::sim::percentile(&mut v.qp.clone(), 0.5),
            tandem::sim::percentile(&mut v.pinv.clone(), 0.5),
        )
    });
    let statics: Vec<(usize, f64)> = variants
        .iter()
        .filter(|v| !v.moving)
        .map(|v| (v.n, tandem::sim::percentile(&mut v.qp.clone(), 0.5)))
        .collect();
    let mut rows = Vec::new();
    let mut out = Vec::new();
    for v in &mut variants {
        let (qp, pinv) = (median(&mut v.qp), median(&mut v.pinv));
        let same_static = statics.iter().find(|(n, _)| *n == v.n).map(|(_, m)| *m);
        let row = tandem::benchmark::ScalingRow {
            obstacles: v.n,
            moving: v.moving,
            qp_us: qp,
            pinv_us: pinv,
            update_us: median(&mut v.update),
            broad_phase_us: median(&mut v.broad),
        };
        out.push(json!({
            "obstacles": v.n,
            "moving": v.moving,
            "qp_cycle_us": stats(v.qp.clone()),
            "pinv_cycle_us": stats(v.pinv.clone()),
            "world_update_us": stats(v.update.clone()),
            "broad_phase_us": stats(v.broad.clone()),
            "exact_queries_median": median(&mut v.exact_queries),
            "reports_median": median(&mut v.reports),
            "nodes_tested_median": median(&mut v.nodes),
            "tree_rebuilds": v.b.qp.world().stats().rebuilds,
            "qp_over_smallest_static": base.map(|(_, q, _)| qp / q),
            "pinv_over_smallest_static": base.map(|(_, _, p)| pinv / p),
            "qp_over_static_same_count": if v.moving { same_static.map(|m| qp / m) } else { None },
            "allocations_per_cycle": {
                "qp": v.allocations[0] as f64 / cycles as f64,
                "pinv": v.allocations[1] as f64 / cycles as f64,
            },
        }));
        rows.push(row);
    }
    if let Some(path) = plot {
        std::fs::write(path, tandem::benchmark::scaling_svg(r.name(), &rows))
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    }
    let result = json!({
        "robot": r.name(),
        "states": set.name(),
        "cycles": cycles,
        "smallest_static": base.map(|(n, _, _)| n),
        "sizes": out,
    });
    println!("{}", serde_json::to_string_pretty(&result)?);
    Ok(())
}

fn bench(robot: &str, obstacles: usize, cycles: usize, states: StatesArg) -> Result<(), Box<dyn std::error::Error>> {
    use tandem::control::Controller;
    if cycles == 0 {
        return Err("--cycles must be at least 1".into());
    }
    check_bench_sizes(&[obstacles], cycles)?;
    let set = state_set(states);
    let r = load_robot(robot)?;
    // The loop set: 4 s of a closed-loop run (2 s out, 2 s back).
    let n_states = if set.is_loop() { 400 } else { 256 };
    let mut b = tandem::benchmark::cycle_bench(&r, obstacles, n_states, 42, set)?;
    let mut coordinated = coordinated_qp(&r, &b)?;
    // Warm-up.
    for (q, t) in b.states.iter().zip(&b.targets).take(16) {
        b.pinv.control(q, t)?;
        b.qp.control(q, t)?;
        b.qp_every_cycle.control(q, t)?;
        coordinated.control(q, t)?;
    }
    let mut times = [(); 4].map(|_| Vec::with_capacity(cycles));
    let mut allocations = [0usize; 4];
    let (mut iters, mut solver_times) = (Vec::with_capacity(cycles), Vec::with_capacity(cycles));
    let (mut called, mut active, mut working) = (0usize, 0usize, 0usize);
    let mut cert_times = Vec::with_capacity(cycles);
    let mut statuses = std::collections::BTreeMap::<String, usize>::new();
    for k in 0..cycles {
        let (q, tq) = (&b.states[k % b.states.len()], b.targets[k % b.states.len()]);
        for (i, (t, a)) in times.iter_mut().zip(&mut allocations).enumerate() {
            let a0 = ALLOCATIONS.load(Ordering::Relaxed);
            let t0 = std::time::Instant::now();
            match i {
                0 => std::hint::black_box(b.pinv.control(q, &tq)?.u[0]),
                1 => std::hint::black_box(b.qp.control(q, &tq)?.u[0]),
                2 => std::hint::black_box(b.qp_every_cycle.control(q, &tq)?.u[0]),
                _ => std::hint::black_box(coordinated.control(q, &tq)?.u[0]),
            };
            let dt = t0.elapsed().as_secs_f64() * 1e6;
            *a += ALLOCATIONS.load(Ordering::Relaxed) - a0;
            t.push(dt);
            if i == 1 && b.qp.clarabel_called() {
                called += 1;
                solver_times.push(dt);
            }
            if i == 1 && matches!(b.qp.solved_by(), tandem::control::SolvedBy::ActiveSet { .. }) {
                working += 1;
            }
            if i == 1 {
                *statuses
                    .entry(b.qp.last_command().status.name().to_string())
                    .or_insert(0) += 1;
                let t0 = std::time::Instant::now();
                std::hint::black_box(b.qp.recertify());
                cert_times.push(t0.elapsed().as_secs_f64() * 1e6);
            }
            if i == 1 && b.qp.active_dampers() > 0 {
                active += 1;
            }
        }
        iters.push(b.qp_every_cycle.iterations() as f64);
    }
    let [tp, tq, te, tc] = times;
    let (sp, sq, se, sc) = (stats(tp), stats(tq), stats(te), stats(tc));
    let median = |v: &serde_json::Value| v["median"].as_f64().unwrap_or(f64::NAN);
    let per_cycle = |a: usize| a as f64 / cycles as f64;
    let out = json!({
        "robot": r.name(),
        "states": set.name(),
        "obstacles": obstacles,
        "cycles": cycles,
        "task_rows": tandem::benchmark::task_rows(&r).name(),
        "qp_inequality_rows": b.qp.n_inequalities(),
        "pinv_cycle_us": sp,
        "qp_cycle_us": sq,
        "qp_every_cycle_us": se,
        "qp_coordinated_cycle_us": sc,
        "ratio_coordinated_over_qp_median": median(&sc) / median(&sq),
        "ratio_median": median(&sq) / median(&sp),
        "ratio_p99_over_pinv_median": sq["p99"].as_f64().unwrap_or(f64::NAN) / median(&sp),
        "ratio_every_cycle_median": median(&se) / median(&sp),
        "qp_solver_fraction": called as f64 / cycles as f64,
        "qp_active_set_fraction": working as f64 / cycles as f64,
        "qp_certificate_us": stats(cert_times),
        "qp_status_counts": statuses,
        "qp_active_damper_fraction": active as f64 / cycles as f64,
        "qp_solver_cycle_us": if solver_times.is_empty() { serde_json::Value::Null } else { stats(solver_times) },
        "qp_iterations_median": stats(iters)["median"],
        "allocations_per_cycle": {
            "pinv": per_cycle(allocations[0]),
            "qp": per_cycle(allocations[1]),
            "qp_every_cycle": per_cycle(allocations[2]),
            "qp_coordinated": per_cycle(allocations[3]),
        },
    });
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}

/// The benchmark's QP with the coordination tasks of the coordinated S1: the
/// decomposition's platform reference (tracked by the unicycle law on a
/// unicycle, as a pose error otherwise) and the arm posture, both towards
/// the arm posture of the first state.
fn coordinated_qp(
    r: &MobileManipulator,
    b: &tandem::benchmark::CycleBench,
) -> Result<tandem::control::QpController, Box<dyn std::error::Error>> {
    use tandem::control::tasks::{PlannerTask, PlatformRows, PostureTask, TrackedPlannerTask};
    let qa0 = b.states[0][r.arm_offset()..].to_vec();
    let mut builder = tandem::control::QpController::builder(r)
        .task(b.qp.tracking().task().clone())
        .settings(b.qp.settings().clone())
        .obstacles(tandem::control::Controller::world(&b.qp).obstacles().cloned().collect())
        .add_task(PostureTask::new(r, qa0.clone(), 1.0, 0.1)?);
    let heading = tandem::control::HeadingLaw::Tangent;
    if r.platform().posture_dim() == 3 {
        builder = if matches!(r.platform().geometry(), tandem::PlatformGeometry::Unicycle { .. }) {
            builder.add_task(TrackedPlannerTask::new(r, heading, &qa0, [2.0, 100.0, 6.0], 10.0)?)
        } else {
            builder.add_task(PlannerTask::new(r, heading, &qa0, PlatformRows::Pose, 1.0, 10.0)?)
        };
    }
    Ok(builder.build()?)
}

fn compare(
    problems: &[String],
    out: Option<std::path::PathBuf>,
    force: bool,
) -> Result<(), Box<dyn std::error::Error>> {
    if problems.len() > 1 {
        return compare_many(problems, out, force);
    }
    let scenario = tandem::problem::Scenario::from_file(&problems[0])?;
    for w in &scenario.warnings {
        eprintln!("warning: {w}");
    }
    tandem::report::check_comparable(&scenario)?;
    let dir = out.unwrap_or_else(|| tandem::report::default_out_dir(&scenario.name, "-compare"));
    tandem::report::prepare_out_dir(&dir, tandem::report::COMPARE_FILES, force)?;
    let report = tandem::report::compare_to_dir(&scenario, &dir)?;
    print!("{}", report.table);
    println!(
        "wrote {}/{{pinv/, qp/, comparison.md, comparison.json, comparison.svg, replay.html}}",
        dir.display()
    );
    let failed = report.failed();
    if !failed.is_empty() {
        let what: Vec<String> = failed.iter().map(|(side, e)| format!("{side}: {e}")).collect();
        return Err(format!("the comparison is incomplete; {}", what.join("; ")).into());
    }
    Ok(())
}

fn compare_many(
    problems: &[String],
    out: Option<std::path::PathBuf>,
    force: bool,
) -> Result<(), Box<dyn std::error::Error>> {
    let scenarios = problems
        .iter()
        .map(tandem::problem::Scenario::from_file)
        .collect::<tandem::Result<Vec<_>>>()?;
    for s in &scenarios {
        for w in &s.warnings {
            eprintln!("warning: {}: {w}", s.name);
        }
    }
    tandem::report::check_same_problem(&scenarios)?;
    let labels = tandem::report::run_labels(&scenarios);
    let dir = out.unwrap_or_else(|| tandem::report::default_out_dir(&scenarios[0].name, "-compare"));
    let mut files: Vec<&str> = labels.iter().map(String::as_str).collect();
    files.extend(["comparison.md", "comparison.json", "comparison.svg", "replay.html"]);
    tandem::report::prepare_out_dir(&dir, &files, force)?;
    let report = tandem::report::compare_many_to_dir(&scenarios, &dir)?;
    print!("{}", report.table);
    println!(
        "wrote {}/{{{}/, comparison.md, comparison.json, comparison.svg, replay.html}}",
        dir.display(),
        labels.join("/, ")
    );
    let failed = report.failed();
    if !failed.is_empty() {
        let what: Vec<String> = failed.iter().map(|(side, e)| format!("{side}: {e}")).collect();
        return Err(format!("the comparison is incomplete; {}", what.join("; ")).into());
    }
    Ok(())
}

fn fmt_bound(v: f64) -> String {
    if v.is_infinite() {
        if v > 0.0 { "inf".into() } else { "-inf".into() }
    } else {
        format!("{v:.4}")
    }
}

fn inspect(robot: &str) -> Result<(), Box<dyn std::error::Error>> {
    let r = load_robot(robot)?;
    print!("{}", describe(&r));
    Ok(())
}

fn describe(r: &MobileManipulator) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let p = r.platform();
    let _ = writeln!(s, "robot: {}", r.name());
    let _ = writeln!(
        s,
        "platform: {}  (δ_m = {}, δ_s = {})",
        p.class_name(),
        p.mobility(),
        p.steerability()
    );
    for w in p.wheels() {
        let kind = match w.kind {
            WheelKind::Fixed => "fixed".to_string(),
            WheelKind::Steerable { index } => format!("steerable (β_s[{index}])"),
            WheelKind::Swedish { gamma } => format!("swedish (γ = {gamma:.4} rad)"),
        };
        let _ = writeln!(
            s,
            "  wheel {:12} {:24} at ({:.4}, {:.4}) m, β = {:.4} rad, r = {:.4} m",
            w.name, kind, w.position.x, w.position.y, w.beta, w.radius
        );
    }
    let l = p.limits();
    for (i, name) in p.eta_names().iter().enumerate() {
        let _ = writeln!(
            s,
            "  η_p[{i}] {name:8} ∈ [{}, {}]",
            fmt_bound(l.velocity_min[i]),
            fmt_bound(l.velocity_max[i])
        );
    }
    if l.wheel_speed_max.is_finite() {
        let _ = writeln!(s, "  wheel speed |φ̇| ≤ {} rad/s", l.wheel_speed_max);
    }
    for i in 0..p.steerability() {
        let _ = writeln!(
            s,
            "  steering β_{} ∈ [{}, {}] rad, |β̇| ≤ {} rad/s",
            i + 1,
            fmt_bound(l.steering_min[i]),
            fmt_bound(l.steering_max[i]),
            fmt_bound(l.steering_rate_max[i])
        );
    }
    let m = r.mount();
    let (roll, pitch, yaw) = m.rotation.euler_angles();
    let t = m.translation.vector;
    let _ = writeln!(
        s,
        "mount: xyz = ({:.4}, {:.4}, {:.4}) m, rpy = ({roll:.4}, {pitch:.4}, {yaw:.4}) rad",
        t.x, t.y, t.z
    );
    let a = r.arm();
    let _ = writeln!(
        s,
        "arm: {} joints, base link '{}', EE link '{}'",
        a.dof(),
        a.base_link(),
        a.ee_link()
    );
    let _ = writeln!(
        s,
        "  {:>2}  {:18} {:9} {:>9} {:>9} {:>9}",
        "#", "joint", "kind", "q_min", "q_max", "qd_max"
    );
    for (i, j) in a.joints().iter().enumerate() {
        let kind = match j.kind {
            tandem::JointKind::Revolute => "revolute",
            tandem::JointKind::Prismatic => "prismatic",
        };
        let _ = writeln!(
            s,
            "  {:>2}  {:18} {:9} {:>9} {:>9} {:>9}",
            i + 1,
            j.name,
            kind,
            fmt_bound(j.limits.min),
            fmt_bound(j.limits.max),
            fmt_bound(j.limits.velocity)
        );
    }
    let _ = writeln!(s, "dimensions: nq = {}, Δm = {}, ΔM = {}", r.nq(), r.n_eta(), r.n_u());
    let _ = writeln!(s, "  q = ({})", r.q_names().join(", "));
    let _ = writeln!(s, "  η = ({})", r.eta_names().join(", "));
    s
}

fn kinematics(robot: &str, q_text: &[String]) -> Result<(), Box<dyn std::error::Error>> {
    let r = load_robot(robot)?;
    let q = q_text
        .iter()
        .enumerate()
        .map(|(i, t)| match t.trim().parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err(format!("--q: component {i} ('{t}') is not finite")),
            Err(_) => Err(format!("--q: component {i} ('{t}') is not a number")),
        })
        .collect::<Result<Vec<f64>, _>>()?;
    if q.len() != r.nq() {
        return Err(format!(
            "--q has {} values but robot '{}' needs nq = {}: ({})",
            q.len(),
            r.name(),
            r.nq(),
            r.q_names().join(", ")
        )
        .into());
    }
    let mut k = Kinematics::new(&r);
    k.update(&q)?;
    let ee = *k.ee_pose();
    let rot = ee.rotation.matrix();
    let jac = k.jacobian().clone();
    let jacobian: Vec<Vec<f64>> = (0..6).map(|i| jac.row(i).iter().copied().collect()).collect();
    let mut grad = vec![0.0; r.nq()];
    let mut measures = serde_json::Map::new();
    for rows in [
        TaskRows::Position,
        TaskRows::Pose,
        TaskRows::Planar,
        TaskRows::PlanarPosition,
    ] {
        measures.insert(rows.name().into(), json!(k.manipulability(rows)));
    }
    for rows in [TaskRows::Position, TaskRows::Pose, TaskRows::PlanarPosition] {
        measures.insert(format!("arm_{}", rows.name()), json!(k.arm_manipulability(rows)));
    }
    // ∇_q w for each row selection (zero where w = 0, e.g. the position rows
    // of a planar robot, whose vz row vanishes).
    let mut gradients = serde_json::Map::new();
    for rows in [
        TaskRows::Position,
        TaskRows::Pose,
        TaskRows::Planar,
        TaskRows::PlanarPosition,
    ] {
        k.manipulability_gradient_into(Measure::Whole, rows, &mut grad)?;
        gradients.insert(rows.name().into(), json!(grad));
    }
    measures.insert("gradient".into(), json!(gradients));
    let out = json!({
        "robot": r.name(),
        "q": q,
        "q_names": r.q_names(),
        "eta_names": r.eta_names(),
        "ee_position": [ee.translation.x, ee.translation.y, ee.translation.z],
        "ee_rotation": (0..3).map(|i| (0..3).map(|j| rot[(i, j)]).collect::<Vec<_>>()).collect::<Vec<_>>(),
        "jacobian": jacobian,
        "manipulability": measures,
    });
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}
