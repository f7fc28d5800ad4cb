//! Running a scenario to files: `trajectory.csv`, `summary.json`, the
//! figures and the 3D replay `replay.html` (used by `tandem run`).
//!
//! The CSV has one row per step and a header naming every column:
//! `t`, `q_<name>` (configuration), `u_<name>` (command η then ζ),
//! `xi_<c>` / `xi_ref_<c>` (task location and reference), `error_norm`,
//! `manipulability`, `arm_manipulability`, `min_distance` (m, empty without
//! obstacles), `min_joint_margin`, `nonholonomic_residual` (m/s), `reference_lateral_velocity` (m/s,
//! decomposition approach only), `status`, `solver_iterations` (QP: Clarabel
//! iterations, empty when the cycle did not call Clarabel), the QP
//! command's certificate residuals `cert_primal` (m/s or rad/s),
//! `cert_equality`, `cert_dual`, `cert_stationarity`, `cert_complementarity`
//! (relative; empty for the other laws and for fallbacks that are not QPs),
//! `fallback_reason` and `unmet_rows` (kinds of rows a fallback command does
//! not satisfy, joined by `+`), `stuck` (1 when the controller reports that
//! it is stuck, else 0), `cycle_us`. Rows are written as they are produced, so a run that stops on
//! an error keeps its log.

use std::fs::File;
use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};

use crate::control::Controller;
use crate::error::{Error, Result};
use crate::problem::Scenario;
use crate::sim::{LogRow, SimOutcome, Summary, SummaryAccumulator, simulate_streaming};

fn write_err(path: &Path) -> impl Fn(std::io::Error) -> Error + '_ {
    move |source| Error::Write {
        path: path.to_path_buf(),
        source,
    }
}

/// The files that [`run_to_dir`] writes into its folder.
pub const RUN_FILES: &[&str] = &[
    "trajectory.csv",
    "summary.json",
    "topview.svg",
    "timeplots.svg",
    "replay.html",
];

/// The files and folders that [`compare_to_dir`] writes into its folder.
pub const COMPARE_FILES: &[&str] = &[
    "pinv",
    "qp",
    "comparison.md",
    "comparison.json",
    "comparison.svg",
    "replay.html",
];

/// A scenario name made safe as one folder name: letters, digits, `-`, `_`
/// and `.` are kept, every other character (path separators included)
/// becomes `_`, leading dots are dropped; an empty result is `scenario`.
/// `"../x"` → `"_x"`, `"/tmp/x"` → `"_tmp_x"`.
pub fn sanitize_name(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect();
    let s = s.trim_start_matches('.');
    if s.is_empty() { "scenario".into() } else { s.into() }
}

/// The default output folder of a scenario: `out/<sanitised name><suffix>`.
pub fn default_out_dir(name: &str, suffix: &str) -> PathBuf {
    Path::new("out").join(format!("{}{suffix}", sanitize_name(name)))
}

/// Makes `dir` ready for a run that writes `files` into it: creates it if
/// needed; refuses a folder that exists and is not empty unless `force`,
/// in which case the entries named in `files` are removed first (other
/// files are left alone).
pub fn prepare_out_dir(dir: &Path, files: &[&str], force: bool) -> Result<()> {
    if dir.exists() && !dir.is_dir() {
        return Err(Error::Write {
            path: dir.to_path_buf(),
            source: std::io::Error::new(std::io::ErrorKind::AlreadyExists, "exists and is not a folder"),
        });
    }
    let non_empty = std::fs::read_dir(dir).is_ok_and(|mut d| d.next().is_some());
    if non_empty && !force {
        return Err(Error::Write {
            path: dir.to_path_buf(),
            source: std::io::Error::new(
                std::io::ErrorKind::AlreadyExists,
                "the output folder exists and is not empty (use --force to replace its files, or --out DIR)",
            ),
        });
    }
    if non_empty {
        for f in files {
            let p = dir.join(f);
            // symlink_metadata: a link (dangling or not) is removed itself,
            // never written through. An entry named like a file (with an
            // extension) that is a folder is refused, not deleted; the
            // sub-folders a command writes (no extension) are replaced.
            let r = match std::fs::symlink_metadata(&p) {
                Err(_) => Ok(()),
                Ok(m) if m.file_type().is_symlink() || m.is_file() => std::fs::remove_file(&p),
                Ok(_) if f.contains('.') => {
                    return Err(Error::Write {
                        path: p.clone(),
                        source: std::io::Error::new(
                            std::io::ErrorKind::AlreadyExists,
                            "is a folder where the command writes a file; move it away",
                        ),
                    });
                }
                Ok(_) => std::fs::remove_dir_all(&p),
            };
            r.map_err(write_err(&p))?;
        }
    }
    std::fs::create_dir_all(dir).map_err(write_err(dir))
}

