"""The lockstep closed loops (``generated/deltactl_lockstep.c``): built into the cache, loaded, checked.

The generated file holds, per controller, the continuous-mode RK4 step on ``B`` lanes and the
time loop over a chunk, and the sampled mode's law, plant step and loop over a chunk's control
periods (``derive/lockstep.py`` writes them from the scalar C's own SX).  Each controller and
mode is compiled on its first use, alone (``-DDELTACTL_ONLY``, ``-DDELTACTL_MODE``), for ``B``
lanes, into the same cache as the scalar library under a name holding the file's digest, the
lanes and the flags; its functions' outputs at the manifest's check inputs are compared with
the scalar functions' on load.
"""

import ctypes
import dataclasses
import hashlib
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from deltactl.contract import CONTROLLER_NAMES, state_size
from deltactl.control.sensing import Sensing
from deltactl.errors import GeneratedCodeError, InvalidInput
from deltactl.model import compile_cache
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
from deltactl.simulation.exact_math import verify_exact_math

__all__ = ["LANES", "WIDTHS", "EXACT_LAWS", "MODES", "LockstepLoop", "lockstep_loop",
           "lockstep_flags", "lockstep_covers", "LOCKSTEP_SENSING"]

#: Lanes of a lockstep build unless asked otherwise: four doubles, one 256-bit AVX2 register (the
#: builds never use AVX-512).  Wider builds keep two or four registers per value live and spill
#: more: B = 4 takes 11-34 % less time than B = 8 for the libmvec laws (CTC, PD, adaptive CTC)
#: and 18 % less for NN-SMC's exact lanes, every lane's bits the same at either width
#: (``bench/lanes_ab.py``, docs/speed.md).
LANES = 4
#: The laws whose trajectories amplify a rounding difference (their switching on ``s`` chatters):
#: a last-bit difference of libmvec's sin or cos grows to 1e-4 relative in theta within 0.2 s,
#: so they run the scalar libm in every lane (bitwise the scalar C) unless asked otherwise.
EXACT_LAWS = ("smc", "nnsmc")
#: The widths a lockstep build takes: its vectors (GCC's vector extension) hold a power of two
#: of doubles.
WIDTHS = (1, 2, 4, 8, 16)
#: The modes a lockstep build holds, and their ``DELTACTL_MODE`` bit.
MODES = {"continuous": 1, "sampled": 2}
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


def lockstep_flags(lanes, vector_math=None, exact_math=True):
    """The compiler flags of a lockstep build for ``lanes`` lanes on this machine.

    AVX2 and FMA (when the CPU has them) give 256-bit vectors and glibc's libmvec; contraction
    into fused multiply-adds stays off so every lane computes what the scalar C computes.
    ``vector_math`` is the ``DELTACTL_VMATH`` mask (default: the file's, all of libmvec).  A
    build without libmvec (mask 0) takes deltactl's exact vector math
    (``DELTACTL_XMATH``, :mod:`~deltactl.simulation.exact_math`) when ``exact_math``.
    """
    flags = list(_BASE_FLAGS)
    vec = {"avx2", "fma"} <= _cpu_flags() and sys.platform.startswith("linux")
    if vec:
        flags += ["-mavx2", "-mfma"]
    if vector_math is not None or not vec or lanes % 4:
        flags.append(f"-DDELTACTL_VMATH={0 if not vec or lanes % 4 else int(vector_math)}")
    if exact_math and vec and not lanes % 4 and vector_math == 0:
        flags.append("-DDELTACTL_XMATH=1")
    return flags


