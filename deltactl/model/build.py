"""Compile the generated C units in parallel, each cached by its hash; link them into a library.

Each unit (``generated/deltactl_model_*.c``) compiles to an object named by the unit's
SHA-256 (``deltactl_model_robot-<hash>.o``), so a change to one unit recompiles that unit
only; a library is named by the hashes of the units it links.  Objects and libraries
carry their own SHA-256 beside them (``.sha256``) and are written under temporary names
then renamed, so a damaged, truncated or half-written build is rebuilt, never used.  Every
compile and link goes through the compile cache shared by the machine's checkouts
(:mod:`deltactl.model.compile_cache`): a unit another checkout compiled is copied, not compiled.

``python -m deltactl.model.prebuild`` builds the checkout's library ahead of use (``make``
runs it at install and before the tests).
"""

import hashlib
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from deltactl.errors import GeneratedCodeError
from deltactl.model import compile_cache
from deltactl.model.compile_cache import cache_dir, commit, sha256, verified

__all__ = ["CFLAGS", "build_library", "cache_dir", "estimate_seconds"]

#: Strict flags every build of the generated C must pass (objects add ``-c``, links ``-shared``).
CFLAGS = ("-O3", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror")
_COMPILE = tuple(f for f in CFLAGS if f != "-shared") + ("-c",)
#: Compile time per 1000 operations on one core (s): gcc -O3 of the runtime units, and the
#: derivative units (compiled at -O0 by their pragmas); measured on a quiet core (gcc 12: 0.17-0.20
#: and 0.043-0.045, docs/speed.md), rounded up with room for a slower one.
SECONDS_PER_KOP = {"runtime": 0.25, "derivatives": 0.06}


def compiler():
    cc = os.environ.get("CC")
    if cc:
        if shutil.which(cc):
            return cc
        raise GeneratedCodeError(
            f"the C compiler CC={cc!r} was not found; install gcc or set CC to a compiler"
        )
    for name in ("cc", "gcc", "clang"):
        if shutil.which(name):
            return name
    raise GeneratedCodeError(
        "no C compiler found to build the generated model: install gcc (or set CC)"
    )


def cache_error(out_dir, origin, exc):
    where = f"the cache {out_dir}" + (f" (set by {origin})" if origin else "")
    return GeneratedCodeError(
        f"cannot build the compiled model into {where}: {exc.strerror or exc}; "
        "set DELTACTL_CACHE_DIR to a writable folder"
    )


def library_path(c_files, name, out_dir):
    """``out_dir/lib<name>-<key>.so``, the key hashing each unit's name and SHA-256."""
    h = hashlib.sha256()
    for c in sorted(map(Path, c_files), key=lambda p: p.name):
        h.update(f"{c.name}:{sha256(c)}\n".encode())
    return Path(out_dir) / f"lib{name}-{h.hexdigest()[:16]}.so"


def estimate_seconds(kops, kind="runtime", jobs=None):
    """Wall time to compile units of ``kops`` thousand operations each, ``jobs`` at a time (s)."""
    if not kops:
        return 0
    jobs = jobs or min(len(kops), os.cpu_count() or 1)
    free = (
        max(1.0, (os.cpu_count() or 1) - os.getloadavg()[0]) if hasattr(os, "getloadavg") else jobs
    )
    rate = SECONDS_PER_KOP[kind]
    return math.ceil(rate * max(sum(kops) / min(jobs, free), max(kops))) + 1


def compile_error(cc, what, proc):
    """The one-line error of a compile or link that exited non-zero."""
    first = (proc.stderr.strip().splitlines() or [f"exit code {proc.returncode}, no output"])[0]
    return GeneratedCodeError(
        f"the C compiler {cc!r} failed to build {what} ({first}); check the compiler "
        "(or set CC), or run `make derive` if the generated C is damaged"
    )


def _run_all(cmds):
    """Run ``[(key, cmd)]``, as many at a time as there are cores; ``(key, result)`` of a failure.

    On a failure the commands still running are stopped (their output is discarded anyway).
    """
    jobs, pending, running = max(1, os.cpu_count() or 1), list(cmds), []
    try:
        while pending or running:
            while pending and len(running) < jobs:
                key, cmd = pending.pop(0)
                err = tempfile.TemporaryFile(
                    "w+"
                )  # a file, not a pipe: a long diagnostic cannot block
                running.append(
                    (key, subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err), err)
                )
            done = [r for r in running if r[1].poll() is not None]
            if not done:
                time.sleep(0.02)
            for key, proc, err in done:
                running.remove((key, proc, err))
                err.seek(0)
                text = err.read()
                err.close()
                if proc.returncode != 0:
                    return key, subprocess.CompletedProcess(proc.args, proc.returncode, "", text)
        return None
    finally:
        for _, proc, err in running:
            proc.kill()
            proc.wait()
            err.close()


