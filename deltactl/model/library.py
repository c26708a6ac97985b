"""Find, build and load the generated C model; verify every piece before it is used.

The generated C (``generated/``, committed: one header, one C file per unit,
:mod:`derive.units`) is compiled on first use into a cache (``$DELTACTL_CACHE_DIR``, else
``$XDG_CACHE_HOME/deltactl``, else ``~/.cache/deltactl``), unless a checkout's
``build/model`` holds a verified build (``make`` makes one at install).  The units every run
needs compile in parallel; the derivative units only when derivatives are asked for
(:func:`model_function`).  Before anything is loaded:

- the manifest must record the runtime's contract (parameter order, gains, state
  layouts: :func:`deltactl.contract.contract_mismatch`);
- every C file and the header must have the SHA-256 the manifest records (a hand edit
  is refused: run ``make derive``);
- in a checkout, the manifest's source hash must match ``derive/`` (and the contract);
- each unit's object is named by the unit's hash, a library by its units' hashes, and
  each carries its own SHA-256 beside it (``.sha256``); one whose bytes do not match is
  rebuilt (atomically), never loaded, so a truncated or damaged cache cannot crash the
  process (:mod:`deltactl.model.build`);
- every function's output must match the manifest's check values (the derivative code's too).

Derivative code (``adj1_NAME``, ``fwd1_adj1_NAME``, the manifest's ``"derivatives"``) makes
:attr:`Library.differentiable` exactly differentiable in CasADi to second order (:func:`model_function`).

``$DELTACTL_GENERATED_DIR`` points at another generated folder (used by the tests).
"""

import functools
import hashlib
import json
import os
import threading
from pathlib import Path

import casadi as ca
import numpy as np

from deltactl._sources import source_hash
from deltactl.contract import contract_mismatch
from deltactl.errors import GeneratedCodeError, InvalidInput
from deltactl.model.blocks import Blocked, LRUCache
from deltactl.model.build import CFLAGS, build_library, sha256

__all__ = ["Library", "load_library", "model_function", "build_shared_library", "BufferedFunction", "CFLAGS",
           "GeneratedCodeError"]

#: Inputs of the compiled functions that a batch shares rather than repeats (see :meth:`Library.mapped`).
SHARED_INPUTS = ("p", "p_hat", "gains", "h", "u_limit")

def _sha256(path):
    return sha256(path)


def _locate():
    """(generated dir, derive dir or None) for a checkout or an installed package."""
    env = os.environ.get("DELTACTL_GENERATED_DIR")
    package = Path(__file__).resolve().parents[1]  # deltactl/, which holds generated/ when installed
    if env:
        gen = Path(env)
        derive = gen.parent / "derive"
        return gen, derive if derive.is_dir() else None
    top = package.parent
    if (top / "derive").is_dir() and (top / "generated").exists():
        return top / "generated", top / "derive"
    return package / "generated", None


def build_shared_library(c_files, out_dir=None, name=None):
    """Compile the C unit(s) ``c_files`` with :data:`CFLAGS` into the cache (unless already built).

    Each unit compiles (in parallel) to an object cached by its hash, then they are linked
    into ``lib<name>-<key>.so`` (``name`` defaults to the first unit's stem); see
    :func:`deltactl.model.build.build_library`.  Returns the library's path.
    """
    c_files = [c_files] if isinstance(c_files, (str, os.PathLike)) else list(c_files)
    return build_library(c_files, name or Path(c_files[0]).stem, out_dir)


def _read_manifest(gen):
    man_file = gen / "manifest.json"
    if not man_file.is_file():
        raise GeneratedCodeError(f"generated model missing: no {man_file}; run `make derive`")
    try:
        manifest = json.loads(man_file.read_text())
        name, functions = manifest["library"], dict(manifest["functions"])
        files, contract = dict(manifest["files"]), dict(manifest["contract"])
    except (ValueError, KeyError, TypeError) as exc:
        raise GeneratedCodeError(f"{man_file} is corrupted ({exc}); run `make derive`") from None
    return manifest, name, functions, files, contract


