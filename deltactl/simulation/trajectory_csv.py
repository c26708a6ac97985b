"""Platform trajectories from a CSV file: :func:`read_trajectory_csv` reads and checks the columns
``t, x, y, z`` (s, m), refusing in one line what it cannot use; :class:`CsvTrajectory` fits them.
Notes about a file go to the ``deltactl.simulation.trajectories`` logger."""

import codecs
import logging
import re
import warnings
from itertools import repeat
from pathlib import Path

import numpy as np

from deltactl.errors import InvalidInput
from deltactl.simulation.smoothing import choose_mu, fit_path
from deltactl.simulation.trajectories import Trajectory
from deltactl.validation import nonnegative

__all__ = ["CsvTrajectory", "read_trajectory_csv", "plan_arrivals", "MIN_ROWS", "MAX_ROWS",
           "MIN_STEP"]

log = logging.getLogger("deltactl.simulation.trajectories")

MIN_ROWS = 8  #: fewest data rows accepted
MAX_ROWS = 2_000_000  #: most data rows accepted (33 min at 1 kHz)
MAX_BYTES = 1 << 30  #: largest file read
MIN_STEP = 1e-9  #: smallest time step (s); it must also exceed 1000 ulp of the largest |t|
COLUMNS = ("t", "x", "y", "z")

_NUMBER = re.compile(r"\s*[+-]?(?:(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|nan|inf|infinity)\s*", re.I)
_BOMS = ((codecs.BOM_UTF32_LE, None), (codecs.BOM_UTF32_BE, None), (codecs.BOM_UTF8, "utf-8-sig"),
         (codecs.BOM_UTF16_LE, "utf-16"), (codecs.BOM_UTF16_BE, "utf-16"))


def plan_arrivals(plan_json):
    """``{"place_error_m": t, "pick_error_m": t}``: when a plan's legs arrive at the place and
    back at the pick point (s, from its ``legs``: start plus motion time); empty without a
    readable plan.json."""
    import json

    try:
        legs = json.loads(Path(plan_json).read_text())["legs"]
        return {f"{leg['to']}_error_m": float(leg["start_s"]) + float(leg["motion_time_s"])
                for leg in legs[:2]}
    except (OSError, ValueError, KeyError, TypeError, IndexError):
        return {}


def _read_lines(path):
    """The lines of the file: UTF-8 (with or without a byte-order mark) or UTF-16 with one."""
    if not path.is_file():
        raise InvalidInput(f"trajectory file {path} " + ("is not a file" if path.exists() else "does not exist"))
    try:
        if path.stat().st_size > MAX_BYTES:
            raise InvalidInput(f"trajectory file {path} is larger than {MAX_BYTES:,} bytes; resample it at a "
                               "lower rate")
        raw = path.read_bytes()
    except OSError as e:
        raise InvalidInput(f"cannot read trajectory file {path}: {e.strerror or e}") from None
    codec = next((c for bom, c in _BOMS if raw.startswith(bom)), "utf-8")
    if codec is None:
        raise InvalidInput(f"trajectory file {path} is UTF-32 text; save it as UTF-8")
    if codec == "utf-8" and b"\0" in raw:
        raise InvalidInput(f"trajectory file {path} contains NUL bytes (UTF-16 without a byte-order mark, or "
                           "not text); save it as UTF-8")
    try:
        text = raw.decode(codec)
    except UnicodeDecodeError as e:
        if codec != "utf-8":
            raise InvalidInput(f"trajectory file {path} starts with a {codec} byte-order mark but is not "
                               f"{codec} text; save it as UTF-8") from None
        line = raw.count(b"\n", 0, e.start) + 1
        raise InvalidInput(f"trajectory file {path} is not UTF-8 text (byte 0x{raw[e.start]:02x} on line {line}; "
                           "Latin-1?); save it as UTF-8") from None
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    return text.split("\n")


def _columns(path, first):
    """Indices of the cells t, x, y, z in a row, and whether ``first`` is a header."""
    cells = first.lstrip("\ufeff").split(",")
    if all(_NUMBER.fullmatch(c) for c in cells):
        if len(cells) < 4:
            raise InvalidInput(f"trajectory file {path}: its first row has {len(cells)} cells; a file without "
                               "a header needs the columns t,x,y,z")
        log.info("trajectory file %s has no header: reading its columns 1-4 of %d as t,x,y,z", path, len(cells))
        return [0, 1, 2, 3], False
    names = [c.strip().strip("\"'").lower() for c in cells]
    names[0] = names[0].lstrip("#").strip()  # numpy.savetxt writes "# t,x,..."
    missing = [c for c in COLUMNS if c not in names]
    header = first.strip()[:60]
    if len(missing) == 4:
        raise InvalidInput(f"trajectory file {path}: its first line {header!r} is neither numbers nor a header "
                           "naming the columns t,x,y,z")
    if missing:
        raise InvalidInput(f"trajectory file {path} has no column {','.join(missing)} (header {header!r}); "
                           "name the columns t,x,y,z (any order; others are ignored)")
    twice = next((c for c in COLUMNS if names.count(c) > 1), None)
    if twice:
        raise InvalidInput(f"trajectory file {path}: its header names column {twice} twice; keep one")
    return [names.index(c) for c in COLUMNS], True


