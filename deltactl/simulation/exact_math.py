"""The exact vector sin and cos of the lockstep loops: glibc's table, and the proof before use.

A lockstep build with ``DELTACTL_XMATH`` computes sin and cos four lanes at a time with the
arithmetic of glibc's ``__sin_fma`` / ``__cos_fma`` (``derive/lockstep_c.py``), so its lanes stay
bit for bit the scalar C's.  That needs glibc's own table of ``sin(k/128)``, ``cos(k/128)`` and
their tails (440 doubles, not exported): it is read from the system libm this process runs,
found by its rows (``sin(k/128)`` and ``cos(k/128)`` as the scalar libm gives them).  A build is
used only if, with that table, its sin and cos equal the scalar libm's on every one of
:func:`check_arguments`; otherwise the lockstep takes the scalar libm per lane.
"""

import ctypes
import ctypes.util
import functools
import math
import struct
from pathlib import Path

import numpy as np

__all__ = ["libm_table", "check_arguments", "verify_exact_math"]

_ROWS, _FIRST = 110, 17  # rows of the table; from row 17 (0.133 rad) sin(k/128) is its head


def _libm_path():
    """The file of the libm mapped into this process, or None."""
    name = ctypes.util.find_library("m")
    if name is None:
        return None
    ctypes.CDLL(name)  # mapped (Python's own math module usually has it already)
    try:
        for line in Path("/proc/self/maps").read_text().splitlines():
            parts = line.split()
            if len(parts) >= 6 and Path(parts[-1]).name.startswith(("libm.so", "libm-")):
                return parts[-1]
    except OSError:
        return None
    return None


@functools.cache  # the libm a process has mapped does not change: read and searched once
def libm_table():
    """glibc's sin/cos table (440 doubles: per row k sin, its tail, cos, its tail), or None.

    Returns
    -------
    ndarray or None
        None where no libm file holds rows matching ``math.sin(k/128)``, ``math.cos(k/128)``
        (another C library, another glibc algorithm).
    """
    path = _libm_path()
    if path is None:
        return None
    try:
        data = Path(path).read_bytes()
    except OSError:
        return None
    key = struct.pack("<d", math.sin(_FIRST / 128))
    pos = data.find(key)
    while pos >= 0:
        start = pos - 32 * _FIRST
        if start >= 0 and start + 8 * 4 * _ROWS <= len(data):
            tab = np.frombuffer(data, "<f8", 4 * _ROWS, start).astype(float)
            rows = tab.reshape(_ROWS, 4)
            k = np.arange(_FIRST, _ROWS)
            if (np.array_equal(rows[0], [0.0, 0.0, 1.0, 0.0])
                    and np.array_equal(rows[_FIRST:, 0], [math.sin(i / 128) for i in k])
                    and np.array_equal(rows[_FIRST:, 2], [math.cos(i / 128) for i in k])):
                tab.flags.writeable = False  # shared by every build of the process
                return tab
        pos = data.find(key, pos + 1)
    return None


def check_arguments(n=1 << 17, seed=0):
    """Arguments (rad) a build's sin and cos must match the scalar libm's on, a multiple of 4.

    Uniform over [-3.2, 3.2] (the workspace's angles, the table's and the reduction's ranges),
    every branch point of glibc's code (2^-27, 2^-26, 0.126, 0.855469, 2.426265) and its
    neighbours, signed zeros, infinities and NaN.
    """
    rng = np.random.default_rng(seed)
    edges = np.array([2.0 ** -27, 2.0 ** -26, 0.126, 0.855469, 2.426265, 1.0 / 128, math.pi / 2])
    near = np.concatenate([np.nextafter(edges, 0), edges, np.nextafter(edges, 4)])
    special = [0.0, -0.0, math.inf, -math.inf, math.nan, 1e-300, 5e-324]
    x = np.concatenate([rng.uniform(-3.2, 3.2, n), near, -near, special])
    return np.concatenate([x, np.zeros(-len(x) % 4)])


def verify_exact_math(lib, n=1 << 17):
    """Set ``lib``'s table and check its sin and cos on :func:`check_arguments`; whether it may run.

    Parameters
    ----------
    lib : ctypes.CDLL
        A lockstep build with ``DELTACTL_XMATH`` (``lockstep_xmath() == 1``).
    n : int
        Uniform arguments checked.

    Returns
    -------
    bool
        True when the table was found and every argument gives the scalar libm's bits.
    """
    tab = libm_table()
    if tab is None:
        return False
    tab = np.ascontiguousarray(tab)
    lib.lockstep_xmath_table(tab.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
    x = np.ascontiguousarray(check_arguments(n))
    lib.lockstep_xmath_check.restype = ctypes.c_long
    ptr = x.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
    bad = lib.lockstep_xmath_check(ctypes.c_long(len(x)), ptr)
    return bad == 0
