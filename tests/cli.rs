//! The `tandem` binary: default run, inspect, kinematics JSON, errors.

// SPEC §4.4 values as printed there, not approximations of constants.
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
