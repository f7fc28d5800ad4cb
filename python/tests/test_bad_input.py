"""Bad input from Python: wrong shapes, NaN, wrong dtypes, unknown keys,
misuse — a Python exception naming the argument, never a crash."""

import numpy as np
import pytest

import tandem

Q0 = [0.0, 0.0, 0.0, 0.785398, 1.570796]


@pytest.fixture
def robot():
    return tandem.Robot.builtin("pmm2r")


@pytest.fixture
def qp(robot):
    return tandem.QpController(robot, soft_task=True)


@pytest.mark.parametrize(
    "q",
    [
        [0.0, 0.0, 0.0],
        np.zeros(6),
        np.zeros((5, 1)),
        np.zeros((1, 5)),
        np.zeros(0),
        3.0,
    ],
)
def test_wrong_shapes_name_the_argument(qp, q):
    with pytest.raises(tandem.ValidationError) as e:
        qp.step(q, [1.0, 0.0, 0.0])
    assert e.value.field == "q"
    assert isinstance(e.value, ValueError) and isinstance(e.value, tandem.Error)
    assert "q:" in str(e.value)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_values(qp, robot, bad):
    q = np.array(Q0)
    q[3] = bad
    with pytest.raises(tandem.ValidationError, match="component 3 is not finite"):
        qp.step(q, [1.0, 0.0, 0.0])
    with pytest.raises(tandem.ValidationError) as e:
        qp.step(Q0, [1.0, bad, 0.0])
    assert e.value.field == "target"
    with pytest.raises(tandem.ValidationError) as e:
        qp.step(Q0, tandem.Target([1.0, 0.0, 0.0], velocity=[0.0, bad, 0.0]))
    assert e.value.field == "velocity"
    with pytest.raises(tandem.ValidationError):
        tandem.Kinematics(robot, q)
    with pytest.raises(tandem.ValidationError):
        robot.integrate(Q0, [0.0, bad, 0.0, 0.0], 0.01)
    with pytest.raises(tandem.ValidationError):
        robot.integrate(Q0, np.zeros(4), bad)


def test_dtypes(qp, robot):
    # Integers, float32 and lists are converted to float64.
    ref = qp.control(np.array(Q0), [1.0, 0.0, 0.0]).u
    assert np.array_equal(qp.control(np.array([0, 0, 0, 1, 2]), [1, 0, 0]).u, qp.control([0.0, 0, 0, 1, 2], [1, 0, 0]).u)
    assert qp.control(np.array(Q0, dtype=np.float32), [1.0, 0.0, 0.0]).u.dtype == np.float64
    assert np.array_equal(qp.control(tuple(Q0), np.array([1, 0, 0], dtype=np.int8)).u, ref)
    # Complex, boolean, string and object arrays are refused.
    for bad in [
        np.zeros(5, dtype=complex),
        np.zeros(5, dtype=bool),
        np.array(["a"] * 5),
        np.array([object()] * 5),
        "00000",
        ["a", "b", "c", "d", "e"],
        None,
        {"q": 1},
    ]:
        with pytest.raises(tandem.InvalidTypeError) as e:
            qp.step(bad, [1.0, 0.0, 0.0])
        assert isinstance(e.value, TypeError) and e.value.field == "q"


def test_unknown_keys_and_bad_settings(robot):
    with pytest.raises(TypeError, match="bogus"):
        tandem.QpController(robot, bogus=1)
    with pytest.raises(tandem.ValidationError) as e:
        tandem.QpController(robot, solver={"tolerances": 1e-9})
    assert e.value.field == "solver.tolerances"
    with pytest.raises(tandem.ValidationError) as e:
        tandem.QpController(robot, obstacle_dampers={"influence": 0.3, "stop": 0.1})
    assert e.value.field == "obstacle_dampers.stop"
    with pytest.raises(tandem.ValidationError) as e:
        tandem.QpController(robot, stuck_detection={"windows": 3})
    assert e.value.field == "stuck_detection.windows"
    with pytest.raises(tandem.ValidationError) as e:
        tandem.QpController(robot, slack_weight=-1.0)
    assert e.value.field == "controller.slack_weight"
    with pytest.raises(tandem.ValidationError) as e:
        tandem.QpController(robot, weights=[1.0, 1.0])
    assert e.value.field == "controller.weights"
    with pytest.raises(tandem.ValidationError) as e:
        tandem.QpController(robot, obstacle_dampers=(0.1, 0.3, 1.0))
    assert e.value.field == "controller.obstacle_dampers"
    with pytest.raises(tandem.ValidationError):
        tandem.QpController(robot, velocity_bounds=([0.1] * 4, [1.0] * 4))
    with pytest.raises(tandem.ValidationError, match="backend"):
        tandem.QpController(robot, backend="osqp")
    with pytest.raises(tandem.ValidationError, match="rows"):
        tandem.Task("orientation")
    with pytest.raises(tandem.ValidationError):
        tandem.Task("position", gain=-1.0)
    with pytest.raises(tandem.ValidationError):
        tandem.Obstacle.ball(-0.1)
    with pytest.raises(tandem.ValidationError):
        tandem.Obstacle.ball(0.1, [0.0, 0.0, 0.0], rotation=np.ones((3, 3)))
    with pytest.raises(tandem.ValidationError):
        tandem.Target([0.0, 0.0, 0.0], rotation=2 * np.eye(3))
    with pytest.raises(tandem.ValidationError):
        tandem.PostureTask(robot, [0.0, 0.0, 0.0], gain=1.0, weight=1.0)
    with pytest.raises(tandem.ValidationError):
        tandem.DecomposedController(robot, tracker="magic")


