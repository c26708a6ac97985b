"""The figure of a Monte-Carlo sweep (``summary.png``), in the style of :mod:`deltactl.visual.figures`."""

import matplotlib as mpl
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from deltactl.visual.figures import DPI, LEGEND, label, save, yaxis

__all__ = ["plot_sweep"]


def _sweep_boxes(ax, table, controllers, key, text, unit, title):
    """Boxplots of ``key`` (``text``, in ``unit``) per controller over the runs that did not diverge."""
    div = np.asarray(table["diverged"], bool)
    sels = [np.asarray(table["controller"]) == c for c in controllers]
    data = [d[np.isfinite(d) & (d > 0)] for d in (np.asarray(table[key], float)[s & ~div] for s in sels)]
    if any(len(d) for d in data):
        bp = ax.boxplot([d if len(d) else [np.nan] for d in data], whis=(5, 95), patch_artist=True,
                        flierprops={"markersize": 2}, medianprops={"color": "k"})
        for k, box in enumerate(bp["boxes"]):
            box.set(facecolor=mpl.colors.to_rgba(f"C{k}", 0.3), edgecolor=f"C{k}")
    yaxis(ax, text, unit, log=True)
    ax.set_xticks(range(1, len(controllers) + 1),
                  [f"{label(c)}\n({int((s & div).sum())} diverged)" for c, s in zip(controllers, sels)])
    ax.set_title(title + ", whiskers 5–95 %", loc="left", y=1.0)
    ax.grid(True, axis="y", alpha=0.3)


def _sweep_scatter(ax, table, controllers, x, xlabel, title):
    """RMS joint error against ``x`` per controller, diverged runs as × at the top; True if any diverged."""
    y = np.asarray(table["rms_joint_error_rad"], float)
    ok = ~np.asarray(table["diverged"], bool) & np.isfinite(y) & (y > 0)
    top = np.max(y[ok]) * 3 if ok.any() else 1.0
    for k, c in enumerate(controllers):
        s = np.asarray(table["controller"]) == c
        ax.scatter(x[s & ok], y[s & ok], s=7, alpha=0.6, color=f"C{k}", linewidths=0)
        if (s & ~ok).any():
            ax.scatter(x[s & ~ok], np.full((s & ~ok).sum(), top), marker="x", s=24, color=f"C{k}")
    yaxis(ax, "RMS joint error", "rad", log=True)
    ax.locator_params(axis="x", nbins=6)
    ax.set_xlabel(xlabel)
    ax.set_title(title, loc="left", y=1.0)
    ax.grid(True, alpha=0.3)
    return bool((~ok).any())


def plot_sweep(table, controllers, path):
    """Write the figure of a Monte-Carlo sweep (2 × 2 panels).

    (a) boxplots of the RMS joint error (rad) and (b) of the peak |torque| (N m) per
    controller, whiskers at the 5th and 95th percentiles, with each controller's count
    of diverged runs; (c) RMS joint error against the mean of the model factors and (d)
    against the disturbance scale, diverged runs marked × at the top.

    Parameters
    ----------
    table : dict of str to array
        Columns as :func:`deltactl.sweep.read_samples` returns them: ``controller``,
        ``factor_<name>`` (one per scaled parameter), ``disturbance_scale``, the metrics
        of :data:`deltactl.contract.METRIC_KEYS`, ``diverged`` (bool), ``sample``.
    controllers : sequence of str
        Controller names, in drawing order.
    path : path-like
        PNG file to write (1320 × 990 pixels), atomically.

    Returns
    -------
    matplotlib.figure.Figure
        The figure written, for inspection.
    """
    controllers = list(controllers)
    fig = FigureCanvasAgg(Figure(figsize=(12, 9), dpi=DPI)).figure
    axes = fig.subplots(2, 2, gridspec_kw={"left": 0.075, "right": 0.985, "bottom": 0.065, "top": 0.885,
                                           "wspace": 0.2, "hspace": 0.36}).ravel()
    _sweep_boxes(axes[0], table, controllers, "rms_joint_error_rad", "RMS joint error", "rad", "(a) RMS joint error")
    _sweep_boxes(axes[1], table, controllers, "max_abs_torque_Nm", "peak |torque|", "N m", "(b) peak |torque|")
    factors = [np.asarray(v, float) for k, v in table.items() if k.startswith("factor_")]
    diverged = _sweep_scatter(axes[2], table, controllers, np.mean(factors, axis=0),
                              f"mean of the {len(factors)} model factors", "(c) RMS joint error vs model error")
    _sweep_scatter(axes[3], table, controllers, np.asarray(table["disturbance_scale"], float),
                   "disturbance scale", "(d) RMS joint error vs disturbance")
    handles = [Line2D([], [], ls="", marker="s", markersize=7, color=f"C{k}", alpha=0.7, label=label(c))
               for k, c in enumerate(controllers)]
    if diverged:
        handles.append(Line2D([], [], ls="", marker="x", markersize=6, color="0.3",
                              label="diverged run, drawn at the top of (c) and (d)"))
    fig.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, 0.945), ncol=max(len(handles), 1),
               **{**LEGEND, "fontsize": 10})
    fig.suptitle(f"Monte-Carlo sweep: {len(np.unique(table['sample']))} samples × {len(controllers)} controllers",
                 fontsize=13, y=0.975)
    save(fig, path)
    return fig
