//! The `tandem` binary: default run, inspect, kinematics JSON, errors.

// docs/models.md#worked-example-pmm-2r values as printed there, not approximations of constants.
#![allow(clippy::approx_constant)]

mod common;

use std::process::Command;

use common::*;
use serde_json::Value;

fn tandem(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_tandem")).args(args).output().unwrap()
}

#[test]
fn no_arguments_runs_the_built_in_default() {
    let cwd = std::env::temp_dir().join(format!("tandem-cli-default-{}", std::process::id()));
    std::fs::create_dir_all(&cwd).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_tandem"))
        .current_dir(&cwd)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("blackboard") && text.contains("2401 steps") && text.contains("mean 1.0377"),
        "{text}"
    );
    assert!(cwd.join("out/blackboard/trajectory.csv").exists());
}

#[test]
fn inspect_every_shipped_robot() {
    for entry in std::fs::read_dir(problems_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let out = tandem(&["inspect", path.to_str().unwrap()]);
            assert!(
                out.status.success(),
                "{}: {}",
                path.display(),
                String::from_utf8_lossy(&out.stderr)
            );
            let text = String::from_utf8(out.stdout).unwrap();
            assert!(text.contains("platform:") && text.contains("EE link"), "{text}");
        }
    }
    let text = String::from_utf8(tandem(&["inspect", "car_panda"]).stdout).unwrap();
    assert!(
        text.contains("(1,1) car-like") && text.contains("δ_s = 1") && text.contains("ΔM = 9"),
        "{text}"
    );
}

#[test]
fn kinematics_json_reproduces_the_worked_example() {
    let file = problems_dir().join("pmm2r.toml");
    let out = tandem(&[
        "kinematics",
        file.to_str().unwrap(),
        "--q",
        "0,0,0,0.7853981633974483,1.5707963267948966",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let num = |v: &Value| v.as_f64().unwrap();
    assert_eq!(v["q"].as_array().unwrap().len(), 5);
    assert!((num(&v["ee_position"][1]) - 0.70711).abs() < 1e-5);
    assert_eq!(v["ee_rotation"].as_array().unwrap().len(), 3);
    let jac = v["jacobian"].as_array().unwrap();
    assert_eq!(jac.len(), 6);
    assert!(jac.iter().all(|r| r.as_array().unwrap().len() == 4));
    assert!((num(&jac[0][1]) + 0.707107).abs() < 1e-6 && (num(&jac[1][1]) - 0.2).abs() < 1e-12);
    let m = &v["manipulability"];
    assert!((num(&m["planar_position"]) - 0.591908).abs() < 1e-6);
    assert!(num(&m["position"]).abs() < 1e-9, "a planar robot has no vz row");
    assert!(m["pose"].is_number());
    assert!((num(&m["gradient"]["planar_position"][3]) + 0.066056).abs() < 1e-6);
}

#[test]
fn kinematics_from_another_directory_resolves_the_urdf() {
    let file = problems_dir().join("frankie_urdf.toml");
    let q = "0.5,-0.3,0.2,0,-0.785,0,-2.356,0,1.571,0.785";
    let out = Command::new(env!("CARGO_BIN_EXE_tandem"))
        .current_dir(std::env::temp_dir())
        .args(["kinematics", file.to_str().unwrap(), "--q", q])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let urdf: Value = serde_json::from_slice(&out.stdout).unwrap();
    let mdh: Value = serde_json::from_slice(&tandem(&["kinematics", "frankie", "--q", q]).stdout).unwrap();
    assert_eq!(urdf["jacobian"].as_array().unwrap()[0].as_array().unwrap().len(), 9);
    for key in ["ee_position", "jacobian"] {
        let flat = |v: &Value| -> Vec<f64> {
            let mut out = vec![];
            fn walk(v: &Value, out: &mut Vec<f64>) {
                match v {
                    Value::Array(a) => a.iter().for_each(|x| walk(x, out)),
                    Value::Number(n) => out.push(n.as_f64().unwrap()),
                    _ => {}
                }
            }
            walk(v, &mut out);
            out
        };
        let (a, b) = (flat(&urdf[key]), flat(&mdh[key]));
        assert_eq!(a.len(), b.len());
        assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-12), "{key}");
    }
    assert!(mdh["manipulability"]["pose"].as_f64().unwrap() > 0.01);
}

#[test]
fn kinematics_errors_are_clear() {
    let out = tandem(&["kinematics", "pmm2r", "--q", "0,0,0"]);
    assert!(!out.status.success());
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("nq = 5") && err.contains("theta"), "{err}");
    let out = tandem(&["kinematics", "pmm2r", "--q", "0,0,zero,0,0"]);
    assert!(
        String::from_utf8(out.stderr)
            .unwrap()
            .contains("('zero') is not a number")
    );
    let out = tandem(&["kinematics", "pmm2r", "--q", "0,0,NaN,0,0"]);
    assert!(!out.status.success() && String::from_utf8(out.stderr).unwrap().contains("not finite"));
    let out = tandem(&["inspect", "no/such/robot.toml"]);
    assert!(!out.status.success() && String::from_utf8(out.stderr).unwrap().contains("no/such/robot.toml"));
}

