"""Logs of a robot's joints and torques: reading and checking them, and the filtered rows of the estimate.

A log is a CSV file with a header naming ``t, theta1, theta2, theta3, u1, u2, u3`` (s, rad,
N m joint torques; any order, case and spaces ignored, other columns ignored) sampled at
a fixed rate.  :func:`read_log` refuses in one line what it cannot use.

:func:`filtered_rows` turns a log into the equations ``u = Y_base(theta, dtheta, ddtheta) beta``:

1. the angles are filtered without phase (``scipy.signal.sosfiltfilt``, Butterworth of order
   :data:`ORDER` at the cut-off, default :data:`DEFAULT_CUTOFF`); velocities and accelerations
   are their central differences;
2. the base regressor is evaluated at every sample, and its columns and the torques are
   filtered by the same zero-phase filter ("parallel filtering"): the filter is linear, so
   ``filter(u) = filter(Y) beta`` holds wherever ``u = Y beta`` does, and both sides see the
   same phase and the same attenuation;
3. :func:`edge_samples` at each end are dropped (the filter's start-up), and the rows are
   taken every :func:`decimation` samples (``round(rate / (2 cutoff))``), where the filtered
   noise is nearly uncorrelated from row to row; what correlation is left (0.08 between
   neighbouring rows for white noise at the defaults) is known from the filter
   (:func:`row_correlation`) and enters the estimate's covariance.
"""

import dataclasses
import math
import warnings
from pathlib import Path

import numpy as np

from deltactl.errors import InvalidInput
from deltactl.identification.base import regressor_rows

__all__ = ["Log", "read_log", "check_cutoff", "check_explainable", "filtered_rows", "Rows",
           "LOG_COLUMNS", "DEFAULT_CUTOFF", "ORDER", "MIN_ROWS",
           "edge_samples", "decimation", "minimum_samples", "row_correlation"]

LOG_COLUMNS = ("t", "theta1", "theta2", "theta3", "u1", "u2", "u3")
#: Default cut-off of the zero-phase filter (Hz): 30 times the highest harmonic of the default excitation;
#: lower cut-offs bias the inertia and friction estimates at velocity reversals (see docs/identification.md).
DEFAULT_CUTOFF = 30.0
#: Order of the Butterworth filter (applied forwards and backwards: order 8 in effect).
ORDER = 4
#: Rows (decimated, per joint) a log must leave after trimming.
MIN_ROWS = 60
#: Largest deviation of a time step from the mean step, relative.
STEP_TOLERANCE = 1e-3
#: Largest joint angle (rad) a log may hold: a Delta's arms never turn further from the horizontal.
MAX_ANGLE = math.pi


@dataclasses.dataclass
class Log:
    """A checked log: times (N,) s, joint angles (N, 3) rad, torques (N, 3) N m, at ``rate`` Hz."""

    path: Path
    t: np.ndarray
    theta: np.ndarray
    u: np.ndarray
    rate: float


def _header(path, line):
    names = [c.strip().strip("\"'").lower() for c in line.lstrip("\ufeff").split(",")]
    names[0] = names[0].lstrip("#").strip()
    missing = [c for c in LOG_COLUMNS if c not in names]
    if missing:
        raise InvalidInput(f"log {path} has no column {', '.join(missing)} (its header is {line.strip()[:60]!r}); "
                           f"a log needs the columns {','.join(LOG_COLUMNS)}")
    twice = next((c for c in LOG_COLUMNS if names.count(c) > 1), None)
    if twice:
        raise InvalidInput(f"log {path}: its header names column {twice} twice; keep one")
    return [names.index(c) for c in LOG_COLUMNS], len(names)


