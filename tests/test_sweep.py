"""The Monte-Carlo sweep: Dask equals serial bit for bit, resume, draws, divergence, summary, CLI errors."""

import dataclasses
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from deltactl import sweep
from deltactl.controllers import make_controller
from deltactl.params import INERTIAL_NAMES

ROOT = Path(__file__).resolve().parents[1]
#: Short runs (0.05 s = 500 RK4 steps) keep the tests fast; the code path is the paper-length one.
FAST = dict(duration=0.05, h=1e-4, progress=False)
WALL = sweep.CSV_COLUMNS.index("wall_time_s")


def rows(out):
    """samples.csv without the wall-time column (the only one that may differ between runs), as text."""
    lines = (Path(out) / "samples.csv").read_text().splitlines()
    assert lines[0] == ",".join(sweep.CSV_COLUMNS)
    return [",".join(c for k, c in enumerate(line.split(",")) if k != WALL) for line in lines[1:]]


@pytest.fixture(scope="module")
def cluster():
    """A real LocalCluster with two single-threaded worker processes, shared by this module's tests."""
    with sweep.local_client(workers=2) as client:
        assert len(client.nthreads()) == 2
        yield client


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    """An uninterrupted serial sweep of 7 samples x 3 controllers: the reference."""
    out = tmp_path_factory.mktemp("serial")
    summary = sweep.run_sweep(out, samples=7, scheduler="serial", batch_size=3, **FAST)
    return out, summary


def test_serial_sweep_writes_every_run_and_the_summary(serial):
    out, summary = serial
    assert summary["complete"] and summary["done"] == 7 and summary["new"] == 7
    lines = rows(out)
    assert len(lines) == 7 * 3
    assert [line.split(",")[:2] for line in lines[:3]] == [["0", "ctc"], ["0", "smc"], ["0", "nnsmc"]]
    for name in ("summary.md", "summary.png", "sweep.json"):
        assert (out / name).stat().st_size > 0
    md = (out / "summary.md").read_text()
    assert "median" in md and "95th percentile" in md and "wins" in md
    wins = [summary["controllers"][c]["win_fraction"] for c in ("ctc", "smc", "nnsmc")]
    assert math.isclose(sum(wins), 1.0)
    stats = summary["controllers"]["nnsmc"]["metrics"]["rms_joint_error_rad"]
    assert stats["p5"] <= stats["median"] <= stats["p95"] <= stats["worst"]
    assert not list(out.glob(".*partial*"))


def test_local_cluster_equals_serial_bit_for_bit(serial, tmp_path):
    """The default scheduler (a new LocalCluster, here of two worker processes)."""
    out, _ = serial
    summary = sweep.run_sweep(tmp_path, samples=7, scheduler=None, workers=2, batch_size=2, **FAST)
    assert summary["complete"]
    assert rows(tmp_path) == rows(out)


def test_scheduler_address_equals_serial_and_resumes(serial, cluster, tmp_path):
    """--scheduler ADDRESS; an interrupted sweep (one batch, then a torn write) resumes to the same rows."""
    out, _ = serial
    address = cluster.scheduler.address
    part = sweep.run_sweep(tmp_path, samples=7, scheduler=address, batch_size=2, max_batches=1, **FAST)
    assert not part["complete"] and part["done"] == part["new"] == 2
    assert len(rows(tmp_path)) == 2 * 3
    assert "Partial" in (tmp_path / "summary.md").read_text()
    with open(tmp_path / "samples.csv", "a") as f:  # a write cut short by the interruption
        f.write("5,ctc,0.93,1.1")
    again = sweep.run_sweep(tmp_path, samples=7, scheduler=address, batch_size=2, **FAST)
    assert again["complete"] and again["new"] == 5
    assert rows(tmp_path) == rows(out)
    # Everything done: a rerun runs nothing and keeps the rows.
    assert sweep.run_sweep(tmp_path, samples=7, scheduler="serial", **FAST)["new"] == 0
    assert rows(tmp_path) == rows(out)


