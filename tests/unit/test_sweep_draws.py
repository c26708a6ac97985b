"""A sweep's samples: draws from (seed, index) only, rows that are the runs of their draws, lazy batches."""

import math
import tracemalloc

import numpy as np
import pytest

from deltactl import sweep
from deltactl.contract import MISMATCH_SCALED
from deltactl.control.controllers import make_controller
from deltactl.errors import DeltactlError, GeneratedCodeError, InvalidInput
from deltactl.simulation.runner import run_horizon
from deltactl.sweep import draws
from tests.sweep_support import FAST, reference, rows, stub_figure


def test_draws_depend_only_on_seed_and_index():
    f = np.array([[sweep.draw_sample(0, i)[f"factor_{n}"] for n in MISMATCH_SCALED] for i in range(200)])
    assert f.min() >= 0.7 and f.max() <= 1.3 and len(np.unique(f)) == f.size  # independent factors
    assert sweep.draw_sample(1, 0) != sweep.draw_sample(0, 0)
    assert sweep.draw_sample(0, 7) == sweep.draw_sample(np.int64(0), np.int32(7))
    fixed = sweep.draw_sample(3, 4, (1.2, 1.2), (0.5, 0.5), (0.1, 0.1), (0.3, 0.3), (2e-5, 2e-5), (1e-6, 1e-6))
    assert set(fixed.values()) == {1.2, 0.5, 0.1, 0.3, 2e-5, 1e-6}
    assert list(fixed) == list(sweep.DRAW_COLUMNS)
    # the real-robot draws come after the others: a sweep without them draws as before
    plain, real = sweep.draw_sample(3, 4), sweep.draw_sample(3, 4, coulomb_friction=(0, 1), noise=(0, 1e-3))
    assert [plain[c] for c in sweep.DRAW_COLUMNS[:7]] == [real[c] for c in sweep.DRAW_COLUMNS[:7]]
    assert plain["coulomb_friction_Nm"] == 0.0 < real["coulomb_friction_Nm"]


def test_a_row_is_the_run_of_its_draws():
    """Model = paper x factors; robot = paper with its payload; disturbance x scale."""
    config = dict(controllers=["smc"], mass_mismatch=[0.7, 1.3], disturbance_scale=[0.0, 2.0],
                  payload=[0.0, 0.5], seed=5, duration=0.05, h=1e-4)
    (row,) = sweep.run_batch(config, [11])
    d = sweep.draw_sample(5, 11, (0.7, 1.3), (0.0, 2.0), (0.0, 0.5))
    robot, horizon = draws.horizon_for(0.05, 1e-4)
    base = robot.params
    model, plant = draws.sample_params(base, d)
    assert model.m1 == base.m1 * d["factor_m1"] and model.I2 == base.I2 * d["factor_I2"]
    assert plant.payload == d["payload_kg"] and plant.mP == base.mP and plant.m1 == base.m1
    res = run_horizon(horizon, make_controller("smc"), model, disturbance=d["disturbance_scale"], params=plant)
    got = dict(zip(sweep.CSV_COLUMNS, row))
    assert got["sample"] == 11 and got["controller"] == "smc" and got["diverged"] == 0
    assert got["diverged_at_s"] is None
    for k, v in res.metrics.items():
        if k.startswith("max_") or k == "saturated_fraction":
            assert got[k] == v, k
        elif k != "wall_time_s":  # sums: the batch adds chunk by chunk, the whole run at once
            assert got[k] == pytest.approx(v, rel=1e-14, abs=0), k


def test_a_worker_with_another_compiled_model_is_refused():
    config = dict(controllers=["ctc"], mass_mismatch=[1, 1], disturbance_scale=[0, 0], payload=[0, 0],
                  seed=0, duration=0.05, h=1e-4, source_hash="0" * 64)
    with pytest.raises(GeneratedCodeError, match="install the same deltactl on every worker"):
        sweep.run_batch(config, [0])


def test_batches_are_handed_out_lazily():
    gen = draws.batches(10 ** 15, {0, 1, 5}, 3)
    tracemalloc.start()
    try:
        assert next(gen) == [2, 3, 4] and next(gen) == [6, 7, 8]
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 100_000  # bytes: nothing the size of the sweep
    assert list(draws.batches(7, {1, 2, 6}, 2)) == [[0, 3], [4, 5]]
    assert list(draws.batches(3, set(), 5)) == [[0, 1, 2]]
    assert list(draws.batches(2, {0, 1}, 5)) == []


