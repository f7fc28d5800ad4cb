"""Controllers driven from Python: builders, commands, obstacle handles,
and closed loops that reproduce `tandem run` to 1e−12."""

import numpy as np
import pytest

import tandem

Q0 = np.array([0.0, 0.0, 0.0, np.pi / 4, np.pi / 2])


@pytest.fixture
def pmm2r():
    return tandem.Robot.builtin("pmm2r")


def closed_loop(scenario, controller, rows):
    """Steps the controller with the scenario's targets and integrates the
    plant with a zero-order hold; returns the worst |Δq| and |Δu| against
    the rows of a `tandem.run` trajectory."""
    robot = scenario.robot
    q = scenario.q0
    worst_q = worst_u = 0.0
    for k in range(scenario.n_steps):
        worst_q = max(worst_q, np.abs(q - rows["q"][k]).max())
        cmd = controller.step(q, scenario.target(k * scenario.dt))
        worst_u = max(worst_u, np.abs(cmd.u - rows["u"][k]).max())
        q = robot.integrate(q, cmd.u, scenario.dt)
    return worst_q, worst_u


def test_a_python_loop_reproduces_tandem_run_on_q2(problems):
    scenario = tandem.Scenario(problems / "qp_q2_obstacle.toml")
    assert scenario.integrator == "zoh"
    result = tandem.run(scenario)
    rows = result["trajectory"]
    assert not result["failed"]
    assert len(rows["t"]) == scenario.n_steps > 2000
    # The file's controller, built by the scenario.
    worst_q, worst_u = closed_loop(scenario, scenario.controller(), rows)
    assert worst_q <= 1e-12 and worst_u <= 1e-12, (worst_q, worst_u)
    # The same QP built from Python, key by key as the file says.
    robot = scenario.robot
    qp = tandem.QpController(
        robot,
        task=tandem.Task("planar_position", gain=2.0),
        soft_task=True,
        slack_weight=1e6,
        obstacle_dampers=(0.3, 0.1, 1.0),
        joint_limit_dampers={"influence": 0.3, "stopping": 0.05, "gain": 1.0, "q_min": [-np.pi, 0.3], "q_max": [np.pi, 2.8]},
        criteria=[tandem.Criterion.obstacle(0.02, 0.5)],
        obstacles=[tandem.Obstacle.cylinder(1.0, 0.1, [1.5, -0.3, 0.0], name="disc")],
    )
    worst_q, worst_u = closed_loop(scenario, qp, rows)
    assert worst_q <= 1e-12 and worst_u <= 1e-12, (worst_q, worst_u)
    # And through the builder, with the obstacle added to the world after
    # it is built: as many obstacle rows as the file's QP has (one per pair
    # of its initial world).
    no_dampers = tandem.QpController(
        robot,
        task=tandem.Task("planar_position", gain=2.0),
        soft_task=True,
        slack_weight=1e6,
        joint_limit_dampers={"influence": 0.3, "stopping": 0.05, "gain": 1.0, "q_min": [-np.pi, 0.3], "q_max": [np.pi, 2.8]},
        obstacles=[tandem.Obstacle.cylinder(1.0, 0.1, [1.5, -0.3, 0.0], name="disc")],
    )
    pairs = qp.n_inequalities - no_dampers.n_inequalities
    qp2 = (
        tandem.QpController.builder(robot)
        .task(tandem.Task("planar_position", gain=2.0))
        .soft_task(True)
        .obstacle_dampers(0.3, 0.1, 1.0)
        .obstacle_rows(pairs)
        .joint_limit_dampers(0.3, 0.05, 1.0, q_min=[-np.pi, 0.3], q_max=[np.pi, 2.8])
        .criterion(tandem.Criterion.obstacle(0.02, 0.5))
        .build()
    )
    qp2.world.add(tandem.Obstacle.cylinder(1.0, 0.1, [1.5, -0.3, 0.0], name="disc"))
    assert qp2.n_inequalities == qp.n_inequalities
    worst_q, worst_u = closed_loop(scenario, qp2, rows)
    assert worst_q <= 1e-12 and worst_u <= 1e-12, (worst_q, worst_u)
    assert np.all(rows["status"] == "solved")


