"""Figures of a run (the paper's Figs. 3-5) and of a comparison, as PNG files; the shared style.

Figures are :class:`matplotlib.figure.Figure` objects with an Agg canvas of their own:
this module never imports :mod:`matplotlib.pyplot` nor changes the process's backend.
For speed: plain Unicode text (no mathtext), a fixed layout, few ticks, and curves drawn
per pixel column (:func:`envelope`; a one-sample spike stays visible).  Files are written
atomically (:func:`deltactl.fileio.atomic_write`).  A run is taken by duck typing: ``t``
(N,) s, ``theta``, ``theta_d`` (N, 3) rad, ``x``, ``x_d`` (N, 3) m, ``u`` (N, 3) N m,
``options`` (dict), and ``complete``, ``diverged_at`` if present.
"""

import math
import struct
import zlib

import matplotlib as mpl
import numpy as np
from matplotlib import ticker
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.font_manager import FontProperties
from matplotlib.lines import Line2D
from matplotlib.transforms import offset_copy

from deltactl.control.controllers import LABELS
from deltactl.fileio import atomic_write

__all__ = ["LABELS", "label", "envelope", "plot_run", "plot_comparison", "DPI", "LEGEND", "save",
           "yaxis", "curves", "stack"]

DPI = 110  #: pixels per inch of every figure written

_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")
_SUB = "₁₂₃"
_LONG = 50_000  # paths of more samples are drawn through _first_visits
_BAND = 8  # time curves of this many samples per pixel column or more are drawn as min-max bands
#: Legend style shared by every figure.
LEGEND = {"frameon": False, "fontsize": 9, "handlelength": 1.6, "columnspacing": 1.2, "borderaxespad": 0.2}


def label(name):
    """Display name of controller ``name``: :data:`LABELS` or, for any other name, the name itself."""
    return LABELS.get(name, str(name))


