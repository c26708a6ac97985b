"""Another lockstep C file against this checkout's, alternated in one process: µs per lane-step.

    git show REV:generated/deltactl_lockstep.c > /tmp/old.c
    .venv/bin/python bench/lockstep_ab.py /tmp/old.c [--mode sampled] [--controller nnsmc]

Both files are built the same way (exact lanes, B = 4, this machine's flags) into the compile
cache, and each checks its exact vector math before it runs.  The runs (``run_many``, 4 lanes
of 1 s paper-length runs with mismatches 1.3 to 1.27) go old, new, new, old, ... best of 7; the
script says whether their metrics are bit for bit the same (a change of ``derive/`` that moves
the values, the rod charts for instance, makes them differ at the rounding level).
"""

import argparse
import ctypes
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from deltactl.contract import CONTROLLER_NAMES  # noqa: E402
from deltactl.model.delta import Delta  # noqa: E402
from deltactl.model.params import Params  # noqa: E402
from deltactl.simulation import lockstep as L  # noqa: E402
from deltactl.simulation.batch import Run, run_many  # noqa: E402
from deltactl.simulation.exact_math import verify_exact_math  # noqa: E402
from deltactl.simulation.horizon import Horizon  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("other", type=Path, help="the other deltactl_lockstep.c (its name may differ)")
    ap.add_argument("--controller", default="nnsmc", choices=CONTROLLER_NAMES)
    ap.add_argument("--mode", default="continuous", choices=list(L.MODES))
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    P = Params.paper()
    hz = Horizon(Delta(P), duration=1.0, mode=args.mode)
    runs = [Run(P, P.scaled(1.3 - 0.01 * i), 1.0 - 0.01 * i) for i in range(4)]
    loop = L.lockstep_loop(hz.robot.library, args.controller, 4, 0, args.mode)
    # The cache's name holds the file's digest, not its path: a temporary copy will do.
    with tempfile.TemporaryDirectory() as tmp:
        other = Path(tmp) / "deltactl_lockstep.c"
        other.write_bytes(args.other.read_bytes())
        built = L._build(other, CONTROLLER_NAMES.index(args.controller), 4, loop.flags, args.mode)
    lib = ctypes.CDLL(str(built))
    if lib.lockstep_xmath() and not verify_exact_math(lib):
        raise SystemExit(f"{args.other}: its exact vector math differs from this libm; not timed")
    kind = "run" if args.mode == "continuous" else "sampled"
    run = getattr(lib, f"lockstep_{kind}_{args.controller}")
    run.restype = ctypes.c_int
    variants = {"other": (lib, run, {n: getattr(lib, f"lockstep_{n}") for n in loop.entries}),
                "this": (loop._lib, loop._run, loop._funcs)}
    best, metrics = {}, {}
    for rep in range(args.repeats):
        for name in ("other", "this") if rep % 2 == 0 else ("this", "other"):
            loop._lib, loop._run, loop._funcs = variants[name]
            res = run_many(hz, args.controller, runs, lanes=4)
            t = sum(r.metrics["wall_time_s"] for r in res) / (len(runs) * hz.n)
            best[name] = min(best.get(name, float("inf")), t)
            metrics[name] = [{k: v for k, v in r.metrics.items() if k != "wall_time_s"}
                             for r in res]
    loop._lib, loop._run, loop._funcs = variants["this"]
    same = "bit for bit the same" if metrics["other"] == metrics["this"] else "different"
    print(f"{args.controller} {args.mode}, B = 4, best of {args.repeats}: {args.other} "
          f"{best['other'] * 1e6:.3f} µs per lane-step, this checkout {best['this'] * 1e6:.3f} µs, "
          f"ratio {best['this'] / best['other']:.3f}; metrics {same}")


if __name__ == "__main__":
    main()