def test_the_coordinated_qp_from_python_equals_its_scenario(problems):
    scenario = tandem.Scenario(problems / "s1_whiteboard_coordinated.toml")
    robot = scenario.robot
    rows = tandem.run(scenario)["trajectory"]
    qa0 = [-0.6731, -1.2138, 0.1271, -2.745, -1.4253, 2.1943, -0.8305]
    qp = tandem.QpController(
        robot,
        task=tandem.Task("pose", gain=2.0, orientation_gain=2.0),
        soft_task=True,
        slack_weight=1e6,
        wheel_speed_max=15.0,
        joint_limit_dampers=(0.2, 0.02, 1.0),
        obstacle_dampers={"influence": 0.25, "stopping": 0.03, "gain": 1.0, "rows": 8},
        obstacles=scenario.obstacles,
        tasks=[
            tandem.TrackedPlannerTask(robot, qa0, weight=10.0, gain_k=[2.0, 100.0, 6.0], heading=np.pi / 2),
            tandem.PostureTask(robot, qa0, gain=1.0, weight=0.1),
        ],
        stuck_detection={"window": 100},
    )
    worst_q, worst_u = closed_loop(scenario, qp, rows)
    assert worst_q <= 1e-12 and worst_u <= 1e-12, (worst_q, worst_u)


def test_one_cycle_command(pmm2r):
    qp = tandem.QpController(pmm2r, task=tandem.Task("planar_position", gain=2.0), soft_task=True)
    cmd = qp.step(Q0, tandem.Target([1.0, 0.2, 0.0]))
    assert cmd.status == "solved" and cmd.status_detail == "solved"
    assert isinstance(cmd.u, np.ndarray) and cmd.u.dtype == np.float64 and cmd.u.shape == (4,)
    assert np.array_equal(cmd.eta, cmd.u[:4]) and cmd.zeta.shape == (0,)
    assert cmd.certificate.certified() and cmd.certificate.primal <= tandem.Certificate.PRIMAL_TOLERANCE
    assert cmd.error_norm > 0 and cmd.min_distance is None and not cmd.stuck
    assert cmd.fallback is None and cmd.unmet == [] and not cmd.is_safe_stop
    d = cmd.diagnostics()
    assert d["certificate"]["primal"] == cmd.certificate.primal
    # A bare position is a target at rest.
    assert np.array_equal(qp.control(Q0, [1.0, 0.2, 0.0]).u, cmd.u)


def test_control_does_not_change_the_memory_and_commit_does(pmm2r):
    qp = tandem.QpController(
        pmm2r, task=tandem.Task("planar_position", gain=2.0), acceleration_limit=(1.0, 0.01), soft_task=True
    )
    target = tandem.Target([2.0, 1.0, 0.0])
    a = qp.control(Q0, target).u.copy()
    b = qp.control(Q0, target).u.copy()
    assert np.array_equal(a, b)
    # The acceleration limit holds u within a·dt of the previous step's.
    assert np.abs(a).max() <= 0.01 + 1e-12
    qp.commit(a)
    c = qp.control(Q0, target).u
    assert np.abs(c - a).max() <= 0.01 + 1e-12 and np.abs(c).max() > np.abs(a).max()


def test_obstacle_handles(pmm2r):
    qp = tandem.QpController(pmm2r, soft_task=True, obstacle_dampers=(0.3, 0.1, 1.0))
    world = qp.world
    assert len(world) == 0
    ball = world.add(tandem.Obstacle.ball(0.1, [1.2, 0.3, 0.0], name="ball"))
    box = world.add(tandem.Obstacle.cuboid([0.1, 0.2, 0.3], [3.0, 0.0, 0.0], rpy=[0.0, 0.0, 0.3]))
    assert len(world) == 2 and ball.alive and ball.name == "ball" and ball != box
    assert world.handles() == [ball, box]
    target = tandem.Target([0.5, 0.8, 0.0])
    d0 = qp.step(Q0, target).min_distance
    ball.set_pose([0.9, 0.3, 0.0])
    assert np.array_equal(ball.pose[:3, 3], [0.9, 0.3, 0.0])
    ball.set_velocity([0.0, -0.1, 0.0])
    d1 = qp.step(Q0, target).min_distance
    assert d1 < d0
    # Reports are kept for the pairs within the broad-phase cutoff (0.5 m):
    # the ball's, not the far cuboid's.
    reports = world.distances()
    assert {r["other"] for r in reports} == {"ball"}
    assert all(r["exact"] for r in reports)
    assert min(r["distance"] for r in reports) == pytest.approx(world.min_distance)
    ball.remove()
    assert not ball.alive and len(world) == 1
    with pytest.raises(tandem.UnknownObstacleError):
        ball.set_pose([0.0, 0.0, 0.0])
    with pytest.raises(tandem.UnknownObstacleError):
        ball.remove()
    world.clear()
    assert len(world) == 0


