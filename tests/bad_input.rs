//! One test per bad input: each is a clear error naming the problem, never a
//! panic (issue 2, "Tests that must exist").

mod common;

use common::*;
use std::path::Path;
use tandem::{Error, Kinematics, MobileManipulator, SerialArm, Transform};

fn pmm2r_text() -> String {
    std::fs::read_to_string(problems_dir().join("pmm2r.toml")).unwrap()
}

fn load_str(text: &str) -> Result<MobileManipulator, Error> {
    MobileManipulator::from_toml_str(text, &problems_dir())
}

#[test]
fn unknown_key_in_a_robot_file() {
    for (table, text) in [
        (
            "top level",
            pmm2r_text().replace("name = \"pmm2r\"", "name = \"pmm2r\"\ncolour = \"red\""),
        ),
        (
            "platform",
            pmm2r_text().replace("half_track = 0.2", "half_track = 0.2\nhalf_trak = 0.2"),
        ),
        ("limits", pmm2r_text().replace("velocity_max", "velocity_maximum")),
        (
            "mount",
            pmm2r_text().replace("xyz = [0.2, 0.0, 0.0]", "xyz = [0.2, 0.0, 0.0]\nyaw = 1.0"),
        ),
        ("mdh row", pmm2r_text().replace("d = 0.5,", "d = 0.5, a = 1.0,")),
    ] {
        let err = load_str(&text).unwrap_err();
        assert!(matches!(err, Error::Parse { .. }), "{table}: {err}");
        assert!(err.to_string().contains("unknown field"), "{table}: {err}");
    }
}

#[test]
fn unknown_platform_type_lists_the_valid_ones() {
    let err = load_str(&pmm2r_text().replace("type = \"unicycle\"", "type = \"hovercraft\"")).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("hovercraft") && msg.contains("unicycle") && msg.contains("car"),
        "{msg}"
    );
}

#[test]
fn malformed_toml_reports_the_line() {
    let err = load_str("name = \"x\"\n[platform\n").unwrap_err();
    assert!(
        matches!(err, Error::Parse { .. }) && err.to_string().contains("line 2"),
        "{err}"
    );
}

#[test]
fn missing_urdf_file() {
    let text = "[platform]\ntype = \"fixed\"\n[arm]\nurdf = \"urdf/nope.urdf\"\nbase_link = \"a\"\nee_link = \"b\"\n";
    let err = load_str(text).unwrap_err();
    assert!(matches!(err, Error::Io { .. }), "{err}");
    assert!(err.to_string().contains("nope.urdf"), "{err}");
}

#[test]
fn missing_robot_file() {
    let err = MobileManipulator::from_file("does/not/exist.toml").unwrap_err();
    assert!(
        matches!(err, Error::Io { .. }) && err.to_string().contains("exist.toml"),
        "{err}"
    );
    let err = tandem::load_robot("not_a_robot").unwrap_err().to_string();
    assert!(
        err.contains("pmm2r") && err.contains("frankie"),
        "built-ins listed: {err}"
    );
}

#[test]
fn link_name_that_does_not_exist_lists_the_links() {
    let text = std::fs::read_to_string(problems_dir().join("frankie_urdf.toml"))
        .unwrap()
        .replace("panda_hand_tcp", "panda_gripper");
    let err = load_str(&text).unwrap_err();
    let Error::FrameNotFound { name, available } = err.root() else {
        panic!("{err}")
    };
    assert!(err.to_string().contains("frankie.urdf"), "names the URDF file: {err}");
    assert_eq!(name, "panda_gripper");
    assert!(available.iter().any(|l| l == "panda_hand_tcp") && available.len() > 10);
    assert!(err.to_string().contains("panda_link7"), "{err}");
}

#[test]
fn ee_not_below_base() {
    let urdf = std::fs::read_to_string(problems_dir().join("urdf/frankie.urdf")).unwrap();
    let err = SerialArm::from_urdf_str(&urdf, "panda_link3", "left_wheel", Transform::identity()).unwrap_err();
    assert!(matches!(err, Error::NoChain { .. }), "{err}");
}

const MIMIC_URDF: &str = r#"<robot name="m">
  <link name="base"/><link name="a"/><link name="b"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/><mimic joint="j1" multiplier="2"/></joint>
</robot>"#;

#[test]
fn mimic_joint_inside_the_chain() {
    let err = SerialArm::from_urdf_str(MIMIC_URDF, "base", "b", Transform::identity()).unwrap_err();
    assert!(matches!(err, Error::MimicJoint { .. }), "{err}");
    assert!(
        err.to_string().contains("j2") && err.to_string().contains("j1"),
        "{err}"
    );
    // Outside the chain it is ignored.
    assert_eq!(
        SerialArm::from_urdf_str(MIMIC_URDF, "base", "a", Transform::identity())
            .unwrap()
            .dof(),
        1
    );
}

#[test]
fn floating_joint_inside_the_chain() {
    let urdf = r#"<robot name="f"><link name="base"/><link name="a"/>
      <joint name="free" type="floating"><parent link="base"/><child link="a"/></joint></robot>"#;
    let err = SerialArm::from_urdf_str(urdf, "base", "a", Transform::identity()).unwrap_err();
    assert!(
        matches!(err, Error::UnsupportedJoint { .. }) && err.to_string().contains("floating"),
        "{err}"
    );
}