def envelope(t, y, columns):
    """Decimate a curve for drawing: the minimum and maximum of each bin of samples, in time order.

    Parameters
    ----------
    t, y : (N,) arrays
        Sample times (s), increasing and about evenly spaced; values (any unit).
    columns : int
        Number of bins: the axes' width in pixels.

    Returns
    -------
    t_out, y_out : (M,) arrays
        Two samples per bin, then the last, partial bin whole; ``t``, ``y`` if a bin has < 2.
    """
    t, y, n = np.asarray(t), np.asarray(y), len(t)
    per = -(-n // max(int(columns), 1))
    if per < 2:
        return t, y
    bins = n // per
    lo, hi = (f(y[: bins * per].reshape(bins, per), axis=1) for f in (np.argmin, np.argmax))
    idx = (np.column_stack([np.minimum(lo, hi), np.maximum(lo, hi)]) + per * np.arange(bins)[:, None]).ravel()
    idx = np.r_[idx, bins * per:n]
    return t[idx], y[idx]


def _first_visits(p, lo, size, grid=160):
    """Polyline ``p`` (n, 3) kept only where it first enters each cell of a ``grid``³ over the view.

    ``lo`` is the view's lower corner, ``size`` its edge (m); the rest become breaks (NaN).
    A long run goes round its path many times, and drawing time grows with a line's length.
    """
    n, ok = len(p), np.isfinite(p[:, 0] + p[:, 1] + p[:, 2])  # 3x faster than .all(axis=1)
    q = [np.clip(((np.where(ok, p[:, k], lo[k]) - lo[k]) * (grid / size)).astype(np.int32), 0, grid - 1)
         for k in range(3)]
    cell = (q[0] * grid + q[1]) * grid + q[2]
    first = np.full(grid**3, n, np.int32)
    np.minimum.at(first, cell, np.arange(n, dtype=np.int32))
    keep = (first[cell] == np.arange(n)) & ok
    keep[:-1] |= keep[1:]  # and the point each new segment starts from
    keep[[0, -1]] = ok[[0, -1]]
    gap = ~keep & np.r_[True, keep[:-1]]  # one NaN per run of dropped points
    out = p[keep | gap]
    out[gap[keep | gap]] = np.nan
    return out


def _log_scale(ax):
    """Log y scale with plain-text labels (no mathtext), ticks at 1-2-5 or at decades, no minor ticks."""
    ax.set_yscale("log")
    lo, hi = sorted(ax.get_ylim())  # autoscaled on the log scale
    plain = 1e-2 <= lo and hi < 1e4

    def text(v, _pos):  # "10⁻³", "2×10⁻⁴", or "20" on a plain axis
        if plain:
            return f"{v:g}"
        k = math.floor(math.log10(v) + 1e-9)
        m = round(v / 10.0**k, 6)
        return ("" if m == 1 else f"{m:g}×") + "10" + str(k).translate(_SUPERSCRIPT)

    ax.yaxis.set_major_locator(ticker.LogLocator(base=10, subs=(1.0,) if hi > 300 * lo else (1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(ticker.FuncFormatter(text))
    ax.yaxis.set_minor_locator(ticker.NullLocator())  # a decade's eight minor ticks cost ~5 ms


def save(fig, path):
    """Render ``fig`` and write it to ``path`` as an RGB PNG, atomically.

    Encoded here (rows filtered "Up", zlib level 2): half the time of Pillow's, and no larger.
    """
    fig.canvas.draw()
    rgb = np.asarray(fig.canvas.buffer_rgba())[..., :3]
    h, w, _ = rgb.shape
    rows = np.vstack([np.zeros((1, 3 * w), np.uint8), rgb.reshape(h, 3 * w)])
    data = np.column_stack([np.full(h, 2, np.uint8), rows[1:] - rows[:-1]])  # "Up": minus the row above, mod 256

    def chunk(kind, body):  # length, type, data, CRC of type and data
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    header = chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))  # 8-bit RGB
    atomic_write(path, b"\x89PNG\r\n\x1a\n" + header + chunk(b"IDAT", zlib.compress(data.tobytes(), 2))
                 + chunk(b"IEND", b""))


def _title(res):
    """``"SMC: model mismatch ×1.3, disturbance ×1"`` from a run's options, and its divergence."""
    opts = getattr(res, "options", None) or {}
    parts = [f"{text} ×{opts[key]:g}" for key, text in (("mismatch", "model mismatch"), ("disturbance", "disturbance"))
             if isinstance(opts.get(key), int | float)]
    if getattr(res, "complete", True) is False:
        at = getattr(res, "diverged_at", None)
        parts.append("diverged" + (f" at t = {at:g} s" if at is not None else ""))
    return label(opts.get("controller", "run")) + (": " + ", ".join(parts) if parts else "")


def _trace(ax, t, y, color, lw, zorder=2, log=False):
    """Draw ``y(t)`` through :func:`envelope` at ``ax``'s pixel width.

    From ``_BAND`` samples per pixel column on, as the outlined band between each column's
    extremes: filling it is 5 times faster than stroking the zigzag through it.
    """
    columns = int(ax.bbox.width)
    te, ye = envelope(t, y, columns)
    if len(t) < _BAND * columns:
        ax.plot(te, ye, lw=lw, color=color, zorder=zorder)
        return
    lo, hi = (g(ye[: len(ye) // 2 * 2].reshape(-1, 2), axis=1) for g in (np.min, np.max))
    ax.fill_between(te[: len(ye) // 2 * 2 : 2], np.where(lo > 0, lo, hi) if log else lo, hi, facecolor=color,
                    edgecolor=color, linewidth=lw, zorder=zorder)


def curves(ax, t, y, names, lw):
    """Draw the columns of ``y`` against ``t`` in colours C0, C1, ... and name them above ``ax``."""
    for i in range(len(names)):
        _trace(ax, t, y[:, i], f"C{i}", lw)
    at, xy, offset = "axes fraction", (1, 1), (0, 3)
    for i in reversed(range(len(names))):  # coloured names, right-aligned above the axes: a third of a legend's cost
        at = ax.annotate("— " + names[i], xy, xycoords=at, xytext=offset, textcoords="offset points", ha="right",
                         va="bottom", color=f"C{i}", fontsize=9.5)
        xy, offset = (0, 0), (-14, 0)  # the next one left of this one


def yaxis(ax, text, unit, log=False):
    """Scale the y axis and label it ``text (unit)``.

    ``log``: log scale if the positive values span a decade or more; else linear, values < 0.01 or
    ≥ 10⁴ in a power of ten of ``unit``.  The label is placed once, 8 px left of the widest tick label.
    """
    if log and ax.dataLim.y1 >= 10 * ax.dataLim.minposy:  # minposy is inf without positive values
        _log_scale(ax)
    else:
        lo, hi = ax.get_ylim()
        m = max(abs(lo), abs(hi))
        k = math.floor(math.log10(m)) if 0 < m < math.inf else 0
        fmt = ticker.ScalarFormatter(useOffset=False)
        if not -2 <= k < 4:
            fmt = ticker.FuncFormatter(lambda v, _pos: f"{v / 10.0**k + 0.0:g}".replace("-", "−"))
            unit = f"10{str(k).translate(_SUPERSCRIPT)} {unit}"
        ax.yaxis.set_major_formatter(fmt)
    ax.set_ylabel(f"{text} ({unit})")
    lo, hi = sorted(ax.get_ylim())
    locs = [v for v in ax.yaxis.get_major_locator()() if lo <= v <= hi]
    prop = FontProperties(size=mpl.rcParams["ytick.labelsize"])
    measure = ax.figure.canvas.get_renderer().get_text_width_height_descent
    width = max((measure(s, prop, ismath=False)[0] for s in ax.yaxis.get_major_formatter().format_ticks(locs)),
                default=0)
    pad = width + (mpl.rcParams["ytick.major.size"] + mpl.rcParams["ytick.major.pad"]) * ax.figure.dpi / 72 + 8
    ax.yaxis.set_label_coords(-pad / ax.bbox.width, 0.5)


def stack(bottom, above):
    """Axes ``above`` share ``bottom``'s x: draw only their vertical grid, not their x axes (ticks are costly)."""
    lo, hi = bottom.get_xlim()
    locs = [v for v in bottom.xaxis.get_major_locator().tick_values(lo, hi) if lo <= v <= hi]
    for ax in above:
        ax.xaxis.set_visible(False)
        ax.vlines(locs, 0, 1, transform=ax.get_xaxis_transform(), colors=mpl.rcParams["grid.color"],
                  linewidths=mpl.rcParams["grid.linewidth"], alpha=0.3, zorder=0.5)


def _path_panel(ax, res):
    """(a): desired (dashed, on top) and actual platform path, equal scales, z pointing down."""
    x, x_d = np.asarray(res.x, float), np.asarray(res.x_d, float)
    fin = [p if np.isfinite(p.sum()) else p[np.isfinite(p).all(axis=1)] for p in (x, x_d)]  # rare: drop NaN, inf
    fin = [p for p in fin if len(p)] or [np.zeros((1, 3))]
    lo = np.array([min(p[:, k].min() for p in fin) for k in range(3)])  # by column: 3x faster than axis=0
    hi = np.array([max(p[:, k].max() for p in fin) for k in range(3)])
    centre, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2 * 1.05, 5e-4)
    if len(x) > _LONG:
        x, x_d = (_first_visits(p, centre - half, 2 * half) for p in (x, x_d))
    ax.computed_zorder = False
    ax.plot(*x.T, color="C3", lw=1.8, label="actual", zorder=2)
    ax.plot(*x_d.T, color="k", ls=(0, (4, 3)), lw=1.0, label="desired", zorder=3)
    ax.set(xlim=(centre[0] - half, centre[0] + half), ylim=(centre[1] - half, centre[1] + half),
           zlim=(centre[2] + half, centre[2] - half), xlabel="x (m)", ylabel="y (m)", zlabel="z (m, down)")
    ax.set_box_aspect((1, 1, 1), zoom=0.94)
    ax.locator_params(nbins=3)  # every tick is an artist costing ~1 ms: few of them, here and below
    ax.tick_params(labelsize=8, pad=0)
    # title and legend at the top of the column: the axes itself shrinks to its box's square
    cell, fig = ax.get_position(original=True), ax.figure
    ax.legend(loc="upper left", bbox_to_anchor=(cell.x0, cell.y1), bbox_transform=fig.transFigure, **LEGEND)
    fig.text(cell.x0, cell.y1, "(a) platform path", fontsize=mpl.rcParams["axes.titlesize"], va="baseline",
             transform=offset_copy(fig.transFigure, fig, y=mpl.rcParams["axes.titlepad"], units="points"))


def plot_run(res, path, title=None):
    """Write a run's figure: the paper's Figs. 3-5 side by side.

    (a) the desired and actual platform paths in 3-D (m, equal scales, z pointing
    down); (b) the joint errors θᵢ − θ_dᵢ (rad) and platform errors (m); (c) the
    control torques uᵢ (N m); against time t (s).

    Parameters
    ----------
    res : SimulationResult or alike
        See the module's docstring.
    path : path-like
        PNG file to write (1430 × 935 pixels), atomically.
    title : str, optional
        Figure title; default: the controller and the run's mismatch and disturbance.

    Returns
    -------
    matplotlib.figure.Figure
        The figure written, for inspection.
    """
    fig = FigureCanvasAgg(Figure(figsize=(13, 8.5), dpi=DPI)).figure
    gs = fig.add_gridspec(3, 2, width_ratios=[1.0, 1.2], left=0.01, right=0.985, bottom=0.065, top=0.895,
                          wspace=0.16, hspace=0.3)
    _path_panel(fig.add_subplot(gs[:, 0], projection="3d"), res)
    ax1 = fig.add_subplot(gs[0, 1])
    ax2, ax3 = (fig.add_subplot(gs[i, 1], sharex=ax1) for i in (1, 2))
    t = np.asarray(res.t, float)
    curves(ax1, t, np.asarray(res.theta) - np.asarray(res.theta_d), [f"θ{s} − θ_d{s}" for s in _SUB], 0.9)
    curves(ax2, t, np.asarray(res.x) - np.asarray(res.x_d), [f"{c} − {c}_d" for c in "xyz"], 0.9)
    curves(ax3, t, np.asarray(res.u), [f"u{s}" for s in _SUB], 0.7)
    ax1.locator_params(axis="x", nbins=5)
    for ax, text, unit in ((ax1, "joint error", "rad"), (ax2, "platform error", "m"), (ax3, "torque", "N m")):
        ax.margins(x=0.0)
        ax.locator_params(axis="y", nbins=5)
        yaxis(ax, text, unit)
        ax.grid(alpha=0.3)
    stack(ax3, (ax1, ax2))
    ax1.set_title("(b) tracking errors", loc="left", y=1.0)  # an explicit y skips a layout pass
    ax3.set_title("(c) control torques", loc="left", y=1.0)
    ax3.set_xlabel("t (s)")
    fig.suptitle(title or _title(res), fontsize=13, y=0.975)
    save(fig, path)
    return fig


def plot_comparison(results, path):
    """Write the comparison figure of several runs, overlaid, one colour per controller.

    Panels: the joint-error norm |θ − θ_d| (rad) and platform-error norm |x − x_d| (m)
    on log axes from the second sample on (every run starts on the trajectory, error
    0), and the torque u₁ (N m), against time t (s).

    Parameters
    ----------
    results : dict of str to SimulationResult or alike
        Runs by controller name, in drawing order.
    path : path-like
        PNG file to write (1100 × 990 pixels), atomically.

    Returns
    -------
    matplotlib.figure.Figure
        The figure written, for inspection.
    """
    fig = FigureCanvasAgg(Figure(figsize=(10, 9), dpi=DPI)).figure
    axes = fig.subplots(3, 1, sharex=True, gridspec_kw={"left": 0.1, "right": 0.975, "bottom": 0.06, "top": 0.9,
                                                         "hspace": 0.12})
    for k, res in enumerate(results.values()):
        t = np.asarray(res.t, float)
        for ax, a, b in ((axes[0], res.theta, res.theta_d), (axes[1], res.x, res.x_d)):
            d = np.asarray(a, float)[1:] - np.asarray(b, float)[1:]
            _trace(ax, t[1:], np.sqrt(np.einsum("ij,ij->i", d, d)), f"C{k}", 0.9, log=True)
        # the first controller's torque on top: a chattering one would hide a smooth one
        _trace(axes[2], t, np.asarray(res.u, float)[:, 0], f"C{k}", 0.6, zorder=2 + len(results) - k)
    axes[0].locator_params(axis="x", nbins=5)
    for ax, text, unit in zip(axes, ("|θ − θ_d|", "|x − x_d|", "torque u₁"), ("rad", "m", "N m")):
        ax.margins(x=0.0)
        ax.grid(alpha=0.3)
        yaxis(ax, text, unit, log=ax is not axes[2])
    stack(axes[2], axes[:2])
    axes[2].set_xlabel("t (s)")
    handles = [Line2D([], [], lw=1.5, color=f"C{k}", label=label(name)) for k, name in enumerate(results)]
    fig.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.54, 0.945), ncol=max(len(handles), 1),
               **{**LEGEND, "fontsize": 10})
    fig.suptitle("Controller comparison", fontsize=13, y=0.985)
    save(fig, path)
    return fig
