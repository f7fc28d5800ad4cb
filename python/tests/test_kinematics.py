"""Kinematics through the binding: the same numbers as the Rust library
(`tandem kinematics`, which prints every float with all its digits),
documented shapes and dtypes."""

import json
import subprocess

import numpy as np
import pytest

import tandem

# Configurations of each built-in robot (q layout of robot.q_names).
STATES = {
    "pmm2r": [[0.0, 0.0, 0.0, 0.785398, 1.570796], [0.3, -1.2, 2.5, -0.7, 2.1]],
    "frankie": [
        [0.39, -1.1, 0.02, 0.2945, -0.1221, 0.3099, -1.9093, -1.8356, 2.4939, -0.4119],
        [1.0, 2.0, -3.0, 0.1, 0.2, -0.3, -1.4, 0.5, 1.6, 0.7],
    ],
    "omni_panda": [[0.5, -0.5, 1.0, 0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.8]],
    "car_panda": [[0.2, 0.1, 0.3, 0.25, 0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.8]],
}

ROWS = ["position", "pose", "planar", "planar_position"]


def rust_kinematics(tandem_bin, robot, q):
    out = subprocess.run(
        [tandem_bin, "kinematics", robot, "--q", ",".join(repr(float(x)) for x in q)],
        check=True,
        capture_output=True,
        text=True,
    )
    return json.loads(out.stdout)


@pytest.mark.parametrize("name,q", [(n, q) for n, qs in STATES.items() for q in qs])
def test_kinematics_equal_the_rust_values(tandem_bin, name, q):
    robot = tandem.Robot.builtin(name)
    assert robot.nq == len(q)
    ref = rust_kinematics(tandem_bin, name, q)
    kin = tandem.Kinematics(robot, q)
    assert np.abs(kin.ee_position - ref["ee_position"]).max() <= 1e-15
    assert np.abs(kin.ee_rotation - np.array(ref["ee_rotation"])).max() <= 1e-15
    assert np.abs(kin.jacobian - np.array(ref["jacobian"])).max() <= 1e-15
    w = ref["manipulability"]
    for rows in ROWS:
        assert abs(kin.manipulability(rows) - w[rows]) <= 1e-15, rows
        value, grad = kin.manipulability_gradient(rows)
        assert value == kin.manipulability(rows)
        assert np.abs(grad - np.array(w["gradient"][rows])).max() <= 1e-15, rows
    for rows in ["position", "pose", "planar_position"]:
        assert abs(kin.arm_manipulability(rows) - w[f"arm_{rows}"]) <= 1e-15
    assert robot.q_names == ref["q_names"]
    assert robot.eta_names == ref["eta_names"]


def test_the_readme_values():
    # The README's "library in ten lines": PMM-2R at q = (0, 0, 0, π/4, π/2).
    robot = tandem.Robot.builtin("pmm2r")
    kin = robot.kinematics([0.0, 0.0, 0.0, 0.785398, 1.570796])
    assert abs(kin.ee_position[1] - 0.70711) < 1e-5
    assert kin.jacobian.shape == (6, 4)
    assert abs(kin.manipulability("planar_position") - 0.591908) < 1e-6