def object_path(c_file, out_dir):
    """The cached object of unit ``c_file``: ``out_dir/<stem>-<hash>.o``."""
    return Path(out_dir) / f"{Path(c_file).stem}-{sha256(c_file)[:16]}.o"


def adopt_objects(c_files, obj_dir, out_dir):
    """Take ``obj_dir/<stem>.o`` (``make lib``'s, no older than its unit) as each unit's object.

    ``make`` compiles the units once, in parallel, for the C library; the loader's build then
    only links them.  Returns the number adopted.
    """
    n = 0
    for c in map(Path, c_files):
        src = Path(obj_dir) / f"{c.stem}.o"
        if src.is_file() and src.stat().st_mtime >= c.stat().st_mtime:
            dest = object_path(c, out_dir)
            fd, tmp = tempfile.mkstemp(suffix=".part", dir=out_dir)
            os.close(fd)
            shutil.copyfile(src, tmp)
            commit(tmp, dest)
            n += 1
    return n


def _announce(label, todo, c_files, kops, kind, out_dir):
    """The one line a compile prints first: what, how many parts, about how long, where."""
    ks = [k for c, k in zip(c_files, kops or [0] * len(c_files)) if c in todo]
    print(
        f"deltactl: compiling {label} ({len(todo)} of {len(c_files)} parts in parallel), "
        f"about {estimate_seconds(ks, kind)} s, once, into {out_dir.resolve()} "
        "(not counted in the times reported)",
        file=sys.stderr,
        flush=True,
    )


def build_library(
    c_files,
    name,
    out_dir=None,
    label="the model",
    kops=None,
    kind="runtime",
    prebuilt=(),
    announce=True,
):
    """The library ``lib<name>-<key>.so`` of ``c_files``: found verified, or compiled and linked.

    Parameters
    ----------
    c_files : sequence of path-like
        The units to link, each compiled to its own cached object.
    name : str
        Library name (``deltactl_model`` for the runtime units, ``deltactl_model_derivatives``
        with the derivative units too).
    out_dir : path-like, optional
        Where to build (default the cache, :func:`cache_dir`).
    label : str
        What the one-line announcement of a build calls it.
    kops : sequence of float, optional
        Thousands of operations per unit, for the announced time estimate.
    kind : str
        A key of :data:`SECONDS_PER_KOP`.
    prebuilt : sequence of path-like
        Folders searched first for a verified build (``make`` builds one at install).
    announce : bool
        Print ``deltactl: compiling LABEL, about N s, once ...`` on stderr before compiling.

    Returns
    -------
    pathlib.Path
    """
    c_files = [Path(c) for c in c_files]
    for folder in prebuilt:
        lib = library_path(c_files, name, folder)
        if lib.is_file() and verified(lib):
            return lib
    origin = None
    if out_dir is None:
        out_dir, origin = cache_dir()
    out_dir = Path(out_dir)
    lib = library_path(c_files, name, out_dir)
    if lib.exists() and verified(lib):
        return lib
    cc = compiler()
    objs = [object_path(c, out_dir) for c in c_files]
    todo = [(c, o) for c, o in zip(c_files, objs) if not (o.exists() and verified(o))]
    tmps = []
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        for _ in range(len(todo) + 1):
            fd, tmp = tempfile.mkstemp(suffix=".part", dir=out_dir)
            os.close(fd)
            tmps.append(tmp)
    except OSError as exc:
        for t in tmps:
            os.unlink(t)
        raise cache_error(out_dir, origin, exc) from None
    try:
        cmds = [[cc, *_COMPILE, str(c), "-o", t] for (c, _), t in zip(todo, tmps)]
        plans = [compile_cache.prepare(cmd) for cmd in cmds]
        # what another checkout (or an earlier build) compiled is copied from the compile cache
        run = [(c, cmd, p) for (c, _), cmd, p in zip(todo, cmds, plans)
               if p is None or not p.fetch(replay=False)]
        if run and announce:
            _announce(label, [c for c, _, _ in run], c_files, kops, kind, out_dir)
        failed = _run_all([(c, cmd) for c, cmd, _ in run])
        if failed:
            raise compile_error(cc, *failed)
        for _, _, plan in run:
            if plan is not None:
                plan.store()
        for (_, o), t in zip(todo, tmps):
            commit(t, o)
        link = [cc, "-shared", *map(str, objs), "-o", tmps[-1], "-lm"]
        proc = compile_cache.run(link)
        if proc.returncode != 0:
            raise compile_error(cc, lib.name, proc)
        commit(tmps[-1], lib)
    except OSError as exc:
        raise cache_error(out_dir, origin, exc) from None
    finally:
        for t in tmps:
            if os.path.exists(t):
                os.unlink(t)
    return lib
