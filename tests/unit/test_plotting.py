"""Figures: read back as pictures, not blank, and showing what the data say where they should.

Synthetic runs (``types.SimpleNamespace``) stand in for simulation results, so these tests
need no compiled model; the pixel checks find each panel through the returned figure's
axes and each curve by its colour.
"""

import math
import os
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from deltactl.fileio import file_mode
from deltactl.sweep import figure as sweep_figure
from deltactl.visual import figures as plotting

ROOT = Path(__file__).resolve().parents[2]
RUN_SIZE = (935, 1430)  # rows, columns of a run figure
C0, C1, C2, C3 = (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40)  # matplotlib's C0-C3


def synthetic_run(n=2001, duration=2.0, shift=(0.05, 0.0, 0.0), controller="smc", spike=None):
    """The paper's circle as desired path, the actual path shifted by ``shift`` (m) plus a 2 mm wobble.

    Torques: u₁ steps from 0 to 1 N m at mid-run (or is a slow sine with a one-sample
    ``spike`` there), u₂ = u₃ = −1 N m.
    """
    t = np.linspace(0.0, duration, n)
    s, c = np.sin(2 * np.pi * t), np.cos(2 * np.pi * t)
    x_d = np.column_stack([0.3 * (1 - c), 0.3 * s, np.full(n, 0.7)])
    phase = np.array([[1.0, -0.5, -0.5]])
    theta_d = 0.3 + 0.1 * s[:, None] * phase
    wobble = np.column_stack([s * c, c, s]) * 2e-3
    u = np.full((n, 3), -1.0)
    u[:, 0] = np.where(t >= duration / 2, 1.0, 0.0) if spike is None else 0.5 * np.sin(2 * np.pi * t / 60.0)
    if spike is not None:
        u[n // 2, 0] = spike
    return types.SimpleNamespace(t=t, theta=theta_d + 1e-3 * (c[:, None] * phase + s[:, None] * phase[:, ::-1]),
                                 theta_d=theta_d, dtheta=np.zeros((n, 3)), x=x_d + shift + wobble, x_d=x_d, u=u,
                                 metrics={}, complete=True, diverged_at=None,
                                 options={"controller": controller, "mismatch": 1.3, "disturbance": 1.0})


def synthetic_table(samples=20, controllers=("ctc", "smc", "nnsmc", "actc"), diverged=((3, "smc"),)):
    """A sweep's columns as ``deltactl.sweep.read_samples`` returns them."""
    rng = np.random.default_rng(1)
    base = {"ctc": 6e-2, "smc": 3e-4, "nnsmc": 1e-4}
    cols = {"sample": [], "controller": [], "diverged": []}
    names = ["factor_m1", "factor_m2", "factor_mP", "factor_I1", "factor_I2", "disturbance_scale", "payload_kg",
             "rms_joint_error_rad", "max_abs_torque_Nm"]
    cols.update({k: [] for k in names})
    for i in range(samples):
        draws = list(rng.uniform(0.7, 1.3, 5)) + [rng.uniform(0, 2), rng.uniform(0, 0.5)]
        for c in controllers:
            bad = (i, c) in diverged
            cols["sample"].append(i)
            cols["controller"].append(c)
            cols["diverged"].append(bad)
            for k, v in zip(names, draws + [math.nan if bad else base.get(c, 1e-3) * rng.lognormal(0, 0.3),
                                            math.nan if bad else 10 * rng.lognormal(0, 0.2)]):
                cols[k].append(v)
    table = {k: np.array(v, dtype=float) for k, v in cols.items() if k in names}
    table.update(sample=np.array(cols["sample"], int), controller=np.array(cols["controller"], str),
                 diverged=np.array(cols["diverged"], bool))
    return table


def region(img, ax, inset=3):
    """The pixels of ``ax`` (its drawn box, without the spines) in ``img`` (rows from the top)."""
    b = ax.get_window_extent()
    h = img.shape[0]
    return img[int(h - b.y1) + inset:int(h - b.y0) - inset, int(b.x0) + inset:int(b.x1) - inset]


def ink(img, color, min_alpha=0.3, tol=0.08):
    """Mask of the pixels drawn in ``color`` (RGB 0-255), also where anti-aliasing blends it with white.

    A blend is ``a·color + (1 − a)·white``: its distance from white is ``a`` times the
    colour's, in the same direction.
    """
    d = 255.0 - img[..., :3].astype(float)
    c = 255.0 - np.array(color, float)
    a = d @ c / (c @ c)
    off = np.linalg.norm(d - a[..., None] * c, axis=-1) / np.linalg.norm(c)
    return (a > min_alpha) & (off < tol)


def read(path):
    img = imread(path)
    return (img[..., :3] * 255).round().astype(np.uint8) if img.dtype != np.uint8 else img[..., :3]


def assert_not_blank(img, ax, min_colours=20, min_ink=0.01):
    panel = region(img, ax)
    inked = np.any(panel < 235, axis=-1).mean()
    rgb = panel.reshape(-1, 3).astype(np.int32)
    colours = len(np.unique((rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]))
    assert inked >= min_ink and colours >= min_colours, (inked, colours)


@pytest.fixture(scope="module")
def run_right(tmp_path_factory):
    path = tmp_path_factory.mktemp("run") / "figure.png"
    fig = plotting.plot_run(synthetic_run(shift=(0.05, 0.0, 0.0)), path)
    return fig, read(path), path


def test_run_figure_has_its_size_and_every_panel_drawn(run_right):
    fig, img, _ = run_right
    assert img.shape[:2] == RUN_SIZE
    assert len(fig.axes) == 4
    for ax in fig.axes:
        assert_not_blank(img, ax)
    assert fig.axes[0].get_zlim()[0] > fig.axes[0].get_zlim()[1], "z must point down"


def test_actual_path_shifted_in_x_is_drawn_to_the_right(run_right, tmp_path):
    fig, img, _ = run_right
    left = plotting.plot_run(synthetic_run(shift=(-0.05, 0.0, 0.0)), tmp_path / "left.png")
    cols = []
    for f, im in ((fig, img), (left, read(tmp_path / "left.png"))):
        red = ink(region(im, f.axes[0]), C3)
        assert red.sum() > 500, red.sum()
        cols.append(np.nonzero(red)[1].mean())
    # 0.1 m between the two paths; the view spans about 0.7 m over ~500 px
    assert cols[0] - cols[1] > 20, cols


def test_torque_step_at_mid_run_is_at_the_panels_middle(run_right):
    fig, img, _ = run_right
    ax = fig.axes[3]
    mask = ink(region(img, ax, inset=0), C0)
    middle = mask.shape[1] / 2
    step = int(np.argmax(mask.sum(axis=0)))
    assert abs(step - middle) <= 3, (step, middle)
    top_rows = mask[: mask.shape[0] // 3]  # u₁ = 1 N m is in the top third, u = 0 and −1 below
    cols = np.nonzero(top_rows)[1]
    assert len(cols) > 100 and cols.min() >= middle - 3, (len(cols), cols.min(), middle)


def test_twenty_minute_run_is_fast_and_keeps_a_one_sample_spike(tmp_path):
    res = synthetic_run(n=1_200_000, duration=1200.0, shift=(0.0, 0.0, 0.0), spike=20.0)
    t0 = time.process_time()  # CPU time: the machine may be shared
    fig = plotting.plot_run(res, tmp_path / "long.png")
    elapsed = time.process_time() - t0
    assert elapsed < 1.0, elapsed
    mask = ink(region(read(tmp_path / "long.png"), fig.axes[3], inset=0), C0)
    high = np.nonzero(mask[: mask.shape[0] // 4])[1]  # the sine stays within ±0.5 of 20 N m's scale
    assert len(high) > 10, "the spike is not drawn"
    assert abs(high.mean() - mask.shape[1] / 2) <= 4, (high.mean(), mask.shape[1] / 2)


def test_envelope_keeps_each_bins_extremes_in_time_order():
    rng = np.random.default_rng(0)
    t = np.arange(100_003) * 1e-3
    y = rng.standard_normal(len(t))
    tt, yy = plotting.envelope(t, y, 500)
    per = -(-len(t) // 500)
    bins = len(t) // per
    assert tt.shape == yy.shape == (2 * bins + len(t) - bins * per,)
    blocks, pairs = y[: bins * per].reshape(bins, per), np.sort(yy[: 2 * bins].reshape(bins, 2), axis=1)
    assert np.array_equal(pairs[:, 0], blocks.min(axis=1)) and np.array_equal(pairs[:, 1], blocks.max(axis=1))
    assert np.all(np.diff(tt) > 0), "the samples kept stay in time order"
    assert np.array_equal(tt[2 * bins:], t[bins * per:]), "the last, partial bin is kept whole"
    short_t, short_y = plotting.envelope(t[:700], y[:700], 500)
    assert len(short_t) == len(short_y) == 700


def test_comparison_orders_the_error_curves_on_the_log_axis(tmp_path):
    runs = {}
    for name, scale in (("ctc", 1e-1), ("smc", 1e-3), ("actc", 1e-5)):
        r = synthetic_run(shift=(scale, 0.0, 0.0), controller=name)
        r.theta = r.theta_d + scale
        runs[name] = r
    fig = plotting.plot_comparison(runs, tmp_path / "comparison.png")
    img = read(tmp_path / "comparison.png")
    assert img.shape[:2] == (990, 1100)
    for ax in fig.axes:
        assert_not_blank(img, ax, min_colours=10, min_ink=0.005)
    top = region(img, fig.axes[0])
    rows = [np.nonzero(ink(top, c))[0].mean() for c in (C0, C1, C2)]
    assert rows[0] < rows[1] < rows[2], rows  # 1e-1 above 1e-3 above 1e-5
    assert [t.get_text() for t in fig.legends[0].texts] == ["CTC + PD", "SMC", "Adaptive CTC"]


def test_sweep_figure_marks_diverged_runs(tmp_path):
    table = synthetic_table()
    fig = sweep_figure.plot_sweep(table, ["ctc", "smc", "nnsmc", "actc"], tmp_path / "summary.png")
    img = read(tmp_path / "summary.png")
    assert img.shape[:2] == (990, 1320)
    for ax in fig.axes:
        assert_not_blank(img, ax, min_colours=10, min_ink=0.003)
    labels = [t.get_text() for t in fig.axes[0].get_xticklabels()]
    assert labels == ["CTC + PD\n(0 diverged)", "SMC\n(1 diverged)", "NN-SMC\n(0 diverged)",
                      "Adaptive CTC\n(0 diverged)"]
    for ax in fig.axes[2:]:  # SMC's diverged run: an orange × in the top band of (c) and (d)
        panel = region(img, ax)
        assert ink(panel[: panel.shape[0] // 8], C1).sum() > 5


def test_figures_replace_a_file_whole_with_ordinary_permissions(run_right, tmp_path):
    path = tmp_path / "figure.png"
    path.write_bytes(b"old")
    plotting.plot_run(synthetic_run(), path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert os.stat(path).st_mode & 0o777 == file_mode()
    before = path.read_bytes()
    broken = synthetic_run()
    broken.u = broken.u[:, :2]  # fails while drawing
    with pytest.raises(IndexError):
        plotting.plot_run(broken, path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["figure.png"]


def test_labels_and_titles():
    assert plotting.LABELS == {"ctc": "CTC + PD", "smc": "SMC", "nnsmc": "NN-SMC", "pd": "PD + gravity",
                               "actc": "Adaptive CTC"}
    assert plotting.label("vsc") == "vsc" and plotting.label("nnsmc") == "NN-SMC"
    run = synthetic_run(controller="vsc")
    run.complete, run.diverged_at = False, 0.5
    assert plotting._title(run) == "vsc: model mismatch ×1.3, disturbance ×1, diverged at t = 0.5 s"
    assert plotting._title(types.SimpleNamespace(options={})) == "run"


def test_no_pyplot_and_the_backend_is_left_alone(tmp_path):
    code = f"""
import sys
sys.path.insert(0, {str(ROOT)!r})
import matplotlib
before = dict.__getitem__(matplotlib.rcParams, "backend")
import tests.unit.test_plotting as t
from deltactl.visual import figures as plotting
from deltactl.sweep import figure as sweep_figure
out = {str(tmp_path)!r}
plotting.plot_run(t.synthetic_run(n=200), out + "/run.png")
plotting.plot_comparison({{"smc": t.synthetic_run(n=200)}}, out + "/comparison.png")
sweep_figure.plot_sweep(t.synthetic_table(samples=3), ["ctc", "smc"], out + "/sweep.png")
assert "matplotlib.pyplot" not in sys.modules, "pyplot was imported"
after = dict.__getitem__(matplotlib.rcParams, "backend")
assert after == before == "svg", (before, after)
print("ok")
"""
    env = {**os.environ, "MPLBACKEND": "svg"}
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr
