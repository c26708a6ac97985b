"""Animations of a results folder: the robot in 3-D, its paths and its joint torques, frame by frame.

``animate(DIR)`` reads a folder written by ``deltactl simulate`` (one robot) or
``deltactl compare`` (the controllers' runs side by side in one frame, each panel
titled with the controller's label) and writes a GIF (Pillow) or an MP4
(H.264 through the ffmpeg binary that ships in the ``imageio-ffmpeg`` wheel).

What a frame shows is computed from the compiled model, not from the positions
written in ``trajectory.csv``: the joint angles θ of the file go through
``Delta(params).full_coordinates(θ)`` (``params`` from ``metrics.json["options"]
["params"]``), which gives the platform point x and the rod directions ψ;

- the base triangle through the shoulders ``B_i = R e_r``;
- the upper arms ``B_i -> E_i``, ``E_i = B_i + L1 (cos θ_i e_r + sin θ_i ẑ)``;
- each distal parallelogram as its two rods, from ``E_i ± (w/2) e_t`` along the
  model's rod direction ``u(ψ_i)`` for L2, with ``w = ROD_SPACING · L1`` (0.1 L1:
  wide enough to read as a pair, narrow enough not to hide the platform);
- the platform triangle through ``x + r e_r`` (the model's x); if the model's ψ
  and x disagreed, the rods would miss the platform's corners;
- the desired path (dashed, ``x_d`` of the file) and the path travelled so far (the
  model's x up to the frame's time);
- the three joint torques as bars beside the 3-D view, on the fixed range
  ``±max|u|`` of the run, coloured like their legs; and the time stamp.

Frames are taken at ``fps`` over the run's duration divided by ``speed``: frame k
shows the sample nearest to simulated time ``k·speed/fps``, so a run of duration
T gives ``floor(T·fps/speed) + 1`` frames.  One matplotlib ``Figure`` (Agg canvas,
no pyplot) is built once and its static part (axes, panes, base, desired path)
drawn once; each frame restores that background, updates the moving artists' data
and redraws only them (about 7 ms per panel here).
"""

import dataclasses
import math
import os
import time
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d import proj3d
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

from deltactl.errors import InvalidInput
from deltactl.model.delta import Delta
from deltactl.visual.frames import GIF_MAX_FPS, write_frames
from deltactl.visual.runs import LABELS, Run, find_runs, read_run

__all__ = ["Run", "read_run", "find_runs", "frame_times", "robot_geometry", "Renderer", "animate",
           "AnimationInfo", "ROD_SPACING", "COLOURS", "LABELS", "FORMATS"]

#: Distance between the two rods of a parallelogram, as a fraction of L1 (drawing only).
ROD_SPACING = 0.1
#: Colours: legs A, B, C (arms, rods and their torque bar), platform, paths, base.
COLOURS = {"legs": ("#1f77b4", "#ff7f0e", "#2ca02c"), "platform": "#d62728", "travelled": "#9467bd",
           "desired": "#000000", "base": "#505050"}
FORMATS = (".gif", ".mp4", ".png")
_DPI = 80
_PANEL_PX = (640, 560)  # width, height of one panel (3-D view + torque bars), multiples of 16
_TRAIL_POINTS = 400  # the travelled path drawn through at most this many samples (and the current one)
_BLOCK = 10_000  # samples whose geometry is computed at once (for the axis limits)
#: Most frames of one animation (a 300 s run at 30 frames/s has 9,001).
MAX_FRAMES = 100_000


def frame_times(duration, fps, speed):
    """Simulated times (s) of the frames: ``k·speed/fps`` for ``k = 0 .. floor(duration·fps/speed)``."""
    n = int(math.floor(duration * fps / speed + 1e-9)) + 1
    return np.arange(n) * (speed / fps)


