"""``python tools/cached_cc.py CC ARGS...``: one compile through deltactl's compile cache.

make's object rules run their compiles through this (``$(CACHED_CC) $(CC) ... -o $@``): on a
hit the stored outputs are copied into place and the compiler does not run; on a miss it runs
and what it built is stored (``deltactl/model/compile_cache.py``).  The exit code and stderr are
the compiler's.  It loads the cache module by its path, without importing deltactl (no numpy,
no CasADi), so ``python -S`` runs it in a few milliseconds.
"""

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

_MODULE = Path(__file__).resolve().parents[1] / "deltactl" / "model" / "compile_cache.py"


def _cache():
    spec = importlib.util.spec_from_file_location("deltactl_compile_cache", _MODULE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main(argv=None):
    args = list(sys.argv[1:] if argv is None else argv)
    if args[:1] == ["--"]:
        args = args[1:]
    if not args:
        print("usage: python tools/cached_cc.py CC ARGS...", file=sys.stderr)
        return 2
    plan = _cache().prepare(args)
    if plan is not None and plan.fetch():
        return 0
    try:
        if plan is None:  # the cache is off, or this command is not one it knows how to store
            os.execvp(args[0], args)
        proc = subprocess.run(args, stderr=subprocess.PIPE)
    except OSError as exc:
        print(f"cached_cc: {args[0]}: {exc.strerror or exc}", file=sys.stderr)
        return 127
    sys.stderr.buffer.write(proc.stderr)
    sys.stderr.flush()
    if proc.returncode == 0:
        plan.store(proc.stderr)
    return proc.returncode


if __name__ == "__main__":
    sys.exit(main())