def test_shapes_dtypes_and_frames():
    robot = tandem.Robot.builtin("frankie")
    q = np.array(STATES["frankie"][0])
    kin = tandem.Kinematics(robot, q)
    n_eta, nq = robot.n_eta, robot.nq
    for value, shape in [
        (kin.q, (nq,)),
        (kin.ee_pose, (4, 4)),
        (kin.ee_position, (3,)),
        (kin.ee_rotation, (3, 3)),
        (kin.platform_pose, (4, 4)),
        (kin.jacobian, (6, n_eta)),
        (kin.task_jacobian("pose"), (6, n_eta)),
        (kin.task_jacobian("planar_position"), (2, n_eta)),
        (kin.jacobian_derivative(3), (6, n_eta)),
        (kin.platform_velocity_map, (3, robot.delta_m)),
        (kin.body_frame("platform"), (4, 4)),
        (kin.point_jacobian(4, kin.body_frame(4)[:3, 3]), (3, n_eta)),
        (kin.manipulability_gradient("pose")[1], (nq,)),
    ]:
        assert isinstance(value, np.ndarray)
        assert value.dtype == np.float64
        assert value.shape == shape
        assert value.flags.c_contiguous
    # The EE pose: rotation and translation blocks, last row (0, 0, 0, 1).
    pose = kin.ee_pose
    assert np.array_equal(pose[:3, :3], kin.ee_rotation)
    assert np.array_equal(pose[:3, 3], kin.ee_position)
    assert np.array_equal(pose[3], [0.0, 0.0, 0.0, 1.0])
    # The platform frame is Trans(x, y, 0)·Rz(θ).
    x, y, th = q[:3]
    assert np.allclose(kin.platform_pose[:3, 3], [x, y, 0.0])
    assert np.allclose(kin.platform_pose[:2, :2], [[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    # Task rows select rows of J̄.
    assert np.array_equal(kin.task_jacobian("planar"), kin.jacobian[[0, 1, 5]])
    # The point Jacobian of the EE origin on the last body is J̄'s linear rows.
    pj = kin.point_jacobian(robot.n_joints, kin.ee_position)
    assert np.abs(pj - kin.jacobian[:3]).max() < 1e-12
    # J̄ is the derivative of the EE position along q̇ = S(q) u.
    u = np.linspace(-0.3, 0.4, robot.n_u)
    h = 1e-6
    qn = robot.integrate(q, u, h)
    pn = tandem.Kinematics(robot, qn).ee_position
    assert np.abs((pn - kin.ee_position) / h - kin.jacobian[:3] @ u[:n_eta]).max() < 1e-5


def test_a_fixed_array_is_read_not_copied_and_not_changed():
    robot = tandem.Robot.builtin("pmm2r")
    q = np.array([0.1, 0.2, 0.3, 0.4, 0.5])
    before = q.copy()
    kin = tandem.Kinematics(robot)
    kin.update(q)
    assert np.array_equal(q, before)
    # A strided view and a list give the same numbers.
    wide = np.zeros(10)
    wide[::2] = q
    kin2 = tandem.Kinematics(robot, wide[::2])
    kin3 = tandem.Kinematics(robot, list(q))
    assert np.array_equal(kin2.jacobian, kin.jacobian)
    assert np.array_equal(kin3.ee_pose, kin.ee_pose)


def test_robot_properties():
    robot = tandem.Robot.builtin("frankie")
    assert (robot.nq, robot.n_eta, robot.n_u, robot.n_joints) == (10, 9, 9, 7)
    assert robot.q_names[:3] == ["x", "y", "theta"]
    assert len(robot.joint_names) == 7
    limits = robot.joint_limits
    assert set(limits) == {"q_min", "q_max", "qd_max"}
    assert all(v.shape == (7,) and v.dtype == np.float64 for v in limits.values())
    assert np.all(limits["q_min"] < limits["q_max"])
    lower, upper = robot.velocity_bounds
    assert lower.shape == upper.shape == (robot.n_u,)
    car = tandem.Robot.builtin("car_panda")
    assert car.delta_s == 1 and car.n_u == car.n_eta + 1
    assert "beta_1" in car.q_names and "zeta_1" in car.u_names
    assert {name for name, _ in tandem.builtin_robots()} >= {"pmm2r", "frankie", "omni_panda", "car_panda"}
    assert "nq = 10" in robot.describe()


def test_robot_files_and_urdf(problems):
    a = tandem.Robot.from_file(problems / "robots" / "frankie_urdf.toml")
    b = tandem.Robot.load(str(problems / "robots" / "frankie.toml"))
    assert a.nq == b.nq == 10
    urdf = problems / "robots" / "urdf" / "frankie.urdf"
    arm = tandem.Robot.from_urdf(urdf, "panda_link0", "panda_hand_tcp")
    assert arm.nq == 7 and not arm.mobile
    mobile = tandem.Robot.from_urdf(
        urdf,
        "panda_link0",
        "panda_hand_tcp",
        platform={"type": "unicycle", "wheel_radius": 0.1, "half_track": 0.25},
        mount_xyz=[0.2, 0.0, 0.3],
    )
    assert mobile.nq == 10 and mobile.n_eta == 9
    kin = mobile.kinematics(np.zeros(10))
    assert kin.ee_position.shape == (3,)
    with pytest.raises(tandem.ModelError):
        tandem.Robot.from_urdf(urdf, "panda_link0", "no_such_link")