def _build(c_file, index, lanes, flags, mode="continuous"):
    """Compile controller ``index``'s ``mode`` loop of ``c_file`` for ``lanes`` lanes; its path.

    The library goes into the cache, under a name holding the file's digest and the flags.
    """
    out_dir, origin = cache_dir()
    flags = [*flags, f"-DDELTACTL_MODE={MODES[mode]}"]
    key = hashlib.sha256(" ".join([*flags, str(index), str(lanes)]).encode()).hexdigest()[:8]
    name = CONTROLLER_NAMES[index] + ("" if mode == "continuous" else f"-{mode}")
    lib = Path(out_dir) / f"lib{c_file.stem}-{sha256(c_file)[:16]}-{name}-B{lanes}-{key}.so"
    if lib.exists() and verified(lib):
        return lib
    cc = compiler()
    try:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(suffix=".so", dir=out_dir)
        os.close(fd)
    except OSError as exc:
        raise cache_error(out_dir, origin, exc) from None
    cmd = [cc, *flags, f"-DDELTACTL_ONLY={index}", f"-DDELTACTL_LANES={lanes}", str(c_file), "-o", tmp]
    cmd += ["-lmvec", "-lm"] if "-mavx2" in flags else ["-lm"]
    try:
        plan = compile_cache.prepare(cmd)  # another checkout's build of the same key is copied
        if plan is not None and plan.fetch(replay=False):
            commit(tmp, lib)
            return lib
        about = max(2, lanes)  # measured on a quiet core: 1.8 s (B = 2) to 15 s (B = 16), either mode
        print(f"deltactl: compiling the lockstep {CONTROLLER_NAMES[index]} {mode} loop for {lanes} "
              f"lanes (once, about {about} s) into {out_dir}", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise compile_error(cc, c_file, proc)
        if plan is not None:
            plan.store(proc.stderr)
        commit(tmp, lib)  # the library and its digest, as the model's units are cached
    except OSError as exc:
        raise cache_error(out_dir, origin, exc) from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    print(f"deltactl: compiled in {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
    return lib


def _entries(manifest, controller, mode):
    """The manifest's lockstep section and this loop's functions' records, or a one-line error."""
    section = manifest.get("lockstep")
    names = ([f"step_{controller}"] if mode == "continuous"
             else [f"control_{controller}", "plant_step"])
    functions = (section or {}).get("functions", {})
    if any(f"lockstep_{n}" not in functions for n in names):
        raise GeneratedCodeError(f"generated/ has no lockstep code for {controller} in {mode} "
                                 "mode; run `make derive`")
    return section, {n: functions[f"lockstep_{n}"] for n in names}


class LockstepLoop:
    """One controller's compiled lockstep loop on ``lanes`` lanes.

    Parameters
    ----------
    manifest : dict
        ``generated/manifest.json`` (of the scalar library in use).
    controller : str
        A controller name (:data:`deltactl.contract.CONTROLLER_NAMES`).
    lanes : int
        Runs advanced together, one of :data:`WIDTHS` (a multiple of 4 uses the vector math).
    vector_math : int, optional
        ``DELTACTL_VMATH`` mask (0: scalar libm in every lane, bitwise the scalar C).
    mode : {"continuous", "sampled"}
        The loop: the law inside the ODE (:meth:`run`), or held over control periods
        (:meth:`run_sampled`).
    """

    def __init__(self, manifest, controller, lanes=LANES, vector_math=None, mode="continuous"):
        if controller not in CONTROLLER_NAMES:
            raise InvalidInput(f"no lockstep loop for controller {controller!r}")
        if mode not in MODES:
            raise InvalidInput(f"no lockstep loop for mode {mode!r}; give one of "
                               f"{', '.join(MODES)}")
        if isinstance(lanes, bool) or not isinstance(lanes, (int, np.integer)) or lanes not in WIDTHS:
            raise InvalidInput(f"lanes={lanes!r}: a lockstep build's width is one of "
                               f"{', '.join(map(str, WIDTHS))}")
        gen, _ = _locate()
        section, self.entries = _entries(manifest, controller, mode)
        self.mode, self._manifest = mode, manifest
        c_file = gen / section["file"]
        if not c_file.is_file() or sha256(c_file) != section["sha256"]:
            raise GeneratedCodeError(f"{c_file} is missing or does not match the manifest; run `make derive`")
        self.controller, self.lanes, self.nx = controller, int(lanes), state_size(controller)
        for exact_math in (True, False):  # the exact vector math, unless unproven here
            self.flags = lockstep_flags(self.lanes, vector_math, exact_math)
            self.path = _build(c_file, CONTROLLER_NAMES.index(controller), self.lanes, self.flags,
                               mode)
            self._lib = ctypes.CDLL(str(self.path))
            self.exact_math = bool(self._lib.lockstep_xmath())
            if not self.exact_math or verify_exact_math(self._lib):
                break
        if self._lib.lockstep_lanes() != self.lanes:
            raise GeneratedCodeError(f"{self.path} was not built for {self.lanes} lanes; delete it and rerun")
        self.vector_math = int(self._lib.lockstep_vector_math())
        kind = "run" if mode == "continuous" else "sampled"
        self._run = getattr(self._lib, f"lockstep_{kind}_{controller}")
        self._run.restype = ctypes.c_int
        self._funcs = {n: getattr(self._lib, f"lockstep_{n}") for n in self.entries}
        self.verify()

    def lanes_of(self, columns):
        """``(n, B)`` C-contiguous per-lane array of ``columns`` (a list of ``n``-vectors, padded)."""
        cols = list(columns) + [columns[0]] * (self.lanes - len(columns))
        return np.ascontiguousarray(np.stack([np.asarray(c, float) for c in cols], -1))

    def call(self, name, *args):
        """Lockstep function ``name`` (``step_*``, ``control_*``, ``plant_step``) on every lane.

        ``args`` are its inputs in the scalar function's order: the shared ones (``ref``, ``h``)
        as the scalar function takes them, every other one per lane, ``(n, B)``.  Returns its
        outputs, each ``(n, B)``.
        """
        entry = self.entries[name]
        ins = entry["check"]["inputs"]
        shared = entry["shared_inputs"]
        names = [i["name"] for i in self._manifest_io(name, "inputs")]
        c_args, keep = [], []
        for n, a, v in zip(names, args, ins):
            if n in shared and np.size(v) == 1:
                c_args.append(ctypes.c_double(float(np.asarray(a).ravel()[0])))
                continue
            a = np.ascontiguousarray(a, float)
            keep.append(a)
            c_args.append(a.ctypes.data_as(_DOUBLE_P))
        outs = [np.empty((max(1, int(np.prod(o["shape"]))), self.lanes))
                for o in self._manifest_io(name, "outputs")]
        self._funcs[name](*c_args, *[o.ctypes.data_as(_DOUBLE_P) for o in outs])
        return outs

    def _manifest_io(self, name, which):
        return self._manifest["functions"][name][which]

    def step(self, X, ref, d, p, p_hat, gains, h, u_limit):
        """One RK4 step on every lane: per-lane arrays ``(n, B)``, shared ``ref`` (27,) and ``h``."""
        return self.call(f"step_{self.controller}", X, ref, d, p, p_hat, gains, h, u_limit)

    def verify(self, rtol=1e-12):
        """Each lane of the loop's functions at the manifest's check inputs against the scalar."""
        for name, entry in self.entries.items():
            ins = [np.asarray(v, float) for v in entry["check"]["inputs"]]
            want = [np.asarray(v, float) for v in entry["check"]["outputs"]]
            shared = entry["shared_inputs"]
            names = [i["name"] for i in self._manifest_io(name, "inputs")]
            args = [v if n in shared else self.lanes_of([v]) for n, v in zip(names, ins)]
            got = self.call(name, *args)
            for g, w in zip(got, want):
                atol = rtol * (1 + np.max(np.abs(w))) if w.size else 0.0
                if w.size and not np.allclose(g, w[:, None], rtol=rtol, atol=atol):
                    raise GeneratedCodeError(
                        f"the lockstep {self.controller} {self.mode} loop ({self.path}) disagrees "
                        f"with {name}'s check values; delete it and rerun")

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


    def run_sampled(self, samples, k_out, n_sub, delay, measured, ref, d, noise, sense, p, p_hat,
                    gains, h, u_limit, S, diverged):
        """``samples * k_out`` plant steps of the sampled loop on every lane, in place.

        ``S`` and ``diverged`` are updated.

        Parameters
        ----------
        samples, k_out : int
            Output samples, and plant RK4 steps per sample.
        n_sub, delay : int
            Plant steps per control period, and control periods of delay.
        measured : bool
            The law sees measured angles and filtered rates (``noise`` and ``sense`` are read).
        ref : (9, periods) shared
            The reference at each control period's start.
        d : (2 steps + 1, 3, B) C-contiguous
        noise : (periods, 3, B) C-contiguous, rad
        sense : (2, B)
            Encoder resolution (rad, 0 for exact angles) and velocity filter pole per lane.
        p, p_hat, gains, u_limit : per-lane ``(n, B)`` C-contiguous arrays
        S : (ns, B) C-contiguous
            The loop state (:class:`deltactl.simulation.engines._Sampled`'s layout).
        diverged : (B,) int64, ``< 0`` for a live lane

        Returns
        -------
        Xs : (samples, nx, B)
            The closed-loop state at each output sample's end (NaN for a frozen lane).
        us : (samples, 3, B)
            The torque requested of the drives at each sample's start.
        """
        Xs, us = np.empty((samples, self.nx, self.lanes)), np.empty((samples, 3, self.lanes))
        ref = np.asfortranarray(ref)
        arrays = (ref, d, noise, sense, p, p_hat, gains)
        for a in (*arrays[1:], u_limit, S, diverged):
            if not a.flags.c_contiguous:
                raise ValueError("lockstep arrays must be C-contiguous")
        counts = [ctypes.c_long(v) for v in (samples, k_out, n_sub, delay)]
        live = self._run(*counts, ctypes.c_int(int(bool(measured))),
                         *[a.ctypes.data_as(_DOUBLE_P) for a in arrays], ctypes.c_double(h),
                         *[a.ctypes.data_as(_DOUBLE_P) for a in (u_limit, S, Xs, us)],
                         diverged.ctypes.data_as(ctypes.POINTER(ctypes.c_long)))
        if live < 0:
            raise MemoryError("the lockstep sampled loop could not allocate its loop state")
        return Xs, us


#: The :class:`~deltactl.control.sensing.Sensing` fields the lockstep sampled loop implements; a
#: sensing with any other field away from its default runs on the scalar engine.
LOCKSTEP_SENSING = ("encoder_counts", "noise", "velocity_cutoff", "delay", "seed")


def lockstep_covers(horizon, sensing=None):
    """Whether the lockstep loop runs exactly what the scalar engine runs for these options.

    Parameters
    ----------
    horizon : Horizon
    sensing : Sensing, optional

    Returns
    -------
    bool
        False for an output sample split into pieces (longer than a chunk), and for a sensing
        that is not a :class:`Sensing` or sets an option beyond :data:`LOCKSTEP_SENSING`.
    """
    if horizon.piece is not None:
        return False
    if sensing is None:
        return True
    if type(sensing) is not Sensing:
        return False
    return all(f.name in LOCKSTEP_SENSING or getattr(sensing, f.name) == f.default
               for f in dataclasses.fields(sensing))


_LOOPS = {}


def lockstep_loop(library, controller, lanes=None, vector_math=None, mode="continuous"):
    """The process-wide :class:`LockstepLoop` of ``controller`` in ``mode`` for ``library``'s code.

    ``lanes`` None is :data:`LANES`.  ``vector_math`` None is libmvec for every law but
    :data:`EXACT_LAWS` in continuous mode, and the scalar libm in every lane otherwise: in sampled mode the encoder's
    rounding turns a last-bit difference into a whole count, and PD's lanes with libmvec drift
    to 1.6e-10 relative in theta over 2 s even without an encoder, so every law's lanes there
    are bitwise the scalar engine's.
    """
    if vector_math is None and (controller in EXACT_LAWS or mode != "continuous"):
        vector_math = 0
    if lanes is None:  # the width measured fastest on this machine (docs/speed.md)
        lanes = LANES
    key = (library.c_sha256, controller, lanes, vector_math, mode)
    if key not in _LOOPS:
        _LOOPS[key] = LockstepLoop(library.manifest, controller, lanes, vector_math, mode)
    return _LOOPS[key]