#[test]
fn malformed_urdf() {
    let err = SerialArm::from_urdf_str("<robot name='x'><link name='a'>", "a", "a", Transform::identity()).unwrap_err();
    assert!(matches!(err, Error::Urdf { .. }), "{err}");
}

#[test]
fn q_of_the_wrong_length() {
    let robot = robot_file("pmm2r.toml");
    let mut kin = Kinematics::new(&robot);
    let err = kin.update(&[0.0; 4]).unwrap_err();
    assert!(
        matches!(
            err,
            Error::DimensionMismatch {
                expected: 5,
                got: 4,
                ..
            }
        ),
        "{err}"
    );
    assert!(!kin.is_valid());
    let mut out = vec![0.0; 5];
    assert!(robot.integrate(&[0.0; 5], &[0.0; 3], 0.01, &mut out).is_err());
}

#[test]
fn nan_in_q() {
    let robot = robot_file("frankie.toml");
    let mut kin = Kinematics::new(&robot);
    let good = vec![0.1; robot.nq()];
    kin.update(&good).unwrap();
    let before = *kin.ee_pose();
    let mut bad = good.clone();
    bad[5] = f64::NAN;
    let err = kin.update(&bad).unwrap_err();
    assert!(matches!(err, Error::NonFinite { index: 5, .. }), "{err}");
    assert_eq!(*kin.ee_pose(), before, "a rejected update keeps the previous state");
    assert!(kin.q().iter().all(|v| v.is_finite()));
    let mut out = vec![0.0; robot.nq()];
    let mut u = vec![0.0; robot.n_u()];
    u[0] = f64::INFINITY;
    assert!(matches!(
        robot.integrate(&good, &u, 0.01, &mut out),
        Err(Error::NonFinite { .. })
    ));
    assert!(
        robot
            .integrate(&good, &vec![0.0; robot.n_u()], f64::NAN, &mut out)
            .is_err()
    );
}

#[test]
fn invalid_parameters() {
    // (what, file text, the field the message must name)
    let cases = [
        ("negative wheel radius", pmm2r_text().replace("wheel_radius = 0.1", "wheel_radius = -0.1"), "platform.wheel_radius"),
        ("limit vector length", pmm2r_text().replace("velocity_max = [0.5, 1.0]", "velocity_max = [0.5]"), "platform.limits.velocity_max"),
        ("NaN limit", pmm2r_text().replace("velocity_max = [0.5, 1.0]", "velocity_max = [0.5, nan]"), "platform.limits.velocity_max[1]"),
        ("sigma", pmm2r_text().replace("{ sigma = 0, alpha = 0.0, d = 0.5", "{ sigma = 2, alpha = 0.0, d = 0.5"), "arm.mdh[1].sigma"),
        ("joint limits reversed", pmm2r_text().replace("q_min = -3.141592653589793, q_max = 3.141592653589793, qd_max = 1.5 },\n  { sigma = 0, alpha = 0.0, d = 0.5", "q_min = 1.0, q_max = -1.0, qd_max = 1.5 },\n  { sigma = 0, alpha = 0.0, d = 0.5"), "arm.mdh[0].q_min/q_max"),
        ("NaN joint limit", pmm2r_text().replacen("q_min = -3.141592653589793", "q_min = nan", 1), "arm.mdh[0].q_min"),
        ("zero joint speed", pmm2r_text().replacen("qd_max = 1.5", "qd_max = 0.0", 1), "arm.mdh[0].qd_max"),
        ("huge link", pmm2r_text().replace("d = 0.5,", "d = 1e308,"), "arm.mdh[1].d"),
        ("NaN mount", pmm2r_text().replace("xyz = [0.2, 0.0, 0.0]", "xyz = [0.2, nan, 0.0]"), "mount.xyz[1]"),
        ("NaN tool", pmm2r_text().replace("tool = { xyz = [0.5, 0.0, 0.0] }", "tool = { xyz = [0.5, 0.0, 0.0], rpy = [inf, 0.0, 0.0] }"), "arm.tool.rpy[0]"),
        ("NaN collision centre", pmm2r_text().replace("center = [0.0, 0.0, 0.0]", "center = [0.0, nan, 0.0]"), "collision.platform.center[1]"),
        ("negative link radius", pmm2r_text().replace("link_radius = 0.0", "link_radius = -0.1"), "collision.link_radius"),
        ("mdh and urdf", pmm2r_text().replace("[arm]\n", "[arm]\nurdf = \"urdf/frankie.urdf\"\n"), "'arm'"),
        ("no arm", pmm2r_text().split("[arm]").next().unwrap().to_string() + "[arm]\n", "'arm'"),
    ];
    for (what, text, field) in cases {
        assert_ne!(text, pmm2r_text(), "{what}: the replacement did not apply");
        let err = load_str(&text).unwrap_err();
        assert!(
            matches!(err, Error::InvalidParameter { .. } | Error::DimensionMismatch { .. }),
            "{what}: {err}"
        );
        assert!(
            err.to_string().contains(field),
            "{what}: '{err}' does not name '{field}'"
        );
    }
    // From a file, the message also names the file.
    let dir = std::env::temp_dir().join(format!("tandem-bad-input-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad_robot.toml");
    std::fs::write(&path, pmm2r_text().replace("d = 0.5,", "d = 1e308,")).unwrap();
    let err = MobileManipulator::from_file(&path).unwrap_err().to_string();
    assert!(err.contains("bad_robot.toml") && err.contains("arm.mdh[1].d"), "{err}");
    let _ = Path::new(".");
}