class Library:
    """The compiled functions of ``generated/`` with their manifest, verified on load.

    Attributes
    ----------
    manifest : dict
        Contents of ``generated/manifest.json``.
    path : pathlib.Path
        The shared library loaded.
    c_sha256 : str
        SHA-256 over the names and SHA-256 of the generated C units it was built from.
    """

    def __init__(self, generated_dir=None, derive_dir=None, verify=True, build_dir=None):
        gen, derive = _locate() if generated_dir is None else (Path(generated_dir), derive_dir)
        self.manifest, name, functions, files, contract = _read_manifest(gen)
        differ = contract_mismatch(contract)
        if differ:
            raise GeneratedCodeError(f"generated/ was made for another contract ({differ} differs from the "
                                     "runtime's); run `make derive`")
        if derive is not None and self.manifest.get("source_hash") != source_hash(derive):
            raise GeneratedCodeError(
                "generated/ is stale: derive/ has changed since it was generated; run `make derive`")
        units = [f for f in files if f.endswith(".c")]
        for fname in [f"{name}.h", *units] if units else [f"{name}.h", f"{name}.c"]:
            path = gen / fname
            if not path.is_file():
                raise GeneratedCodeError(f"generated model missing: no {path}; run `make derive`")
            if _sha256(path) != files.get(fname, {}).get("sha256"):
                raise GeneratedCodeError(f"{path} does not match the manifest (edited by hand?); run `make derive`")
        self._name, self._files, self._gen = name, files, gen
        runtime = [gen / f for f in units if not files[f].get("derivatives")]
        key = "".join(f"{c.name}:{_sha256(c)}\n" for c in sorted(runtime))
        self.c_sha256 = hashlib.sha256(key.encode()).hexdigest()
        # a checkout's build/model holds the build `make` made at install (searched first)
        self._where = {"out_dir": build_dir, "prebuilt": [gen.parent / "build" / "model"]}
        self.path = self._build(runtime, name, "the model", "runtime")
        self._functions, self._cache = {}, LRUCache()
        self._derivatives, self._derivative_path = {}, None
        self._functions = self._load(self.path, functions)
        if verify:
            self.verify()

    def _build(self, c_files, name, label, kind):
        kops = [self._files[c.name].get("n_instructions", 0) / 1000 for c in c_files]
        return build_library(c_files, name, label=label, kops=kops, kind=kind, **self._where)

    def _load(self, path, names):
        """``{name: casadi.external}`` of ``names`` in the library ``path``."""
        try:
            return {n: ca.external(n, str(path)) for n in names}
        except RuntimeError as exc:
            msg = str(exc).strip().splitlines()[0] if str(exc).strip() else "unknown error"
            raise GeneratedCodeError(
                f"the compiled model {path} failed to load ({msg}); delete it and rerun") from None

    def derivative_library_path(self):
        """The library of every unit, derivative code included: built on first call, then verified.

        CasADi finds ``adj1_NAME`` and ``fwd1_adj1_NAME`` in the library of ``NAME``, so this
        library holds the runtime units too (their cached objects are linked, not recompiled).
        """
        if self._derivative_path is None:
            units = [self._gen / f for f in self._files if f.endswith(".c")]
            path = self._build(units, f"{self._name}_derivatives", "the derivative code",
                               "derivatives")
            derivatives = self.manifest.get("derivatives", {})
            bases = dict.fromkeys(e["of"] for e in derivatives.values())
            funcs = self._load(path, [*bases, *derivatives])
            self._check(path, [(n, e, funcs[n]) for n, e in derivatives.items()])
            self._derivatives, self._derivative_path = funcs, path
        return self._derivative_path

    def verify(self, rtol=1e-9):
        """Compare every function's output at the manifest's check inputs (derivatives once built)."""
        entries = [(n, e, self._functions[n]) for n, e in self.manifest["functions"].items()]
        self._check(self.path, entries, rtol)
        if self._derivative_path is not None:
            derivatives = self.manifest.get("derivatives", {})
            entries = [(n, e, self._derivatives[n]) for n, e in derivatives.items()]
            self._check(self._derivative_path, entries, rtol)

    @staticmethod
    def _check(path, entries, rtol=1e-9):
        for fname, entry, f in entries:
            chk = entry["check"]
            ins = [np.reshape(v, (s["shape"][0], s["shape"][1]), order="F")
                   for v, s in zip(chk["inputs"], entry["inputs"])]
            res = f(*ins)
            res = res if isinstance(res, (tuple, list)) else [res]
            for r, want in zip(res, chk["outputs"]):
                got = np.asarray(r, float).ravel(order="F")
                if not np.allclose(got, want, rtol=rtol, atol=1e-12 * (1 + np.max(np.abs(want), initial=0))):
                    raise GeneratedCodeError(
                        f"compiled function {fname} disagrees with its manifest check values "
                        f"(library {path}); run `make derive` and rebuild")

    def cached(self, key, build):
        """A derived object (a mapped function, a composed loop) built once per ``key``, the last 256 kept."""
        return self._cache.get(key, build)

    def mapped(self, name, n):
        """``self[name]`` mapped over ``n`` columns, cached (building a map costs more than a small call).

        The inputs named in :data:`SHARED_INPUTS` (parameters, gains, step) are not repeated:
        they take one column for all ``n`` evaluations.
        """
        def build():
            f = self._functions[name]
            if n == 1:
                return f
            shared = [i for i in range(f.n_in()) if f.name_in(i) in SHARED_INPUTS]
            return f.map(f"{name}_map{n}", "serial", n, shared, [])

        return self.cached(("map", name, n), build)

    def buffered(self, name, n):
        """``self[name]`` over ``n`` columns, as cached :class:`BufferedFunction` maps of bounded sizes."""
        f = self._functions[name]
        return Blocked(lambda m: self.cached(("buffered", name, m), lambda: BufferedFunction(self.mapped(name, m))),
                       n, [i for i in range(f.n_in()) if f.name_in(i) in SHARED_INPUTS])

    def batched(self, name, n):
        """A callable evaluating ``name`` over ``n`` columns through ``name_batch`` where it exists, cached.

        ``name_batch`` runs :data:`deltactl.contract.BATCH` columns per call in C; the
        remainder goes through ``name`` itself.  Outputs as :class:`BufferedFunction`'s.
        """
        return _Batched(self, name, n)

    def __getitem__(self, name):
        return self._functions[name]

    def __contains__(self, name):
        return name in self._functions

    def n_instructions(self, name):
        """Operation count of an exported function or of a derivative function (``adj1_fk``, ...)."""
        derivatives = self.manifest.get("derivatives", {})
        return (derivatives[name] if name in derivatives else self.manifest["functions"][name])["n_instructions"]

    @property
    def differentiable(self):
        """Names of the functions with derivative code, in export order (tuple of str)."""
        return tuple(dict.fromkeys(e["of"] for e in self.manifest.get("derivatives", {}).values()))

    def model_function(self, name):
        """The compiled function ``name``, differentiable to second order in CasADi (see :func:`model_function`)."""
        if name not in self.differentiable:
            known = ", ".join(self.differentiable)
            if name in self._functions:
                raise InvalidInput(f"{name} has no derivative code (differentiable: {known}); "
                                   f"evaluate it through Delta().library[{name!r}]")
            raise InvalidInput(f"no compiled function {name!r}; differentiable: {known}")
        self.derivative_library_path()
        return self._derivatives[name]


