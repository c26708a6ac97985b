"""Files of the visual tools: runs read from results folders, frames written as GIF, MP4 or PNG.

- :func:`read_run`, :func:`find_runs`: the runs of a ``deltactl simulate`` folder (one),
  a ``deltactl compare`` folder (one per controller) or a ``deltactl plan`` folder (the
  planned motion, drawn as a run that follows its plan exactly), validated; every problem
  is an :class:`~deltactl.errors.InvalidInput` naming the file.
- :func:`read_json`: a JSON file, or an ``InvalidInput`` saying why not.
- :func:`write_frames`: frames to a GIF (Pillow), an MP4 (H.264 through the ffmpeg
  binary in the ``imageio-ffmpeg`` wheel) or one PNG, under a temporary name and
  renamed into place, so the output is whole or absent.
"""

import dataclasses
import json
import os
import tempfile
from pathlib import Path

import numpy as np

from .contract import PARAM_NAMES, RUN_CSV_COLUMNS
from .controllers import LABELS
from .errors import InvalidInput
from .fileio import file_mode
from .jsonio import limit
from .params import Params

__all__ = ["Run", "read_json", "read_run", "read_plan", "find_runs", "write_frames", "LABELS", "GIF_MAX_FPS"]

#: Panel titles of the controllers (as in the figures).
#: GIF delays are hundredths of a second, and browsers slow delays below 2/100 s.
GIF_MAX_FPS = 50
#: The columns of a plan's trajectory.csv the visual tools read.
PLAN_COLUMNS = ("t", "theta1", "theta2", "theta3", "x", "y", "z", "u1", "u2", "u3")


@dataclasses.dataclass
class Run:
    """One run read from a results folder.

    Attributes
    ----------
    label : str
        Panel title (the controller's label).
    t : ndarray, shape (N,)
        Sample times (s), increasing.
    theta : ndarray, shape (N, 3)
        Joint angles (rad).
    x_d : ndarray, shape (N, 3)
        Desired platform point (m).
    u : ndarray, shape (N, 3)
        Joint torques (N m).
    params : Params
        The robot the run simulated.
    """

    label: str
    t: np.ndarray
    theta: np.ndarray
    x_d: np.ndarray
    u: np.ndarray
    params: Params


def read_json(path):
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise InvalidInput(f"{path} is missing: animate takes a folder written by `deltactl simulate` "
                           "or `deltactl compare`") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InvalidInput(f"{path} cannot be read as JSON ({exc}); rerun the simulation") from None


def _params(record, path):
    given = (record.get("options") or {}).get("params") if isinstance(record, dict) else None
    if not isinstance(given, dict):
        raise InvalidInput(f"{path} has no options.params (the robot's parameters); rerun the simulation")
    try:
        kept = {k: v for k, v in given.items() if k in PARAM_NAMES}
        if "torque_limit" in kept:  # written as null for no limit (docs/conventions.md, "Files")
            kept["torque_limit"] = limit(kept["torque_limit"])
        return Params(**kept)
    except (InvalidInput, TypeError) as exc:
        raise InvalidInput(f"{path}: options.params is not a valid robot: {exc}") from None


def _read_csv(path, columns=RUN_CSV_COLUMNS, kind="run"):
    path = Path(path)
    try:
        with open(path, encoding="utf-8") as f:
            header = f.readline().strip().split(",")
            data = np.loadtxt(f, delimiter=",", ndmin=2)
    except FileNotFoundError:
        raise InvalidInput(f"{path} is missing: animate takes a folder written by `deltactl simulate` "
                           "or `deltactl compare`") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InvalidInput(f"{path} is not a numeric CSV ({str(exc).splitlines()[0]}); rerun the simulation") \
            from None
    missing = [c for c in columns if c not in header]
    if missing:
        raise InvalidInput(f"{path} lacks the column {missing[0]} (a {kind}'s trajectory.csv has "
                           f"{','.join(columns)})")
    if data.shape[0] < 1 or data.shape[1] != len(header):
        raise InvalidInput(f"{path} has no samples or rows of the wrong length; rerun the simulation")
    if not np.all(np.isfinite(data)):
        raise InvalidInput(f"{path} holds non-finite values; rerun the simulation")
    cols = {c: data[:, header.index(c)] for c in columns}
    if np.any(np.diff(cols["t"]) <= 0):
        raise InvalidInput(f"{path}: the times t are not increasing")
    return cols


