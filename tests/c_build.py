"""Helpers of the C-library tests: build and install the library once, compile consumers, call it by ctypes.

``make lib`` builds into the checkout's ``build/`` (incremental: a rerun with unchanged
generated C compiles nothing); each test module installs it into its own temporary prefix.
"""

import contextlib
import ctypes
import fcntl
import shlex
import subprocess
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
#: Flags every consumer is compiled with.
STRICT = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror"]


def run(cmd, timeout=600, **kw):
    """Run ``cmd``; fail the test with the command and its stderr if it exits non-zero."""
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout, **kw)
    assert proc.returncode == 0, f"$ {shlex.join(map(str, cmd))}\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}"
    return proc


@contextlib.contextmanager
def build_lock():
    """Hold the lock on the checkout's build/ (``make`` runs there are serialised across test processes)."""
    (ROOT / "build").mkdir(exist_ok=True)
    with open(ROOT / "build" / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        yield


def install(prefix):
    """``make lib``, then ``make install PREFIX=prefix``, both under :func:`build_lock` (parallel test
    processes share one build, and install may remake what lib makes); returns ``prefix``."""
    with build_lock():
        run(["make", "-s", "-j2", "lib"], cwd=ROOT)
        run(["make", "-s", "install", f"PREFIX={prefix}"], cwd=ROOT)
    return Path(prefix)


def pkg_config(prefix, *args):
    """``pkg-config ARGS`` against the pkg-config files of ``prefix``, as an argument list."""
    env = {"PKG_CONFIG_PATH": str(Path(prefix) / "lib" / "pkgconfig"), "PATH": "/usr/bin:/bin"}
    return shlex.split(run(["pkg-config", *args], env=env).stdout)


def compile_c(out, sources, flags=(), libs=(), opt="-O2"):
    """Compile ``sources`` (relative to examples/) with :data:`STRICT`; no diagnostics allowed."""
    proc = run(["cc", opt, *STRICT, *flags, *sources, *libs, "-o", out], cwd=EXAMPLES)
    assert proc.stderr == "", proc.stderr
    return Path(out)


def parse_named_lines(stdout):
    """``{name: array}`` of lines ``name v1 v2 ...``; a name on several lines gives their rows."""
    out = {}
    for line in stdout.strip().splitlines():
        name, *vals = line.split()
        out.setdefault(name, []).append([float(v) for v in vals])
    return {k: np.array(v[0] if len(v) == 1 else v) for k, v in out.items()}


class CModel:
    """The functions of one built library (``libdeltactl_model*.so``), called through ctypes.

    Parameters
    ----------
    path : path-like
        The shared library.
    real : ctypes type
        Its ``casadi_real``: ``ctypes.c_double``, or ``ctypes.c_float`` for the f32 build.
    """

    def __init__(self, path, real=ctypes.c_double):
        self.lib, self.real = ctypes.CDLL(str(path)), real
        self.dtype = np.float64 if real is ctypes.c_double else np.float32
        self._sigs, self._nz = {}, {}

    def _symbol(self, name, restype, *argtypes):
        f = getattr(self.lib, name)
        f.restype, f.argtypes = restype, list(argtypes)
        return f

    def work(self, name):
        """``(sz_arg, sz_res, sz_iw, sz_w)`` as ``name_work`` reports them."""
        sz = [ctypes.c_longlong() for _ in range(4)]
        assert self._symbol(f"{name}_work", ctypes.c_int, *[ctypes.POINTER(ctypes.c_longlong)] * 4)(*sz) == 0
        return tuple(int(s.value) for s in sz)

    def _shapes(self, name, which):
        n = self._symbol(f"{name}_n_{which}", ctypes.c_longlong)()
        sp = self._symbol(f"{name}_sparsity_{which}", ctypes.POINTER(ctypes.c_longlong), ctypes.c_longlong)
        out = []
        for i in range(n):
            s = sp(i)
            rows, cols = int(s[0]), int(s[1])
            if s[2] == 1 or rows * cols == 0:  # CasADi's short form of a dense pattern
                out.append(((rows, cols), None))
            else:  # compressed columns: colind[cols + 1], row[nnz]
                colind = [int(s[2 + c]) for c in range(cols + 1)]
                row = [int(s[3 + cols + k]) for k in range(colind[-1])]
                col = [c for c in range(cols) for _ in range(colind[c], colind[c + 1])]
                out.append(((rows, cols), (np.array(row), np.array(col))))
        return out

    def signature(self, name):
        """``(input shapes, output shapes)``; every input must be dense."""
        if name not in self._sigs:
            ins, outs = self._shapes(name, "in"), self._shapes(name, "out")
            assert all(nz is None for _, nz in ins), f"{name} has a sparse input"
            self._sigs[name] = ([s for s, _ in ins], [s for s, _ in outs])
            self._nz[name] = [nz for _, nz in outs]
        return self._sigs[name]

    def __call__(self, name, *inputs):
        """Evaluate ``name`` on dense inputs (any float arrays, column-major); the outputs as dense arrays."""
        ins, outs = self.signature(name)
        nzs = self._nz[name]
        sz_arg, sz_res, sz_iw, sz_w = self.work(name)
        ptr = ctypes.POINTER(self.real)
        bufs = [np.asfortranarray(np.asarray(a, float).reshape(s, order="F"), dtype=self.dtype)
                for a, s in zip(inputs, ins)]
        res = [np.zeros(s if nz is None else len(nz[0]), dtype=self.dtype, order="F") for s, nz in zip(outs, nzs)]
        arg_t, res_t = ptr * max(sz_arg, 1), ptr * max(sz_res, 1)
        arg, resp = arg_t(*[b.ctypes.data_as(ptr) for b in bufs]), res_t(*[r.ctypes.data_as(ptr) for r in res])
        iw, w = (ctypes.c_longlong * max(sz_iw, 1))(), (self.real * max(sz_w, 1))()
        f = self._symbol(name, ctypes.c_int, arg_t, res_t, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int)
        assert f(arg, resp, iw, w, 0) == 0, name
        dense = []
        for r, s, nz in zip(res, outs, nzs):
            full = r.astype(float)
            if nz is not None:
                full = np.zeros(s)
                full[nz] = r
            dense.append(full)
        return dense