class BufferedFunction:
    """Evaluate a ``casadi.Function`` on numpy arrays with no conversion (``Function.buffer``).

    Inputs are read in place when they are float64 and column-major contiguous (any
    other array is copied once); outputs are new column-major arrays of the function's
    dense output shapes.  A buffer holds the function's work memory, so each thread
    gets its own (threads calling one cached object never share work memory).
    """

    def __init__(self, f):
        self.f = f
        self._local = threading.local()
        self._in = [(f.size1_in(i), f.size2_in(i)) for i in range(f.n_in())]
        self._out = [f.sparsity_out(i) for i in range(f.n_out())]
        self._dense = [sp.is_dense() for sp in self._out]

    def _buffer(self):
        """This thread's (FunctionBuffer, evaluate)."""
        pair = getattr(self._local, "pair", None)
        if pair is None:
            pair = self._local.pair = self.f.buffer()
        return pair

    def __call__(self, *args):
        if len(args) != len(self._in):  # an unbound input would be read as zeros
            raise TypeError(f"{self.f.name()} takes {len(self._in)} inputs ({', '.join(self.f.name_in())}), "
                            f"got {len(args)}")
        buf, evaluate = self._buffer()
        keep = []
        for i, (a, shape) in enumerate(zip(args, self._in)):
            a = np.asarray(a, dtype=float)
            if a.size != shape[0] * shape[1]:
                raise ValueError(f"{self.f.name()} input {i}: {a.size} values, expected {shape}")
            flat = a.reshape(-1, order="F") if a.flags.f_contiguous else np.asfortranarray(a).reshape(-1, order="F")
            keep.append(flat)
            buf.set_arg(i, memoryview(flat))
        outs = []
        for i, sp in enumerate(self._out):
            o = np.empty(sp.nnz())
            outs.append(o)
            buf.set_res(i, memoryview(o))
        evaluate()
        if buf.ret() != 0:
            raise RuntimeError(f"evaluating {self.f.name()} failed (return code {buf.ret()})")
        res = []
        for o, sp, dense in zip(outs, self._out, self._dense):
            shape = (sp.size1(), sp.size2())
            if dense:
                res.append(o.reshape(shape, order="F"))
            else:
                full = np.zeros(shape[0] * shape[1])
                full[np.asarray(sp.find(), dtype=int)] = o
                res.append(full.reshape(shape, order="F"))
        return res