def read_run(folder, label=None):
    """Read the run in ``folder`` (``metrics.json`` and ``trajectory.csv``).

    Raises
    ------
    InvalidInput
        If a file is missing or corrupt, or the robot's parameters are absent.
    """
    folder = Path(folder)
    record = read_json(folder / "metrics.json")
    params = _params(record, folder / "metrics.json")
    c = _read_csv(folder / "trajectory.csv")
    name = (record.get("options") or {}).get("controller")
    stack = lambda *n: np.column_stack([c[k] for k in n])  # noqa: E731
    return Run(label=label or LABELS.get(name, name or folder.name), t=c["t"],
               theta=stack("theta1", "theta2", "theta3"), x_d=stack("x_d", "y_d", "z_d"),
               u=stack("u1", "u2", "u3"), params=params)


def read_plan(folder):
    """The planned motion in a ``plan`` folder (``plan.json`` and ``trajectory.csv``) as a :class:`Run`.

    The path drawn as desired is the plan's platform path; the robot is drawn from its joint angles.
    """
    folder = Path(folder)
    record = read_json(folder / "plan.json")
    if not isinstance(record, dict):
        raise InvalidInput(f"{folder / 'plan.json'} is not a plan's record; rerun `deltactl plan`")
    params = _params({"options": {"params": record.get("params")}}, folder / "plan.json")
    c = _read_csv(folder / "trajectory.csv", PLAN_COLUMNS, "plan")
    stack = lambda *n: np.column_stack([c[k] for k in n])  # noqa: E731
    return Run(label=f"plan: {record.get('method', 'cycle')}", t=c["t"], theta=stack("theta1", "theta2", "theta3"),
               x_d=stack("x", "y", "z"), u=stack("u1", "u2", "u3"), params=params)


def find_runs(folder):
    """The runs of a ``simulate`` folder (one), a ``compare`` folder (one per controller, in order) or a
    ``plan`` folder (one)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InvalidInput(f"{folder} is not a folder: give a results folder of `deltactl simulate`, "
                           "`deltactl compare` or `deltactl plan`")
    if (folder / "plan.json").exists():
        return [read_plan(folder)]
    if (folder / "metrics.json").exists() or (folder / "trajectory.csv").exists():
        return [read_run(folder)]
    if (folder / "comparison.json").exists():
        table = read_json(folder / "comparison.json")
        if not isinstance(table, dict) or not table:
            raise InvalidInput(f"{folder / 'comparison.json'} names no controllers; rerun `deltactl compare`")
        return [read_run(folder / name, LABELS.get(name, name)) for name in table]
    raise InvalidInput(f"{folder} is not a results folder of `deltactl simulate` or `deltactl compare` "
                       "(it has no metrics.json or comparison.json)")



def write_frames(frames, out, fps):
    """Write ``frames``, (H, W, 3) RGB or (H, W, 4) opaque RGBA uint8 arrays, to ``out`` atomically.

    ``out`` ends in .gif, .mp4 or .png (the first frame only); ``fps`` is in frames per second.
    """
    ext = out.suffix.lower()
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=f".partial{ext}", dir=out.parent)
    os.close(fd)
    try:
        if ext == ".mp4":
            _write_mp4(frames, tmp, fps)
        else:
            _write_pillow(frames, tmp, fps, ext)
        os.chmod(tmp, file_mode())
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _write_pillow(frames, path, fps, ext):
    """PNG of the first frame, or a GIF: one shared palette, unchanged pixels transparent (small, fast)."""
    from PIL import Image

    rgb = [Image.fromarray(np.ascontiguousarray(f)).convert("RGB") for f in frames]
    if ext == ".png":
        rgb[0].save(path, format="PNG", optimize=True)
        return
    # One palette for all frames (255 colours leave an index free for transparency), from three frames.
    probe = np.concatenate([np.asarray(rgb[i]) for i in sorted({0, len(rgb) // 2, len(rgb) - 1})])
    palette = Image.fromarray(probe).quantize(255, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    images = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in rgb]
    ticks = np.round(np.arange(len(frames) + 1) * 100 / fps)  # hundredths of a second, no drift
    delays = [int(10 * d) for d in np.maximum(np.diff(ticks), 2)]
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=delays, loop=0,
                   optimize=True)


def _write_mp4(frames, path, fps):
    import imageio_ffmpeg

    h, w = frames[0].shape[:2]
    fmt = "rgba" if frames[0].shape[2] == 4 else "rgb24"
    writer = imageio_ffmpeg.write_frames(path, (w, h), fps=fps, codec="libx264", pix_fmt_in=fmt,
                                         pix_fmt_out="yuv420p", quality=None, macro_block_size=16,
                                         ffmpeg_log_level="error", output_params=["-crf", "20", "-f", "mp4"])
    writer.send(None)
    try:
        for f in frames:
            writer.send(np.ascontiguousarray(f))
    finally:
        writer.close()
