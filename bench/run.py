"""``make bench``: speed of the closed loop and of the whole run, measured side by side in one run.

Prints, for each controller and mode of the paper's study (2 s, h = 0.1 ms, 20,000 RK4
steps): ``simulate()`` end to end (from the call to the returned result, the reference
included), the compiled loop's own time, their ratio and microseconds per step; beside
them MuJoCo's RK4 stepping of the same robot (``deltactl.model.mjcf``) for 20,000 steps, the
Python loop over the same compiled steps, a Python RK4 loop over sympy ``lambdify``
functions of the same model, and ``deltactl compare`` end to end with its figures.
Measurements are interleaved (A B A B ...) and the best of ``--repeat`` is quoted.
"""

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from deltactl import Delta, Params, simulate  # noqa: E402

N_PAPER = 20000


def mujoco_stepper():
    """A callable running 20,000 MuJoCo RK4 steps of the robot from the paper's start, constant torque."""
    import mujoco

    from deltactl.model.mjcf import mjcf_xml, qpos_from_coordinates

    robot = Delta(Params.paper())
    model = mujoco.MjModel.from_xml_string(mjcf_xml())
    data = mujoco.MjData(model)
    th = robot.ik([0.0, 0.0, 0.7])
    qpos, u = qpos_from_coordinates(robot.full_coordinates(th)), robot.gravity(th) + 0.1

    def run():
        mujoco.mj_resetData(model, data)
        data.qpos[:], data.ctrl[:] = qpos, u
        mujoco.mj_forward(model, data)
        for _ in range(N_PAPER):
            mujoco.mj_step(model, data)
        return float(data.qpos[0])

    return run


def timed(f):
    t0 = time.perf_counter()
    out = f()
    return time.perf_counter() - t0, out


def study_rows(robot, repeat):
    """Per (controller, mode): best end-to-end, its loop time; MuJoCo interleaved with every run."""
    mj = mujoco_stepper()
    rows, mj_times = [], []
    for c in ("ctc", "smc", "nnsmc"):
        for mode in ("continuous", "sampled"):
            simulate(c, robot=robot, mode=mode)  # build the composed loops once
            best = None
            for _ in range(repeat):
                wall, res = timed(lambda c=c, mode=mode: simulate(c, robot=robot, mode=mode))
                mj_times.append(timed(mj)[0])
                if best is None or wall < best[0]:
                    best = (wall, res.metrics["wall_time_s"])
            rows.append((c, mode, *best))
    return rows, min(mj_times)


def python_loop(robot, duration):
    out = {}
    for c in ("ctc", "smc", "nnsmc"):
        res = simulate(c, robot=robot, duration=duration, engine="python")
        ref = simulate(c, robot=robot, duration=duration)
        out[c] = (res.metrics["wall_time_s"] / round(duration / 1e-4) * 1e6,
                  float(np.max(np.abs(ref.theta - res.theta))))
    return out


def compare_end_to_end(repeat):
    """``deltactl compare`` as a user runs it (new process, figures included): best wall time (s)."""
    best = np.inf
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "deltactl", "compare", "--out", str(Path(d) / "r")],
                           check=True, capture_output=True, cwd=ROOT)
            best = min(best, time.perf_counter() - t0)
    return best


def baseline(other, repeat):
    """Per-step loop cost of this tree against ``other`` (alternating runs, best of ``repeat``)."""
    from loop_cost import CASES

    def cost(tree):
        out = subprocess.run([sys.executable, str(tree / "bench" / "loop_cost.py")], capture_output=True, text=True,
                             check=True, cwd=tree, env={**__import__("os").environ, "PYTHONPATH": str(tree)})
        return [float(v) for v in out.stdout.split()]

    here, there = [], []
    for _ in range(repeat):
        here.append(cost(ROOT))
        there.append(cost(other))
    a, b = np.min(here, axis=0), np.min(there, axis=0)
    print(f"compiled loop, us per RK4 step: this tree vs {other} (best of {repeat}, alternating)\n")
    print("| controller | mode | this tree | baseline | ratio |\n|---|---|---:|---:|---:|")
    for (c, m), x, y in zip(CASES, a, b):
        print(f"| {c} | {m} | {x:.3f} | {y:.3f} | {x / y:.2f} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    ap.add_argument("--repeat", type=int, default=5, help="best of this many runs (default 5)")
    ap.add_argument("--python-duration", type=float, default=0.2, help="simulated s for the Python loop")
    ap.add_argument("--lambdify-duration", type=float, default=0.02, help="simulated s for the lambdify loop")
    ap.add_argument("--baseline", metavar="DIR", help="another checkout (e.g. an older commit): its compiled "
                    "loop's cost per step, measured alternately with this tree's")
    args = ap.parse_args(argv)
    if args.baseline:
        return baseline(Path(args.baseline), args.repeat)

    t_load, robot = timed(lambda: Delta(Params.paper()))
    print(f"model load (compiled library cached): {t_load * 1e3:.1f} ms")
    rows, t_mj = study_rows(robot, args.repeat)
    print(f"\nPaper study, 2 s, h = 0.1 ms ({N_PAPER:,} RK4 steps); MuJoCo: {N_PAPER:,} RK4 steps of the same "
          f"robot (mj_step), best {t_mj * 1e3:.0f} ms\n")
    print("| controller | mode | simulate() end to end | compiled loop | end to end / loop | us per step "
          "| MuJoCo / end to end |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for c, mode, wall, loop in rows:
        print(f"| {c} | {mode} | {wall * 1e3:.1f} ms | {loop * 1e3:.1f} ms | {wall / loop:.2f} | "
              f"{loop / N_PAPER * 1e6:.2f} | {t_mj / wall:.1f}x |")

    py = python_loop(robot, args.python_duration)
    print(f"\nPython loop over the same compiled steps ({round(args.python_duration / 1e-4)} steps)")
    for c, (us, agree) in py.items():
        loop = next(r[3] for r in rows if r[0] == c and r[1] == "continuous") / N_PAPER * 1e6
        print(f"  {c:6s} {us:8.2f} us/step -> the compiled loop is {us / loop:5.1f}x faster "
              f"(trajectories agree to {agree:.1e} rad)")

    from lambdify_baseline import lambdify_ctc_loop

    t_l, agree = lambdify_ctc_loop(robot, args.lambdify_duration)
    l_step = t_l / round(args.lambdify_duration / 1e-4) * 1e6
    ctc = next(r[3] for r in rows if r[0] == "ctc" and r[1] == "continuous") / N_PAPER * 1e6
    print(f"\nPython RK4 loop over sympy lambdify (numpy) functions, CTC: {l_step:.0f} us/step -> the compiled "
          f"loop is {l_step / ctc:.0f}x faster (trajectories agree to {agree:.1e} rad)")

    t_cmp = compare_end_to_end(max(1, args.repeat // 2))
    print(f"\n`deltactl compare` end to end (new process, 3 runs, 4 figures): {t_cmp:.2f} s")


if __name__ == "__main__":
    main()
