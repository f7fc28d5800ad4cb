"""Per-cycle overhead of a Python `step` call over the Rust cycle.

The same closed-loop states are replayed three ways, interleaved in rounds
so that the machine's noise hits each alike:

* rust:   the controller's `step` called from Rust, timed inside Rust
          (`tandem._rust_step_times`);
* python: `controller.step(q, target)` from Python with a float64 q and a
          `tandem.Target`, timed around the call with perf_counter_ns (the
          timer's own cost is measured and printed);
* numpy:  a pure-numpy pseudo-inverse step on the same states, from the
          Jacobian and the task error (`np.linalg.pinv(J) @ (v + W e)`),
          alone and with the kinematics computed by `tandem.Kinematics`.

Each controller is built afresh for each pass, so every pass sees the same
sequence of commands. Prints medians in µs.

    python python/bench/step_overhead.py [--states 2000] [--rounds 7]
"""

import argparse
import platform
import time

import numpy as np

import tandem


def make_qp(robot, rows, gain, obstacles):
    qp = tandem.QpController(
        robot,
        task=tandem.Task(rows, gain=gain),
        soft_task=True,
        joint_limit_dampers=(0.2, 0.02, 1.0),
        obstacle_dampers=(0.3, 0.05, 1.0),
        obstacle_rows=8,
    )
    for o in obstacles:
        qp.world.add(o)
    return qp


def record(robot, rows, gain, obstacles, n, dt=0.01):
    """The states and targets of a closed loop following a moving target."""
    qp = make_qp(robot, rows, gain, obstacles)
    kin = robot.kinematics()
    q = np.zeros(robot.nq)
    if robot.name == "pmm2r":
        q[3:] = [np.pi / 4, np.pi / 2]
    else:
        q[3:] = [0.0, -0.5, 0.0, -2.0, 0.0, 1.6, 0.8]
    kin.update(q)
    p0 = kin.ee_position
    qs, ps, vs = [], [], []
    for k in range(n):
        t = k * dt
        p = p0 + 0.2 * np.array([np.sin(0.5 * t), 1 - np.cos(0.5 * t), 0.0])
        v = 0.1 * np.array([np.cos(0.5 * t), np.sin(0.5 * t), 0.0])
        qs.append(q.copy())
        ps.append(p)
        vs.append(v)
        cmd = qp.step(q, tandem.Target(p, velocity=v))
        q = robot.integrate(q, cmd.u, dt)
    return np.array(qs), np.array(ps), np.array(vs)


def timer_cost(n=20000):
    pc = time.perf_counter_ns
    t = np.empty(n)
    for i in range(n):
        t0 = pc()
        t[i] = pc() - t0
    return np.median(t) / 1e3


def python_pass(ctl, qs, targets):
    pc = time.perf_counter_ns
    out = np.empty(len(qs))
    step = ctl.step
    for i in range(len(qs)):
        q, target = qs[i], targets[i]
        t0 = pc()
        step(q, target)
        out[i] = pc() - t0
    return out / 1e3


def numpy_pass(robot, rows, gain, qs, ps, vs):
    pc = time.perf_counter_ns
    kin = robot.kinematics()
    sel = {"planar_position": 2, "position": 3}[rows]
    pure, total = np.empty(len(qs)), np.empty(len(qs))
    for i in range(len(qs)):
        t0 = pc()
        kin.update(qs[i])
        J = kin.task_jacobian(rows)
        e = ps[i, :sel] - kin.ee_position[:sel]
        t1 = pc()
        u = np.linalg.pinv(J) @ (vs[i, :sel] + gain * e)
        t2 = pc()
        pure[i], total[i] = t2 - t1, t2 - t0
    assert u.shape == (robot.n_eta,)
    return pure / 1e3, total / 1e3


def bench(name, rows, gain, obstacles, n, rounds):
    robot = tandem.Robot.builtin(name)
    qs, ps, vs = record(robot, rows, gain, obstacles, n)
    targets = [tandem.Target(p, velocity=v) for p, v in zip(ps, vs)]
    # The two passes must give the same commands (same states, same memory).
    a, b = make_qp(robot, rows, gain, obstacles), make_qp(robot, rows, gain, obstacles)
    tandem._rust_step_times(a, qs[:50], ps[:50])
    for q, p in zip(qs[:50], ps[:50]):
        b.step(q, p)
    assert np.array_equal(a.step(qs[50], ps[50]).u, b.step(qs[50], ps[50]).u)
    rust, py, pure, total = [], [], [], []
    for _ in range(rounds):
        rust.append(tandem._rust_step_times(make_qp(robot, rows, gain, obstacles), qs, ps))
        py.append(python_pass(make_qp(robot, rows, gain, obstacles), qs, targets))
        p_, t_ = numpy_pass(robot, rows, gain, qs, ps, vs)
        pure.append(p_)
        total.append(t_)
    med = lambda xs: float(np.median(np.concatenate(xs)))
    statuses = {}
    c = make_qp(robot, rows, gain, obstacles)
    for q, t in zip(qs, targets):
        s = c.step(q, t).status
        statuses[s] = statuses.get(s, 0) + 1
    return {
        "robot": name,
        "obstacles": len(obstacles),
        "rust": med(rust),
        "python": med(py),
        "overhead": med(py) - med(rust),
        "numpy_pinv": med(pure),
        "numpy_pinv_with_kinematics": med(total),
        "statuses": statuses,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--states", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=7)
    a = ap.parse_args()
    print(f"tandem {tandem.__version__}, numpy {np.__version__}, Python {platform.python_version()}, {platform.machine()}")
    print(f"{a.states} states × {a.rounds} rounds; perf_counter_ns pair: {timer_cost():.3f} µs (included in 'python' and 'numpy')")
    balls = [tandem.Obstacle.ball(0.1, [1.0 + 0.3 * i, -0.6 + 0.4 * (i % 4), 0.5]) for i in range(10)]
    cases = [
        ("pmm2r", "planar_position", 2.0, [tandem.Obstacle.cylinder(1.0, 0.1, [1.5, -0.3, 0.0])]),
        ("frankie", "position", 2.0, balls),
    ]
    print()
    print("| robot | obstacles | Rust step | Python step | overhead | numpy pinv | numpy pinv + tandem kinematics |")
    print("|---|---|---|---|---|---|---|")
    for name, rows, gain, obstacles in cases:
        r = bench(name, rows, gain, obstacles, a.states, a.rounds)
        print(
            f"| {r['robot']} | {r['obstacles']} | {r['rust']:.2f} µs | {r['python']:.2f} µs | "
            f"{r['overhead']:.2f} µs | {r['numpy_pinv']:.2f} µs | {r['numpy_pinv_with_kinematics']:.2f} µs |"
        )
        print(f"  (QP statuses: {r['statuses']})")


if __name__ == "__main__":
    main()
