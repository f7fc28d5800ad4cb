//! Running a scenario to files: `trajectory.csv`, `summary.json` and the
//! figures (used by `tandem run`).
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
//! not satisfy, joined by `+`), `cycle_us`. Rows are written as they are produced, so a run that stops on
//! an error keeps its log.

use std::fs::File;
use std::io::{BufWriter, IsTerminal, Write};
use std::path::Path;

use crate::control::Controller;
use crate::error::{Error, Result};
use crate::problem::Scenario;
use crate::sim::{LogRow, SimOutcome, Summary, simulate};

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> Error + '_ {
    move |source| Error::Io {
        path: path.to_path_buf(),
        source,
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
        ",{},{},{},{},{},{},{},{},{},{},{},{},{:.3}",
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
        row.cycle_us
    );
    s
}

/// What [`run_to_dir`] produced.
#[derive(Debug)]
pub struct RunReport {
    /// The summary (also written to `summary.json`).
    pub summary: Summary,
    /// The simulation outcome (rows and early-stop error).
    pub outcome: SimOutcome,
}

/// Runs a scenario and writes `trajectory.csv`, `summary.json`,
/// `topview.svg` and `timeplots.svg` into `out_dir` (created if needed).
/// `progress` draws a progress bar on stderr when stderr is a terminal.
///
/// An early stop (non-finite state, controller error) still writes every
/// file, with the error in `summary.json`'s `error` field.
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
    std::fs::create_dir_all(out_dir).map_err(io_err(out_dir))?;
    let mut monitor = scenario.monitor()?;
    let xi_names = monitor.xi_names();
    let csv_path = out_dir.join("trajectory.csv");
    let mut csv = BufWriter::new(File::create(&csv_path).map_err(io_err(&csv_path))?);
    writeln!(csv, "{}", csv_header(scenario, &xi_names)).map_err(io_err(&csv_path))?;
    let total = (scenario.simulation.duration / scenario.simulation.dt).round() as usize + 1;
    let show = progress && std::io::stderr().is_terminal();
    let mut count = 0usize;
    let mut write_error: Option<std::io::Error> = None;
    let mut sink = |row: &LogRow| {
        if write_error.is_none()
            && let Err(e) = writeln!(csv, "{}", csv_line(row))
        {
            write_error = Some(e);
        }
        count += 1;
        if show && (count.is_multiple_of((total / 100).max(1)) || count == total) {
            let pct = count * 100 / total;
            let bar = "#".repeat(pct / 4);
            eprint!("\r{} [{bar:<25}] {pct:3}%  t = {:.2} s", scenario.name, row.t);
            if count == total {
                eprintln!();
            }
        }
    };
    let outcome = simulate(controller, &mut monitor, &scenario.q0, &scenario.simulation, &mut sink)?;
    if let Some(e) = write_error {
        return Err(io_err(&csv_path)(e));
    }
    csv.flush().map_err(io_err(&csv_path))?;
    let summary = Summary::from_rows(
        &scenario.name,
        controller.name(),
        monitor.task(),
        &outcome.rows,
        outcome.error.as_ref(),
    );
    let json_path = out_dir.join("summary.json");
    let text = serde_json::to_string_pretty(&summary).map_err(|e| Error::param("summary", e.to_string()))?;
    std::fs::write(&json_path, text + "\n").map_err(io_err(&json_path))?;
    crate::plot::write_figures(scenario, &outcome.rows, out_dir)?;
    Ok(RunReport { summary, outcome })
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

/// Steps at which a run violated a limit: distance below `d_s` (or below 0
/// without obstacle dampers) and joints outside their limits.
fn violations(rows: &[LogRow], stopping: f64) -> (usize, usize) {
    let dist = rows
        .iter()
        .filter(|r| r.min_distance.is_some_and(|d| d < stopping - 1e-3))
        .count();
    let joints = rows
        .iter()
        .filter(|r| r.min_joint_margin.is_some_and(|m| m < 0.0))
        .count();
    (dist, joints)
}

/// Runs the scenario with the pseudo-inverse and with the QP controller and
/// writes `pinv/`, `qp/` (each as [`run_to_dir`]), `comparison.md`,
/// `comparison.json` and `comparison.svg`.
pub fn compare_to_dir(scenario: &Scenario, out_dir: &Path) -> Result<Comparison> {
    let mut pinv = scenario.pinv_controller()?;
    let mut qp = scenario.qp_controller()?;
    let rp = run_controller_to_dir(scenario, &mut pinv, &out_dir.join("pinv"), false)?;
    let rq = run_controller_to_dir(scenario, &mut qp, &out_dir.join("qp"), false)?;
    let stopping = qp.settings().obstacles.map_or(0.0, |o| o.stopping);
    let opt = |v: Option<f64>, digits: usize| v.map_or("–".to_string(), |x| format!("{x:.digits$}"));
    let mut table = format!("| {} | pinv | qp |\n|---|---|---|\n", scenario.name);
    let (vp, vq) = (
        violations(&rp.outcome.rows, stopping),
        violations(&rq.outcome.rows, stopping),
    );
    let lines: Vec<(String, String, String)> = vec![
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
    std::fs::write(&md, &table).map_err(io_err(&md))?;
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
    std::fs::write(&jp, text + "\n").map_err(io_err(&jp))?;
    crate::plot::write_comparison(
        scenario,
        &rp.outcome.rows,
        &rq.outcome.rows,
        &out_dir.join("comparison.svg"),
    )?;
    Ok(Comparison {
        pinv: rp,
        qp: rq,
        table,
    })
}
