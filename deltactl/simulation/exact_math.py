"""The exact vector math of the lockstep loops: glibc's tables, and the proof before use.

A lockstep build with ``DELTACTL_XMATH`` computes sin, cos, tanh, exp, asin and atan2 four lanes
at a time with the arithmetic of glibc's ``__sin_fma`` / ``__cos_fma``, its ``tanh`` on
``__expm1_fma``, its ``__exp_fma``, ``__ieee754_asin_fma`` and ``__ieee754_atan2_fma``
(``derive/lockstep_c.py``), so its lanes stay bit for bit the scalar C's.  That needs four of
glibc's tables, not exported, read from the system libm this process runs: ``sin(k/128)``,
``cos(k/128)`` and their tails (440 doubles, found by its rows as the scalar libm gives them),
atan's 241 expansion points (found by ``x0`` and ``atan(x0)``), exp's data (found by
``128 / ln 2``) and asin's rows below 1/2 (found by their grid).  A build is used only if, with
those tables, its functions equal the scalar libm's on every one of :func:`check_arguments` and
:func:`check_pairs`; otherwise the lockstep takes the scalar libm per lane.
"""

import ctypes
import ctypes.util
import functools
import math
import struct
from pathlib import Path

import numpy as np

__all__ = ["libm_table", "atan_table", "exp_data", "asin_table", "check_arguments", "check_pairs",
           "verify_exact_math"]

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


@functools.cache  # the libm a process has mapped does not change: read once, searched per table
def _libm_bytes():
    """The bytes of the libm mapped into this process, or None."""
    path = _libm_path()
    if path is None:
        return None
    try:
        return Path(path).read_bytes()
    except OSError:
        return None


def _frozen(values):
    """A read-only float copy: one table shared by every build of the process."""
    tab = np.array(values, float).ravel()
    tab.flags.writeable = False
    return tab


def _find(key, before, count, accept):
    """The first ``count`` doubles of libm starting ``before`` doubles ahead of an occurrence of
    the double ``key`` that ``accept`` takes, read-only; or None."""
    data = _libm_bytes()
    if data is None:
        return None
    pattern = struct.pack("<d", key)
    pos = data.find(pattern)
    while pos >= 0:
        start = pos - 8 * before
        if start >= 0 and start + 8 * count <= len(data):
            values = np.frombuffer(data, "<f8", count, start)
            if accept(values):
                return _frozen(values)
        pos = data.find(pattern, pos + 1)
    return None


@functools.cache
def libm_table():
    """glibc's sin/cos table (440 doubles: per row k sin, its tail, cos, its tail), or None.

    Returns
    -------
    ndarray or None
        None where no libm file holds rows matching ``math.sin(k/128)``, ``math.cos(k/128)``
        (another C library, another glibc algorithm).
    """
    k = np.arange(_FIRST, _ROWS)

    def accept(tab):
        rows = tab.reshape(_ROWS, 4)
        return (np.array_equal(rows[0], [0.0, 0.0, 1.0, 0.0])
                and np.array_equal(rows[_FIRST:, 0], [math.sin(i / 128) for i in k])
                and np.array_equal(rows[_FIRST:, 2], [math.cos(i / 128) for i in k]))

    return _find(math.sin(_FIRST / 128), 4 * _FIRST, 4 * _ROWS, accept)


