"""Compile every controller's lockstep loops (both modes, default lanes and math) into a folder.

``make test`` runs this into build/model before pytest starts, so that no test's time limit
includes a lockstep compile and the session caches of the test processes (``seed_cache``)
all start from the same builds instead of each compiling its own.  Each compile goes through
the compile cache (``deltactl/model/compile_cache.py``), so a second checkout copies them.

Usage: ``python tools/prebuild_lockstep.py DIR [--jobs N]``.
"""

import argparse
import concurrent.futures
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("into", type=Path, help="folder for the builds (DELTACTL_CACHE_DIR)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 2, help="compiles at once")
    args = ap.parse_args(argv)
    args.into.mkdir(parents=True, exist_ok=True)
    from deltactl.model.compile_cache import root

    # the builds go into DIR, through the machine's compile cache (the one of the cache folder
    # the caller has, not DIR's): a loop another checkout compiled is copied
    shared = root()
    os.environ["DELTACTL_COMPILE_CACHE"] = str(shared) if shared else "off"
    os.environ["DELTACTL_CACHE_DIR"] = str(args.into.resolve())

    from deltactl import Delta, Params
    from deltactl.contract import CONTROLLER_NAMES
    from deltactl.simulation.lockstep import lockstep_loop

    library = Delta(Params.paper()).library
    # each compile is a subprocess, so threads run them side by side
    with concurrent.futures.ThreadPoolExecutor(max(1, args.jobs)) as pool:
        builds = [(c, m) for m in ("continuous", "sampled") for c in CONTROLLER_NAMES]
        for loop in pool.map(lambda cm: lockstep_loop(library, cm[0], mode=cm[1]), builds):
            print(f"lockstep {loop.controller}: {loop.path.name}")


if __name__ == "__main__":
    main()
