"""One control cycle: a certified QP step on a built robot.

    python python/examples/one_cycle.py
"""

import numpy as np

import tandem

robot = tandem.Robot.builtin("pmm2r")  # unicycle + planar 2R arm
print(robot.describe())

qp = tandem.QpController(
    robot,
    task=tandem.Task("planar_position", gain=2.0),  # EE (x, y), W = 2 1/s
    soft_task=True,  # J̄η + δ = b, λ_δ = 1e6
    joint_limit_dampers=(0.3, 0.05, 1.0),  # ρ_i, ρ_s (rad), ξ_q (1/s)
    obstacle_dampers=(0.3, 0.1, 1.0),  # d_i, d_s (m), ξ (1/s)
)
ball = qp.world.add(tandem.Obstacle.ball(0.1, [1.2, 0.3, 0.0], name="ball"))

q = np.array([0.0, 0.0, 0.0, np.pi / 4, np.pi / 2])  # q = (x, y, θ, q1, q2)
target = tandem.Target([0.5, 0.8, 0.0], velocity=[0.1, 0.0, 0.0])
cmd = qp.step(q, target)

print(f"status      {cmd.status}")
print(f"u           {cmd.u}  ({', '.join(robot.u_names)})")
print(f"‖e‖         {cmd.error_norm:.4e} m")
print(f"w           {cmd.manipulability:.4f}")
print(f"min dist.   {cmd.min_distance:.4f} m")
print(f"certificate {cmd.certificate}")
assert cmd.status == "solved" and cmd.certificate.certified()

kin = robot.kinematics(q)
print("EE position", kin.ee_position, "\nJ̄ =\n", kin.jacobian)
print("next q", robot.integrate(q, cmd.u, 0.01))