def test_moving_obstacle_as_the_simulator_moves_it(problems):
    # S2 has no moving obstacle; give Q2's disc a velocity and follow it
    # from Python with set_pose, as the simulator does.
    text = (problems / "qp_q2_obstacle.toml").read_text().replace(
        'xyz = [1.5, -0.3, 0.0]', 'xyz = [1.5, -0.3, 0.0]\nvelocity = [0.0, 0.02, 0.0]'
    )
    scenario = tandem.Scenario.from_toml(text, base_dir=problems)
    rows = tandem.run(scenario)["trajectory"]
    ctl = scenario.controller()
    (disc,) = ctl.world.handles()
    p0 = disc.pose[:3, 3].copy()
    q = scenario.q0
    worst = 0.0
    for k in range(scenario.n_steps):
        t = k * scenario.dt
        disc.set_pose(p0 + t * np.array([0.0, 0.02, 0.0]))
        cmd = ctl.step(q, scenario.target(t))
        worst = max(worst, np.abs(cmd.u - rows["u"][k]).max())
        q = scenario.robot.integrate(q, cmd.u, scenario.dt)
    assert worst <= 1e-12


def test_pinv_and_decomposed_controllers(pmm2r):
    pinv = tandem.PinvController(pmm2r, task=tandem.Task("planar_position", gain=2.0))
    cmd = pinv.step(Q0, [1.0, 0.5, 0.0])
    assert cmd.status == "exact" and cmd.certificate is None
    damped = tandem.PinvController.builder(pmm2r).pseudo_inverse("damped", mu=0.1).build()
    assert damped.step(Q0, [1.0, 0.5, 0.0]).status == "damped"
    assert isinstance(damped, tandem.PinvController) and damped.name == "pinv"
    dec = tandem.DecomposedController(pmm2r, task=tandem.Task("planar_position", gain=1.0), heading=0.0)
    c = dec.step(Q0, tandem.Target([1.0, 0.5, 0.0], velocity=[0.1, 0.0, 0.0]))
    assert c.u.shape == (4,) and c.state_rate.shape == (1,)
    assert dec.state.shape == (1,) and dec.platform_reference.shape == (3,)
    dec.state = [0.2]
    assert dec.state[0] == 0.2
    b = tandem.DecomposedController.builder(pmm2r).feasible_tracker([1.0, 2.0, 3.0]).heading("tangent").build()
    assert b.name == "decomposed"


def test_qp_settings_and_rows(pmm2r):
    b = tandem.QpController.builder(pmm2r).soft_task(True).joint_limit_dampers(0.2, 0.02)
    s = b.settings()
    assert s["soft_task"] and s["joint_limit_dampers"]["influence"] == 0.2
    assert np.array_equal(s["velocity_upper"], pmm2r.velocity_bounds[1])
    qp = b.build()
    assert qp.settings["slack_weight"] == 1e6
    qp.step(Q0, [1.0, 0.2, 0.0])
    G, h = qp.inequalities()
    assert G.shape == (qp.n_inequalities, pmm2r.n_u) and h.shape == (qp.n_inequalities,)
    assert qp.solved_by in {"closed_form", "active_set"} and not qp.clarabel_called
    assert qp.recertify().certified()
    clarabel = tandem.QpController(pmm2r, soft_task=True, backend="clarabel", solver={"tolerance": 1e-10})
    assert clarabel.settings["solver"]["backend"] == "clarabel"
    assert clarabel.step(Q0, [1.0, 0.2, 0.0]).solver_iterations > 0


def test_contract_tasks_and_limits(pmm2r):
    platform = tandem.PlatformPoseTask(pmm2r, [0.0, 0.0, 0.0], gain=1.0, weight=1.0)
    posture = tandem.PostureTask(pmm2r, [0.5, 1.0], gain=1.0, weight=0.1)
    limit = tandem.Limit.velocity_box(pmm2r, [-0.2] * 4, [0.2] * 4)
    qp = (
        tandem.QpController.builder(pmm2r)
        .soft_task(True)
        .add_task(platform)
        .add_task(posture)
        .add_limit(limit)
        .build()
    )
    c0 = qp.step(Q0, [0.2, 0.7, 0.0])
    assert c0.task_errors.shape == (2,) and c0.status == "solved"
    assert np.abs(c0.u).max() <= 0.2 + 1e-9
    # The task object stays live: a new platform target changes the next cycle.
    platform.set_target([1.0, 0.0, 0.0])
    assert np.array_equal(platform.pose, [1.0, 0.0, 0.0])
    c1 = qp.step(Q0, [0.2, 0.7, 0.0])
    assert c1.task_errors[0] == pytest.approx(1.0) and not np.array_equal(c0.u, c1.u)
    strict = tandem.QpController(pmm2r, soft_task=True, tasks=[posture], priorities="strict")
    assert strict.settings["priorities"] == "strict"
    assert strict.step(Q0, [0.2, 0.7, 0.0]).status == "solved"
    assert (limit.name, limit.rows) == ("velocity", 8)
