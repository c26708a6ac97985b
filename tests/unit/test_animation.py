"""``deltactl animate``: frame counts and sizes, GIF/MP4/PNG output, bad input, and that the drawn
platform follows the path (and would not, were the model's legs swapped)."""

import json
import os
import shutil

import numpy as np
import pytest
from PIL import Image

from deltactl import Delta, Params
from deltactl.cli import main
from deltactl.contract import RUN_CSV_COLUMNS, paper_circle
from deltactl.errors import InvalidInput
from deltactl.visual import animation as anim
from tests.conftest import record

PLATFORM_RGB = np.array([int(anim.COLOURS["platform"][i:i + 2], 16) for i in (1, 3, 5)])


def write_circle_run(folder, duration=1.0, rate=200.0, controller="ctc"):
    """A synthetic results folder: the platform exactly on the paper's circle, theta = ik(x_d)."""
    folder.mkdir(parents=True, exist_ok=True)
    t = np.arange(int(round(duration * rate)) + 1) / rate
    x = np.column_stack(paper_circle(t)[0])
    theta = Delta(Params.paper()).ik(x)
    w = 2 * np.pi * t
    u = 3.0 * np.column_stack([np.sin(w), np.cos(w), -np.sin(w)])
    data = np.column_stack([t, theta, theta, x, x, u])
    np.savetxt(folder / "trajectory.csv", data, delimiter=",", fmt="%.17g", header=",".join(RUN_CSV_COLUMNS),
               comments="")
    params = dict(Params.paper().as_dict(), a_field_of_a_later_version=1.0)  # extra keys are ignored
    (folder / "metrics.json").write_text(json.dumps({"complete": True, "options": {
        "controller": controller, "params": params}}))
    return folder


@pytest.fixture(scope="module")
def circle(tmp_path_factory):
    return write_circle_run(tmp_path_factory.mktemp("circle") / "run")


def platform_centroid(frame, top=70):
    """(column, row) centroid of the pixels of the platform's colour below row ``top`` (above it is the
    legend, which has a platform-coloured patch), and their count."""
    d = np.abs(frame[top:, :, :3].astype(int) - PLATFORM_RGB).sum(axis=2)
    rows, cols = np.nonzero(d < 30)
    if not len(rows):
        return np.array([np.nan, np.nan]), 0
    return np.array([cols.mean(), rows.mean() + top]), len(rows)


def path_offsets(renderer, times):
    """Distance (px) of the drawn platform from the desired path's projection at each time."""
    out = []
    for t in times:
        frame = renderer.draw(t)
        centroid, n = platform_centroid(frame)
        assert n > 40, f"platform barely visible at t = {t}: {n} pixels"
        want = renderer.project(0, np.array(paper_circle(t)[0]))[0]
        out.append(float(np.hypot(*(centroid - want))))
    return np.array(out)


def test_the_rods_end_at_the_platform_corners(robot, reachable, rng):
    theta = reachable(robot, rng, 50)
    g = anim.robot_geometry(robot, theta)
    w = anim.ROD_SPACING * robot.params.L1
    alpha = np.arange(3) * 2 * np.pi / 3
    et = np.column_stack([-np.sin(alpha), np.cos(alpha), np.zeros(3)])
    for side, sign in ((0, -1), (1, 1)):  # each rod's far end, less its offset, is the attachment
        ends = g["rods"][:, :, side, 1] - sign * w / 2 * et
        np.testing.assert_allclose(ends, g["platform"], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(g["rods"][..., 1, :] - g["rods"][..., 0, :], axis=-1),
                               robot.params.L2, rtol=1e-12)
    np.testing.assert_allclose(g["x"], robot.fk(theta), atol=1e-12)


def test_the_drawn_platform_follows_the_path(circle):
    r = anim.Renderer(anim.find_runs(circle))
    times = [0.0, 0.25, 0.5, 0.75, 1.0]
    off = path_offsets(r, times).max()
    record("animation: drawn platform vs the projected path", off, "px")
    assert off < 2.5
    # and it visibly moves: opposite sides of the circle at t = 0 and 0.5 s, back at t = 1 s
    c = {t: platform_centroid(r.draw(t))[0] for t in (0.0, 0.5, 1.0)}
    assert np.hypot(*(c[0.5] - c[0.0])) > 100
    assert np.hypot(*(c[1.0] - c[0.0])) < 1.0
    assert r.panels[0].ax.get_title() == "CTC + PD"