def _loads(rows, cols):
    """The cells ``cols`` of ``rows`` as floats (len(rows), len(cols)), or None if one is not a number."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return np.loadtxt(rows, delimiter=",", usecols=cols, comments=None, ndmin=2, dtype=float)
    except ValueError:
        return None


def read_trajectory_csv(path):
    """Read the ``t, x, y, z`` columns of a trajectory CSV file.

    Parameters
    ----------
    path : path-like
        UTF-8 (a byte-order mark is allowed) or UTF-16 with one; comma-separated;
        a header naming ``t, x, y, z`` in any order (case and spaces ignored; other
        columns ignored), or none and ``t, x, y, z`` first.  Blank lines are skipped.

    Returns
    -------
    t : ndarray, shape (N,)
        Times (s): :data:`MIN_ROWS` to :data:`MAX_ROWS`, increasing at a fixed
        step (1e-6 relative) of at least :data:`MIN_STEP`.
    xyz : ndarray, shape (N, 3)
        Platform positions (m), finite.

    Raises
    ------
    InvalidInput
        One line naming the file, the line at fault, and what to do.
    """
    path = Path(path)
    lines = _read_lines(path)
    head = next((k for k, ln in enumerate(lines) if ln and not ln.isspace()), None)
    if head is None:
        raise InvalidInput(f"trajectory file {path} is empty; it needs at least {MIN_ROWS} rows of t,x,y,z")
    cols, has_header = _columns(path, lines[head])
    start = head + 1 if has_header else head
    rows = [ln for ln in lines[start:] if ln and not ln.isspace()]

    def where(k):  # "line L" of rows[k] in the file
        return f"line {[i for i, ln in enumerate(lines[start:], start + 1) if ln and not ln.isspace()][k]}"

    if not rows:
        raise InvalidInput(f"trajectory file {path} is empty after its header; it needs at least {MIN_ROWS} rows")
    if len(rows) > MAX_ROWS:
        raise InvalidInput(f"trajectory file {path} has {len(rows):,} rows, more than the {MAX_ROWS:,} accepted; "
                           "resample it to a lower rate")
    commas = lines[head].count(",")
    counts = np.fromiter(map(str.count, rows, repeat(",")), dtype=np.int64, count=len(rows))
    if np.any(counts != commas):
        k = int(np.argmax(counts != commas))
        raise InvalidInput(f"trajectory file {path}: {where(k)} has {counts[k] + 1} cells, expected "
                           f"{commas + 1} like its {'header' if has_header else 'first row'}")
    data = _parse(path, rows, cols, where)
    _check_times(path, data[:, 0], where)
    return data[:, 0].copy(), data[:, 1:].copy()


def _parse(path, rows, cols, where):
    """The cells ``cols`` of ``rows`` as floats (N, 4); a non-numeric or non-finite cell is refused."""
    data = _loads(rows, cols)
    if data is None:  # find the first unreadable row by bisection
        lo, hi = 0, len(rows)
        while hi - lo > 1:
            mid = (lo + hi) // 2
            lo, hi = (mid, hi) if _loads(rows[lo:mid], cols) is not None else (lo, mid)
        cells = [rows[lo].split(",")[c] for c in cols]
        j = next((j for j, c in enumerate(cells) if not c.strip() or _loads([c], [0]) is None), 0)
        raise InvalidInput(f"trajectory file {path}: {where(lo)} has a non-numeric cell {cells[j].strip()[:30]!r} "
                           f"in column {COLUMNS[j]}; t,x,y,z must be numbers")
    bad = np.argwhere(~np.isfinite(data))
    if len(bad):
        raise InvalidInput(f"trajectory file {path}: {where(bad[0][0])} has a NaN or infinite value in column "
                           f"{COLUMNS[bad[0][1]]}; t,x,y,z must be finite")
    return data


def _check_times(path, t, where):
    """Refuse too few rows, and a time step that is too fine to resolve, not increasing, or uneven."""
    n = len(t)
    if n < MIN_ROWS:
        raise InvalidInput(f"trajectory file {path} has {n} rows; at least {MIN_ROWS} are needed")
    tmax = float(np.max(np.abs(t)))
    step = (t[-1] - t[0]) / (n - 1)
    finest = max(MIN_STEP, 1e3 * float(np.spacing(tmax)))
    if 0 < step < finest:
        why = "the limit" if finest == MIN_STEP else f"1000 ulp of |t| = {tmax:.6g} s: t would lose resolution"
        raise InvalidInput(f"trajectory file {path}: its time step {step:.3g} s is below {finest:.3g} s ({why}); "
                           "resample it at a lower rate, with t in seconds")
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.argmax(dt <= 0))
        raise InvalidInput(f"trajectory file {path}: times are not increasing at {where(k + 1)} "
                           f"(t = {t[k + 1]:.9g} s after {t[k]:.9g} s); sort the file by time")
    dev = np.abs(dt - step)
    k = int(np.argmax(dev))
    if dev[k] > 1e-6 * step + 4 * np.spacing(tmax):
        raise InvalidInput(f"trajectory file {path}: samples are not at a fixed rate (the step to {where(k + 1)} "
                           f"is {dt[k]:.9g} s, the mean {step:.9g} s); resample it to a constant time step")


class CsvTrajectory(Trajectory):
    """Platform path from a CSV file of ``t, x, y, z`` sampled at a fixed rate.

    Each coordinate is fitted by a cubic smoothing spline, the minimiser of
    ``sum_i (y_i - f(t_i))**2 + lam * integral f''(t)**2 dt``, differentiated
    analytically; evaluating outside the file's time range is refused.

    Parameters
    ----------
    path : path-like
        Read by :func:`read_trajectory_csv` (columns matched by the header;
        others, such as a planner's ``theta1 .. u3``, ignored).
    lam : float, optional
        Fixed smoothing (s**3, all axes; 0 interpolates) instead of the choice by
        generalised cross-validation (GCV).

    Attributes
    ----------
    lam : ndarray, shape (3,)
        The smoothing of each axis (s**3).  ``dt``, ``t0``, ``t1``: the time step and range (s).
    checkpoints : dict
        For a plan's ``trajectory.csv`` (a ``plan.json`` beside it), the planned arrivals (s):
        ``{"place_error_m": t_place, "pick_error_m": t_pick}``
        (see :mod:`deltactl.simulation.metrics`); empty otherwise.

    Raises
    ------
    InvalidInput
        One line naming the file and what to do.

    Notes
    -----
    *Smoothing*: ``lam = mu dt**3`` per axis, ``mu`` minimising GCV over
    :data:`deltactl.simulation.smoothing.MU_GRID` on the inner half of the file or, beyond
    :data:`~deltactl.simulation.smoothing.GCV_WINDOW` rows, of :data:`GCV_WINDOWS` windows of
    that length; the fit uses every row
    (a banded solve per axis).  1,000,000 rows (78 MB) are read and fitted in
    3-5 s on a 2-core machine.  A clean file is interpolated; with 1e-4 or 1e-3 m
    of noise on the paper's circle at 1 kHz, the rms error is within 20 % of
    that of the best ``mu``.  *Ends*: a natural spline has ``f'' = 0`` there; the
    file's acceleration at each end (a quartic least-squares fit to
    ``12 max(mu, 1)**0.25`` rows) is added as a C2 cubic bump, so a path that
    starts at speed is fitted as well at its ends as inside.  *Fidelity*: the
    paper's circle ``x = 0.3 (1 - cos 2 pi t)``, ``y = 0.3 sin 2 pi t``,
    ``z = 0.7`` written at 1 kHz with 17 digits is fitted within 3e-12 m of its
    points and of the path between them, 1.5e-8 m/s and 5.1e-5 m/s**2 of its
    derivatives.  ``scipy.interpolate.make_smoothing_spline(lam=None)``, used
    before, searches ``lam`` over ``(0, N)`` on a linear scale and misses GCV's
    minimum at usual rates (501 rows of the circle at 1 kHz came out 6 cm off;
    2001 rows at 200 Hz, a straight line); for a given ``lam`` the two agree.
    """

    name = "csv"
    MIN_ROWS = MIN_ROWS

    def __init__(self, path, lam=None):
        self.path = Path(path)
        t, xyz = read_trajectory_csv(self.path)
        self.t0, self.t1 = float(t[0]), float(t[-1])
        self.dt = (self.t1 - self.t0) / (len(t) - 1)
        mu = None if lam is None else np.full(3, nonnegative(lam, f"trajectory file {self.path}: lam") / self.dt**3)
        try:  # a numerical warning or failure becomes one line naming the file
            with warnings.catch_warnings(), np.errstate(over="raise", divide="raise", invalid="raise"):
                warnings.simplefilter("error")
                mu = choose_mu(xyz) if mu is None else mu
                spline = fit_path(t, xyz, mu)
                self._fits = (spline, spline.derivative(1), spline.derivative(2))
        except (Warning, ArithmeticError, ValueError, np.linalg.LinAlgError) as e:
            why = (str(e) or type(e).__name__).splitlines()[0]
            raise InvalidInput(f"trajectory file {self.path}: the spline fit failed ({why}); "
                               "check that t is in s and x, y, z in m") from None
        self.lam = mu * self.dt**3
        self.checkpoints = plan_arrivals(self.path.parent / "plan.json")

    def __call__(self, t):
        t = np.atleast_1d(np.asarray(t, float))
        if t.size and (t.min() < self.t0 - 1e-12 or t.max() > self.t1 + 1e-9):
            raise InvalidInput(f"trajectory file {self.path} covers t = {self.t0:g} .. {self.t1:g} s; "
                               f"the simulation needs up to {t.max():g} s (shorten --duration)")
        return tuple(f(t) for f in self._fits)

    def describe(self):
        return {"type": self.name, "path": str(self.path)}