/// Keeps at most `2·cap` evenly spaced rows of a run (every k-th, k doubling
/// as the run grows) and its last row: the figures of a long run are drawn
/// from a bounded number of points.
#[derive(Debug)]
pub struct Decimator {
    rows: Vec<LogRow>,
    last: Option<LogRow>,
    stride: usize,
    count: usize,
    cap: usize,
}

impl Decimator {
    /// Default number of figure points kept (2000–4000 rows).
    pub const CAP: usize = 2000;

    /// An empty decimator keeping between `cap` and `2·cap` rows.
    pub fn new(cap: usize) -> Self {
        Decimator {
            rows: Vec::new(),
            last: None,
            stride: 1,
            count: 0,
            cap: cap.max(1),
        }
    }

    /// Offers one row.
    pub fn push(&mut self, row: &LogRow) {
        if self.count.is_multiple_of(self.stride) {
            self.rows.push(row.clone());
            if self.rows.len() > 2 * self.cap {
                let mut i = 0;
                self.rows.retain(|_| {
                    i += 1;
                    (i - 1) % 2 == 0
                });
                self.stride *= 2;
            }
            self.last = None;
        } else {
            match &mut self.last {
                Some(l) => l.clone_from(row),
                None => self.last = Some(row.clone()),
            }
        }
        self.count += 1;
    }

    /// The kept rows, in order, ending with the last row offered.
    pub fn finish(mut self) -> Vec<LogRow> {
        if let Some(l) = self.last.take() {
            self.rows.push(l);
        }
        self.rows
    }
}

/// The CSV header for a scenario.
pub fn csv_header(scenario: &Scenario, xi_names: &[&str]) -> String {
    let robot = &scenario.robot;
    let mut cols: Vec<String> = vec!["t".into()];
    cols.extend(robot.q_names().iter().map(|n| format!("q_{n}")));
    cols.extend(robot.eta_names().iter().map(|n| format!("u_{n}")));
    cols.extend((0..robot.platform().steerability()).map(|i| format!("u_zeta_{}", i + 1)));
    cols.extend(xi_names.iter().map(|n| format!("xi_{n}")));
    cols.extend(xi_names.iter().map(|n| format!("xi_ref_{n}")));
    cols.extend(
        [
            "error_norm",
            "manipulability",
            "arm_manipulability",
            "min_distance",
            "min_joint_margin",
            "nonholonomic_residual",
            "reference_lateral_velocity",
            "status",
            "solver_iterations",
            "cert_primal",
            "cert_equality",
            "cert_dual",
            "cert_stationarity",
            "cert_complementarity",
            "fallback_reason",
            "unmet_rows",
            "stuck",
            "cycle_us",
        ]
        .map(String::from),
    );
    cols.join(",")
}

/// One CSV line for a row.
pub fn csv_line(row: &LogRow) -> String {
    use std::fmt::Write as _;
    let mut s = String::with_capacity(256);
    let _ = write!(s, "{}", row.t);
    for v in row.q.iter().chain(&row.u).chain(&row.xi).chain(&row.xi_ref) {
        let _ = write!(s, ",{v}");
    }
    let opt = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_default();
    let _ = write!(
        s,
        ",{},{},{},{},{},{},{},{},{},{},{},{},{},{:.3}",
        row.error_norm,
        row.manipulability,
        row.arm_manipulability,
        opt(row.min_distance),
        opt(row.min_joint_margin),
        row.nonholonomic_residual,
        opt(row.reference_lateral_velocity),
        row.status,
        row.solver_iterations.map(|n| n.to_string()).unwrap_or_default(),
        row.certificate.map_or_else(
            || ",,,,".to_string(),
            |c| format!(
                "{:e},{:e},{:e},{:e},{:e}",
                c.primal, c.equality, c.dual, c.stationarity, c.complementarity
            )
        ),
        row.fallback_reason.map(|r| r.to_string()).unwrap_or_default(),
        row.unmet.names(),
        u8::from(row.stuck),
        row.cycle_us
    );
    s
}

