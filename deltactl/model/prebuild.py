"""``python -m deltactl.model.prebuild [--derivatives] [--into DIR]``: build the model ahead of use.

``make`` runs it at install (``--into build/model``, the folder the loader searches before
the cache) and before the tests (``--derivatives`` too), so no first command and no test
waits for a compile.
"""

import sys
import time
from pathlib import Path

from deltactl.errors import GeneratedCodeError


def main(argv=None):
    """Build the checkout's (or ``$DELTACTL_GENERATED_DIR``'s) library ahead of use; exit code."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m deltactl.model.prebuild", description=main.__doc__)
    ap.add_argument(
        "--derivatives", action="store_true", help="also build the derivative code's library"
    )
    ap.add_argument(
        "--into", help="build there instead of the cache (a folder the loader searches first)"
    )
    ap.add_argument(
        "--objects", help="a folder of up-to-date objects of the units (make's build/obj) to link"
    )
    args = ap.parse_args(argv)
    from deltactl.model.build import adopt_objects
    from deltactl.model.library import Library, _locate

    t0 = time.perf_counter()
    try:
        if args.objects and args.into:
            gen = _locate()[0]
            Path(args.into).mkdir(parents=True, exist_ok=True)
            adopt_objects(sorted(gen.glob("*.c")), args.objects, args.into)
        lib = Library(build_dir=args.into)
        paths = [lib.path] + ([lib.derivative_library_path()] if args.derivatives else [])
    except GeneratedCodeError as exc:
        print(f"deltactl: {exc}", file=sys.stderr)
        return 2
    print(
        f"deltactl: compiled model ready in {time.perf_counter() - t0:.1f} s: "
        + ", ".join(str(p) for p in paths),
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
