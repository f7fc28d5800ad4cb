"""tandem's QP against a numpy pseudo-inverse on the same states.

The states are those of a `tandem.run` of Q2 (the blackboard line past a
disc). At each state, numpy computes the pseudo-inverse law of the
planar-position task from J̄ and the task error, u = J̄⁺ (ṗ* + W e); tandem's
pseudo-inverse controller gives the same command (to rounding), and its QP
(hard task, velocity bounds, joint and obstacle dampers) differs exactly
where a row binds.

    python python/examples/compare_qp_numpy.py
"""

import pathlib

import numpy as np

import tandem

problems = pathlib.Path(__file__).resolve().parents[2] / "problems"
scenario = tandem.Scenario(problems / "qp_q2_obstacle.toml")
robot = scenario.robot
states = tandem.run(scenario)["trajectory"]["q"][::10]

W = 2.0  # the scenario's task gain
pinv = tandem.PinvController(robot, task=tandem.Task("planar_position", gain=W))
qp = tandem.QpController(
    robot,
    task=tandem.Task("planar_position", gain=W),
    joint_limit_dampers={"influence": 0.3, "stopping": 0.05, "q_min": [-np.pi, 0.3], "q_max": [np.pi, 2.8]},
    obstacle_dampers=(0.3, 0.1, 1.0),
    obstacles=scenario.obstacles,
)
kin = robot.kinematics()
worst_pinv = 0.0
differ = 0
for k, q in enumerate(states):
    target = scenario.target(10 * k * scenario.dt)
    kin.update(q)
    J = kin.task_jacobian("planar_position")  # (2, Δm)
    e = target.position[:2] - kin.ee_position[:2]
    u_numpy = np.linalg.pinv(J) @ (target.velocity[:2] + W * e)
    u_pinv = pinv.control(q, target).u
    cmd = qp.control(q, target)
    assert cmd.status == "solved"
    worst_pinv = max(worst_pinv, np.abs(u_pinv - u_numpy).max())
    if np.abs(cmd.u - u_numpy).max() > 1e-9:
        differ += 1
        G, h = qp.inequalities()
        assert (G @ cmd.u - h).max() <= 1e-7, "every row holds"

print(f"{len(states)} states of Q2")
print(f"tandem pseudo-inverse vs numpy: max |Δu| = {worst_pinv:.2e}")
print(f"tandem QP vs numpy: {differ} states differ (a row binds there), {len(states) - differ} equal")
assert worst_pinv < 1e-10