/// What [`run_to_dir`] produced.
#[derive(Debug)]
pub struct RunReport {
    /// The summary (also written to `summary.json`).
    pub summary: Summary,
    /// The simulation outcome: the early-stop error; `rows` is empty (the
    /// rows are streamed to `trajectory.csv`, see [`RunReport::figure_rows`]).
    pub outcome: SimOutcome,
    /// The rows the figures were drawn from (at most 2·[`Decimator::CAP`] + 1,
    /// evenly spaced, the last row included; every row of a shorter run).
    pub figure_rows: Vec<LogRow>,
}

/// Runs a scenario and writes `trajectory.csv`, `summary.json`,
/// `topview.svg`, `timeplots.svg` and `replay.html` ([`crate::replay`])
/// into `out_dir` (created if needed).
/// `progress` draws a progress bar on stderr when stderr is a terminal.
///
/// Rows are streamed to the CSV and summarised online; the figures are
/// drawn from a decimated set of rows, so memory does not grow with the run
/// length. An early stop or a failed run (see [`crate::sim`]) still writes
/// every file, with the error, its step and its time in `summary.json`.
pub fn run_to_dir(scenario: &Scenario, out_dir: &Path, progress: bool) -> Result<RunReport> {
    let mut controller = scenario.controller()?;
    run_controller_to_dir(scenario, controller.as_mut(), out_dir, progress)
}

/// As [`run_to_dir`], with a controller supplied by the caller (for a
/// controller not described by the scenario file, e.g. one of your own).
pub fn run_controller_to_dir(
    scenario: &Scenario,
    controller: &mut dyn Controller,
    out_dir: &Path,
    progress: bool,
) -> Result<RunReport> {
    run_controller_to_dir_with(scenario, controller, out_dir, progress, &mut |_| {})
}

/// As [`run_controller_to_dir`]; `on_row` also sees every row.
pub fn run_controller_to_dir_with(
    scenario: &Scenario,
    controller: &mut dyn Controller,
    out_dir: &Path,
    progress: bool,
    on_row: &mut dyn FnMut(&LogRow),
) -> Result<RunReport> {
    std::fs::create_dir_all(out_dir).map_err(write_err(out_dir))?;
    let mut monitor = scenario.monitor()?;
    let xi_names = monitor.xi_names();
    let csv_path = out_dir.join("trajectory.csv");
    let mut csv = BufWriter::new(File::create(&csv_path).map_err(write_err(&csv_path))?);
    writeln!(csv, "{}", csv_header(scenario, &xi_names)).map_err(write_err(&csv_path))?;
    let total = (scenario.simulation.duration / scenario.simulation.dt).round() as usize + 1;
    let show = progress && std::io::stderr().is_terminal();
    let mut write_error: Option<std::io::Error> = None;
    let mut acc = SummaryAccumulator::new(monitor.task());
    let mut figures = Decimator::new(Decimator::CAP);
    let mut sink = |row: &LogRow| {
        if write_error.is_none()
            && let Err(e) = writeln!(csv, "{}", csv_line(row))
        {
            write_error = Some(e);
        }
        acc.push(row);
        figures.push(row);
        on_row(row);
        let count = acc.steps();
        if show && (count.is_multiple_of((total / 100).max(1)) || count == total) {
            let pct = count * 100 / total;
            let bar = "#".repeat(pct / 4);
            eprint!("\r{} [{bar:<25}] {pct:3}%  t = {:.2} s", scenario.name, row.t);
            if count == total {
                eprintln!();
            }
        }
    };
    let outcome = simulate_streaming(
        controller,
        &mut scenario.reference.clone(),
        &mut monitor,
        &scenario.q0,
        &scenario.simulation,
        &mut sink,
    )?;
    if show && acc.steps() < total {
        eprintln!();
    }
    // The log written so far is kept, also when the run stopped early.
    let flushed = csv.flush();
    if let Some(e) = write_error {
        return Err(write_err(&csv_path)(e));
    }
    flushed.map_err(write_err(&csv_path))?;
    let summary = acc.finish(
        &scenario.name,
        controller.name(),
        outcome.error.as_ref(),
        scenario.simulation.dt,
    );
    let json_path = out_dir.join("summary.json");
    let text = serde_json::to_string_pretty(&summary).map_err(|e| Error::param("summary", e.to_string()))?;
    std::fs::write(&json_path, text + "\n").map_err(write_err(&json_path))?;
    let figure_rows = figures.finish();
    crate::plot::write_figures(scenario, &figure_rows, out_dir)?;
    if !figure_rows.is_empty() {
        let run = crate::replay::ReplayRun::new(scenario, controller.name(), &figure_rows, &summary)?;
        crate::replay::write_replay(scenario, &[run], &out_dir.join("replay.html"))?;
    }
    Ok(RunReport {
        summary,
        outcome,
        figure_rows,
    })
}