def test_client_instance_and_a_truncated_file_resume(serial, cluster, tmp_path):
    """Truncating samples.csv to a batch boundary, then rerunning on a given Client, completes it."""
    out, _ = serial
    sweep.run_sweep(tmp_path, samples=7, scheduler="serial", batch_size=3, **FAST)
    text = (tmp_path / "samples.csv").read_text().splitlines(keepends=True)
    (tmp_path / "samples.csv").write_text("".join(text[:1 + 3 * 3]))  # header + the first batch
    s = sweep.run_sweep(tmp_path, samples=7, scheduler=cluster, batch_size=3, **FAST)
    assert s["new"] == 4 and rows(tmp_path) == rows(out)


def test_draws_do_not_depend_on_batch_size(serial, tmp_path):
    out, _ = serial
    sweep.run_sweep(tmp_path, samples=7, scheduler="serial", batch_size=1, **FAST)
    assert rows(tmp_path) == rows(out)
    table = sweep.read_samples(out / "samples.csv")
    for i in range(7):
        want = sweep.draw_sample(0, i)
        sel = table["sample"] == i
        assert list(table["controller"][sel]) == ["ctc", "smc", "nnsmc"]  # paired: every controller
        for col in sweep.DRAW_COLUMNS:
            assert np.all(table[col][sel] == want[col])
    f = np.array([[sweep.draw_sample(0, i)[f"factor_{n}"] for n in INERTIAL_NAMES] for i in range(200)])
    assert f.min() >= 0.7 and f.max() <= 1.3 and len(np.unique(f)) == f.size  # independent factors
    assert sweep.draw_sample(1, 0) != sweep.draw_sample(0, 0)
    fixed = sweep.draw_sample(3, 4, (1.2, 1.2), (0.5, 0.5), (0.1, 0.1))
    assert set(fixed.values()) == {1.2, 0.5, 0.1}


def test_a_row_is_the_run_of_its_draws():
    """Model = paper x factors; robot = paper with mP + payload; disturbance x scale."""
    config = dict(controllers=["smc"], mass_mismatch=[0.7, 1.3], disturbance_scale=[0.0, 2.0],
                  payload=[0.0, 0.5], seed=5, duration=0.05, h=1e-4)
    (row,) = sweep.run_batch(config, [11])
    d = sweep.draw_sample(5, 11, (0.7, 1.3), (0.0, 2.0), (0.0, 0.5))
    plan = sweep._plan(0.05, 1e-4)
    base = plan.robot.params
    model = dataclasses.replace(base, **{n: getattr(base, n) * d[f"factor_{n}"] for n in INERTIAL_NAMES})
    res = plan.run(make_controller("smc"), model, disturbance=d["disturbance_scale"],
                   params=dataclasses.replace(base, mP=base.mP + d["payload_kg"]))
    got = dict(zip(sweep.CSV_COLUMNS, row))
    assert got["sample"] == 11 and got["controller"] == "smc" and got["diverged"] == 0
    for k, v in res.metrics.items():
        if k != "wall_time_s":
            assert got[k] == v


def test_a_diverging_sample_is_recorded_not_dropped(tmp_path):
    # 1e4 x the paper's disturbance: the state becomes non-finite within 0.05 s for every controller.
    s = sweep.run_sweep(tmp_path, samples=2, controllers="ctc,nnsmc", disturbance_scale="1e4:1e4",
                        scheduler="serial", **FAST)
    table = sweep.read_samples(tmp_path / "samples.csv")
    assert len(table["sample"]) == 4 and table["diverged"].all()
    assert np.all((table["diverged_at_s"] > 0) & (table["diverged_at_s"] < 0.05))
    assert s["no_winner"] == 2 and s["controllers"]["ctc"]["diverged"] == 2
    assert s["controllers"]["ctc"]["metrics"]["rms_joint_error_rad"]["worst"] == math.inf
    assert "diverged" in (tmp_path / "summary.md").read_text()
    assert (tmp_path / "summary.png").stat().st_size > 0