def test_files(tmp_path, problems):
    with pytest.raises(tandem.FileError) as e:
        tandem.Robot.from_file(tmp_path / "missing.toml")
    assert isinstance(e.value, OSError)
    with pytest.raises(tandem.ValidationError, match="not a built-in robot"):
        tandem.Robot.builtin("r2d2")
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[platform]\ntype = "unicycle"\nwheel_radius = 0.1\nhalf_track = 0.2\ncolour = 3\n')
    with pytest.raises(tandem.ParseError) as e:
        tandem.Robot.from_file(bad)
    assert e.value.path == str(bad)
    text = (problems / "qp_q2_obstacle.toml").read_text().replace("slack_weight = 1e6", "slack_weight = 1e6\nslack = 2")
    with pytest.raises(tandem.ParseError, match="slack"):
        tandem.Scenario.from_toml(text, base_dir=problems)
    text = (problems / "qp_q2_obstacle.toml").read_text().replace("radius = 0.1", "radius = nan")
    with pytest.raises(tandem.ValidationError) as e:
        tandem.Scenario.from_toml(text, base_dir=problems)
    assert "obstacles[0].radius" in str(e.value)
    with pytest.raises(tandem.FileError):
        tandem.run(tmp_path / "nothing.toml")
    with pytest.raises(tandem.ValidationError):
        tandem.stress("pmm2r", runs=0)
    with pytest.raises(tandem.ValidationError):
        tandem.stress("pmm2r", runs=2, shard="3/2")
    with pytest.raises(tandem.ValidationError):
        tandem.merge_stress([{"runs": "many"}])


def test_misuse_of_objects(robot):
    kin = tandem.Kinematics(robot)
    with pytest.raises(tandem.Error, match="update"):
        kin.jacobian
    kin.update(Q0)
    with pytest.raises(tandem.ValidationError):
        kin.body_frame(99)
    with pytest.raises(tandem.ValidationError):
        kin.body_frame("wheel")
    with pytest.raises(tandem.ValidationError):
        kin.jacobian_derivative(5)
    with pytest.raises(tandem.ValidationError):
        kin.manipulability("pose", measure="best")
    with pytest.raises(TypeError):
        tandem.Controller()
    out = np.zeros(4)
    with pytest.raises(tandem.ValidationError, match="out"):
        robot.integrate(Q0, np.zeros(4), 0.01, out=out)
    qp = tandem.QpController(robot)
    # An argument of the wrong class: PyO3's TypeError, naming it.
    with pytest.raises(TypeError, match="obstacle"):
        qp.world.add("ball")


def test_fuzzed_arguments_never_crash(robot):
    # Random shapes, dtypes and values: every call either works or raises a
    # tandem.Error (or a TypeError for an argument of a wrong Python type).
    rng = np.random.default_rng(7)
    qp = tandem.QpController(robot, soft_task=True, obstacle_dampers=(0.3, 0.1, 1.0))
    handle = qp.world.add(tandem.Obstacle.ball(0.1, [1.0, 0.0, 0.0]))
    kin = tandem.Kinematics(robot)
    values = [np.nan, np.inf, -np.inf, 0.0, 1e308, -1e308, 1e-308, 1.0, -3.0]
    for _ in range(400):
        n = int(rng.integers(0, 8))
        dtype = rng.choice([np.float64, np.float32, np.int64, complex, bool])
        with np.errstate(all="ignore"):
            x = rng.choice(values, size=n).astype(dtype)
        p = rng.choice(values, size=3)
        for call in [
            lambda: qp.step(x, p),
            lambda: qp.control(rng.choice(values, size=5), x),
            lambda: kin.update(x),
            lambda: robot.integrate(x, x[:4], 0.01),
            lambda: handle.set_pose(x),
            lambda: handle.set_pose(p, rpy=x),
            lambda: qp.commit(x),
            lambda: tandem.Obstacle.ball(float(p[0]), p),
        ]:
            try:
                call()
            except (tandem.Error, TypeError):
                pass
    # The controller still works.
    assert qp.step(Q0, [1.0, 0.0, 0.0]).status in {"solved", "fallback_relaxed_dampers"}


def test_a_panic_is_an_exception_not_a_crash():
    with pytest.raises(tandem.InternalError, match="boom"):
        tandem._panic_for_tests("boom")
    # The interpreter goes on.
    assert tandem.Robot.builtin("pmm2r").nq == 5