/// What [`compare_to_dir`] produced.
#[derive(Debug)]
pub struct Comparison {
    /// Pseudo-inverse run.
    pub pinv: RunReport,
    /// QP run.
    pub qp: RunReport,
    /// The side-by-side table (Markdown), also in `comparison.md`.
    pub table: String,
}

impl Comparison {
    /// The sides that stopped early or failed, with their errors.
    pub fn failed(&self) -> Vec<(&'static str, &Error)> {
        [("pinv", &self.pinv), ("qp", &self.qp)]
            .into_iter()
            .filter_map(|(n, r)| r.outcome.error.as_ref().map(|e| (n, e)))
            .collect()
    }
}

/// Counts the steps at which a run violated a limit: distance below `d_s`
/// (or below 0 without obstacle dampers) and joints outside their limits.
#[derive(Debug, Clone, Copy, Default)]
struct Violations {
    stopping: f64,
    distance: usize,
    joints: usize,
}

impl Violations {
    fn push(&mut self, r: &LogRow) {
        self.distance += usize::from(r.min_distance.is_some_and(|d| d < self.stopping - 1e-3));
        self.joints += usize::from(r.min_joint_margin.is_some_and(|m| m < 0.0));
    }
}

/// How a run ended, for the comparison table.
fn outcome_cell(r: &RunReport) -> String {
    match (&r.outcome.error, r.summary.error_time) {
        (None, _) => format!("completed ({} steps)", r.summary.steps),
        (Some(_), t) => format!(
            "**failed** at t = {:.3} s (step {})",
            t.unwrap_or(r.summary.time_reached),
            r.summary.error_step.unwrap_or(r.summary.steps)
        ),
    }
}

/// A comparison takes a scenario of kind `pinv` or `qp`: a decomposed
/// scenario's settings have no counterpart in either law.
pub fn check_comparable(scenario: &Scenario) -> Result<()> {
    if scenario.controller.kind() == crate::problem::ControllerKind::Decomposed {
        return Err(Error::param(
            "controller.kind",
            "compare runs the pseudo-inverse law against the QP on one scenario: give a scenario of kind \"pinv\" or \"qp\" (the decomposition's settings would be dropped)",
        ));
    }
    Ok(())
}

/// Runs the scenario with the pseudo-inverse and with the QP controller and
/// writes `pinv/`, `qp/` (each as [`run_to_dir`]), `comparison.md`,
/// `comparison.json`, `comparison.svg` and `replay.html` (both runs on one
/// time axis). A side that stopped early or
/// failed is said so in the table (`run` row) and in `comparison.json`
/// (its summary's `error`); [`Comparison::failed`] tells the caller.
pub fn compare_to_dir(scenario: &Scenario, out_dir: &Path) -> Result<Comparison> {
    compare_to_dir_with(scenario, out_dir, &mut |_, _| {})
}

