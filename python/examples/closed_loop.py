"""A closed loop in pure Python: the QP follows a moving target past an
obstacle that perception reports moving, the plant is integrated with
`Robot.integrate` (zero-order hold). Plots with matplotlib when it is
installed (written to closed_loop.png), prints a summary otherwise.

    python python/examples/closed_loop.py [--plot FILE]
"""

import argparse
import time

import numpy as np

import tandem

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--plot", default="closed_loop.png", help="figure file (with matplotlib)")
parser.add_argument("--seconds", type=float, default=10.0)
args = parser.parse_args()

robot = tandem.Robot.builtin("pmm2r")
qp = tandem.QpController(
    robot,
    task=tandem.Task("planar_position", gain=2.0),
    soft_task=True,
    joint_limit_dampers=(0.3, 0.05, 1.0),
    obstacle_dampers=(0.3, 0.1, 1.0),
)
obstacle = qp.world.add(tandem.Obstacle.cylinder(1.0, 0.1, [0.9, 1.5, 0.0], name="post"))

dt = 0.01
steps = int(round(args.seconds / dt))
q = np.array([0.0, 0.0, 0.0, np.pi / 4, np.pi / 2])
target = tandem.Target([0.0, 0.0, 0.0])
log = {k: np.zeros((steps, n)) for k, n in [("q", robot.nq), ("u", robot.n_u), ("p", 3), ("p_ref", 3)]}
log.update({k: np.zeros(steps) for k in ["t", "error", "distance", "cycle_us"]})
statuses = {}
kin = robot.kinematics()
for k in range(steps):
    t = k * dt
    # The target moves along a figure eight; the post drifts towards the path.
    w = 0.3
    target.position = [0.5 + 0.4 * np.sin(w * t), 0.8 + 0.2 * np.sin(2 * w * t), 0.0]
    target.velocity = [0.4 * w * np.cos(w * t), 0.4 * w * np.cos(2 * w * t), 0.0]
    obstacle.set_pose([0.9, 1.5 - 0.05 * t, 0.0])
    obstacle.set_velocity([0.0, -0.05, 0.0])
    t0 = time.perf_counter()
    cmd = qp.step(q, target)
    log["cycle_us"][k] = (time.perf_counter() - t0) * 1e6
    statuses[cmd.status] = statuses.get(cmd.status, 0) + 1
    kin.update(q)
    log["t"][k], log["q"][k], log["u"][k] = t, q, cmd.u
    log["p"][k], log["p_ref"][k] = kin.ee_position, target.position
    log["error"][k], log["distance"][k] = cmd.error_norm, cmd.min_distance
    q = robot.integrate(q, cmd.u, dt)

print(f"{steps} cycles: statuses {statuses}")
print(f"max ‖e‖ after 3 s: {log['error'][log['t'] > 3].max():.3e} m, min distance {log['distance'].min():.4f} m")
print(f"Python step call: median {np.median(log['cycle_us']):.1f} µs")
assert log["distance"].min() >= 0.1 - 1e-3, "the stopping distance holds"

try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    print("(matplotlib is not installed: no figure)")
else:
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.5))
    a.plot(log["p_ref"][:, 0], log["p_ref"][:, 1], "k--", lw=1, label="target")
    a.plot(log["p"][:, 0], log["p"][:, 1], label="EE")
    a.plot(log["q"][:, 0], log["q"][:, 1], label="platform")
    a.add_patch(plt.Circle((0.9, 1.5 - 0.05 * args.seconds), 0.1, color="0.6", label="post (final)"))
    a.set_aspect("equal")
    a.set_xlabel("x [m]")
    a.set_ylabel("y [m]")
    a.legend()
    b.semilogy(log["t"], log["error"], label="‖e‖ [m]")
    b.plot(log["t"], log["distance"], label="min distance [m]")
    b.axhline(0.1, color="r", lw=0.8, ls=":", label="d_s")
    b.set_xlabel("t [s]")
    b.legend()
    fig.tight_layout()
    fig.savefig(args.plot, dpi=120)
    print(f"wrote {args.plot}")