def test_cluster_batches_fill_every_lockstep_group():
    """About two batches a worker thread, at least LANES; above LANES a multiple of it (no
    part-empty group)."""
    from deltactl.simulation.lockstep import LANES
    from deltactl.sweep.runner import tail_batch_size

    for remaining in range(1, 2000, 7):
        for slots in (1, 2, 3, 8):
            size = tail_batch_size(remaining, slots)
            assert 1 <= size <= min(remaining, sweep.DEFAULT_BATCH_SIZE)
            assert size % LANES == 0 or size == remaining < LANES
            assert size <= max(LANES, -(-remaining // (2 * slots)))  # never fewer than two a thread
    assert tail_batch_size(100, 2) == 24 and tail_batch_size(1000, 2) == 32  # not 25, 32
    assert tail_batch_size(30, 2) == 8 and tail_batch_size(9, 2) == 4 and tail_batch_size(1, 2) == 1


def test_cluster_batches_shrink_toward_the_end():
    """Sized anew for what is left, a cluster's batches end at LANES samples (the workers finish
    together), hand out every sample not done exactly once, and a resumed sweep sizes by what is left."""
    from functools import partial

    from deltactl.simulation.lockstep import LANES
    from deltactl.sweep.runner import tail_batch_size

    size = partial(tail_batch_size, slots=2)
    sizes = [len(b) for b in draws.batches(1000, set(), size)]
    assert sum(sizes) == 1000 and sizes == sorted(sizes, reverse=True)
    assert sizes[0] == sweep.DEFAULT_BATCH_SIZE and sizes[-1] == LANES and sizes.count(LANES) >= 4
    assert len(sizes) <= 40  # a few more than 1000 / 32, not hundreds
    assert all(s % LANES == 0 for s in sizes)
    done = set(range(0, 1000, 3))
    got = list(draws.batches(1000, done, size))
    assert [i for b in got for i in b] == [i for i in range(1000) if i not in done]
    assert len(got[0]) == sweep.DEFAULT_BATCH_SIZE and len(got[-1]) <= LANES
    assert [len(b) for b in draws.batches(5, set(), size)] == [LANES, 5 - LANES]


def test_draws_do_not_depend_on_batch_size(tmp_path, monkeypatch):
    stub_figure(monkeypatch)
    reference(tmp_path / "ref", samples=5)
    sweep.run_sweep(tmp_path / "one", samples=5, scheduler="serial", batch_size=1, **FAST)
    assert rows(tmp_path / "one") == rows(tmp_path / "ref")
    table = sweep.read_samples(tmp_path / "one" / "samples.csv")
    for i in range(5):
        want = sweep.draw_sample(0, i)
        sel = table["sample"] == i
        assert list(table["controller"][sel]) == ["ctc", "smc", "nnsmc"]  # paired: every controller
        for col in sweep.DRAW_COLUMNS:
            assert np.all(table[col][sel] == want[col])


def test_a_sweep_of_1e8_samples_starts_at_once_and_its_partial_summary_works(tmp_path):
    """No list of 10^8 indices or draws: the first batch is written in memory of its own size,
    and resumes too (10^8 int64 indices alone would be 800 MB; Python's and numpy's allocations
    are traced, so the bound holds on a loaded machine as on an idle one)."""
    tracemalloc.start()
    try:
        s = sweep.run_sweep(tmp_path, samples=10 ** 8, max_batches=1, scheduler="serial", duration=0.01,
                            controllers="ctc,nnsmc", progress=False)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 100e6, f"{peak / 1e6:.0f} MB for the first batch of a 10^8-sample sweep"
    assert not s["complete"] and s["done"] == s["new"] == sweep.DEFAULT_BATCH_SIZE
    assert s["samples_summarised"] == sweep.DEFAULT_BATCH_SIZE
    md = (tmp_path / "summary.md").read_text()
    assert f"**Partial**: {sweep.DEFAULT_BATCH_SIZE} of {10 ** 8} samples done" in md
    assert (tmp_path / "summary.png").stat().st_size > 0
    tracemalloc.start()
    try:
        again = sweep.run_sweep(tmp_path, samples=10 ** 8, max_batches=1, scheduler="serial", duration=0.01,
                                controllers="ctc,nnsmc", batch_size=5, progress=False)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 100e6, f"{peak / 1e6:.0f} MB to resume a 10^8-sample sweep"
    first = sweep.DEFAULT_BATCH_SIZE
    assert again["done"] == first + 5 and again["new"] == 5
    assert sorted(set(sweep.read_samples(tmp_path / "samples.csv")["sample"])) == list(range(first + 5))


def test_numpy_scalars_are_accepted_wherever_numbers_are(tmp_path, monkeypatch):
    stub_figure(monkeypatch)
    s = sweep.run_sweep(tmp_path, samples=np.int64(2), controllers=np.array(["ctc"]), seed=np.int32(3),
                        mass_mismatch=(np.float32(0.9), np.float64(1.1)), disturbance_scale=np.float32(0.5),
                        payload=np.array([0.0, 0.1], dtype=np.float32), duration=np.float32(0.05),
                        h=np.float64(1e-4), batch_size=np.int64(1), max_batches=np.int8(5), progress=False,
                        scheduler="serial", timeouts=np.float32(5))
    assert s["complete"] and s["done"] == 2
    again = sweep.run_sweep(tmp_path, samples=2, controllers="ctc", seed=3, mass_mismatch=(0.9, 1.1),
                            disturbance_scale=0.5, payload=(0, 0.1), duration=0.05, h=1e-4, progress=False,
                            scheduler="serial")
    assert again["new"] == 0  # the same sweep: float32 0.05 is recorded as 0.05, not 0.0500000007


@pytest.mark.parametrize("kwargs, message", [
    (dict(samples=0), "samples=0 must be >= 1"),
    (dict(samples=2.5), "samples=2.5 must be a whole number"),
    (dict(samples=True), "must be an integer, not a bool"),
    (dict(samples="10"), "samples='10' must be an integer"),
    (dict(seed=-1), "seed=-1 must be >= 0"),
    (dict(controllers="ctc,pid"), "unknown controller 'pid'"),
    (dict(controllers="ctc,ctc"), "listed twice"),
    (dict(mass_mismatch=(1.3, 0.7)), "lo must not exceed hi"),
    (dict(mass_mismatch=(0, 1)), "values must be > 0"),
    (dict(payload=(math.inf, math.inf)), "the bounds must be finite"),
    (dict(payload=(np.float32(-1), 1)), "values must be >= 0"),
    (dict(payload=(0, "x")), "give a range (lo, hi)"),
    (dict(duration=0), "duration=0 must be a positive number"),
    (dict(h=math.nan), "h=nan is not finite"),
    (dict(batch_size=0), "batch size=0 must be >= 1"),
    (dict(workers=2), "workers applies to the LocalCluster"),
    (dict(scheduler="nowhere"), "give 'serial', 'local' or a scheduler address"),
    (dict(scheduler="http://127.0.0.1:8787"), "give 'serial', 'local' or a scheduler address"),
    (dict(timeouts=-1), "scheduler timeout=-1 must be a positive number"),
    (dict(timeouts={"connect": 1, "start": 2}), "unknown bound 'start'"),
])
def test_bad_options_are_one_line_errors_before_any_work(tmp_path, kwargs, message):
    """Refused before any work: nothing is created."""
    kw = dict(samples=2, scheduler="serial", **FAST) | kwargs
    with pytest.raises(DeltactlError) as info:
        sweep.run_sweep(tmp_path / "sw", **kw)
    assert message in str(info.value) and "\n" not in str(info.value)
    assert isinstance(info.value, (InvalidInput, TypeError))
    assert not (tmp_path / "sw").exists()


def test_the_sweep_package_is_installed_with_deltactl():
    """pyproject lists packages one by one: a wheel without deltactl.sweep would lack the sweep."""
    import tomllib
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    listed = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    on_disk = {".".join(p.parent.relative_to(root).parts) for p in (root / "deltactl").rglob("__init__.py")}
    assert on_disk <= set(listed), sorted(on_disk - set(listed))


def test_a_sweep_of_real_robot_ranges_runs_sampled_with_noise(tmp_path):
    out = tmp_path / "real"
    s = sweep.run_sweep(out, samples=2, controllers="ctc", scheduler="serial", duration=0.05, mode="sampled",
                        coulomb_friction=(0.1, 0.3), rotor_inertia=(1e-4, 2e-4), noise=(1e-4, 2e-4),
                        progress=False)
    assert s["complete"]
    table = sweep.read_samples(out / "samples.csv")
    assert np.all((table["coulomb_friction_Nm"] >= 0.1) & (table["coulomb_friction_Nm"] <= 0.3))
    assert np.all((table["noise_rad"] >= 1e-4) & (table["noise_rad"] <= 2e-4))
    assert "sampled at 1000 Hz" in (out / "summary.md").read_text()
    with pytest.raises(InvalidInput, match="noise range needs the sampled mode"):
        sweep.run_sweep(tmp_path / "x", samples=1, scheduler="serial", duration=0.05, noise=(0, 1e-3))