def test_summary_counts_divergence_as_worst_and_splits_ties():
    n = len(sweep.CSV_COLUMNS)
    cells = []
    for i, (a, b, div_b) in enumerate([(1.0, 2.0, 0), (3.0, 0.5, 1), (2.0, 2.0, 0), (4.0, 1.0, 0)]):
        for name, v, dv in (("ctc", a, 0), ("smc", b, div_b)):
            c = [i, name] + [1.0] * 7 + [v] * 7 + [dv, 0.1 if dv else math.nan]
            assert len(c) == n
            cells.append(c)
    table = {k: np.array([c[j] for c in cells]) for j, k in enumerate(sweep.CSV_COLUMNS)}
    table["diverged"] = table["diverged"].astype(bool)
    s = sweep.summarize(table, ("ctc", "smc"))
    # ctc wins 0 and 1 (smc diverged), ties 2, loses 3.
    assert s["controllers"]["ctc"]["win_fraction"] == 2.5 / 4
    assert s["controllers"]["smc"]["win_fraction"] == 1.5 / 4
    m = s["controllers"]["smc"]["metrics"]["rms_joint_error_rad"]
    assert m["worst"] == math.inf and m["worst_sample"] == 1 and m["median"] == 2.0
    assert m["p95"] == math.inf and m["p5"] == pytest.approx(1.0 + 0.15 * 1.0)


def test_resume_refuses_other_options(tmp_path):
    sweep.run_sweep(tmp_path, samples=2, controllers="ctc", scheduler="serial", **FAST)
    before = (tmp_path / "samples.csv").read_text()
    with pytest.raises(ValueError, match=r"other options \(seed 0 there, 1 now\)"):
        sweep.run_sweep(tmp_path, samples=2, controllers="ctc", seed=1, scheduler="serial", **FAST)
    with pytest.raises(ValueError, match="other options"):
        sweep.run_sweep(tmp_path, samples=2, controllers="ctc", payload=(0, 0.2), scheduler="serial", **FAST)
    with pytest.raises(ValueError, match="would not cover it"):
        sweep.run_sweep(tmp_path, samples=1, controllers="ctc", scheduler="serial", **FAST)
    assert (tmp_path / "samples.csv").read_text() == before
    # More samples extend the same sweep.
    s = sweep.run_sweep(tmp_path, samples=3, controllers="ctc", scheduler="serial", **FAST)
    assert s["new"] == 1 and json.loads((tmp_path / "sweep.json").read_text())["samples"] == 3


def cli(tmp_path, *args):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "deltactl", "sweep", *args], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)


def test_cli_runs_a_serial_sweep(tmp_path):
    proc = cli(tmp_path, "--samples", "2", "--controllers", "smc", "--duration", "0.05",
               "--scheduler", "serial", "--out", "sw")
    assert proc.returncode == 0, proc.stderr
    assert "wins" in proc.stdout
    assert sorted(p.name for p in (tmp_path / "sw").iterdir()) == sorted(sweep.SWEEP_FILES)
    # Same folder, other options: refused in one line, files untouched.
    proc = cli(tmp_path, "--samples", "2", "--controllers", "smc", "--duration", "0.05",
               "--scheduler", "serial", "--out", "sw", "--mass-mismatch", "0.9:1.1")
    assert proc.returncode == 2 and "other options" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("args, message", [
    (["--samples", "0"], "samples=0 must be >= 1"),
    (["--controllers", "ctc,pid"], "unknown controller 'pid'"),
    (["--mass-mismatch", "1.3:0.7"], "lo must not exceed hi"),
    (["--mass-mismatch", "0:1.3"], "values must be > 0"),
    (["--payload=-0.1:0.5"], "values must be >= 0"),
    (["--disturbance-scale=-1:2"], "values must be >= 0"),
    (["--mass-mismatch", "0.7-1.3"], "give a range lo:hi"),
    (["--duration", "0.00015"], "multiple of the step"),
])
def test_cli_bad_input(tmp_path, args, message):
    proc = cli(tmp_path, "--scheduler", "serial", "--out", "sw", *args)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("deltactl: error: ") and message in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "sw").exists()
