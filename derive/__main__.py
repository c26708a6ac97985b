"""``python -m derive [OUT_DIR]``: derive, prove, and export the Delta model.

Exits non-zero, naming every failed property, if any derive check fails; nothing
is written in that case.
"""

import argparse
import sys
import time
from pathlib import Path

from .checks import paper_trajectory_conditioning, run_checks
from .closed_loop import build_closed_loop
from .export import export
from .model import build_functions


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m derive", description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", default=str(Path(__file__).resolve().parent.parent / "generated"))
    ap.add_argument("--states", type=int, default=1000, help="random states per check (default 1000)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    funcs = build_functions()
    report, failures = run_checks(funcs, n=args.states)
    cmax, cmin = paper_trajectory_conditioning(funcs)
    print(f"derive checks at {report['n_states']} random reachable states:")
    for k, v in report.items():
        if k != "n_states":
            print(f"  {k:32s} {v:.3e}")
    print(f"  cond(Phi_z) on the paper's circle: {cmin:.2f} .. {cmax:.2f}")
    if failures:
        for f in failures:
            print(f"derive: FAILED: {f}", file=sys.stderr)
        return 1
    funcs.update(build_closed_loop())
    manifest = export(funcs, args.out, Path(__file__).resolve().parent)
    print("operation counts (CasADi n_instructions):")
    for name, f in manifest["functions"].items():
        print(f"  {name:22s} {f['n_instructions']:6d}")
    print(f"wrote {args.out} in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