/// As [`compare_to_dir`]; `on_row` also sees every row of each side, with
/// the side's name (`pinv`, `qp`).
pub fn compare_to_dir_with(
    scenario: &Scenario,
    out_dir: &Path,
    on_row: &mut dyn FnMut(&str, &LogRow),
) -> Result<Comparison> {
    check_comparable(scenario)?;
    let mut pinv = scenario.pinv_controller()?;
    let mut qp = scenario.qp_controller()?;
    let stopping = qp.settings().obstacles.map_or(0.0, |o| o.stopping);
    let mut vp = Violations {
        stopping,
        ..Default::default()
    };
    let mut vq = vp;
    let rp = run_controller_to_dir_with(scenario, &mut pinv, &out_dir.join("pinv"), false, &mut |r| {
        vp.push(r);
        on_row("pinv", r)
    })?;
    let rq = run_controller_to_dir_with(scenario, &mut qp, &out_dir.join("qp"), false, &mut |r| {
        vq.push(r);
        on_row("qp", r)
    })?;
    let opt = |v: Option<f64>, digits: usize| v.map_or("–".to_string(), |x| format!("{x:.digits$}"));
    let mut table = format!("| {} | pinv | qp |\n|---|---|---|\n", scenario.name);
    let (vp, vq) = ((vp.distance, vp.joints), (vq.distance, vq.joints));
    let lines: Vec<(String, String, String)> = vec![
        ("run".into(), outcome_cell(&rp), outcome_cell(&rq)),
        (
            "max ‖e‖ after the transient".into(),
            opt(rp.summary.tracking_error_max_after_transient, 6),
            opt(rq.summary.tracking_error_max_after_transient, 6),
        ),
        (
            "final ‖e‖".into(),
            format!("{:.3e}", rp.summary.tracking_error_final),
            format!("{:.3e}", rq.summary.tracking_error_final),
        ),
        (
            "min obstacle distance [m]".into(),
            opt(rp.summary.min_obstacle_distance, 4),
            opt(rq.summary.min_obstacle_distance, 4),
        ),
        (
            format!("steps closer than d_s = {stopping} m"),
            vp.0.to_string(),
            vq.0.to_string(),
        ),
        (
            "min joint-limit margin".into(),
            opt(rp.summary.min_joint_limit_margin, 4),
            opt(rq.summary.min_joint_limit_margin, 4),
        ),
        ("steps outside joint limits".into(), vp.1.to_string(), vq.1.to_string()),
        (
            "mean w".into(),
            format!("{:.4}", rp.summary.manipulability_mean),
            format!("{:.4}", rq.summary.manipulability_mean),
        ),
        (
            "cycle time median [µs]".into(),
            format!("{:.1}", rp.summary.cycle_time_us.median),
            format!("{:.1}", rq.summary.cycle_time_us.median),
        ),
        (
            "cycle time p99 [µs]".into(),
            format!("{:.1}", rp.summary.cycle_time_us.p99),
            format!("{:.1}", rq.summary.cycle_time_us.p99),
        ),
        (
            "cycles that called Clarabel".into(),
            "–".into(),
            format!("{} of {}", rq.summary.solver_cycles, rq.summary.steps),
        ),
        (
            "cycle time median when Clarabel runs [µs]".into(),
            "–".into(),
            opt(rq.summary.solver_cycle_time_us.as_ref().map(|t| t.median), 1),
        ),
        (
            "statuses".into(),
            format!("{:?}", rp.summary.status_counts),
            format!("{:?}", rq.summary.status_counts),
        ),
    ];
    for (k, a, b) in &lines {
        table.push_str(&format!("| {k} | {a} | {b} |\n"));
    }
    let md = out_dir.join("comparison.md");
    std::fs::write(&md, &table).map_err(write_err(&md))?;
    let json = serde_json::json!({
        "scenario": scenario.name,
        "pinv": rp.summary,
        "qp": rq.summary,
        "stopping_distance": stopping,
        "violations": {
            "pinv": { "distance_steps": vp.0, "joint_steps": vp.1 },
            "qp": { "distance_steps": vq.0, "joint_steps": vq.1 },
        },
    });
    let jp = out_dir.join("comparison.json");
    let text = serde_json::to_string_pretty(&json).map_err(|e| Error::param("comparison", e.to_string()))?;
    std::fs::write(&jp, text + "\n").map_err(write_err(&jp))?;
    crate::plot::write_comparison(
        scenario,
        &rp.figure_rows,
        &rq.figure_rows,
        &out_dir.join("comparison.svg"),
    )?;
    if !rp.figure_rows.is_empty() && !rq.figure_rows.is_empty() {
        let runs = [
            crate::replay::ReplayRun::new(scenario, "pinv", &rp.figure_rows, &rp.summary)?,
            crate::replay::ReplayRun::new(scenario, "qp", &rq.figure_rows, &rq.summary)?,
        ];
        crate::replay::write_replay(scenario, &runs, &out_dir.join("replay.html"))?;
    }
    Ok(Comparison {
        pinv: rp,
        qp: rq,
        table,
    })
}

