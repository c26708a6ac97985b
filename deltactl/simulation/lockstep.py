"""The lockstep closed loops (``generated/deltactl_lockstep.c``): built into the cache, loaded, checked.

The generated file holds, per controller, the continuous-mode RK4 step on ``B`` lanes and the
time loop over a chunk (``derive/lockstep.py`` writes it from the scalar C's own SX).  Each
controller is compiled on its first use, alone (``-DDELTACTL_ONLY``), for ``B`` lanes, into the
same cache as the scalar library under a name holding the file's digest, the lanes and the
flags; its outputs at the manifest's check inputs are compared with the scalar step's on load.
"""

import ctypes
import hashlib
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from deltactl.contract import CONTROLLER_NAMES, state_size
from deltactl.errors import GeneratedCodeError, InvalidInput
from deltactl.model.build import (
    cache_dir,
    cache_error,
    commit,
    compile_error,
    compiler,
    sha256,
    verified,
)
from deltactl.model.library import _locate

__all__ = ["LANES", "EXACT_LAWS", "LockstepLoop", "lockstep_loop", "lockstep_flags"]

#: Lanes of a lockstep build unless asked otherwise (runs advanced together).
LANES = 8
#: The laws whose trajectories amplify a rounding difference (their switching on ``s`` chatters):
#: a last-bit difference of libmvec's sin or cos grows to 1e-4 relative in theta within 0.2 s,
#: so they run the scalar libm in every lane (bitwise the scalar C) unless asked otherwise.
EXACT_LAWS = ("smc", "nnsmc")
_BASE_FLAGS = ("-O3", "-fPIC", "-shared", "-std=c99", "-Wall", "-Wextra", "-Werror", "-Wno-psabi",
               "-ffp-contract=off", "-fno-math-errno")
_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


def _cpu_flags():
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def lockstep_flags(lanes, vector_math=None):
    """The compiler flags of a lockstep build for ``lanes`` lanes on this machine.

    AVX2 and FMA (when the CPU has them) give 256-bit vectors and glibc's libmvec; contraction
    into fused multiply-adds stays off so every lane computes what the scalar C computes.
    ``vector_math`` is the ``DELTACTL_VMATH`` mask (default: the file's, all of libmvec).
    """
    flags = list(_BASE_FLAGS)
    vec = {"avx2", "fma"} <= _cpu_flags() and sys.platform.startswith("linux")
    if vec:
        flags += ["-mavx2", "-mfma"]
    if vector_math is not None or not vec or lanes % 4:
        flags.append(f"-DDELTACTL_VMATH={0 if not vec or lanes % 4 else int(vector_math)}")
    return flags


