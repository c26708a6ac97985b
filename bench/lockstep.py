"""Benchmark of the lockstep loops: lane-steps per second for B = 1, 4, 8, 16 against the scalar engine.

Not a test: it measures and prints.  ``python bench/lockstep.py`` runs, in one process and
alternately (best of ``--repeat``), the compiled scalar engine (``run_horizon``, its loop time)
and ``run_many`` with B lanes over the same runs (the loop time inside C, and the whole call),
for NN-SMC (the scalar libm in every lane, bitwise the scalar engine) and CTC (libmvec), and
then the 1,000-run NN-SMC sweep end to end on a LocalCluster (``--sweep-samples``; 0 skips it).
Times are process CPU time where the machine is shared (the load average is printed).
"""

import argparse
import concurrent.futures
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from deltactl import Delta, Params, sweep  # noqa: E402
from deltactl.simulation.batch import Run, run_many  # noqa: E402
from deltactl.simulation.horizon import Horizon  # noqa: E402
from deltactl.simulation.lockstep import lockstep_loop  # noqa: E402
from deltactl.simulation.runner import run_horizon  # noqa: E402


def _cpu(fn):
    t0 = time.process_time()
    out = fn()
    return time.process_time() - t0, out


def _measure(controller, duration, lanes_list, repeat, vector_math=None):
    """µs per lane-step: the scalar engine's loop, and per B the lockstep C loop and the whole call."""
    P = Params.paper()
    hz = Horizon(Delta(P), duration=duration)
    steps = hz.n
    runs = [Run(P, P.scaled(1.3 - 0.01 * i), 1.0 - 0.01 * i) for i in range(16)]
    with concurrent.futures.ThreadPoolExecutor(2) as pool:  # compile outside the timing, two at once
        list(pool.map(lambda b: lockstep_loop(hz.robot.library, controller, b, vector_math), lanes_list))
    best = {"scalar": (float("inf"), float("inf"))}
    for _ in range(repeat):
        t, res = _cpu(lambda: [run_horizon(hz, controller, r.model_params, r.disturbance) for r in runs[:4]])
        loop = sum(x.metrics["wall_time_s"] for x in res) / (4 * steps)
        best["scalar"] = min(best["scalar"][0], loop), min(best["scalar"][1], t / (4 * steps))
        for B in lanes_list:
            t, res = _cpu(lambda b=B: run_many(hz, controller, runs[:b], lanes=b, vector_math=vector_math))
            loop = sum(x.metrics["wall_time_s"] for x in res) / (B * steps)
            best[B] = min(best.get(B, (9, 9))[0], loop), min(best.get(B, (9, 9))[1], t / (B * steps))
    return best


def _report(controller, best, math):
    """The table: wall time of the compiled loop alone, CPU time of the whole call, per lane-step."""
    s_loop, s_call = (v * 1e6 for v in best["scalar"])
    print(f"\n{controller} ({math}), µs per lane-step (best): scalar engine loop {s_loop:.3f} µs wall, "
          f"whole run_horizon {s_call:.3f} µs CPU")
    print("| B | lockstep loop (µs, wall) | whole call (µs, CPU) | lane-steps/s (CPU) | call / scalar call |")
    print("|---:|---:|---:|---:|---:|")
    for B, (loop, call) in ((k, v) for k, v in best.items() if k != "scalar"):
        print(f"| {B} | {loop * 1e6:.3f} | {call * 1e6:.3f} | {1 / call:,.0f} | {call * 1e6 / s_call:.2f} |")


def _sweep(samples):
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        s = sweep.run_sweep(Path(tmp) / "sweep", samples=samples, controllers=["nnsmc"], progress=False)
        total = time.perf_counter() - t0
    print(f"\nsweep: {samples} paper-length NN-SMC runs, LocalCluster, lockstep batches: {total:.1f} s end to "
          f"end (runs {s['run_s']:.1f} s, {samples / s['run_s']:.1f} runs/s)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=0.2, help="simulated s per run (default 0.2)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--sweep-samples", type=int, default=1000)
    ap.add_argument("--lanes", default="1,4,8,16", help="lane counts (default 1,4,8,16)")
    ap.add_argument("--cases", type=int, default=3, help="the first N of: NN-SMC exact, CTC, NN-SMC libmvec")
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    lanes = tuple(int(b) for b in args.lanes.split(","))
    cases = (("nnsmc", "scalar libm per lane", None), ("ctc", "libmvec", None), ("nnsmc", "libmvec, not bitwise", 127))
    for controller, math, vm in cases[:args.cases]:
        best = _measure(controller, args.duration, lanes, args.repeat, vm)
        _report(controller, best, math)
    if args.sweep_samples:
        _sweep(args.sweep_samples)


if __name__ == "__main__":
    main()
