"""Benchmark of the lockstep loops: lane-steps per second for B = 1, 4, 8, 16 against the scalar engine.

Not a test: it measures and prints.  ``python bench/lockstep.py`` runs, in one process and
alternately (best of ``--repeat``), the compiled scalar engine (``run_horizon``, its loop time)
and ``run_many`` with B lanes over the same runs (the loop time inside C, and the whole call),
for NN-SMC (exact lanes, bitwise the scalar engine), CTC (libmvec), NN-SMC sampled at 1 kHz and
NN-SMC with libmvec; then a sweep's batch in lockstep and on the scalar engine alternately, and
the 1,000-run NN-SMC sweep end to end on a LocalCluster (``--sweep-samples``; 0 skips both).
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


def _measure(controller, duration, lanes_list, repeat, vector_math=None, mode="continuous"):
    """µs per lane-step: the scalar engine's loop, and per B the lockstep C loop and the whole call."""
    P = Params.paper()
    hz = Horizon(Delta(P), duration=duration, mode=mode)
    steps = hz.n
    runs = [Run(P, P.scaled(1.3 - 0.01 * i), 1.0 - 0.01 * i) for i in range(16)]
    with concurrent.futures.ThreadPoolExecutor(2) as pool:  # compile outside the timing, two at once
        list(pool.map(lambda b: lockstep_loop(hz.robot.library, controller, b, vector_math, mode),
                      lanes_list))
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


def _batches(repeat):
    """A sweep's batch (32 paper-length NN-SMC runs), in lockstep and on the scalar engine."""
    from deltactl.sweep import draws

    cfg = dict(controllers=["nnsmc"], mass_mismatch=(0.7, 1.3), disturbance_scale=(0.0, 2.0),
               payload=(0.0, 0.5), seed=0, duration=2.0, h=1e-4)
    draws.run_batch(cfg, [0])
    best = {}
    for _ in range(repeat):
        for engine, n in (("lockstep", 32), ("compiled", 8)):
            t, _ = _cpu(lambda e=engine, k=n: draws.run_batch({**cfg, "engine": e}, list(range(k))))
            best[engine] = min(best.get(engine, 1e9), t / n)
    fast, slow = best["lockstep"], best["compiled"]
    print(f"\nsweep batch (run_batch, paper-length NN-SMC, CPU s per run, best of {repeat}): "
          f"lockstep {fast:.3f}, scalar engine {slow:.3f} ({fast / slow:.2f}x); 1,000 runs: "
          f"{1000 * fast:.0f} s of CPU in lockstep, {1000 * slow:.0f} s scalar")


def _sweep(samples):
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        s = sweep.run_sweep(Path(tmp) / "sweep", samples=samples, controllers=["nnsmc"], progress=False)
        total = time.perf_counter() - t0
    print(f"\nsweep: {samples} paper-length NN-SMC runs, LocalCluster, lockstep batches: {total:.1f} s end to "
          f"end (runs {s['run_s']:.1f} s, {samples / s['run_s']:.1f} runs/s)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=1.0, help="simulated s per run (default 1.0)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--sweep-samples", type=int, default=1000)
    ap.add_argument("--lanes", default="1,4,8,16", help="lane counts (default 1,4,8,16)")
    ap.add_argument("--cases", type=int, default=4,
                    help="the first N of: NN-SMC exact, CTC, NN-SMC sampled, NN-SMC libmvec")
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    lanes = tuple(int(b) for b in args.lanes.split(","))
    cases = (("nnsmc", "exact lanes", None, "continuous"), ("ctc", "libmvec", None, "continuous"),
             ("nnsmc", "sampled at 1 kHz, exact lanes", None, "sampled"),
             ("nnsmc", "libmvec, not bitwise", 127, "continuous"))
    for controller, math, vm, mode in cases[:args.cases]:
        best = _measure(controller, args.duration, lanes, args.repeat, vm, mode)
        _report(controller, best, math)
    if args.sweep_samples:
        _batches(args.repeat)
        _sweep(args.sweep_samples)


if __name__ == "__main__":
    main()