def _cells(path, rows, cols, width, line_numbers):
    """The columns ``cols`` of the data ``rows`` as floats, or a one-line error naming the line."""
    for k, row in enumerate(rows):
        if row.count(",") != width - 1:
            raise InvalidInput(f"log {path}: line {line_numbers[k]} has {row.count(',') + 1} cells, "
                               f"the header {width}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return np.loadtxt(rows, delimiter=",", usecols=cols, ndmin=2, comments=None)
    except ValueError:
        for k, row in enumerate(rows):
            cells = row.split(",")
            for name, c in zip(LOG_COLUMNS, cols):
                try:
                    float(cells[c])
                except ValueError:
                    raise InvalidInput(f"log {path}: line {line_numbers[k]} has a non-numeric value "
                                       f"{cells[c].strip()[:20]!r} in column {name}") from None
        raise


#: Lines of a log parsed at once: a long log is read block by block, never held as text whole.
READ_BLOCK = 50_000


def _read_rows(path):
    """``(data (N, 7) in LOG_COLUMNS order, line numbers (N,))`` of a log's samples, read block by block."""
    header, blocks, numbers, rows, where = None, [], [], [], []

    def flush():
        blocks.append(_cells(path, rows, cols, width, where))
        numbers.append(np.array(where))
        rows.clear()
        where.clear()

    with open(path, encoding="utf-8-sig") as f:
        for k, line in enumerate(f, start=1):
            if not line.strip():
                continue
            if header is None:
                header = line
                cols, width = _header(path, line)
                continue
            rows.append(line)
            where.append(k)
            if len(rows) == READ_BLOCK:
                flush()
    if header is None:
        raise InvalidInput(f"log {path} is empty; it needs a header {','.join(LOG_COLUMNS)} and samples")
    if rows:
        flush()
    if not blocks:
        raise InvalidInput(f"log {path} has a header but no samples")
    return np.concatenate(blocks), np.concatenate(numbers)


def read_log(path, cutoff=DEFAULT_CUTOFF):
    """Read and check a log (see the module notes).

    Parameters
    ----------
    path : path-like
    cutoff : float
        The filter's cut-off (Hz), for the shortest log accepted (:func:`minimum_samples`).

    Returns
    -------
    Log

    Raises
    ------
    InvalidInput
        One line: a missing file or column (named), a non-numeric, NaN or infinite value
        (line and column), times not increasing at a fixed rate, or a log too short (the minimum).
    """
    cutoff = check_cutoff(cutoff)
    path = Path(path)
    if not path.is_file():
        raise InvalidInput(f"log {path} " + ("is not a file" if path.exists() else "does not exist"))
    try:
        data, line_numbers = _read_rows(path)
    except (OSError, UnicodeDecodeError) as e:
        raise InvalidInput(f"cannot read log {path}: {getattr(e, 'strerror', None) or e}") from None
    bad = np.argwhere(~np.isfinite(data))
    if len(bad):
        k, j = bad[0]
        raise InvalidInput(f"log {path}: line {line_numbers[k]} has a NaN or infinite value in column "
                           f"{LOG_COLUMNS[j]}; remove or repair the sample")
    t = data[:, 0]
    rate = _check_times(path, t, line_numbers)
    check_cutoff(cutoff, rate)
    need = minimum_samples(rate, cutoff)
    if len(t) < need:
        raise InvalidInput(f"log {path} has {len(t)} samples ({len(t) / rate:.3g} s at {rate:g} Hz); at least "
                           f"{need} ({need / rate:.3g} s) are needed at a cut-off of {cutoff:g} Hz")
    return Log(path, t.copy(), data[:, 1:4].copy(), data[:, 4:7].copy(), rate)  # copies: data is freed


def check_cutoff(cutoff, rate=None):
    """The filter's cut-off (Hz) as a float: a positive finite frequency, below the Nyquist
    frequency ``rate / 2`` when the log's ``rate`` (Hz) is known; a one-line error otherwise."""
    try:
        c = float(cutoff)
    except (TypeError, ValueError):
        raise InvalidInput(f"cut-off {cutoff!r} is not a number; give a frequency in Hz") from None
    if not (math.isfinite(c) and c > 0):
        raise InvalidInput(f"cut-off {cutoff!r} Hz must be a positive finite frequency (default "
                           f"{DEFAULT_CUTOFF:g})")
    if rate is not None and not c < 0.5 * rate:
        raise InvalidInput(f"cut-off {c:g} Hz must be below half the log's rate "
                           f"({0.5 * rate:g} Hz)")
    return c


def check_explainable(log, robot):
    """Refuse, in one line saying why, a log ``robot``'s model cannot explain: angles beyond
    :data:`MAX_ANGLE` (degrees, or not joint angles), angles where the loops cannot close
    (outside the workspace), or torques that are all zero (nothing drives the motion)."""
    from deltactl.identification.base import evaluate

    big = np.abs(log.theta) > MAX_ANGLE
    if big.any():
        k, j = np.argwhere(big)[0]
        raise InvalidInput(f"log {log.path}: theta{j + 1} = {log.theta[k, j]:.6g} at "
                           f"t = {log.t[k]:.6g} s is beyond pi rad; the angles must be in radians "
                           "(degrees? multiply by pi/180)")
    x = evaluate(robot, "fk", log.theta)[0][:, :, 0]
    open_ = ~np.all(np.isfinite(x), axis=1)
    if open_.any():
        k = int(np.argmax(open_))
        angles = ", ".join(f"{v:.4g}" for v in log.theta[k])
        raise InvalidInput(f"log {log.path}: at t = {log.t[k]:.6g} s the angles ({angles}) rad "
                           "are outside "
                           "this robot's workspace (its loops cannot close); check the "
                           "angles' zero and sign, and --robot/--robot-param")
    if not np.any(log.u):
        raise InvalidInput(f"log {log.path}: its torques are all zero, so they cannot explain the "
                           "motion; "
                           "log the joint torques (N m) in u1, u2, u3")


def _check_times(path, t, line_numbers):
    """The sampling rate (Hz) of increasing times at a fixed step; a one-line error otherwise."""
    if len(t) < 3:
        raise InvalidInput(f"log {path} has {len(t)} samples; a log needs many more")
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.argmax(dt <= 0))
        raise InvalidInput(f"log {path}: times are not increasing at line {line_numbers[k + 1]} "
                           f"(t = {t[k + 1]:.9g} s after {t[k]:.9g} s)")
    step = (t[-1] - t[0]) / (len(t) - 1)
    dev = np.abs(dt - step) / step
    if dev.max() > STEP_TOLERANCE:
        k = int(np.argmax(dev))
        raise InvalidInput(f"log {path}: samples are not at a fixed rate (the step to line {line_numbers[k + 1]} "
                           f"is {dt[k]:.6g} s, the mean {step:.6g} s); resample it to a constant step")
    return 1.0 / step