#[test]
fn help_explains_the_commands() {
    let text = String::from_utf8(tandem(&["--help"]).stdout).unwrap();
    assert!(text.contains("inspect") && text.contains("kinematics"), "{text}");
    let text = String::from_utf8(tandem(&["kinematics", "--help"]).stdout).unwrap();
    assert!(text.contains("--q") && text.contains("(x, y, θ"), "{text}");
}

/// A fresh scratch folder under the system's temporary folder.
fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("tandem-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// G0 over 0.2 s, written to `dir/g0.toml`.
fn short_g0(dir: &std::path::Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(problems_dir().join("../g0_blackboard.toml"))
        .unwrap()
        .replace("robot = \"robots/pmm2r.toml\"", "robot = \"pmm2r\"")
        .replace("duration = 24.0", "duration = 0.2");
    let path = dir.join("g0.toml");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn a_closed_stdout_ends_the_command_without_a_panic() {
    let bin = env!("CARGO_BIN_EXE_tandem");
    for args in ["robots", "inspect frankie", "kinematics pmm2r --q 0,0,0,1,1"] {
        let out = Command::new("bash")
            .arg("-c")
            .arg(format!("'{bin}' {args} | true; echo \"status ${{PIPESTATUS[0]}}\""))
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            !stderr.contains("panicked") && !stdout.contains("status 101"),
            "{args}: {stdout} {stderr}"
        );
    }
}

#[test]
fn force_never_writes_through_links_nor_deletes_a_folder() {
    let dir = scratch("force");
    let scenario = short_g0(&dir);
    let out_dir = dir.join("out");
    std::fs::create_dir_all(&out_dir).unwrap();
    // A dangling link where the CSV goes: replaced, its target never created.
    let target = dir.join("escaped.csv");
    std::os::unix::fs::symlink(&target, out_dir.join("trajectory.csv")).unwrap();
    let out = tandem(&[
        "run",
        scenario.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--force",
        "--quiet",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(!target.exists(), "written through the link");
    assert!(out_dir.join("trajectory.csv").is_file());
    // A folder named like an output file: refused, its contents kept.
    std::fs::remove_file(out_dir.join("summary.json")).unwrap();
    std::fs::create_dir_all(out_dir.join("summary.json/inner")).unwrap();
    std::fs::write(out_dir.join("summary.json/inner/data.txt"), "precious").unwrap();
    let out = tandem(&[
        "run",
        scenario.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--force",
        "--quiet",
    ]);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("is a folder"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out_dir.join("summary.json/inner/data.txt").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_run_whose_command_diverges_fails() {
    // G2's disc moved onto the robot's start, with the null-space bound
    // lifted: the repulsive potential commands millions of m/s while every
    // cycle is `exact`; the run must fail, naming the command.
    let dir = scratch("spin");
    let text = std::fs::read_to_string(problems_dir().join("../g2_obstacle.toml"))
        .unwrap()
        .replace("robot = \"robots/pmm2r.toml\"", "robot = \"pmm2r\"")
        .replace("kind = \"pinv\"", "kind = \"pinv\"\nnull_space_norm_max = inf")
        .replace("xyz = [1.5, -0.25, 0.0]", "xyz = [0.0, 0.0, 0.0]")
        .replace("duration = 24.0", "duration = 2.0");
    assert!(text.contains("xyz = [0.0, 0.0, 0.0]"));
    let path = dir.join("spin.toml");
    std::fs::write(&path, text).unwrap();
    let out = tandem(&[
        "run",
        path.to_str().unwrap(),
        "--out",
        dir.join("out").to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(out.status.code(), Some(1), "{}", String::from_utf8_lossy(&out.stdout));
    let summary: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("out/summary.json")).unwrap()).unwrap();
    assert!(
        summary["error"].as_str().unwrap().contains("command"),
        "{}",
        summary["error"]
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn keys_that_the_chosen_mode_ignores_and_a_decomposed_compare_are_refused() {
    let dir = scratch("modes");
    let g0 = std::fs::read_to_string(short_g0(&dir)).unwrap();
    for (edit, field) in [
        ("kind = \"pinv\"\ndamping = 0.1", "controller.damping"),
        ("kind = \"pinv\"\nmu_max = 0.1", "controller.mu_max"),
        (
            "kind = \"qp\"\n[controller.solver]\ntolerance = nan",
            "controller.solver.tolerance",
        ),
    ] {
        let path = dir.join("edited.toml");
        std::fs::write(&path, g0.replace("kind = \"pinv\"", edit)).unwrap();
        let out = tandem(&["run", path.to_str().unwrap(), "--out", dir.join("o").to_str().unwrap()]);
        assert!(!out.status.success(), "{edit}: accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(field), "{edit}: {err}");
        assert!(!dir.join("o").exists(), "{edit}: wrote output");
    }
    let d1 = problems_dir().join("../d1_parallel.toml");
    let out = tandem(&[
        "compare",
        d1.to_str().unwrap(),
        "--out",
        dir.join("c").to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("controller.kind"));
    assert!(!dir.join("c").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