class _Batched:
    """``name`` over ``n`` columns: whole batches through ``name_batch``, the rest one by one."""

    def __init__(self, lib, name, n):
        from deltactl.contract import BATCH

        f = lib[name]
        self.shared = {i for i in range(f.n_in()) if f.name_in(i) in SHARED_INPUTS}
        q, r = divmod(n, BATCH) if f"{name}_batch" in lib else (0, n)
        self.parts = []
        if q:  # maps of name_batch over bounded numbers of batches (see deltactl.model.blocks)
            fb, shared = lib[f"{name}_batch"], sorted(self.shared)
            fm = lambda m: BufferedFunction(fb if m == 1 else fb.map(f"{name}_bm{m}", "serial", m, shared, []))  # noqa
            self.parts.append((0, q * BATCH, Blocked(lambda m: lib.cached(("batch", name, m), lambda: fm(m)), q,
                                                     self.shared, BATCH)))
        if r:
            self.parts.append((q * BATCH, n, lib.buffered(name, r)))

    def __call__(self, *args):
        outs = [f(*[a if i in self.shared else np.asarray(a)[:, lo:hi] for i, a in enumerate(args)])
                for lo, hi, f in self.parts]
        return outs[0] if len(outs) == 1 else [np.hstack(cols) for cols in zip(*outs)]


@functools.lru_cache(maxsize=None)
def _cached(key):
    return Library()


def load_library():
    """The process-wide :class:`Library` (built and verified once per process and generated folder)."""
    return _cached(os.environ.get("DELTACTL_GENERATED_DIR", ""))


def model_function(name):
    """The compiled model function ``name`` as a ``casadi.Function``, differentiable to second order.

    The ``casadi.external`` of the compiled library, with the manifest's signature (the
    model's inputs, then ``p``, :meth:`deltactl.Params.as_vector`; ``plant_step`` takes the
    step ``h`` after it).  CasADi finds its derivative code by name (``adj1_NAME``,
    ``fwd1_adj1_NAME``), so Jacobians, Hessians, ``casadi.Opti`` and ``nlpsol`` with
    IPOPT's exact Hessian differentiate through it exactly to second order, without
    finite differences; third derivatives are not available.

    Parameters
    ----------
    name : str
        One of :attr:`Library.differentiable` (the model functions, the control laws,
        ``plant_step``).

    Returns
    -------
    casadi.Function

    Raises
    ------
    deltactl.InvalidInput
        For a name without derivative code (one line naming those with it).
    """
    return load_library().model_function(name)