/// Several controllers on one problem: what [`compare_many_to_dir`] produced.
#[derive(Debug)]
pub struct ManyComparison {
    /// One run per scenario file: its label (the scenario's name, made
    /// unique) and its report.
    pub runs: Vec<(String, RunReport)>,
    /// The table (Markdown), one column per run, also in `comparison.md`.
    pub table: String,
}

impl ManyComparison {
    /// The runs that stopped early or failed, with their errors.
    pub fn failed(&self) -> Vec<(&str, &Error)> {
        self.runs
            .iter()
            .filter_map(|(n, r)| r.outcome.error.as_ref().map(|e| (n.as_str(), e)))
            .collect()
    }
}

/// The scenario files of a comparison must pose the same problem: the same
/// robot, initial state, task, trajectory, obstacles, time step and
/// duration; their `[controller]` tables and integrators (how each law is
/// applied: continuous feedback or a zero-order hold) may differ. The error
/// names the first part that differs.
pub fn check_same_problem(scenarios: &[Scenario]) -> Result<()> {
    let Some(first) = scenarios.first() else {
        return Err(Error::param("compare", "give at least one scenario file"));
    };
    for s in &scenarios[1..] {
        let parts: [(&str, bool); 6] = [
            (
                "robot",
                s.robot.name() == first.robot.name() && format!("{:?}", s.robot) == format!("{:?}", first.robot),
            ),
            ("initial.q", s.q0 == first.q0),
            ("task", s.task == first.task),
            ("trajectory", s.reference == first.reference),
            (
                "obstacles",
                format!("{:?}", s.obstacles) == format!("{:?}", first.obstacles),
            ),
            (
                "simulation",
                s.simulation.dt == first.simulation.dt && s.simulation.duration == first.simulation.duration,
            ),
        ];
        if let Some((what, _)) = parts.iter().find(|(_, same)| !same) {
            return Err(Error::param(
                what.to_string(),
                format!(
                    "'{}' and '{}' differ in [{what}]: a comparison runs controllers on one problem",
                    first.name, s.name
                ),
            ));
        }
    }
    Ok(())
}

/// Labels for the runs: the scenario names, with `-2`, `-3`, … where they
/// repeat, made safe as folder names.
pub fn run_labels(scenarios: &[Scenario]) -> Vec<String> {
    let mut labels: Vec<String> = Vec::new();
    for s in scenarios {
        let base: String = s
            .name
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        let mut label = base.clone();
        let mut k = 2;
        while labels.contains(&label) || COMPARE_FILES.contains(&label.as_str()) {
            label = format!("{base}-{k}");
            k += 1;
        }
        labels.push(label);
    }
    labels
}

/// Runs each scenario with its own controller (pinv, qp, decomposed, a QP
/// with tasks, …) on the problem they share ([`check_same_problem`]) and
/// writes one folder per run (as [`run_to_dir`]), `comparison.md` (one
/// column per run), `comparison.json`, `comparison.svg` (the runs
/// overlaid on one time axis) and `replay.html` (every run in one 3D
/// replay, on one time axis).
pub fn compare_many_to_dir(scenarios: &[Scenario], out_dir: &Path) -> Result<ManyComparison> {
    compare_many_to_dir_with(scenarios, out_dir, &mut |_, _| {})
}

