//! The pseudo-inverse law and the certified QP on the same shipped scenario.
//!
//! Loads a scenario file (default `problems/qp_q2_obstacle.toml`: a planar
//! mobile manipulator follows a line past a disc), builds both controllers
//! from it ([`Scenario::pinv_controller`], [`Scenario::qp_controller`]),
//! simulates each in closed loop on the same targets with
//! [`tandem::sim::simulate`], summarises the logged rows with
//! [`Summary::from_rows`] and prints a small table. Exits non-zero if a run
//! stops early (divergence, persistent safe stop, …).
//!
//! Run with: `cargo run --release --example compare_qp_pinv [SCENARIO.toml]`
//!
//! [`Scenario::pinv_controller`]: tandem::problem::Scenario::pinv_controller
//! [`Scenario::qp_controller`]: tandem::problem::Scenario::qp_controller

use std::path::PathBuf;

use tandem::control::Controller;
use tandem::problem::Scenario;
use tandem::sim::{Summary, simulate};

/// Simulates the scenario with one controller and summarises the run.
fn run(scenario: &Scenario, controller: &mut dyn Controller) -> tandem::Result<Summary> {
    let mut monitor = scenario.monitor()?;
    let mut targets = scenario.reference.clone();
    let outcome = simulate(
        controller,
        &mut targets,
        &mut monitor,
        &scenario.q0,
        &scenario.simulation,
        &mut |_row| {},
    )?;
    Ok(Summary::from_rows(
        &scenario.name,
        controller.name(),
        &scenario.task,
        &outcome.rows,
        outcome.error.as_ref(),
    ))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args_os()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("problems/qp_q2_obstacle.toml"));
    let scenario = Scenario::from_file(&path)?;
    for w in &scenario.warnings {
        eprintln!("warning: {w}");
    }

    let summaries = [
        run(&scenario, &mut scenario.pinv_controller()?)?,
        run(&scenario, &mut scenario.qp_controller()?)?,
    ];
    // The stopping distance d_s the QP's obstacle dampers keep (m).
    let stopping = scenario.qp_settings()?.obstacles.map(|o| o.stopping);

    println!("scenario {} ({})", scenario.name, path.display());
    println!(
        "robot {}, {} s at dt = {} s; ‖e‖ in the task's units (m, and rad for angle rows)",
        scenario.robot.name(),
        scenario.simulation.duration,
        scenario.simulation.dt
    );
    println!(
        "T = 3 / (smallest task gain) = {} s is the transient time",
        summaries[0].transient_time
    );
    match stopping {
        Some(d_s) => println!("stopping distance of the QP's obstacle dampers: d_s = {d_s} m"),
        None => println!("the QP has no obstacle dampers"),
    }
    println!();
    println!(
        "{:<6} {:>11} {:>11} {:>13} {:>10} {:>12} {:>13}",
        "law", "final ‖e‖", "max ‖e‖", "max ‖e‖ t>T", "d_min (m)", "d_min − d_s", "median cycle"
    );
    for s in &summaries {
        // The margin left above the stopping distance (negative: inside it).
        let margin = match (s.min_obstacle_distance, stopping) {
            (Some(d), Some(d_s)) => format!("{:+.4}", d - d_s),
            _ => "-".into(),
        };
        println!(
            "{:<6} {:>11.3e} {:>11.3e} {:>13} {:>10} {:>12} {:>10.1} µs",
            s.controller,
            s.tracking_error_final,
            s.tracking_error_max,
            s.tracking_error_max_after_transient
                .map_or("-".into(), |e| format!("{e:.3e}")),
            s.min_obstacle_distance.map_or("-".into(), |d| format!("{d:.4}")),
            margin,
            s.cycle_time_us.median,
        );
    }
    println!("d_min: smallest signed distance over the run (robot–obstacle and self-collision pairs), m");
    println!();
    for s in &summaries {
        let counts: Vec<String> = s.status_counts.iter().map(|(k, n)| format!("{k} {n}")).collect();
        println!("{} statuses: {}", s.controller, counts.join(", "));
    }

    let failed: Vec<String> = summaries
        .iter()
        .filter_map(|s| s.error.as_ref().map(|e| format!("{} run stopped: {e}", s.controller)))
        .collect();
    if !failed.is_empty() {
        return Err(failed.join("; ").into());
    }
    Ok(())
}
