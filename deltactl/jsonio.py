"""Strict JSON for every file deltactl writes, and the versions each results folder records.

JSON has no infinity and no NaN; Python's ``json`` writes them as ``Infinity`` and ``NaN``,
which strict parsers refuse.  deltactl writes every value that is not a finite number as
``null`` (docs/conventions.md, "Files"): an infinite limit (``torque_limit``, ``adapt_limit``,
...) means no limit, and readers take ``null`` back as ``inf`` there (:func:`limit`); a NaN
is a value that is missing or undefined (a diverged run's metric).
"""

import importlib.metadata
import json
import math
import platform
import subprocess
from pathlib import Path

import numpy as np

__all__ = ["finite", "dumps", "limit", "versions"]

#: The packages whose versions move the figures (an optimiser's, a solver's, a plot's).
VERSIONED = ("numpy", "scipy", "casadi", "matplotlib")


def finite(obj):
    """``obj`` with every non-finite float (numpy's too) replaced by ``None``, recursively.

    Numpy scalars and arrays become plain numbers and lists, tuples become lists.
    """
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return finite(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def dumps(obj, **kwargs):
    """``json.dumps`` of :func:`finite` ``(obj)``, refusing anything that is not strict JSON."""
    return json.dumps(finite(obj), allow_nan=False, **kwargs)


def limit(value):
    """A limit read back from a file: ``null`` (or ``Infinity``, as older files wrote it) is none.

    Returns
    -------
    float or object
        ``inf`` for ``None``, else ``value`` unchanged (for its reader to check).
    """
    return math.inf if value is None else value


def _git_describe():
    """``git describe`` of the checkout deltactl runs from, or None outside one (or without git)."""
    root = Path(__file__).resolve().parents[1]
    if not (root / ".git").exists():
        return None
    try:
        out = subprocess.run(["git", "-C", str(root), "describe", "--always", "--dirty", "--tags"],
                             capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return (out.stdout.strip() or None) if out.returncode == 0 else None


_VERSIONS = None


def versions():
    """The versions that made a result: Python, numpy, scipy, casadi, matplotlib and deltactl.

    Returns
    -------
    dict
        ``{"python": ..., "numpy": ..., "scipy": ..., "casadi": ..., "matplotlib": ...,
        "deltactl": ..., "git": ...}`` (strings; ``git`` is ``git describe`` of the source
        checkout, null for an installed copy).  Computed once per process.
    """
    global _VERSIONS
    if _VERSIONS is None:
        from deltactl._version import __version__

        found = {"python": platform.python_version()}
        for name in VERSIONED:
            try:
                found[name] = importlib.metadata.version(name)
            except importlib.metadata.PackageNotFoundError:
                found[name] = None
        found["deltactl"] = __version__
        found["git"] = _git_describe()
        _VERSIONS = found
    return dict(_VERSIONS)