def robot_geometry(robot, theta, first=0):
    """Points to draw for joint angles ``theta`` (N, 3) rad, from the compiled model (all in m).

    ``first`` is the index of ``theta``'s first row in the run (for the message of a bad sample).

    Returns
    -------
    dict
        ``shoulders`` (3, 3); ``elbows`` (N, 3, 3); ``rods`` (N, 3, 2, 2, 3): leg, rod
        (-w/2, +w/2 along e_t), end (elbow, platform), xyz; ``platform`` (N, 3, 3): the
        attachments ``x + r e_r``; ``x`` (N, 3): the platform point.

    Raises
    ------
    InvalidInput
        If the loops cannot close at some sample.
    """
    p = robot.params
    theta = np.atleast_2d(np.asarray(theta, float))
    q = np.atleast_2d(robot.full_coordinates(theta))
    bad = ~np.all(np.isfinite(q), axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise InvalidInput(f"sample {first + i}: joint angles {np.round(theta[i], 6).tolist()} rad cannot close the "
                           "loops of this robot (trajectory.csv does not match the robot in metrics.json)")
    alpha = np.arange(3) * 2 * np.pi / 3
    er = np.column_stack([np.cos(alpha), np.sin(alpha), np.zeros(3)])
    et = np.column_stack([-np.sin(alpha), np.cos(alpha), np.zeros(3)])
    z = np.array([0.0, 0.0, 1.0])
    shoulders = p.R * er
    th = theta[:, :, None]  # the elbows straight from the joint angles, by the conventions
    elbows = shoulders + p.L1 * (np.cos(th) * er + np.sin(th) * z)
    psi1, psi2 = q[:, 3:9:2, None], q[:, 4:9:2, None]
    u = np.cos(psi2) * (np.cos(psi1) * er + np.sin(psi1) * z) + np.sin(psi2) * et
    x = q[:, 9:12]
    offsets = np.array([-0.5, 0.5])[None, None, :, None] * (ROD_SPACING * p.L1) * et[None, :, None, :]
    start = elbows[:, :, None, :] + offsets
    rods = np.stack([start, start + p.L2 * u[:, :, None, :]], axis=3)
    return {"shoulders": shoulders, "elbows": elbows, "rods": rods, "platform": x[:, None, :] + p.r * er, "x": x}


def _segments(*pairs):
    """x, y, z arrays of disjoint segments ``(a, b)`` (3-vectors), separated by NaN."""
    pts = []
    for a, b in pairs:
        pts += [a, b, np.full(3, np.nan)]
    return np.array(pts).T


class _Panel:
    """One run's 3-D view and torque bars: artists made once, their data set per frame."""

    def __init__(self, fig, rects, run, geo, limits):
        self.run, self.geo = run, geo  # geo: a _Geometry
        self.ax = ax = fig.add_axes(rects[0], projection="3d", proj_type="ortho", computed_zorder=False)
        ax.set_title(run.label, fontsize=14, fontweight="bold")
        ax.set_xlim(*limits[0])
        ax.set_ylim(*limits[1])
        ax.set_zlim(limits[2][1], limits[2][0])  # z points down: the base is on top
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m, down)")
        ax.set_box_aspect((1, 1, 1), zoom=1.0)
        ax.view_init(elev=22, azim=-55)
        ax.tick_params(labelsize=8, pad=0)
        B = geo.shoulders
        ax.plot(*_segments((B[0], B[1]), (B[1], B[2]), (B[2], B[0])), color=COLOURS["base"], lw=3, label="base")
        ax.plot(*run.x_d.T, ls="--", color=COLOURS["desired"], lw=1.0, label="desired path")
        self.trail, = ax.plot([], [], [], color=COLOURS["travelled"], lw=1.8, label="travelled path")
        legs = COLOURS["legs"]
        self.arms = Line3DCollection([], colors=legs, linewidths=4, capstyle="round")
        self.rods = Line3DCollection([], colors=[c for c in legs for _ in range(2)], linewidths=1.5)
        for c in (self.arms, self.rods):
            ax.add_collection3d(c, autolim=False)
        self.joints, = ax.plot([], [], [], ls="none", marker="o", ms=4, color="#202020")
        self.platform = Poly3DCollection([geo.at(0)["platform"][0]], facecolor=COLOURS["platform"],
                                         edgecolor=COLOURS["platform"], linewidth=1.0, label="platform")
        ax.add_collection3d(self.platform)
        self.bax = bax = fig.add_axes(rects[1])
        umax = float(np.max(np.abs(run.u))) or 1.0
        self.bars = bax.bar([1, 2, 3], [0, 0, 0], color=COLOURS["legs"], width=0.7)
        bax.set_ylim(-1.05 * umax, 1.05 * umax)
        bax.set_xlim(0.4, 3.6)
        bax.set_xticks([1, 2, 3], ["$u_1$", "$u_2$", "$u_3$"])
        for label, colour in zip(bax.get_xticklabels(), COLOURS["legs"]):
            label.set_color(colour)  # torque i drives leg i, drawn in that colour
        bax.axhline(0, color="k", lw=0.8)
        bax.yaxis.tick_right()
        bax.yaxis.set_label_position("right")
        bax.set_ylabel("joint torque (N m)")
        bax.set_title(f"max |u|\n{umax:.3g} N m", fontsize=9)
        bax.tick_params(labelsize=8)

    def update(self, k):
        """Show sample ``k`` of the run."""
        geo, g = self.geo, self.geo.at(k)
        trail = geo.trail_x[:np.searchsorted(geo.trail_k, k)]
        self.trail.set_data_3d(*np.concatenate([trail, g["x"]]).T)
        self.arms.set_segments(np.stack([geo.shoulders, g["elbows"][0]], axis=1))
        self.rods.set_segments(g["rods"][0].reshape(6, 2, 3))
        self.joints.set_data_3d(*np.concatenate([geo.shoulders, g["elbows"][0]]).T)
        self.platform.set_verts([g["platform"][0]])
        for bar, v in zip(self.bars, self.run.u[k]):
            bar.set_height(v)

    @property
    def moving(self):
        """The artists each frame redraws, back to front."""
        return [self.trail, self.arms, self.rods, self.joints, self.platform, *self.bars]