def test_a_model_with_swapped_legs_would_show(circle, monkeypatch):
    class SwappedLegs(Delta):  # the compiled model with legs A and B exchanged
        def full_coordinates(self, theta):
            return super().full_coordinates(np.asarray(theta)[..., [1, 0, 2]])

    monkeypatch.setattr(anim, "Delta", SwappedLegs)
    r = anim.Renderer(anim.find_runs(circle))
    # at t = 0 the three angles are equal, so the swap cannot show; a quarter turn later it must
    off = path_offsets(r, [0.25, 0.5, 0.75])
    record("animation: a model with legs A and B swapped, smallest offset from the path (px)", off.min())
    assert off.min() > 20  # measured 28-130 px; the right model < 0.4


@pytest.mark.parametrize("fps, speed, frames", [(10, 1.0, 11), (10, 2.0, 6), (4, 0.5, 9)])
def test_gif_frame_count_size_and_timing(circle, tmp_path, fps, speed, frames):
    out = tmp_path / "a.gif"
    info = anim.animate(circle, out=out, fps=fps, speed=speed)
    assert info.frames == frames == int(np.floor(1.0 * fps / speed)) + 1
    with Image.open(out) as im:
        assert im.n_frames == frames and im.size == (640, 560) == info.size
        delays = []
        for k in range(im.n_frames):
            im.seek(k)
            delays.append(im.info["duration"])
    assert sum(delays) == pytest.approx(1000 * frames / fps, abs=10)
    assert sorted(os.listdir(tmp_path)) == ["a.gif"]  # no temporary file left


def test_mp4_and_single_png_frame(circle, tmp_path, capsys):
    import imageio_ffmpeg

    out = tmp_path / "a.mp4"
    assert main(["animate", str(circle), "--out", str(out), "--fps", "10"]) == 0
    reader = imageio_ffmpeg.read_frames(str(out))
    meta = next(reader)
    assert tuple(meta["size"]) == (640, 560) and meta["fps"] == pytest.approx(10)
    assert sum(1 for _ in reader) == 11
    png = tmp_path / "frame.png"
    assert main(["animate", str(circle), "--frame", "0.5", "--out", str(png)]) == 0
    with Image.open(png) as im:
        frame = np.asarray(im.convert("RGB"))
    assert frame.shape == (560, 640, 3) and platform_centroid(frame)[1] > 40
    assert "animation:" in capsys.readouterr().out


def test_a_compare_folder_is_one_panel_per_controller(circle, tmp_path):
    for name in ("ctc", "smc", "nnsmc"):
        write_circle_run(tmp_path / name, duration=0.3, rate=100, controller=name)
    (tmp_path / "comparison.json").write_text(json.dumps({n: {} for n in ("ctc", "smc", "nnsmc")}))
    info = anim.animate(tmp_path, fps=10)
    assert info.path == tmp_path / "animation.gif" and info.frames == 4 and info.size == (1920, 560)
    r = anim.Renderer(anim.find_runs(tmp_path))
    assert [p.ax.get_title() for p in r.panels] == ["CTC + PD", "SMC", "NN-SMC"]
    frame = r.draw(0.3)
    for i in range(3):  # each panel's platform is drawn inside its own third of the frame
        part = frame[:, 640 * i:640 * (i + 1)]
        centroid, n = platform_centroid(part)
        want = r.project(i, np.array(paper_circle(0.3)[0]))[0] - [640 * i, 0]
        record("animation: compare panels, drawn platform vs the projected path", np.hypot(*(centroid - want)), "px")
        assert n > 40 and np.hypot(*(centroid - want)) < 2.5


def _break(folder, how):
    if how == "no trajectory.csv":
        (folder / "trajectory.csv").unlink()
    elif how == "garbage csv":
        (folder / "trajectory.csv").write_text("t,theta1\nthis is, not numbers\n")
    elif how == "missing column":
        text = (folder / "trajectory.csv").read_text().replace("theta_d2", "something")
        (folder / "trajectory.csv").write_text(text)
    elif how == "NaN in csv":
        lines = (folder / "trajectory.csv").read_text().splitlines()
        lines[3] = ",".join(["nan"] * len(RUN_CSV_COLUMNS))
        (folder / "trajectory.csv").write_text("\n".join(lines) + "\n")
    elif how == "corrupt metrics.json":
        (folder / "metrics.json").write_text("{not json")
    elif how == "no params":
        (folder / "metrics.json").write_text(json.dumps({"options": {"controller": "ctc"}}))
    elif how == "not a results folder":
        for f in ("trajectory.csv", "metrics.json"):
            (folder / f).unlink()