def edge_samples(rate, cutoff):
    """Samples dropped at each end: ``ceil(4 rate / cutoff)``, where the filter's impulse response has decayed
    to 1e-4 of its peak."""
    return int(math.ceil(4 * rate / cutoff))


def decimation(rate, cutoff):
    """Samples between rows: ``max(1, round(rate / (2 cutoff)))``."""
    return max(1, int(round(rate / (2 * cutoff))))


def minimum_samples(rate, cutoff):
    """Shortest log (samples): both edges and :data:`MIN_ROWS` rows."""
    return 2 * edge_samples(rate, cutoff) + MIN_ROWS * decimation(rate, cutoff)


@dataclasses.dataclass
class Rows:
    """A log's filtered equations ``u = Y beta``.

    Attributes
    ----------
    Y : (n, 3, 6)
        The filtered base regressor at the rows.
    u : (n, 3)
        The filtered torques at the rows (N m).
    t : (n,)
        Row times (s).
    Y_all, u_all, t_all : arrays
        The same at every sample between the trimmed edges (for the residual and the figure).
    theta, dtheta, ddtheta : (m, 3)
        The filtered states at those samples (rad, rad/s, rad/s^2).
    edge, step : int
        Samples trimmed at each end, and samples between rows.
    correlation : (L,)
        Correlation of white torque noise, filtered as the torques are, between rows 0, 1, ... L-1 apart
        (:func:`row_correlation`).
    """

    Y: np.ndarray
    u: np.ndarray
    t: np.ndarray
    Y_all: np.ndarray
    u_all: np.ndarray
    t_all: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    ddtheta: np.ndarray
    edge: int
    step: int
    correlation: np.ndarray


def filtered_rows(log, robot, cutoff=DEFAULT_CUTOFF, held=True):
    """The equations of ``log`` for ``robot``'s geometry (see the module notes).

    Parameters
    ----------
    log : Log
    robot : deltactl.Delta
    cutoff : float
        Cut-off of the zero-phase filter (Hz).
    held : bool
        Each logged torque acts from its sample to the next (a drive's command under a zero-order
        hold, as in deltactl's sampled runs): the torque acting around sample k is then
        ``(u[k-1] + u[k]) / 2``, which removes the hold's half-sample delay.  False: the torques are
        the values at the sample times (a measured current).

    Raises
    ------
    InvalidInput
        If the cut-off is not below the Nyquist frequency of the log.
    """
    import scipy.signal

    cutoff = check_cutoff(cutoff, log.rate)
    sos = scipy.signal.butter(ORDER, cutoff, fs=log.rate, output="sos")
    dt = 1.0 / log.rate
    th = _filtered(sos, log.theta)
    dth = np.gradient(th, dt, axis=0)
    ddth = np.gradient(dth, dt, axis=0)
    Y = regressor_rows(robot, th, dth, ddth)
    for i, j in np.ndindex(*Y.shape[1:]):  # in place, column by column: no copies of the whole regressor
        Y[:, i, j] = scipy.signal.sosfiltfilt(sos, Y[:, i, j])
    u = log.u
    if held:
        u = np.vstack([u[:1], 0.5 * (u[1:] + u[:-1])])
    u = _filtered(sos, u)
    edge, step = edge_samples(log.rate, cutoff), decimation(log.rate, cutoff)
    keep = slice(edge, len(log.t) - edge)
    rows = slice(edge, len(log.t) - edge, step)
    return Rows(Y[rows], u[rows], log.t[rows], Y[keep], u[keep], log.t[keep], th[keep], dth[keep], ddth[keep],
                edge, step, row_correlation(sos, edge, step, held))


def _filtered(sos, a):
    """``sosfiltfilt`` along axis 0, column by column (the same numbers, a column's temporaries at a time)."""
    import scipy.signal

    out = np.empty_like(a, dtype=float)
    for j in range(a.shape[1]):
        out[:, j] = scipy.signal.sosfiltfilt(sos, a[:, j])
    return out


def row_correlation(sos, edge, step, held):
    """Correlation between rows ``0, 1, ...`` apart (``step`` samples each) of white noise after the torques'
    filter (the hold's two-sample mean if ``held``, then ``sosfiltfilt`` with ``sos``), while not negligible.
    """
    import scipy.signal

    n = 4 * edge + 1
    h = np.zeros(n)
    h[n // 2] = 1.0
    if held:
        h = np.concatenate([h[:1], 0.5 * (h[1:] + h[:-1])])
    h = scipy.signal.sosfiltfilt(sos, h)
    acf = np.correlate(h, h, "full")[n - 1:]
    rho = acf[::step] / acf[0]
    last = np.nonzero(np.abs(rho) > 1e-6)[0][-1]
    return rho[:last + 1]