class _Geometry:
    """What one run draws, computed sample by sample as frames need it (not kept for every sample).

    Attributes: ``shoulders`` (3, 3); ``trail_k`` and ``trail_x``, the samples the travelled path
    goes through and their platform points; ``lo``, ``hi`` the corners of the box holding every
    drawn point of every sample (found block by block, which checks that every loop closes).
    """

    def __init__(self, robot, theta):
        self.robot, self.theta = robot, theta
        n = len(theta)
        self.trail_k = np.arange(0, n, max(1, -(-n // _TRAIL_POINTS)))
        self.lo, self.hi = np.full(3, np.inf), np.full(3, -np.inf)
        for a in range(0, n, _BLOCK):
            g = robot_geometry(robot, theta[a:a + _BLOCK], first=a)
            pts = np.concatenate([g["rods"].reshape(-1, 3), g["elbows"].reshape(-1, 3), g["shoulders"]])
            self.lo, self.hi = np.minimum(self.lo, pts.min(axis=0)), np.maximum(self.hi, pts.max(axis=0))
        self.shoulders = g["shoulders"]
        self.trail_x = robot_geometry(robot, theta[self.trail_k])["x"]
        self._last = (None, None)

    def at(self, k):
        """:func:`robot_geometry` of sample ``k`` alone (arrays with one row)."""
        if self._last[0] != k:
            self._last = (k, robot_geometry(self.robot, self.theta[k:k + 1], first=k))
        return self._last[1]


def _limits(runs, geos):
    """Equal-scale cube (m) holding every drawn point of every run: ((x0, x1), (y0, y1), (z0, z1))."""
    lo = np.min([np.minimum(g.lo, r.x_d.min(axis=0)) for r, g in zip(runs, geos)], axis=0)
    hi = np.max([np.maximum(g.hi, r.x_d.max(axis=0)) for r, g in zip(runs, geos)], axis=0)
    half = 0.52 * float(np.max(hi - lo))
    return tuple((c - half, c + half) for c in (lo + hi) / 2)


class Renderer:
    """Frames of one or more runs side by side, drawn into one reused matplotlib figure.

    Parameters
    ----------
    runs : list of Run
        One panel per run, left to right; every panel has the same axis limits.
    speed : float
        Playback speed (simulated seconds per second), shown in the time stamp.

    Attributes
    ----------
    size : (int, int)
        Frame width and height (pixels), multiples of 16.
    duration : float
        Longest run's last sample time (s).
    """

    def __init__(self, runs, speed=1.0):
        self.runs, self.speed = list(runs), float(speed)
        w, h = _PANEL_PX
        self.size = (w * len(self.runs), h)
        self.fig = Figure(figsize=(self.size[0] / _DPI, h / _DPI), dpi=_DPI)
        self.canvas = FigureCanvasAgg(self.fig)
        robots = {}
        geos = [_Geometry(robots.setdefault(r.params, Delta(r.params)), r.theta) for r in self.runs]
        limits = _limits(self.runs, geos)
        n = len(self.runs)
        self.panels = [_Panel(self.fig, ([i / n, 0.0, 0.75 / n, 0.88],
                                         [(i + 0.83) / n, 0.08, 0.09 / n, 0.72]), run, geo, limits)
                       for i, (run, geo) in enumerate(zip(self.runs, geos))]
        self.fig.legend(handles=self.panels[0].ax.get_legend_handles_labels()[0], loc="upper right", ncol=4,
                        fontsize=9, frameon=False, bbox_to_anchor=(0.99, 0.995))
        self.stamp = self.fig.text(0.01, 0.965, "", fontsize=13, family="monospace", va="center")
        self.duration = max(float(r.t[-1]) for r in self.runs)
        self._moving = [a for panel in self.panels for a in panel.moving] + [self.stamp]
        for a in self._moving:
            a.set_animated(True)
        self._background = None

    def draw(self, t):
        """The frame at simulated time ``t`` (s): an (H, W, 4) uint8 RGBA array (a new copy, opaque)."""
        for panel in self.panels:
            ts = panel.run.t
            k = int(np.clip(np.searchsorted(ts, t), 1, len(ts) - 1)) if len(ts) > 1 else 0
            if len(ts) > 1 and abs(ts[k - 1] - t) <= abs(ts[k] - t):
                k -= 1
            panel.update(k)
        speed = "" if self.speed == 1 else f"   (played at {self.speed:g}x)"
        self.stamp.set_text(f"t = {t:6.3f} s{speed}")
        if self._background is None:  # everything that does not move, drawn once
            self.canvas.draw()
            self._background = self.canvas.copy_from_bbox(self.fig.bbox)
        self.canvas.restore_region(self._background)
        renderer = self.canvas.get_renderer()
        for a in self._moving:
            if isinstance(a, (Poly3DCollection, Line3DCollection)):
                a.do_3d_projection()
            a.draw(renderer)
        return np.array(self.canvas.buffer_rgba())

    def project(self, panel, points):
        """Pixel positions (column, row from the top) of 3-D ``points`` (n, 3) m in the last drawn frame."""
        ax = self.panels[panel].ax
        pts = np.atleast_2d(points)
        xs, ys, _ = proj3d.proj_transform(pts[:, 0], pts[:, 1], pts[:, 2], ax.get_proj())
        disp = ax.transData.transform(np.column_stack([xs, ys]))
        return np.column_stack([disp[:, 0], self.size[1] - disp[:, 1]])


@dataclasses.dataclass
class AnimationInfo:
    """What :func:`animate` wrote: ``path``, ``frames``, frame ``size`` (px), ``draw_s`` and ``encode_s`` (s)."""

    path: Path
    frames: int
    size: tuple
    draw_s: float
    encode_s: float


def _check_options(out, fps, speed, frame):
    ext = out.suffix.lower()
    if ext not in FORMATS:
        raise InvalidInput(f"--out {out}: unknown extension {out.suffix or '(none)'}; use .gif or .mp4 "
                           "(or .png with --frame)")
    if (ext == ".png") != (frame is not None):
        raise InvalidInput(f"--out {out}: a single frame (--frame S) is written as .png, an animation as "
                           ".gif or .mp4")
    for name, v in (("--fps", fps), ("--speed", speed)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise InvalidInput(f"{name} {v}: give a positive number")
    if ext == ".gif" and fps > GIF_MAX_FPS:
        raise InvalidInput(f"--fps {fps:g}: a GIF plays at most {GIF_MAX_FPS} frames per second "
                           "(its delays are hundredths of a second); use a lower --fps or .mp4")
    if not out.parent.is_dir() or not os.access(out.parent, os.W_OK | os.X_OK):
        raise InvalidInput(f"--out {out}: {out.parent} is not a writable folder")


def animate(folder, out=None, fps=30.0, speed=1.0, frame=None, progress=None):
    """Animate the results folder ``folder``; write ``out`` (default ``folder/animation.gif``) atomically.

    Parameters
    ----------
    folder : path-like
        A folder of ``deltactl simulate`` or ``deltactl compare``.
    out : path-like, optional
        ``.gif`` (Pillow) or ``.mp4`` (H.264, imageio-ffmpeg); ``.png`` for one ``frame``.
    fps : float
        Frames per second of the animation (1/s, > 0; at most 50 for a GIF).
    speed : float
        Simulated seconds per second of playback (> 0; 1 is real time).
    frame : float, optional
        Write only the frame at this simulated time (s) as a PNG.
    progress : deltactl.progress.Progress, optional
        Where to show the frames drawn and the encoding (default nowhere).

    Returns
    -------
    AnimationInfo

    Raises
    ------
    InvalidInput
        For a folder that is not a results folder, a missing or corrupt file, an
        unknown extension, or a non-positive ``fps`` or ``speed``.
    """
    folder = Path(folder)
    out = Path(out) if out is not None else folder / "animation.gif"
    _check_options(out, fps, speed, frame)
    runs = find_runs(folder)
    duration = max(float(r.t[-1]) for r in runs)
    if frame is not None:
        if not (math.isfinite(frame) and 0 <= frame <= duration):
            raise InvalidInput(f"--frame {frame}: give a time between 0 and {duration:g} s")
        times = np.array([float(frame)])
    else:
        count = duration * fps / speed + 1
        if not count <= MAX_FRAMES:
            raise InvalidInput(f"--fps {fps:g} at --speed {speed:g} gives {count:.3g} frames for the {duration:g} s "
                               f"run, more than {MAX_FRAMES}: raise --speed or lower --fps")
        times = frame_times(duration, fps, speed)
    from deltactl.progress import QUIET

    progress = progress or QUIET
    renderer = Renderer(runs, speed=speed)
    probe = [renderer.draw(t) for t in times[sorted({0, len(times) // 2, len(times) - 1})]]  # a GIF's palette
    drawn = [0.0]

    def frames():  # drawn one at a time as the encoder takes them
        with progress.bar(len(times), f"drawing and encoding {out.name}", unit="frame") as bar:
            for t in times:
                t0 = time.perf_counter()
                f = renderer.draw(t)
                drawn[0] += time.perf_counter() - t0
                bar.update(1)
                yield f

    t0 = time.perf_counter()
    write_frames(frames(), out, fps, probe)
    total = time.perf_counter() - t0
    return AnimationInfo(out, len(times), renderer.size, drawn[0], total - drawn[0])


