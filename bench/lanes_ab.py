"""Two lockstep widths against each other, alternated in one process: µs per lane-step.

    .venv/bin/python bench/lanes_ab.py [--widths 4,8] [--controllers ctc,pd,actc,nnsmc] [--batch]

For each controller (its default vector math: libmvec for CTC, PD and the adaptive CTC,
the exact lanes for the sliding modes), ``run_many`` of 16 paper-length 1 s runs at each
width, the widths alternated, best of ``--repeats`` (process CPU time per lane-step, the whole
call); the script says whether every lane's trajectory is bit for bit the same at both.
``--batch`` also times a default sweep's batch (``sweep.draws.run_batch``: CTC, SMC and NN-SMC
on 32 samples) with every law's builds at each width, its rows compared but for ``wall_time_s``.
"""

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from deltactl.model.delta import Delta  # noqa: E402
from deltactl.model.params import Params  # noqa: E402
from deltactl.simulation import lockstep  # noqa: E402
from deltactl.simulation.batch import Run, run_many  # noqa: E402
from deltactl.simulation.horizon import Horizon  # noqa: E402
from deltactl.sweep.store import CSV_COLUMNS  # noqa: E402

SWEEP = dict(controllers=["ctc", "smc", "nnsmc"], mass_mismatch=[0.7, 1.3],
             disturbance_scale=[0.0, 2.0], payload=[0.0, 0.5], coulomb_friction=[0, 0],
             rotor_inertia=[0, 0], noise=[0, 0], seed=0, duration=2.0, h=1e-4,
             mode="continuous", control_rate=1000.0)


def _alternated(widths, repeats, call):
    """``{width: (best CPU s, last result)}``, the widths alternated."""
    best, last = {}, {}
    for rep in range(repeats):
        for w in widths if rep % 2 == 0 else widths[::-1]:
            t0 = time.process_time()
            last[w] = call(w)
            best[w] = min(best.get(w, float("inf")), time.process_time() - t0)
    return {w: (best[w], last[w]) for w in widths}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--widths", default="4,8", help="two lockstep widths (default 4,8)")
    ap.add_argument("--controllers", default="ctc,pd,actc,nnsmc")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--batch", action="store_true",
                    help="also a default sweep's batch at each width")
    args = ap.parse_args()
    widths = tuple(int(w) for w in args.widths.split(","))
    P = Params.paper()
    hz = Horizon(Delta(P), duration=1.0)
    runs = [Run(P, P.scaled(1.3 - 0.01 * i), 1.0) for i in range(16)]
    for ctrl in args.controllers.split(","):
        for w in widths:  # compile (or load) each build before timing
            run_many(hz, ctrl, runs[:1], lanes=w)
        got = _alternated(widths, args.repeats,
                          lambda w, c=ctrl: run_many(hz, c, runs, lanes=w, trajectories=True))
        a, b = (got[w][1] for w in widths)
        same = all(np.array_equal(x.theta, y.theta) and np.array_equal(x.u, y.u)
                   for x, y in zip(a, b))
        cost = ", ".join(f"B = {w} {got[w][0] / (len(runs) * hz.n) * 1e6:.3f}" for w in widths)
        print(f"{ctrl}: {cost} µs per lane-step; trajectories "
              f"{'bit for bit the same' if same else 'differ'}")
    if args.batch:
        from deltactl.sweep.draws import run_batch

        def batch(w):
            lockstep.LANES = w  # lockstep_loop's default width
            return run_batch(SWEEP, list(range(32, 64)))

        for w in widths:
            batch(w)
        got = _alternated(widths, args.repeats, batch)
        keep = [i for i, c in enumerate(CSV_COLUMNS) if c != "wall_time_s"]
        rows = [[tuple(r[i] for i in keep) for r in got[w][1]] for w in widths]
        same = repr(rows[0]) == repr(rows[1])  # repr: NaN equal to NaN
        cost = ", ".join(f"B = {w} {got[w][0]:.3f} s" for w in widths)
        print(f"default sweep batch (CTC, SMC, NN-SMC on 32 samples), CPU: {cost}; rows "
              f"{'the same' if same else 'differ'} but for wall_time_s")


if __name__ == "__main__":
    main()