def _build(c_file, index, lanes, flags):
    """Compile controller ``index`` of ``c_file`` for ``lanes`` lanes into the cache; its path."""
    out_dir, origin = cache_dir()
    key = hashlib.sha256(" ".join([*flags, str(index), str(lanes)]).encode()).hexdigest()[:8]
    lib = Path(out_dir) / f"lib{c_file.stem}-{sha256(c_file)[:16]}-{CONTROLLER_NAMES[index]}-B{lanes}-{key}.so"
    if lib.exists() and verified(lib):
        return lib
    cc = compiler()
    try:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(suffix=".so", dir=out_dir)
        os.close(fd)
    except OSError as exc:
        raise cache_error(out_dir, origin, exc) from None
    print(f"deltactl: compiling the lockstep {CONTROLLER_NAMES[index]} loop for {lanes} lanes "
          f"(once, about 15 s) into {out_dir}", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    try:
        cmd = [cc, *flags, f"-DDELTACTL_ONLY={index}", f"-DDELTACTL_LANES={lanes}", str(c_file), "-o", tmp]
        proc = subprocess.run(cmd + ["-lmvec", "-lm"] if "-mavx2" in flags else cmd + ["-lm"],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise compile_error(cc, c_file, proc)
        commit(tmp, lib)  # the library and its digest, as the model's units are cached
    except OSError as exc:
        raise cache_error(out_dir, origin, exc) from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    print(f"deltactl: compiled in {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
    return lib


def _entry(manifest, controller):
    """The manifest's lockstep section and this controller's record, or a one-line error."""
    section = manifest.get("lockstep")
    if not section or f"lockstep_step_{controller}" not in section.get("functions", {}):
        raise GeneratedCodeError(f"generated/ has no lockstep code for {controller}; run `make derive`")
    return section, section["functions"][f"lockstep_step_{controller}"]


class LockstepLoop:
    """One controller's compiled lockstep loop on ``lanes`` lanes.

    Parameters
    ----------
    manifest : dict
        ``generated/manifest.json`` (of the scalar library in use).
    controller : str
        A controller name (:data:`deltactl.contract.CONTROLLER_NAMES`).
    lanes : int
        Runs advanced together (a multiple of 4 uses the vector math).
    vector_math : int, optional
        ``DELTACTL_VMATH`` mask (0: scalar libm in every lane, bitwise the scalar C).
    """

    def __init__(self, manifest, controller, lanes=LANES, vector_math=None):
        if controller not in CONTROLLER_NAMES:
            raise InvalidInput(f"no lockstep loop for controller {controller!r}")
        gen, _ = _locate()
        section, self.entry = _entry(manifest, controller)
        c_file = gen / section["file"]
        if not c_file.is_file() or sha256(c_file) != section["sha256"]:
            raise GeneratedCodeError(f"{c_file} is missing or does not match the manifest; run `make derive`")
        self.controller, self.lanes, self.nx = controller, int(lanes), state_size(controller)
        self.flags = lockstep_flags(self.lanes, vector_math)
        self.path = _build(c_file, CONTROLLER_NAMES.index(controller), self.lanes, self.flags)
        self._lib = ctypes.CDLL(str(self.path))
        if self._lib.lockstep_lanes() != self.lanes:
            raise GeneratedCodeError(f"{self.path} was not built for {self.lanes} lanes; delete it and rerun")
        self.vector_math = int(self._lib.lockstep_vector_math())
        self._run = getattr(self._lib, f"lockstep_run_{controller}")
        self._run.restype = ctypes.c_int
        self._step = getattr(self._lib, f"lockstep_step_{controller}")
        self.verify()

    def lanes_of(self, columns):
        """``(n, B)`` C-contiguous per-lane array of ``columns`` (a list of ``n``-vectors, padded)."""
        cols = list(columns) + [columns[0]] * (self.lanes - len(columns))
        return np.ascontiguousarray(np.stack([np.asarray(c, float) for c in cols], -1))

    def step(self, X, ref, d, p, p_hat, gains, h, u_limit):
        """One RK4 step on every lane: per-lane arrays ``(n, B)``, shared ``ref`` (27,) and ``h``."""
        Xn, u = np.empty((self.nx, self.lanes)), np.empty((3, self.lanes))
        ins = [np.ascontiguousarray(a, float) for a in (X, ref, d, p, p_hat, gains)]
        lim = np.ascontiguousarray(u_limit, float)
        self._step(*[a.ctypes.data_as(_DOUBLE_P) for a in ins], ctypes.c_double(h),
                   lim.ctypes.data_as(_DOUBLE_P), Xn.ctypes.data_as(_DOUBLE_P), u.ctypes.data_as(_DOUBLE_P))
        return Xn, u

    def verify(self, rtol=1e-12):
        """Every lane's step at the manifest's check inputs against the scalar step's outputs there."""
        ins = [np.asarray(v, float) for v in self.entry["check"]["inputs"]]
        want = [np.asarray(v, float) for v in self.entry["check"]["outputs"]]
        lanes = [self.lanes_of([v]) for v in ins]
        got = self.step(lanes[0], ins[1], lanes[2], lanes[3], lanes[4], lanes[5], float(ins[6][0]), lanes[7][0])
        for g, w in zip(got, want):
            if not np.allclose(g, w[:, None], rtol=rtol, atol=rtol * (1 + np.max(np.abs(w)))):
                raise GeneratedCodeError(f"the lockstep {self.controller} loop ({self.path}) disagrees with "
                                         "the scalar step's check values; delete it and rerun")

    def run(self, samples, k_out, ref, d, p, p_hat, gains, h, u_limit, X, diverged):
        """``samples * k_out`` steps on every lane; ``X`` and ``diverged`` are updated in place.

        Parameters
        ----------
        ref : (9, 2 steps + 1) column-major, shared
        d : (2 steps + 1, 3, B) C-contiguous
        p, p_hat, gains, u_limit, X : per-lane ``(n, B)`` C-contiguous arrays
        diverged : (B,) int64, ``< 0`` for a live lane (see the C)

        Returns
        -------
        Xs : (samples, nx, B)
            The state at each output sample's end (NaN for a frozen lane).
        us : (samples, 3, B)
            The law's torque at each sample's start.
        """
        Xs, us = np.empty((samples, self.nx, self.lanes)), np.empty((samples, 3, self.lanes))
        ref = np.asfortranarray(ref)
        arrays = (ref, d, p, p_hat, gains)
        for a in (*arrays, u_limit, X, diverged):
            if not a.flags.c_contiguous and a is not ref:
                raise ValueError("lockstep arrays must be C-contiguous")
        self._run(ctypes.c_long(samples), ctypes.c_long(k_out), *[a.ctypes.data_as(_DOUBLE_P) for a in arrays],
                  ctypes.c_double(h), u_limit.ctypes.data_as(_DOUBLE_P), X.ctypes.data_as(_DOUBLE_P),
                  Xs.ctypes.data_as(_DOUBLE_P), us.ctypes.data_as(_DOUBLE_P),
                  diverged.ctypes.data_as(ctypes.POINTER(ctypes.c_long)))
        return Xs, us


_LOOPS = {}


def lockstep_loop(library, controller, lanes=LANES, vector_math=None):
    """The process-wide :class:`LockstepLoop` of ``controller`` for ``library``'s generated code.

    ``vector_math`` None is libmvec for every law but :data:`EXACT_LAWS` (scalar libm there).
    """
    if vector_math is None and controller in EXACT_LAWS:
        vector_math = 0
    key = (library.c_sha256, controller, int(lanes), vector_math)
    if key not in _LOOPS:
        _LOOPS[key] = LockstepLoop(library.manifest, controller, int(lanes), vector_math)
    return _LOOPS[key]