@pytest.mark.parametrize("how", ["no trajectory.csv", "garbage csv", "missing column", "NaN in csv",
                                 "corrupt metrics.json", "no params", "not a results folder"])
def test_a_broken_folder_is_one_line_and_no_file(circle, tmp_path, capsys, how):
    folder = tmp_path / "run"
    shutil.copytree(circle, folder)
    _break(folder, how)
    with pytest.raises(InvalidInput):
        anim.animate(folder, fps=5)
    assert main(["animate", str(folder), "--fps", "5"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("deltactl: error: ") and err.count("\n") == 1 and "Traceback" not in err
    assert not (folder / "animation.gif").exists()
    assert not [p for p in os.listdir(folder) if p.startswith(".")]


@pytest.mark.parametrize("args", [["--out", "x.avi"], ["--out", "x"], ["--fps", "0"], ["--fps", "-3"],
                                  ["--speed", "0"], ["--speed", "nan"], ["--fps", "60"],
                                  ["--frame", "5", "--out", "f.png"], ["--frame", "0.5"], ["--out", "x.png"],
                                  ["--out", "no/such/folder/a.gif"]])
def test_bad_options_are_one_line(circle, tmp_path, capsys, args):
    args = [str(tmp_path / a) if a.startswith(("x", "f.", "no/")) else a for a in args]
    assert main(["animate", str(circle), *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("deltactl: error: ") and err.count("\n") == 1
    assert os.listdir(tmp_path) == []


def test_a_failed_encode_leaves_the_old_file_whole(circle, tmp_path, monkeypatch):
    out = tmp_path / "a.gif"
    out.write_bytes(b"previous animation")

    def fail(frames, path, fps, ext, *probe):
        with open(path, "wb") as f:
            f.write(b"half a GIF")
        raise KeyboardInterrupt

    monkeypatch.setattr("deltactl.visual.frames._write_pillow", fail)
    with pytest.raises(KeyboardInterrupt):
        anim.animate(circle, out=out, fps=5)
    assert out.read_bytes() == b"previous animation" and os.listdir(tmp_path) == ["a.gif"]


def _bar_values(renderer, frame, panel=0):
    """Each torque bar's value (N m) from the pixels: its colour's end farthest from 0."""
    bax = renderer.panels[panel].bax
    (x0, y0), (x1, y1) = bax.bbox.get_points()
    h = frame.shape[0]
    top, bottom, left, right = int(h - y1) + 2, int(h - y0) - 2, int(x0) + 2, int(x1) - 2
    box = frame[top:bottom, left:right, :3].astype(int)
    zero = h - bax.transData.transform((0.0, 0.0))[1]  # the zero line's row
    out = []
    for colour in anim.COLOURS["legs"]:
        rgb = np.array([int(colour[i:i + 2], 16) for i in (1, 3, 5)])
        rows, _ = np.nonzero(np.abs(box - rgb).sum(axis=2) < 30)
        assert len(rows) > 20, f"no bar of colour {colour}"
        rows = rows + top
        far = rows.min() if abs(rows.min() - zero) > abs(rows.max() + 1 - zero) else rows.max() + 1
        out.append(bax.transData.inverted().transform((x0, h - far))[1])
    return np.array(out)


def test_each_torque_bar_shows_its_joints_torque(circle):
    """The bars' pixels against the run's torques, joint by joint, at times the three differ."""
    r = anim.Renderer(anim.find_runs(circle))
    run = r.panels[0].run
    bax = r.panels[0].bax
    per_px = np.diff(bax.get_ylim())[0] / bax.bbox.height  # N m per pixel
    for t in (0.1, 0.35, 0.6, 0.85):
        k = int(np.argmin(np.abs(run.t - t)))
        got = _bar_values(r, r.draw(t))
        np.testing.assert_allclose(got, run.u[k], rtol=0, atol=1.5 * per_px)  # to 1.5 pixels
        gaps = np.abs(np.subtract.outer(run.u[k], run.u[k]))[np.triu_indices(3, 1)]
        assert np.min(gaps) > 10 * per_px  # a bar showing another joint's torque would show
