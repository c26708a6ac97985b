"""Find, build and load the generated C model; verify it against its manifest.

The generated C (``generated/``, committed) is compiled on first use into a cache
(``$DELTACTL_CACHE_DIR``, else ``$XDG_CACHE_HOME/deltactl``, else
``~/.cache/deltactl``).  A build is named by the SHA-256 of the C file it came
from, so a library older than the current C is never used (and a fresh install
or checkout of the same C reuses the build); it is rebuilt when missing.  In a
checkout, a manifest whose source hash does not match ``derive/`` is refused.
``$DELTACTL_GENERATED_DIR`` points at another generated folder (used by the tests).
"""

import functools
import hashlib
import json
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from ._sources import source_hash
from .params import PARAM_NAMES

__all__ = ["Library", "load_library", "CFLAGS", "GeneratedCodeError"]

#: Strict flags every build of the generated C must pass.
CFLAGS = ("-O3", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror")


class GeneratedCodeError(RuntimeError):
    """The generated model is missing, stale, corrupted or cannot be built."""


def _locate():
    """(generated dir, derive dir or None) for a checkout or an installed package."""
    env = os.environ.get("DELTACTL_GENERATED_DIR")
    here = Path(__file__).resolve().parent
    if env:
        gen = Path(env)
        derive = gen.parent / "derive"
        return gen, derive if derive.is_dir() else None
    top = here.parent
    if (top / "derive").is_dir() and (top / "generated").exists():
        return top / "generated", top / "derive"
    return here / "generated", None


def _cache_dir():
    env = os.environ.get("DELTACTL_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "deltactl"


def _compiler():
    cc = os.environ.get("CC")
    if cc and shutil.which(cc):
        return cc
    for name in ("cc", "gcc", "clang"):
        if shutil.which(name):
            return name
    raise GeneratedCodeError(
        "no C compiler found to build the generated model: install gcc (or set CC)")


def build_shared_library(c_file, out_dir=None):
    """Compile ``c_file`` with :data:`CFLAGS` into the cache; return the library path.

    The build goes to a temporary name and is renamed when complete, so a
    concurrent or interrupted build never leaves a half-written library.
    """
    c_file = Path(c_file)
    digest = hashlib.sha256(c_file.read_bytes()).hexdigest()[:16]
    out_dir = Path(out_dir) if out_dir else _cache_dir()
    lib = out_dir / f"lib{c_file.stem}-{digest}.so"
    if lib.exists():  # keyed by the C file's content: a changed C never reuses an old build
        return lib
    cc = _compiler()
    out_dir.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=out_dir)
    os.close(fd)
    try:
        proc = subprocess.run([cc, *CFLAGS, str(c_file), "-o", tmp, "-lm"],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            first = (proc.stderr.strip().splitlines() or ["(no output)"])[0]
            raise GeneratedCodeError(f"compiling {c_file} failed: {first}; run `make derive`")
        os.replace(tmp, lib)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return lib


class Library:
    """The compiled functions of ``generated/`` with their manifest.

    Attributes
    ----------
    manifest : dict
        Contents of ``generated/manifest.json``.
    path : pathlib.Path
        The shared library loaded.
    """

    def __init__(self, generated_dir=None, derive_dir=None, verify=True):
        gen, derive = _locate() if generated_dir is None else (Path(generated_dir), derive_dir)
        man_file = gen / "manifest.json"
        if not man_file.is_file():
            raise GeneratedCodeError(f"generated model missing: no {man_file}; run `make derive`")
        try:
            self.manifest = json.loads(man_file.read_text())
            name = self.manifest["library"]
            functions = dict(self.manifest["functions"])
        except (ValueError, KeyError, TypeError) as exc:
            raise GeneratedCodeError(f"{man_file} is corrupted ({exc}); run `make derive`") from None
        if derive is not None and self.manifest.get("source_hash") != source_hash(derive):
            raise GeneratedCodeError(
                "generated/ is stale: derive/ has changed since it was generated; run `make derive`")
        if tuple(self.manifest.get("parameters", ())) != PARAM_NAMES:
            raise GeneratedCodeError("generated/ uses another parameter order; run `make derive`")
        c_file = gen / f"{name}.c"
        if not c_file.is_file():
            raise GeneratedCodeError(f"generated model missing: no {c_file}; run `make derive`")
        self.path = build_shared_library(c_file)
        self._functions, self._maps = {}, {}
        try:
            for fname in functions:
                self._functions[fname] = ca.external(fname, str(self.path))
        except RuntimeError as exc:
            msg = str(exc).strip().splitlines()[0] if str(exc).strip() else "unknown error"
            raise GeneratedCodeError(
                f"the compiled model {self.path} failed to load ({msg}); delete it and rerun") from None
        if verify:
            self.verify()

    def verify(self, rtol=1e-9):
        """Compare every function's output at the manifest's check inputs."""
        for fname, entry in self.manifest["functions"].items():
            f = self._functions[fname]
            chk = entry["check"]
            ins = [np.reshape(v, (s["shape"][0], s["shape"][1]), order="F")
                   for v, s in zip(chk["inputs"], entry["inputs"])]
            res = f(*ins)
            res = res if isinstance(res, (tuple, list)) else [res]
            for r, want in zip(res, chk["outputs"]):
                got = np.asarray(r, float).ravel(order="F")
                if not np.allclose(got, want, rtol=rtol, atol=1e-12 * (1 + np.max(np.abs(want)))):
                    raise GeneratedCodeError(
                        f"compiled function {fname} disagrees with its manifest check values "
                        f"(library {self.path}); run `make derive` and rebuild")

    def mapped(self, name, n):
        """``self[name].map(n)``, cached (building a map costs more than a small call)."""
        key = (name, n)
        if key not in self._maps:
            if len(self._maps) > 256:
                self._maps.clear()
            self._maps[key] = self._functions[name] if n == 1 else self._functions[name].map(n)
        return self._maps[key]

    def __getitem__(self, name):
        return self._functions[name]

    def __contains__(self, name):
        return name in self._functions

    def n_instructions(self, name):
        return self.manifest["functions"][name]["n_instructions"]


@functools.lru_cache(maxsize=None)
def _cached(key):
    return Library()


def load_library():
    """The process-wide :class:`Library` (built and verified once per process)."""
    return _cached(os.environ.get("DELTACTL_GENERATED_DIR", ""))
