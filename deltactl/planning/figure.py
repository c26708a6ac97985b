"""The figure of a plan (``figure.png``), in the style of :mod:`deltactl.visual.figures` (Agg canvas, no pyplot).

(a) the path in 3-D (z down) with the faster baseline's for comparison; (b) the path in the
vertical plane through pick and place, height above the pick against distance along the
way, with the keep-out zone the lift clearance forbids; (c) the joint torques against their
limit; (d) the joint rates (against their limit, if any); (c) and (d) against time.
"""

import math

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from deltactl.planning.path import XY_TOLERANCE
from deltactl.visual.figures import DPI, LEGEND, curves, save, stack, yaxis

__all__ = ["plot_plan"]

_SUB = "₁₂₃"


def _plane(task, x):
    """Distance along pick -> place (mm) and height above the pick (mm) of points ``x`` (N, 3)."""
    d = task.place[:2] - task.pick[:2]
    d = d / np.linalg.norm(d)
    return 1e3 * ((x[:, 0] - task.pick[0]) * d[0] + (x[:, 1] - task.pick[1]) * d[1]), 1e3 * (task.pick[2] - x[:, 2])


def _path_3d(ax, x, xb, labels):
    for p, style, lab in ((xb, dict(color="k", ls=(0, (4, 3)), lw=1.0), labels[1]),
                          (x, dict(color="C3", lw=1.8), labels[0])):
        ax.plot(*p.T, label=lab, **style)
    ax.scatter(*x[[0, len(x) // 2]].T, color="k", s=18, depthshade=False)
    lo, hi = np.minimum(x.min(0), xb.min(0)), np.maximum(x.max(0), xb.max(0))
    c, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2 * 1.05, 5e-3)
    ax.set(xlim=(c[0] - half, c[0] + half), ylim=(c[1] - half, c[1] + half), zlim=(c[2] + half, c[2] - half),
           xlabel="x (m)", ylabel="y (m)", zlabel="z (m, down)")
    ax.set_box_aspect((1, 1, 1), zoom=0.9)
    ax.locator_params(nbins=3)
    ax.tick_params(labelsize=8, pad=0)
    ax.set_title("(a) platform path", loc="left")
    ax.legend(loc="upper left", **LEGEND)


def _path_plane(ax, task, x, xb, z_lift, labels):
    across = 1e3 * float(np.linalg.norm(task.place[:2] - task.pick[:2]))
    lift = 1e3 * (task.pick[2] - z_lift)
    tol = 1e3 * XY_TOLERANCE
    a, h = _plane(task, x)
    ab, hb = _plane(task, xb)
    top = max(float(np.max(h)), float(np.max(hb)), lift) * 1.3
    low = min(0.0, float(np.min(h)), 1e3 * (task.pick[2] - task.place[2]))
    ax.add_patch(Rectangle((tol, low - 0.05 * top), across - 2 * tol, lift - low + 0.05 * top, facecolor="0.85",
                           edgecolor="none", label="keep-out zone"))
    ax.axhline(lift, color="0.5", lw=0.8, ls=":")
    ax.plot(ab, hb, color="k", ls=(0, (4, 3)), lw=1.0, label=labels[1])
    ax.plot(a, h, color="C3", lw=1.8, label=labels[0])
    ax.set_xlim(-0.08 * across, 1.08 * across)
    ax.set_ylim(low - 0.05 * top, top)
    ax.set_xlabel("along pick → place (mm)")
    ax.set_ylabel("height above the pick (mm)")
    ax.set_title(f"(b) vertical plane: lift {lift:g} mm", loc="left")
    ax.legend(loc="upper center", ncol=3, **LEGEND)
    ax.grid(alpha=0.3)


def plot_plan(plan, samples, baseline_x, path):
    """Write ``plan``'s figure to ``path`` (PNG, 1430 x 935 px, atomically); return the figure.

    Parameters
    ----------
    plan : CyclePlan
    samples : tuple
        ``(t, x, theta, dtheta, ddtheta, u)`` of the written samples (s, m, rad, rad/s, rad/s^2, N m).
    baseline_x : (M, 3)
        The faster baseline's path (m), for comparison.
    path : path-like
    """
    t, x, _, dth, _, u = samples
    task, lim = plan.task, plan.task.limits
    fig = FigureCanvasAgg(Figure(figsize=(13, 8.5), dpi=DPI)).figure
    gs = fig.add_gridspec(2, 2, width_ratios=[1.0, 1.25], left=0.05, right=0.985, bottom=0.07, top=0.9,
                          wspace=0.2, hspace=0.3)
    labels = (f"{plan.method} (this plan)", f"{plan.best_baseline} baseline")
    _path_3d(fig.add_subplot(gs[0, 0], projection="3d"), x, baseline_x, labels)
    _path_plane(fig.add_subplot(gs[1, 0]), task, x, baseline_x, task.path().z_lift, labels)
    sub = gs[:, 1].subgridspec(2, 1, hspace=0.12)
    ax1 = fig.add_subplot(sub[0])
    ax2 = fig.add_subplot(sub[1], sharex=ax1)
    curves(ax1, t, u, [f"u{s}" for s in _SUB], 0.9)
    curves(ax2, t, dth, [f"θ̇{s}" for s in _SUB], 0.9)
    for ax, value in ((ax1, lim.torque), (ax2, lim.speed)):
        if math.isfinite(value):
            for sign in (1, -1):
                ax.axhline(sign * value, color="k", lw=0.9, ls="--")
    ax1.locator_params(axis="x", nbins=6)
    for ax, text, unit in ((ax1, "joint torque", "N m"), (ax2, "joint rate", "rad/s")):
        ax.margins(x=0.0)
        ax.locator_params(axis="y", nbins=6)
        yaxis(ax, text, unit)
        ax.grid(alpha=0.3)
    stack(ax2, (ax1,))
    ax1.set_title(f"(c) torques, limit ±{lim.torque:g} N m (dashed)", loc="left", y=1.0)
    speed = f"limit ±{lim.speed:g} rad/s (dashed)" if math.isfinite(lim.speed) else "no limit"
    ax2.set_title(f"(d) joint rates, {speed}", loc="left", y=1.0)
    ax2.set_xlabel("t (s)")
    fig.suptitle(f"Pick and place, {task.robot} robot, {task.payload:g} kg: {plan.method}, cycle "
                 f"{plan.cycle_time_s * 1e3:.0f} ms ({plan.picks_per_minute:.0f} picks/min; "
                 f"{plan.best_baseline} {plan.baselines[plan.best_baseline].duration * 1e3:.0f} ms)",
                 fontsize=13, y=0.975)
    save(fig, path)
    return fig