@functools.cache
def atan_table():
    """glibc's atan table (241 rows of 7 doubles: x0 near (i + 16) / 256, atan x0, ...), or None.

    Found in the system libm by its first two columns: ``x0`` within 1/512 of ``(i + 16) / 256``
    and ``atan(x0)`` as the scalar libm gives it, on every row (no value of it is known ahead,
    so every double near 1/16 is a candidate first row).

    Returns
    -------
    ndarray or None
    """
    data = _libm_bytes()
    if data is None:
        return None
    rows = np.arange(241)
    for offset in range(8):
        a = np.frombuffer(data, "<f8", (len(data) - offset) // 8, offset)
        with np.errstate(invalid="ignore"):
            first = np.flatnonzero((a >= 15.5 / 256) & (a < 16.5 / 256))
        for c in first[first + 241 * 7 <= len(a)]:
            tab = a[c:c + 241 * 7].reshape(241, 7)
            if (np.all((tab[:, 0] >= (rows + 15.5) / 256) & (tab[:, 0] < (rows + 16.5) / 256))
                    and all(math.atan(x0) == t1 for x0, t1 in tab[:, :2])):
                return _frozen(tab)
    return None


@functools.cache
def exp_data():
    """glibc's exp data (270 doubles: 128 / ln 2, -ln 2 / 128 in two parts, the polynomial, the
    shift, exp2's constants, then per entry k < 128 the tail and the bits of 2^(k/128) less
    k << 45), or None.

    Found in the system libm by its first entry, ``128 / ln 2``, and checked: the shift
    ``1.5 * 2^52`` and every entry within an ulp of ``2^(k/128)``.
    """
    k = np.arange(128)

    def accept(e):
        bits = e[14:].view("<u8")[1::2] + (k.astype(np.uint64) << np.uint64(45))
        near = np.allclose(bits.view("<f8"), np.exp2(k / 128), rtol=3e-16)
        return e[7] == 1.5 * 2.0 ** 52 and near

    return _find(128 / math.log(2), 0, 270, accept)


@functools.cache
def asin_table():
    """glibc's asin table below 0.5 (96 rows of 11 doubles: x0, the Taylor coefficients about it,
    asin x0), or None.

    Found in the system libm by its grid, exact in binary: x0 = 1/8 + (i + 1/2)/256 for the
    32 rows below 1/4, 1/4 + (i + 1/2)/256 for the 64 above, with ``1 / sqrt(1 - x0^2)`` and
    ``asin(x0)`` in the second and last columns.
    """
    i = np.arange(96)
    grid = np.where(i < 32, 0.125 + (i + 0.5) / 256, 0.25 + (i - 32 + 0.5) / 256)

    def accept(tab):
        rows = tab.reshape(96, 11)
        return (np.array_equal(rows[:, 0], grid)
                and np.allclose(rows[:, 1], 1 / np.sqrt(1 - grid ** 2), rtol=1e-15)
                and np.allclose(rows[:, 8], np.arcsin(grid), rtol=3e-16))

    return _find(grid[0], 0, 96 * 11, accept)


def check_arguments(n=1 << 17, seed=0):
    """Arguments a build's sin, cos, tanh, exp and asin must match the scalar libm's on.

    ``n`` uniform over [-3.2, 3.2] (rad: the workspace's angles, the table's range and the
    first reduction's), ``n / 2`` over [-1, 1] (asin's), ``n / 2`` over [-40, 40] and
    log-uniform up to 2^27 of either sign (the reduction by multiples of pi/2), ``n / 2``
    log-uniform in magnitude over [2^-60, 2^10] of either sign (tanh's, the friction's
    ``dtheta / v_s``, and exp's), every branch point of glibc's code (sin and cos: 2^-27,
    2^-26, 0.126, 0.855469, 2.426265, 105414350; tanh: 2^-55, 0.5 ln 2 / 2, 1.5 ln 2 / 2, 1, 22,
    the ``k`` of expm1 turning 20 and 57; exp: 2^-54, 512, 709.78, -708.4, -745.1; asin: 1/8,
    1/4, 1/2 and the tables' row edges) and its neighbours, signed zeros, infinities and NaN;
    padded to a multiple of 4.
    """
    rng = np.random.default_rng(seed)
    ln2 = math.log(2)
    edges = np.array([2.0 ** -27, 2.0 ** -26, 0.126, 0.855469, 2.426265, 1.0 / 128, math.pi / 2,
                      math.pi, 1.5 * math.pi, 105414350.0,
                      2.0 ** -55, 0.25 * ln2, 0.75 * ln2, 1.0, 22.0, 9.75 * ln2, 19.75 * ln2,
                      28.25 * ln2, 2.0 ** -54, 512.0, 709.78, 708.4, 745.1, 0.125, 0.25, 0.5,
                      1.0 / 128 + 0.125, 1.0 / 128 + 0.25])
    near = np.concatenate([np.nextafter(edges, 0), edges, np.nextafter(edges, 64)])
    special = [0.0, -0.0, math.inf, -math.inf, math.nan, 1e-300, 5e-324]
    wide = np.exp2(rng.uniform(-60, 10, n // 2)) * rng.choice([-1.0, 1.0], n // 2)
    far = np.concatenate([rng.uniform(-40, 40, n // 4), np.exp2(rng.uniform(1, 27, n // 4))])
    unit = rng.uniform(-1, 1, n // 2)
    x = np.concatenate([rng.uniform(-3.2, 3.2, n), unit, wide, far, -far, near, -near, special])
    return np.concatenate([x, np.zeros(-len(x) % 4)])


def check_pairs(n=1 << 17, seed=0):
    """``(y, x)`` pairs a build's atan2 must match the scalar libm's on, each a multiple of 4 long.

    ``n`` points at uniform angles and log-uniform radii over [2^-12, 2^12] (every quadrant
    and both of glibc's branches, |y| < |x| and not, the polynomial below u = 1/16 and the
    table above), ``n / 4`` uniform in the square [-1, 1]^2 (the rod directions), the
    diagonals |y| = |x|, ``u`` at the table's row edges, and the special pairs: zeros of
    either sign, infinities, NaN, ratios beyond 2^+-57 and magnitudes beyond 2^+-500.
    """
    rng = np.random.default_rng(seed)
    r, a = np.exp2(rng.uniform(-12, 12, n)), rng.uniform(-math.pi, math.pi, n)
    sq = rng.uniform(-1, 1, (2, n // 4))
    d = rng.uniform(-2, 2, n // 16)
    edges = (np.arange(16, 258) - 0.5) / 256
    ue = np.concatenate([np.nextafter(edges, 0), edges, np.nextafter(edges, 2)])
    s = [0.0, -0.0, 1.0, -1.0, math.inf, -math.inf, math.nan, 2.0 ** -60, 2.0 ** 60, 2.0 ** -510,
         2.0 ** 510, 5e-324]
    sy, sx = (np.array(v, float).ravel() for v in np.meshgrid(s, s))
    y = np.concatenate([r * np.sin(a), sq[0], d, -d, ue, -ue, sy])
    x = np.concatenate([r * np.cos(a), sq[1], d, d, np.ones_like(ue), -np.ones_like(ue), sx])
    pad = np.ones(-len(x) % 4)
    return np.concatenate([y, pad]), np.concatenate([x, pad])


def verify_exact_math(lib, n=1 << 17):
    """Set ``lib``'s tables and check it on :func:`check_arguments` and :func:`check_pairs`.

    Parameters
    ----------
    lib : ctypes.CDLL
        A lockstep build with ``DELTACTL_XMATH`` (``lockstep_xmath() == 1``).
    n : int
        Uniform arguments checked.

    Returns
    -------
    bool
        True (the build may run) when both tables were found and every argument gives the
        scalar libm's bits.
    """
    tables = libm_table(), atan_table(), exp_data(), asin_table()
    if any(t is None for t in tables):
        return False
    tables = [np.ascontiguousarray(t) for t in tables]
    lib.lockstep_xmath_table(*[_ptr(t) for t in tables])
    x = np.ascontiguousarray(check_arguments(n))
    lib.lockstep_xmath_check.restype = lib.lockstep_xmath_check2.restype = ctypes.c_long
    y, x2 = (np.ascontiguousarray(v) for v in check_pairs(n))
    return (lib.lockstep_xmath_check(ctypes.c_long(len(x)), _ptr(x)) == 0
            and lib.lockstep_xmath_check2(ctypes.c_long(len(y)), _ptr(y), _ptr(x2)) == 0)


def _ptr(a):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
