"""Results on disk: metrics by hand, the streamed ``trajectory.csv``, files written whole or not at all."""

import json
import math

import numpy as np
import pytest

from deltactl import simulate
from deltactl.contract import METRIC_KEYS, RUN_CSV_COLUMNS
from deltactl.errors import InvalidInput, ResultsExist
from deltactl.fileio import Layout, StagedFolder, atomic_write, check_writable
from deltactl.simulation.metrics import MetricsAccumulator, compute_metrics
from deltactl.visual.results import RUN_LAYOUT, RunWriter, comparison_markdown, write_run_files


def _samples(rng, n=50):
    theta_d = rng.normal(0, 0.3, (n, 3))
    theta = theta_d + rng.normal(0, 1e-3, (n, 3))
    x_d = rng.normal(0, 0.2, (n, 3))
    x = x_d + rng.normal(0, 1e-3, (n, 3))
    u = rng.normal(0, 5, (n, 3))
    return theta, theta_d, x, x_d, u


def test_metrics_by_hand(rng):
    theta, theta_d, x, x_d, u = _samples(rng)
    m = compute_metrics(theta, theta_d, x, x_d, u, 1.5)
    assert list(m) == list(METRIC_KEYS)
    ex = np.sqrt(np.sum((x - x_d) ** 2, axis=1))
    want = {"rms_joint_error_rad": math.sqrt(np.mean((theta - theta_d) ** 2)),
            "max_joint_error_rad": np.max(np.abs(theta - theta_d)), "rms_platform_error_m": math.sqrt(np.mean(ex ** 2)),
            "max_platform_error_m": np.max(ex), "max_abs_torque_Nm": np.max(np.abs(u)),
            "torque_total_variation_Nm": sum(abs(u[k + 1, j] - u[k, j]) for k in range(len(u) - 1) for j in range(3)),
            "wall_time_s": 1.5}
    for k, v in want.items():
        assert m[k] == pytest.approx(v, rel=1e-13), k


def test_metrics_in_batches_equal_metrics_at_once(rng):
    s = _samples(rng, 97)
    acc = MetricsAccumulator()
    for a, b in ((0, 10), (10, 11), (11, 60), (60, 97)):
        acc.add(*(c[a:b] for c in s))
    once, batched = compute_metrics(*s, 0.0), acc.result(0.0)
    for k in METRIC_KEYS:
        assert batched[k] == pytest.approx(once[k], rel=1e-14), k
    assert all(math.isnan(v) for k, v in MetricsAccumulator().result(0.0).items() if k != "wall_time_s")


def test_streamed_trajectory_csv_is_the_run(robot, tmp_path, monkeypatch):
    """Streamed in pieces (a tiny buffer), the CSV holds every sample, the result every k-th for the figure."""
    import deltactl.visual.results as results

    monkeypatch.setattr(results, "KEEP_SAMPLES", 64)
    monkeypatch.setattr(results, "FIGURE_SAMPLES", 50)
    from deltactl.simulation.runner import Horizon, run_horizon

    plan = Horizon(robot, duration=0.2)
    writer = RunWriter(tmp_path, plan.n_out + 1)
    res = run_horizon(plan, "smc", robot.params.scaled(1.3), sink=writer)
    ref = simulate("smc", robot=robot, duration=0.2)
    data = np.loadtxt(tmp_path / "trajectory.csv", delimiter=",", skiprows=1)
    assert (tmp_path / "trajectory.csv").read_text().splitlines()[0] == ",".join(RUN_CSV_COLUMNS)
    np.testing.assert_array_equal(data[:, 0], ref.t)
    np.testing.assert_array_equal(data[:, 1:4], ref.theta)  # %.17g round-trips exactly
    np.testing.assert_array_equal(data[:, 13:16], ref.u)
    assert writer.stride == 5 and len(res.t) == len(ref.t[::5]) and res.options["figure_every"] == 5
    for k in METRIC_KEYS:
        if k != "wall_time_s":
            assert res.metrics[k] == pytest.approx(ref.metrics[k], rel=1e-13), k
    write_run_files(tmp_path, res, {"source_hash": "x"})
    rec = json.loads((tmp_path / "metrics.json").read_text())
    assert rec["complete"] is True and rec["source_hash"] == "x" and rec["options"]["controller"] == "smc"


def test_comparison_markdown_marks_a_diverged_run(robot):
    good = simulate("ctc", robot=robot, duration=0.01)
    bad = simulate("ctc", robot=robot, duration=0.01)
    bad.complete, bad.diverged_at = False, 0.005
    md = comparison_markdown({"ctc": good, "x": bad}, {"ctc": "CTC + PD"})
    assert "| CTC + PD |" in md and md.strip().splitlines()[-1].endswith("diverged at 0.0050 s |")


def test_atomic_write_leaves_no_temporary(tmp_path):
    atomic_write(tmp_path / "a.txt", "one")
    atomic_write(tmp_path / "a.txt", b"two")
    assert (tmp_path / "a.txt").read_bytes() == b"two" and [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_check_writable_refuses_files_and_missing_links(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(InvalidInput, match="not a folder"):
        check_writable(tmp_path / "f")
    with pytest.raises(InvalidInput, match="is a file"):
        check_writable(tmp_path / "f" / "sub")
    (tmp_path / "link").symlink_to(tmp_path / "nowhere")
    with pytest.raises(InvalidInput, match="does not exist"):
        check_writable(tmp_path / "link")
    assert check_writable(tmp_path / "new" / ".." / "b") == tmp_path / "b"


def test_staged_folder_is_whole_or_absent(tmp_path):
    dest = tmp_path / "r"
    with pytest.raises(RuntimeError), StagedFolder(dest, RUN_LAYOUT) as st:
        (st.path / "metrics.json").write_text("{}")
        raise RuntimeError("interrupted")
    assert not dest.exists() and list(tmp_path.iterdir()) == []
    with StagedFolder(dest, RUN_LAYOUT) as st:
        st.check(force=False)
        (st.path / "metrics.json").write_text("1")
        st.commit()
    assert (dest / "metrics.json").read_text() == "1"
    with pytest.raises(ResultsExist, match="--force"):
        StagedFolder(dest, RUN_LAYOUT).check(force=False)
    (dest / "notes.txt").write_text("mine")
    with pytest.raises(InvalidInput, match="did not write"):
        StagedFolder(dest, RUN_LAYOUT).check(force=True)
    (dest / "notes.txt").unlink()
    with StagedFolder(dest, RUN_LAYOUT) as st:
        st.check(force=True)
        (st.path / "metrics.json").write_text("2")
        st.commit()
    assert (dest / "metrics.json").read_text() == "2" and sorted(p.name for p in tmp_path.iterdir()) == ["r"]
    assert Layout(["a"]).holds_results(tmp_path) is False
