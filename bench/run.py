"""``make bench``: speed of the closed loop, measured side by side in one run.

Prints: the compiled closed loop (``mapaccum`` over the generated RK4 steps) vs
a Python loop over the same compiled steps vs a Python loop over sympy
``lambdify`` (numpy) functions of the same model (CTC); wall time of the whole
paper study (3 controllers x 2 s, h = 0.1 ms); microseconds per RK4 step.
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from deltactl import Delta, Params, simulate  # noqa: E402
from deltactl.simulation import disturbance_torque  # noqa: E402
from deltactl.trajectory import PaperCircle, joint_reference  # noqa: E402


def best_of(f, repeat, key=None):
    """The fastest of ``repeat`` calls: (its wall time, its result); ``key(result)`` times it instead."""
    best = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        wall = time.perf_counter() - t0
        score = key(out) if key else wall
        if best is None or score < best[0]:
            best = (score, wall, out)
    return best[1], best[2]


def lambdify_ctc_loop(robot, duration, h=1e-4):
    """The CTC closed loop with lambdified numpy functions and a Python RK4 loop."""
    from lambdify_baseline import LambdifyModel

    p, ph = robot.params, robot.params.scaled(1.3)
    plant, model = LambdifyModel(p.as_vector()), LambdifyModel(ph.as_vector())
    n = round(duration / h)
    t_half = np.arange(2 * n + 1) * h / 2
    ref = joint_reference(robot, PaperCircle(), t_half)
    d = disturbance_torque(t_half)
    Kp, Kd = 100.0, 50.0

    def rhs(x, j):
        th, dth = x[:3], x[3:]
        Mh, bh = model.reduced(th, dth)
        a = ref.ddtheta[j] - Kd * (dth - ref.dtheta[j]) - Kp * (th - ref.theta[j])
        u = Mh @ a + bh
        M, b = plant.reduced(th, dth)
        return np.concatenate([dth, np.linalg.solve(M, u + d[j] - b)])

    x = np.concatenate([ref.theta[0], ref.dtheta[0]])
    traj = [x]
    t0 = time.perf_counter()
    for k in range(n):
        k1 = rhs(x, 2 * k)
        k2 = rhs(x + h / 2 * k1, 2 * k + 1)
        k3 = rhs(x + h / 2 * k2, 2 * k + 1)
        k4 = rhs(x + h * k3, 2 * k + 2)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        traj.append(x)
    return time.perf_counter() - t0, np.array(traj)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="best of this many runs (default 5)")
    ap.add_argument("--python-duration", type=float, default=0.2,
                    help="simulated seconds for the Python loop (default 0.2)")
    ap.add_argument("--lambdify-duration", type=float, default=0.02,
                    help="simulated seconds for the lambdify loop (default 0.02)")
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    robot = Delta(Params.paper())
    t_load = time.perf_counter() - t0
    print(f"model load (compiled library cached): {t_load * 1e3:.1f} ms")
    for c in ("ctc", "smc", "nnsmc"):  # warm the mapaccum caches
        simulate(c, robot=robot, duration=0.01)

    n_paper = 20000
    print("\nCompiled closed loop (paper study: 3 controllers x 2 s, h = 0.1 ms, 20,000 RK4 steps each)")
    loop_total, study_total = 0.0, 0.0
    per_step = {}
    for c in ("ctc", "smc", "nnsmc"):
        wall, res = best_of(lambda c=c: simulate(c, robot=robot), args.repeat,
                            key=lambda r: r.metrics["wall_time_s"])
        loop = res.metrics["wall_time_s"]
        per_step[c] = loop / n_paper * 1e6
        loop_total += loop
        study_total += wall
        print(f"  {c:6s} loop {loop * 1e3:7.1f} ms ({per_step[c]:.2f} us/step), simulate() {wall * 1e3:7.1f} ms, "
              f"{robot.library.n_instructions('step_' + c)} instructions/step")
    print(f"  whole study: closed loops {loop_total:.3f} s; simulate() calls incl. reference {study_total:.3f} s")

    n_py = round(args.python_duration / 1e-4)
    print(f"\nPython loop over the same compiled step functions ({n_py} steps)")
    py_step = {}
    for c in ("ctc", "smc", "nnsmc"):
        _, res = best_of(lambda c=c: simulate(c, robot=robot, duration=args.python_duration, engine="python"),
                         max(1, args.repeat // 2), key=lambda r: r.metrics["wall_time_s"])
        py_step[c] = res.metrics["wall_time_s"] / n_py * 1e6
        ref = simulate(c, robot=robot, duration=args.python_duration)
        agree = np.max(np.abs(ref.theta - res.theta))
        print(f"  {c:6s} {py_step[c]:8.2f} us/step  -> compiled loop is {py_step[c] / per_step[c]:5.1f}x faster "
              f"(trajectories agree to {agree:.1e} rad)")

    n_l = round(args.lambdify_duration / 1e-4)
    print(f"\nPython RK4 loop over sympy lambdify (numpy) functions, CTC ({n_l} steps)")
    t_l, traj = lambdify_ctc_loop(robot, args.lambdify_duration)
    ref = simulate("ctc", robot=robot, duration=args.lambdify_duration, output_rate=1e4)
    agree = np.max(np.abs(traj[:, :3] - ref.theta))
    l_step = t_l / n_l * 1e6
    print(f"  ctc    {l_step:8.1f} us/step  -> compiled loop is {l_step / per_step['ctc']:7.0f}x faster "
          f"(trajectories agree to {agree:.1e} rad)")
    print(f"  the paper study this way would take about {3 * l_step * n_paper * 1e-6:.0f} s")


if __name__ == "__main__":
    main()