/// As [`compare_many_to_dir`]; `on_row` also sees every row of each run,
/// with the run's label (see [`run_labels`]).
pub fn compare_many_to_dir_with(
    scenarios: &[Scenario],
    out_dir: &Path,
    on_row: &mut dyn FnMut(&str, &LogRow),
) -> Result<ManyComparison> {
    check_same_problem(scenarios)?;
    let labels = run_labels(scenarios);
    let mut runs = Vec::with_capacity(scenarios.len());
    let mut violations = Vec::with_capacity(scenarios.len());
    // One d_s for every column: the largest stopping distance of the QP
    // files' obstacle dampers (0 when none has them).
    let mut stopping: f64 = 0.0;
    for s in scenarios {
        if let Some(c) = s.controller.qp()
            && let Some(o) = &c.obstacle_dampers
        {
            stopping = stopping.max(o.stopping);
        }
    }
    for (s, label) in scenarios.iter().zip(&labels) {
        let mut controller = s.controller()?;
        let mut v = Violations {
            stopping,
            ..Default::default()
        };
        let report = run_controller_to_dir_with(s, controller.as_mut(), &out_dir.join(label), false, &mut |r| {
            v.push(r);
            on_row(label, r)
        })?;
        violations.push(v);
        runs.push((label.clone(), report));
    }
    let opt = |v: Option<f64>, digits: usize| v.map_or("–".to_string(), |x| format!("{x:.digits$}"));
    let mut table = String::from("| |");
    for label in &labels {
        table.push_str(&format!(" {label} |"));
    }
    table.push_str(&format!("\n|---|{}\n", "---|".repeat(labels.len())));
    type Cell<'a> = Box<dyn Fn(usize, &RunReport) -> String + 'a>;
    let rows: Vec<(&str, Cell)> = vec![
        (
            "controller",
            Box::new(|i, _| scenarios[i].controller.kind().name().to_string()),
        ),
        (
            "integrator",
            Box::new(|i, _| format!("{:?}", scenarios[i].simulation.integrator).to_lowercase()),
        ),
        ("run", Box::new(|_, r| outcome_cell(r))),
        (
            "final ‖e‖",
            Box::new(|_, r| format!("{:.3e}", r.summary.tracking_error_final)),
        ),
        (
            "max ‖e‖ after the transient",
            Box::new(|_, r| opt(r.summary.tracking_error_max_after_transient, 6)),
        ),
        (
            "min distance [m]",
            Box::new(|_, r| opt(r.summary.min_obstacle_distance, 4)),
        ),
        (
            "steps closer than d_s",
            Box::new(|i, _| format!("{} (d_s = {} m)", violations[i].distance, violations[i].stopping)),
        ),
        (
            "description",
            Box::new(|i, _| scenarios[i].description.replace('|', "/")),
        ),
        (
            "min joint-limit margin",
            Box::new(|_, r| opt(r.summary.min_joint_limit_margin, 4)),
        ),
        (
            "steps outside joint limits",
            Box::new(|i, _| violations[i].joints.to_string()),
        ),
        (
            "max sideways slip [m/s]",
            Box::new(|_, r| format!("{:.1e}", r.summary.nonholonomic_residual_max)),
        ),
        ("stuck since [s]", Box::new(|_, r| opt(r.summary.stuck_since, 2))),
        (
            "mean w",
            Box::new(|_, r| format!("{:.4}", r.summary.manipulability_mean)),
        ),
        (
            "cycle time median [µs]",
            Box::new(|_, r| format!("{:.1}", r.summary.cycle_time_us.median)),
        ),
        (
            "cycle time p99 [µs]",
            Box::new(|_, r| format!("{:.1}", r.summary.cycle_time_us.p99)),
        ),
        ("statuses", Box::new(|_, r| format!("{:?}", r.summary.status_counts))),
    ];
    for (name, cell) in &rows {
        table.push_str(&format!("| {name} |"));
        for (i, (_, r)) in runs.iter().enumerate() {
            table.push_str(&format!(" {} |", cell(i, r)));
        }
        table.push('\n');
    }
    let md = out_dir.join("comparison.md");
    std::fs::write(&md, &table).map_err(write_err(&md))?;
    let json = serde_json::json!({
        "scenarios": scenarios.iter().map(|s| s.name.clone()).collect::<Vec<_>>(),
        "runs": runs.iter().zip(&violations).map(|((label, r), v)| serde_json::json!({
            "label": label,
            "summary": r.summary,
            "violations": { "distance_steps": v.distance, "joint_steps": v.joints, "stopping_distance": v.stopping },
        })).collect::<Vec<_>>(),
    });
    let jp = out_dir.join("comparison.json");
    let text = serde_json::to_string_pretty(&json).map_err(|e| Error::param("comparison", e.to_string()))?;
    std::fs::write(&jp, text + "\n").map_err(write_err(&jp))?;
    let overlay: Vec<(&str, &[LogRow])> = runs
        .iter()
        .map(|(l, r)| (l.as_str(), r.figure_rows.as_slice()))
        .collect();
    crate::plot::write_comparison_many(&scenarios[0].description, &overlay, &out_dir.join("comparison.svg"))?;
    let replay_runs = scenarios
        .iter()
        .zip(&runs)
        .map(|(s, (label, r))| crate::replay::ReplayRun::new(s, label, &r.figure_rows, &r.summary))
        .collect::<Result<Vec<_>>>()?;
    crate::replay::write_replay(&scenarios[0], &replay_runs, &out_dir.join("replay.html"))?;
    Ok(ManyComparison { runs, table })
}
